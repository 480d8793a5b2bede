"""numba's ``njit`` and ``prange``, or pure-Python stand-ins where numba cannot be imported.

The kernels are plain Python on floats and tuples, so they run (slowly) without numba too.

Compiled kernels are cached in ``<kinretarget cache>/numba/<hash of the files that define kernels>`` (the
cache folder is ``$KINRETARGET_CACHE`` or the user's cache directory), unless ``NUMBA_CACHE_DIR`` is set. numba
invalidates a cached kernel when its own file changes, but not when a function it calls from another file
does (``sincos`` is inlined into kernels of two modules): a folder per version of the sources keeps an
edited or upgraded package from running stale machine code.

The folder follows the rule of every kinretarget cache (:func:`kinretarget.caches.cache_folder`): created
readable and writable by its owner only; one that another user owns or can write is not used (numba's cache
files are pickles: a planted one would run its author's code), nor is one that cannot be written: the
kernels are then compiled into a temporary folder of the process. At import, the cached kernels of any
function whose files are damaged (truncated, garbled) are removed, so that they are compiled again instead
of failing every run, and so are the temporary files of numba writers that were killed.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import pickletools
import struct
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from kinretarget.atomic import STALE_AFTER
from kinretarget.caches import cache_folder, cache_root, private_folder


def _identity(*args: Any, **kwargs: Any) -> Any:
    """Return the function unchanged (no compilation)."""
    if args and callable(args[0]):
        return args[0]

    def wrap(f: Callable[..., Any]) -> Callable[..., Any]:
        return f

    return wrap


def sources_tag(files: list[Path]) -> str:
    """A short hash of the files' contents, in the given order."""
    h = hashlib.sha1()
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def kernel_cache_dir() -> Path:
    """The folder compiled kernels are cached in (see the module docstring)."""
    package = Path(__file__).resolve().parent
    # the files that define kernels: a kernel can only call other compiled functions
    kernels = [f for f in sorted(package.rglob("*.py")) if f != Path(__file__).resolve() and "njit(" in f.read_text()]
    return cache_root() / "numba" / sources_tag(kernels)


def _intact(data: bytes, pickles: int) -> bool:
    """Whether ``data`` is exactly ``pickles`` well-formed pickles, read opcode by opcode (nothing is built)."""
    pos = 0
    try:
        for _ in range(pickles):
            end = None
            for op, _arg, at in pickletools.genops(data[pos:]):
                if op.name == "STOP" and at is not None:
                    end = at + 1
            if end is None:
                return False
            pos += end
    except (ValueError, EOFError, UnicodeDecodeError, struct.error):
        return False
    return pos == len(data)


def heal_kernel_cache(folder: Path) -> list[Path]:
    """Remove the cached kernels of every function whose cache files are damaged (truncated or garbled:
    not whole pickles), so that numba compiles them again instead of failing on every run, and the
    temporary files (``*.nb[ic].tmp.*``) of numba writers killed more than :data:`STALE_AFTER` ago.

    An index file (``*.nbi``) is two pickles, a data file (``*.nbc``) one. Returns the files removed.
    """
    removed: list[Path] = []
    damaged = set()
    for f in sorted(folder.rglob("*.nb[ic]")):
        try:
            whole = _intact(f.read_bytes(), 2 if f.suffix == ".nbi" else 1)
        except OSError:
            whole = False
        if not whole:
            # "<module>.<function>-<line>.py311.nbi" and its "<...>.py311.<n>.nbc" share the stem before .pyXY
            damaged.add((f.parent, f.name.split(".py", 1)[0] if ".py" in f.name else f.stem))
    for parent, stem in damaged:
        for f in parent.glob(f"{stem}.py*"):
            with contextlib.suppress(OSError):
                f.unlink()
                removed.append(f)
    now = time.time()
    for f in folder.rglob("*.nb[ic].tmp.*"):  # numba writes "<file>.tmp.<uuid>", then renames it
        with contextlib.suppress(OSError):
            if now - f.lstat().st_mtime > STALE_AFTER:
                f.unlink()
                removed.append(f)
    return removed


def tolerate_failed_saves(cache_class: Any) -> None:
    """Make ``cache_class.save_overload`` (numba's ``Cache``) log an ``OSError`` instead of raising it.

    numba raises when it cannot write a kernel it has just compiled (a full disk: the folder passed the
    rule's write probe, the data did not fit), and the call that compiled it fails with the kernel in hand.
    The kernel is kept in memory; only the next run compiles it again. numba's writer removes its own
    temporary file when the write fails. The change is process-wide (numba has no hook for it) and applies
    to every numba cache of the process: a failed save never loses a compiled function.
    """
    original = cache_class.save_overload
    if getattr(original, "_tolerant", False):
        return

    def save_overload(self: Any, sig: Any, data: Any) -> None:
        try:
            original(self, sig, data)
        except OSError as exc:
            if "numba" not in _warned:
                _warned.add("numba")
                _log.warning("cannot write compiled kernels to the cache (%s); they are compiled again next run", exc)

    save_overload._tolerant = True  # type: ignore[attr-defined]
    cache_class.save_overload = save_overload


_log = logging.getLogger(__name__)
_warned: set[str] = set()
njit: Any
prange: Any
try:
    import numba
    from numba.core.caching import Cache

    tolerate_failed_saves(Cache)

    if not getattr(numba.config, "CACHE_DIR", ""):  # the user's NUMBA_CACHE_DIR wins
        cache = cache_folder("numba", kernel_cache_dir().name)
        folder = cache.work_folder()  # a refused or read-only cache: a temporary folder of this process
        if folder is not None:
            if folder == cache.path:
                heal_kernel_cache(folder)
            setattr(numba.config, "CACHE_DIR", str(folder))  # noqa: B010 - numba.config has no stubs
    njit, prange = numba.njit, numba.prange
except ImportError:  # pragma: no cover - numba is a dependency; this keeps a broken install usable
    njit, prange = _identity, range

__all__ = ["heal_kernel_cache", "kernel_cache_dir", "njit", "prange", "private_folder", "sources_tag"]
