"""Evaluate a trained pose model on a held-out sequence: trajectory, KITTI scores, timings.

1. Every consecutive pair (i, i+1), i = 0..N-2, of the sequence's frames table goes through the
   critic's pose head in batches (the last, partial batch included: no pair is dropped), giving
   t (3) and q (4, w first) of T_i_(i+1) (README: Conventions);
2. the motions accumulate to the full trajectory T_w_i, N poses, the first the identity
   (T_w_(i+1) = T_w_i @ T_i_(i+1));
3. it is scored with the KITTI metric unaligned (the method claims metric scale) and, beside that,
   after Sim(3) alignment (scoring.py);
4. per-frame inference time at batch 1 (a frame's pair from host uint8 to its pose on the host,
   after warm-up, synchronised on CUDA) for the paper's timing boxplot, and throughput at a large
   batch.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from wganvo import layout
from wganvo.config import EvaluateConfig, validate
from wganvo.data.frames import FrameTable, open_frames
from wganvo.data.identity import frame_digests, unpack_digests
from wganvo.data.kitti import write_poses
from wganvo.errors import DataError
from wganvo.evaluation.kitti_metric import SegmentErrors
from wganvo.evaluation.plots import plot_errors_by_length, plot_trajectories_topdown, trajectory_columns
from wganvo.evaluation.scoring import MethodScore, metrics_dict, score_method, split_numbers, timing_summary
from wganvo.fsutil import atomic_paths, write_csv, write_json
from wganvo.geometry.quaternion import label_to_pose
from wganvo.geometry.se3 import accumulate
from wganvo.models import images_to_input, load_pose_model
from wganvo.models.critic import IMAGE_SIZE
from wganvo.progress import ProgressFn


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _pairs(images: np.ndarray, first: np.ndarray) -> torch.Tensor:
    """uint8 (B, 2, H, W) of the pairs (i, i+1) for every i in `first`."""
    return torch.from_numpy(np.stack([images[first], images[first + 1]], axis=1))


@torch.inference_mode()
def predict_labels(
    model: torch.nn.Module,
    images: np.ndarray,
    batch: int,
    device: torch.device,
    progress: ProgressFn | None = None,
) -> np.ndarray:
    """(N, H, W) uint8 frames -> (N - 1, 7) float64 labels [t, q] of every consecutive pair.

    `model(x, heads="pose")` returns (_, t (B, 3), q (B, 4)) for x (B, 2, H, W) in [-1, 1].
    """
    n = len(images)
    if n < 2:
        raise DataError(f"a sequence needs at least 2 frames to evaluate, got {n}")
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    out = np.empty((n - 1, 7), np.float64)
    for start in range(0, n - 1, batch):
        first = np.arange(start, min(start + batch, n - 1))
        x = images_to_input(_pairs(images, first).to(device))
        _, t, q = model(x, heads="pose")
        out[first, :3] = t.double().cpu().numpy()
        out[first, 3:] = q.double().cpu().numpy()
        if progress is not None:
            progress(len(first))
    return out


def predict_trajectory(
    model: torch.nn.Module, images: np.ndarray, batch: int, device: torch.device, progress: ProgressFn | None = None
) -> np.ndarray:
    """(N, H, W) uint8 frames -> (N, 4, 4) T_w_i, the first the identity."""
    return accumulate(label_to_pose(predict_labels(model, images, batch, device, progress)))


@torch.inference_mode()
def time_per_frame(
    model: torch.nn.Module, images: np.ndarray, device: torch.device, frames: int, warmup: int
) -> np.ndarray:
    """Seconds (frames,) that each frame's pair takes at batch 1, host uint8 in, pose on the host out."""
    n_pairs = len(images) - 1
    out = np.empty(frames)
    for k in range(warmup + frames):
        i = np.array([k % n_pairs])
        _sync(device)
        t0 = time.perf_counter()
        x = images_to_input(_pairs(images, i).to(device))
        _, t, q = model(x, heads="pose")
        torch.cat([t, q], dim=1).cpu()
        _sync(device)
        if k >= warmup:
            out[k - warmup] = time.perf_counter() - t0
    return out


@torch.inference_mode()
def throughput(model: torch.nn.Module, images: np.ndarray, device: torch.device, batch: int, repeats: int = 3) -> float:
    """Pairs per second at `batch` (pairs repeat cyclically when the sequence is shorter), after one warm-up."""
    n_pairs = len(images) - 1
    first = np.arange(batch) % n_pairs
    x = _pairs(images, first)
    model(images_to_input(x.to(device)), heads="pose")  # warm-up
    _sync(device)
    t0 = time.perf_counter()
    for _ in range(repeats):
        _, t, q = model(images_to_input(x.to(device)), heads="pose")
        torch.cat([t, q], dim=1).cpu()
    _sync(device)
    return batch * repeats / (time.perf_counter() - t0)


# What a pose model must say about its training for its score to be checked (training/scaffold.py `_meta`).
PROVENANCE = ("fold", "tables", "frame_digests")


def open_evaluation(
    model_path: Path, frames_path: Path, fold: str, device: torch.device, cross: str | None = None
) -> tuple[torch.nn.Module, dict[str, Any], FrameTable]:
    """The pose model and the frames table it is to be scored on, checked against leakage.

    By content, not by file name: the table must say (in its own metadata) that it holds sequence
    `fold` (or `cross`, a sequence of another dataset), unmirrored; the model must have been trained
    for that fold, and none of the tables it was trained on (their identities are in the model
    file) may hold that sequence (of the same dataset) or this content (the data's checksum), and
    none of its frames may be among the model's training frames (frame digests: a prefix, a part or
    a mirror image of a training table). A model without this provenance is refused.
    """
    table = open_frames(frames_path)
    expected = fold if cross is None else cross
    if table.sequence != expected or table.mirrored:
        held = f"sequence {table.sequence}" + (" mirrored" if table.mirrored else "")
        option = f"--fold is {fold}" if cross is None else f"--cross is {cross}"
        raise DataError(f"{frames_path}: holds {held}, but {option} (the unmirrored sequence)")
    w, h = table.image_size
    if (h, w) != IMAGE_SIZE:
        raise DataError(f"{frames_path}: images are {w}x{h}, the network takes {IMAGE_SIZE[1]}x{IMAGE_SIZE[0]}")
    critic, meta = load_pose_model(model_path, map_location=device)
    missing = [k for k in PROVENANCE if k not in meta]
    if missing:
        raise DataError(
            f"{model_path}: its provenance lacks {', '.join(missing)} (what it was trained on decides whether "
            "a score is fair; export it again with this version's finetune)"
        )
    held_out = str(meta["fold"])
    if held_out != fold:
        raise DataError(f"{model_path}: trained for fold {held_out}, evaluated on {fold} (would leak training data)")
    trained = meta["tables"] if isinstance(meta["tables"], list) else []
    trained = [t for t in trained if isinstance(t, dict)]
    # By content first: the data's checksum, whatever the metadata says (a relabelled copy has the same).
    checksum = table.metadata["checksum"]
    seen = [str(t.get("name")) for t in trained if t.get("checksum") == checksum]
    # Another dataset's sequence 00 is not the training set's 00: there, only shared content leaks.
    if cross is None:
        by_label = [str(t.get("name")) for t in trained if str(t.get("sequence")) == fold]
        seen += [name for name in by_label if name not in seen]
    if seen:
        raise DataError(
            f"{model_path}: trained on {', '.join(seen)}, which holds the sequence {frames_path} scores "
            f"({expected}): its score would measure training data"
        )
    # Frame by frame: a prefix, a part or a mirror image of a training table shares frames with it.
    scored = frame_digests(table.images)
    shared = int(np.isin(scored, unpack_digests(meta["frame_digests"], model_path)).sum())
    if shared:
        raise DataError(
            f"{model_path}: {shared} of the {len(scored)} frames of {frames_path} were among its training frames "
            "(by content): its score would measure training data"
        )
    return critic, meta, table


@dataclass(frozen=True)
class Evaluation:
    """One model on one held-out sequence."""

    sequence: str
    method: str
    poses: np.ndarray  # (N, 4, 4) estimated T_w_i
    gt: np.ndarray  # (N, 4, 4) ground truth
    score: MethodScore
    seconds: np.ndarray  # (timing_frames,) per-frame inference time at batch 1
    throughput: float  # pairs per second at cfg.throughput_batch
    device: str

    def metrics(self, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        timing = {**timing_summary(self.seconds), "throughput_fps": self.throughput, "device": self.device}
        return metrics_dict(self.score, self.sequence, {"timing": timing, **(extra or {})})


def evaluate_model(
    model: torch.nn.Module,
    images: np.ndarray,
    gt: np.ndarray,
    sequence: str,
    method: str,
    cfg: EvaluateConfig,
    device: torch.device,
    progress: ProgressFn | None = None,
) -> Evaluation:
    """Trajectory, both scores and timings of `model` on (N, H, W) frames with (N, 4, 4) ground truth."""
    validate(cfg, "evaluate")
    if gt is None:
        raise DataError(f"sequence {sequence}: no ground-truth poses to score against")
    if len(gt) != len(images):
        raise DataError(f"sequence {sequence}: {len(gt)} poses for {len(images)} frames")
    model = model.to(device).eval()
    poses = predict_trajectory(model, images, cfg.batch, device, progress)
    score = score_method(gt, poses, method, reported="none")
    seconds = time_per_frame(model, images, device, cfg.timing_frames, cfg.warmup)
    fps = throughput(model, images, device, cfg.throughput_batch)
    return Evaluation(sequence, method, poses, np.asarray(gt, np.float64), score, seconds, fps, str(device))


def write_outputs(out: Path, ev: Evaluation, extra: dict[str, Any] | None = None) -> dict[str, Path]:
    """Write trajectory.txt, metrics.json (numbers), info.json (identifiers), timings.json and
    plots/{trajectory,errors}.png under `out`.

    The set appears as a whole or not at all; returns the paths by name.
    """
    out = Path(out)
    paths = {
        "trajectory": out / layout.TRAJECTORY,
        "metrics": out / layout.METRICS,
        "info": out / layout.INFO,
        "timings": out / layout.TIMINGS,
        "trajectory_plot": out / "plots" / "trajectory.png",
        "errors_plot": out / "plots" / "errors.png",
        **{f"{key}_series": out / "series" / name for key, name in layout.EVALUATION_SERIES.items()},
    }
    names = list(paths)
    # The files belong together: written aside, renamed into place as a set (fsutil.atomic_paths), so a
    # failure or a kill never leaves a new trajectory beside old plots or metrics.
    with atomic_paths([paths[n] for n in names]) as temps:
        tmp = dict(zip(names, temps, strict=True))
        write_poses(tmp["trajectory"], ev.poses)
        numbers, identifiers = split_numbers(ev.metrics(extra))
        write_json(tmp["metrics"], numbers)
        write_json(tmp["info"], identifiers)
        timings = {"method": ev.method, "device": ev.device, "ms_per_frame": (ev.seconds * 1e3).tolist()}
        write_json(tmp["timings"], timings)
        head = ev.score.headline
        scores = f"t_rel {_fmt(head.t_rel)} %, r_rel {_fmt(head.r_rel)} deg/100m"
        title = f"sequence {ev.sequence}: {ev.method}  ({scores})"
        plot_trajectories_topdown(tmp["trajectory_plot"], ev.gt, {ev.method: ev.poses}, title=title)
        plot_errors_by_length(tmp["errors_plot"], head.errors, title=f"sequence {ev.sequence}: {ev.method}, unaligned")
        write_series(tmp, ev.poses, head.errors)
    return paths


def write_series(paths: dict[str, Path], poses: np.ndarray, errors: SegmentErrors) -> None:
    """The plots as data for `dvc plots` (overlaid across experiments by `dvc plots diff`): the
    top-down trajectory (x, z per frame) and the devkit's errors against segment length."""
    write_csv(paths["trajectory_series"], trajectory_columns(poses))
    by_length = errors.by_length()
    lengths = sorted(by_length)
    write_csv(paths["t_rel_series"], {"length": lengths, "t_rel": [by_length[n][0] for n in lengths]})  # %
    write_csv(paths["r_rel_series"], {"length": lengths, "r_rel": [by_length[n][1] for n in lengths]})  # deg/100m


def _fmt(value: float) -> str:
    return "n/a" if not np.isfinite(value) else f"{value:.2f}"
