"""File checks shared by the motion readers of :mod:`kinretarget.io`."""

from __future__ import annotations

import stat
from pathlib import Path

from kinretarget.errors import MotionFileError

__all__ = ["check_regular_file"]


def check_regular_file(path: Path, what: str, *, missing_ok: bool = False) -> None:
    """Refuse ``path`` unless it is a regular file (symbolic links are followed), before anything opens it.

    A named pipe blocks its reader until something writes to it, and a character device such as
    ``/dev/zero`` never ends: reading either would hang or fill the memory. The motion readers of
    :mod:`kinretarget.io` share this check.

    Args:
        path: the file.
        what: what the file should be, for the message (``"BVH file"``).
        missing_ok: return quietly when nothing is at ``path`` (the caller reports it its own way).

    Raises:
        MotionFileError: nothing at ``path`` (unless ``missing_ok``), or something other than a regular file
            there (the message says what: a directory, a named pipe, a device, a socket).
    """
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        if missing_ok:
            return
        raise MotionFileError(f"cannot read {what} {path}: no such file") from None
    except OSError as exc:
        raise MotionFileError(f"cannot read {what} {path}: {exc}") from exc
    if stat.S_ISREG(mode):
        return
    kinds = [
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a named pipe (FIFO)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ]
    kind = next((name for test, name in kinds if test(mode)), "a special file")
    raise MotionFileError(
        f"cannot read {what} {path}: it is {kind}, not a regular file; save the motion to a file first and pass "
        "that file's path"
    )
