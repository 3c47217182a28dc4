"""The batch share of real pairs (real.share): every batch holds it, pairs never cross, share 0 is the old sampler."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.training.jobs import SEQUENCES, tiny_job
from tests.training.tiny_world import K, drive, frames_of, make_world, points_of
from wganvo.config import RealConfig
from wganvo.data.frames import write_frames
from wganvo.data.mirror import mirror_table
from wganvo.data.pairs import BatchSampler, PairDataset, training_split
from wganvo.data.points import write_points
from wganvo.errors import ConfigError
from wganvo.geometry.mirror import mirror_points
from wganvo.models import load_pose_model
from wganvo.training.checkpoint import load_checkpoint
from wganvo.training.job import TrainData
from wganvo.training.mixing import ShareSampler, real_count, real_pairs, training_sampler
from wganvo.training.scaffold import train

REAL = ("r00", "r01")  # real sequences of the pool: 30 frames each, beside four synthetic ones of 40


def _write_real(frames_dir: Path, points_dir: Path, sequence: str, n: int, seed: int) -> None:
    rng = np.random.default_rng([seed, 100])
    poses, speed, yaw = drive(n, rng)
    images = 255 - frames_of(speed, yaw, rng)  # inverted: no image of a real table equals a synthetic one
    path = frames_dir / f"{sequence}.arrow"
    write_frames(
        path, sequence=sequence, images=images, K=K, native_size=(128, 96), crop_box=(0, 0, 128, 96), poses=poses
    )
    mirror_table(path, frames_dir / f"{sequence}m.arrow")
    pts = points_of(n, rng)
    write_points(points_dir / f"{sequence}.arrow", sequence=sequence, points=pts)
    write_points(
        points_dir / f"{sequence}m.arrow", sequence=sequence, points=[mirror_points(p) for p in pts], mirrored=True
    )


@pytest.fixture(scope="module")
def pool(tmp_path_factory) -> tuple[Path, Path]:
    """The tiny world's synthetic 00..03 and two real sequences r00, r01, with mirrors and points."""
    frames, points = make_world(tmp_path_factory.mktemp("pool"))
    for n, s in enumerate(REAL):
        _write_real(frames, points, s, 30, n)
    return frames, points


def _dataset(pool, held_out="03") -> PairDataset:
    return training_split(pool[0], None, SEQUENCES + REAL, held_out, strides=(1, 2))


def test_every_batch_holds_the_share_and_every_pair_one_table(pool):
    ds = _dataset(pool)
    real = real_pairs(ds)
    assert 0 < real.sum() < 0.4 * len(ds)  # the real pairs are the minority of the pool
    sampler, notice = training_sampler(ds, 16, 0.5, seed=3)
    assert isinstance(sampler, ShareSampler) and notice is None
    seen = set()
    for _ in range(40):  # past several real epochs
        idx = next(sampler)
        assert len(idx) == 16 and real[idx].sum() == 8
        seen.update(idx[real[idx]].tolist())
        batch = ds.batch(idx)
        names, fi, fj = ds.pair_frames(idx)
        for b, name in enumerate(names):  # both frames from one table: the pair's own, consecutive rows
            table = ds.tables[ds.names.index(name)]
            rows = np.searchsorted(table.frames, [fi[b], fj[b]])
            assert np.array_equal(batch.images[b, 0], table.images[rows[0]])
            assert np.array_equal(batch.images[b, 1], table.images[rows[1]])
            assert fj[b] - fi[b] in (1, 2) and (name.startswith("r") == bool(real[idx[b]]))
    assert seen == set(np.flatnonzero(real).tolist())  # every real pair drawn, none left out


@pytest.mark.parametrize("share, batch, k", [(0.25, 16, 4), (0.1, 16, 2), (0.5, 1, 1), (1.0, 8, 8), (0.03, 16, 0)])
def test_the_real_count_rounds_half_up(share, batch, k):
    assert real_count(share, batch) == k


def test_share_zero_and_one_domain_are_the_uniform_sampler(pool):
    ds = _dataset(pool)
    plain = BatchSampler(len(ds), 8, 5)
    zero, notice = training_sampler(ds, 8, 0.0, 5)
    assert notice is None and type(zero) is BatchSampler
    assert all(np.array_equal(next(zero), next(plain)) for _ in range(20))
    synthetic = training_split(pool[0], None, SEQUENCES, "03")
    uniform, notice = training_sampler(synthetic, 8, 0.5, 5)
    assert type(uniform) is BatchSampler and "no real" in (notice or "")


def test_a_share_below_one_pair_a_batch_is_refused(pool):
    with pytest.raises(ConfigError, match=r"real.share = 0.02: .* rounds to no real pair"):
        training_sampler(_dataset(pool), 16, 0.02, 0)


def test_the_stream_is_seeded_resumable_and_split_over_ranks(pool):
    real = real_pairs(_dataset(pool))
    a, b = ShareSampler(real, 12, 0.25, 7), ShareSampler(real, 12, 0.25, 7)
    first = [next(a) for _ in range(5)]
    b.load_state_dict(a.state_dict())
    assert all(np.array_equal(next(a), next(b)) for _ in range(5))  # resumed: the very next batches
    assert not np.array_equal(first[0], next(ShareSampler(real, 12, 0.25, 8)))  # another seed, other batches
    ranks = [ShareSampler(real, 12, 0.25, 7, rank=r, world_size=3) for r in range(3)]
    single = ShareSampler(real, 12, 0.25, 7)
    for _ in range(5):
        assert np.array_equal(np.concatenate([next(r) for r in ranks]), next(single))
    with pytest.raises(ValueError, match=r"share=0.25, this sampler 0.5"):
        ShareSampler(real, 12, 0.5, 7).load_state_dict(a.state_dict())
    with pytest.raises(ValueError, match="uniform sampler"):
        a.load_state_dict(BatchSampler(len(real), 12, 7).state_dict())


def _pool_job(pool, out, share, **over):
    job = tiny_job(pool, out, "only_vo_L_beta", points=False, **over)
    return dataclasses.replace(job, data=TrainData(pool[0], None, SEQUENCES + REAL), real=RealConfig(share=share))


class _Stop(Exception):
    pass


def _stop_after(n):
    done = [0]

    def progress(k=1):
        done[0] += k
        if done[0] >= n:
            raise _Stop

    return progress


def test_a_shared_run_records_its_share_and_resumes_bitwise(pool, tmp_path, store):
    full = tmp_path / "full"
    train(_pool_job(pool, full, 0.5))
    config = load_checkpoint(sorted((full / "checkpoints").iterdir())[-1]).config
    assert config["data"]["real_share"] == 0.5 and config["data"]["real_per_batch"] == 4  # batch 8
    split = _pool_job(pool, tmp_path / "split", 0.5)
    with pytest.raises(_Stop):
        train(split, progress=_stop_after(4))  # checkpoint_every = 4
    assert train(split).resumed_from == 4
    a, _ = load_pose_model(full / "model.pt")
    b, _ = load_pose_model(tmp_path / "split" / "model.pt")
    for (name, x), y in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
        assert torch.equal(x, y), name
    uniform = tmp_path / "uniform"
    train(_pool_job(pool, uniform, 0.0))  # the same pool drawn uniformly trains other weights
    c, _ = load_pose_model(uniform / "model.pt")
    assert not all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), c.state_dict().values(), strict=True))
