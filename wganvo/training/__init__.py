"""Losses, training loops and checkpoints."""

from wganvo.training.threads import prefer_passive_wait

prefer_passive_wait()  # before anything loads torch (threads.py)
