"""Two domains of sequences: the data source's (`data.source`: the synthetic world, KITTI, a local folder)
and the real KITTI-layout folder of the `real` params section.

A real sequence keeps its own identity next to the source's sequence of the same number: its id is the
folder's id with the prefix `r` (real 00 is 'r00', synthetic 00 is '00') in every table, path, stage
name, MLflow tag and fold.
"""

from __future__ import annotations

REAL_PREFIX = "r"


def real_id(kitti_id: str) -> str:
    """The pipeline's id of the real folder's sequence `kitti_id`: '00' -> 'r00'."""
    return REAL_PREFIX + kitti_id


def is_real(sequence: str) -> bool:
    """True for a real sequence's id ('r00', also its mirrored table name 'r00m')."""
    return sequence.startswith(REAL_PREFIX)


def kitti_id(sequence: str) -> str:
    """The id of a sequence in its own folder: 'r00' -> '00', '03' -> '03'."""
    return sequence[len(REAL_PREFIX) :] if is_real(sequence) else sequence
