"""The timing log of a dvc repro and its breakdown (wganvo timings)."""

from __future__ import annotations

import json
import math

from wganvo import timings


def _rec(stage, start, end, cpu, pid=7, dvc_start=100.0):
    return {
        "stage": stage,
        "command": stage.split("@")[0],
        "ok": True,
        "start": start,
        "end": end,
        "wall": end - start,
        "cpu": cpu,
        "dvc_pid": pid,
        "dvc_start": dvc_start,
    }


def test_breakdown_groups_stages_and_counts_dvcs_own_time(tmp_path):
    log = tmp_path / ".dvc" / "tmp" / "wganvo-timings.jsonl"
    log.parent.mkdir(parents=True)
    old = [_rec("download", 10, 20, 5, pid=3, dvc_start=9.0)]  # an earlier repro
    new = [
        _rec("download", 101, 111, 18),
        _rec("preprocess@00", 112, 114, 3),
        _rec("preprocess@01", 115, 118, 4),
        _rec("report", 120, 121, 1),
    ]
    log.write_text("\n".join(json.dumps(r) for r in old + new) + "\n{truncated\n")
    records = timings.last_repro(timings.read_log(log))
    assert [r["stage"] for r in records] == ["download", "preprocess@00", "preprocess@01", "report"]
    result = timings.breakdown(records)
    rows = {name: (wall, cpu) for name, wall, cpu in result.rows}
    assert rows["download"] == (10, 18) and rows["preprocess"] == (5, 7) and rows["report"] == (1, 1)
    assert result.total == 21  # from DVC's start (100) to the last stage's end (121)
    assert result.dvc == 1 + 1 + 1 + 2  # before the first stage and in every gap
    assert math.isnan(rows["dvc (between stages)"][1]) and rows["dvc (between stages)"][0] == result.dvc
    assert "of which DVC itself" in result.table()


def test_a_stage_outside_dvc_is_logged_but_not_a_repro(tmp_path, monkeypatch):
    (tmp_path / ".dvc").mkdir()
    monkeypatch.delenv("DVC_ROOT", raising=False)
    monkeypatch.delenv("DVC_STAGE", raising=False)
    entry = timings.record_stage("mirror", ok=True, root=tmp_path)
    assert entry["stage"] == "mirror" and entry["wall"] > 0 and entry["cpu"] > 0
    assert timings.last_repro(timings.read_log(tmp_path / timings.LOG)) == []  # not run by dvc


def test_a_wganvo_repro_stage_joins_its_repro_and_records_its_jobs(tmp_path, monkeypatch):
    (tmp_path / ".dvc").mkdir()
    monkeypatch.delenv("DVC_ROOT", raising=False)
    monkeypatch.setenv("DVC_STAGE", "finetune@03-only_vo_L_beta-0")
    monkeypatch.setenv(timings.REPRO_ENV, "4242:1000.5:2")
    entry = timings.record_stage("finetune", ok=True, root=tmp_path)
    assert (entry["dvc_pid"], entry["dvc_start"], entry["repro_jobs"]) == (4242, 1000.5, 2)
    assert timings.last_repro(timings.read_log(tmp_path / timings.LOG)) == [entry]
