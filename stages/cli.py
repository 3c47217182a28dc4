"""The `wganvo` command: every DVC stage and user tool as a typer sub-command."""

from __future__ import annotations

import importlib

import typer

app = typer.Typer(
    name="wganvo",
    help="WGANVO: monocular visual odometry with a WGAN-GP critic, as a DVC + MLflow pipeline.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root() -> None:
    """WGANVO: monocular visual odometry with a WGAN-GP critic, as a DVC + MLflow pipeline."""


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

for _name, _module in COMMANDS.items():
    _mod = importlib.import_module(_module)
    app.command(_name, help=_mod.__doc__.strip().splitlines()[0] if _mod.__doc__ else None)(_mod.main)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
