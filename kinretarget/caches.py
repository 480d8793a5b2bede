"""The one rule of kinretarget's caches: where they live, when their files may be read, where new ones go.

``<cache>`` is ``$KINRETARGET_CACHE`` when it is set and not blank, else the user's cache directory
(:func:`cache_root`). Each cache is a folder below it (``grids``, ``numba/<tag>``, ``pybullet``), or a folder
a caller names, and :func:`cache_folder` decides how it may be used:

* the folder, and any missing folder between it and ``<cache>``, is created readable and writable by its
  owner only (mode 0o700);
* a folder that another user owns, or that its group or others can write (it, or a folder above it up to
  ``<cache>``), is refused: its files are neither read nor written, since a planted file could change the
  results (or, for numba's pickles, run its author's code);
* a folder that cannot be written (read-only, or it cannot be created) is read but not written;
* where a cache is not written, the work is kept in memory, or, for a caller that needs files (PyBullet
  loads URDFs, numba keeps kernels in files), done in a private temporary folder of the process
  (:meth:`CacheFolder.work_folder`), removed at exit.

Each cache names its files by a hash of what they depend on and checks a file when it loads it: a damaged
one is rebuilt, never trusted. Files are written atomically (:mod:`kinretarget.atomic`); the temporary files
of writers that were killed are removed when the folder is next used (once older than
:data:`~kinretarget.atomic.STALE_AFTER`).
"""

from __future__ import annotations

import atexit
import logging
import os
import shutil
import stat
import tempfile
from dataclasses import dataclass
from pathlib import Path

from kinretarget.atomic import remove_stale_temporaries

__all__ = ["CACHE_ENV", "CacheFolder", "cache_folder", "cache_root", "foreign_reason", "private_folder"]

CACHE_ENV = "KINRETARGET_CACHE"
_log = logging.getLogger(__name__)
_scratch: dict[str, Path] = {}  # one private temporary folder per cache folder, for the whole process
_warned: set[tuple[str, str]] = set()


def cache_root() -> Path:
    """The folder of kinretarget's caches: ``$KINRETARGET_CACHE`` or the user's cache directory."""
    env = os.environ.get(CACHE_ENV, "").strip()
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("kinretarget"))


def _levels(folder: Path, top: Path | None) -> list[Path]:
    """``folder`` and the folders above it up to ``top`` (default: its parent; only ``folder`` when ``top`` is
    not above it)."""
    top = folder.parent if top is None else top
    if top == folder or top not in folder.parents:
        return [folder]
    levels = [folder]
    for parent in folder.parents:
        levels.append(parent)
        if parent == top:
            break
    return levels


def foreign_reason(folder: Path, top: Path | None = None) -> str | None:
    """Why ``folder`` (or a folder above it up to ``top``, default its parent) is not private, or ``None``.

    Private: it exists, this user owns it, and neither its group nor others can write it.
    """
    if not hasattr(os, "getuid"):  # pragma: no cover - Windows: no POSIX ownership to check
        return None
    for level in _levels(folder, top):
        try:
            st = level.stat()
        except OSError as exc:
            return f"{level} cannot be inspected ({exc.strerror or exc})"
        if st.st_uid != os.getuid():
            return f"{level} belongs to another user (uid {st.st_uid})"
        if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return f"{level} can be written by its group or others (mode {stat.S_IMODE(st.st_mode):#o})"
    return None


def private_folder(folder: Path, top: Path | None = None) -> bool:
    """Whether ``folder`` and the folders above it up to ``top`` (default: its parent) belong to this user and
    nobody else can write them (see :func:`foreign_reason`)."""
    return foreign_reason(folder, top) is None


def _can_write(folder: Path) -> bool:
    """Whether a file can be created in ``folder`` (tried, not guessed: root ignores the mode bits)."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def _warn_once(folder: Path, reason: str, what: str) -> None:
    if (str(folder), reason) not in _warned:
        _warned.add((str(folder), reason))
        _log.warning("kinretarget cache %s: %s; %s", folder, reason, what)


@dataclass(frozen=True)
class CacheFolder:
    """How one cache folder may be used (see the module docstring).

    Attributes:
        path: the folder.
        readable: its files may be used: it is private (see :func:`foreign_reason`).
        writable: new files may be written to it: it is private and a file could be created in it.
        reason: why it is not readable or not writable (empty when it is both).
    """

    path: Path
    readable: bool
    writable: bool
    reason: str = ""

    def work_folder(self) -> Path | None:
        """A folder to read and write this cache's files in: :attr:`path` when it is writable, else
        :meth:`scratch`."""
        return self.path if self.writable else self.scratch()

    def scratch(self) -> Path | None:
        """The private temporary folder of this process for this cache (made the first time, the same one for
        the whole process, removed at exit); ``None`` when it cannot be made."""
        key = str(self.path)
        if key not in _scratch:
            try:
                scratch = Path(tempfile.mkdtemp(prefix=f"kinretarget-{self.path.name}-"))
            except OSError as exc:
                _log.warning("cannot make a temporary folder for the cache %s: %s", self.path, exc)
                return None
            atexit.register(shutil.rmtree, scratch, True)
            _scratch[key] = scratch
        return _scratch[key]


def cache_folder(*parts: str, root: str | Path | None = None) -> CacheFolder:
    """The cache folder ``<root>/<parts...>``, created owner-only if missing, and how it may be used.

    Args:
        parts: the folder below ``root`` (none: ``root`` itself).
        root: the folder the rule starts at (default :func:`cache_root`): it and every folder below it down to
            the cache's own must be private.

    Returns:
        The folder, whether its files may be read and whether new ones may be written. A refused or
        unwritable folder is logged once per process (a warning that names the reason and the fix).
    """
    base = cache_root() if root is None else Path(root)
    folder = base.joinpath(*parts)
    made: OSError | None = None
    try:
        base.mkdir(mode=0o700, parents=True, exist_ok=True)
        for i in range(len(parts)):
            base.joinpath(*parts[: i + 1]).mkdir(mode=0o700, exist_ok=True)
    except OSError as exc:
        made = exc
    if not folder.is_dir():
        reason = f"it cannot be created ({made.strerror if made is not None and made.strerror else made})"
        _warn_once(folder, reason, "nothing is cached: the work is done again in every run")
        return CacheFolder(folder, readable=False, writable=False, reason=reason)
    foreign = foreign_reason(folder, base)
    if foreign is not None:
        _warn_once(
            folder,
            foreign,
            "its files are not used, nor is it written (a planted file would change the results); fix it with "
            f"chmod go-w (as its owner), or set {CACHE_ENV} to a folder of your own",
        )
        return CacheFolder(folder, readable=False, writable=False, reason=foreign)
    if not _can_write(folder):
        reason = "it cannot be written (read-only)"
        _warn_once(folder, reason, "new results are not written to it")
        return CacheFolder(folder, readable=True, writable=False, reason=reason)
    remove_stale_temporaries(folder)  # what killed writers left, even when this run writes nothing
    return CacheFolder(folder, readable=True, writable=True)
