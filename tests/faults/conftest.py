from __future__ import annotations

import pytest

from tests.faults import _project


@pytest.fixture(scope="session")
def tiny_project(tmp_path_factory):
    return _project.build(tmp_path_factory.mktemp("hostile") / "p")
