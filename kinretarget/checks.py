"""Argument checks shared by the layers: one message for one mistake, wherever it is made.

Every check raises :class:`~kinretarget.errors.InvalidInputError` naming the argument, its unit and
the value it got.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from kinretarget.errors import InvalidInputError

__all__ = ["MAX_COORDINATE", "as_numbers", "check_plausible", "positive"]

#: [m] positions with a coordinate beyond this are refused as targets: no arm reaches a kilometre, such a
#: target is a unit mistake (millimetres read as metres), and far beyond it squared distances overflow.
MAX_COORDINATE = 1e3


def shown(x: Any) -> str:
    """``repr(x)``, cut to 80 characters for a message."""
    text = repr(x)
    return text if len(text) <= 80 else text[:77] + "..."


def positive(name: str, value: object, unit: str = "") -> float:
    """``value`` as a float if it is a finite number above zero (a bool is not a number here).

    Raises:
        InvalidInputError: anything else (the message names ``name`` and ``unit``).
    """
    ok = not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
    if ok:
        v = float(value)  # type: ignore[arg-type]
        if math.isfinite(v) and v > 0.0:
            return v
    where = f" [{unit}]" if unit else ""
    raise InvalidInputError(f"{name} must be a positive finite number{where}, got {shown(value)}")


def as_numbers(name: str, x: Any, unit: str) -> np.ndarray:
    """``x`` as a float array; strings, complex numbers and other non-numbers are refused.

    (``np.asarray(x, dtype=float)`` alone would read ``"1.5"`` as a number, drop the imaginary part of a
    complex number with a warning, and fail on ``"abc"`` with a bare ``ValueError``.)

    Raises:
        InvalidInputError: ``x`` is not a number or an array of numbers (the message names ``name``).
    """
    try:
        a = np.asarray(x)
    except (TypeError, ValueError) as exc:  # a ragged list
        raise InvalidInputError(f"{name} must be numbers [{unit}] of a regular shape, got {shown(x)}: {exc}") from exc
    if a.dtype.kind in "biuf":
        return a.astype(float, copy=False)
    if a.dtype.kind == "O":  # e.g. Fractions or numpy scalars in a list
        try:
            return a.astype(float)
        except (TypeError, ValueError):
            pass
    what = "a number" if a.ndim == 0 else "numbers"
    raise InvalidInputError(f"{name} must be {what} [{unit}], got {shown(x)} ({a.dtype.name})")


def check_plausible(P: np.ndarray, name: str) -> None:
    """Refuse finite targets ``P (..., 3)`` [m] with a coordinate beyond :data:`MAX_COORDINATE`.

    Raises:
        InvalidInputError: such a coordinate (the message gives it and its batch index).
    """
    far = np.abs(P) > MAX_COORDINATE
    if far.any():
        where = np.argwhere(far)[0]
        index = where[:-1].tolist()
        raise InvalidInputError(
            f"{name}: a coordinate of {float(P[tuple(where)]):g} m" + (f" at batch index {index}" if index else "")
            + f", beyond {MAX_COORDINATE:g} m (the plausibility bound kinretarget.checks.MAX_COORDINATE); "
            "targets are in metres in the robot's world frame (is the motion in millimetres?)"
        )  # fmt: skip
