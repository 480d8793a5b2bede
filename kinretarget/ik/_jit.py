"""numba's ``njit`` and ``prange``, or pure-Python stand-ins where numba cannot be imported.

The kernels are plain Python on floats and tuples, so they run (slowly) without numba too.

Compiled kernels are cached in ``<kinretarget cache>/numba/<hash of the files that define kernels>`` (the
cache folder is ``$KINRETARGET_CACHE`` or the user's cache directory), unless ``NUMBA_CACHE_DIR`` is set. numba
invalidates a cached kernel when its own file changes, but not when a function it calls from another file
does (``sincos`` is inlined into kernels of two modules): a folder per version of the sources keeps an
edited or upgraded package from running stale machine code.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any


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
    package = Path(__file__).resolve().parents[1]
    env = os.environ.get("KINRETARGET_CACHE", "").strip()
    if env:
        base = Path(env)
    else:
        import platformdirs

        base = Path(platformdirs.user_cache_dir("kinretarget"))
    # the files that define kernels: a kernel can only call other compiled functions
    kernels = [f for f in sorted(package.rglob("*.py")) if f != Path(__file__).resolve() and "njit(" in f.read_text()]
    return base / "numba" / sources_tag(kernels)


njit: Any
prange: Any
try:
    import numba

    if not getattr(numba.config, "CACHE_DIR", ""):  # the user's NUMBA_CACHE_DIR wins
        try:
            folder = kernel_cache_dir()
            folder.mkdir(parents=True, exist_ok=True)
            setattr(numba.config, "CACHE_DIR", str(folder))  # noqa: B010 - numba.config has no stubs
        except OSError:  # pragma: no cover - an unwritable cache: numba's default (beside the sources)
            pass
    njit, prange = numba.njit, numba.prange
except ImportError:  # pragma: no cover - numba is a dependency; this keeps a broken install usable
    njit, prange = _identity, range

__all__ = ["kernel_cache_dir", "njit", "prange", "sources_tag"]
