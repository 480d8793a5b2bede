"""The small compiled pieces every IK kernel shares: 3-vectors as tuples, the swivel's reference directions.

Vectors are tuples of three floats (no allocation in a kernel); :func:`vec3` reads one out of the packed
chain array (:mod:`kinretarget.ik.layout`). :data:`FLAG` and :func:`cache_twin` are the two rules that
keep the kernels' first compilation short (``docs/architecture.md``, "Compiled kernels").
"""

from __future__ import annotations

import math
import types
from collections.abc import Callable
from typing import Any

import numpy as np

from kinretarget.jit import njit

__all__ = [
    "FLAG",
    "TWO_PI",
    "cache_twin",
    "circle_basis",
    "circle_basis_one",
    "comb3",
    "cross3",
    "dot3",
    "rotate3",
    "sp1",
    "vec3",
]

Vec = tuple[float, float, float]
TWO_PI = 2.0 * math.pi
# flags for calls from one kernel to another: numba compiles a callee once more for every pattern of
# literal arguments (``True``) it is called with, and solve_one takes ~4 s to compile; a flag read from
# this array is a plain bool, so every caller shares the one compilation
FLAG = np.array([False, True])


@njit(cache=True, inline="always")  # inlined: called with a literal offset, it compiled once per offset
def vec3(C: np.ndarray, i: int) -> Vec:
    """The 3-vector at offset ``i`` of the packed chain array ``C``."""
    return (C[i], C[i + 1], C[i + 2])


@njit(cache=True)
def dot3(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True)
def cross3(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True)
def comb3(a: Vec, s: float, b: Vec, t: float, c: Vec, u: float) -> Vec:
    """``a s + b t + c u``."""
    return (a[0] * s + b[0] * t + c[0] * u, a[1] * s + b[1] * t + c[1] * u, a[2] * s + b[2] * t + c[2] * u)


@njit(cache=True)
def rotate3(axis: Vec, v: Vec, c: float, s: float) -> Vec:
    """Rotate ``v`` about the unit ``axis`` by the angle of cosine ``c`` and sine ``s`` (Rodrigues)."""
    return comb3(v, c, cross3(axis, v), s, axis, dot3(axis, v) * (1.0 - c))


@njit(cache=True)
def sp1(k: Vec, u: Vec, v: Vec) -> tuple[float, float, float]:
    """Paden-Kahan subproblem 1: the angle about unit ``k`` that turns ``u`` onto ``v``'s half-plane.

    Returns:
        The angle [rad] and its cosine and sine (from the same two numbers: no further trigonometry).
    """
    y = dot3(k, cross3(u, v))
    x = dot3(u, v) - dot3(k, u) * dot3(k, v)
    r = math.sqrt(x * x + y * y)
    if r == 0.0:
        return 0.0, 1.0, 0.0
    return math.atan2(y, x), x / r, y / r


@njit(cache=True)
def circle_basis_one(n: Vec) -> tuple[Vec, Vec]:
    """Unit ``e1`` (lowest elbow direction: -z projected on the circle plane) and ``e2 = n x e1``."""
    gx, gy, gz = n[2] * n[0], n[2] * n[1], n[2] * n[2] - 1.0
    if gx * gx + gy * gy + gz * gz < 1e-18:  # vertical n: the elbow backward, -x projected
        gx, gy, gz = n[0] * n[0] - 1.0, n[0] * n[1], n[0] * n[2]
    inv = 1.0 / math.sqrt(gx * gx + gy * gy + gz * gz)
    e1 = (gx * inv, gy * inv, gz * inv)
    return e1, cross3(n, e1)


@njit(cache=True)
def _circle_basis_batch(n: np.ndarray, e1: np.ndarray, e2: np.ndarray) -> None:
    for i in range(n.shape[0]):
        a, b = circle_basis_one((n[i, 0], n[i, 1], n[i, 2]))
        e1[i, 0], e1[i, 1], e1[i, 2] = a
        e2[i, 0], e2[i, 1], e2[i, 2] = b


def circle_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The swivel reference directions ``e1, e2 (N, 3)`` for unit shoulder-to-wrist directions ``n (N, 3)``."""
    e1 = np.empty_like(n, dtype=float)
    e2 = np.empty_like(n, dtype=float)
    _circle_basis_batch(np.ascontiguousarray(n, dtype=float), e1, e2)
    return e1, e2


def cache_twin(f: Callable[..., Any], suffix: str) -> Callable[..., Any]:
    """``f`` under the name ``<name><suffix>``, for compiling one function twice with ``cache=True``.

    numba names a function's cache files after its qualified name and first line, and its cache key does
    not hold the ``parallel`` flag: compiled twice as itself, the serial and the parallel build share one
    cache entry per signature, and a process loads whichever was written last for both (batches on one
    core, or a few targets paying a thread start). The twin has its own cache files.
    """
    twin = types.FunctionType(f.__code__, f.__globals__, f.__name__ + suffix, f.__defaults__, f.__closure__)
    twin.__qualname__ = f.__qualname__ + suffix
    return twin
