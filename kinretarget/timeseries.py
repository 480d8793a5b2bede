"""Checks and facts of time stamps, shared by the demonstration and the joint trajectory."""

from __future__ import annotations

import math

import numpy as np

from kinretarget.errors import InvalidInputError

__all__ = ["check_time", "first_frames", "frame_rate"]


def check_time(time: object, what: str) -> np.ndarray:
    """``time`` as a read-only ``(T,)`` float array of strictly increasing stamps [s], ``T >= 1``.

    Raises:
        InvalidInputError: not numbers, another shape, NaN or infinite stamps, or a stamp not after the one
            before (the message gives the frames; ``what`` names the series).
    """
    try:
        t = np.array(time, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what}: time must be an array of numbers [s]: {exc}") from exc
    if t.ndim != 1 or t.shape[0] < 1:
        raise InvalidInputError(f"{what}: time must have shape (T,) with T >= 1 frames, got shape {t.shape}")
    if not np.isfinite(t).all():
        raise InvalidInputError(f"{what}: time has NaN or infinite values at frames {first_frames(~np.isfinite(t))}")
    steps = np.diff(t)
    if (steps <= 0).any():
        i = int(np.argmax(steps <= 0))
        raise InvalidInputError(
            f"{what}: time must be strictly increasing; frame {i + 1} (t = {float(t[i + 1])!r} s) does not come "
            f"after frame {i} (t = {float(t[i])!r} s). Sort the frames or drop the duplicates."
        )
    t.setflags(write=False)
    return t


def first_frames(mask: np.ndarray, n: int = 5) -> str:
    """The first ``n`` frame indices where ``mask`` holds, as text for a message (and how many in all)."""
    idx = np.flatnonzero(mask)
    shown = ", ".join(str(i) for i in idx[:n])
    return shown + (f", ... ({idx.size} in all)" if idx.size > n else "")


def frame_rate(time: np.ndarray) -> float:
    """Frames per second [Hz] from the median step of ``time`` [s]; NaN for a single frame."""
    if time.shape[0] < 2:
        return math.nan
    return float(1.0 / np.median(np.diff(time)))
