"""The real folder in the training pool (params `real`), on the shared real slice (../shared/kitti).

- download links real.root's sequences into the raw dataset as rXX beside the synthetic world's, poses
  only for real.sequences; an unlabelled sequence's pose file is never read (a copy of the folder
  without it works, and so does one where it is garbage);
- a tiny pool of synthetic and real tables trains: the GAN and the simultaneous variant on every table
  but the held-out real 00's (the unlabelled one's included), the pose models on the labelled ones only;
- a real fold's frames reach no training set by content, also when the same folder is the cross folder;
- bad `real` params give one line and exit 2 before any work.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from stages.cli import app
from tests.shared_data import SHARED_KITTI
from wganvo.config import PreprocessConfig, from_dict, load_params
from wganvo.data.frames import open_frames
from wganvo.data.identity import frame_digests
from wganvo.data.mirror import mirror_table
from wganvo.data.preprocess import preprocess_sequence
from wganvo.errors import ConfigError

FRAMES = 12  # data.max_frames: the first frames of every sequence, synthetic and real

pytestmark = pytest.mark.skipif(not SHARED_KITTI.is_dir(), reason="../shared/kitti is not present")


def _params(root: Path, real_root: Path | str, **sections) -> Path:
    """A tiny project's params.yaml: synthetic 00 and 01 beside the real folder's sequences."""
    import yaml

    params = {
        "folds": ["r00"],
        "runs": ["only_vo_L_beta", "wganvo_L_beta"],
        "data": {"sequences": ["00", "01"], "max_frames": FRAMES, "synthetic": {"frames": FRAMES, "workers": 1}},
        "preprocess": {"workers": 1},
        "train": {"device": "cpu", "batch": 4},
        "pretrain": {"iterations": 2, "checkpoint_every": 2, "log_every": 1, "sample_every": 0, "samples": 4},
        "finetune": {
            "iterations": {"wganvo_L_beta": 2, "only_vo_L_beta": 2, "simultaneous_L_beta": 2, "wganvo_L_p": 2},
            "warmup": 0,
            "checkpoint_every": 2,
            "log_every": 1,
        },
        "real": {"root": str(real_root), "sequences": ["00", "01"], "unlabelled": ["06"]},
        "tracking": {"uri": f"sqlite:///{root / 'mlflow.db'}"},
    }
    for key, value in sections.items():
        params[key] = {**params.get(key, {}), **value} if isinstance(value, dict) else value
    path = root / "params.yaml"
    root.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(params))
    return path


def _cli(root: Path, *args: str):
    old = Path.cwd()
    os.chdir(root)  # a relative real.root is relative to the project root (where DVC runs the stages)
    try:
        return CliRunner().invoke(app, list(args))
    finally:
        os.chdir(old)


def _one_line(result, *needles: str) -> str:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.exit_code == 2 and len(lines) == 1, (result.exit_code, result.stderr)
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def _copy_slice(dest: Path, sequences=("00", "01", "06"), poses=("00", "01")) -> Path:
    """A KITTI folder of links to the shared slice's `sequences`, with only the pose files of `poses`."""
    for s in sequences:
        src = SHARED_KITTI / "sequences" / s
        for cam in ("image_0", "image_1"):
            if (src / cam).is_dir():
                (dest / "sequences" / s / cam).mkdir(parents=True)
                for f in sorted((src / cam).glob("*.png"))[:FRAMES]:
                    os.symlink(f, dest / "sequences" / s / cam / f.name)
        for name in ("calib.txt", "times.txt"):
            os.symlink(src / name, dest / "sequences" / s / name)
    (dest / "poses").mkdir()
    for s in poses:
        os.symlink(SHARED_KITTI / "poses" / f"{s}.txt", dest / "poses" / f"{s}.txt")
    return dest


@pytest.fixture(scope="module")
def pool(tmp_path_factory):
    """download (synthetic 00, 01 + real 00, 01 labelled, 06 unlabelled, from a copy of the slice with no
    pose file for 06), then preprocess and mirror every sequence, as the stages do."""
    root = tmp_path_factory.mktemp("pool")
    real = _copy_slice(root / "kitti")
    _params(root, "kitti")
    result = _cli(root, "download", "--params", "params.yaml", "--out", "data/raw")
    assert result.exit_code == 0, result.stderr
    for seq in ("00", "01", "r00", "r01", "r06"):
        table = root / "data" / "frames" / f"{seq}.arrow"
        preprocess_sequence(root / "data" / "raw", seq, table, PreprocessConfig(workers=1))
        mirror_table(table, table.with_name(f"{seq}m.arrow"))
    assert not (real / "poses" / "06.txt").exists()
    return root


@pytest.mark.slow  # renders, links and trains: a minute
def test_download_links_real_sequences_under_their_own_ids(pool):
    raw = pool / "data" / "raw"
    assert sorted(p.name for p in (raw / "sequences").iterdir()) == ["00", "01", "r00", "r01", "r06"]
    assert sorted(p.name for p in (raw / "poses").iterdir()) == ["00.txt", "01.txt", "r00.txt", "r01.txt"]
    link = raw / "sequences" / "r00" / "image_0" / "000000.png"
    assert link.is_symlink() and Path(os.readlink(link)).parent.parent.name == "00"
    tables = {s: open_frames(pool / "data" / "frames" / f"{s}.arrow") for s in ("00", "r00", "r06")}
    assert tables["r00"].sequence == "r00" and tables["00"].sequence == "00"
    assert tables["r06"].poses is None and tables["r00"].poses is not None  # unlabelled: no poses at all
    assert len(tables["r00"]) == FRAMES and tables["r00"].native_size == (1241, 376)
    assert np.intersect1d(frame_digests(tables["00"].images), frame_digests(tables["r00"].images)).size == 0


@pytest.mark.slow  # renders, links and trains: a minute
def test_an_unlabelled_sequences_pose_file_is_never_read(pool, tmp_path):
    """The unlabelled 06 with a garbage pose file: download passes, and its raw copy holds no poses."""
    real = _copy_slice(tmp_path / "kitti")
    (real / "poses" / "06.txt").write_text("not a pose file\n")
    _params(tmp_path, real, data={"sequences": ["00"]})
    result = _cli(tmp_path, "download", "--params", "params.yaml", "--out", "data/raw")
    assert result.exit_code == 0, result.stderr
    assert not (tmp_path / "data" / "raw" / "poses" / "r06.txt").exists()
    # labelled, the same garbage is read and refused, in one line
    _params(tmp_path, real, data={"sequences": ["00"]}, real={"sequences": ["00", "06"], "unlabelled": []})
    bad = _cli(tmp_path, "download", "--params", "params.yaml", "--out", "data/raw2")
    _one_line(bad, "06.txt")
    assert not (tmp_path / "data" / "raw2").exists()


def _train(root: Path, fold: str, run: str, frames: Path | None = None) -> dict:
    """Train one tiny run of `fold` from the project's tables; the exported model's meta."""
    import torch

    out = root / "models" / fold / run
    frames = frames or root / "data" / "frames"
    common = ["--params", "params.yaml", "--fold", fold, "--seed", "0", "--frames", str(frames)]
    if run == "pretrain":
        args = ["pretrain", *common, "--model", f"{out}/gan.pt", "--checkpoints", f"{out}/ck"]
        model = out / "gan.pt"
    else:
        args = ["finetune", *common, "--run", run, "--model", f"{out}/model.pt", "--checkpoints", f"{out}/ck"]
        args += ["--run-info", f"{out}/run.json"]
        model = out / "model.pt"
    result = _cli(root, *args)
    if result.exit_code != 0:
        raise AssertionError(result.stderr)
    return torch.load(model, map_location="cpu", weights_only=False)["meta"]


def _names(meta: dict) -> set[str]:
    return {t["name"].split()[0] for t in meta["tables"]}


@pytest.mark.slow  # renders, links and trains: a minute
def test_a_pool_of_synthetic_and_real_tables_trains_without_the_real_fold(pool):
    gan = _train(pool, "r00", "pretrain")
    assert _names(gan) == {"00", "00m", "01", "01m", "r01", "r01m", "r06", "r06m"}  # r06: unlabelled, GAN only
    pose = _train(pool, "r00", "only_vo_L_beta")
    assert _names(pose) == {"00", "00m", "01", "01m", "r01", "r01m"}
    simultaneous = _train(pool, "r00", "simultaneous_L_beta")  # its critic sees the unlabelled frames too
    assert _names(simultaneous) == _names(gan)
    held = frame_digests(open_frames(pool / "data" / "frames" / "r00.arrow").images)
    for meta in (gan, pose):
        assert not {t["sequence"] for t in meta["tables"]} & {"r00"}
    from wganvo.data.identity import unpack_digests

    assert np.intersect1d(unpack_digests(pose["frame_digests"], "model.pt"), held).size == 0
    # a synthetic fold trains on the real sequences, real 00 included, and the synthetic 00 is not r00
    synthetic = _train(pool, "01", "only_vo_L_beta")
    assert _names(synthetic) == {"00", "00m", "r00", "r00m", "r01", "r01m"}


@pytest.mark.slow  # renders, links and trains: a minute
def test_a_copy_of_the_real_fold_under_another_name_is_refused(pool, tmp_path):
    """Real 01's table replaced by 00's frames, metadata and all renamed: fold r00 refuses to train, by
    content, before any step; the same copy in the unlabelled 06's place stops the GAN."""
    from wganvo.data.frames import write_frames

    for name, run in (("r01", "only_vo_L_beta"), ("r06m", "pretrain")):
        frames = tmp_path / name
        shutil.copytree(pool / "data" / "frames", frames)
        src = open_frames(frames / "r00.arrow")
        mirrored = name.endswith("m")
        images = src.images[:, :, ::-1] if mirrored else src.images
        (frames / f"{name}.arrow").unlink()
        write_frames(
            frames / f"{name}.arrow",
            sequence=name.rstrip("m"),
            images=np.ascontiguousarray(images[2:]),
            K=src.K,
            native_size=src.native_size,
            crop_box=src.crop_box,
            poses=None if name.startswith("r06") else src.poses[2:],
            mirrored=mirrored,
        )
        with pytest.raises(
            AssertionError, match=rf"{name}\.arrow: {FRAMES - 2} of its frames are frames of the held-out"
        ):
            _train(pool, "r00", run, frames=frames)


@pytest.mark.slow  # renders, links and trains: a minute
def test_the_real_fold_stays_out_when_the_same_folder_is_the_cross_folder(pool, tmp_path):
    """cross.root = real.root, cross 00 = real 00: the cross table holds r00's very frames (scoring fold
    r00's models on it is scoring the held-out sequence), and no training set of fold r00 holds them."""
    root = tmp_path / "p"
    shutil.copytree(pool / "data", root / "data", symlinks=True)
    shutil.copytree(pool / "kitti", root / "kitti", symlinks=True)
    _params(root, "kitti", cross={"root": "kitti", "sequences": ["00"], "max_frames": FRAMES})
    result = _cli(
        root, "cross-data", "--sequence", "00", "--raw", "data/cross/raw/00", "--out", "data/cross/frames/00.arrow"
    )
    assert result.exit_code == 0, result.stderr
    cross = frame_digests(open_frames(root / "data" / "cross" / "frames" / "00.arrow").images)
    held = frame_digests(open_frames(root / "data" / "frames" / "r00.arrow").images)
    assert np.array_equal(cross, held)
    meta = _train(root, "r00", "pretrain")
    assert "r00" not in {t["sequence"] for t in meta["tables"]}
    from wganvo.data.identity import unpack_digests

    pose = _train(root, "r00", "only_vo_L_beta")
    assert np.intersect1d(unpack_digests(pose["frame_digests"], "model.pt"), cross).size == 0


# ---- bad real params: one line, exit 2, before any work


def test_a_missing_real_root_is_one_line(tmp_path):
    _params(tmp_path, tmp_path / "nowhere")
    _one_line(_cli(tmp_path, "download", "--params", "params.yaml", "--out", "data/raw"), "real.root", "nowhere")
    assert not (tmp_path / "data").exists()


def test_a_sequence_not_in_the_folder_is_one_line(tmp_path):
    real = _copy_slice(tmp_path / "kitti")
    _params(tmp_path, real, real={"sequences": ["00", "05"]})
    line = _one_line(_cli(tmp_path, "download", "--params", "params.yaml", "--out", "data/raw"), "real.sequences")
    assert "'05'" in line and "00, 01, 06" in line
    _params(tmp_path, real, real={"unlabelled": ["02"]})
    _one_line(_cli(tmp_path, "download", "--params", "params.yaml", "--out", "data/raw"), "real.unlabelled", "'02'")
    assert not (tmp_path / "data").exists()


def test_a_labelled_sequence_without_poses_is_one_line(tmp_path):
    real = _copy_slice(tmp_path / "kitti")
    _params(tmp_path, real, real={"sequences": ["00", "06"], "unlabelled": []})
    _one_line(_cli(tmp_path, "download", "--params", "params.yaml", "--out", "data/raw"), "real.sequences", "'06'")
    assert not (tmp_path / "data").exists()


def test_a_real_fold_without_stereo_frames_is_one_line(tmp_path):
    """Real 02 of the slice has no right camera: the baselines could not score it, after every training run."""
    real = _copy_slice(tmp_path / "kitti", sequences=("00", "02"), poses=("00", "02"))
    _params(tmp_path, real, folds=["r02"], real={"sequences": ["00", "02"], "unlabelled": []})
    line = _one_line(_cli(tmp_path, "download", "--params", "params.yaml", "--out", "data/raw"), "folds: 'r02'")
    assert "0 frames with both image_0 and image_1" in line and "at least 3" in line
    assert not (tmp_path / "data").exists()
    _params(tmp_path, real, folds=["r00"], real={"sequences": ["00", "02"], "unlabelled": []})  # in training: fine
    result = _cli(tmp_path, "download", "--params", "params.yaml", "--out", "data/raw")
    assert result.exit_code == 0, result.stderr
    assert (tmp_path / "data" / "raw" / "sequences" / "r02" / "image_0").is_dir()


@pytest.mark.parametrize(
    "real, folds, needle",
    [
        ({"sequences": ["00", "01"], "unlabelled": ["01"]}, ["r00"], "real.unlabelled: 01 also in real.sequences"),
        ({"sequences": ["01"], "unlabelled": []}, ["r00"], "folds: 'r00' is a real sequence"),
        ({"sequences": [], "unlabelled": ["00"]}, ["r00"], "folds: 'r00' is a real sequence"),
        ({"root": "", "sequences": ["00"]}, ["03"], "real.root: empty"),
    ],
)
def test_bad_real_params_are_one_line_before_any_work(tmp_path, real, folds, needle):
    _params(tmp_path, SHARED_KITTI, folds=folds, real=real)
    with pytest.raises(ConfigError, match=needle):
        load_params(tmp_path / "params.yaml")
    for args in (
        ["download", "--params", "params.yaml", "--out", "data/raw"],
        [
            "pretrain",
            "--params",
            "params.yaml",
            "--fold",
            folds[0],
            "--frames",
            "data/frames",
            "--model",
            "m/gan.pt",
            "--checkpoints",
            "m/ck",
        ],
    ):
        _one_line(_cli(tmp_path, *args), needle)
    assert not (tmp_path / "data").exists() and not (tmp_path / "m").exists()


def test_a_real_fold_id_is_checked_like_any_id():
    base = {"data": {"sequences": ["00"]}, "real": {"root": "k", "sequences": ["00"]}}
    assert from_dict_params({**base, "folds": ["r00", "00"]}).folds == ("r00", "00")
    for bad in ("r0", "rr00", "R00", "r00m"):
        with pytest.raises(ConfigError, match="folds"):
            from_dict_params({**base, "folds": [bad]})


def from_dict_params(data: dict):
    from wganvo.config import Params

    return from_dict(Params, data)
