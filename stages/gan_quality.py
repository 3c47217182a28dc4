"""Measure a pretrain run's generator snapshots: KID and pose plausibility vs the generator step.

KID of generated vs the fold's real training pairs (the pretrain's own selection: never the held-out
sequence) on the frozen critic trunk of the Only-VO model of the same fold and seed, and the motion its
pose head reads from generated pairs. Writes quality.json (numbers), a curves folder and quality.png,
and logs every snapshot's numbers into the pretrain's MLflow run (--mlflow-run) at its generator step.
Works on any pretrain folder by hand.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stages._common import DeviceOption, ParamsOption, check_ids, check_options, echo, progress_bar, stage

YARDSTICK_RUN = "only_vo_L_beta"  # the finetune run whose model measures (wganvo.evaluation.kid)


@stage
def main(
    fold: Annotated[str, typer.Option("--fold", help="held-out sequence id of the pretrain run, e.g. 03")],
    seed: Annotated[int, typer.Option("--seed", help="the pretrain run's training seed (also the measurement's)")],
    frames: Annotated[Path, typer.Option("--frames", help="folder of frames tables (XX.arrow, XXm.arrow)")],
    snapshots: Annotated[
        Path, typer.Option("--snapshots", help="the pretrain run's snapshots folder (models/pretrain/XX/sN/snapshots)")
    ],
    yardstick: Annotated[
        Path, typer.Option("--yardstick", help="Only-VO model.pt of the same fold and seed (the feature network)")
    ],
    out: Annotated[Path, typer.Option("--out", help="output: quality.json (numbers per snapshot, DVC metrics)")],
    curves: Annotated[
        Path | None, typer.Option("--curves", help="output: folder of <metric>.csv (step, value), DVC plots")
    ] = None,
    figure: Annotated[Path | None, typer.Option("--figure", help="output: quality.png, KID vs generator step")] = None,
    mlflow_run: Annotated[
        Path | None, typer.Option("--mlflow-run", help="mlflow_run.json of the pretrain run (its metrics go there)")
    ] = None,
    params: ParamsOption = Path("params.yaml"),
    device: DeviceOption = None,
) -> None:
    check_ids(fold=fold)
    check_options(device)
    from wganvo import runtime
    from wganvo.config import load_params, replace
    from wganvo.errors import ConfigError
    from wganvo.fsutil import check_outputs

    check_outputs([out, figure], [curves])  # before torch loads
    p = load_params(params)
    if YARDSTICK_RUN not in p.runs:
        raise ConfigError(
            f"runs: gan-quality measures on the {YARDSTICK_RUN} model of the fold, and {YARDSTICK_RUN} is not in runs "
            f"({', '.join(p.runs)}); add it"
        )
    threads = runtime.prepare(p.train.portable, p.train.threads)  # before torch: the kernels of training
    import torch

    if threads:
        torch.set_num_threads(threads)
    from wganvo.device import resolve_device
    from wganvo.errors import DataError
    from wganvo.evaluation import quality
    from wganvo.evaluation.kid import load_yardstick
    from wganvo.models.snapshots import read_snapshots
    from wganvo.training.job import fold_dataset, training_data

    generators = quality.open_snapshots(read_snapshots(snapshots), fold, seed)
    cfg = p.gan_quality
    trunk, pose_model, meta = load_yardstick(yardstick, fold=fold)
    if meta.get("seed") is not None and int(meta["seed"]) != seed:
        raise DataError(f"{yardstick}: an Only-VO model of seed {meta['seed']}, expected seed {seed}")
    torch_device = resolve_device(replace(p.train, device=device).device)
    trunk, pose_model = trunk.to(torch_device), pose_model.to(torch_device)
    dataset = fold_dataset(training_data(p, frames), fold, p.train.mirrored)
    if len(dataset) < 2:
        raise DataError(f"{frames}: fold {fold} has {len(dataset)} training pairs, KID needs at least 2")
    handle = _pretrain_run(mlflow_run, p.tracking) if mlflow_run is not None else None
    with progress_bar(f"gan-quality {fold} s{seed}", len(generators), "snapshots") as advance:
        measured = quality.measure_snapshots(
            generators,
            trunk,
            pose_model,
            dataset,
            seed=seed,
            pairs=cfg.pairs,
            subsets=cfg.subsets,
            subset_size=cfg.subset_size,
            progress=advance,
        )
    document = quality.quality_document(measured)
    quality.write_quality(out, figure, curves, document, f"fold {fold}, seed {seed}: KID of generated vs real pairs")
    last = document["last"]
    echo(
        f"gan-quality {fold} s{seed}: {len(measured)} snapshots; step {last['step']}: KID {last['kid']:.3f} "
        f"+- {last['kid_std']:.3f}, generated |t| median {last['gen_t_norm_median']:.2f} m "
        f"(labels {document['labels'].get('t_norm_median', float('nan')):.2f}), forward "
        f"{100 * last['gen_forward_fraction']:.0f} %; {out}"
    )
    if handle is not None:
        new = handle.log_new(quality.mlflow_metrics(measured), quality.yardstick_tags(yardstick, meta))
        if figure is not None:
            handle.run.log_artifact(figure, "quality")
        echo(f"logged {new} values to the pretrain's MLflow run {handle.run.run_id} ({handle.run.uri})")


def _pretrain_run(run_info: Path, tracking_cfg):
    """The pretrain's MLflow run named by its mlflow_run.json, in the project's store."""
    from wganvo import tracking

    info = tracking.read_run_info(run_info)
    uri = tracking.tracking_uri(configured=tracking_cfg.uri)
    experiment_id = tracking.init_store(uri, tracking_cfg.experiment)
    if not tracking.run_exists(uri, info["run_id"]):
        from wganvo.errors import DataError

        raise DataError(f"{run_info}: names MLflow run {info['run_id']}, which is not in the store {uri}")
    from wganvo.evaluation.quality import RunMetrics

    return RunMetrics(uri, info["run_id"], experiment_id)
