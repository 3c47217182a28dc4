"""The mirrored sequence: every frame flipped left-right, poses and intrinsics to match (paper, Sec. 4.2).

Flipping the images is seeing the world through M = diag(-1, 1, 1) (geometry/mirror.py): each pose
T_w_c becomes M T_w_c M, so every relative motion becomes M T M (R* = M R M, t* = M t, t_x changing
sign), and K's principal point moves to c_x* = (W - 1) - c_x. Points seen in frame i, mirrored,
moved by the mirrored relative motion and projected with the mirrored K, land where the flipped
image of frame j has them (tests/data/test_mirror.py shows it on a rendered scene).

The paper's eq. 5 keeps t unchanged; that is offered behind `paper_translation=True` only to
reproduce the paper, and it does not describe the flipped images (the same test fails for it).
"""

from __future__ import annotations

import os

import numpy as np

from wganvo.data.frames import FrameTable, open_frames, write_frames
from wganvo.errors import DataError
from wganvo.fsutil import check_output
from wganvo.geometry.mirror import mirror_intrinsics, mirror_trajectory


def mirror_images(images: np.ndarray) -> np.ndarray:
    """(N, H, W) -> (N, H, W), each image flipped left-right (a new contiguous array)."""
    return np.ascontiguousarray(images[:, :, ::-1])


def mirror_table(
    source: FrameTable | str | os.PathLike[str],
    out: str | os.PathLike[str],
    paper_translation: bool = False,
) -> FrameTable:
    """Write the mirrored copy of a (non-mirrored) frames table to `out` atomically and open it.

    A table without poses (no ground truth) gives a mirrored table without poses.
    """
    check_output(out)
    table = source if isinstance(source, FrameTable) else open_frames(source)
    if table.mirrored:
        raise DataError(f"{table.path}: already a mirrored table (mirroring it again gives the original)")
    width = table.image_size[0]
    poses = None if table.poses is None else mirror_trajectory(table.poses, paper_translation=paper_translation)
    write_frames(
        out,
        sequence=table.sequence,
        images=mirror_images(table.images),
        K=mirror_intrinsics(table.K, width),
        native_size=table.native_size,
        crop_box=table.crop_box,  # in the raw (unflipped) image
        poses=poses,
        frames=table.frames,
        mirrored=True,
        extra={"paper_translation": bool(paper_translation)},
    )
    return open_frames(out)
