"""train.portable pins MKL's and oneDNN's code paths before torch loads them."""

from __future__ import annotations

import subprocess
import sys

import pytest

from wganvo import numerics


def test_pin_sets_the_libraries_code_paths_and_the_threads():
    code = (
        "import os; from wganvo import numerics; t = numerics.pin(True, 0); import torch; "
        "print(t, os.environ['MKL_CBWR'], os.environ['ONEDNN_MAX_CPU_ISA'])"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k not in numerics.PORTABLE_ENV}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
    assert out.split() == ["2", "AVX2,STRICT", "AVX2"]


def test_pin_is_off_by_default_and_refuses_to_come_too_late():
    assert numerics.pin(False, 3) == 3
    import torch  # noqa: F401  (loaded: the pins would come too late)

    with pytest.raises(RuntimeError, match="before torch is imported"):
        numerics.pin(True, 0)
