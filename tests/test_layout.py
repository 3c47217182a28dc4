"""dvc.yaml's outputs are the layout's (wganvo/layout.py): every stage instance, expanded with the
shipped params and with a cross evaluation switched on, declares exactly the paths `stage_outputs`
names, and the readers of those outputs find them where the writers put them."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.dvcfile import ROOT, expand
from wganvo import layout
from wganvo.config import load_params, to_dict


def _params(cross: bool, real: bool = False) -> dict:
    params = to_dict(load_params(ROOT / "params.yaml"))
    if cross:
        params["cross"] = {**params["cross"], "root": "/kitti", "sequences": ["00", "01"]}
    if real:  # the real folder's sequences beside the synthetic ones, real 00 held out
        params["real"] = {**params["real"], "root": "/kitti", "sequences": ["00", "01"], "unlabelled": ["06"]}
        params["folds"] = [*params["folds"], "r00"]
    return params


INSTANCES = {
    i.name: i for cross, real in ((False, False), (True, False), (True, True)) for i in expand(_params(cross, real))
}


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
        "download",
        "preprocess",
        "mirror",
        "features",
        "triangulate",
        "real_preprocess",
        "real_mirror",
        "real_features",
        "real_triangulate",
        "unlabelled_preprocess",
        "unlabelled_mirror",
        "pretrain",
        "finetune",
        "gan_quality",
        "evaluate",
        "baselines",
        "cross_data",
        "cross_evaluate",
        "cross_baselines",
        "report",
    }
    assert INSTANCES["real_preprocess@00"].outputs == ["data/frames/r00.arrow"]
    assert INSTANCES["unlabelled_mirror@06"].outputs == ["data/frames/r06m.arrow"]
    assert INSTANCES["baselines@r00"].spec["deps"][:2] == ["data/raw/sequences/r00/calib.txt", "data/raw/poses/r00.txt"]
    assert INSTANCES["cross_evaluate@03-wganvo_L_beta-0-01"].ids == {
        "fold": "03",
        "run": "wganvo_L_beta",
        "seed": "0",
        "seq": "01",
    }


def test_seeds_expand_the_training_stages_and_nothing_else():
    """Every training run and its evaluation exist once per seed, under the seed's own folder; the data
    stages, the baselines and the report do not multiply. The seed is on the command line, not a param:
    adding a seed adds stages and changes no existing one's definition."""
    params = _params(cross=False)
    one = {i.name: i for i in expand(params)}
    three = {i.name: i for i in expand({**params, "seeds": [0, 1, 2]})}
    per_seed = {"pretrain", "finetune", "gan_quality", "evaluate"}
    for name, inst in three.items():
        if inst.stage not in per_seed:
            assert name in one
    counts = {s: sum(i.stage == s for i in three.values()) for s in per_seed}
    folds, runs = len(params["folds"]), len(params["runs"])
    assert counts == {
        "pretrain": 3 * folds,
        "finetune": 3 * folds * runs,
        "gan_quality": 3 * folds,
        "evaluate": 3 * folds * runs,
    }
    for name, inst in one.items():  # seed 0's stages are the same with more seeds
        if inst.stage in per_seed:
            assert three[name].spec == inst.spec, name
            assert "seeds" not in (inst.spec.get("params") or []), name
    ft = three["finetune@03-wganvo_L_beta-2"]
    assert ft.ids == {"fold": "03", "run": "wganvo_L_beta", "seed": "2"}
    assert "--seed 2" in ft.spec["cmd"] and "models/pretrain/03/s2/gan.pt" in ft.paths("deps")
    assert "models/finetune/03/wganvo_L_beta/s2/model.pt" in three["evaluate@03-wganvo_L_beta-2"].paths("deps")
    assert "seeds" in three["report"].spec["params"]
    quality = three["gan_quality@07-2"].paths("deps")
    assert {"models/pretrain/07/s2/snapshots", "models/finetune/07/only_vo_L_beta/s2/model.pt"} <= set(quality)


def test_a_layout_change_is_noticed():
    inst = INSTANCES["evaluate@03-wganvo_L_beta-0"]
    moved = [p.as_posix().replace("metrics.json", "scores.json") for p in layout.stage_outputs("evaluate", **inst.ids)]
    assert not all(any(_covers(d, p) for d in inst.outputs) for p in moved)


def test_the_report_reads_what_evaluate_and_baselines_write(tmp_path):
    from wganvo.evaluation.collect import load_baselines, load_run

    expected = layout.evaluation_dir(tmp_path, "03", "wganvo_L_beta", 1) / layout.METRICS
    with pytest.raises(Exception, match=str(expected)):
        load_run(tmp_path, "03", "wganvo_L_beta", 1)
    with pytest.raises(Exception, match=str(layout.baselines_dir(tmp_path, "03", "01") / layout.METRICS)):
        load_baselines(tmp_path, "03", "01")
    assert layout.gan(Path("models"), "03", 0).as_posix() == "models/pretrain/03/s0/gan.pt"
    assert layout.evaluation_dir(Path("eval"), "03", "only_vo_L_beta", 4, "00").as_posix() == (
        "eval/03/only_vo_L_beta/s4/cross/00"
    )


def test_real_off_adds_no_stage_and_on_names_real_sequences_apart():
    """real.root '' (the default): the stage list is the synthetic world's alone. On: real 00's stages
    write r00's tables, never 00's, and the training stages' params name the real keys they read."""
    off = {i.name for i in expand(_params(cross=False))}
    assert not any(i.startswith(("real_", "unlabelled_")) or "r00" in i for i in off)
    on = {i.name: i for i in expand(_params(cross=False, real=True))}
    assert set(on) - off == {
        *(
            f"{s}@{q}"
            for s in ("real_preprocess", "real_mirror", "real_features", "real_triangulate")
            for q in ("00", "01")
        ),
        "unlabelled_preprocess@06",
        "unlabelled_mirror@06",
        "pretrain@r00-0",
        "gan_quality@r00-0",
        "baselines@r00",
        *(f"{s}@r00-{r}-0" for s in ("finetune", "evaluate") for r in _params(cross=False)["runs"]),
    }
    written = {p for i in on.values() for p in i.outputs}
    assert "data/frames/r00.arrow" in written and "data/points/r01m.arrow" in written
    assert on["preprocess@00"].outputs == ["data/frames/00.arrow"]
    assert "real" in on["pretrain@r00-0"].spec["params"]  # the whole section: pools and batch share
    assert "real" in on["finetune@03-wganvo_L_beta-0"].spec["params"]
