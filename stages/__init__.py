"""The `wganvo` CLI: one thin typer command per DVC stage, plus user tools (kitti-eval, infer).

Stage modules import only the standard library, typer and `stages._common` at module level; the
library (and with it numpy, OpenCV, torch, MLflow) is imported inside each command, so that
`wganvo --help` answers at once.
"""
