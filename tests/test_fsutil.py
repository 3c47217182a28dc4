"""Atomic writes leave either the old output or the complete new one."""

import pytest

from wganvo.fsutil import atomic_dir, atomic_open, atomic_path


def test_atomic_open_success_and_failure(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_open(target) as f:
        f.write("half")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]
    with atomic_open(target) as f:
        f.write("new")
    assert target.read_text() == "new"


def test_atomic_path_keeps_suffix(tmp_path):
    with atomic_path(tmp_path / "plot.png") as tmp:
        assert tmp.suffix == ".png" and tmp.parent == tmp_path
        tmp.write_bytes(b"x")
    assert (tmp_path / "plot.png").read_bytes() == b"x"


def test_atomic_dir_replaces_whole_folder(tmp_path):
    out = tmp_path / "raw"
    out.mkdir()
    (out / "old.txt").write_text("old")
    with pytest.raises(RuntimeError), atomic_dir(out) as tmp:
        (tmp / "new.txt").write_text("new")
        raise RuntimeError
    assert sorted(p.name for p in out.iterdir()) == ["old.txt"]
    with atomic_dir(out) as tmp:
        (tmp / "new.txt").write_text("new")
    assert sorted(p.name for p in out.iterdir()) == ["new.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["raw"]


def test_atomic_dir_never_follows_a_symlinked_output(tmp_path):
    user = tmp_path / "user_kitti"
    user.mkdir()
    (user / "precious.png").write_text("data")
    link = tmp_path / "raw"
    link.symlink_to(user, target_is_directory=True)
    with atomic_dir(link) as tmp:
        (tmp / "x").write_text("x")
    assert (user / "precious.png").read_text() == "data"
    assert not link.is_symlink() and (link / "x").exists()
