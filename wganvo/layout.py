"""Where the pipeline's stages write: the one spelling of the output tree.

dvc.yaml passes these paths to the commands (tests/test_layout.py checks that its outs, metrics
and plots are exactly `stage_outputs`); the code that reads one stage's outputs in another (the
report collecting the evaluations, the training curves found through the models folder) names
them through this module.

    data/raw/                                          download
    data/frames/XX.arrow, data/frames/XXm.arrow        preprocess, mirror
    data/points/XX.arrow, data/points/XXm.arrow        triangulate
    data/cross/raw/YY/, data/cross/frames/YY.arrow     cross_data
    (the real folder's sequences as rXX: data/frames/rXX.arrow, ...: real_* and unlabelled_* stages)
    models/pretrain/XX/sN/{gan.pt, samples.png, mlflow_run.json, checkpoints/, curves/,
                           snapshots/}                                                 pretrain
    models/pretrain/XX/sN/{quality.json, quality.png, quality/}                        gan_quality
    models/finetune/XX/<run>/sN/{model.pt, mlflow_run.json, checkpoints/, curves/}      finetune
    eval/XX/<run>/sN[/cross/YY]/{trajectory.txt, metrics.json, info.json, timings.json,
                                 plots/, series/}                                       evaluate
    eval/XX/baselines[/cross/YY]/{trajectories/<method>.txt, ground_truth.txt, metrics.json,
                                  info.json, timings.json, plots/, series/}             baselines
    reports/{report.md, report.html, summary.json, claim.json, figures/}                report

sN is the training seed N (one of params.yaml's `seeds`): every training run and its evaluation
exist once per seed; the baselines do not train and exist once per fold.

Every function takes the folder its tree starts at (`eval_dir`, `models`, ...), so a stage run
by hand on other folders finds the same names under them.
"""

from __future__ import annotations

from pathlib import Path

from wganvo.data.domains import real_id

RAW = Path("data/raw")
FRAMES = Path("data/frames")
POINTS = Path("data/points")
FEATURES = Path("data/features")  # a folder per sequence: image_0.arrow, image_1.arrow (data/keypoints.py)
CROSS = Path("data/cross")
MODELS = Path("models")
EVAL = Path("eval")
REPORTS = Path("reports")

# The files of one evaluation folder (evaluate) and one baselines folder; the plots and series
# folders hold figures and CSV tables for `dvc plots`.
TRAJECTORY = "trajectory.txt"  # the estimate, KITTI pose rows
METRICS = "metrics.json"  # numbers only (DVC metrics)
INFO = "info.json"  # identifiers
TIMINGS = "timings.json"  # per-frame times
GROUND_TRUTH = "ground_truth.txt"  # baselines: what they were scored against
EVALUATION_FILES = (TRAJECTORY, METRICS, INFO, TIMINGS)
EVALUATION_SERIES = {"trajectory": "trajectory.csv", "t_rel": "t_rel_by_length.csv", "r_rel": "r_rel_by_length.csv"}
BASELINE_FILES = (METRICS, INFO, TIMINGS, GROUND_TRUTH)
CLAIM = "claim.json"  # the report's seed statistics in full (intervals, tests, and why one is missing)


def table_name(sequence: str, mirrored: bool = False) -> str:
    """'08' or '08m': a frames or points table's name."""
    return f"{sequence}m" if mirrored else sequence


def frames_table(frames_dir: Path, sequence: str, mirrored: bool = False) -> Path:
    return Path(frames_dir) / f"{table_name(sequence, mirrored)}.arrow"


def points_table(points_dir: Path, sequence: str, mirrored: bool = False) -> Path:
    return Path(points_dir) / f"{table_name(sequence, mirrored)}.arrow"


def seed_name(seed: int | str) -> str:
    """'s0': the folder of training seed 0."""
    return f"s{int(seed)}"


def pretrain_dir(models: Path, fold: str, seed: int | str) -> Path:
    return Path(models) / "pretrain" / fold / seed_name(seed)


def gan(models: Path, fold: str, seed: int | str) -> Path:
    """The fold's pretrained GAN of a seed (pretrain)."""
    return pretrain_dir(models, fold, seed) / "gan.pt"


def samples(models: Path, fold: str, seed: int | str) -> Path:
    """The fold's grid of generated pairs of a seed (pretrain)."""
    return pretrain_dir(models, fold, seed) / "samples.png"


def pretrain_run_info(models: Path, fold: str, seed: int | str) -> Path:
    """mlflow_run.json of a pretrain run: the MLflow run the gan_quality stage logs into."""
    return pretrain_dir(models, fold, seed) / "mlflow_run.json"


def snapshots(models: Path, fold: str, seed: int | str) -> Path:
    """The folder of a pretrain run's generator snapshots (models/snapshots.py)."""
    return pretrain_dir(models, fold, seed) / "snapshots"


def quality(models: Path, fold: str, seed: int | str) -> Path:
    """quality.json of a pretrain run (gan_quality): KID and pose plausibility per snapshot."""
    return pretrain_dir(models, fold, seed) / "quality.json"


def quality_figure(models: Path, fold: str, seed: int | str) -> Path:
    """quality.png: KID +- its spread over subsets vs the generator step (gan_quality)."""
    return pretrain_dir(models, fold, seed) / "quality.png"


def quality_curves(models: Path, fold: str, seed: int | str) -> Path:
    """The folder of gan_quality's curves, <metric>.csv (step, value), for `dvc plots`."""
    return pretrain_dir(models, fold, seed) / "quality"


def finetune_dir(models: Path, fold: str, run: str, seed: int | str) -> Path:
    return Path(models) / "finetune" / fold / run / seed_name(seed)


def pose_model(models: Path, fold: str, run: str, seed: int | str) -> Path:
    return finetune_dir(models, fold, run, seed) / "model.pt"


def run_info(models: Path, fold: str, run: str, seed: int | str) -> Path:
    """mlflow_run.json of a finetune run: its MLflow run, the evaluation's parent."""
    return finetune_dir(models, fold, run, seed) / "mlflow_run.json"


def evaluation_dir(eval_dir: Path, fold: str, run: str, seed: int | str, cross: str | None = None) -> Path:
    """eval/XX/<run>/sN, or eval/XX/<run>/sN/cross/YY for the model scored on a cross sequence."""
    folder = Path(eval_dir) / fold / run / seed_name(seed)
    return folder if cross is None else folder / "cross" / cross


def baselines_dir(eval_dir: Path, fold: str, cross: str | None = None) -> Path:
    """eval/XX/baselines, or eval/XX/baselines/cross/YY."""
    folder = Path(eval_dir) / fold / "baselines"
    return folder if cross is None else folder / "cross" / cross


def baseline_trajectory(folder: Path, method: str) -> Path:
    """A baseline's trajectory in a baselines folder."""
    return Path(folder) / "trajectories" / f"{method}.txt"


def stage_outputs(stage: str, **ids: str) -> list[Path]:
    """The paths (relative to the project root) a dvc.yaml stage writes, for one of its items:
    `stage_outputs("evaluate", fold="03", run="wganvo_L_beta", seed="0")`. A folder stands for everything in it."""

    def need(key: str) -> str:
        value = ids.get(key)
        if value is None:
            raise KeyError(f"stage {stage!r} needs {key}=")
        return value

    seq = ids.get("seq")
    if stage.startswith(("real_", "unlabelled_")):  # the real folder's stages: its id '00' is the pipeline's 'r00'
        return stage_outputs(stage.split("_", 1)[1], **{**ids, "seq": real_id(need("seq"))})
    if stage == "download":
        return [RAW]
    if stage == "preprocess":
        return [frames_table(FRAMES, need("seq"))]
    if stage == "mirror":
        return [frames_table(FRAMES, need("seq"), mirrored=True)]
    if stage == "features":
        return [FEATURES / need("seq")]
    if stage == "triangulate":
        seq = need("seq")
        return [points_table(POINTS, seq), points_table(POINTS, seq, mirrored=True)]
    if stage == "pretrain":
        fold, seed = need("fold"), need("seed")
        folder = pretrain_dir(MODELS, fold, seed)
        return [
            gan(MODELS, fold, seed),
            samples(MODELS, fold, seed),
            pretrain_run_info(MODELS, fold, seed),
            folder / "checkpoints",
            folder / "curves",
            snapshots(MODELS, fold, seed),
        ]
    if stage == "gan_quality":
        fold, seed = need("fold"), need("seed")
        return [quality(MODELS, fold, seed), quality_figure(MODELS, fold, seed), quality_curves(MODELS, fold, seed)]
    if stage == "finetune":
        fold, run, seed = need("fold"), need("run"), need("seed")
        folder = finetune_dir(MODELS, fold, run, seed)
        return [
            pose_model(MODELS, fold, run, seed),
            run_info(MODELS, fold, run, seed),
            folder / "checkpoints",
            folder / "curves",
        ]
    if stage in ("evaluate", "cross_evaluate"):
        folder = evaluation_dir(EVAL, need("fold"), need("run"), need("seed"), seq)
        return (
            [folder / name for name in EVALUATION_FILES]
            + [folder / "plots"]
            + [folder / "series" / name for name in EVALUATION_SERIES.values()]
        )
    if stage in ("baselines", "cross_baselines"):
        folder = baselines_dir(EVAL, need("fold"), seq)
        return [folder / name for name in BASELINE_FILES] + [folder / d for d in ("trajectories", "plots", "series")]
    if stage == "cross_data":
        seq = need("seq")
        return [CROSS / "raw" / seq, frames_table(CROSS / "frames", seq)]
    if stage == "report":
        return [REPORTS / name for name in ("report.md", "report.html", "summary.json", CLAIM, "figures")]
    raise KeyError(f"no stage {stage!r} in the layout")
