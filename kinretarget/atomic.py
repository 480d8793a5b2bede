"""Atomic file writes: a temporary file in the target's folder, flushed, then renamed over the target.

A reader never sees a half-written file, and a write that fails leaves the old file (if any) as it was
and no temporary file behind. Every file kinretarget writes (trajectories, reports, grids, repertoires,
languages, converted URDFs and meshes) goes through :func:`atomic_write`.

A writer killed outright (``kill -9``, a power cut) cannot remove its temporary file
(``.<name>.<random>.tmp``): each write removes those of its folder that are older than :data:`STALE_AFTER`
(:func:`remove_stale_temporaries`), so a writer still at work is never disturbed.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO

import numpy as np

from kinretarget.errors import FileWriteError, KinRetargetError

__all__ = [
    "STALE_AFTER",
    "atomic_savez",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "failed_io",
    "remove_stale_temporaries",
]


def failed_io(exc: BaseException) -> bool:
    """Whether ``exc`` is, or was raised from, an ``OSError`` (a file that could not be read or written)."""
    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, OSError):
            return True
        seen = seen.__cause__
    return False


#: A temporary file (or an output set's staging folder) older than this [s] belongs to a writer that was killed.
STALE_AFTER = 600.0

# the temporary files of atomic_write: mkstemp's ".<name>." prefix, 8 random characters and ".tmp"
_TEMPORARY = re.compile(r"\..+\.[a-z0-9_]{8}\.tmp")


def _umask() -> int:
    # os.umask can only be read by setting it; restore it at once
    mask = os.umask(0)
    os.umask(mask)
    return mask


def remove_stale_temporaries(folder: str | Path, older_than: float = STALE_AFTER) -> list[Path]:
    """Remove the temporary files of :func:`atomic_write` in ``folder`` last changed more than ``older_than``
    seconds ago: what writers that were killed left. Files that cannot be removed are left; returns those
    removed."""
    now = time.time()
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        if not (entry.name.startswith(".") and entry.name.endswith(".tmp") and _TEMPORARY.fullmatch(entry.name)):
            continue
        with contextlib.suppress(OSError):
            if entry.is_dir(follow_symlinks=False) or now - entry.stat(follow_symlinks=False).st_mtime <= older_than:
                continue
            os.unlink(entry.path)
            removed.append(Path(entry.path))
    return removed


def atomic_write(
    path: str | Path,
    write: Callable[[IO[bytes]], object],
    *,
    make_parents: bool = False,
    error: type[KinRetargetError] = FileWriteError,
) -> Path:
    """Write ``path`` through ``write(file)`` on a temporary file of the same folder, then rename it.

    Args:
        path: the file to write.
        write: writes the content to the (binary) file it is given.
        make_parents: create missing parent folders; otherwise a missing folder is an error.
        error: the exception raised when the file cannot be written.

    The stale temporary files of killed writers in the folder are removed first
    (:func:`remove_stale_temporaries`).

    Raises:
        error: the folder does not exist (and is not to be made) or the file cannot be written. Any
            exception of ``write`` propagates; either way no temporary file is left and ``path`` is unchanged.
    """
    p = Path(path)
    if make_parents:
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise error(f"cannot write {p}: {exc}") from exc
    if not p.parent.is_dir():
        raise error(f"cannot write {p}: folder {p.parent} does not exist")
    remove_stale_temporaries(p.parent)
    try:
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    except OSError as exc:
        raise error(f"cannot write {p}: {exc}") from exc
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        # mkstemp makes the file private; give it the permissions a plain open() would
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, p)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise error(f"cannot write {p}: {exc}") from exc
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return p


def atomic_write_bytes(
    path: str | Path, data: bytes, *, make_parents: bool = True, error: type[KinRetargetError] = FileWriteError
) -> Path:
    """Write ``data`` to ``path`` atomically (parent folders made by default)."""
    return atomic_write(path, lambda f: f.write(data), make_parents=make_parents, error=error)


def atomic_write_text(
    path: str | Path, text: str, *, make_parents: bool = True, error: type[KinRetargetError] = FileWriteError
) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (parent folders made by default)."""
    return atomic_write_bytes(path, text.encode("utf-8"), make_parents=make_parents, error=error)


def atomic_savez(
    path: str | Path,
    arrays: Mapping[str, np.ndarray],
    *,
    make_parents: bool = True,
    error: type[KinRetargetError] = FileWriteError,
) -> Path:
    """Write a compressed ``.npz`` of ``arrays`` atomically (no pickles: plain arrays only)."""
    return atomic_write(
        path,
        lambda f: np.savez_compressed(f, **arrays),  # type: ignore[arg-type]
        make_parents=make_parents,
        error=error,
    )
