"""The synthetic world: a procedurally rendered driving dataset in KITTI's layout and camera model.

Not a static world: traffic moves through it (traffic.py); the camera poses are exact all the same.

rig        the KITTI 00-02 stereo rig (K, baseline, calib.txt)
sensor     what the camera does to the rendered image: blur, exposure, vignetting, noise
motion     car-like trajectories on a flat road (and the road's centre path)
road       the road's cross-section, its texture in road coordinates, road coordinates
textures   mip-mapped textures and procedural noise
materials  procedural surfaces: facades, walls, vegetation, vehicles, terrain, skyline, sky
scene      the world of one sequence as data: ground, sky, textured quads
layout     placing panels, boxes and trees along the road
traffic    vehicles that move: oncoming, ahead, parked cars pulling out
streets    town and motorway street types; build_scene
render     exact pinhole rasterisation with a z-buffer
dataset    sequences on disk in the KITTI layout, rendered in parallel
"""

from wganvo.data.synthetic.dataset import (
    SyntheticSequence,
    make_sequence,
    make_trajectory_for,
    render_dataset,
    render_frame,
    render_sequence,
    write_sequence_files,
)
from wganvo.data.synthetic.render import render_stereo, render_view

__all__ = [
    "SyntheticSequence",
    "make_sequence",
    "make_trajectory_for",
    "render_dataset",
    "render_frame",
    "render_sequence",
    "render_stereo",
    "render_view",
    "write_sequence_files",
]
