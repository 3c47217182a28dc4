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


def test_outputs_have_the_users_permissions_not_0600(tmp_path):
    import os
    import stat

    from wganvo.fsutil import atomic_dir, umask, write_json

    old = os.umask(0o022)
    try:
        write_json(tmp_path / "a.json", {"x": 1})
        with atomic_dir(tmp_path / "d") as tmp:
            (tmp / "f").write_text("x")
        assert umask() == 0o022
        assert stat.S_IMODE((tmp_path / "a.json").stat().st_mode) == 0o644
        assert stat.S_IMODE((tmp_path / "d").stat().st_mode) == 0o755
    finally:
        os.umask(old)


def test_an_output_of_the_wrong_kind_is_one_line_and_untouched(tmp_path):
    import pytest

    from wganvo.errors import DataError
    from wganvo.fsutil import atomic_dir, write_json

    (tmp_path / "m.json").mkdir()
    (tmp_path / "m.json" / "keep").write_text("user data")
    with pytest.raises(DataError, match=r"m\.json: is a folder, but this output is a file"):
        write_json(tmp_path / "m.json", {})
    (tmp_path / "out").write_text("user data")
    with pytest.raises(DataError, match=r"out: is a file, but this output is a folder"):
        with atomic_dir(tmp_path / "out"):
            pass
    assert (tmp_path / "m.json" / "keep").read_text() == "user data" and (tmp_path / "out").read_text() == "user data"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json", "out"]  # no temporary left


def test_the_next_write_removes_what_a_killed_one_left(tmp_path):
    from wganvo.fsutil import write_json

    (tmp_path / ".a.json.x1y2.tmp.json").write_text("half")  # a write killed before its rename
    (tmp_path / ".b.json.x1y2.tmp.json").write_text("another output's")
    write_json(tmp_path / "a.json", {"x": 1})
    assert sorted(p.name for p in tmp_path.iterdir()) == [".b.json.x1y2.tmp.json", "a.json"]


def test_outputs_that_belong_together_appear_together(tmp_path):
    import pytest

    from wganvo.fsutil import atomic_paths

    (tmp_path / "a").write_text("old a")
    (tmp_path / "b").write_text("old b")
    with pytest.raises(RuntimeError):
        with atomic_paths([tmp_path / "a", tmp_path / "b"]) as (ta, tb):
            ta.write_text("new a")
            raise RuntimeError("killed before the commit")
    assert (tmp_path / "a").read_text() == "old a" and (tmp_path / "b").read_text() == "old b"
    with atomic_paths([tmp_path / "a", tmp_path / "b"]) as (ta, tb):
        ta.write_text("new a")
        tb.write_text("new b")
    assert (tmp_path / "a").read_text() == "new a" and (tmp_path / "b").read_text() == "new b"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b"]
