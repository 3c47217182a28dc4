"""KITTI layout I/O, data sources, preprocessing, Arrow storage, triangulation and pair datasets."""
