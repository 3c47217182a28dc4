"""The `wganvo` command: every DVC stage and user tool as a typer sub-command."""

from __future__ import annotations

import copy
import importlib
import inspect
import re

import typer
from typer.core import TyperCommand, TyperGroup

# command name -> module in stages/ defining `main`; in pipeline order, then user tools.
COMMANDS = {
    "download": "stages.download",
    "preprocess": "stages.preprocess",
    "mirror": "stages.mirror",
    "features": "stages.features",
    "triangulate": "stages.triangulate",
    "pretrain": "stages.pretrain",
    "finetune": "stages.finetune",
    "gan-quality": "stages.gan_quality",
    "evaluate": "stages.evaluate",
    "baselines": "stages.baselines",
    "report": "stages.report",
    "cross-data": "stages.cross_data",
    "kitti-eval": "stages.kitti_eval",
    "profile": "stages.profile",
    "infer": "stages.infer",
    "timings": "stages.timings",
    "repro": "stages.repro",
    "results": "stages.results",
}

# dvc.yaml's stages whose name is not their command's: stage -> (command, what the stage runs it for).
# `wganvo <stage> ...` runs (and `--help` explains) that command; tests/stages/test_cli.py checks
# this against dvc.yaml's cmd lines.
STAGES = {
    "real_preprocess": ("preprocess", "each sequence of real.sequences, as rXX"),
    "real_mirror": ("mirror", "each sequence of real.sequences, as rXX"),
    "real_features": ("features", "each sequence of real.sequences, as rXX"),
    "real_triangulate": ("triangulate", "each sequence of real.sequences, as rXX (a mono one: empty frames)"),
    "unlabelled_preprocess": ("preprocess", "each sequence of real.unlabelled, as rXX (no poses)"),
    "unlabelled_mirror": ("mirror", "each sequence of real.unlabelled, as rXX (no poses)"),
    "cross_data": ("cross-data", "each sequence of cross.sequences"),
    "cross_evaluate": (
        "evaluate",
        "every fold's models on each sequence of cross.sequences "
        "(with --cross SEQ --frames data/cross/frames/SEQ.arrow)",
    ),
    "cross_baselines": ("baselines", "each fold on each sequence of cross.sequences (with --sequence SEQ)"),
    "gan_quality": ("gan-quality", "each fold and seed: the snapshots of its pretrain run"),
}

_LIST_ITEM = re.compile(r"\s*(- |\* |\d+\. )")


def help_text(doc: str | None) -> str | None:
    """A docstring as a command's whole help: its paragraphs unwrapped (rich wraps them to the terminal;
    a list item stays a line of its own) and rich markup escaped, so `[deg/100m]` or `[m]` shows as
    written."""
    if not doc:
        return None
    from rich.markup import escape

    paragraphs = []
    for paragraph in re.split(r"\n\s*\n", inspect.cleandoc(doc)):
        lines: list[str] = []
        for line in paragraph.splitlines():
            if lines and not _LIST_ITEM.match(line):
                lines[-1] += " " + line.strip()
            else:
                lines.append(line.rstrip())
        paragraphs.append("\n".join(lines))
    return escape("\n\n".join(paragraphs))


def _flags_take_no_value(params: list) -> list:
    """Flags (the help option included) shown without a value: typer's rich help writes `<bool>` beside
    them, a value they refuse."""
    for param in params:
        if getattr(param, "is_flag", False) and not getattr(param, "count", False):
            param.metavar = ""
    return params


class Command(TyperCommand):
    """A stage's command: the module docstring whole in --help, option help as written (rich markup
    escaped), and flags shown without the `<bool>` value they refuse."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.help = help_text(self.help)
        from rich.markup import escape

        for param in self.params:
            if getattr(param, "help", None):
                param.help = escape(param.help)

    def get_params(self, ctx):
        return _flags_take_no_value(super().get_params(ctx))


class Group(TyperGroup):
    """The `wganvo` group: also answers to dvc.yaml's stage names (`wganvo cross_evaluate --help`) and to
    command names written with underscores (`wganvo kitti_eval`)."""

    def get_params(self, ctx):
        return _flags_take_no_value(super().get_params(ctx))

    def get_command(self, ctx, cmd_name):
        if cmd_name in STAGES:
            name, what = STAGES[cmd_name]
            cmd = copy.copy(super().get_command(ctx, name))
            cmd.help = help_text(f"dvc.yaml's stage {cmd_name} runs `wganvo {name}` for {what}.") + "\n\n" + cmd.help
            return cmd
        return super().get_command(ctx, cmd_name) or super().get_command(ctx, cmd_name.replace("_", "-"))


app = typer.Typer(
    name="wganvo",
    cls=Group,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback(
    epilog="dvc.yaml's stage names run their commands too: " + ", ".join(f"{s} ({c})" for s, (c, _) in STAGES.items())
)
def _root() -> None:
    """WGANVO: monocular visual odometry with a WGAN-GP critic, as a DVC + MLflow pipeline.

    `wganvo <command> --help` tells each command's whole story; a stage's options default to its params.yaml
    keys, and the help names the key."""


for _name, _module in COMMANDS.items():
    _mod = importlib.import_module(_module)
    app.command(_name, cls=Command, help=_mod.__doc__)(_mod.main)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
