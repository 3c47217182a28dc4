"""Rigid-body geometry in the project's conventions (see each module's docstring).

numpy for data work; `wganvo.geometry.torch_ops` holds the batched, differentiable torch versions
that the training losses need.
"""

from wganvo.geometry.mirror import M, mirror_intrinsics, mirror_points, mirror_pose, mirror_trajectory
from wganvo.geometry.projection import crop_intrinsics, project, scale_intrinsics
from wganvo.geometry.quaternion import (
    canonical_quaternion,
    label_to_pose,
    matrix_to_quaternion,
    pose_to_label,
    quaternion_to_matrix,
)
from wganvo.geometry.se3 import (
    accumulate,
    compose,
    from_kitti_rows,
    inverse,
    make_pose,
    relative_poses,
    rotation_angle,
    to_kitti_rows,
    transform_points,
)

__all__ = [
    "M",
    "accumulate",
    "canonical_quaternion",
    "compose",
    "crop_intrinsics",
    "from_kitti_rows",
    "inverse",
    "label_to_pose",
    "make_pose",
    "matrix_to_quaternion",
    "mirror_intrinsics",
    "mirror_points",
    "mirror_pose",
    "mirror_trajectory",
    "pose_to_label",
    "project",
    "quaternion_to_matrix",
    "relative_poses",
    "rotation_angle",
    "scale_intrinsics",
    "to_kitti_rows",
    "transform_points",
]
