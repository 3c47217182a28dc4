stages:
  download:
    # data.source picks synthetic | kitti | local. data/raw is not stored in DVC's cache: the synthetic
    # world re-renders from its seed, KITTI would take twice its 22-65 GB, and a local folder is linked
    # file by file (DVC still hashes the linked files, so it notices when they change).
    # data/.download-cache keeps partial and verified KITTI members across interruptions.
    cmd: wganvo download --params params.yaml --out data/raw --cache data/.download-cache
    deps:
      - stages/download.py
      - wganvo/data/sources.py
      - wganvo/data/download.py
      - wganvo/data/zipremote.py
      - wganvo/data/http_range.py
      - wganvo/data/local.py
      - wganvo/data/kitti.py
      - wganvo/data/synthetic
      - wganvo/geometry/se3.py
    params:
      - data.source
      - data.sequences
      - data.cameras
      - data.max_frames
      - data.synthetic
      - data.kitti
      - data.local
    outs:
      - data/raw:
          cache: false

  preprocess:
    foreach: ${data.sequences}
    do:
      cmd: >-
        wganvo preprocess --raw data/raw --sequence ${item} --out data/frames/${item}.arrow
      deps:
        - stages/preprocess.py
        - wganvo/data/preprocess.py
        - wganvo/data/images.py
        - wganvo/data/frames.py
        - wganvo/data/kitti.py
        - wganvo/geometry/projection.py
        - wganvo/geometry/se3.py
        - data/raw/sequences/${item}/image_0
        - data/raw/sequences/${item}/calib.txt
        - data/raw/poses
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
        - stages/mirror.py
        - wganvo/data/mirror.py
        - wganvo/data/frames.py
        - wganvo/geometry/mirror.py
        - wganvo/geometry/se3.py
        - data/frames/${item}.arrow
      params:
        - mirror.paper_translation
      outs:
        - data/frames/${item}m.arrow

  triangulate:
    foreach: ${data.sequences}
    do:
      cmd: >-
        wganvo triangulate --raw data/raw --sequence ${item} --frames data/frames/${item}.arrow
        --out data/points/${item}.arrow --out-mirrored data/points/${item}m.arrow
      deps:
        - stages/triangulate.py
        - wganvo/data/triangulate.py
        - wganvo/data/points.py
        - wganvo/data/images.py
        - wganvo/data/frames.py
        - wganvo/data/kitti.py
        - wganvo/geometry/mirror.py
        - data/raw/sequences/${item}/image_0
        - data/raw/sequences/${item}/image_1
        - data/raw/sequences/${item}/calib.txt
        - data/frames/${item}.arrow
      params:
        - triangulate.features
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

  pretrain:
    # WGAN-GP of each held-out fold (WGANVO's first phase) on every other sequence and its mirror.
    # data/frames as a whole is a dependency (a foreach cannot list "all but ${item}"); the stage
    # never opens the held-out table. Checkpoints persist across runs, so a killed `dvc repro`
    # resumes where it stopped; a second `dvc repro` trains nothing.
    foreach: ${train.folds}
    do:
      cmd: >-
        wganvo pretrain --params params.yaml --fold ${item} --frames data/frames
        --model models/pretrain/${item}/gan.pt --checkpoints models/pretrain/${item}/checkpoints
        --samples models/pretrain/${item}/samples.png
      deps:
        - stages/pretrain.py
        - stages/_training.py
        - wganvo/training
        - wganvo/models
        - wganvo/tracking.py
        - wganvo/data/pairs.py
        - wganvo/data/frames.py
        - wganvo/geometry
        - data/frames
      params:
        - data.sequences
        - pairs.strides
        - model
        - train.seed
        - train.device
        - train.batch
        - train.mirrored
        - train.channels_last
        - train.bf16
        - train.compile
        - train.prefetch
        - train.threads
        - train.keep_checkpoints
        - pretrain
        - tracking
      outs:
        - models/pretrain/${item}/gan.pt
        - models/pretrain/${item}/samples.png
        - models/pretrain/${item}/checkpoints:
            persist: true

  finetune:
    # One pose run per fold x run (<variant>_<loss>). A matrix gives every run the same deps, so the
    # only_vo and simultaneous runs also list the fold's gan.pt (they do not read it) and the
    # points (only L_p runs read them).
    matrix:
      fold: ${train.folds}
      run: ${finetune.runs}
    cmd: >-
      wganvo finetune --params params.yaml --fold ${item.fold} --run ${item.run}
      --frames data/frames --points data/points --pretrained models/pretrain/${item.fold}/gan.pt
      --model models/finetune/${item.fold}/${item.run}/model.pt
      --run-info models/finetune/${item.fold}/${item.run}/mlflow_run.json
      --checkpoints models/finetune/${item.fold}/${item.run}/checkpoints
    deps:
      - stages/finetune.py
      - stages/_training.py
      - wganvo/training
      - wganvo/models
      - wganvo/tracking.py
      - wganvo/data/pairs.py
      - wganvo/data/frames.py
      - wganvo/data/points.py
      - wganvo/geometry
      - data/frames
      - data/points
      - models/pretrain/${item.fold}/gan.pt
    params:
      - data.sequences
      - pairs.strides
      - model
      - train.seed
      - train.device
      - train.batch
      - train.mirrored
      - train.channels_last
      - train.bf16
      - train.compile
      - train.prefetch
      - train.threads
      - train.keep_checkpoints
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
      - finetune.checkpoint_every
      - finetune.log_every
      - finetune.sample_every
      - tracking
    outs:
      - models/finetune/${item.fold}/${item.run}/model.pt
      - models/finetune/${item.fold}/${item.run}/mlflow_run.json
      - models/finetune/${item.fold}/${item.run}/checkpoints:
          persist: true

  evaluate:
    # One evaluation per held-out fold and finetune run: the trajectory of the whole held-out
    # sequence, its KITTI scores (unaligned and Sim(3)), per-frame timings and plots, also logged
    # into the run's MLflow run (named by mlflow_run.json).
    matrix:
      fold: ${train.folds}
      run: ${finetune.runs}
    cmd: >-
      wganvo evaluate --model models/finetune/${item.fold}/${item.run}/model.pt
      --mlflow-run models/finetune/${item.fold}/${item.run}/mlflow_run.json
      --frames data/frames/${item.fold}.arrow --fold ${item.fold} --run ${item.run}
      --out eval/${item.fold}/${item.run}
    deps:
      - stages/evaluate.py
      - wganvo/evaluation/evaluate.py
      - wganvo/evaluation/scoring.py
      - wganvo/evaluation/record.py
      - wganvo/evaluation/kitti_metric.py
      - wganvo/evaluation/alignment.py
      - wganvo/evaluation/plots.py
      - wganvo/tracking.py
      - wganvo/models
      - wganvo/training/checkpoint.py
      - wganvo/training/device.py
      - wganvo/data/frames.py
      - wganvo/data/kitti.py
      - wganvo/geometry
      - models/finetune/${item.fold}/${item.run}/model.pt
      - models/finetune/${item.fold}/${item.run}/mlflow_run.json
      - data/frames/${item.fold}.arrow
    params:
      - evaluate.batch
      - evaluate.timing_frames
      - evaluate.warmup
      - evaluate.throughput_batch
      - train.device
      - tracking.uri
      - tracking.experiment
    outs:
      - eval/${item.fold}/${item.run}/trajectory.txt
      - eval/${item.fold}/${item.run}/timings.json
    metrics:
      - eval/${item.fold}/${item.run}/metrics.json:
          cache: false
    plots:
      - eval/${item.fold}/${item.run}/plots:
          cache: false

  baselines:
    # Constant motion (mean motion of the fold's training tables), classical monocular VO (reported
    # Sim(3)-aligned) and classical stereo VO on the held-out sequence at native resolution.
    foreach: ${train.folds}
    do:
      cmd: >-
        wganvo baselines --raw data/raw --frames data/frames --fold ${item} --out eval/${item}/baselines
      deps:
        - stages/baselines.py
        - wganvo/evaluation/baselines
        - wganvo/evaluation/scoring.py
        - wganvo/evaluation/record.py
        - wganvo/evaluation/kitti_metric.py
        - wganvo/evaluation/alignment.py
        - wganvo/evaluation/plots.py
        - wganvo/tracking.py
        - wganvo/data/frames.py
        - wganvo/data/kitti.py
        - wganvo/geometry
        - data/raw/sequences/${item}/image_0
        - data/raw/sequences/${item}/image_1
        - data/raw/sequences/${item}/calib.txt
        - data/raw/poses/${item}.txt
        - data/frames
      params:
        - data.sequences
        - baselines.features
        - baselines.ratio
        - baselines.ransac_threshold
        - baselines.max_dy
        - baselines.min_depth
        - baselines.max_depth
        - baselines.mirrored
        - tracking.uri
        - tracking.experiment
      outs:
        - eval/${item}/baselines/trajectories
        - eval/${item}/baselines/timings.json
      metrics:
        - eval/${item}/baselines/metrics.json:
            cache: false
      plots:
        - eval/${item}/baselines/plots:
            cache: false

  report:
    # The paper's Tables 2-4 and figures from every evaluation; summary.json is the headline metric.
    cmd: wganvo report --eval eval --gt data/raw/poses --models models --out reports
    deps:
      - stages/report.py
      - wganvo/evaluation/report.py
      - wganvo/evaluation/report_figures.py
      - wganvo/evaluation/tables.py
      - wganvo/evaluation/collect.py
      - wganvo/evaluation/history.py
      - wganvo/evaluation/paper_results.py
      - wganvo/evaluation/baselines/sequence.py
      - wganvo/evaluation/scoring.py
      - wganvo/evaluation/record.py
      - wganvo/evaluation/kitti_metric.py
      - wganvo/evaluation/alignment.py
      - wganvo/evaluation/plots.py
      - wganvo/tracking.py
      - wganvo/models
      - wganvo/data/kitti.py
      - eval
      - data/raw/poses
      - models/pretrain
      - models/finetune
    params:
      - train.folds
      - finetune.runs
      - data.source
      - report.title
      - tracking.uri
      - tracking.experiment
    outs:
      - reports/report.md
      - reports/report.html
      - reports/figures
    metrics:
      - reports/summary.json:
          cache: false
