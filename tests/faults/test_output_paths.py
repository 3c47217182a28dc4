"""Every kind of output path (issue 20, class 3): for every output option of every stage, a folder
where a file goes, a regular file where a folder goes, an output under a regular file (one and two
levels down) and an unwritable folder give one line naming the output (or what is in its way) and a
non-zero exit, and nothing is written: neither that output nor the stage's others, and the user's
files in the way are untouched.

The cases are generated from the stages' own options: every option naming an output is listed in
OUTPUTS (file or folder) and has a recipe that runs its stage, as the real command, on the tiny
project; an output option added to a stage and not listed fails the test. The unwritable-folder
cases run the command as a process of an unprivileged user (see _run_unprivileged)."""

from __future__ import annotations

import inspect
import json
import os
import shutil
import subprocess
import sys
import tempfile
import typing
from pathlib import Path

import pytest
from typer.testing import CliRunner

from stages.cli import COMMANDS, app
from tests.faults._project import CROP, errors_of

# Option names that are outputs, beside every option whose help starts with "output" (every other option is
# an input).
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
                said = str(getattr(meta, "help", None) or "").startswith("output")
                for decl in decls:
                    if not isinstance(decl, str) or not decl.startswith("--"):
                        continue
                    if said or (decl in OUTPUT_NAMES and not (decl == "--model" and command in INPUT_MODEL)):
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
    ("pretrain", "--snapshots"): "folder",
    ("pretrain", "--run-info"): "file",
    ("finetune", "--model"): "file",
    ("finetune", "--checkpoints"): "folder",
    ("finetune", "--run-info"): "file",
    ("finetune", "--curves"): "folder",
    ("gan-quality", "--out"): "file",
    ("gan-quality", "--curves"): "folder",
    ("gan-quality", "--figure"): "file",
    ("evaluate", "--out"): "folder",
    ("baselines", "--out"): "folder",
    ("report", "--out"): "folder",
    ("cross-data", "--raw"): "folder",
    ("cross-data", "--out"): "file",
    ("kitti-eval", "--json"): "file",
    ("kitti-eval", "--plots"): "folder",
    ("infer", "--out"): "file",
    ("infer", "--plot"): "file",
    ("results", "--out"): "file",
}

# The name an output gets in a case (its suffix is what the stage expects).
NAMES = {
    "--model": "model.pt",
    "--samples": "samples.png",
    "--run-info": "mlflow_run.json",
    "--json": "scores.json",
    "--plot": "plot.png",
    "--figure": "quality.png",
    "--out-mirrored": "03m.arrow",
}


def _name(command: str, option: str) -> str:
    if option == "--out" and OUTPUTS[(command, option)] == "file":
        return {"infer": "trajectory.txt", "results": "results.md", "gan-quality": "quality.json"}.get(
            command, "03.arrow"
        )
    return NAMES.get(option, option.strip("-"))


# The stages' inputs beyond the tiny project: a params file whose training is a step of a narrow model
# (MLflow store and cross-evaluation folder in the same folder), and an evaluation tree for the report.
PARAMS = """\
folds: ['03']
seeds: [0]
runs: [wganvo_L_beta]
data: {{sequences: ['00', '03']}}
preprocess: {{crop: [{crop[0]}, {crop[1]}]}}
evaluate: {{batch: 8, timing_frames: 2, warmup: 1, throughput_batch: 4}}
train: {{device: cpu, batch: 4}}
model: {{width: 0.125}}
pretrain: {{iterations: 1, checkpoint_every: 1, log_every: 1, sample_every: 1, samples: 4}}
finetune: {{iterations: {{wganvo_L_beta: 1, only_vo_L_beta: 1}}, checkpoint_every: 1, log_every: 1, warmup: 0}}
features: {{workers: 1}}
tracking: {{uri: 'sqlite:///{db}'}}
cross: {{root: '{raw}', sequences: ['03']}}
"""


@pytest.fixture(scope="module")
def inputs(tiny_project):
    """A folder every user can read: the tiny project (p/), the params, the evaluation tree and the cases (the
    unwritable-folder cases run as another user, and pytest's own temporary folders are the owner's only)."""
    root = Path(tempfile.mkdtemp(prefix="wganvo-output-paths-"))
    try:
        root.chmod(0o755)
        shutil.copytree(tiny_project, root / "p", symlinks=True)
        (root / "cases").mkdir()
        params = PARAMS.format(crop=CROP, db=root / "mlflow.db", raw=root / "p/raw")
        (root / "params.yaml").write_text(params)
        # the report's: no cross sequences (it would look for their evaluations)
        (root / "report.yaml").write_text("".join(k for k in params.splitlines(True) if not k.startswith("cross:")))
        ev = root / "eval"
        evaluate = _recipe(root, "evaluate", {"--out": ev / "03/wganvo_L_beta/s0"})
        baselines = _recipe(root, "baselines", {"--out": ev / "03/baselines"})
        # gan-quality's inputs: a pretrain's snapshots and an Only-VO model (its params list only_vo_L_beta)
        (root / "quality.yaml").write_text(params.replace("runs: [wganvo_L_beta]", "runs: [only_vo_L_beta]"))
        pretrain = _recipe(root, "pretrain", {"--model": root / "q/gan.pt", "--checkpoints": root / "q/ck"})
        pretrain += ["--snapshots", str(root / "q/snapshots")]
        vo = {"--model": root / "q/vo.pt", "--checkpoints": root / "q/vo", "--run-info": root / "q/vo.json"}
        finetune = _recipe(root, "finetune", vo)
        for args in (evaluate, baselines, pretrain, finetune):
            res = CliRunner().invoke(app, args)
            assert res.exit_code == 0, res.output
        yield root
    finally:
        shutil.rmtree(root)


def _recipe(inputs: Path, command: str, out: dict[str, Path]) -> list[str]:
    """The command line of `command` on the tiny project writing its outputs to `out` (option -> path)."""
    root = inputs / "p"
    params = ["--params", str(inputs / "params.yaml")]
    raw, frames, table = str(root / "raw"), str(root / "frames"), str(root / "frames/03.arrow")
    outs = [str(a) for option, path in out.items() for a in (option, path)]
    training = ["--fold", "03", "--frames", frames, "--iterations", "1", "--device", "cpu", *outs, *params]
    model = ["--model", str(root / "model.pt")]
    if command == "download":
        return ["download", "--source", "synthetic", "--sequence", "03", "--frames", "4", *outs, *params]
    if command == "preprocess":
        return ["preprocess", "--raw", raw, "--sequence", "03", *outs, *params]
    if command == "mirror":
        return ["mirror", "--frames", table, *outs, *params]
    if command == "features":
        return ["features", "--raw", raw, "--sequence", "03", *outs, "--workers", "1", *params]
    if command == "triangulate":
        features = ["--features", str(root / "features/03"), "--workers", "1"]
        return ["triangulate", "--raw", raw, "--sequence", "03", "--frames", table, *features, *outs, *params]
    if command == "pretrain":
        return ["pretrain", *training]
    if command == "finetune":
        return ["finetune", "--run", "only_vo_L_beta", *training]
    if command == "gan-quality":
        q = inputs / "q"
        ins = ["--snapshots", str(q / "snapshots"), "--yardstick", str(q / "vo.pt"), "--frames", frames]
        return ["gan-quality", "--fold", "03", "--seed", "0", *ins, *outs, "--params", str(inputs / "quality.yaml")]
    if command == "evaluate":
        return ["evaluate", *model, "--frames", table, "--fold", "03", "--run", "wganvo_L_beta", *outs, *params]
    if command == "baselines":
        features = ["--features", str(root / "features/03")]
        return ["baselines", "--raw", raw, "--frames", frames, "--fold", "03", *features, *outs, "--no-track", *params]
    if command == "report":
        ev = ["--eval", str(inputs / "eval"), "--gt", str(root / "raw/poses")]
        return ["report", *ev, *outs, "--no-track", "--params", str(inputs / "report.yaml")]
    if command == "cross-data":
        return ["cross-data", "--sequence", "03", *outs, *params]
    if command == "kitti-eval":
        est = inputs / "est"
        est.mkdir(exist_ok=True)
        shutil.copy(root / "raw/poses/03.txt", est / "03.txt")
        return ["kitti-eval", "--gt", str(root / "raw/poses"), "--est", str(est), *outs]
    if command == "infer":
        images = ["--images", str(root / "raw/sequences/03/image_0"), "--crop", str(CROP[0]), str(CROP[1])]
        return ["infer", *model, *images, *outs]
    if command == "results":  # a finished run: its summary.json and params
        run = inputs / "run"
        (run / "reports").mkdir(parents=True, exist_ok=True)
        scores = {"wganvo_L_beta": {"t_rel": 9.5, "r_rel": 3.25}}
        (run / "reports" / "summary.json").write_text(json.dumps({"folds": {"03": scores}, "mean": scores}))
        shutil.copy(inputs / "params.yaml", run / "params.yaml")
        return ["results", "--project", str(run), "--section", "default", *outs]
    raise AssertionError(command)


def _args(inputs: Path, command: str, option: str, target: Path, spare: Path) -> list[str]:
    """The case's command line: `option` is `target`, the stage's other outputs (the optional ones too) are
    fresh paths under `spare`, and must not appear either."""
    out = {o: spare / _name(c, o) for (c, o) in OUTPUTS if c == command}
    out[option] = target
    return _recipe(inputs, command, out)


KINDS = {
    "file": ["folder_in_place", "under_file", "under_file_deep", "unwritable"],
    "folder": ["file_in_place", "under_file", "under_file_deep", "unwritable"],
}
CASES = [(c, o, k) for (c, o), kind in OUTPUTS.items() for k in KINDS[kind]]


def test_every_output_option_is_listed():
    assert set(_output_options()) == set(OUTPUTS)


@pytest.mark.slow
@pytest.mark.parametrize("command", sorted({c for c, _ in OUTPUTS}))
def test_every_recipe_runs_with_good_paths(inputs, tmp_path, monkeypatch, command):
    """The control of the cases below: with every output at a fresh path the recipe succeeds, so a case
    fails because of its one wrong path, not because of the recipe."""
    monkeypatch.chdir(tmp_path)
    option = next(o for c, o in OUTPUTS if c == command)
    target = tmp_path / "out" / _name(command, option)
    res = CliRunner().invoke(app, _args(inputs, command, option, target, tmp_path / "spare"))
    assert res.exit_code == 0, res.output
    assert target.exists()


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None) for p in sorted(folder.rglob("*"))}


# An unwritable folder is run as a process of an unprivileged user: root ignores permission bits. As
# root, the command runs as uid 65534 (nobody), owning the case's folder (its locked folder 0555, as a
# user's own chmod would leave it), with one capability, CAP_DAC_READ_SEARCH, so that it can start an
# interpreter installed under /root; the inputs are readable by everyone anyway (access(2), typer's
# `readable` check, ignores capabilities). Every write is checked against its uid. The probe is the
# control: the user must not be able to create a file in the folder, or the case proves nothing.
NOT_ENFORCED = 99
_DRIVER = f"""\
import os, sys
try:
    open(sys.argv[1], "x").close()
except PermissionError:
    pass
else:
    os.unlink(sys.argv[1])
    sys.exit({NOT_ENFORCED})
from stages.cli import app
sys.argv = ["wganvo", *sys.argv[2:]]
app()
"""


def _run_unprivileged(args: list[str], probe: Path, home: Path, work: Path) -> subprocess.CompletedProcess:
    """Run the command as the test's user, or as root as uid 65534 owning `work` and `home`."""
    repo = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(repo), os.environ.get("PYTHONPATH", "")])}
    env |= {"HOME": str(home), "MPLCONFIGDIR": str(home / "mpl"), "MLFLOW_TRACKING_URI": f"sqlite:///{home}/mlflow.db"}
    env.pop("DVC_ROOT", None)
    user: list[str] = []
    if os.geteuid() == 0:
        setpriv = shutil.which("setpriv")
        if setpriv is None:
            pytest.skip("running as root and setpriv (util-linux) is missing: no unprivileged user to run as")
        for path in [home, work, *work.rglob("*")]:
            os.chown(path, 65534, 65534, follow_symlinks=False)
        caps = ["--inh-caps=-all,+dac_read_search", "--ambient-caps=+dac_read_search"]
        user = [setpriv, "--reuid=65534", "--regid=65534", "--clear-groups", *caps]
    cmd = [*user, sys.executable, "-c", _DRIVER, str(probe), *args]
    return subprocess.run(cmd, env=env, cwd=home, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize(("command", "option", "kind"), CASES)
def test_a_wrong_kind_of_output_path_is_one_line(inputs, monkeypatch, command, option, kind):
    case = Path(tempfile.mkdtemp(dir=inputs / "cases"))
    case.chmod(0o755)
    monkeypatch.chdir(case)  # no timing log or MLflow store in the checkout
    work = case / "w"
    work.mkdir()
    name = _name(command, option)
    if kind == "folder_in_place":
        target = named = work / name
        target.mkdir()
        (target / "keep.txt").write_text("mine")
    elif kind == "file_in_place":
        target = named = work / name
        target.write_text("mine")
    elif kind in ("under_file", "under_file_deep"):
        named = work / "blocker"
        named.write_text("mine")
        target = named / name if kind == "under_file" else named / "a" / "b" / name
    else:
        named = work / "locked"
        named.mkdir()
        (named / "keep.txt").write_text("mine")
        target = named / name
    args = _args(inputs, command, option, target, work / "spare")
    before = _snapshot(work)
    try:
        if kind == "unwritable":
            named.chmod(0o555)
            home = case / "home"
            home.mkdir()
            res = _run_unprivileged(args, named / ".probe", home, work)
            code, stderr, output = res.returncode, res.stderr, res.stdout + res.stderr
            assert code != NOT_ENFORCED, f"{named}: writable by the unprivileged user, the case proves nothing"
        else:
            run = CliRunner().invoke(app, args)
            code, stderr, output = run.exit_code, run.stderr, run.output
            assert run.exception is None or isinstance(run.exception, SystemExit), repr(run.exception)
    finally:
        if kind == "unwritable":
            named.chmod(0o755)
    assert code not in (0, None), output
    assert "Traceback" not in stderr, stderr
    errors = errors_of(stderr)
    assert len(errors) == 1, stderr
    assert str(named) in errors[0], f"the line names neither the output nor what is in its way: {errors[0]}"
    assert _snapshot(work) == before, "something was written"


# The fsutil writers every stage's outputs go through, on their own.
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
        "check_output": ("file", fsutil.check_output),
        "check_output(folder)": ("folder", lambda p: fsutil.check_output(p, folder=True)),
        "check_outputs": ("file", lambda p: fsutil.check_outputs([p.parent / "first.txt", p], [p.parent / "d"])),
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
