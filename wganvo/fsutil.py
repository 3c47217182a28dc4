"""Atomic outputs: everything is written under a temporary name and renamed into place.

An interrupted stage therefore leaves either the old output or the complete new one, never a
half-written file under the final name. The JSON and PNG writers every stage uses live here too.
"""

from __future__ import annotations

import contextlib
import errno
import glob
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from wganvo.errors import DataError, OutputError

_FOLDER_NOT_FILE = "{path}: is a folder, but this output is a file (move the folder away or name another path)"


def _raise_if_full(error: BaseException, path: Path) -> None:
    """A write that failed because the disk is full becomes one line naming the output. Writers in
    C++ (pyarrow, torch.save) lose the errno on the way, so a failed write on a nearly full disk counts."""
    if isinstance(error, OutputError | KeyboardInterrupt | SystemExit):
        return
    full = isinstance(error, OSError) and error.errno in (errno.ENOSPC, errno.EDQUOT)
    full = full or "No space left on device" in str(error)
    if not full and isinstance(error, OSError | RuntimeError):
        try:
            stats = os.statvfs(path.parent)
            full = stats.f_bavail * stats.f_frsize < (1 << 20)
        except OSError:
            pass
    if full:
        kept = "the previous one is kept" if path.exists() else "nothing was written"
        raise OutputError(f"{path}: no space left on the device while writing it ({kept})") from None


def umask() -> int:
    """The process's umask (read from /proc where possible: setting it to read it is not thread-safe)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)
    os.umask(old)
    return old


def remove_stale_temporaries(path: Path) -> list[Path]:
    """Remove what an interrupted write of `path` left beside it (`.<name>.*.tmp*`, `.<name>.*.old*`).

    Every output has one writer at a time (its DVC stage), so these are leftovers of a killed
    earlier write, never another process's work in progress. Returns what was removed.
    """
    removed: list[Path] = []
    if not path.parent.is_dir():
        return removed
    for stale in path.parent.glob(f".{glob.escape(path.name)}.*"):
        if ".tmp" not in stale.name and not stale.name.endswith(".old"):
            continue
        if stale.is_dir() and not stale.is_symlink():
            shutil.rmtree(stale, ignore_errors=True)
        else:
            stale.unlink(missing_ok=True)
        removed.append(stale)
    return removed


@contextlib.contextmanager
def _parents_undone_on_error(path: Path) -> Iterator[None]:
    """The folders above `path` that a failed write created are removed again (when still empty):
    an output that failed leaves no trace, not even an empty folder."""
    missing = []
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        missing.append(parent)
        parent = parent.parent
    try:
        yield
    except BaseException:
        for folder in missing:  # deepest first
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise


# Why an output cannot be created where it was asked for: its path, not the machine, is wrong.
PATH_ERRNOS = (
    errno.ENOTDIR,
    errno.EEXIST,
    errno.EISDIR,
    errno.EACCES,
    errno.EPERM,
    errno.EROFS,
    errno.ELOOP,
    errno.ENAMETOOLONG,
)


def blocked_output(path: Path, error: OSError) -> OutputError | None:
    """The one line for an output that cannot be created at `path` (a file where a folder must be, a
    folder that is not writable, a read-only file system...), or None for other errors."""
    if error.errno not in PATH_ERRNOS:
        return None
    above = path.parent
    while not above.exists() and not above.is_symlink() and above != above.parent:
        above = above.parent
    if above.exists() and not above.is_dir():
        why = f"{above} is a file, not a folder"
    elif error.errno in (errno.EACCES, errno.EPERM):
        why = f"no permission to write in {above}"
    elif error.errno == errno.EROFS:
        why = f"{above} is on a read-only file system"
    else:
        why = error.strerror or str(error)
    return OutputError(f"{path}: cannot write this output ({why}); nothing was written")


def check_output(path: str | os.PathLike[str], folder: bool = False) -> None:
    """Refuse, before any work, an output that cannot be created at `path`: a folder where the file goes
    (or a file where the folder goes), a file above it, a folder above it this process may not write in,
    a read-only file system. One line naming the output and what is in its way; nothing is created.

    The writers refuse the same when they get there; a stage calls this first, so that an hour of
    training or rendering is not spent on an output that cannot be written."""
    path = Path(path)
    if not path.is_symlink():
        if folder and path.exists() and not path.is_dir():
            raise DataError(f"{path}: is a file, but this output is a folder (move the file away or name another path)")
        if not folder and path.is_dir():
            raise DataError(_FOLDER_NOT_FILE.format(path=path))
    above = path.parent
    while not above.exists() and not above.is_symlink() and above != above.parent:
        above = above.parent
    if not above.is_dir():
        why = f"{above} is a file, not a folder" if above.exists() else f"{above} is a dangling link"
    elif not os.access(above, os.W_OK | os.X_OK, effective_ids=os.access in os.supports_effective_ids):
        read_only = bool(os.statvfs(above).f_flag & os.ST_RDONLY)
        why = f"{above} is on a read-only file system" if read_only else f"no permission to write in {above}"
    else:
        return
    raise OutputError(f"{path}: cannot write this output ({why}); nothing was written")


def check_outputs(
    files: Sequence[str | os.PathLike[str] | None] = (), folders: Sequence[str | os.PathLike[str] | None] = ()
) -> None:
    """`check_output` for each of `files` and `folders` (None entries are skipped: an output not asked for)."""
    for path in files:
        if path is not None:
            check_output(path)
    for path in folders:
        if path is not None:
            check_output(path, folder=True)


@contextlib.contextmanager
def _creating(path: Path) -> Iterator[None]:
    try:
        yield
    except OSError as e:
        blocked = blocked_output(path, e)
        if blocked is None:
            raise
        raise blocked from None


def _tmp_sibling(path: Path, suffix: str = "") -> Path:
    with _creating(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{suffix}", dir=path.parent)
    # mkstemp makes the file 0600; the output gets the permissions any new file of the user gets.
    os.fchmod(fd, 0o666 & ~umask())
    os.close(fd)
    return Path(name)


def _tmp_dir(path: Path, suffix: str) -> Path:
    with _creating(path):
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent))
    tmp.chmod(0o777 & ~umask())  # mkdtemp makes it 0700
    return tmp


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success rename it onto `path`, on error remove it.

    Keeps the final suffix on the temporary name, so writers that dispatch on it (matplotlib, cv2)
    still work.
    """
    path = Path(path)
    if path.is_dir() and not path.is_symlink():
        raise DataError(_FOLDER_NOT_FILE.format(path=path))
    with _parents_undone_on_error(path):
        remove_stale_temporaries(path)
        tmp = _tmp_sibling(path, suffix=path.suffix)
        try:
            yield tmp
            os.replace(tmp, path)
        except BaseException as e:
            tmp.unlink(missing_ok=True)
            _raise_if_full(e, path)
            raise


@contextlib.contextmanager
def atomic_paths(paths: list[str | os.PathLike[str]]) -> Iterator[list[Path]]:
    """Temporary paths for outputs that belong together; on success they appear together or not at all.

    The old outputs are removed first, then the new ones renamed into place in order: the last
    path is the commit point. A kill in between leaves some of them absent (a clean "missing
    file" for a reader), never an old one beside a new one.
    """
    targets = [Path(p) for p in paths]
    for path in targets:  # every one before any is made: a wrong second path leaves no folder for the first
        check_output(path)
    for path in targets:
        remove_stale_temporaries(path)
    temps: list[Path] = []
    try:
        for path in targets:  # one by one: when the second cannot be made, the first is removed again
            temps.append(_tmp_sibling(path, suffix=path.suffix))
        yield temps
        for path in reversed(targets):
            path.unlink(missing_ok=True)
        for tmp, path in zip(temps, targets, strict=True):
            os.replace(tmp, path)
    except BaseException as e:
        for tmp in temps:
            tmp.unlink(missing_ok=True)
        _raise_if_full(e, targets[-1])
        raise


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w", **kwargs) -> Iterator[IO]:
    """`open(path, mode)` that only appears under `path` once the block finished without error."""
    if not any(m in mode for m in "wx"):
        raise ValueError(f"atomic_open writes; mode {mode!r} does not")
    with atomic_path(path) as tmp, open(tmp, mode, **kwargs) as f:
        yield f


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield an empty temporary folder beside `path`; on success it replaces `path` as a whole.

    An existing `path` is moved aside first and removed only after the new one is in place, so
    an interruption never leaves a mixture of old and new files.
    """
    path = Path(path)
    if path.is_file() and not path.is_symlink():
        raise DataError(f"{path}: is a file, but this output is a folder (move the file away or name another path)")
    with _parents_undone_on_error(path):
        with _creating(path):
            path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(path)
        tmp = _tmp_dir(path, ".tmp")
        try:
            yield tmp
        except BaseException as e:
            shutil.rmtree(tmp, ignore_errors=True)
            _raise_if_full(e, path)
            raise
    old = None
    if path.is_symlink() or path.is_file():
        old = _tmp_sibling(path, suffix=".old")
        os.replace(path, old)
    elif path.exists():
        old = _tmp_dir(path, ".old")
        os.replace(path, old / path.name)
    os.replace(tmp, path)
    if old is not None:
        # A symlink (say, to a user's KITTI folder) is removed as a link, never followed.
        if old.is_dir() and not old.is_symlink():
            shutil.rmtree(old, ignore_errors=True)
        else:
            old.unlink(missing_ok=True)


# --------------------------------------------------------------------------------------------
# JSON and PNG


def finite_or_none(value: Any) -> Any:
    """JSON has no NaN: nan and inf become null, recursively; numpy scalars become Python numbers."""
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_or_none(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Write JSON atomically, keys in the order given, NaN and inf as null."""
    with atomic_open(path, "w") as f:
        json.dump(finite_or_none(data), f, indent=2, allow_nan=False)
        f.write("\n")


def read_bytes(path: str | os.PathLike[str], what: str = "file", error: type[Exception] = DataError) -> bytes:
    """A file's bytes; one `error` line naming it when it is missing, a dangling link or a link loop,
    a folder, or unreadable. (The file name may be any bytes: Python opens it, never a C++ library.)"""
    path = Path(path)
    try:
        return path.read_bytes()
    except FileNotFoundError:
        dangling = " (a dangling symbolic link)" if path.is_symlink() else ""
        raise error(f"{path}: no such {what}{dangling}") from None
    except IsADirectoryError:
        raise error(f"{path}: is a folder, expected a {what}") from None
    except OSError as e:  # ELOOP (a symbolic link loop), EACCES, EIO, ...
        raise error(f"{path}: cannot read this {what} ({e.strerror or e})") from None


def read_text(path: str | os.PathLike[str], what: str = "file", error: type[Exception] = DataError) -> str:
    """A UTF-8 text file's text (newlines as written); one `error` line as `read_bytes`, or when it is not UTF-8."""
    data = read_bytes(path, what, error)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise error(f"{path}:{line}: not UTF-8 text (byte 0x{data[e.start]:02x}), expected a {what}") from None


def read_json(path: str | os.PathLike[str]) -> Any:
    """Parsed JSON; a one-line `DataError` naming the file (and line) when missing or malformed."""
    path = Path(path)
    try:
        return json.loads(read_text(path, "JSON file"))
    except json.JSONDecodeError as e:
        raise DataError(f"{path}:{e.lineno}: not valid JSON ({e.msg})") from None


def write_csv(path: str | os.PathLike[str], columns: Mapping[str, Any]) -> None:
    """Columns of equal length as a CSV table with a header (DVC plots read it), atomically."""
    names = list(columns)
    data = [np.asarray(columns[n]).ravel() for n in names]
    if len({len(d) for d in data}) > 1:
        raise ValueError(f"{path}: columns of different lengths {[len(d) for d in data]}")
    with atomic_open(path, "w", newline="") as f:
        f.write(",".join(names) + "\n")
        for row in zip(*data, strict=True):
            f.write(",".join(_csv_cell(v) for v in row) + "\n")


def _csv_cell(value: Any) -> str:
    if isinstance(value, np.floating | float):
        return "" if not math.isfinite(value) else repr(float(value))
    return str(value.item() if isinstance(value, np.generic) else value)


def write_png(path: str | os.PathLike[str], image: np.ndarray) -> None:
    """Write an (H, W) or (H, W, 3) uint8 image as PNG, atomically."""
    import cv2  # not at import time: most users of this module never write an image

    path = Path(path)
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(image))
    if not ok:
        raise ValueError(f"{path}: PNG encoding failed for an image of shape {image.shape}")
    with atomic_path(path) as tmp:
        tmp.write_bytes(buf.tobytes())
