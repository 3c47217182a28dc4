"""Losses, training loops and checkpoints (the process is set up before torch by `wganvo.runtime`)."""
