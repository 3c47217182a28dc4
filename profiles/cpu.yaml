# The default CPU profile (the values params.yaml ships with): a narrow copy of the paper's
# network and a short schedule, sized so that the whole default pipeline (2 folds, every
# variant, the synthetic world) runs on 2 cores (README: The default run). Apply with
#   wganvo profile cpu          (after `wganvo profile paper`, to switch back)
folds: ['03', '07']
runs: [wganvo_L_beta, only_vo_L_beta, simultaneous_L_beta, wganvo_L_p]
seeds: [0]
real:                        # no real frames in training (profiles/sim2real.yaml adds them)
  root: ''
  sequences: []
  unlabelled: []
  share: 0.0
model:
  width: 0.125
  dropout: 0.0
  layer_norm: element
train:
  batch: 32
  channels_last: true
  fused_adam: true
  prefetch: 0
  keep_checkpoints: 2
pretrain:
  iterations: 40
  lr: 1.0e-4
  checkpoint_every: 20
  log_every: 5
  sample_every: 10
  samples: 16
  snapshot_every: 10
finetune:
  iterations:
    wganvo_L_beta: 3200
    only_vo_L_beta: 3200
    simultaneous_L_beta: 200
    wganvo_L_p: 3200
  lr: 1.0e-3
  betas: [0.9, 0.999]
  init_bias: true
  warmup: 300
  lr_decay: true
  reverse_pairs: 0.2
  photometric: 0.0
  checkpoint_every: 500
  log_every: 20
  sample_every: 100
pairs:
  strides: [1, 2]
