"""A full disk while a table or a checkpoint is written: one line naming the output, the previous
output intact, no temporary left. The disk is a real 1 MiB tmpfs where this process may mount one
(CI runs as root), else a write that raises ENOSPC at the same place."""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

from wganvo.data.frames import open_frames, write_frames
from wganvo.errors import OutputError
from wganvo.training.checkpoint import Checkpoint, list_checkpoints, load_checkpoint, save_checkpoint

K = np.array([[184.0, 0, 63.5], [0, 184.0, 47.5], [0, 0, 1]])


@pytest.fixture
def small_disk(tmp_path, monkeypatch):
    """A folder on a 1 MiB filesystem (a tmpfs), or None where mounting one is not allowed."""
    mount = tmp_path / "disk"
    mount.mkdir()
    ok = (
        shutil.which("mount")
        and os.geteuid() == 0
        and subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mount)], capture_output=True
        ).returncode
        == 0
    )
    yield mount if ok else None
    if ok:
        subprocess.run(["umount", str(mount)], check=False)


def _table(path: Path, frames: int, seed: int) -> None:
    images = np.random.default_rng(seed).integers(0, 256, (frames, 96, 128), dtype=np.uint8)
    poses = np.tile(np.eye(4), (frames, 1, 1))
    write_frames(
        path, sequence="00", images=images, K=K, native_size=(1241, 376), crop_box=(370, 0, 500, 375), poses=poses
    )


def _fill_with_enospc(monkeypatch, module, name):
    """Without a small disk: the writer's file raises ENOSPC as a full disk would."""
    real = getattr(module, name)

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(module, name, full)
    return real


def test_a_table_write_on_a_full_disk(small_disk, tmp_path, monkeypatch):
    folder = small_disk or tmp_path / "plain"
    out = folder / "00.arrow"
    _table(out, frames=20, seed=0)  # 240 KB: fits
    before = out.read_bytes()
    if small_disk is None:
        import pyarrow as pa

        _fill_with_enospc(monkeypatch, pa, "OSFile")
    with pytest.raises(OutputError) as e:
        _table(out, frames=120, seed=1)  # 1.5 MB: does not fit
    assert str(e.value) == f"{out}: no space left on the device while writing it (the previous one is kept)"
    assert out.read_bytes() == before and len(open_frames(out)) == 20
    assert sorted(p.name for p in folder.iterdir()) == ["00.arrow"]  # no temporary left


def test_a_checkpoint_write_on_a_full_disk(small_disk, tmp_path, monkeypatch):
    folder = (small_disk or tmp_path / "plain") / "checkpoints"

    def ckpt(step: int, size: int) -> Checkpoint:
        return Checkpoint(
            step=step,
            models={"critic": {"w": torch.zeros(size)}},
            optimizers={},
            rng={},
            sampler={},
            config={},
            identity={},
        )

    save_checkpoint(folder, ckpt(1, 1000), keep=2)
    if small_disk is None:
        _fill_with_enospc(monkeypatch, torch, "save")
    with pytest.raises(OutputError, match=r"step_0000002\.pt: no space left on the device while writing it"):
        save_checkpoint(folder, ckpt(2, 400_000), keep=2)  # 1.6 MB of weights
    assert [s for s, _ in list_checkpoints(folder)] == [1]  # the last good checkpoint stays
    assert load_checkpoint(folder / "step_0000001.pt").step == 1
    assert sorted(p.name for p in folder.iterdir()) == ["step_0000001.pt"]
