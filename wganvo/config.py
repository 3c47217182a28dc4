"""`params.yaml` as frozen dataclasses, strictly validated.

One section per concern (`data`, `preprocess`, `mirror`, `triangulate`, `pairs`, `model`, `train`,
`pretrain`, `finetune`, `evaluate`, `baselines`, `report`, `tracking`). Every section has typed
defaults; the loader rejects unknown keys and wrong types with the key's path in the message
(`finetune.lr: expected float, got 'abc'`). No raw dicts travel past a stage boundary. The
generic machinery (types, ranges, NaN and infinity refused, `validate` for sections built in code)
is `wganvo.schema`; this module holds the sections, the rules that tie their keys together
(`__post_init__`) and the loader of the file.

The file is read as YAML 1.2 (as DVC reads it), where an unquoted `08` is the number 8: sequence
ids must be quoted strings, and the loader says so when they are not.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal
from urllib.parse import urlsplit

from wganvo.data.domains import REAL_PREFIX
from wganvo.errors import ConfigError
from wganvo.runs import LOSSES, VARIANTS, parse_run
from wganvo.schema import (
    NON_EMPTY,
    Beta,
    Count,
    Fraction,
    LearningRate,
    NonNegative,
    Optional0,
    PipelineId,
    Positive,
    Probability,
    Range,
    Seed,
    SequenceId,
    Workers,
    config_hash,
    flatten,
    from_dict,
    pipeline_id,
    read_yaml,
    replace,
    sequence_id,
    to_dict,
    unique,
    validate,
)

# The generic typed loader lives in wganvo.schema; these names are re-exported as the params API.
__all__ = [
    "config_hash",
    "flatten",
    "from_dict",
    "load_params",
    "load_section",
    "read_yaml",
    "pipeline_id",
    "replace",
    "sequence_id",
    "to_dict",
    "validate",
]

KITTI_SEQUENCES: tuple[str, ...] = tuple(f"{i:02d}" for i in range(11))  # sequences with ground truth
KITTI_ALL_SEQUENCES: tuple[str, ...] = tuple(f"{i:02d}" for i in range(22))  # 00-21
KITTI_CAMERAS = ("image_0", "image_1", "image_2", "image_3")  # grey left, right; colour left, right
SYNTHETIC_CAMERAS = ("image_0", "image_1")  # the rendered grey pair


# --------------------------------------------------------------------------------------------
# Sections. Paper defaults carry a one-line source comment; CPU-profile values say so.


@dataclass(frozen=True)
class SyntheticConfig:
    frames: Count = 300  # frames per sequence, 10 Hz (sized for the CPU profile's run on 2 cores)
    seed: Seed = 0  # with the sequence id, determines trajectory, world, exposure and noise
    highway: tuple[SequenceId, ...] = ("01",)  # motorway sequences, 21-25 m/s (as KITTI 01); others urban
    # The camera (data/synthetic/sensor.py), calibrated against the real KITTI slice (bench/bench_realism.py).
    exposure: bool = True  # slow auto-exposure drift between frames (about +-25 %)
    gain: NonNegative = 1.4  # exposure gain of the rendered brightness (bright sky and walls saturate, as KITTI's)
    noise: NonNegative = 1.0  # std of the temporal read noise, grey levels
    shot_noise: NonNegative = 0.012  # photon noise: variance per grey level of signal
    fixed_pattern: NonNegative = 0.5  # std of each pixel's fixed offset (and half of it per column), grey levels
    vignetting: Probability = 0.2  # how much darker the image corners are (fraction)
    blur: NonNegative = 0.6  # optical blur, Gaussian sigma in pixels
    motion_blur: NonNegative = 2.0  # exposure time, ms: surfaces blur by their image motion in it (0: off)
    # The world (streets.py, traffic.py).
    traffic: NonNegative = 1.0  # moving vehicles (both directions, parked cars pulling out) per unit; 0: a static world
    vegetation: NonNegative = 1.0  # amount of trees and hedges (1: as calibrated, 0: none)
    shadows: Probability = 0.8  # darkness of cast shadows on the ground (0: none, 1: black)
    # The urban sequences' sharp turns (65-100 degrees) take a radius drawn in this range, m (motion.py's
    # URBAN style); KITTI 00-10 turn down to about 6 m (bench/bench_motion.py).
    turn_radius: tuple[Positive, Positive] = (12.0, 25.0)
    png_compression: Annotated[int, Range(0, 9)] = 0  # PNG zlib level: 0 fastest (0.47 MB a frame), 9 smallest
    workers: Workers = 0  # processes; 0 = one per core

    def __post_init__(self) -> None:
        low, high = self.turn_radius
        if low > high:
            raise ConfigError(f"data.synthetic.turn_radius: [{low}, {high}], expected [lowest, highest] radius (m)")


@dataclass(frozen=True)
class KittiDownloadConfig:
    base_url: str = "https://s3.eu-central-1.amazonaws.com/avg-kitti/"  # the KITTI host, or a mirror
    color: bool = False  # also fetch data_odometry_color.zip (image_2, image_3)
    retries: Optional0 = 5  # failures in a row per request (exponential backoff); progress resets the count
    timeout: Positive = 60.0  # seconds a connection may stall


@dataclass(frozen=True)
class LocalConfig:
    root: str = ""  # an existing KITTI odometry folder (holds sequences/ and poses/)


@dataclass(frozen=True)
class DataConfig:
    source: Literal["synthetic", "kitti", "local"] = "synthetic"
    sequences: Annotated[tuple[SequenceId, ...], NON_EMPTY] = KITTI_SEQUENCES
    cameras: Annotated[tuple[str, ...], NON_EMPTY] = ("image_0", "image_1")  # left and right grey cameras
    max_frames: Optional0 = 0  # keep only the first N frames of every sequence (0: all); synthetic: render N
    synthetic: SyntheticConfig = field(default_factory=SyntheticConfig)
    kitti: KittiDownloadConfig = field(default_factory=KittiDownloadConfig)
    local: LocalConfig = field(default_factory=LocalConfig)

    def __post_init__(self) -> None:
        """What the data section needs to work with its source (the one place the ids, cameras and
        counts of the raw dataset are checked)."""
        unique(self.sequences, "data.sequences")
        unique(self.cameras, "data.cameras")
        for cam in self.cameras:
            if cam not in KITTI_CAMERAS:
                raise ConfigError(f"data.cameras: unknown camera {cam!r} (KITTI has {', '.join(KITTI_CAMERAS)})")
            if self.source == "synthetic" and cam not in SYNTHETIC_CAMERAS:
                raise ConfigError(
                    f"data.cameras: the synthetic source renders {' and '.join(SYNTHETIC_CAMERAS)} only, got {cam!r}"
                )
        if self.source == "synthetic":
            return
        for s in self.sequences:
            if s not in KITTI_ALL_SEQUENCES:
                raise ConfigError(
                    f"data.sequences: {s!r} is not a KITTI odometry sequence (00-21 exist; 00-10 have ground truth)"
                )
        url = urlsplit(self.kitti.base_url)
        if self.source == "kitti" and (url.scheme not in ("http", "https") or not url.netloc):
            raise ConfigError(f"data.kitti.base_url: expected an http:// or https:// URL, got {self.kitti.base_url!r}")
        if self.source == "local" and not self.local.root:
            raise ConfigError("data.local.root: empty; set it to a KITTI odometry folder holding sequences/ and poses/")


@dataclass(frozen=True)
class PreprocessConfig:
    crop: tuple[Count, Count] = (500, 375)  # width, height of the central crop (paper, Sec. 4.1)
    size: tuple[Count, Count] = (128, 96)  # width, height after resizing (paper, Sec. 4.1)
    crop_tolerance: Optional0 = 5  # px a crop may exceed the image, cut to fit (KITTI 04-12: 370 rows < 375)
    workers: Workers = 0  # decoding threads; 0 = one per core


@dataclass(frozen=True)
class MirrorConfig:
    # The paper mirrors R but keeps t (eq. 5); that contradicts the flipped images. Off by default.
    paper_translation: bool = False


@dataclass(frozen=True)
class FeaturesConfig:
    features: Count = 2000  # SIFT features per native-resolution image (or window: data/keypoints.py), both cameras
    precise_upscale: bool = True  # OpenCV's unbiased upscale (data/features.py)
    workers: Workers = 0  # threads; 0 = one per core


@dataclass(frozen=True)
class TriangulateConfig:
    ratio: Fraction = 0.8  # Lowe's ratio test
    max_dy: NonNegative = 1.0  # rectified rows: |y_left - y_right| <= max_dy px
    min_depth: Positive = 3.0  # metres (nearer points are rare in a centred crop; the right-image search shrinks)
    max_depth: Positive = 80.0  # metres
    max_points: Count = 256  # per frame, chosen deterministically
    seed: Seed = 0
    workers: Workers = 0  # processes; 0 = one per core

    def __post_init__(self) -> None:
        _depth_range(self.min_depth, self.max_depth, "triangulate")


@dataclass(frozen=True)
class PairsConfig:
    # pair (i, i+k) for every k; k > 1 simulates higher speed (paper, Sec. 4.3)
    strides: Annotated[tuple[Count, ...], NON_EMPTY] = (1, 2)

    def __post_init__(self) -> None:
        unique(self.strides, "pairs.strides")


@dataclass(frozen=True)
class ModelConfig:
    # channel (and pose-head) multiplier; 1.0 = the paper's network (CPU profile: 0.125)
    width: Annotated[float, Range(0.0, 4.0, open_low=True)] = 0.125
    z_dim: Count = 128  # generator input (paper, Sec. 3.1)
    # pose head dropout; paper: 0.5 (CPU profile: 0, the narrow head cannot spare it)
    dropout: Annotated[float, Range(0.0, 1.0, open_high=True)] = 0.0
    init_std: Positive = 0.02  # weight initialisation std (DCGAN / WGAN-GP)
    # The critic's LayerNorm: 'element' learns a gain and bias per activation (C, H, W; 14.63 M
    # parameters at width 1.0), 'channel' one per channel, as the authors' TensorFlow layer norm
    # does (14.28 M). Both normalise over (C, H, W) per sample.
    layer_norm: Literal["element", "channel"] = "element"


@dataclass(frozen=True)
class TrainConfig:
    seed: Seed = 0
    device: Literal["auto", "cpu", "cuda"] = "auto"
    batch: Count = 32  # global batch, split over DDP ranks (paper: 100; CPU profile: 32)
    mirrored: bool = True  # train on the mirrored sequences too (paper, Sec. 4.1.1)
    channels_last: bool = True  # NHWC convolutions (faster on CUDA, and on the CPU at the CPU profile's widths)
    bf16: bool = False  # bf16 autocast of the forward passes
    compile: bool = False  # torch.compile the critic and the generator
    deterministic: bool = True  # PyTorch's deterministic algorithms (cuDNN, cuBLAS); no change on the CPU
    fused_adam: bool = True  # Adam's fused kernel (one pass per tensor): faster steps; false: other last bits
    prefetch: Annotated[int, Range(0, 64)] = 0  # batches gathered ahead in a thread (0: in the loop's thread)
    threads: Workers = 0  # torch CPU threads; 0 = torch's default
    # Training processes of one run: above 1, pretrain/finetune relaunch themselves under torchrun (DDP over
    # gloo on the CPU), each process with threads (0: the available cores shared out) torch threads.
    processes: Annotated[int, Range(1, 64)] = 1
    # Pin MKL's and oneDNN's code paths and the thread count, so that every x86 CPU with AVX2 trains
    # the same bits (runtime.py; slower on AVX-512 machines). Off: the fastest kernels of the machine.
    portable: bool = False
    keep_checkpoints: Count = 2  # newest checkpoints kept per run


@dataclass(frozen=True)
class PretrainConfig:
    iterations: Count = 40  # generator steps; paper: 10k (WGANVO, Sec. 4.3)
    n_critic: Count = 5  # critic steps per generator step (WGAN-GP)
    gp_lambda: NonNegative = 10.0  # gradient penalty weight (WGAN-GP)
    lr: LearningRate = 1e-4  # Adam (paper, Sec. 4.3)
    betas: tuple[Beta, Beta] = (0.0, 0.9)  # Adam betas (WGAN-GP)
    checkpoint_every: Count = 20  # generator steps
    log_every: Count = 5
    sample_every: Optional0 = 10  # generated pairs logged as an image grid
    samples: Annotated[int, Range(1, 256)] = 16  # pairs in the grid
    # generator-only snapshots kept at every N-th generator step and the last, for gan_quality (0 = none)
    snapshot_every: Optional0 = 10


@dataclass(frozen=True)
class FinetuneConfig:
    # Steps of each run, by name: its own key, so that DVC reruns only that run when it changes.
    # wganvo: pose steps after pretraining (paper: 40k); only_vo: pose steps from scratch (paper:
    # 50k); simultaneous: critic+pose steps, a generator step every n_critic (paper: 50k).
    iterations: dict[str, Count] = field(
        default_factory=lambda: {
            "wganvo_L_beta": 3200,
            "only_vo_L_beta": 3200,
            "simultaneous_L_beta": 200,
            "wganvo_L_p": 3200,
        }
    )
    lr: LearningRate = 1e-3  # Adam, pose regression; paper: 1e-4 (Sec. 4.3)
    betas: tuple[Beta, Beta] = (0.9, 0.999)  # Adam betas of the pose optimiser (the paper names none)
    beta: NonNegative = 100.0  # L_beta weight of the rotation term (paper, eq. 3)
    init_bias: bool = True  # start t's output bias at the mean training translation (not in the paper)
    warmup: Optional0 = 300  # pose steps of linear lr warm-up, at most a quarter of the run (the paper: none)
    lr_decay: bool = True  # linear decay of the pose lr to 0 over the run (the paper: constant)
    reverse_pairs: Probability = 0.2  # probability of training a pair backwards, (j, i) (not in the paper)
    photometric: Probability = 0.0  # strength of each pose pair's random exposure, gain and tone curve (0: off)
    checkpoint_every: Count = 500
    log_every: Count = 20
    sample_every: Optional0 = 100  # simultaneous runs: generated pairs as an image grid

    def __post_init__(self) -> None:
        names = [f"{variant}_{loss}" for variant in VARIANTS for loss in LOSSES]
        for run in self.iterations:
            if run not in names:
                lower = {n.lower(): n for n in names}
                close = lower[difflib.get_close_matches(str(run).lower(), list(lower), n=1, cutoff=0.0)[0]]
                raise ConfigError(
                    f"finetune.iterations.{run}: unknown run (did you mean {close!r}? runs are "
                    f"<variant>_<loss>: {', '.join(names)})"
                )


@dataclass(frozen=True)
class EvaluateConfig:
    batch: Count = 64
    timing_frames: Count = 100  # per-frame timings at batch 1, after warm-up
    warmup: Optional0 = 10
    throughput_batch: Count = 256


@dataclass(frozen=True)
class BaselinesConfig:
    ratio: Fraction = 0.8  # Lowe's ratio test
    ransac_threshold: Positive = 1.0  # px: essential-matrix RANSAC (mono) and PnP RANSAC (stereo)
    max_dy: NonNegative = 1.0  # px: stereo matches on the same rectified row
    min_depth: Positive = 1.0  # m: stereo points kept for PnP
    max_depth: Positive = 80.0  # m
    mirrored: bool = True  # constant motion averages the mirrored training sequences too

    def __post_init__(self) -> None:
        _depth_range(self.min_depth, self.max_depth, "baselines")


def _depth_range(low: float, high: float, section: str) -> None:
    if math.isfinite(low) and math.isfinite(high) and high <= low:  # a non-finite bound: its own key's error
        raise ConfigError(f"{section}.max_depth: {high:g} is not above {section}.min_depth ({low:g})")


@dataclass(frozen=True)
class CrossConfig:
    """Extra evaluation on a second KITTI-layout folder: "trained on the synthetic world, tested on
    real KITTI" (or any other pairing). Off while `sequences` is empty."""

    root: str = ""  # a KITTI odometry folder holding sequences/ and poses/ (relative: to the project root)
    sequences: tuple[SequenceId, ...] = ()  # its sequences every trained model is scored on, e.g. ['00']
    max_frames: Optional0 = 0  # keep only their first N frames (0: all)

    def __post_init__(self) -> None:
        unique(self.sequences, "cross.sequences")
        if self.sequences and not self.root:
            raise ConfigError("cross.root: empty; set it to the KITTI folder holding cross.sequences")


@dataclass(frozen=True)
class RealConfig:
    """Real KITTI-layout sequences trained beside the data source's (wganvo.data.domains: real 00 is 'r00').
    Off while `root` is empty."""

    root: str = ""  # a KITTI odometry folder (relative: to the project root), e.g. ../shared/kitti
    sequences: tuple[SequenceId, ...] = ()  # its sequences whose frames and poses join every fold's training set
    unlabelled: tuple[SequenceId, ...] = ()  # its sequences only the adversarial training sees (no poses read)
    share: Probability = 0.0  # of every training batch's pairs drawn from real sequences (0: uniform over all pairs)

    def __post_init__(self) -> None:
        unique(self.sequences, "real.sequences")
        unique(self.unlabelled, "real.unlabelled")
        both = sorted(set(self.sequences) & set(self.unlabelled))
        if both:
            raise ConfigError(f"real.unlabelled: {', '.join(both)} also in real.sequences (labelled or not, not both)")
        if (self.sequences or self.unlabelled) and not self.root:
            raise ConfigError("real.root: empty; set it to the KITTI folder holding real.sequences and real.unlabelled")

    @property
    def labelled_ids(self) -> tuple[str, ...]:
        """The pipeline ids of the labelled real sequences ('00' -> 'r00')."""
        return tuple(REAL_PREFIX + s for s in self.sequences)

    @property
    def unlabelled_ids(self) -> tuple[str, ...]:
        """The pipeline ids of the unlabelled real sequences."""
        return tuple(REAL_PREFIX + s for s in self.unlabelled)


@dataclass(frozen=True)
class GanQualityConfig:
    """The gan_quality stage: KID and pose plausibility of every generator snapshot (evaluation/quality.py)."""

    pairs: Annotated[int, Range(2, 100_000)] = 200  # generated pairs, and as many real training pairs, a snapshot
    subsets: Count = 10  # KID's subsets (its spread)
    subset_size: Annotated[int, Range(2, 100_000)] = 100  # pairs a subset (at most `pairs`)


@dataclass(frozen=True)
class ReportConfig:
    title: str = "WGANVO reproduction"


@dataclass(frozen=True)
class TrackingConfig:
    experiment: str = "wganvo"
    uri: str = ""  # empty: sqlite:///<project root>/mlflow.db; MLFLOW_TRACKING_URI overrides


RUNS: tuple[str, ...] = ("wganvo_L_beta", "only_vo_L_beta", "simultaneous_L_beta", "wganvo_L_p")


@dataclass(frozen=True)
class Params:
    # Top-level, so that the training sections can be declared whole in dvc.yaml: changing the
    # list of folds or runs adds or removes stages, it retrains nothing that exists.
    # held-out sequences, of data.sequences or a real one ('r00' of real.sequences); paper: all 11
    folds: Annotated[tuple[PipelineId, ...], NON_EMPTY] = ("03", "07")
    runs: Annotated[tuple[str, ...], NON_EMPTY] = RUNS  # <variant>_<loss> (runs.py), each a finetune stage per fold
    # Training seeds: every pretrain and finetune run once per seed (its train.seed), each a stage of its own,
    # so adding a seed adds only that seed's work.
    seeds: Annotated[tuple[Seed, ...], NON_EMPTY] = (0,)
    data: DataConfig = field(default_factory=DataConfig)
    preprocess: PreprocessConfig = field(default_factory=PreprocessConfig)
    mirror: MirrorConfig = field(default_factory=MirrorConfig)
    features: FeaturesConfig = field(default_factory=FeaturesConfig)
    triangulate: TriangulateConfig = field(default_factory=TriangulateConfig)
    pairs: PairsConfig = field(default_factory=PairsConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)
    finetune: FinetuneConfig = field(default_factory=FinetuneConfig)
    evaluate: EvaluateConfig = field(default_factory=EvaluateConfig)
    baselines: BaselinesConfig = field(default_factory=BaselinesConfig)
    cross: CrossConfig = field(default_factory=CrossConfig)
    real: RealConfig = field(default_factory=RealConfig)
    gan_quality: GanQualityConfig = field(default_factory=GanQualityConfig)
    report: ReportConfig = field(default_factory=ReportConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)

    @property
    def labelled(self) -> tuple[str, ...]:
        """Every sequence with poses in the pipeline: data.sequences, then the real ones ('r00')."""
        return tuple(self.data.sequences) + self.real.labelled_ids

    def __post_init__(self) -> None:
        unique(self.folds, "folds")
        if not self.folds:
            raise ConfigError("folds: empty (list at least one held-out sequence, quoted: ['03'])")
        for fold in self.folds:
            if fold.startswith(REAL_PREFIX) and fold not in self.real.labelled_ids:
                have = ", ".join(self.real.labelled_ids) or "none: real.sequences is empty"
                raise ConfigError(
                    f"folds: {fold!r} is a real sequence, but {fold[len(REAL_PREFIX) :]!r} is not one of "
                    f"real.sequences (real folds: {have})"
                )
            if not fold.startswith(REAL_PREFIX) and fold not in self.data.sequences:
                raise ConfigError(f"folds: {fold!r} is not one of data.sequences ({', '.join(self.data.sequences)})")
        unique(self.seeds, "seeds")
        if not self.seeds:
            raise ConfigError("seeds: empty (list at least one training seed, e.g. [0])")
        unique(self.runs, "runs")
        if not self.runs:
            raise ConfigError("runs: empty (list at least one run, e.g. [wganvo_L_beta])")
        for run in self.runs:
            parse_run(run, "runs")
            if run not in self.finetune.iterations:
                raise ConfigError(f"finetune.iterations: no entry for run {run!r} of runs")


# --------------------------------------------------------------------------------------------
# Loading


# Keys people will reach for that live elsewhere here (older names, and names other projects use).
MOVED_KEYS = {
    "data.kitti_root": "data.local.root, with data.source: local",
    "finetune.iterations_only_vo": "finetune.iterations.only_vo_L_beta",
    "finetune.iterations_simultaneous": "finetune.iterations.simultaneous_L_beta",
    "train.folds": "the top-level folds",
    "finetune.runs": "the top-level runs",
}
# Keys of the schema that a params file may not set: the pipeline sets them per stage.
PER_STAGE_KEYS = {
    ("train", "seed"): "the top-level seeds (every training stage runs once per seed, with it as train.seed)",
}


def load_params(path: str | os.PathLike[str] = "params.yaml") -> Params:
    """Load and validate the whole params file; missing keys take their defaults."""
    data = read_yaml(path)
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: expected a mapping of sections, got {data!r}")
    for (section, key), where in PER_STAGE_KEYS.items():
        if isinstance(data.get(section), Mapping) and key in data[section]:
            raise ConfigError(f"{path}: {section}.{key}: set per stage from {where}; remove it")
    try:
        return from_dict(Params, data, "", MOVED_KEYS)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None


def load_section(name: str, path: str | Path = "params.yaml") -> Any:
    """One section (or top-level key) of the params file, e.g. `load_section('finetune')`.

    The whole file is validated first: a stage refuses a params file that any stage would refuse.
    """
    if name not in {f.name for f in dataclasses.fields(Params)}:
        raise ConfigError(f"{path}: no section {name!r} in the schema")
    return getattr(load_params(path), name)
