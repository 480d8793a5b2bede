"""Three-vectors as tuples of components, and a scalar twin of the numpy functions the kernel uses.

The elbow-circle kernel is written once on component tuples ``(x, y, z)`` whose entries are either
numpy arrays (a batch, structure of arrays, so every operation streams over contiguous memory) or plain
Python floats (one target: no numpy call overhead, which keeps a single solve at a few microseconds).
"""

from __future__ import annotations

import math
from typing import Any

Vec = tuple[Any, Any, Any]


def dot(a: Vec, b: Vec) -> Any:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(a: Vec, s: Any) -> Vec:
    return (a[0] * s, a[1] * s, a[2] * s)


def comb(a: Vec, s: Any, b: Vec, t: Any) -> Vec:
    """``s * a + t * b``."""
    return (a[0] * s + b[0] * t, a[1] * s + b[1] * t, a[2] * s + b[2] * t)


def comb3(a: Vec, s: Any, b: Vec, t: Any, c: Vec, u: Any) -> Vec:
    """``s * a + t * b + u * c``."""
    return (
        a[0] * s + b[0] * t + c[0] * u,
        a[1] * s + b[1] * t + c[1] * u,
        a[2] * s + b[2] * t + c[2] * u,
    )


def rotate(axis: tuple[float, float, float], v: Vec, c: Any, s: Any) -> Vec:
    """Rotate ``v`` about the unit ``axis`` by the angle whose cosine and sine are ``c``, ``s`` (Rodrigues)."""
    k = dot(axis, v) * (1.0 - c)
    x = cross(axis, v)
    return (
        v[0] * c + x[0] * s + axis[0] * k,
        v[1] * c + x[1] * s + axis[1] * k,
        v[2] * c + x[2] * s + axis[2] * k,
    )


class ScalarMath:
    """The few numpy functions the kernel calls, for Python floats."""

    sqrt = staticmethod(math.sqrt)
    arctan2 = staticmethod(math.atan2)
    arccos = staticmethod(math.acos)
    cos = staticmethod(math.cos)
    sin = staticmethod(math.sin)
    floor = staticmethod(math.floor)

    @staticmethod
    def where(cond: bool, a: float, b: float) -> float:
        return a if cond else b

    @staticmethod
    def clip(x: float, lo: float, hi: float) -> float:
        return lo if x < lo else hi if x > hi else x

    @staticmethod
    def maximum(a: float, b: float) -> float:
        return a if a > b else b

    @staticmethod
    def abs(x: float) -> float:
        return -x if x < 0.0 else x
