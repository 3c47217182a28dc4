"""tools/dag.py, the collapsed `dvc dag`: every stage of dvc.yaml is a node, and its edges are the deps-on-outs
dependencies between stages, here derived a second way (tests/dvcfile.py's expansion of dvc.yaml and a path
overlap) and compared with DVC's; docs/dag.md is what the script writes now."""

from __future__ import annotations

import re
import shutil

import pytest
import yaml

from tests import dvcfile
from tools import dag

ROOT = dvcfile.ROOT
_EDGE = re.compile(r"^\s+(\w+) --> (\w+)$", re.M)
_NODE = re.compile(r"^\s+(\w+)[\[(]", re.M)


@pytest.fixture(scope="module")
def graph() -> tuple[list[dag.Group], set[tuple[str, str]]]:
    return dag.stage_edges(ROOT)


def _inside(a: str, b: str) -> bool:
    """Path a is b or lies under it."""
    a, b = a.rstrip("/"), b.rstrip("/")
    return a == b or a.startswith(b + "/")


def _derived_edges() -> set[tuple[str, str]]:
    """(producer, consumer) stage pairs: a dep of one instance is, holds or lies in an output of another."""
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    _, filled = dag.groups_and_params(dvcfile.load()["stages"], params)
    instances = dvcfile.expand(filled)
    edges = set()
    for consumer in instances:
        for dep in consumer.paths("deps"):
            for producer in instances:
                if producer is not consumer and any(_inside(dep, out) or _inside(out, dep) for out in producer.outputs):
                    edges.add((producer.stage, consumer.stage))
    return {(a, b) for a, b in edges if a != b}


def _closure(edges: set[tuple[str, str]]) -> set[tuple[str, str]]:
    closed = set(edges)
    while True:
        more = {(a, d) for a, b in closed for c, d in closed if b == c} - closed
        if not more:
            return closed
        closed |= more


def test_every_stage_of_dvc_yaml_is_a_node(graph):
    groups, _ = graph
    stages = list(dvcfile.load()["stages"])
    assert [g.name for g in groups] == stages
    drawn = dag.mermaid(groups, dag.reduce(graph[1]))
    assert _NODE.findall(drawn) == stages
    # the branches that are off by default are drawn too, marked off, and say what they run over
    by_name = {g.name: g for g in groups}
    assert by_name["cross_evaluate"].over == ("folds", "runs", "seeds", "cross.sequences")
    assert "real.sequences" in by_name["real_preprocess"].filled
    assert by_name["download"].over == () and by_name["preprocess"].filled == ()


def test_edges_are_dvcs_deps_on_outs(graph):
    _, edges = graph
    assert edges == _derived_edges()
    # a few that a reader checks by eye, so that an empty or reversed graph cannot pass
    for edge in [("download", "preprocess"), ("pretrain", "finetune"), ("finetune", "evaluate")]:
        assert edge in edges
    assert ("evaluate", "finetune") not in edges
    assert ("cross_data", "cross_evaluate") in edges and ("real_features", "real_triangulate") in edges
    assert {b for _, b in edges if _ == "evaluate"} == {"report"}


def test_the_reduction_keeps_every_path_and_drops_the_implied_arrows(graph):
    _, edges = graph
    reduced = dag.reduce(edges)
    assert _closure(reduced) == _closure(edges)
    for edge in reduced:  # none of the drawn arrows is implied by the others
        assert edge not in _closure(reduced - {edge})
    assert ("download", "report") in edges and ("download", "report") not in reduced
    drawn = dag.mermaid(dag.stage_edges(ROOT)[0], reduced)
    assert set(_EDGE.findall(drawn)) == reduced


def test_a_new_stage_shows_up(tmp_path):
    shutil.copy(ROOT / "params.yaml", tmp_path / "params.yaml")
    doc = dvcfile.load()
    doc["stages"]["publish"] = {"cmd": "true", "deps": ["reports/summary.json"], "outs": ["site"]}
    (tmp_path / "dvc.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    groups, edges = dag.stage_edges(tmp_path)
    assert groups[-1].name == "publish"
    assert ("report", "publish") in edges
    assert ("report", "publish") in dag.reduce(edges)


def test_docs_dag_is_current(graph):
    groups, edges = graph
    want = dag.page(groups, dag.reduce(edges), reduced=True)
    have = (ROOT / "docs" / "dag.md").read_text()
    assert have == want, "docs/dag.md is stale: run `python tools/dag.py --out docs/dag.md`"


def test_bad_input_is_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        dag.main(["--root", str(tmp_path)])
    assert str(e.value) == f"error: {tmp_path / 'dvc.yaml'}: cannot read it (No such file or directory)"
    (tmp_path / "dvc.yaml").write_text("stages: [\n")
    with pytest.raises(SystemExit) as e:
        dag.main(["--root", str(tmp_path)])
    assert str(e.value).startswith(f"error: {tmp_path / 'dvc.yaml'}: not YAML")
    shutil.copy(ROOT / "dvc.yaml", tmp_path / "dvc.yaml")
    shutil.copy(ROOT / "params.yaml", tmp_path / "params.yaml")
    with pytest.raises(SystemExit) as e:
        dag.main(["--root", str(tmp_path), "--out", str(tmp_path / "no" / "dag.md")])
    assert str(e.value) == f"error: --out {tmp_path / 'no' / 'dag.md'}: no folder {tmp_path / 'no'}"
    assert not (tmp_path / "no").exists()
