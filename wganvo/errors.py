"""The project's one error hierarchy.

Every message says what was expected and what was found, and names the file (and line) where it
applies, so that a stage can print it as one line and exit non-zero.
"""

from __future__ import annotations

from os import PathLike


class WganvoError(Exception):
    """Base class of every error the project raises on purpose (bad input, bad config, ...)."""


class ConfigError(WganvoError):
    """params.yaml (or a command-line override) does not fit the schema."""


class DataError(WganvoError):
    """An input file or folder is missing, malformed or inconsistent."""


class DownloadError(WganvoError):
    """Fetching or verifying remote data failed."""


class OutputError(WganvoError):
    """An output could not be written (the disk is full); the previous output is kept."""


class TrainingError(WganvoError):
    """Training cannot start or cannot go on (bad variant, NaN loss, incompatible checkpoint)."""


def where(path: str | PathLike[str], line: int | None = None) -> str:
    """`path` or `path:line` (1-based), the prefix of a located message."""
    return f"{path}:{line}" if line is not None else f"{path}"
