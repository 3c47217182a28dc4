"""The README's quick start: exactly two shell commands, the second of which `.ci/run` runs verbatim."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def quick_start_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return [block.strip() for block in re.findall(r"```bash\n(.*?)```", section, flags=re.S)]


def test_quick_start_is_two_one_line_commands():
    commands = quick_start_commands()
    assert len(commands) == 2, commands
    assert all("\n" not in c for c in commands), commands
    main, tests = commands
    assert main.endswith("wganvo repro"), main
    assert tests.endswith("pytest"), tests


def test_ci_runs_the_readme_test_command_verbatim():
    _, tests = quick_start_commands()
    lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert lines[-1] == tests, (lines[-1], tests)
    assert "set -euo pipefail" in lines  # a failing step fails CI


def test_the_docs_name_the_default_frames_and_folds():
    # The numbers the README and docs/ quote for the default run are the shipped params'.
    from wganvo.config import load_params

    params = load_params(ROOT / "params.yaml")
    text = "\n".join(path.read_text() for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))])
    assert f"per sequence ({params.data.synthetic.frames})" in text
    assert f"default `{list(params.folds)}`" in text


# --------------------------------------------------------------------------------------------
# Every command a user copies from the README (and docs/*.md): its command, subcommands and options
# exist, `--help` answers for it, every `-S key=value` gives a params file the loader accepts, and the
# `wganvo profile` lines run (on a copy of params.yaml). The recipes that need a finished run
# (`dvc exp show`, `dvc metrics diff`, `dvc plots diff`, `mlflow ui`) are checked here at this level only.

PROGRAMS = ("wganvo", "dvc", "mlflow", "torchrun")
PLACEHOLDER = "PLACEHOLDER"  # what `<stage>`, `<x>` become
PUNCTUATION = {"&&", "||", ";", "|", "(", ")", "...", "&"}


def documents() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def copied_lines(text: str, blocks_only: bool = False) -> list[str]:
    """Shell command lines of a Markdown text: every line of its bash blocks (continuations joined),
    and (unless `blocks_only`) every inline code span that starts with one of PROGRAMS (or python)."""
    lines = []
    for block in re.findall(r"```(?:bash|sh|shell|console)\n(.*?)```", text, flags=re.S):
        lines += [line.strip() for line in block.replace("\\\n", " ").splitlines() if line.strip()]
    if blocks_only:
        return lines
    prose = re.sub(r"```.*?```", "", text, flags=re.S)
    for span in re.findall(r"`([^`]+)`", prose):
        span = " ".join(span.split())
        if span.split()[0] in (*PROGRAMS, "python", "python3"):
            lines.append(span)
    return lines


def commands(line: str) -> list[list[str]]:
    """A shell line as its simple commands (split at && and ;), each as tokens: comments dropped,
    `<placeholder>` as PLACEHOLDER, the optional-part brackets of a usage line dropped."""
    import shlex

    lexer = shlex.shlex(re.sub(r"<[^<>\s]+>", PLACEHOLDER, line), posix=True, punctuation_chars="&;|()")
    lexer.whitespace_split = True
    out: list[list[str]] = [[]]
    for token in lexer:
        if token in ("&&", "||", ";"):
            out.append([])
        elif token not in PUNCTUATION:
            out[-1].append(_unbracket(token))
    return [c for c in out if c]


def _unbracket(token: str) -> str:
    """`[--seq` -> `--seq`, `10]` -> `10`; `seeds=[0,1]` stays (its brackets pair up)."""
    if token.startswith("["):
        token = token[1:]
    while token.endswith("]") and token.count("]") > token.count("["):
        token = token[:-1]
    return token


def copied_commands() -> list[tuple[str, list[str], bool]]:
    """(where, tokens, whole) of every copied command of PROGRAMS, a torchrun line as its `stages.cli`
    command; `whole`: a line of a code block (a span in the prose may be a fragment: `dvc exp run --queue`)."""
    found = []
    for doc in documents():
        text = doc.read_text()
        blocks = set(copied_lines(text, blocks_only=True))
        for line in copied_lines(text):
            for tokens in commands(line):
                if tokens[0] == "torchrun" and "stages.cli" in tokens:
                    tokens = ["wganvo", *tokens[tokens.index("stages.cli") + 1 :]]
                if tokens[0] in PROGRAMS and tokens[0] != "torchrun":
                    found.append((f"{doc.name}: {line}", tokens, line in blocks))
    return found


def _options(tokens: list[str]) -> list[str]:
    return [t.split("=", 1)[0] for t in tokens if t.startswith("-") and t != "-"]


def test_the_readme_has_the_recipes_this_test_checks():
    # Guards the extraction itself: a Markdown change that hid the commands would pass every test below.
    found = [" ".join(tokens) for _, tokens, _ in copied_commands()]
    for expected in ("wganvo profile paper --dry-run", "dvc exp show", "dvc metrics diff", "mlflow ui", "wganvo infer"):
        assert any(c.startswith(expected) for c in found), (expected, found)
    assert any(c.startswith("wganvo finetune --fold 03") for c in found)  # the torchrun line's command
    assert commands("dvc exp run -S 'seeds=[0,1]' [--x]") == [["dvc", "exp", "run", "-S", "seeds=[0,1]", "--x"]]
    assert commands("dvc exp show --keep 'a|b' # c") == [["dvc", "exp", "show", "--keep", "a|b"]]
    assert commands("wganvo x [--seq 09] (--a D | --b F) && dvc y") == [
        ["wganvo", "x", "--seq", "09", "--a", "D", "--b", "F"],
        ["dvc", "y"],
    ]


def _wganvo_commands():
    import typer

    from stages.cli import app

    group = typer.main.get_command(app)
    return group


def test_every_copied_wganvo_command_exists_with_its_options():
    import click
    from typer.testing import CliRunner

    from stages.cli import app

    group = _wganvo_commands()
    ctx = click.Context(group)
    checked = 0
    for where, tokens, _ in copied_commands():
        if tokens[0] != "wganvo":
            continue
        words = [t for t in tokens[1:] if not t.startswith("-")]
        if not words:
            continue
        names = list(group.list_commands(ctx)) if words[0] == PLACEHOLDER else [words[0]]
        for name in names:
            command = group.get_command(ctx, name)
            assert command is not None, f"{where}: no command `wganvo {name}`"
            known = {o for p in command.get_params(ctx) for o in (*p.opts, *p.secondary_opts)}
            for option in _options(tokens):
                assert option in known, f"{where}: `wganvo {name}` has no option {option}"
            result = CliRunner().invoke(app, [name, "--help"])
            assert result.exit_code == 0, (where, result.output)
            checked += 1
    assert checked > len(group.list_commands(ctx))


def _dvc_parser():
    from dvc.cli.parser import get_main_parser

    return get_main_parser()


def _subparsers(parser):
    import argparse

    return next((a.choices for a in parser._actions if isinstance(a, argparse._SubParsersAction)), {})


def _set_params(params: Path, overrides: list[str]) -> None:
    """`-S key=value` as DVC applies it: the value read as YAML, the key set in params.yaml."""
    from ruamel.yaml import YAML

    yaml = YAML()
    yaml.preserve_quotes = True
    data = yaml.load(params.read_text())
    for override in overrides:
        dotted, value = override.split("=", 1)
        node = data
        *parents, key = dotted.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[key] = YAML(typ="safe", pure=True).load(value)
    with params.open("w") as f:
        yaml.dump(data, f)


def test_every_copied_dvc_command_exists_with_its_options_and_params(tmp_path, capsys):
    """The subcommands and options as DVC's own parser knows them (a global option such as
    --wait-for-lock belongs before the subcommand); a line without placeholders parses whole; every
    `-S key=value` leaves a params.yaml that wganvo's loader accepts."""
    import shutil

    from wganvo.config import load_params

    main = _dvc_parser()
    checked = 0
    for where, tokens, whole in copied_commands():
        if tokens[0] != "dvc":
            continue
        parser, path, i = main, [], 1
        while i < len(tokens):
            token = tokens[i]
            known = parser._option_string_actions
            if token.startswith("-"):
                option = token.split("=", 1)[0]
                assert option in known, f"{where}: `dvc {' '.join(path)}` has no option {option}"
                takes = known[option].nargs != 0
                i += 1 if "=" in token or not takes else 2
                continue
            subs = _subparsers(parser)
            if not subs:
                i += 1  # a positional argument
                continue
            assert token in subs, f"{where}: no command `dvc {' '.join([*path, token])}`"
            parser, path = subs[token], [*path, token]
            i += 1
        with pytest.raises(SystemExit) as stop:
            main.parse_args([*path, "--help"])
        assert stop.value.code == 0, where
        capsys.readouterr()
        placeholder = any(t == PLACEHOLDER or re.fullmatch(r"[A-Z][A-Z_]*", t) for t in tokens)
        if whole and not placeholder:
            main.parse_args(tokens[1:])  # exits 2 (argparse) on anything DVC would refuse
        overrides = [tokens[k + 1] for k, t in enumerate(tokens) if t in ("-S", "--set-param")]
        overrides = [o for o in overrides if not o.startswith("key=")]  # the README's generic `-S key=value`
        if overrides:
            params = tmp_path / f"params{checked}.yaml"
            shutil.copy(ROOT / "params.yaml", params)
            _set_params(params, overrides)
            load_params(params)  # raises the ConfigError naming a key that does not exist or a bad value
        checked += 1
    assert checked >= 10


def test_every_copied_mlflow_command_exists_with_its_options():
    import click
    from click.testing import CliRunner
    from mlflow.cli import cli

    checked = 0
    for where, tokens, _ in copied_commands():
        if tokens[0] != "mlflow":
            continue
        command, path = cli, []
        for token in tokens[1:]:
            if token.startswith("-") or not isinstance(command, click.Group):
                break
            command = command.get_command(click.Context(cli), token)
            assert command is not None, f"{where}: no command `mlflow {token}`"
            path.append(token)
        known = {o for p in command.params for o in (*p.opts, *p.secondary_opts)} | {"--help"}
        for option in _options(tokens):
            assert option in known, f"{where}: `mlflow {' '.join(path)}` has no option {option}"
        result = CliRunner().invoke(cli, [*path, "--help"])
        assert result.exit_code == 0, (where, result.output)
        checked += 1
    assert checked >= 1


def test_every_copied_python_line_names_a_file_or_module_that_exists():
    for where, line in [(d.name, line) for d in documents() for line in copied_lines(d.read_text())]:
        for tokens in commands(line):
            if tokens[0] not in ("python", "python3") or PLACEHOLDER in " ".join(tokens):
                continue
            target = tokens[1:]
            if target[0] == "-m" and (ROOT / target[1].split(".")[0]).is_dir():  # the project's, not venv's
                module = ROOT / target[1].replace(".", "/")
                assert module.with_suffix(".py").is_file() or (module / "__main__.py").is_file(), where
            elif not target[0].startswith("-") and "/" in target[0]:
                assert (ROOT / target[0]).is_file(), f"{where}: no file {target[0]}"


def test_the_copied_profile_commands_run(tmp_path):
    """`wganvo profile NAME [--dry-run]` as copied, on a copy of params.yaml and profiles/."""
    import shutil

    from typer.testing import CliRunner

    from stages.cli import app

    shutil.copy(ROOT / "params.yaml", tmp_path / "params.yaml")
    shutil.copytree(ROOT / "profiles", tmp_path / "profiles")
    ran = 0
    for where, tokens, _ in copied_commands():
        if tokens[:2] != ["wganvo", "profile"] or PLACEHOLDER in tokens:
            continue
        result = CliRunner().invoke(app, [*tokens[1:], "--params", str(tmp_path / "params.yaml")])
        assert result.exit_code == 0, (where, result.output)
        ran += 1
    assert ran >= 3
