"""The CLI starts fast: torch, mlflow, cv2 and the library load only inside commands."""

import subprocess
import sys

from typer.testing import CliRunner

from stages.cli import COMMANDS, app


def test_help_lists_every_command():
    result = CliRunner().invoke(app, ["--help"])
    assert result.exit_code == 0
    for name in COMMANDS:
        assert name in result.output


def test_import_loads_no_heavy_module():
    code = (
        "import sys; import stages.cli; "
        "heavy = [m for m in ('torch', 'mlflow', 'cv2', 'pyarrow', 'matplotlib', 'dvc', 'numpy') if m in sys.modules]; "
        "print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"imported at CLI start-up: {out.stdout.strip()}"
