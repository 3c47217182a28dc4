"""The baselines stage's progress total is counted before the run (from the image files) and is what
the run reports, whether the right camera covers every frame or fewer."""

from __future__ import annotations

import shutil

import pytest

from tests.evaluation import _plane_world
from wganvo.config import BaselinesConfig, PreprocessConfig
from wganvo.data.features import DetectOptions
from wganvo.data.mirror import mirror_table
from wganvo.data.preprocess import preprocess_sequence
from wganvo.evaluation.baselines.fold import progress_units, run_fold_baselines

SIZE, CROP = (480, 160), (400, 150)


@pytest.mark.parametrize("right_frames", [None, 14])
def test_progress_total_is_what_the_run_reports(tmp_path, right_frames):
    for k, (seq, n) in enumerate((("00", 12), ("03", 20))):
        _plane_world.write_sequence(tmp_path / "raw", seq, _plane_world.s_curve(n, 2.8, 0.012), size=SIZE, seed=k)
        table = tmp_path / "frames" / f"{seq}.arrow"
        preprocess_sequence(tmp_path / "raw", seq, table, PreprocessConfig(crop=CROP, workers=1))
        mirror_table(table, tmp_path / "frames" / f"{seq}m.arrow")
    if right_frames is not None:  # a right camera that stops early: fewer stereo frames
        for png in sorted((tmp_path / "raw/sequences/03/image_1").iterdir())[right_frames:]:
            png.unlink()
    expected = progress_units(tmp_path / "raw", "03")
    n, m = 20, right_frames or 20
    assert expected == 2 * n + 2 * m - 2
    done = []
    run_fold_baselines(
        tmp_path / "raw",
        tmp_path / "frames",
        ["00", "03"],
        "03",
        BaselinesConfig(),
        DetectOptions(features=400, precise_upscale=True),
        progress=done.append,
    )
    assert sum(done) == expected


def test_no_left_images_no_total(tmp_path):
    _plane_world.write_sequence(tmp_path / "raw", "03", _plane_world.s_curve(8, 2.8, 0.012), size=SIZE, seed=0)
    shutil.rmtree(tmp_path / "raw/sequences/03/image_0")
    assert progress_units(tmp_path / "raw", "03") is None
    assert progress_units(tmp_path / "raw", "05") is None  # no such sequence
