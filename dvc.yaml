# Each stage lists its data deps first, then its code deps: the files its command imports, written
# by `python -m tests.test_dvc_deps --write` (tests/test_dvc_deps.py checks them); params name the
# keys its code reads (tests/test_dvc_params.py).
stages:
  download:
    # data.source picks synthetic | kitti | local. data/raw is not stored in DVC's cache: the synthetic
    # world re-renders from its seed, KITTI would take twice its 22-65 GB, and a local folder is linked
    # file by file (DVC still hashes the linked files, so it notices when they change).
    # data/.download-cache keeps partial and verified KITTI members across interruptions.
    cmd: wganvo download --params params.yaml --out data/raw --cache data/.download-cache
    deps:
      - stages/__init__.py
      - stages/_common.py
      - stages/download.py
      - wganvo/__init__.py
      - wganvo/config.py
      - wganvo/data/__init__.py
      - wganvo/data/domains.py
      - wganvo/data/download.py
      - wganvo/data/http_range.py
      - wganvo/data/images.py
      - wganvo/data/kitti.py
      - wganvo/data/local.py
      - wganvo/data/real.py
      - wganvo/data/sources.py
      - wganvo/data/synthetic
      - wganvo/data/zipremote.py
      - wganvo/errors.py
      - wganvo/fsutil.py
      - wganvo/geometry/__init__.py
      - wganvo/geometry/mirror.py
      - wganvo/geometry/projection.py
      - wganvo/geometry/quaternion.py
      - wganvo/geometry/se3.py
      - wganvo/progress.py
      - wganvo/runs.py
      - wganvo/runtime.py
      - wganvo/schema.py
      - wganvo/timings.py
    params:
      - data.source
      - data.sequences
      - data.cameras
      - data.max_frames
      - data.synthetic
      - data.kitti
      - data.local
      - real.root
      - real.sequences
      - real.unlabelled
    outs:
      - data/raw:
          cache: false

  preprocess:
    foreach: ${data.sequences}
    do:
      cmd: >-
        wganvo preprocess --raw data/raw --sequence ${item} --out data/frames/${item}.arrow
      deps:
        - data/raw/sequences/${item}/image_0
        - data/raw/sequences/${item}/calib.txt
        - data/raw/poses
        - stages/__init__.py
        - stages/_common.py
        - stages/preprocess.py
        - wganvo/__init__.py
        - wganvo/config.py
        - wganvo/data/__init__.py
        - wganvo/data/domains.py
        - wganvo/data/frames.py
        - wganvo/data/images.py
        - wganvo/data/kitti.py
        - wganvo/data/preprocess.py
        - wganvo/errors.py
        - wganvo/fsutil.py
        - wganvo/geometry/__init__.py
        - wganvo/geometry/mirror.py
        - wganvo/geometry/projection.py
        - wganvo/geometry/quaternion.py
        - wganvo/geometry/se3.py
        - wganvo/progress.py
        - wganvo/runs.py
        - wganvo/runtime.py
        - wganvo/schema.py
        - wganvo/timings.py
      params:
        - preprocess.crop
        - preprocess.size
        - preprocess.crop_tolerance
        - preprocess.workers
      outs:
        - data/frames/${item}.arrow

  mirror:
    foreach: ${data.sequences}
    do:
      cmd: >-
        wganvo mirror --frames data/frames/${item}.arrow --out data/frames/${item}m.arrow
      deps:
        - data/frames/${item}.arrow
        - stages/__init__.py
        - stages/_common.py
        - stages/mirror.py
        - wganvo/__init__.py
        - wganvo/config.py
        - wganvo/data/__init__.py
        - wganvo/data/domains.py
        - wganvo/data/frames.py
        - wganvo/data/mirror.py
        - wganvo/errors.py
        - wganvo/fsutil.py
        - wganvo/geometry/__init__.py
        - wganvo/geometry/mirror.py
        - wganvo/geometry/projection.py
        - wganvo/geometry/quaternion.py
        - wganvo/geometry/se3.py
        - wganvo/runs.py
        - wganvo/schema.py
        - wganvo/timings.py
      params:
        - mirror.paper_translation
      outs:
        - data/frames/${item}m.arrow

  features:
    # SIFT once per frame of both cameras at native resolution, read by triangulate and baselines:
    # whole frames for the folds (the baselines), elsewhere only triangulation's windows of the frames
    # table's crop box (data/keypoints.py; the window needs calib.txt, min_depth and max_dy).
    foreach: ${data.sequences}
    do:
      cmd: >-
        wganvo features --raw data/raw --sequence ${item} --frames data/frames/${item}.arrow
        --out data/features/${item}
      deps:
        - data/raw/sequences/${item}/image_0
        - data/raw/sequences/${item}/image_1
        - data/raw/sequences/${item}/calib.txt
        - data/frames/${item}.arrow
        - stages/__init__.py
        - stages/_common.py
        - stages/features.py
        - wganvo/__init__.py
        - wganvo/config.py
        - wganvo/data/__init__.py
        - wganvo/data/domains.py
        - wganvo/data/features.py
        - wganvo/data/frames.py
        - wganvo/data/images.py
        - wganvo/data/keypoints.py
        - wganvo/data/kitti.py
        - wganvo/data/windows.py
        - wganvo/errors.py
        - wganvo/fsutil.py
        - wganvo/geometry/__init__.py
        - wganvo/geometry/mirror.py
        - wganvo/geometry/projection.py
        - wganvo/geometry/quaternion.py
        - wganvo/geometry/se3.py
        - wganvo/progress.py
        - wganvo/runs.py
        - wganvo/runtime.py
        - wganvo/schema.py
        - wganvo/timings.py
      params:
        - folds  # a fold's tables are whole frames
        - features.features
        - features.precise_upscale
        - features.workers
        - triangulate.min_depth
        - triangulate.max_dy
      outs:
        - data/features/${item}:
            cache: false  # up to 0.27 MB an image (2000 keypoints): not copied into DVC's cache too

  triangulate:
    foreach: ${data.sequences}
    do:
      cmd: >-
        wganvo triangulate --raw data/raw --sequence ${item} --frames data/frames/${item}.arrow
        --features data/features/${item}
        --out data/points/${item}.arrow --out-mirrored data/points/${item}m.arrow
      deps:
        - data/raw/sequences/${item}/calib.txt
        - data/frames/${item}.arrow
        - data/features/${item}
        - stages/__init__.py
        - stages/_common.py
        - stages/triangulate.py
        - wganvo/__init__.py
        - wganvo/config.py
        - wganvo/data/__init__.py
        - wganvo/data/domains.py
        - wganvo/data/features.py
        - wganvo/data/frames.py
        - wganvo/data/images.py
        - wganvo/data/keypoints.py
        - wganvo/data/kitti.py
        - wganvo/data/points.py
        - wganvo/data/triangulate.py
        - wganvo/data/windows.py
        - wganvo/errors.py
        - wganvo/fsutil.py
        - wganvo/geometry/__init__.py
        - wganvo/geometry/mirror.py
        - wganvo/geometry/projection.py
        - wganvo/geometry/quaternion.py
        - wganvo/geometry/se3.py
        - wganvo/progress.py
        - wganvo/runs.py
        - wganvo/runtime.py
        - wganvo/schema.py
        - wganvo/timings.py
      params:
        - triangulate.ratio
        - triangulate.max_dy
        - triangulate.min_depth
        - triangulate.max_depth
        - triangulate.max_points
        - triangulate.seed
        - triangulate.workers
      outs:
        - data/points/${item}.arrow
        - data/points/${item}m.arrow

  real_preprocess:
    # The real folder's labelled sequences (real.root, real.sequences), as sequences rXX of their own
    # (wganvo/data/domains.py: real 00 is r00), linked into data/raw by download: the same commands as the
    # source's sequences. Off (no stages) while real.sequences is empty.
    foreach: ${real.sequences}
    do:
      cmd: >-
        wganvo preprocess --raw data/raw --sequence r${item} --out data/frames/r${item}.arrow
      deps:
        - data/raw/sequences/r${item}/image_0
        - data/raw/sequences/r${item}/calib.txt
        - data/raw/poses
        - stages/__init__.py
        - stages/_common.py
        - stages/preprocess.py
        - wganvo/__init__.py
        - wganvo/config.py
        - wganvo/data/__init__.py
        - wganvo/data/domains.py
        - wganvo/data/frames.py
        - wganvo/data/images.py
        - wganvo/data/kitti.py
        - wganvo/data/preprocess.py
        - wganvo/errors.py
        - wganvo/fsutil.py
        - wganvo/geometry/__init__.py
        - wganvo/geometry/mirror.py
        - wganvo/geometry/projection.py
        - wganvo/geometry/quaternion.py
        - wganvo/geometry/se3.py
        - wganvo/progress.py
        - wganvo/runs.py
        - wganvo/runtime.py
        - wganvo/schema.py
        - wganvo/timings.py
      params:
        - preprocess.crop
        - preprocess.size
        - preprocess.crop_tolerance
        - preprocess.workers
      outs:
        - data/frames/r${item}.arrow

  real_mirror:
    foreach: ${real.sequences}
    do:
      cmd: >-
        wganvo mirror --frames data/frames/r${item}.arrow --out data/frames/r${item}m.arrow
      deps:
        - data/frames/r${item}.arrow
        - stages/__init__.py
        - stages/_common.py
        - stages/mirror.py
        - wganvo/__init__.py
        - wganvo/config.py
        - wganvo/data/__init__.py
        - wganvo/data/domains.py
        - wganvo/data/frames.py
        - wganvo/data/mirror.py
        - wganvo/errors.py
        - wganvo/fsutil.py
        - wganvo/geometry/__init__.py
        - wganvo/geometry/mirror.py
        - wganvo/geometry/projection.py
        - wganvo/geometry/quaternion.py
        - wganvo/geometry/se3.py
        - wganvo/runs.py
        - wganvo/schema.py
        - wganvo/timings.py
      params:
        - mirror.paper_translation
      outs:
        - data/frames/r${item}m.arrow

  real_features:
    foreach: ${real.sequences}
    do:
      cmd: >-
        wganvo features --raw data/raw --sequence r${item} --frames data/frames/r${item}.arrow
        --out data/features/r${item}
      deps:
        - data/raw/sequences/r${item}/image_0
        - data/raw/sequences/r${item}/image_1
        - data/raw/sequences/r${item}/calib.txt
        - data/frames/r${item}.arrow
        - stages/__init__.py
        - stages/_common.py
        - stages/features.py
        - wganvo/__init__.py
        - wganvo/config.py
        - wganvo/data/__init__.py
        - wganvo/data/domains.py
        - wganvo/data/features.py
        - wganvo/data/frames.py
        - wganvo/data/images.py
        - wganvo/data/keypoints.py
        - wganvo/data/kitti.py
        - wganvo/data/windows.py
        - wganvo/errors.py
        - wganvo/fsutil.py
        - wganvo/geometry/__init__.py
        - wganvo/geometry/mirror.py
        - wganvo/geometry/projection.py
        - wganvo/geometry/quaternion.py
        - wganvo/geometry/se3.py
        - wganvo/progress.py
        - wganvo/runs.py
        - wganvo/runtime.py
        - wganvo/schema.py
        - wganvo/timings.py
      params:
        - folds  # a fold's tables are whole frames
        - features.features
        - features.precise_upscale
        - features.workers
        - triangulate.min_depth
        - triangulate.max_dy
      outs:
        - data/features/r${item}:
            cache: false  # up to 0.27 MB an image (2000 keypoints): not copied into DVC's cache too

  real_triangulate:
    # A mono sequence (no image_1 frames: real 02) gives points tables of empty frames, as any mono one.
    foreach: ${real.sequences}
    do:
      cmd: >-
        wganvo triangulate --raw data/raw --sequence r${item} --frames data/frames/r${item}.arrow
        --features data/features/r${item}
        --out data/points/r${item}.arrow --out-mirrored data/points/r${item}m.arrow
      deps:
        - data/raw/sequences/r${item}/calib.txt
        - data/frames/r${item}.arrow
        - data/features/r${item}
        - stages/__init__.py
        - stages/_common.py
        - stages/triangulate.py
        - wganvo/__init__.py
        - wganvo/config.py
        - wganvo/data/__init__.py
        - wganvo/data/domains.py
        - wganvo/data/features.py
        - wganvo/data/frames.py
        - wganvo/data/images.py
        - wganvo/data/keypoints.py
        - wganvo/data/kitti.py
        - wganvo/data/points.py
        - wganvo/data/triangulate.py
        - wganvo/data/windows.py
        - wganvo/errors.py
        - wganvo/fsutil.py
        - wganvo/geometry/__init__.py
        - wganvo/geometry/mirror.py
        - wganvo/geometry/projection.py
        - wganvo/geometry/quaternion.py
        - wganvo/geometry/se3.py
        - wganvo/progress.py
        - wganvo/runs.py
        - wganvo/runtime.py
        - wganvo/schema.py
        - wganvo/timings.py
      params:
        - triangulate.ratio
        - triangulate.max_dy
        - triangulate.min_depth
        - triangulate.max_depth
        - triangulate.max_points
        - triangulate.seed
        - triangulate.workers
      outs:
        - data/points/r${item}.arrow
        - data/points/r${item}m.arrow

  unlabelled_preprocess:
    # real.unlabelled: frames only (no poses in data/raw, none read), for the adversarial training alone.
    foreach: ${real.unlabelled}
    do:
      cmd: >-
        wganvo preprocess --raw data/raw --sequence r${item} --out data/frames/r${item}.arrow
      deps:
        - data/raw/sequences/r${item}/image_0
        - data/raw/sequences/r${item}/calib.txt
        - data/raw/poses
        - stages/__init__.py
        - stages/_common.py
        - stages/preprocess.py
        - wganvo/__init__.py
        - wganvo/config.py
        - wganvo/data/__init__.py
        - wganvo/data/domains.py
        - wganvo/data/frames.py
        - wganvo/data/images.py
        - wganvo/data/kitti.py
        - wganvo/data/preprocess.py
        - wganvo/errors.py
        - wganvo/fsutil.py
        - wganvo/geometry/__init__.py
        - wganvo/geometry/mirror.py
        - wganvo/geometry/projection.py
        - wganvo/geometry/quaternion.py
        - wganvo/geometry/se3.py
        - wganvo/progress.py
        - wganvo/runs.py
        - wganvo/runtime.py
        - wganvo/schema.py
        - wganvo/timings.py
      params:
        - preprocess.crop
        - preprocess.size
        - preprocess.crop_tolerance
        - preprocess.workers
      outs:
        - data/frames/r${item}.arrow

  unlabelled_mirror:
    foreach: ${real.unlabelled}
    do:
      cmd: >-
        wganvo mirror --frames data/frames/r${item}.arrow --out data/frames/r${item}m.arrow
      deps:
        - data/frames/r${item}.arrow
        - stages/__init__.py
        - stages/_common.py
        - stages/mirror.py
        - wganvo/__init__.py
        - wganvo/config.py
        - wganvo/data/__init__.py
        - wganvo/data/domains.py
        - wganvo/data/frames.py
        - wganvo/data/mirror.py
        - wganvo/errors.py
        - wganvo/fsutil.py
        - wganvo/geometry/__init__.py
        - wganvo/geometry/mirror.py
        - wganvo/geometry/projection.py
        - wganvo/geometry/quaternion.py
        - wganvo/geometry/se3.py
        - wganvo/runs.py
        - wganvo/schema.py
        - wganvo/timings.py
      params:
        - mirror.paper_translation
      outs:
        - data/frames/r${item}m.arrow

  pretrain:
    # WGAN-GP of each held-out fold (WGANVO's first phase) on every other sequence and its mirror,
    # once per training seed (`seeds`: the seed is the stage's command line, not a param, so adding a
    # seed adds stages and changes none).
    # data/frames as a whole is a dependency (a foreach cannot list "all but ${item}"); the stage
    # never opens the held-out table. Checkpoints persist across runs, so a killed `dvc repro`
    # resumes where it stopped; a second `dvc repro` trains nothing.
    matrix:
      fold: ${folds}
      seed: ${seeds}
    cmd: >-
      wganvo pretrain --params params.yaml --fold ${item.fold} --seed ${item.seed} --frames data/frames
      --model models/pretrain/${item.fold}/s${item.seed}/gan.pt
      --checkpoints models/pretrain/${item.fold}/s${item.seed}/checkpoints
      --samples models/pretrain/${item.fold}/s${item.seed}/samples.png
      --curves models/pretrain/${item.fold}/s${item.seed}/curves
      --snapshots models/pretrain/${item.fold}/s${item.seed}/snapshots
      --run-info models/pretrain/${item.fold}/s${item.seed}/mlflow_run.json
    deps:
      - data/frames
      - stages/__init__.py
      - stages/_common.py
      - stages/_training.py
      - stages/pretrain.py
      - wganvo/__init__.py
      - wganvo/config.py
      - wganvo/data/__init__.py
      - wganvo/data/domains.py
      - wganvo/data/frames.py
      - wganvo/data/identity.py
      - wganvo/data/pairs.py
      - wganvo/data/points.py
      - wganvo/device.py
      - wganvo/errors.py
      - wganvo/fsutil.py
      - wganvo/geometry
      - wganvo/models
      - wganvo/progress.py
      - wganvo/runs.py
      - wganvo/runtime.py
      - wganvo/schema.py
      - wganvo/timings.py
      - wganvo/tracking.py
      - wganvo/training
    params:
      - data.sequences
      - pairs.strides
      - model
      - train
      - pretrain
      - tracking
      - real  # the pools (sequences, unlabelled) and the batch share
    outs:
      - models/pretrain/${item.fold}/s${item.seed}/gan.pt
      - models/pretrain/${item.fold}/s${item.seed}/samples.png
      - models/pretrain/${item.fold}/s${item.seed}/mlflow_run.json
      - models/pretrain/${item.fold}/s${item.seed}/checkpoints:
          persist: true
      - models/pretrain/${item.fold}/s${item.seed}/snapshots:
          persist: true  # like the checkpoints: a resumed run keeps the snapshots it wrote before its kill
    plots:
      - models/pretrain/${item.fold}/s${item.seed}/curves:
          cache: false
          x: step
          y: value

  finetune:
    # One pose run per fold x run (<variant>_<loss>). A matrix gives every run the same deps, so the
    # only_vo and simultaneous runs also list the fold's gan.pt (they do not read it) and the
    # points (only L_p runs read them).
    matrix:
      fold: ${folds}
      run: ${runs}
      seed: ${seeds}
    cmd: >-
      wganvo finetune --params params.yaml --fold ${item.fold} --run ${item.run} --seed ${item.seed}
      --frames data/frames --points data/points --pretrained models/pretrain/${item.fold}/s${item.seed}/gan.pt
      --model models/finetune/${item.fold}/${item.run}/s${item.seed}/model.pt
      --run-info models/finetune/${item.fold}/${item.run}/s${item.seed}/mlflow_run.json
      --checkpoints models/finetune/${item.fold}/${item.run}/s${item.seed}/checkpoints
      --curves models/finetune/${item.fold}/${item.run}/s${item.seed}/curves
    deps:
      - data/frames
      - data/points
      - models/pretrain/${item.fold}/s${item.seed}/gan.pt
      - stages/__init__.py
      - stages/_common.py
      - stages/_training.py
      - stages/finetune.py
      - wganvo/__init__.py
      - wganvo/config.py
      - wganvo/data/__init__.py
      - wganvo/data/domains.py
      - wganvo/data/frames.py
      - wganvo/data/identity.py
      - wganvo/data/pairs.py
      - wganvo/data/points.py
      - wganvo/device.py
      - wganvo/errors.py
      - wganvo/fsutil.py
      - wganvo/geometry
      - wganvo/models
      - wganvo/progress.py
      - wganvo/runs.py
      - wganvo/runtime.py
      - wganvo/schema.py
      - wganvo/timings.py
      - wganvo/tracking.py
      - wganvo/training
    params:
      - data.sequences
      - pairs.strides
      - model
      - train
      - pretrain.n_critic
      - pretrain.gp_lambda
      - pretrain.lr
      - pretrain.betas
      - pretrain.samples
      - finetune.iterations.${item.run}
      - finetune.lr
      - finetune.betas
      - finetune.beta
      - finetune.init_bias
      - finetune.warmup
      - finetune.lr_decay
      - finetune.reverse_pairs
      - finetune.photometric
      - finetune.checkpoint_every
      - finetune.log_every
      - finetune.sample_every
      - tracking
      - real  # the pools (simultaneous_L_beta's critic sees real.unlabelled) and the batch share
    outs:
      - models/finetune/${item.fold}/${item.run}/s${item.seed}/model.pt
      - models/finetune/${item.fold}/${item.run}/s${item.seed}/mlflow_run.json
      - models/finetune/${item.fold}/${item.run}/s${item.seed}/checkpoints:
          persist: true
    plots:
      - models/finetune/${item.fold}/${item.run}/s${item.seed}/curves:
          cache: false
          x: step
          y: value

  gan_quality:
    # The GAN phase measured: KID of every generator snapshot of a pretrain run vs the fold's real
    # training pairs, on the frozen critic trunk of the Only-VO model of the same fold and seed (so
    # only_vo_L_beta must be in runs), and the motion its pose head reads from generated pairs.
    # Logged into the pretrain's MLflow run at each snapshot's generator step.
    matrix:
      fold: ${folds}
      seed: ${seeds}
    cmd: >-
      wganvo gan-quality --params params.yaml --fold ${item.fold} --seed ${item.seed} --frames data/frames
      --snapshots models/pretrain/${item.fold}/s${item.seed}/snapshots
      --yardstick models/finetune/${item.fold}/only_vo_L_beta/s${item.seed}/model.pt
      --mlflow-run models/pretrain/${item.fold}/s${item.seed}/mlflow_run.json
      --out models/pretrain/${item.fold}/s${item.seed}/quality.json
      --curves models/pretrain/${item.fold}/s${item.seed}/quality
      --figure models/pretrain/${item.fold}/s${item.seed}/quality.png
    deps:
      - data/frames
      - models/pretrain/${item.fold}/s${item.seed}/snapshots
      - models/pretrain/${item.fold}/s${item.seed}/mlflow_run.json
      - models/finetune/${item.fold}/only_vo_L_beta/s${item.seed}/model.pt
      - stages/__init__.py
      - stages/_common.py
      - stages/gan_quality.py
      - wganvo/__init__.py
      - wganvo/config.py
      - wganvo/data/__init__.py
      - wganvo/data/domains.py
      - wganvo/data/frames.py
      - wganvo/data/identity.py
      - wganvo/data/pairs.py
      - wganvo/data/points.py
      - wganvo/device.py
      - wganvo/errors.py
      - wganvo/evaluation/__init__.py
      - wganvo/evaluation/alignment.py
      - wganvo/evaluation/kid.py
      - wganvo/evaluation/kitti_metric.py
      - wganvo/evaluation/plausibility.py
      - wganvo/evaluation/plots.py
      - wganvo/evaluation/quality.py
      - wganvo/fsutil.py
      - wganvo/geometry
      - wganvo/models/__init__.py
      - wganvo/models/critic.py
      - wganvo/models/export.py
      - wganvo/models/generator.py
      - wganvo/models/layers.py
      - wganvo/models/snapshots.py
      - wganvo/runs.py
      - wganvo/runtime.py
      - wganvo/schema.py
      - wganvo/timings.py
      - wganvo/tracking.py
      - wganvo/training/__init__.py
      - wganvo/training/job.py
    params:
      - runs
      - data.sequences
      - pairs.strides
      - train.mirrored
      - train.device
      - train.portable
      - train.threads
      - real.sequences
      - real.unlabelled
      - gan_quality
      - tracking
    outs:
      - models/pretrain/${item.fold}/s${item.seed}/quality.png
    metrics:
      - models/pretrain/${item.fold}/s${item.seed}/quality.json:
          cache: false
    plots:
      - models/pretrain/${item.fold}/s${item.seed}/quality:
          cache: false
          x: step
          y: value

  evaluate:
    # One evaluation per held-out fold and finetune run: the trajectory of the whole held-out
    # sequence, its KITTI scores (unaligned and Sim(3)), per-frame timings and plots, also logged
    # into the run's MLflow run (named by mlflow_run.json).
    matrix:
      fold: ${folds}
      run: ${runs}
      seed: ${seeds}
    cmd: >-
      wganvo evaluate --model models/finetune/${item.fold}/${item.run}/s${item.seed}/model.pt
      --mlflow-run models/finetune/${item.fold}/${item.run}/s${item.seed}/mlflow_run.json
      --frames data/frames/${item.fold}.arrow --fold ${item.fold} --run ${item.run} --seed ${item.seed}
      --out eval/${item.fold}/${item.run}/s${item.seed}
    deps:
      - models/finetune/${item.fold}/${item.run}/s${item.seed}/model.pt
      - models/finetune/${item.fold}/${item.run}/s${item.seed}/mlflow_run.json
      - data/frames/${item.fold}.arrow
      - stages/__init__.py
      - stages/_common.py
      - stages/evaluate.py
      - wganvo/__init__.py
      - wganvo/config.py
      - wganvo/data/__init__.py
      - wganvo/data/domains.py
      - wganvo/data/frames.py
      - wganvo/data/identity.py
      - wganvo/data/kitti.py
      - wganvo/data/points.py
      - wganvo/device.py
      - wganvo/errors.py
      - wganvo/evaluation/__init__.py
      - wganvo/evaluation/alignment.py
      - wganvo/evaluation/evaluate.py
      - wganvo/evaluation/kitti_metric.py
      - wganvo/evaluation/plots.py
      - wganvo/evaluation/record.py
      - wganvo/evaluation/scoring.py
      - wganvo/fsutil.py
      - wganvo/geometry
      - wganvo/layout.py
      - wganvo/models/__init__.py
      - wganvo/models/critic.py
      - wganvo/models/export.py
      - wganvo/models/generator.py
      - wganvo/models/layers.py
      - wganvo/progress.py
      - wganvo/runs.py
      - wganvo/runtime.py
      - wganvo/schema.py
      - wganvo/timings.py
      - wganvo/tracking.py
    params:
      - evaluate
      - train.device
      - train.portable
      - train.threads
      - tracking
    outs:
      - eval/${item.fold}/${item.run}/s${item.seed}/trajectory.txt
      - eval/${item.fold}/${item.run}/s${item.seed}/timings.json
      - eval/${item.fold}/${item.run}/s${item.seed}/info.json
    metrics:
      - eval/${item.fold}/${item.run}/s${item.seed}/metrics.json:
          cache: false
    plots:
      - eval/${item.fold}/${item.run}/s${item.seed}/plots:
          cache: false
      - eval/${item.fold}/${item.run}/s${item.seed}/series/trajectory.csv:
          cache: false
          template: scatter
          x: x
          y: z
          title: ${item.fold} ${item.run} s${item.seed}, top-down trajectory (m)
      - eval/${item.fold}/${item.run}/s${item.seed}/series/t_rel_by_length.csv:
          cache: false
          x: length
          y: t_rel
          title: ${item.fold} ${item.run} s${item.seed}, translation error (%) by segment length (m)
      - eval/${item.fold}/${item.run}/s${item.seed}/series/r_rel_by_length.csv:
          cache: false
          x: length
          y: r_rel
          title: ${item.fold} ${item.run} s${item.seed}, rotation error (deg/100m) by segment length (m)

  baselines:
    # Constant motion (mean motion of the fold's training tables), classical monocular VO (reported
    # Sim(3)-aligned) and classical stereo VO on the held-out sequence at native resolution.
    foreach: ${folds}
    do:
      cmd: >-
        wganvo baselines --raw data/raw --frames data/frames --features data/features/${item} --fold ${item}
        --out eval/${item}/baselines
      deps:
        - data/raw/sequences/${item}/calib.txt
        - data/raw/poses/${item}.txt
        - data/frames
        - data/features/${item}
        - stages/__init__.py
        - stages/_common.py
        - stages/baselines.py
        - wganvo/__init__.py
        - wganvo/config.py
        - wganvo/data/__init__.py
        - wganvo/data/domains.py
        - wganvo/data/features.py
        - wganvo/data/frames.py
        - wganvo/data/images.py
        - wganvo/data/keypoints.py
        - wganvo/data/kitti.py
        - wganvo/data/pairs.py
        - wganvo/data/points.py
        - wganvo/data/windows.py
        - wganvo/errors.py
        - wganvo/evaluation/__init__.py
        - wganvo/evaluation/alignment.py
        - wganvo/evaluation/baselines
        - wganvo/evaluation/kitti_metric.py
        - wganvo/evaluation/plots.py
        - wganvo/evaluation/record.py
        - wganvo/evaluation/scoring.py
        - wganvo/fsutil.py
        - wganvo/geometry/__init__.py
        - wganvo/geometry/mirror.py
        - wganvo/geometry/projection.py
        - wganvo/geometry/quaternion.py
        - wganvo/geometry/se3.py
        - wganvo/layout.py
        - wganvo/progress.py
        - wganvo/runs.py
        - wganvo/runtime.py
        - wganvo/schema.py
        - wganvo/timings.py
        - wganvo/tracking.py
      params:
        - data.sequences
        - real.sequences
        - features
        - baselines
        - tracking
      outs:
        - eval/${item}/baselines/trajectories
        - eval/${item}/baselines/timings.json
        - eval/${item}/baselines/info.json
        - eval/${item}/baselines/ground_truth.txt
      metrics:
        - eval/${item}/baselines/metrics.json:
            cache: false
      plots:
        - eval/${item}/baselines/plots:
            cache: false
        - eval/${item}/baselines/series:
            cache: false
            template: scatter
            x: x
            y: z

  cross_data:
    # Off unless cross.sequences lists some: a sequence of a second KITTI-layout folder (cross.root,
    # say real KITTI), linked and preprocessed as the training data is, for "trained on X, tested on Y".
    foreach: ${cross.sequences}
    do:
      cmd: >-
        wganvo cross-data --params params.yaml --sequence ${item} --raw data/cross/raw/${item}
        --out data/cross/frames/${item}.arrow
      deps:
        - stages/__init__.py
        - stages/_common.py
        - stages/cross_data.py
        - wganvo/__init__.py
        - wganvo/config.py
        - wganvo/data/__init__.py
        - wganvo/data/cross.py
        - wganvo/data/domains.py
        - wganvo/data/frames.py
        - wganvo/data/images.py
        - wganvo/data/kitti.py
        - wganvo/data/local.py
        - wganvo/data/preprocess.py
        - wganvo/errors.py
        - wganvo/fsutil.py
        - wganvo/geometry/__init__.py
        - wganvo/geometry/mirror.py
        - wganvo/geometry/projection.py
        - wganvo/geometry/quaternion.py
        - wganvo/geometry/se3.py
        - wganvo/progress.py
        - wganvo/runs.py
        - wganvo/runtime.py
        - wganvo/schema.py
        - wganvo/timings.py
      params:
        - cross
        - preprocess
      outs:
        - data/cross/raw/${item}:
            cache: false
        - data/cross/frames/${item}.arrow

  cross_evaluate:
    # Every fold's every model scored on every cross sequence, exactly as evaluate scores the held-out one.
    matrix:
      fold: ${folds}
      run: ${runs}
      seed: ${seeds}
      seq: ${cross.sequences}
    cmd: >-
      wganvo evaluate --model models/finetune/${item.fold}/${item.run}/s${item.seed}/model.pt
      --mlflow-run models/finetune/${item.fold}/${item.run}/s${item.seed}/mlflow_run.json
      --frames data/cross/frames/${item.seq}.arrow --fold ${item.fold} --run ${item.run} --seed ${item.seed} --cross ${item.seq}
      --out eval/${item.fold}/${item.run}/s${item.seed}/cross/${item.seq}
    deps:
      - models/finetune/${item.fold}/${item.run}/s${item.seed}/model.pt
      - models/finetune/${item.fold}/${item.run}/s${item.seed}/mlflow_run.json
      - data/cross/frames/${item.seq}.arrow
      - stages/__init__.py
      - stages/_common.py
      - stages/evaluate.py
      - wganvo/__init__.py
      - wganvo/config.py
      - wganvo/data/__init__.py
      - wganvo/data/domains.py
      - wganvo/data/frames.py
      - wganvo/data/identity.py
      - wganvo/data/kitti.py
      - wganvo/data/points.py
      - wganvo/device.py
      - wganvo/errors.py
      - wganvo/evaluation/__init__.py
      - wganvo/evaluation/alignment.py
      - wganvo/evaluation/evaluate.py
      - wganvo/evaluation/kitti_metric.py
      - wganvo/evaluation/plots.py
      - wganvo/evaluation/record.py
      - wganvo/evaluation/scoring.py
      - wganvo/fsutil.py
      - wganvo/geometry
      - wganvo/layout.py
      - wganvo/models/__init__.py
      - wganvo/models/critic.py
      - wganvo/models/export.py
      - wganvo/models/generator.py
      - wganvo/models/layers.py
      - wganvo/progress.py
      - wganvo/runs.py
      - wganvo/runtime.py
      - wganvo/schema.py
      - wganvo/timings.py
      - wganvo/tracking.py
    params:
      - evaluate
      - train.device
      - train.portable
      - train.threads
      - tracking
    outs:
      - eval/${item.fold}/${item.run}/s${item.seed}/cross/${item.seq}/trajectory.txt
      - eval/${item.fold}/${item.run}/s${item.seed}/cross/${item.seq}/timings.json
      - eval/${item.fold}/${item.run}/s${item.seed}/cross/${item.seq}/info.json
      - eval/${item.fold}/${item.run}/s${item.seed}/cross/${item.seq}/plots
      - eval/${item.fold}/${item.run}/s${item.seed}/cross/${item.seq}/series
    metrics:
      - eval/${item.fold}/${item.run}/s${item.seed}/cross/${item.seq}/metrics.json:
          cache: false

  cross_baselines:
    # The baselines on the same cross sequences: constant motion of the fold's training tables,
    # classical mono and stereo VO on the cross folder's native images (SIFT detected here, as
    # params' features section says: the cross sequences have no features stage).
    matrix:
      fold: ${folds}
      seq: ${cross.sequences}
    cmd: >-
      wganvo baselines --raw data/cross/raw/${item.seq} --frames data/frames --fold ${item.fold}
      --sequence ${item.seq} --out eval/${item.fold}/baselines/cross/${item.seq}
    deps:
      - data/cross/raw/${item.seq}
      - data/frames
      - stages/__init__.py
      - stages/_common.py
      - stages/baselines.py
      - wganvo/__init__.py
      - wganvo/config.py
      - wganvo/data/__init__.py
      - wganvo/data/domains.py
      - wganvo/data/features.py
      - wganvo/data/frames.py
      - wganvo/data/images.py
      - wganvo/data/keypoints.py
      - wganvo/data/kitti.py
      - wganvo/data/pairs.py
      - wganvo/data/points.py
      - wganvo/data/windows.py
      - wganvo/errors.py
      - wganvo/evaluation/__init__.py
      - wganvo/evaluation/alignment.py
      - wganvo/evaluation/baselines
      - wganvo/evaluation/kitti_metric.py
      - wganvo/evaluation/plots.py
      - wganvo/evaluation/record.py
      - wganvo/evaluation/scoring.py
      - wganvo/fsutil.py
      - wganvo/geometry/__init__.py
      - wganvo/geometry/mirror.py
      - wganvo/geometry/projection.py
      - wganvo/geometry/quaternion.py
      - wganvo/geometry/se3.py
      - wganvo/layout.py
      - wganvo/progress.py
      - wganvo/runs.py
      - wganvo/runtime.py
      - wganvo/schema.py
      - wganvo/timings.py
      - wganvo/tracking.py
    params:
      - data.sequences
      - real.sequences
      - features
      - baselines
      - tracking
    outs:
      - eval/${item.fold}/baselines/cross/${item.seq}/trajectories
      - eval/${item.fold}/baselines/cross/${item.seq}/timings.json
      - eval/${item.fold}/baselines/cross/${item.seq}/info.json
      - eval/${item.fold}/baselines/cross/${item.seq}/ground_truth.txt
      - eval/${item.fold}/baselines/cross/${item.seq}/plots
      - eval/${item.fold}/baselines/cross/${item.seq}/series
    metrics:
      - eval/${item.fold}/baselines/cross/${item.seq}/metrics.json:
          cache: false

  report:
    # The paper's Tables 2-4 and figures from every evaluation; summary.json is the headline metric.
    cmd: wganvo report --eval eval --gt data/raw/poses --models models --out reports
    deps:
      - eval
      - data/raw/poses
      - models/pretrain
      - models/finetune
      - stages/__init__.py
      - stages/_common.py
      - stages/report.py
      - wganvo/__init__.py
      - wganvo/config.py
      - wganvo/data/__init__.py
      - wganvo/data/domains.py
      - wganvo/data/features.py
      - wganvo/data/frames.py
      - wganvo/data/images.py
      - wganvo/data/keypoints.py
      - wganvo/data/kitti.py
      - wganvo/data/windows.py
      - wganvo/errors.py
      - wganvo/evaluation/__init__.py
      - wganvo/evaluation/alignment.py
      - wganvo/evaluation/baselines/__init__.py
      - wganvo/evaluation/baselines/constant_motion.py
      - wganvo/evaluation/baselines/mono.py
      - wganvo/evaluation/baselines/sequence.py
      - wganvo/evaluation/baselines/stereo.py
      - wganvo/evaluation/collect.py
      - wganvo/evaluation/history.py
      - wganvo/evaluation/kitti_metric.py
      - wganvo/evaluation/paper_results.py
      - wganvo/evaluation/plots.py
      - wganvo/evaluation/record.py
      - wganvo/evaluation/report.py
      - wganvo/evaluation/report_figures.py
      - wganvo/evaluation/seed_figures.py
      - wganvo/evaluation/stats.py
      - wganvo/evaluation/tables.py
      - wganvo/fsutil.py
      - wganvo/geometry
      - wganvo/layout.py
      - wganvo/models/__init__.py
      - wganvo/models/critic.py
      - wganvo/models/export.py
      - wganvo/models/generator.py
      - wganvo/models/layers.py
      - wganvo/progress.py
      - wganvo/runs.py
      - wganvo/runtime.py
      - wganvo/schema.py
      - wganvo/timings.py
      - wganvo/tracking.py
    params:
      - folds
      - runs
      - seeds
      - data.source
      - report
      - cross.root
      - cross.sequences
      - tracking
    outs:
      - reports/report.md
      - reports/report.html
      - reports/claim.json
      - reports/figures
    metrics:
      - reports/summary.json:
          cache: false
