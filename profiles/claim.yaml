# The paper's claim over seeds (docs/results.md, section claim): does GAN pretraining help pose
# regression? WGANVO against Only-VO on both folds, five training seeds each, paired by fold and
# seed (the report's Seeds section: bootstrap intervals, Wilcoxon signed-rank p, probability of
# improvement). The GAN phase runs longer and at a higher learning rate than the default's 40
# iterations at 1e-4, whose samples are still noise (docs/training.md: the GAN's CPU schedule).
# Apply with
#   wganvo profile claim        (`wganvo profile cpu` switches back)
runs: [wganvo_L_beta, only_vo_L_beta]
seeds: [0, 1, 2, 3, 4]
pretrain:
  iterations: 300
  lr: 4.0e-4
