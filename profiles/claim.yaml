# The paper's claim over seeds (docs/results.md, section claim): does GAN pretraining help pose
# regression? Every variant on both folds with five training seeds, paired by fold and seed (the
# report's Seeds section: bootstrap intervals, Wilcoxon signed-rank p, probability of improvement
# for WGANVO vs Only-VO, WGANVO vs simultaneous, L_p vs L_beta). The CPU schedule otherwise (its
# GAN phase of 40 iterations draws noise: docs/training.md, The GAN's CPU schedule). Apply with
#   wganvo profile claim        (`wganvo profile cpu` switches back)
runs: [wganvo_L_beta, only_vo_L_beta, simultaneous_L_beta, wganvo_L_p]
seeds: [0, 1, 2, 3, 4]
