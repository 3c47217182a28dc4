"""Every kind of output path (issue 20, class 3): for every output option of every stage, a folder
where a file goes, a regular file where a folder goes, an output under a regular file (one and two
levels down) and an unwritable folder give one line and a non-zero exit, and nothing is written.

The cases are generated from the stages' own options: every option naming an output is listed in
OUTPUTS (file or folder) and either has a recipe that runs its stage on the tiny project or a reason
it is not run here; an output option added to a stage and not listed fails the test."""

from __future__ import annotations

import inspect
import os
import shutil
import typing
from pathlib import Path

import pytest
from typer.testing import CliRunner

from stages.cli import COMMANDS, app
from tests.faults._project import CROP, errors_of

# Option names that are outputs (every other Path option is an input).
OUTPUT_NAMES = {
    "--out",
    "--out-mirrored",
    "--model",
    "--samples",
    "--curves",
    "--checkpoints",
    "--run-info",
    "--json",
    "--plots",
    "--plot",
}
INPUT_MODEL = {"evaluate", "infer"}  # there --model is the model read


def _output_options() -> dict[tuple[str, str], None]:
    import importlib

    found = {}
    for command, module in COMMANDS.items():
        fn = importlib.import_module(module).main
        hints = typing.get_type_hints(fn, include_extras=True)
        for name in inspect.signature(fn).parameters:
            for meta in getattr(hints[name], "__metadata__", ()):
                # Annotated[..., typer.Option("--out")]: typer keeps the first name as the default.
                decls = [*(getattr(meta, "param_decls", None) or ()), getattr(meta, "default", None)]
                for decl in decls:
                    if decl in OUTPUT_NAMES and not (decl == "--model" and command in INPUT_MODEL):
                        found[(command, decl)] = None
    return found


# (command, option) -> "file" | "folder"
OUTPUTS = {
    ("download", "--out"): "folder",
    ("preprocess", "--out"): "file",
    ("mirror", "--out"): "file",
    ("features", "--out"): "folder",
    ("triangulate", "--out"): "file",
    ("triangulate", "--out-mirrored"): "file",
    ("pretrain", "--model"): "file",
    ("pretrain", "--checkpoints"): "folder",
    ("pretrain", "--samples"): "file",
    ("pretrain", "--curves"): "folder",
    ("finetune", "--model"): "file",
    ("finetune", "--checkpoints"): "folder",
    ("finetune", "--run-info"): "file",
    ("finetune", "--curves"): "folder",
    ("evaluate", "--out"): "folder",
    ("baselines", "--out"): "folder",
    ("report", "--out"): "folder",
    ("cross-data", "--out"): "file",
    ("kitti-eval", "--json"): "file",
    ("kitti-eval", "--plots"): "folder",
    ("infer", "--out"): "file",
    ("infer", "--plot"): "file",
}

# Not run here (each is a training or a long stage on this fixture), with the writer that covers them:
# their outputs go through the same fsutil writers the run ones do (see test_writers_refuse_every_wrong_kind).
NOT_RUN = {
    "download": "renders a dataset (fsutil.atomic_dir, covered below)",
    "pretrain": "trains a GAN (fsutil.atomic_paths / atomic_path, covered below)",
    "finetune": "trains a model (fsutil.atomic_path / atomic_dir, covered below)",
    "baselines": "runs SIFT over the sequence (fsutil.atomic_path)",
    "report": "needs a finished evaluation tree (fsutil.atomic_dir / atomic_open)",
    "cross-data": "needs the cross profile's data (fsutil.atomic_path)",
}


def _args(root: Path, command: str, option: str, target: Path) -> list[str]:
    params = ["--params", str(root / "params.yaml")]
    tmp = target.parent if target.parent.exists() else root
    if command == "preprocess":
        return ["preprocess", "--raw", str(root / "raw"), "--sequence", "03", "--out", str(target), *params]
    if command == "mirror":
        return ["mirror", "--frames", str(root / "frames/03.arrow"), "--out", str(target)]
    if command == "features":
        return [
            "features",
            "--raw",
            str(root / "raw"),
            "--sequence",
            "03",
            "--out",
            str(target),
            "--workers",
            "1",
            *params,
        ]
    if command == "triangulate":
        other = "--out-mirrored" if option == "--out" else "--out"
        spare = root / "spare" / f"{os.getpid()}.arrow"
        frames = str(root / "frames/03.arrow")
        return [
            "triangulate",
            "--raw",
            str(root / "raw"),
            "--sequence",
            "03",
            "--frames",
            frames,
            "--features",
            str(root / "features/03"),
            option,
            str(target),
            other,
            str(spare),
            "--workers",
            "1",
            *params,
        ]
    if command == "evaluate":
        return [
            "evaluate",
            "--model",
            str(root / "model.pt"),
            "--frames",
            str(root / "frames/03.arrow"),
            "--fold",
            "03",
            "--run",
            "wganvo_L_beta",
            "--out",
            str(target),
            *params,
        ]
    if command == "kitti-eval":
        est = root / "est"
        est.mkdir(exist_ok=True)
        shutil.copy(root / "raw/poses/03.txt", est / "03.txt")
        return ["kitti-eval", "--gt", str(root / "raw/poses"), "--est", str(est), option, str(target)]
    if command == "infer":
        out = ["--out", str(target)] if option == "--out" else ["--out", str(tmp / "spare.txt"), "--plot", str(target)]
        return [
            "infer",
            "--model",
            str(root / "model.pt"),
            "--images",
            str(root / "raw/sequences/03/image_0"),
            "--crop",
            str(CROP[0]),
            str(CROP[1]),
            *out,
        ]
    raise AssertionError(command)


KINDS = {
    "file": ["folder_in_place", "under_file", "under_file_deep", "unwritable"],
    "folder": ["file_in_place", "under_file", "under_file_deep", "unwritable"],
}
CASES = [(c, o, k) for (c, o), kind in OUTPUTS.items() if c not in NOT_RUN for k in KINDS[kind]]


def test_every_output_option_is_listed():
    assert set(_output_options()) == set(OUTPUTS)


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None) for p in sorted(folder.rglob("*"))}


@pytest.mark.parametrize(("command", "option", "kind"), CASES)
def test_a_wrong_kind_of_output_path_is_one_line(tiny_project, tmp_path, command, option, kind):
    suffix = {"--json": ".json", "--plot": ".png", "--out": ".arrow"}.get(option, "")
    if command == "infer" and option == "--out":
        suffix = ".txt"
    work = tmp_path / "w"
    work.mkdir()
    name = f"out{suffix}"
    if kind == "folder_in_place":
        target = work / name
        target.mkdir()
        (target / "keep.txt").write_text("mine")
    elif kind == "file_in_place":
        target = work / name
        target.write_text("mine")
    elif kind == "under_file":
        (work / "blocker").write_text("mine")
        target = work / "blocker" / name
    elif kind == "under_file_deep":
        (work / "blocker").write_text("mine")
        target = work / "blocker" / "a" / "b" / name
    else:
        if os.geteuid() == 0:
            pytest.skip("running as root: a chmod-unwritable folder is writable (tested as a normal user only)")
        locked = work / "locked"
        locked.mkdir()
        locked.chmod(0o555)
        target = locked / name
    before = _snapshot(work)
    res = CliRunner().invoke(app, _args(tiny_project, command, option, target))
    try:
        assert res.exit_code != 0, res.output
        assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
        errors = errors_of(res.stderr)
        assert len(errors) == 1, res.stderr
        assert _snapshot(work) == before, "something was written"
    finally:
        if kind == "unwritable":
            (work / "locked").chmod(0o755)


# The fsutil writers every stage's outputs go through, for the stages not run above.
def _writers():
    import numpy as np

    from wganvo import fsutil

    def paths(p: Path) -> None:
        with fsutil.atomic_paths([p.parent / "first.txt", p]) as temps:
            for t in temps:
                t.write_text("x")

    def folder(p: Path) -> None:
        with fsutil.atomic_dir(p) as tmp:
            (tmp / "a.txt").write_text("x")

    return {
        "atomic_open": ("file", lambda p: fsutil.atomic_open(p, "w").__enter__().write("x")),
        "write_json": ("file", lambda p: fsutil.write_json(p, {"a": 1})),
        "write_csv": ("file", lambda p: fsutil.write_csv(p, {"a": [1, 2]})),
        "write_png": ("file", lambda p: fsutil.write_png(p, np.zeros((4, 4), np.uint8))),
        "atomic_paths": ("file", paths),
        "atomic_dir": ("folder", folder),
    }


WRITERS = _writers()


@pytest.mark.parametrize("kind", ["in_place", "under_file", "under_file_deep"])
@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_writers_refuse_every_wrong_kind(tmp_path, writer, kind):
    from wganvo.errors import WganvoError

    what, fn = WRITERS[writer]
    work = tmp_path / "w"
    work.mkdir()
    if kind == "in_place":
        target = work / "out"
        if what == "file":
            target.mkdir()
        else:
            target.write_text("mine")
    else:
        (work / "blocker").write_text("mine")
        target = work / "blocker" / ("out" if kind == "under_file" else "a/b/out")
    before = _snapshot(work)
    with pytest.raises(WganvoError) as e:
        fn(target)
    named = target if kind == "in_place" else work / "blocker"  # the output, or what is in its way
    assert "\n" not in str(e.value) and str(named) in str(e.value)
    assert _snapshot(work) == before
