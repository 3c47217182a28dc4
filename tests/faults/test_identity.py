"""Identity by content (issue 20, class 1): whatever a table's metadata says, the evaluation refuses
a table that shares data with what the model trained on (the same content relabelled, a prefix, a
part, a mirror image), as the held-out fold or as cross data; a table or model without its
checksum or provenance is refused, naming the file. Cases are generated: every way to derive a
table from a training table, times every way to score it."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pytest
import torch
from typer.testing import CliRunner

from stages.cli import app
from tests.faults._project import errors_of
from wganvo.data.frames import open_frames, write_frames
from wganvo.errors import DataError
from wganvo.models.export import tensor_digest


def _derive(src, how: str):
    """(images, poses) of a table derived from training table `src` by `how`."""
    n = len(src)
    cut = {
        "prefix2": slice(0, 2),
        "prefix_half": slice(0, n // 2),
        "all_but_last": slice(0, n - 1),
        "middle": slice(n // 3, 2 * n // 3),
        "suffix": slice(n - 3, n),
        "copy": slice(0, n),
    }
    if how == "flipped":
        return np.ascontiguousarray(src.images[:, :, ::-1]), src.poses
    if how == "one_frame_inside":  # a fresh sequence with one training frame slipped in
        images = np.ascontiguousarray(np.random.default_rng(0).integers(0, 256, src.images.shape, np.uint8))
        images[5] = src.images[7]
        return images, src.poses
    return np.ascontiguousarray(src.images[cut[how]]), src.poses[cut[how]]


HOWS = ["copy", "prefix2", "prefix_half", "all_but_last", "middle", "suffix", "flipped", "one_frame_inside"]
SOURCES = ["00", "00m"]  # the model trained on both
MODES = ["fold", "cross"]


def _evaluate(root, table, mode, out):
    args = [
        "evaluate",
        "--model",
        str(root / "model.pt"),
        "--frames",
        str(table),
        "--fold",
        "03",
        "--run",
        "wganvo_L_beta",
        "--out",
        str(out),
        "--params",
        str(root / "params.yaml"),
    ]
    if mode == "cross":
        args += ["--cross", "05"]
    return CliRunner().invoke(app, args)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("source", SOURCES)
@pytest.mark.parametrize("how", HOWS)
def test_a_table_sharing_training_frames_is_refused_whatever_its_metadata_says(
    tiny_project, tmp_path, how, source, mode
):
    root = tiny_project
    src = open_frames(root / "frames" / f"{source}.arrow")
    images, poses = _derive(src, how)
    label = "03" if mode == "fold" else "05"
    table = tmp_path / f"{label}.arrow"
    write_frames(
        table, sequence=label, images=images, K=src.K, native_size=src.native_size, crop_box=src.crop_box, poses=poses
    )
    res = _evaluate(root, table, mode, tmp_path / "eval")
    assert res.exit_code == 2, res.output
    errors = errors_of(res.stderr)
    assert len(errors) == 1 and "model.pt" in errors[0] and "training" in errors[0], res.stderr
    assert not (tmp_path / "eval").exists()


@pytest.mark.parametrize("source", SOURCES)
def test_relabelled_metadata_with_the_data_untouched_is_caught_by_the_checksum(tiny_project, tmp_path, source):
    """The table's bytes of data stay, only `sequence` (and `mirrored`) are rewritten: its file hash
    changes, its content checksum does not."""
    root = tiny_project
    path = root / "frames" / f"{source}.arrow"
    with pa.memory_map(str(path)) as src:
        reader = pa.ipc.open_file(src)
        batch = reader.get_batch(0)
        meta = dict(reader.schema.metadata)
    meta[b"sequence"], meta[b"mirrored"] = json.dumps("03").encode(), b"false"
    relabelled = tmp_path / "03.arrow"
    batch = batch.replace_schema_metadata(meta)
    with pa.OSFile(str(relabelled), "wb") as sink, pa.ipc.new_file(sink, batch.schema) as writer:
        writer.write_batch(batch)
    assert open_frames(relabelled).sequence == "03"
    res = _evaluate(root, relabelled, "fold", tmp_path / "eval")
    errors = errors_of(res.stderr)
    assert res.exit_code == 2 and len(errors) == 1 and f"trained on {source} frames" in errors[0], res.stderr


def test_an_unrelated_table_is_scored(tiny_project, tmp_path):
    res = _evaluate(tiny_project, tiny_project / "frames" / "03.arrow", "fold", tmp_path / "eval")
    assert res.exit_code == 0, res.output
    assert (tmp_path / "eval" / "metrics.json").is_file()


@pytest.mark.parametrize("kind", ["frames", "points"])
def test_a_table_without_its_checksum_is_refused(tiny_project, tmp_path, kind):
    root = tiny_project
    if kind == "frames":
        path = root / "frames" / "03.arrow"
    else:
        from wganvo.data.points import write_points

        path = tmp_path / "src_points.arrow"
        write_points(path, sequence="03", points=[np.zeros((2, 3), np.float32)] * 3, frames=np.arange(3))
    with pa.memory_map(str(path)) as src:
        reader = pa.ipc.open_file(src)
        batch = reader.get_batch(0)
        meta = {k: v for k, v in reader.schema.metadata.items() if k != b"checksum"}
    bare = tmp_path / "bare.arrow"
    batch = batch.replace_schema_metadata(meta)
    with pa.OSFile(str(bare), "wb") as sink, pa.ipc.new_file(sink, batch.schema) as writer:
        writer.write_batch(batch)
    from wganvo.data.points import open_points

    opener = open_frames if kind == "frames" else open_points
    with pytest.raises(DataError, match=r"bare\.arrow: no content checksum"):
        opener(bare)


MODEL_KEYS = [("checksum", None), ("meta", "fold"), ("meta", "tables"), ("meta", "frame_digests")]


@pytest.mark.parametrize(("where", "key"), MODEL_KEYS)
def test_a_model_without_its_checksum_or_provenance_is_refused(tiny_project, tmp_path, where, key):
    root = tiny_project
    blob = torch.load(root / "model.pt", weights_only=True)
    if where == "checksum":
        del blob["checksum"]
    else:
        del blob["meta"][key]
        blob["checksum"] = tensor_digest(blob["state_dict"])
    torch.save(blob, tmp_path / "stripped.pt")
    res = CliRunner().invoke(
        app,
        [
            "evaluate",
            "--model",
            str(tmp_path / "stripped.pt"),
            "--frames",
            str(root / "frames/03.arrow"),
            "--fold",
            "03",
            "--run",
            "wganvo_L_beta",
            "--out",
            str(tmp_path / "eval"),
            "--params",
            str(root / "params.yaml"),
        ],
    )
    errors = errors_of(res.stderr)
    assert res.exit_code == 2 and len(errors) == 1 and "stripped.pt" in errors[0], res.stderr
    assert (key or "checksum") in errors[0]
    assert not (tmp_path / "eval").exists()


# ---- training: a fold never trains on frames of the sequence it holds out, whatever the tables say
TRAINING_HOWS = ["copy", "prefix_half", "middle", "suffix", "flipped", "one_frame_inside"]


@pytest.fixture(scope="module")
def tiny_world(tmp_path_factory):
    from tests.training.tiny_world import make_world

    return make_world(tmp_path_factory.mktemp("world"))


@pytest.mark.parametrize("mirrored", [False, True])
@pytest.mark.parametrize("how", TRAINING_HOWS)
def test_training_refuses_a_table_holding_held_out_frames(tiny_world, tmp_path, monkeypatch, how, mirrored):
    """Table 01 (or its mirror 01m) of the training set is replaced by one derived from the held-out
    sequence 03, its metadata naming 01: pretraining fold 03 stops before the first step, naming it."""
    import shutil

    from tests.training.jobs import tiny_job
    from wganvo.training.scaffold import train

    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    frames_dir, _ = tiny_world
    frames = tmp_path / "frames"
    shutil.copytree(frames_dir, frames)
    src = open_frames(frames / "03.arrow")
    images, poses = _derive(src, how)
    name = "01m" if mirrored else "01"
    (frames / f"{name}.arrow").unlink()
    write_frames(
        frames / f"{name}.arrow",
        sequence="01",
        images=images,
        K=src.K,
        native_size=src.native_size,
        crop_box=src.crop_box,
        poses=poses,
        mirrored=mirrored,
    )
    with pytest.raises(DataError, match=rf"{name}\.arrow: \d+ of its frames are frames of the held-out sequence 03"):
        train(tiny_job((frames, None), tmp_path / "out", points=False))
    assert not (tmp_path / "out").exists()


def test_training_on_other_sequences_passes_the_held_out_check(tiny_world, tmp_path, monkeypatch):
    from tests.training.jobs import tiny_job
    from wganvo.data.identity import check_held_out
    from wganvo.training.job import PRETRAIN

    job = tiny_job(tiny_world, tmp_path / "out", PRETRAIN, points=False)
    dataset = job.dataset(with_points=False)  # the control case: nothing shared, no error
    check_held_out(dataset.tables, job.data.frames_dir / "03.arrow", "03")
