"""Run a trained model on an image folder or a video: a KITTI-format trajectory, a plot, frames per second."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stages._common import echo, fail, progress_bar, stage


@stage
def main(
    model: Annotated[Path, typer.Option("--model", help="exported pose model (model.pt of a finetune run)")],
    out: Annotated[Path, typer.Option("--out", help="trajectory to write (KITTI format)")],
    images: Annotated[Path | None, typer.Option("--images", help="folder of frames, in name order")] = None,
    video: Annotated[Path | None, typer.Option("--video", help="video file (anything OpenCV decodes)")] = None,
    crop: Annotated[
        tuple[int, int], typer.Option("--crop", help="central crop W H before resizing to 128x96 (the paper's)")
    ] = (500, 375),
    crop_tolerance: Annotated[
        int, typer.Option("--crop-tolerance", help="px the crop may exceed the image (cut to fit)")
    ] = 5,
    plot: Annotated[Path | None, typer.Option("--plot", help="top-down plot of the trajectory (PNG)")] = None,
    device: Annotated[str, typer.Option("--device", help="auto, cpu or cuda")] = "auto",
    batch: Annotated[int, typer.Option("--batch", help="pairs per forward pass")] = 64,
) -> None:
    if (images is None) == (video is None):
        raise fail("give exactly one of --images DIR or --video FILE")
    # Before torch loads (seconds): a bad value is refused at once.
    if batch < 1:
        raise fail(f"--batch: {batch}, expected a whole number >= 1 (pairs per forward pass)")
    if min(crop) < 1:
        raise fail(f"--crop: {crop[0]} {crop[1]}, expected a width and a height >= 1")
    if crop_tolerance < 0:
        raise fail(f"--crop-tolerance: {crop_tolerance}, expected >= 0")
    if device not in ("auto", "cpu", "cuda"):
        raise fail(f"--device: {device!r}, expected auto, cpu or cuda")
    from wganvo.fsutil import check_outputs

    check_outputs([out, plot])
    from wganvo import runtime

    runtime.prepare()  # before torch loads
    from wganvo.data.kitti import write_poses
    from wganvo.device import resolve_device
    from wganvo.evaluation.infer import infer, iter_folder, iter_video, list_images, video_frame_count
    from wganvo.evaluation.plots import plot_trajectories_topdown
    from wganvo.fsutil import atomic_paths
    from wganvo.models import load_pose_model

    torch_device = resolve_device(device)
    critic, meta = load_pose_model(model, map_location=torch_device)
    if images is not None:
        files = list_images(images)
        frames, total, source = iter_folder(files), len(files), str(images)
    else:
        frames, total, source = iter_video(video), video_frame_count(video), str(video)
    with progress_bar("infer", total, "frames") as advance:
        result = infer(critic, frames, source, tuple(crop), crop_tolerance, torch_device, batch, advance)
    trained = f"fold {meta['fold']}, {meta.get('run', '?')}" if "fold" in meta else "?"
    if plot is None:
        write_poses(out, result.poses)
    else:  # the trajectory and its plot belong together: renamed into place as a set, the trajectory last
        with atomic_paths([plot, out]) as (tmp_plot, tmp_out):
            write_poses(tmp_out, result.poses)
            title = f"{Path(source).name}: {len(result.poses)} frames"
            plot_trajectories_topdown(tmp_plot, None, {"estimate": result.poses}, title=title)
    x0, y0, w, h = result.crop_box
    echo(
        f"{out}: {len(result.poses)} poses from {source} ({result.native_size[0]}x{result.native_size[1]}, "
        f"crop {w}x{h} at ({x0}, {y0}) -> 128x96); model {model} ({trained}) on {torch_device}"
    )
    print(  # the figure a user asked for: on stdout
        f"{result.fps:.1f} frames/s end to end (decoding and preprocessing included), "
        f"{result.network_fps:.1f} frames/s network alone"
    )
