"""numba's ``njit`` and ``prange``, or pure-Python stand-ins where numba cannot be imported.

The kernels are plain Python on floats and tuples, so they run (slowly) without numba too.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


def _identity(*args: Any, **kwargs: Any) -> Any:
    """Return the function unchanged (no compilation)."""
    if args and callable(args[0]):
        return args[0]

    def wrap(f: Callable[..., Any]) -> Callable[..., Any]:
        return f

    return wrap


njit: Any
prange: Any
try:
    import numba

    njit, prange = numba.njit, numba.prange
except ImportError:  # pragma: no cover - numba is a dependency; this keeps a broken install usable
    njit, prange = _identity, range

__all__ = ["njit", "prange"]
