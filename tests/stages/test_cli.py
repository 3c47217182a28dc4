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


def test_a_data_stage_loads_only_what_it_uses(tmp_path):
    """mirror (a stage that does little) imports neither torch, mlflow, matplotlib nor pandas."""
    import numpy as np

    from wganvo.data.frames import write_frames

    write_frames(
        tmp_path / "00.arrow",
        sequence="00",
        images=np.zeros((3, 96, 128), np.uint8),
        K=np.eye(3),
        native_size=(1241, 376),
        crop_box=(370, 0, 500, 375),
        poses=np.tile(np.eye(4), (3, 1, 1)),
    )
    (tmp_path / "params.yaml").write_text("{}\n")  # every default
    code = (
        "import sys; from stages.cli import main\n"
        f"sys.argv = ['wganvo', 'mirror', '--frames', {str(tmp_path / '00.arrow')!r}, "
        f"'--out', {str(tmp_path / '00m.arrow')!r}, '--params', {str(tmp_path / 'params.yaml')!r}]\n"
        "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
        "print(','.join(m for m in ('torch', 'mlflow', 'matplotlib', 'pandas', 'cv2') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"mirror imported {out.stdout.strip()}"
