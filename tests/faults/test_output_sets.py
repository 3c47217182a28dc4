"""Outputs that belong together, together (issue 20, class 6): evaluate's files, pretrain's GAN and
its samples, infer's trajectory and plot are renamed into place as a set. For every set and every
file of it, a failure injected while that file is written leaves the previous set intact (every
file byte-identical, no temporaries)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from stages.cli import app
from tests.faults._project import CROP


class Injected(RuntimeError):
    pass


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _fail_on(monkeypatch, module, name: str, call: int = 1):
    """Make `module.name` raise on its `call`-th call (1-based) after doing nothing."""
    real = getattr(module, name)
    count = {"n": 0}

    def wrapper(*args, **kwargs):
        count["n"] += 1
        if count["n"] == call:
            raise Injected(f"injected into {name}")
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, wrapper)


# ---- evaluate: every writer of write_outputs, in the order it writes
EVALUATE_WRITERS = [
    ("write_poses", 1),
    ("write_json", 1),
    ("write_json", 2),
    ("write_json", 3),
    ("plot_trajectories_topdown", 1),
    ("plot_errors_by_length", 1),
    ("write_csv", 1),
    ("write_csv", 2),
    ("write_csv", 3),
]


@pytest.fixture(scope="module")
def evaluation(tiny_project):
    from wganvo.config import EvaluateConfig
    from wganvo.data.frames import open_frames
    from wganvo.evaluation.evaluate import evaluate_model, open_evaluation

    table = tiny_project / "frames" / "03.arrow"
    critic, _, t = open_evaluation(tiny_project / "model.pt", table, "03", torch.device("cpu"))
    cfg = EvaluateConfig(batch=8, timing_frames=2, warmup=1, throughput_batch=4)
    ev = evaluate_model(critic, t.images, open_frames(table).poses, "03", "wganvo_L_beta", cfg, torch.device("cpu"))
    return ev


@pytest.mark.parametrize(("writer", "call"), EVALUATE_WRITERS)
def test_evaluate_keeps_the_old_set_when_a_file_fails(evaluation, tmp_path, monkeypatch, writer, call):
    import dataclasses

    from wganvo.evaluation import evaluate

    evaluate.write_outputs(tmp_path / "out", evaluation)
    old = _snapshot(tmp_path / "out")
    assert len(old) == 9
    newer = dataclasses.replace(evaluation, poses=evaluation.poses * np.array([1, 1, 1, 1.0]), method="newer")
    _fail_on(monkeypatch, evaluate, writer, call)
    with pytest.raises(Injected):
        evaluate.write_outputs(tmp_path / "out", newer)
    assert _snapshot(tmp_path / "out") == old


# ---- infer: the trajectory and its plot
@pytest.mark.parametrize("writer", ["write_poses", "plot_trajectories_topdown"])
def test_infer_keeps_the_old_trajectory_and_plot_when_one_fails(tiny_project, tmp_path, monkeypatch, writer):
    import wganvo.data.kitti
    import wganvo.evaluation.plots

    args = [
        "infer",
        "--model",
        str(tiny_project / "model.pt"),
        "--images",
        str(tiny_project / "raw/sequences/03/image_0"),
        "--crop",
        str(CROP[0]),
        str(CROP[1]),
        "--out",
        str(tmp_path / "out/t.txt"),
        "--plot",
        str(tmp_path / "out/t.png"),
    ]
    assert CliRunner().invoke(app, args).exit_code == 0
    (tmp_path / "out/t.txt").write_text("old trajectory\n")
    old = _snapshot(tmp_path / "out")
    module = wganvo.data.kitti if writer == "write_poses" else wganvo.evaluation.plots
    _fail_on(monkeypatch, module, writer)
    res = CliRunner().invoke(app, args)
    assert isinstance(res.exception, Injected), res.output
    assert _snapshot(tmp_path / "out") == old


# ---- pretrain: the GAN and its samples (Pretrain.export, the last thing a pretrain run does)
@pytest.mark.parametrize("writer", ["save_gan", "write_png"])
def test_pretrain_keeps_the_old_gan_and_samples_when_one_fails(tmp_path, monkeypatch, writer):
    from wganvo.config import ModelConfig
    from wganvo.models import Critic
    from wganvo.models.generator import Generator
    from wganvo.training import kinds

    cfg = ModelConfig(width=0.125)
    torch.manual_seed(0)
    critic, generator = Critic(cfg), Generator(cfg)
    fake = SimpleNamespace(
        job=SimpleNamespace(
            out=SimpleNamespace(model=tmp_path / "out/gan.pt", samples=tmp_path / "out/samples.png"),
            model=cfg,
            pretrain=SimpleNamespace(samples=2),
            train=SimpleNamespace(seed=0),
        ),
        modules={"critic": critic, "generator": generator},
        generator=generator,
        ctx=SimpleNamespace(device=torch.device("cpu")),
    )
    kinds.Pretrain.export(fake, {"fold": "03"})
    old = _snapshot(tmp_path / "out")
    assert set(old) == {"gan.pt", "samples.png"}
    with torch.no_grad():
        for p in generator.parameters():
            p.add_(1.0)
    _fail_on(monkeypatch, kinds, writer)
    with pytest.raises(Injected):
        kinds.Pretrain.export(fake, {"fold": "03"})
    assert _snapshot(tmp_path / "out") == old
