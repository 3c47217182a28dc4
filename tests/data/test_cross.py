"""The cross-evaluation data: a sequence of cross.root, relative to the project root it is given."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.evaluation import _plane_world
from wganvo.config import CrossConfig, PreprocessConfig
from wganvo.data.cross import cross_root, prepare_cross_sequence
from wganvo.errors import ConfigError

CROP = (400, 150)


def test_a_relative_root_is_the_projects_and_an_absolute_one_stays(tmp_path):
    assert cross_root(CrossConfig(root="other/kitti"), tmp_path) == tmp_path / "other/kitti"
    assert cross_root(CrossConfig(root="/data/kitti"), tmp_path) == Path("/data/kitti")


def test_prepare_links_and_preprocesses_one_sequence(tmp_path):
    project = tmp_path / "project"
    _plane_world.write_sequence(project / "other", "05", _plane_world.s_curve(6, 2.8, 0.012), seed=0)
    cross = CrossConfig(root="other", sequences=("05",))
    pre = PreprocessConfig(crop=CROP, workers=1)
    table, notes = prepare_cross_sequence(cross, pre, project, "05", tmp_path / "raw", tmp_path / "05.arrow")
    assert len(table) == 6 and table.poses is not None and table.sequence == "05" and notes == []
    assert (tmp_path / "raw/sequences/05/image_0/000000.png").resolve().is_relative_to(project / "other")
    with pytest.raises(ConfigError, match="--sequence 06 is not one of cross.sequences"):
        prepare_cross_sequence(cross, pre, project, "06", tmp_path / "raw6", tmp_path / "06.arrow")
