"""The generator and the critic with its pose head."""
