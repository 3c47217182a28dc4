"""dvc.yaml's outputs are the layout's (wganvo/layout.py): every stage instance, expanded with the
shipped params and with a cross evaluation switched on, declares exactly the paths `stage_outputs`
names, and the readers of those outputs find them where the writers put them."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.dvcfile import ROOT, expand
from wganvo import layout
from wganvo.config import load_params, to_dict


def _params(cross: bool) -> dict:
    params = to_dict(load_params(ROOT / "params.yaml"))
    if cross:
        params["cross"] = {**params["cross"], "root": "/kitti", "sequences": ["00", "01"]}
    return params


INSTANCES = {i.name: i for cross in (False, True) for i in expand(_params(cross))}


def _covers(out: str, path: str) -> bool:
    return path == out or path.startswith(out.rstrip("/") + "/")


@pytest.mark.parametrize("name", sorted(INSTANCES))
def test_dvc_outputs_are_the_layout(name):
    inst = INSTANCES[name]
    declared = inst.outputs
    expected = [p.as_posix() for p in layout.stage_outputs(inst.stage, **inst.ids)]
    missing = [p for p in expected if not any(_covers(d, p) or _covers(p, d) for d in declared)]
    extra = [d for d in declared if not any(_covers(d, p) or _covers(p, d) for p in expected)]
    assert not missing and not extra, f"{name}: not in dvc.yaml: {missing}; not in the layout: {extra}"
    # the command writes them: each path is passed to it, or lies under a folder that is
    cmd = inst.spec["cmd"]
    for path in expected:
        assert any(_covers(arg, path) for arg in cmd.split()), f"{name}: {path} is not under an argument of {cmd!r}"


def test_every_stage_and_kind_of_item_is_covered():
    assert {i.stage for i in INSTANCES.values()} == {
        "download", "preprocess", "mirror", "features", "triangulate", "pretrain", "finetune", "evaluate", "baselines",
        "cross_data", "cross_evaluate", "cross_baselines", "report",
    }  # fmt: skip
    assert INSTANCES["cross_evaluate@03-wganvo_L_beta-01"].ids == {"fold": "03", "run": "wganvo_L_beta", "seq": "01"}


def test_a_layout_change_is_noticed():
    inst = INSTANCES["evaluate@03-wganvo_L_beta"]
    moved = [p.as_posix().replace("metrics.json", "scores.json") for p in layout.stage_outputs("evaluate", **inst.ids)]
    assert not all(any(_covers(d, p) for d in inst.outputs) for p in moved)


def test_the_report_reads_what_evaluate_and_baselines_write(tmp_path):
    from wganvo.evaluation.collect import load_baselines, load_run

    with pytest.raises(Exception, match=str(layout.evaluation_dir(tmp_path, "03", "wganvo_L_beta") / layout.METRICS)):
        load_run(tmp_path, "03", "wganvo_L_beta")
    with pytest.raises(Exception, match=str(layout.baselines_dir(tmp_path, "03", "01") / layout.METRICS)):
        load_baselines(tmp_path, "03", "01")
    assert layout.gan(Path("models"), "03").as_posix() == "models/pretrain/03/gan.pt"
