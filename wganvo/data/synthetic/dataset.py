"""The synthetic dataset on disk, in the KITTI odometry layout, rendered in parallel.

    <out>/sequences/XX/image_0/NNNNNN.png   left grey camera (image_1: right), uint8, 1241x376
    <out>/sequences/XX/calib.txt            P0..P3, Tr (rig.calibration)
    <out>/sequences/XX/times.txt            0.0, 0.1, ... (10 Hz)
    <out>/poses/XX.txt                      T_w_c0 of every frame: exactly the poses rendered

Everything follows from `SyntheticConfig.seed` and the sequence id: the trajectory, the world and
its traffic, the per-frame exposure and noise each draw from their own stream,
`SeedSequence((seed, id, k))`, so a sequence renders to the same bytes whichever process renders
which frame. Sequences named in `cfg.highway` drive on a motorway at 21-25 m/s (as KITTI 01
does); the others in town.

The world is not static: vehicles drive in both directions and parked cars pull out (traffic.py),
as in real KITTI. The camera's trajectory is planned before any of them and the vehicles keep
clear of it, so poses/XX.txt are still exactly the poses each frame was rendered from; a method
that assumes a static world sees the vehicles as outliers. A frame is what the configured camera
records of the rendering (sensor.py: optical and motion blur, exposure, vignetting, noise), with
the defaults calibrated against the real KITTI slice (bench/bench_realism.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from wganvo.config import DataConfig, SyntheticConfig, sequence_id, validate
from wganvo.data import kitti
from wganvo.data.synthetic import rig, sensor
from wganvo.data.synthetic.motion import HIGHWAY, URBAN, Trajectory, make_trajectory
from wganvo.data.synthetic.render import Motion, render_stereo
from wganvo.data.synthetic.scene import Scene
from wganvo.data.synthetic.streets import build_scene
from wganvo.data.synthetic.textures import value_noise
from wganvo.progress import ProgressFn
from wganvo.runtime import resolve_workers

_STREAM_MOTION, _STREAM_SCENE, _STREAM_EXPOSURE, _STREAM_NOISE = range(4)


@dataclass(frozen=True)
class SyntheticSequence:
    """One sequence of the synthetic world: where the camera goes and what it sees."""

    id: str
    trajectory: Trajectory
    scene: Scene
    gains: np.ndarray  # (N,) exposure gain per frame (all 1 without cfg.exposure)
    velocity: np.ndarray | None = None  # (N, 3) camera-0 velocity in its own coordinates, m/s
    angular: np.ndarray | None = None  # (N, 3) angular velocity in camera coordinates, rad/s


def _rng(cfg: SyntheticConfig, sequence: str, *stream: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence((cfg.seed, int(sequence), *stream)))


def make_trajectory_for(sequence: str, cfg: SyntheticConfig) -> Trajectory:
    """The trajectory of a sequence (cheap: no textures), as make_sequence builds it."""
    style = HIGHWAY if sequence in cfg.highway else replace(URBAN, turn_radius=cfg.turn_radius)
    return make_trajectory(_rng(cfg, sequence, _STREAM_MOTION), cfg.frames, style)


def make_sequence(sequence: str, cfg: SyntheticConfig) -> SyntheticSequence:
    """Trajectory, world and exposure of one sequence (about a second: textures and layout)."""
    sequence_id(sequence, "sequence")
    trajectory = make_trajectory_for(sequence, cfg)
    scene = build_scene(_rng(cfg, sequence, _STREAM_SCENE), trajectory, cfg)
    n = len(trajectory.poses)
    gains = np.ones(n)
    if cfg.exposure:  # slow auto-exposure drift, about +-12 % (KITTI's exposure changes are gentle)
        drift = value_noise(_rng(cfg, sequence, _STREAM_EXPOSURE), (1, n + 64), 30.0)[0, :n]
        gains = np.exp(0.12 * drift)
    velocity, angular = camera_motion(trajectory.poses)
    return SyntheticSequence(sequence, trajectory, scene, gains, velocity, angular)


def camera_motion(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) velocity and (N, 3) angular velocity of the camera in its own coordinates at each frame
    of (N, 4, 4) T_w_c, by central differences at FRAME_RATE (one-sided at the ends)."""
    n = len(poses)
    if n < 2:
        return np.zeros((n, 3)), np.zeros((n, 3))
    nxt = np.minimum(np.arange(n) + 1, n - 1)
    prv = np.maximum(np.arange(n) - 1, 0)
    dt = (nxt - prv) / rig.FRAME_RATE
    R = poses[:, :3, :3]
    velocity = np.einsum("nji,nj->ni", R, poses[nxt, :3, 3] - poses[prv, :3, 3]) / dt[:, None]
    R_rel = np.transpose(R[prv], (0, 2, 1)) @ R[nxt]  # rotation over the interval, camera coordinates
    angular = np.array([cv2.Rodrigues(r)[0].ravel() for r in R_rel]) / dt[:, None]
    return velocity, angular


def render_frame(seq: SyntheticSequence, index: int, cameras: Sequence[str], cfg: SyntheticConfig):
    """{camera: (376, 1241) uint8} of frame `index`, as the configured camera records it (sensor.py)."""
    motion = None
    if cfg.motion_blur > 0 and seq.velocity is not None:
        assert seq.angular is not None  # recorded with the velocity
        motion = Motion(seq.velocity[index], seq.angular[index], cfg.motion_blur * 1e-3)
    images = render_stereo(
        seq.scene, seq.trajectory.poses[index], cameras, quads=seq.scene.quads_at(index), motion=motion
    )
    if _ideal_camera(cfg):
        return images
    out = {}
    for cam, img in images.items():
        k = rig.CAMERAS.index(cam)
        noise_seed = int(np.random.SeedSequence((cfg.seed, int(seq.id), _STREAM_NOISE, index, k)).generate_state(1)[0])
        out[cam] = sensor.expose(img, float(seq.gains[index]), cfg, k, noise_seed & 0x7FFFFFFF)
    return out


def _ideal_camera(cfg: SyntheticConfig) -> bool:
    """No sensor effect at all: the rendered image is the frame."""
    return (
        not cfg.exposure
        and cfg.gain == 1
        and not any((cfg.noise, cfg.shot_noise, cfg.fixed_pattern, cfg.vignetting, cfg.blur))
    )


# --------------------------------------------------------------------------------------------
# Files


def write_sequence_files(out: Path, sequence: str, trajectory: Trajectory) -> None:
    """calib.txt, times.txt and poses/XX.txt of a sequence (the images come from render_frame)."""
    folder = kitti.sequence_dir(out, sequence)
    folder.mkdir(parents=True, exist_ok=True)
    kitti.write_calib(folder / "calib.txt", rig.calibration())
    kitti.write_times(folder / "times.txt", trajectory.times)
    kitti.write_poses(kitti.poses_path(out, sequence), trajectory.poses)


def _write_png(path: Path, image: np.ndarray, level: int) -> None:
    # Level 0 with no row filter is the cheapest encoding (a copy and a checksum); libpng's default
    # filter search and deflate cost more than rendering the frame at higher levels.
    flags = [cv2.IMWRITE_PNG_COMPRESSION, level]
    if level == 0:
        flags += [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE]
    ok, buf = cv2.imencode(".png", image, flags)
    if not ok:
        raise OSError(f"{path}: PNG encoding failed")
    path.write_bytes(buf.tobytes())


def _write_frame(out: Path, seq: SyntheticSequence, index: int, cameras, cfg) -> None:
    for cam, img in render_frame(seq, index, cameras, cfg).items():
        _write_png(kitti.sequence_dir(out, seq.id) / cam / f"{index:06d}.png", img, cfg.png_compression)


# --------------------------------------------------------------------------------------------
# Parallel rendering. A world takes about a second to build, so most sequences go to one process
# whole; only the last `workers` sequences are cut into chunks, so that the processes finish
# together. Workers report every stereo frame through a queue, for the progress bar.

_WORLDS: dict[tuple, SyntheticSequence] = {}
_PROGRESS = None  # a worker's queue to the parent


def _worker_init(progress_queue) -> None:
    global _PROGRESS
    _PROGRESS = progress_queue
    cv2.setNumThreads(1)  # one process per core already


def _world(sequence: str, cfg: SyntheticConfig) -> SyntheticSequence:
    key = (sequence, cfg)
    seq = _WORLDS.get(key)
    if seq is None:
        while len(_WORLDS) >= 2:  # chunks arrive in sequence order: the oldest world is done
            _WORLDS.pop(next(iter(_WORLDS)))
        seq = _WORLDS[key] = make_sequence(sequence, cfg)
    return seq


def _render_chunk(out: str, sequence: str, first: int, stop: int, cameras, cfg, progress=None) -> int:
    """Frames first..stop-1 of a sequence; returns how many were written."""
    seq = _world(sequence, cfg)
    for index in range(first, stop):
        _write_frame(Path(out), seq, index, cameras, cfg)
        if progress is not None:
            progress(1)
        elif _PROGRESS is not None:
            _PROGRESS.put(1)
    return stop - first


def plan_chunks(sequences: Sequence[str], frames: int, workers: int) -> list[tuple[str, int, int]]:
    """(sequence, first, stop) tasks: whole sequences, then the last `workers` ones in chunks."""
    tail = list(sequences[-workers:]) if workers > 1 else []
    tasks = [(s, 0, frames) for s in sequences[: len(sequences) - len(tail)]]
    step = max(1, -(-frames // (2 * workers)))
    tasks += [(s, a, min(a + step, frames)) for s in tail for a in range(0, frames, step)]
    return tasks


def _check(sequences: Sequence[str], cameras: Sequence[str], cfg: SyntheticConfig) -> None:
    """What the params loader checks of the data section, for callers that pass the pieces directly."""
    validate(DataConfig(source="synthetic", sequences=tuple(sequences), cameras=tuple(cameras), synthetic=cfg), "data")


def render_dataset(
    out: Path,
    sequences: Sequence[str],
    cameras: Sequence[str],
    cfg: SyntheticConfig,
    progress: ProgressFn | None = None,
) -> None:
    """Render `sequences` x cfg.frames stereo frames into the KITTI layout under `out`.

    `out` is made by the caller (say, a temporary folder of fsutil.atomic_dir); only the cameras
    asked for are written. Work is spread over cfg.workers processes (0: one per core), whole
    sequences or chunks of them (plan_chunks); `progress(1)` is called as each stereo frame is
    written. The workers are spawned, so a script that calls this with several workers needs the
    usual `if __name__ == "__main__":` guard.
    """
    sequences, cameras = list(sequences), tuple(cameras)
    _check(sequences, cameras, cfg)
    out = Path(out)
    for sequence in sequences:
        write_sequence_files(out, sequence, make_trajectory_for(sequence, cfg))
        for cam in cameras:
            (kitti.sequence_dir(out, sequence) / cam).mkdir(parents=True, exist_ok=True)
    total = len(sequences) * cfg.frames
    workers = min(resolve_workers(cfg.workers), total)
    if workers <= 1:
        for sequence in sequences:
            _render_chunk(str(out), sequence, 0, cfg.frames, cameras, cfg, progress)
        _WORLDS.clear()
        return
    import multiprocessing
    import queue

    # spawn: a fresh interpreter per worker, safe beside the threads of a progress bar.
    ctx = multiprocessing.get_context("spawn")
    reports = ctx.Queue()
    done_frames = 0

    def drain(block: bool) -> None:
        nonlocal done_frames
        while done_frames < total:
            try:
                n = reports.get(timeout=60) if block else reports.get_nowait()
            except queue.Empty:
                return
            done_frames += n
            if progress is not None:
                progress(n)

    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init, initargs=(reports,)) as pool:
        futures = {
            pool.submit(_render_chunk, str(out), s, a, b, cameras, cfg)
            for s, a, b in plan_chunks(sequences, cfg.frames, workers)
        }
        try:
            while futures:
                finished, futures = wait(futures, timeout=0.2, return_when=FIRST_COMPLETED)
                for future in finished:
                    future.result()  # a worker's error, raised here
                drain(block=False)
        except BaseException:
            for f in futures:
                f.cancel()
            raise
        drain(block=True)  # the last reports may still be in the queue's pipe


def render_sequence(
    out: Path, sequence: str, cameras: Sequence[str], cfg: SyntheticConfig, progress: ProgressFn | None = None
) -> None:
    """One sequence of the dataset (the same bytes as render_dataset writes for it)."""
    render_dataset(out, [sequence], cameras, cfg, progress)
