"""`wganvo download`: the three sources through the CLI, every kind of bad input as one line and a
non-zero exit with nothing written, and the local source under real DVC (repro twice, then a
changed user image shows up in `dvc status`)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from ruamel.yaml import YAML
from typer.testing import CliRunner

from stages.cli import app
from tests.data._kitti_archives import ServerConfig, build_archives, make_kitti_tree, serve, tiny_png

ROOT = Path(__file__).resolve().parents[2]
DVC = Path(sys.executable).parent / "dvc"


@pytest.fixture(autouse=True)
def _no_proxy(monkeypatch):
    monkeypatch.setenv("no_proxy", "127.0.0.1,localhost")
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")


@pytest.fixture
def kitti(tmp_path) -> Path:
    return make_kitti_tree(tmp_path / "kitti", {"00": 3, "12": 2}, cameras=("image_0", "image_1"))


def _params(path: Path, data: str) -> Path:
    """A params file of this `data` section; its fold is the first sequence (folds must be sequences)."""
    first = re.search(r"sequences: \[\s*'?(\d+)", data)
    folds = f"folds: ['{int(first.group(1)):02d}']\n" if first else ""
    path.write_text(folds + "data:\n" + "".join(f"  {line}\n" for line in data.strip().splitlines()))
    return path


def _run(*args: str):
    return CliRunner().invoke(app, ["download", *args])


def _one_error_line(stderr: str, message: str) -> None:
    """The error is one line, the last, and says `message` (a progress bar may precede it)."""
    lines = stderr.strip().splitlines()
    errors = [line for line in lines if line.startswith("error: ")]
    assert len(errors) == 1 and lines[-1] == errors[0] and message in errors[0], stderr


def _local_params(tmp_path: Path, kitti: Path, extra: str = "") -> Path:
    data = f"source: local\nsequences: ['00', '12']\nlocal:\n  root: {kitti}\n{extra}"
    return _params(tmp_path / "params.yaml", data)


def test_local_source(tmp_path, kitti):
    out = tmp_path / "raw"
    result = _run("--params", str(_local_params(tmp_path, kitti)), "--out", str(out))
    assert result.exit_code == 0, result.output
    assert (out / "sequences/12/image_1/000001.png").is_symlink()
    assert (out / "poses/00.txt").is_symlink() and not (out / "poses/12.txt").exists()


def test_root_fills_an_empty_local_root(tmp_path, kitti):
    """data.source local with data.local.root empty: `--root` gives it its folder (no error about the file)."""
    params = _params(tmp_path / "params.yaml", "source: local\nsequences: ['00', '12']")
    out = tmp_path / "raw"
    result = _run("--params", str(params), "--out", str(out), "--root", str(kitti))
    assert result.exit_code == 0, result.output
    assert (out / "poses/00.txt").is_symlink()


def test_an_empty_local_root_names_its_key_and_the_option(tmp_path):
    params = _params(tmp_path / "params.yaml", "source: synthetic\nsequences: ['00']")
    result = _run("--params", str(params), "--out", str(tmp_path / "raw"), "--source", "local")
    assert result.exit_code == 2
    _one_error_line(result.stderr, f"{params}: data.local.root: empty")
    assert "(or pass --root)" in result.stderr and "--source:" not in result.stderr


def test_a_bad_key_of_the_file_is_blamed_not_the_option_that_uses_it(tmp_path):
    """`--source kitti` is a good value; the file's data.kitti.base_url is what is wrong."""
    params = _params(tmp_path / "params.yaml", "source: synthetic\nsequences: ['00']\nkitti: {base_url: 'ftp://x'}")
    result = _run("--params", str(params), "--out", str(tmp_path / "raw"), "--source", "kitti")
    assert result.exit_code == 2
    _one_error_line(result.stderr, f"{params}: data.kitti.base_url: expected an http:// or https:// URL, got 'ftp://x'")
    assert "--source" not in result.stderr
    assert not (tmp_path / "raw").exists()


def test_a_bad_option_value_is_blamed_on_the_option(tmp_path):
    params = _params(tmp_path / "params.yaml", "source: kitti\nsequences: ['00']")
    result = _run("--params", str(params), "--out", str(tmp_path / "raw"), "--base-url", "ftp://x")
    assert result.exit_code == 2
    _one_error_line(result.stderr, "--base-url: expected an http:// or https:// URL, got 'ftp://x'")


def test_sequence_picks_any_sequence_whatever_the_folds(tmp_path, kitti):
    """folds are of the file's data.sequences; `--sequence` only picks what to download."""
    params = _params(tmp_path / "params.yaml", f"source: local\nsequences: ['00', '12']\nlocal: {{root: {kitti}}}")
    result = _run("--params", str(params), "--out", str(tmp_path / "raw"), "--sequence", "12")
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (tmp_path / "raw/sequences").iterdir()) == ["12"]


def test_synthetic_source_is_validated_and_repeatable(tmp_path):
    params = _params(tmp_path / "params.yaml", "source: kitti\nsynthetic: {workers: 1, frames: 9}")
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        result = _run(
            "--params",
            str(params),
            "--out",
            str(out),
            "--source",
            "synthetic",
            "--sequence",
            "05",
            "--frames",
            "2",
            "--seed",
            "7",
        )
        assert result.exit_code == 0, result.output
    files = sorted(p.relative_to(outs[0]) for p in outs[0].rglob("*") if p.is_file())
    assert [str(p) for p in files] == [
        "poses/05.txt",
        "sequences/05/calib.txt",
        "sequences/05/image_0/000000.png",
        "sequences/05/image_0/000001.png",
        "sequences/05/image_1/000000.png",
        "sequences/05/image_1/000001.png",
        "sequences/05/times.txt",
    ]
    for rel in files:  # same seed, same bytes
        assert (outs[0] / rel).read_bytes() == (outs[1] / rel).read_bytes(), rel


def test_kitti_source_over_http(tmp_path):
    tree = make_kitti_tree(tmp_path / "tree", {"03": 2, "04": 3})
    cfg = ServerConfig(files=build_archives(tree))
    params = _params(tmp_path / "params.yaml", "source: kitti\nsequences: ['04']\ncameras: [image_0]")
    out = tmp_path / "raw"
    with serve(cfg) as url:
        result = _run("--params", str(params), "--out", str(out), "--base-url", url, "--cache", str(tmp_path / "c"))
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (out / "sequences/04/image_0").iterdir()) == [f"{i:06d}.png" for i in range(3)]
    rel = "sequences/04/image_0/000002.png"
    assert (out / rel).read_bytes() == (tree / rel).read_bytes()
    assert not (out / "sequences/03").exists() and (out / "poses/04.txt").is_file()


def test_kitti_archive_with_a_truncated_png_is_refused(tmp_path):
    tree = make_kitti_tree(tmp_path / "tree", {"04": 3}, cameras=("image_0", "image_1"))
    png = tree / "sequences/04/image_1/000002.png"
    png.write_bytes(png.read_bytes()[:-12])  # archived as it is, so its CRC-32 is right
    params = _params(tmp_path / "params.yaml", "source: kitti\nsequences: ['04']")
    out = tmp_path / "raw"
    with serve(ServerConfig(files=build_archives(tree))) as url:
        result = _run("--params", str(params), "--out", str(out), "--base-url", url, "--cache", str(tmp_path / "c"))
    assert result.exit_code == 2
    _one_error_line(result.stderr, f"{out}/sequences/04/image_1/000002.png: truncated PNG")
    assert not out.exists()


def _truncate_png(kitti: Path) -> str:
    png = kitti / "sequences/00/image_1/000001.png"
    png.write_bytes(png.read_bytes()[:-20])
    return f"{png}: truncated PNG"


def _drop_p1(kitti: Path) -> str:
    calib = kitti / "sequences/12/calib.txt"
    calib.write_text("".join(line + "\n" for line in calib.read_text().splitlines() if not line.startswith("P1:")))
    return f"{calib}: no P1"


def _short_poses(kitti: Path) -> str:
    poses = kitti / "poses/00.txt"
    poses.write_text("".join(poses.read_text().splitlines(True)[:2]))
    return f"{poses}: 2 poses but 3 frames in {kitti}/sequences/00/image_0 (frame 000002.png has no pose"


def _remove_left_camera(kitti: Path) -> str:
    import shutil

    shutil.rmtree(kitti / "sequences/12/image_0")
    return "sequences/12/image_0: camera folder missing"


def _frame_gap(kitti: Path) -> str:
    (kitti / "sequences/00/image_0/000001.png").unlink()
    return f"{kitti}/sequences/00/image_0/000001.png: no such frame, but 000002.png exists"


def _mixed_sizes_in_a_camera(kitti: Path) -> str:
    png = kitti / "sequences/00/image_0/000002.png"
    png.write_bytes(tiny_png(np.random.default_rng(3), w=44))
    return f"{png}: 44x12 but 000000.png is 40x12 (one size per camera)"


def _right_of_another_size(kitti: Path) -> str:
    rng = np.random.default_rng(4)
    for k in range(2):
        (kitti / f"sequences/12/image_1/{k:06d}.png").write_bytes(tiny_png(rng, h=13))
    return f"{kitti}/sequences/12/image_1/000000.png: 40x13 but {kitti}/sequences/12/image_0/000000.png is 40x12"


def _p1_not_rectified(kitti: Path) -> str:
    calib = kitti / "sequences/12/calib.txt"
    lines = calib.read_text().splitlines()
    P1 = lines[1].split()
    P1[1] = "700.0"  # another focal length than P0's: not a rectified partner
    calib.write_text("\n".join([lines[0], " ".join(P1), *lines[2:]]) + "\n")
    return f"{calib}:2: P1 is not a rectified stereo partner of P0: the 3x3 K parts differ"


BAD_PARAMS = {
    "unknown source": ("source: foo", [], "data.source: expected one of 'synthetic', 'kitti', 'local', got 'foo'"),
    "unquoted id": (
        "source: local\nsequences: [08]",
        [],
        "data.sequences[0]: expected a quoted sequence id such as '08'",
    ),
    "unknown kitti id": (
        "source: kitti\nsequences: ['22']",
        [],
        "data.sequences: '22' is not a KITTI odometry sequence",
    ),
    "unknown local id": (
        "source: local\nsequences: ['00', '30']\nlocal: {root: /x}",
        [],
        "'30' is not a KITTI odometry",
    ),
    "not http": (
        "source: kitti\nsequences: ['00']\nkitti: {base_url: 'file:///srv/kitti'}",
        [],
        "data.kitti.base_url: expected an http:// or https:// URL, got 'file:///srv/kitti'",
    ),
    "empty root": ("source: local\nsequences: ['00']", [], "data.local.root: empty"),
    "unknown camera": ("cameras: [image_9]", [], "data.cameras: unknown camera 'image_9'"),
    "synthetic colour": ("cameras: [image_0, image_2]", [], "the synthetic source renders image_0 and image_1 only"),
    "bad --source": ("", ["--source", "kity"], "--source: expected one of 'synthetic', 'kitti', 'local', got 'kity'"),
    "bad --sequence": ("", ["--sequence", "8"], "--sequence: expected a two-digit sequence id such as '08', got '8'"),
    "option of another source": ("source: synthetic", ["--root", "/x"], "--root: applies to the local source"),
}


@pytest.mark.parametrize("case", list(BAD_PARAMS))
def test_bad_params_are_one_line_and_nothing_written(tmp_path, case):
    data, args, message = BAD_PARAMS[case]
    params = _params(tmp_path / "params.yaml", data or "source: synthetic")
    out = tmp_path / "raw"
    result = _run("--params", str(params), "--out", str(out), *args)
    assert result.exit_code == 2
    _one_error_line(result.stderr, message)
    assert not out.exists()


BREAKERS = [
    _truncate_png,
    _drop_p1,
    _short_poses,
    _remove_left_camera,
    _frame_gap,
    _mixed_sizes_in_a_camera,
    _right_of_another_size,
    _p1_not_rectified,
]


@pytest.mark.parametrize("breaker", BREAKERS, ids=[b.__name__.strip("_") for b in BREAKERS])
def test_bad_local_folder_is_one_line_and_nothing_written(tmp_path, kitti, breaker):
    message = breaker(kitti)
    out = tmp_path / "raw"
    out.mkdir()
    (out / "previous").write_text("an earlier run's output")
    result = _run("--params", str(_local_params(tmp_path, kitti)), "--out", str(out))
    assert result.exit_code == 2
    _one_error_line(result.stderr, message)
    assert sorted(p.name for p in out.iterdir()) == ["previous"]  # the old output stays, nothing new under it
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".raw.")]  # no temporary left behind


def test_a_partial_local_folder_is_accepted_with_one_line(tmp_path, kitti):
    """00: three left frames, one right frame, poses and times of three; 12 cut by --max-frames."""
    for k in (1, 2):
        (kitti / f"sequences/00/image_1/{k:06d}.png").unlink()
    out = tmp_path / "raw"
    result = _run("--params", str(_local_params(tmp_path, kitti)), "--out", str(out), "--max-frames", "2")
    assert result.exit_code == 0, result.output
    notes = [line for line in result.stderr.splitlines() if line.startswith("sequence ")]
    assert notes == [
        "sequence 00: 2 frames (image_0); image_1 1 frames; cut to the frames present: times.txt 3 -> 2 "
        "lines, 00.txt 3 -> 2 lines"
    ], result.stderr  # one line, whatever the terminal's width
    assert len(list((out / "sequences/00/image_0").iterdir())) == 2
    assert len(list((out / "sequences/00/image_1").iterdir())) == 1
    assert len((out / "poses/00.txt").read_text().splitlines()) == 2


def test_kitti_source_with_max_frames_fetches_only_those_frames(tmp_path):
    from tests.data._kitti_archives import member_ranges

    tree = make_kitti_tree(tmp_path / "tree", {"04": 5}, cameras=("image_0", "image_1"))
    files = build_archives(tree)
    cfg = ServerConfig(files=files)
    params = _params(tmp_path / "params.yaml", "source: kitti\nsequences: ['04']\nmax_frames: 2")
    out = tmp_path / "raw"
    with serve(cfg) as url:
        result = _run("--params", str(params), "--out", str(out), "--base-url", url, "--cache", str(tmp_path / "c"))
    assert result.exit_code == 0, result.output
    for cam in ("image_0", "image_1"):
        assert sorted(p.name for p in (out / "sequences/04" / cam).iterdir()) == ["000000.png", "000001.png"]
    assert len((out / "poses/04.txt").read_text().splitlines()) == 2
    assert (out / "sequences/04/times.txt").read_text() == "".join(
        (tree / "sequences/04/times.txt").read_text().splitlines(True)[:2]
    )
    spans = member_ranges(files["data_odometry_gray.zip"])
    fetched = {
        name
        for s in cfg.log
        if s.path.endswith("gray.zip")
        for name, (a, b) in spans.items()
        if a < s.end and s.start < b
    }
    assert fetched == {f"dataset/sequences/04/{cam}/00000{k}.png" for cam in ("image_0", "image_1") for k in (0, 1)}
    notes = [line for line in result.stderr.splitlines() if line.startswith("sequence 04: ")]
    assert notes == [
        "sequence 04: 2 frames (image_0); cut to the frames present: times.txt 5 -> 2 lines, 04.txt 5 -> 2 lines"
    ], result.stderr


def test_kitti_http_errors_are_one_line(tmp_path):
    cfg = ServerConfig(files={}, status={"data_odometry_calib.zip": 403})
    params = _params(tmp_path / "params.yaml", "source: kitti\nsequences: ['00']\nkitti: {retries: 0}")
    with serve(cfg) as url:
        result = _run("--params", str(params), "--out", str(tmp_path / "raw"), "--base-url", url)
    assert result.exit_code == 1
    _one_error_line(result.stderr, "data_odometry_calib.zip: HTTP 403 Forbidden")


# --------------------------------------------------------------------------------------------
# Real DVC


def _dvc(repo: Path, *args: str) -> str:
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", "PATH": f"{DVC.parent}{os.pathsep}{os.environ['PATH']}"}
    proc = subprocess.run([str(DVC), *args], cwd=repo, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout + proc.stderr


def test_dvc_notices_changes_in_a_linked_local_folder(tmp_path, kitti):
    yaml = YAML()
    stage = yaml.load((ROOT / "dvc.yaml").read_text())["stages"]["download"]
    assert stage["outs"] == [{"data/raw": {"cache": False}}]
    repo = tmp_path / "repo"
    repo.mkdir()
    subprocess.run(["git", "init", "-q"], cwd=repo, check=True)
    _dvc(repo, "init", "-q")
    params = yaml.load((ROOT / "params.yaml").read_text())  # every key the stage declares must be there
    data = params["data"]
    data["source"], data["sequences"], data["local"]["root"] = "local", ["00", "12"], str(kitti)
    with open(repo / "params.yaml", "w") as f:
        yaml.dump({"folds": ["00"], "data": data, "real": params["real"]}, f)
    # The project's download stage, run from this interpreter (the repo holds no copy of the code).
    stage = dict(stage)
    stage["cmd"] = f"{sys.executable} -m stages.download --params params.yaml --out data/raw"
    stage.pop("deps")
    with open(repo / "dvc.yaml", "w") as f:
        yaml.dump({"stages": {"download": stage}}, f)

    _dvc(repo, "repro")
    assert (repo / "data/raw/sequences/00/image_0/000000.png").is_symlink()
    assert "didn't change" in _dvc(repo, "repro")
    assert "up to date" in _dvc(repo, "status")
    assert not (repo / ".dvc/cache").exists() or not any((repo / ".dvc/cache").rglob("*"))  # nothing copied

    png = kitti / "sequences/00/image_0/000001.png"
    os.utime(png, (1e9, 1e9))  # a new mtime alone: DVC re-hashes the linked file, finds the same content
    assert "up to date" in _dvc(repo, "status")
    png.write_bytes(tiny_png(np.random.default_rng(99)))
    status = _dvc(repo, "status")
    assert "download" in status and "modified" in status and "data/raw" in status

    _dvc(repo, "repro")
    assert "up to date" in _dvc(repo, "status")
    times = kitti / "sequences/12/times.txt"
    times.write_text(times.read_text().replace("1.000000e-01", "1.100000e-01"))
    assert "modified" in _dvc(repo, "status")


def test_max_frames_for_the_synthetic_source_caps_the_rendered_frames(tmp_path):
    from wganvo.config import DataConfig, SyntheticConfig
    from wganvo.data.sources import synthetic_frames

    assert synthetic_frames(DataConfig(max_frames=0, synthetic=SyntheticConfig(frames=30))) == 30
    assert synthetic_frames(DataConfig(max_frames=50, synthetic=SyntheticConfig(frames=30))) == 30
    assert synthetic_frames(DataConfig(max_frames=2, synthetic=SyntheticConfig(frames=30))) == 2
    params = _params(tmp_path / "params.yaml", "source: synthetic\nmax_frames: -1")
    result = _run("--params", str(params), "--out", str(tmp_path / "raw"))
    assert result.exit_code == 2
    _one_error_line(result.stderr, "data.max_frames: -1 is out of range (allowed: >= 0)")
