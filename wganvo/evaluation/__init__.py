"""Trajectories, the KITTI odometry metric, alignment, baselines, plots and the report."""
