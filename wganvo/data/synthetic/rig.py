"""The synthetic world's stereo rig: KITTI odometry sequences 00-02, as its calib.txt states them.

Two rectified grey cameras, 1241x376 pixels, fx = fy = 718.856, (cx, cy) = (607.1928, 185.2157),
camera 1 (right) 0.537 m to the right of camera 0 (left), both looking along +z (x right, y down,
z forward), mounted 1.65 m above the road. Rectified means camera 1 differs from camera 0 by a
pure translation along x, so a point projects to the same row in both images and
P1 = K [I | (-fx b, 0, 0)] (KITTI's P1[0, 3] = -fx * b).

P2 and P3 (KITTI's colour cameras) and Tr (velodyne to camera 0) are KITTI's own values for
sequences 00-02: the synthetic world renders only the grey pair, but a calib.txt with every key
lets any KITTI tool read the folder.
"""

from __future__ import annotations

import numpy as np

WIDTH, HEIGHT = 1241, 376
FX = FY = 718.856
CX, CY = 607.1928, 185.2157
BASELINE = 0.537  # m, camera 0 to camera 1 along x
CAMERA_HEIGHT = 1.65  # m above the road
FRAME_RATE = 10.0  # Hz
CAMERAS = ("image_0", "image_1")  # the grey pair: left, right

K = np.array([[FX, 0.0, CX], [0.0, FY, CY], [0.0, 0.0, 1.0]])

# KITTI 00-02 calib.txt rows P2, P3 (colour cameras, rectified to camera 0) and Tr (velodyne -> camera 0).
_P2 = [718.856, 0.0, 607.1928, 45.38225, 0.0, 718.856, 185.2157, -0.1130887, 0.0, 0.0, 1.0, 0.003779761]
_P3 = [718.856, 0.0, 607.1928, -337.2877, 0.0, 718.856, 185.2157, 2.369057, 0.0, 0.0, 1.0, 0.004915215]
_TR = [
    4.276802385584e-04,
    -9.999672484946e-01,
    -8.084491683471e-03,
    -1.198459927713e-02,
    -7.210626507497e-03,
    8.081198471645e-03,
    -9.999413164504e-01,
    -5.403984729748e-02,
    9.999738645903e-01,
    4.859485810390e-04,
    -7.206933692422e-03,
    -2.921968648686e-01,
]


def camera_centre(camera: str) -> np.ndarray:
    """(3,) centre of a grey camera in camera-0 coordinates: image_0 at 0, image_1 at (b, 0, 0)."""
    if camera == "image_0":
        return np.zeros(3)
    if camera == "image_1":
        return np.array([BASELINE, 0.0, 0.0])
    raise ValueError(f"the synthetic rig has cameras {', '.join(CAMERAS)}, not {camera!r}")


def T_c0_camera(camera: str) -> np.ndarray:
    """(4, 4) pose of a grey camera in camera-0 coordinates (a pure translation: rectified)."""
    T = np.eye(4)
    T[:3, 3] = camera_centre(camera)
    return T


def calibration() -> dict[str, np.ndarray]:
    """calib.txt of the rig: P0..P3 (3x4 projection matrices of camera-0 points) and Tr."""
    P0 = np.hstack([K, np.zeros((3, 1))])
    P1 = np.hstack([K, (K @ -camera_centre("image_1"))[:, None]])
    return {
        "P0": P0,
        "P1": P1,
        "P2": np.reshape(_P2, (3, 4)),
        "P3": np.reshape(_P3, (3, 4)),
        "Tr": np.reshape(_TR, (3, 4)),
    }
