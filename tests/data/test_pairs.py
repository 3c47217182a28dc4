"""The pair dataset: labels of T_i_j, frame order, padded points, fold splits, seeded sampling."""

import pickle
import re

import numpy as np
import pytest

from tests.poses import random_poses
from wganvo.data.frames import write_frames
from wganvo.data.pairs import BatchSampler, PairDataset, training_split
from wganvo.data.points import write_points
from wganvo.errors import DataError
from wganvo.geometry.quaternion import label_to_pose
from wganvo.geometry.se3 import inverse

TABLES = ["00", "01", "02", "03"]


def _code(name, frame):
    """Every image says which table and frame it is: pixel 0 the table, pixel 1 the frame."""
    return TABLES.index(name[:2]) * 2 + name.endswith("m"), frame


def make_tables(root, rng, lengths=(9, 6, 7, 5), poses=True):
    """frames/XX(m).arrow and points/XX(m).arrow whose images and points encode (table, frame)."""
    out = {}
    for name, n in zip(TABLES, lengths, strict=True):
        T = random_poses(rng, n, scale=2.0)
        for mirrored in (False, True):
            full = name + ("m" if mirrored else "")
            images = np.zeros((n, 96, 128), np.uint8)
            for k in range(n):
                images[k, 0, :2] = _code(full, k)
            write_frames(
                root / "frames" / f"{full}.arrow",
                sequence=name,
                images=images,
                K=np.eye(3) * (k + 2),
                native_size=(1241, 376),
                crop_box=(370, 0, 500, 375),
                poses=T if poses else None,
                mirrored=mirrored,
            )
            # Frame k has k % 4 points, each point (code, k, slot).
            pts = [np.array([[_code(full, k)[0], k, s] for s in range(k % 4)], np.float32) for k in range(n)]
            write_points(root / "points" / f"{full}.arrow", sequence=name, points=pts, mirrored=mirrored)
            out[full] = T
    return out


def test_labels_are_T_i_j_and_frame_i_comes_first(tmp_path, rng):
    poses = make_tables(tmp_path, rng)
    ds = PairDataset([tmp_path / "frames/01.arrow", tmp_path / "frames/02m.arrow"], strides=(1, 3))
    assert len(ds) == (6 - 1) + (6 - 3) + (7 - 1) + (7 - 3)
    b = ds.batch(np.arange(len(ds)))
    names, fi, fj = ds.pair_frames(np.arange(len(ds)))
    assert b.images.shape == (len(ds), 2, 96, 128) and b.images.dtype == np.uint8
    for r in range(len(ds)):
        T = poses[names[r]]
        expected = inverse(T[fi[r]]) @ T[fj[r]]
        np.testing.assert_allclose(label_to_pose(np.concatenate([b.t[r], b.q[r]])), expected, atol=1e-5)
        assert tuple(b.images[r, 0, 0, :2]) == _code(names[r], fi[r])
        assert tuple(b.images[r, 1, 0, :2]) == _code(names[r], fj[r])
    assert (b.q[:, 0] >= 0).all() and b.t.dtype == np.float32 and b.q.dtype == np.float32
    # Index order: table by table, stride by stride, then i: the first pairs are (0, 1), (1, 2), ...
    assert list(fi[:5]) == [0, 1, 2, 3, 4] and list(fj[:5]) == [1, 2, 3, 4, 5] and list(fj[5:8]) == [3, 4, 5]
    np.testing.assert_array_equal(b.K[0], np.eye(3) * 7)


def test_points_of_frame_j_padded_with_a_mask(tmp_path, rng):
    make_tables(tmp_path, rng)
    ds = PairDataset(
        [tmp_path / "frames/00.arrow", tmp_path / "frames/03m.arrow"],
        [tmp_path / "points/00.arrow", tmp_path / "points/03m.arrow"],
    )
    idx = np.array([2, 9, 0, 3, 11])
    b = ds.batch(idx)
    names, _, fj = ds.pair_frames(idx)
    assert b.points.shape == (5, 3, 3) and b.mask.shape == (5, 3)  # P = largest count (3)
    for r in range(5):
        n = fj[r] % 4
        assert b.mask[r].sum() == n and b.mask[r, :n].all()
        expected = [[_code(names[r], fj[r])[0], fj[r], s] for s in range(n)]
        np.testing.assert_array_equal(b.points[r, :n], np.reshape(expected, (-1, 3)))
        assert (b.points[r, n:] == 0).all()
    fixed = PairDataset([tmp_path / "frames/00.arrow"], [tmp_path / "points/00.arrow"], pad_points=2)
    assert fixed.batch(np.array([2])).points.shape == (1, 2, 3) and fixed.batch(np.array([2])).mask.all()


def test_mismatched_or_poseless_tables_are_refused(tmp_path, rng):
    make_tables(tmp_path, rng)
    with pytest.raises(DataError, match="do not match the frames table"):
        PairDataset([tmp_path / "frames/00.arrow"], [tmp_path / "points/00m.arrow"])
    make_tables(tmp_path / "nogt", rng, poses=False)
    with pytest.raises(DataError, match="no poses .* pairs need poses"):
        PairDataset([tmp_path / "nogt/frames/01.arrow"])


@pytest.mark.parametrize("held_out", TABLES)
def test_split_never_lets_the_held_out_sequence_or_its_mirror_into_a_batch(tmp_path, rng, held_out):
    make_tables(tmp_path, rng)
    ds = training_split(tmp_path / "frames", tmp_path / "points", TABLES, held_out, strides=(1, 2))
    assert held_out not in ds.names and held_out + "m" not in ds.names
    sampler = BatchSampler(len(ds), batch_size=8, seed=3)
    seen = set()
    for _ in range(4 * len(ds) // 8):  # four epochs
        b = ds.batch(next(sampler))
        seen |= {int(c) for c in b.images[:, :, 0, 0].ravel()}
        seen |= {int(c) for c in b.points[..., 0][b.mask].ravel()}
    banned = {_code(held_out, 0)[0], _code(held_out + "m", 0)[0]}
    assert not seen & banned
    assert seen == set(range(8)) - banned  # every other table (and mirror) did reach a batch


def test_sampler_same_seed_same_batches_and_full_epochs():
    a = [next(s) for s in [BatchSampler(20, 4, seed=1)] for _ in range(10)]
    b = [next(s) for s in [BatchSampler(20, 4, seed=1)] for _ in range(10)]
    c = [next(s) for s in [BatchSampler(20, 4, seed=2)] for _ in range(10)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))
    # Each epoch is a permutation; two epochs differ.
    assert sorted(np.concatenate(a[:5])) == list(range(20)) and sorted(np.concatenate(a[5:])) == list(range(20))
    assert not np.array_equal(np.concatenate(a[:5]), np.concatenate(a[5:]))
    # An epoch that does not divide into batches runs on into the next; every batch is full.
    s = BatchSampler(10, 4, seed=0)
    stream = np.concatenate([next(s) for _ in range(5)])
    assert sorted(stream[:10]) == list(range(10)) and len(stream) == 20


def test_sampler_resumes_with_the_very_same_batches():
    s = BatchSampler(37, 5, seed=9)
    reference = [next(s) for _ in range(30)]
    s = BatchSampler(37, 5, seed=9)
    for _ in range(13):
        next(s)
    state = pickle.loads(pickle.dumps(s.state_dict()))
    resumed = BatchSampler(37, 5, seed=9)
    resumed.load_state_dict(state)
    assert resumed.epoch == 13 * 5 // 37
    for expected in reference[13:]:
        np.testing.assert_array_equal(next(resumed), expected)
    with pytest.raises(ValueError, match="seed=9"):
        BatchSampler(37, 5, seed=8).load_state_dict(state)


def test_ranks_split_every_global_batch():
    single = BatchSampler(50, 8, seed=4)
    ranks = [BatchSampler(50, 8, seed=4, rank=r, world_size=4) for r in range(4)]
    for _ in range(12):
        shards = [next(r) for r in ranks]
        assert all(len(x) == 2 for x in shards)
        np.testing.assert_array_equal(np.concatenate(shards), next(single))
    with pytest.raises(ValueError, match="does not split evenly"):
        BatchSampler(50, 6, seed=0, world_size=4)


@pytest.mark.parametrize(
    ("src", "dst", "says"),
    [
        ("03", "01", "sequence 03, not mirrored (03), its name says 01"),  # the held-out one, renamed
        ("01m", "01", "sequence 01, mirrored (01m), its name says 01"),  # a mirror passed as the original
    ],
)
def test_a_table_is_what_its_metadata_says_not_its_file_name(tmp_path, rng, src, dst, says):
    import shutil

    make_tables(tmp_path, rng)
    shutil.copy(tmp_path / "frames" / f"{src}.arrow", tmp_path / "frames" / f"{dst}.arrow")
    with pytest.raises(DataError, match=re.escape(f"frames/{dst}.arrow: its metadata says {says}")):
        training_split(tmp_path / "frames", None, TABLES, "03")
