"""WGANVO: monocular visual odometry from a Wasserstein GAN critic with a pose head.

The library knows nothing of typer, DVC or rich; the `stages` package wraps it as the `wganvo` CLI.
"""

__version__ = "0.1.0"
