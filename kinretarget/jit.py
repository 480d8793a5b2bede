"""numba's ``njit`` and ``prange``, or pure-Python stand-ins where numba cannot be imported.

The kernels are plain Python on floats and tuples, so they run (slowly) without numba too.

Compiled kernels are cached in ``<kinretarget cache>/numba/<hash of the files that define kernels>`` (the
cache folder is ``$KINRETARGET_CACHE`` or the user's cache directory), unless ``NUMBA_CACHE_DIR`` is set.
The folder is given to each kernel when it is defined (:func:`kernel_folder`); numba's process-wide
``CACHE_DIR`` is left as the user set it. numba
invalidates a cached kernel when its own file changes, but not when a function it calls from another file
does (``sincos`` is inlined into kernels of two modules): a folder per version of the sources keeps an
edited or upgraded package from running stale machine code.

The folder follows the rule of every kinretarget cache (:func:`kinretarget.caches.cache_folder`): created
readable and writable by its owner only; one that another user owns or can write is not used (numba's cache
files are pickles: a planted one would run its author's code), nor is one that cannot be written: the
kernels are then compiled into a temporary folder of the process. When the first kernel is defined, the
cached kernels of any function whose files are damaged (truncated, garbled) are removed, so that they are
compiled again instead of failing every run, and so are the temporary files of numba writers that were
killed.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import logging
import pickletools
import struct
import time
from collections.abc import Callable, Iterator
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


def tolerate_failed_saves(cache: Any) -> None:
    """Make ``cache.save_overload`` (one kernel's numba cache) log an ``OSError`` instead of raising it.

    numba raises when it cannot write a kernel it has just compiled (a full disk: the folder passed the
    rule's write probe, the data did not fit), and the call that compiled it fails with the kernel in hand.
    The kernel is kept in memory; only the next run compiles it again. numba's writer removes its own
    temporary file when the write fails. Only the given cache object changes (kinretarget's kernels; other
    numba users of the process keep numba's behaviour).
    """
    original = cache.save_overload
    if getattr(original, "_tolerant", False):
        return

    def save_overload(sig: Any, data: Any) -> None:
        try:
            original(sig, data)
        except OSError as exc:
            if "numba" not in _warned:
                _warned.add("numba")
                _log.warning("cannot write compiled kernels to the cache (%s); they are compiled again next run", exc)

    save_overload._tolerant = True  # type: ignore[attr-defined]
    cache.save_overload = save_overload


@functools.cache
def kernel_folder() -> Path | None:
    """The folder this process caches kinretarget's compiled kernels in (``None``: not cached).

    ``NUMBA_CACHE_DIR`` when the user set it; else :func:`kernel_cache_dir` under the rule of every cache, or
    the process's temporary folder when that one is refused or read-only. Chosen, and healed
    (:func:`heal_kernel_cache`), when the first cached kernel is defined.
    """
    user = getattr(numba.config, "CACHE_DIR", "") if numba is not None else ""
    if user:
        return Path(user)
    cache = cache_folder("numba", kernel_cache_dir().name)
    folder = cache.work_folder()
    if folder is not None and folder == cache.path:
        heal_kernel_cache(folder)
    return folder


@contextlib.contextmanager
def _numba_cache_dir(folder: Path) -> Iterator[None]:
    """numba's ``CACHE_DIR`` set to ``folder`` while a kernel is defined, then restored.

    numba reads the setting once per function, when ``@njit(cache=True)`` builds the function's cache
    locator, and keeps the path: the process-wide setting need not outlive the definition.
    """
    config = numba.config
    before = getattr(config, "CACHE_DIR", "")
    setattr(config, "CACHE_DIR", str(folder))  # noqa: B010 - numba.config has no stubs
    try:
        yield
    finally:
        setattr(config, "CACHE_DIR", before)  # noqa: B010


def _compile(function: Callable[..., Any], args: tuple[Any, ...], options: dict[str, Any]) -> Any:
    """``numba.njit(*args, **options)(function)``, with kinretarget's kernel cache when ``cache=True``."""
    if not options.get("cache"):
        return numba.njit(*args, **options)(function)
    folder = kernel_folder()
    if folder is None:
        return numba.njit(*args, **{**options, "cache": False})(function)
    with _numba_cache_dir(folder):
        dispatcher = numba.njit(*args, **options)(function)
    cache = getattr(dispatcher, "_cache", None)  # numba's per-function cache; absent in other numba versions
    if cache is not None and hasattr(cache, "save_overload"):
        tolerate_failed_saves(cache)
    return dispatcher


def _njit(*args: Any, **options: Any) -> Any:
    """numba's ``njit`` (``@njit`` or ``@njit(**options)``), caching kernels in :func:`kernel_folder`.

    Defining a kernel changes no process-wide setting (see :func:`_numba_cache_dir`).
    """
    if len(args) == 1 and callable(args[0]) and not options:
        return _compile(args[0], (), {})

    def wrap(function: Callable[..., Any]) -> Any:
        return _compile(function, args, options)

    return wrap


_log = logging.getLogger(__name__)
_warned: set[str] = set()
njit: Any
prange: Any
numba: Any
try:
    import numba

    njit, prange = _njit, numba.prange
except ImportError:  # pragma: no cover - numba is a dependency; this keeps a broken install usable
    numba = None
    njit, prange = _identity, range

__all__ = [
    "heal_kernel_cache",
    "kernel_cache_dir",
    "kernel_folder",
    "njit",
    "prange",
    "private_folder",
    "sources_tag",
]
