# The paper's settings (Cremona, Uzal, Pire; Sec. 3, 4.3 and 4.5): the full network, batch 100,
# Adam with lr 1e-4, 10k WGAN-GP + 40k pose iterations for WGANVO, 50k for Only-VO and
# Simult. GAN+VO, leave-one-out over all of KITTI 00-10. Meant for a GPU; apply with
#   wganvo profile paper        (and `wganvo profile cpu` to switch back)
# Only these keys change in params.yaml; the data source is a separate switch (data.source).
folds: ['00', '01', '02', '03', '04', '05', '06', '07', '08', '09', '10']
model:
  width: 1.0                 # 64-128-256-512-512 convolutions, 512-unit pose head
  dropout: 0.5               # pose head (paper, Fig. 2)
  layer_norm: channel        # the authors' layer norm: a gain and bias per channel (14.28 M params)
train:
  batch: 100
  channels_last: true        # faster convolutions on CUDA tensor cores; numerically the same network
  prefetch: 2                # gather the next batches while the GPU trains
  keep_checkpoints: 1        # a full-width checkpoint with its Adam states is ~270 MB
pretrain:
  iterations: 10000
  lr: 1.0e-4
  checkpoint_every: 1000
  log_every: 50
  sample_every: 500
  samples: 16
  snapshot_every: 1000
finetune:
  iterations:
    wganvo_L_beta: 40000
    only_vo_L_beta: 50000
    simultaneous_L_beta: 50000
    wganvo_L_p: 40000
  lr: 1.0e-4
  betas: [0.0, 0.9]          # the authors' code (the paper names none): the GAN's Adam betas
  init_bias: false           # the paper's initialisation: every bias zero
  checkpoint_every: 2000
  log_every: 100
  sample_every: 2000
  warmup: 0                  # the paper: a constant learning rate
  lr_decay: false
  reverse_pairs: 0.0         # the paper trains on forward pairs only
  photometric: 0.0           # the paper: no augmentation
pairs:
  strides: [1]               # consecutive frames only (strides > 1 are the paper's future work)
