"""Generator snapshots of a pretrain run (pretrain.snapshot_every): where, when, RNG-neutral, resumable."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from tests.training.jobs import tiny_configs, tiny_job
from wganvo.errors import DataError
from wganvo.models import load_gan, load_generator
from wganvo.models.snapshots import list_snapshots, prune_snapshots, read_snapshots, snapshot_name
from wganvo.training.scaffold import train


def _job(world, out, every: int | None, **pretrain):
    """The tiny pretrain writing its snapshots to out/snapshots (None: no snapshots folder at all)."""
    pre = dataclasses.replace(tiny_configs()["pretrain"], snapshot_every=every or 0, **pretrain)
    job = tiny_job(world, out, points=False, pretrain=pre)
    return dataclasses.replace(job, out=dataclasses.replace(job.out, snapshots=None if every is None else out / "snap"))


def _states_equal(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for name in a:
        assert torch.equal(a[name], b[name]), name


def test_snapshots_at_every_nth_step_and_the_last_whatever_keep_checkpoints_prunes(world, tmp_path, store):
    out = tmp_path / "run"
    result = train(_job(world, out, 2, iterations=5))  # keep_checkpoints 2: only steps 4 and 5 stay
    assert [s for s, _ in list_snapshots(out / "snap")] == [2, 4, 5]
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["step_0000004.pt", "step_0000005.pt"]
    gen, _, meta = load_generator(out / "snap" / snapshot_name(5))
    assert meta["step"] == 5 and meta["fold"] == "03" and meta["seed"] == 0
    assert meta["mlflow_run_id"] == result.run_id and not gen.training
    # the last snapshot is gan.pt's generator
    _states_equal(gen.state_dict(), load_gan(out / "gan.pt")[1].state_dict())
    assert read_snapshots(out / "snap") == list_snapshots(out / "snap")


def test_snapshots_draw_no_random_numbers(world, tmp_path, store):
    """The same seed gives bit for bit the same GAN with snapshots every step, or none at all."""
    gans = []
    for name, every in (("none", None), ("zero", 0), ("every", 1)):
        train(_job(world, tmp_path / name, every))
        gans.append(load_gan(tmp_path / name / "gan.pt"))
    assert not list_snapshots(tmp_path / "zero" / "snap") and (tmp_path / "zero" / "snap").is_dir()
    assert len(list_snapshots(tmp_path / "every" / "snap")) == 4
    for other in gans[1:]:
        for module in (0, 1):
            _states_equal(gans[0][module].state_dict(), other[module].state_dict())
    files = [torch.load(tmp_path / n / "gan.pt", weights_only=True) for n in ("none", "every")]
    assert files[0]["checksum"] == files[1]["checksum"]


def test_a_resumed_run_writes_the_snapshots_of_an_uninterrupted_one(world, tmp_path, store):
    straight = tmp_path / "straight"
    train(_job(world, straight, 2, iterations=5))
    # killed after step 3's snapshot and before its checkpoint: the run stopped at 3 (a last-step
    # snapshot, not one of every 2nd step), its checkpoint of step 3 lost
    killed = tmp_path / "killed"
    train(_job(world, killed, 2, iterations=3))
    assert [s for s, _ in list_snapshots(killed / "snap")] == [2, 3]
    (killed / "checkpoints" / "step_0000003.pt").unlink()
    (killed / "snap" / ".generator_0000004.pt.abc.tmp.pt").write_bytes(b"half")  # a write cut short
    again = train(_job(world, killed, 2, iterations=5))
    assert again.resumed_from == 2
    assert sorted(p.name for p in (killed / "snap").iterdir()) == [snapshot_name(s) for s in (2, 4, 5)]
    for (step, a), (_, b) in zip(list_snapshots(straight / "snap"), list_snapshots(killed / "snap"), strict=True):
        _states_equal(load_generator(a)[0].state_dict(), load_generator(b)[0].state_dict())
        assert load_generator(b)[2]["step"] == step


def test_a_fresh_start_removes_the_old_snapshots(world, tmp_path, store):
    out = tmp_path / "run"
    train(_job(world, out, 1))
    assert len(list_snapshots(out / "snap")) == 4
    train(dataclasses.replace(_job(world, out, 3), fresh=True))
    assert [s for s, _ in list_snapshots(out / "snap")] == [3, 4]


def test_a_bad_snapshots_folder_is_one_line(tmp_path):
    with pytest.raises(DataError, match="no such folder"):
        read_snapshots(tmp_path / "none")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match="no generator snapshots"):
        read_snapshots(tmp_path / "empty")
    (tmp_path / "empty" / "gan.pt").write_bytes(b"")
    with pytest.raises(DataError, match="gan.pt is not a generator snapshot"):
        read_snapshots(tmp_path / "empty")
    assert prune_snapshots(tmp_path / "none", 0) == []


def test_a_snapshot_of_another_fold_or_renamed_is_refused(tmp_path):
    from wganvo.config import ModelConfig
    from wganvo.evaluation.quality import open_snapshots
    from wganvo.models import Generator
    from wganvo.models.snapshots import save_snapshot

    cfg = ModelConfig(width=0.125)
    path = save_snapshot(tmp_path / "s", 10, Generator(cfg), cfg, {"fold": "03", "seed": 0})
    assert [s for s, _ in open_snapshots(read_snapshots(tmp_path / "s"), "03", 0)] == [10]
    with pytest.raises(DataError, match="a snapshot of fold '03' seed 0, expected fold '07' seed 0"):
        open_snapshots(read_snapshots(tmp_path / "s"), "07", 0)
    with pytest.raises(DataError, match="expected fold '03' seed 1"):
        open_snapshots(read_snapshots(tmp_path / "s"), "03", 1)
    path.rename(tmp_path / "s" / snapshot_name(20))
    with pytest.raises(DataError, match="its name says step 20, the file step 10"):
        open_snapshots(read_snapshots(tmp_path / "s"), "03", 0)
