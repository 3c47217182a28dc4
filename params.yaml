# WGANVO pipeline parameters: the CPU profile (runs the whole pipeline on the embedded synthetic
# world in about 20 minutes on 2 cores). Sequence ids are strings: always quote them ('08', not 08).

data:
  source: synthetic          # synthetic | kitti | local
  sequences: ['00', '01', '02', '03', '04', '05', '06', '07', '08', '09', '10']
  cameras: [image_0, image_1]
  synthetic:
    frames: 200
    seed: 0
    exposure: false
    noise: 0.0
    workers: 0
  kitti:
    base_url: https://s3.eu-central-1.amazonaws.com/avg-kitti/
    color: false
    retries: 5
    timeout: 60.0
  local:
    root: ''

preprocess:
  crop: [500, 375]           # width, height (paper, Sec. 4.1)
  size: [128, 96]            # width, height (paper, Sec. 4.1)
  workers: 0

mirror:
  paper_translation: false   # true: the paper's eq. 5 (t unchanged; inconsistent with the images)

triangulate:
  features: 2000
  ratio: 0.8
  max_dy: 1.0
  min_depth: 1.0
  max_depth: 80.0
  max_points: 256
  seed: 0
  workers: 0

pairs:
  strides: [1]

model:
  width: 0.25
  z_dim: 128
  dropout: 0.5
  init_std: 0.02

train:
  folds: ['03', '07']
  seed: 0
  device: auto
  batch: 32
  channels_last: false
  bf16: false
  compile: false
  loader_workers: 0

pretrain:
  iterations: 300
  n_critic: 5
  gp_lambda: 10.0
  lr: 1.0e-4
  betas: [0.0, 0.9]
  shared: false
  checkpoint_every: 100
  log_every: 10
  sample_every: 100

finetune:
  runs: [wganvo_L_beta, only_vo_L_beta, simultaneous_L_beta, wganvo_L_p]
  iterations: 1000
  iterations_single: 1000
  lr: 1.0e-4
  beta: 100.0
  checkpoint_every: 250
  log_every: 10
  validation_fraction: 0.0

evaluate:
  batch: 64
  timing_frames: 100
  warmup: 10
  throughput_batch: 256

baselines:
  features: 2000
  ratio: 0.8
  ransac_threshold: 1.0

report:
  title: WGANVO reproduction

tracking:
  experiment: wganvo
  uri: ''
