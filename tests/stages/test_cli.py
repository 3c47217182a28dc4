"""The CLI starts fast: torch, mlflow, cv2 and the library load only inside commands."""

import functools
import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest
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


# --------------------------------------------------------------------------------------------
# Help texts: one test per rule.

ROOT = Path(__file__).resolve().parents[2]


def _help(*names: str) -> str:
    result = CliRunner().invoke(app, [*names, "--help"], env={"COLUMNS": "100"})
    assert result.exit_code == 0, result.output
    return result.output


def _words(text: str) -> str:
    return " ".join(text.replace("│", " ").split())


def _declared(name: str) -> dict[str, object]:
    """Option name (its first declaration) -> the typer OptionInfo/ArgumentInfo as the stage declares it."""
    import importlib
    import typing

    from typer.models import ParameterInfo

    main = importlib.import_module(COMMANDS[name]).main
    hints = typing.get_type_hints(inspect.unwrap(main), include_extras=True)
    out = {}
    for param, hint in hints.items():
        for info in getattr(hint, "__metadata__", ()):
            if isinstance(info, ParameterInfo):
                # typer.Option("--x", ...) under Annotated: the first declaration is in `default`
                decls = [info.default] if isinstance(info.default, str) and info.default.startswith("-") else []
                decls += list(info.param_decls or ())
                out[decls[0].split("/")[0] if decls else param] = info
    return out


@functools.cache
def _group():
    import typer

    return typer.main.get_command(app)


def _click_command(name: str):
    import click

    return _group().get_command(click.Context(_group()), name)


@pytest.mark.parametrize("name", list(COMMANDS))
def test_help_shows_the_whole_docstring(name):
    """Every paragraph of the stage module's docstring, not only its first line (typer's default was
    the first paragraph, and cli.py passed only the first line)."""
    import importlib

    doc = importlib.import_module(COMMANDS[name]).__doc__
    assert _words(inspect.cleandoc(doc)) in _words(_help(name))


@pytest.mark.parametrize("name", list(COMMANDS))
def test_option_help_shows_as_written(name):
    """Every option's help, word for word: no `[m]` or `[deg/100m]` read as rich markup and dropped."""
    output = _words(_help(name))
    for decl, info in _declared(name).items():
        if info.help:
            assert _words(info.help) in output, (name, decl, info.help)


def test_units_in_brackets_survive_help_and_stage_lines(capsys):
    """The mechanism on its own: a docstring and an option help with units, and a stage's line (echo)."""
    from typing import Annotated

    import typer

    from stages._common import echo
    from stages.cli import Command, Group

    demo = typer.Typer(cls=Group)

    @demo.command("demo", cls=Command, help="Lengths [m] and turns [deg/100m].\n\nAlso [bold]not bold[/bold].")
    def _demo(x: Annotated[int, typer.Option("--x", help="offset [m]")] = 0) -> None:
        pass

    @demo.command("other", cls=Command)
    def _other() -> None:
        pass

    output = _words(CliRunner().invoke(demo, ["demo", "--help"]).output)
    assert "Lengths [m] and turns [deg/100m]." in output
    assert "Also [bold]not bold[/bold]." in output
    assert "offset [m]" in output
    echo("t_rel 1.0 [%], r_rel 2.0 [deg/100m], ATE 3.0 [m]")
    assert "t_rel 1.0 [%], r_rel 2.0 [deg/100m], ATE 3.0 [m]" in capsys.readouterr().err


@pytest.mark.parametrize("name", list(COMMANDS))
def test_flags_are_x_no_x_and_show_no_value(name):
    """A boolean option is a flag pair `--x/--no-x`, and the help shows no `<bool>` value (which a flag
    refuses: `--fresh true` is an error)."""
    import click

    command = _click_command(name)
    for param in command.get_params(click.Context(command)):
        if getattr(param, "is_flag", False) and param.name != "help":
            assert param.secondary_opts == [param.opts[0].replace("--", "--no-", 1)], (name, param.opts)
    assert "<bool>" not in _help(name)


def test_the_root_help_shows_no_bool_value_and_names_the_stage_aliases():
    output = _help()
    assert "<bool>" not in output
    assert "cross_evaluate (evaluate)" in _words(output)


def _schema_has(key: str) -> bool:
    """`a.b.c` names a field of the Params schema (`<run>`: any key of a mapping)."""
    import dataclasses
    import typing

    from wganvo.config import Params

    tp: object = Params
    for part in key.split("."):
        if dataclasses.is_dataclass(tp):
            fields = typing.get_type_hints(tp, include_extras=True)
            if part not in fields:
                return False
            tp = fields[part]
            while typing.get_origin(tp) is typing.Annotated:
                tp = typing.get_args(tp)[0]
        elif typing.get_origin(tp) in (dict, typing.Mapping) or str(typing.get_origin(tp)).endswith("Mapping'>"):
            tp = typing.get_args(tp)[1]
        else:
            return False
    return True


# The options whose default is a params key, and the key (the help must say "default: params KEY").
PARAMS_DEFAULTS = {
    ("pretrain", "--iterations"): "pretrain.iterations",
    ("finetune", "--iterations"): "finetune.iterations.<run>",
    ("pretrain", "--device"): "train.device",
    ("finetune", "--device"): "train.device",
    ("evaluate", "--device"): "train.device",
    ("pretrain", "--seed"): "train.seed",
    ("finetune", "--seed"): "train.seed",
    ("preprocess", "--workers"): "preprocess.workers",
    ("features", "--workers"): "features.workers",
    ("triangulate", "--workers"): "triangulate.workers",
}


def test_options_that_default_from_params_name_the_key():
    from stages.download import OPTION_KEYS

    expected = dict(PARAMS_DEFAULTS) | {("download", option): key for option, key in OPTION_KEYS.items()}
    for (name, option), key in expected.items():
        assert _schema_has(key), key
        assert f"default: params {key}" in _declared(name)[option].help, (name, option)
    for name in COMMANDS:  # and no other option claims a key that does not exist, or says only "overrides"
        for option, info in _declared(name).items():
            for key in re.findall(r"default: params ([\w.<>]+)", info.help or ""):
                assert _schema_has(key), (name, option, key)
            assert "overrides" not in (info.help or ""), (name, option, info.help)


def _dvc_stage_commands() -> dict[str, str]:
    """dvc.yaml stage name -> the `wganvo` command its cmd runs."""
    from ruamel.yaml import YAML

    stages = YAML(typ="safe", pure=True).load((ROOT / "dvc.yaml").read_text())["stages"]
    out = {}
    for stage, body in stages.items():
        cmd = body.get("cmd") or body["do"]["cmd"]
        out[stage] = re.match(r"wganvo ([\w-]+)", cmd).group(1)
    return out


def test_every_dvc_stage_name_answers_help_with_its_command():
    """`wganvo <stage> --help` for every stage of dvc.yaml (cross_evaluate, real_preprocess, ...) shows
    the help of the command the stage runs, and says which stage it is."""
    stages = _dvc_stage_commands()
    assert {"cross_data", "cross_evaluate", "cross_baselines", "real_preprocess"} <= set(stages)
    for stage, name in stages.items():
        assert _click_command(stage).callback is _click_command(name).callback, (stage, name)
        output = _words(_help(stage))
        assert f"Usage: wganvo {stage}" in output
        if stage != name:
            assert f"dvc.yaml's stage {stage} runs `wganvo {name}`" in output


def test_a_flag_refuses_a_value():
    result = CliRunner().invoke(app, ["timings", "--each=yes"])
    assert result.exit_code == 2
