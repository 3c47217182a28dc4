# Synthetic and real frames in one pool, scored on a held-out real sequence (README: Real KITTI frames
# in training): the synthetic world of params.yaml, plus the real KITTI slice of ../shared/kitti (not
# in a clone: it lies beside the project where the maintainers' machines have it). Real 00 (as 'r00')
# is held out of every training set, the GAN's included; real 01, 02 and 06 train with their poses
# beside the eleven synthetic sequences. Every variant; the CPU schedule. Apply with
#   wganvo profile sim2real      (`wganvo profile cpu` switches back)
folds: ['r00']
real:
  root: ../shared/kitti
  sequences: ['00', '01', '02', '06']  # labelled; '00' is the held-out fold r00, so it trains nowhere
  unlabelled: []
  share: 0.5                 # half of every batch real: a probe (Only-VO, 1600 steps, seeds 0 and 1) halved real 00's
                             # Sim(3) t_rel and r_rel against uniform sampling (about one pair in nine real)
