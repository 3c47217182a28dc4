"""The timing log of a dvc repro and its breakdown (wganvo timings)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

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


def test_back_to_back_stages_are_one_at_a_time():
    """A stage's start is known to about a second (its process's start after boot, whole-second btime):
    `dvc repro`'s next stage appearing 0.2 s before the last one ended is not two at once; 5 s is."""
    a = {"start": 100.0, "end": 110.0}
    assert timings.concurrency([a, {"start": 109.8, "end": 120.0}]) == 1
    assert timings.concurrency([a, {"start": 105.0, "end": 120.0}]) == 2
    assert timings.concurrency([a, {"start": 109.8, "end": 109.9}]) == 1  # shorter than the slack: still counted once


def test_the_run_line_names_wganvo_repros_jobs_where_the_log_has_them():
    a, b = {"start": 100.0, "end": 110.0}, {"start": 105.0, "end": 120.0}
    unknown = "up to 2 at once (`wganvo repro`; the timing log does not record its --jobs)"
    assert timings.how_it_ran([a, b]).endswith(unknown)
    jobs = [{**a, "repro_jobs": 2}, {**b, "repro_jobs": 2}]
    assert timings.how_it_ran(jobs) == "2 stages, up to 2 at once (`wganvo repro --jobs 2`)"
    assert timings.how_it_ran([{**a, "repro_jobs": 1}]) == "1 stage, one at a time (`wganvo repro --jobs 1`)"


def test_the_cost_of_one_seed_is_the_mean_over_the_seeds_the_repro_trained():
    def rec(stage, start, wall):
        return {"stage": stage, "start": start, "end": start + wall, "wall": wall}

    records = [
        rec("download", 0, 50),  # not a seed's work
        rec("pretrain@03-0", 50, 100),
        rec("pretrain@03-1", 50, 120),
        rec("finetune@03-only_vo_L_beta-0", 170, 300),
        rec("finetune@03-only_vo_L_beta-1", 170, 340),
        rec("finetune@03-wganvo_L_beta-0", 470, 200),
        rec("finetune@03-wganvo_L_beta-1", 510, 220),
        rec("evaluate@03-wganvo_L_beta-0", 670, 10),
        rec("evaluate@03-wganvo_L_beta-1", 730, 30),
    ]
    line = timings.seed_cost(records)
    # seed 0: 100 + 500 + 10 = 610 s, seed 1: 120 + 560 + 30 = 710 s; mean 660 s over two at once
    assert (
        "the mean over seeds 0, 1 of this repro): 660 s of stage wall (pretrain 110, finetune 530, evaluate 20 s"
        in line
    )
    assert "a finetune run: only_vo_L_beta 320 s, wganvo_L_beta 210 s)" in line
    assert "about 5.5 min of wall at 2 stages at once" in line
    assert timings.seed_cost([rec("download", 0, 50), rec("report", 60, 5)]) == ""


def test_timings_without_a_recorded_repro_is_one_line_and_exit_2(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "stages.cli", "timings", "--project", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    why = "no stage of a repro recorded yet (run `wganvo repro` or `dvc repro` first)"
    assert lines == [f"error: {tmp_path / timings.LOG}: {why}"]
    assert not (tmp_path / ".dvc").exists()  # nothing written
