# WGANVO pipeline parameters: the CPU profile (runs the whole pipeline on the embedded synthetic
# world on 2 cores; README: The default run). Sequence ids are strings: always quote them ('08', not 08).

folds: ['03', '07']          # held-out sequences, one fold each (leave-one-out; a real one: 'r00'); paper: all of 00-10
runs: [wganvo_L_beta, only_vo_L_beta, simultaneous_L_beta, wganvo_L_p]  # <variant>_<loss> per fold
seeds: [0]                   # training seeds: every pretrain and finetune run once per seed (its train.seed)

data:
  source: synthetic          # synthetic | kitti | local (README: data sources)
  sequences: ['00', '01', '02', '03', '04', '05', '06', '07', '08', '09', '10']  # KITTI: 00-21, poses for 00-10
  cameras: [image_0, image_1]  # left, right grey; image_2, image_3 colour (kitti, local)
  max_frames: 0              # only the first N frames of every sequence (0 = all; README: data sources)
  synthetic:                 # the rendered KITTI-format world (data.source: synthetic)
    frames: 300              # per sequence, 10 Hz
    seed: 0
    highway: ['01']          # motorway sequences (21-25 m/s, as KITTI 01); the others drive in town
    # camera and world, calibrated against real KITTI (bench/bench_realism.py; README: data sources)
    exposure: true           # slow auto-exposure drift
    gain: 1.4                # exposure gain (bright sky and walls saturate)
    noise: 1.0               # temporal read noise, std in grey levels
    shot_noise: 0.012        # photon noise, variance per grey level
    fixed_pattern: 0.5       # fixed-pattern noise per pixel (half per column), std in grey levels
    vignetting: 0.2          # corners this much darker
    blur: 0.6                # optical blur, Gaussian sigma in px
    motion_blur: 2.0         # exposure time in ms (motion blur grows with speed); 0 = off
    traffic: 1.0             # moving vehicles, both directions and pulling out; 0 = a static world
    vegetation: 1.0          # amount of trees and hedges
    shadows: 0.8             # darkness of cast shadows
    turn_radius: [12.0, 25.0] # m, the town sequences' sharp turns (KITTI 00-10 turn down to about 6 m: bench/bench_motion.py)
    png_compression: 0       # zlib level 0-9 (0: fastest, about 0.47 MB a frame)
    workers: 0               # rendering processes; 0 = one per core
  kitti:
    base_url: https://s3.eu-central-1.amazonaws.com/avg-kitti/   # the KITTI host, or a mirror
    color: false               # also fetch data_odometry_color.zip (image_2, image_3; about 65 GB)
    retries: 5                 # per request, with exponential backoff; reset whenever bytes arrive
    timeout: 60.0              # seconds a connection may stall
  local:
    root: ''                   # an existing KITTI odometry folder holding sequences/ and poses/

preprocess:
  crop: [500, 375]           # width, height (paper, Sec. 4.1)
  size: [128, 96]            # width, height (paper, Sec. 4.1)
  crop_tolerance: 5          # px a crop may exceed the image (cut to fit; KITTI 04-12 are 370 rows high)
  workers: 0                 # decoding threads; 0 = one per core

mirror:
  paper_translation: false   # true: the paper's eq. 5 (t unchanged; inconsistent with the images)

features:                    # SIFT once per frame of both cameras (data/features), read by triangulate and baselines
  features: 2000
  precise_upscale: true      # OpenCV's unbiased upscale (keypoints 0.25 px off without it)
  workers: 0

triangulate:
  ratio: 0.8
  max_dy: 1.0
  min_depth: 3.0             # m; the ground is >= 6 m away inside the centred crop
  max_depth: 80.0
  max_points: 256
  seed: 0
  workers: 0

pairs:
  strides: [1, 2]            # pairs (i, i+k): k = 2 doubles the data and the range of speeds (paper, Sec. 4.3)

model:
  width: 0.125               # channel and pose-head multiplier; 1.0 = the paper's network
  z_dim: 128                 # generator input (paper, Sec. 3.1)
  dropout: 0.0               # pose-head dropout; paper: 0.5 (too much for the narrow CPU head)
  init_std: 0.02             # weight initialisation std (DCGAN / WGAN-GP)
  layer_norm: element        # critic LayerNorm gain/bias per element (14.63 M params at width 1);
                             # channel: per channel, as the authors' code (14.28 M; the paper profile)

train:                       # (the seed of a run: the top-level seeds)
  device: auto               # auto | cpu | cuda
  batch: 32                  # global batch, split over torchrun processes; paper: 100
  mirrored: true             # train on the mirrored sequences too (paper, Sec. 4.1.1)
  channels_last: true        # NHWC convolutions: faster on the CPU too (docs/performance.md), the same network
  bf16: false                # bf16 autocast of the forward passes
  compile: false             # torch.compile the critic and the generator
  deterministic: true        # PyTorch's deterministic algorithms (cuDNN, cuBLAS on a GPU; the CPU's ops are already)
  fused_adam: true           # Adam's fused kernel: a faster optimiser step (false: the unfused one, other last bits)
  prefetch: 0                # batches gathered ahead in a background thread
  threads: 0                 # torch CPU threads; 0 = torch's default
  processes: 1               # >1: each training stage runs as that many DDP processes (torchrun, gloo)
  portable: false            # true: the same bits on every x86 CPU with AVX2 (README: Reproducibility)
  keep_checkpoints: 2        # newest checkpoints kept per run

pretrain:
  iterations: 40             # generator steps (each after n_critic critic steps); paper: 10k
  n_critic: 5                # critic steps per generator step (WGAN-GP)
  gp_lambda: 10.0            # gradient penalty weight (WGAN-GP)
  lr: 1.0e-4                 # Adam (paper, Sec. 4.3)
  betas: [0.0, 0.9]          # Adam betas (WGAN-GP)
  checkpoint_every: 20
  log_every: 5
  sample_every: 10           # generated pairs as an image grid in MLflow
  samples: 16                # pairs in the grid
  snapshot_every: 10         # generator-only snapshots every N generator steps and at the last, for gan_quality
                             # (0 = none: gan_quality then has nothing to measure)

finetune:
  iterations:                # steps of each run (its own key: changing one reruns only that run)
    wganvo_L_beta: 3200      # pose steps after pretraining; paper: 40k
    only_vo_L_beta: 3200     # pose steps from scratch; paper: 50k
    simultaneous_L_beta: 200 # critic + pose steps, a generator step every n_critic; paper: 50k
    wganvo_L_p: 3200         # paper: 40k
  lr: 1.0e-3                 # Adam, pose regression; paper: 1e-4
  betas: [0.9, 0.999]        # Adam betas of the pose optimiser: the paper names none, the authors'
                             # code uses (0, 0.9) as for the GAN (the paper profile does)
  beta: 100.0                # L_beta's rotation weight (paper, eq. 3)
  init_bias: true            # start t's output bias at the mean training translation
  warmup: 300                # pose steps of linear lr warm-up (at most a quarter of the run)
  lr_decay: true             # linear decay of the pose lr to 0 (paper: constant)
  reverse_pairs: 0.2         # probability of training a pair backwards (j, i); 0 in the paper
  photometric: 0.0           # pose runs: each pair's random tone curve, gain, exposure (0 = off; docs/training.md)
  checkpoint_every: 500
  log_every: 20
  sample_every: 100          # simultaneous runs: generated pairs as an image grid

evaluate:
  batch: 64
  timing_frames: 100
  warmup: 10
  throughput_batch: 256

baselines:
  ratio: 0.8                 # Lowe's ratio test
  ransac_threshold: 1.0      # px, essential-matrix RANSAC (mono) and PnP RANSAC (stereo)
  max_dy: 1.0                # px, stereo matches on the same rectified row
  min_depth: 1.0             # m, stereo points kept for PnP
  max_depth: 80.0            # m
  mirrored: true             # constant motion: average the mirrored training sequences too

cross:                       # also score every trained model on another KITTI-layout folder (off: no sequences)
  root: ''                   # e.g. ../shared/kitti, or a full KITTI odometry folder (relative: to the project)
  sequences: []              # e.g. ['00']: real KITTI 00 for models trained on the synthetic world
  max_frames: 0              # only their first N frames (0: all)

real:                        # real KITTI-layout sequences in training beside data.source's (real 00 is 'r00')
  root: ''                   # e.g. ../shared/kitti ('' = off; relative: to the project)
  sequences: []              # labelled: frames and poses join every fold's training set
  unlabelled: []             # frames only the adversarial training sees (no poses read)
  share: 0.0                 # of each batch's pairs drawn from real sequences (0: uniform over all pairs)

gan_quality:                 # KID and pose plausibility of every pretrain snapshot (README: the GAN's samples)
  pairs: 200                 # generated pairs, and as many real training pairs, a snapshot
  subsets: 10                # KID's subsets, for its spread
  subset_size: 100           # pairs a subset

report:
  title: WGANVO reproduction

tracking:
  experiment: wganvo         # MLflow experiment of every run
  uri: ''                    # '' = sqlite:///<project root>/mlflow.db; MLFLOW_TRACKING_URI overrides
