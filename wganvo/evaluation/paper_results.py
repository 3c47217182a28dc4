"""The paper's published KITTI results (its Tables 1, 2 and 3), transcribed.

Values are (t_rel %, r_rel deg/100m) per KITTI sequence, leave-one-sequence-out; `None` where the
paper reports none (monocular ORB-SLAM2 lost track on 01 and 09). The report shows them beside our
figures when the pipeline ran on real KITTI data. Keys are this project's method names; ORB-SLAM2
(with loop closure and global optimisation disabled, paper Sec. 4.5) stands beside our classical
OpenCV baselines, which are not ORB-SLAM2.
"""

from __future__ import annotations

Score = tuple[float, float] | None

# The paper's Table 1: types of training (WGANVO | Only-VO | Simult. GAN+VO), all with L_beta.
TRAINING_TYPES: dict[str, dict[str, Score]] = {
    "00": {"wganvo_L_beta": (10.54, 3.22), "only_vo_L_beta": (24.04, 4.84), "simultaneous_L_beta": (12.03, 3.03)},
    "01": {"wganvo_L_beta": (24.94, 3.54), "only_vo_L_beta": (26.34, 4.07), "simultaneous_L_beta": (45.29, 3.21)},
    "02": {"wganvo_L_beta": (18.28, 2.74), "only_vo_L_beta": (14.50, 3.89), "simultaneous_L_beta": (32.70, 4.45)},
    "03": {"wganvo_L_beta": (8.96, 5.70), "only_vo_L_beta": (7.68, 3.14), "simultaneous_L_beta": (10.89, 3.97)},
    "04": {"wganvo_L_beta": (14.14, 3.24), "only_vo_L_beta": (14.81, 3.67), "simultaneous_L_beta": (17.04, 2.54)},
    "05": {"wganvo_L_beta": (7.01, 3.85), "only_vo_L_beta": (9.18, 2.51), "simultaneous_L_beta": (9.22, 2.64)},
    "06": {"wganvo_L_beta": (7.87, 2.19), "only_vo_L_beta": (11.26, 2.97), "simultaneous_L_beta": (30.16, 6.68)},
    "07": {"wganvo_L_beta": (7.71, 3.79), "only_vo_L_beta": (6.52, 3.74), "simultaneous_L_beta": (18.10, 4.78)},
    "08": {"wganvo_L_beta": (9.04, 3.85), "only_vo_L_beta": (9.94, 3.59), "simultaneous_L_beta": (15.14, 3.81)},
    "09": {"wganvo_L_beta": (10.49, 4.91), "only_vo_L_beta": (13.65, 2.85), "simultaneous_L_beta": (36.46, 4.83)},
    "10": {"wganvo_L_beta": (10.89, 5.03), "only_vo_L_beta": (12.91, 5.54), "simultaneous_L_beta": (17.44, 6.64)},
}

# The paper's Table 3: the two losses (L_beta | L_p), WGANVO training.
LOSSES: dict[str, dict[str, Score]] = {
    "00": {"wganvo_L_beta": (10.54, 3.22), "wganvo_L_p": (11.01, 4.41)},
    "01": {"wganvo_L_beta": (24.94, 3.54), "wganvo_L_p": (23.31, 3.27)},
    "02": {"wganvo_L_beta": (18.28, 2.74), "wganvo_L_p": (16.11, 2.88)},
    "03": {"wganvo_L_beta": (8.96, 5.70), "wganvo_L_p": (9.68, 3.41)},
    "04": {"wganvo_L_beta": (14.14, 3.24), "wganvo_L_p": (14.91, 3.71)},
    "05": {"wganvo_L_beta": (7.01, 3.85), "wganvo_L_p": (7.18, 3.91)},
    "06": {"wganvo_L_beta": (7.87, 2.19), "wganvo_L_p": (7.56, 2.37)},
    "07": {"wganvo_L_beta": (7.71, 3.79), "wganvo_L_p": (7.82, 3.74)},
    "08": {"wganvo_L_beta": (9.04, 3.85), "wganvo_L_p": (9.41, 3.19)},
    "09": {"wganvo_L_beta": (10.49, 4.91), "wganvo_L_p": (10.5, 3.85)},
    "10": {"wganvo_L_beta": (10.89, 5.03), "wganvo_L_p": (10.97, 5.41)},
}

# The paper's Table 2: WGANVO against ORB-SLAM2 (mono Sim(3)-aligned with Umeyama; stereo unaligned).
ORB_MONO = "orb_slam2_mono"
ORB_STEREO = "orb_slam2_stereo"
ORB_SLAM2: dict[str, dict[str, Score]] = {
    "00": {"wganvo_L_beta": (10.54, 3.22), ORB_MONO: (23.01, 0.30), ORB_STEREO: (0.88, 0.30)},
    "01": {"wganvo_L_beta": (24.94, 3.54), ORB_MONO: None, ORB_STEREO: (1.39, 0.23)},
    "02": {"wganvo_L_beta": (18.28, 2.74), ORB_MONO: (6.63, 0.24), ORB_STEREO: (0.81, 0.28)},
    "03": {"wganvo_L_beta": (8.96, 5.70), ORB_MONO: (1.12, 0.19), ORB_STEREO: (0.73, 0.17)},
    "04": {"wganvo_L_beta": (14.14, 3.24), ORB_MONO: (0.70, 0.22), ORB_STEREO: (0.48, 0.15)},
    "05": {"wganvo_L_beta": (7.01, 3.85), ORB_MONO: (12.34, 0.22), ORB_STEREO: (0.61, 0.25)},
    "06": {"wganvo_L_beta": (7.87, 2.19), ORB_MONO: (17.71, 0.27), ORB_STEREO: (0.76, 0.23)},
    "07": {"wganvo_L_beta": (7.71, 3.79), ORB_MONO: (11.10, 0.36), ORB_STEREO: (0.88, 0.47)},
    "08": {"wganvo_L_beta": (9.04, 3.85), ORB_MONO: (12.69, 0.30), ORB_STEREO: (1.05, 0.32)},
    "09": {"wganvo_L_beta": (10.49, 4.91), ORB_MONO: None, ORB_STEREO: (0.83, 0.26)},
    "10": {"wganvo_L_beta": (10.89, 5.03), ORB_MONO: (3.90, 0.30), ORB_STEREO: (0.57, 0.26)},
}

# Our classical baselines stand where the paper has ORB-SLAM2.
PAPER_COUNTERPART = {"classical_mono": ORB_MONO, "classical_stereo": ORB_STEREO}

PAPER_FPS = 50.0  # WGANVO's mean frame rate on a GeForce GTX 770 (paper, Sec. 4.5)


def paper_score(sequence: str, method: str) -> Score:
    """The paper's (t_rel, r_rel) of `method` (ours or ORB-SLAM2's name) on `sequence`, or None."""
    method = PAPER_COUNTERPART.get(method, method)
    for table in (TRAINING_TYPES, ORB_SLAM2, LOSSES):
        row = table.get(sequence, {})
        if method in row:
            return row[method]
    return None
