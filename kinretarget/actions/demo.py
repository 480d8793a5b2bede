"""A demonstration of an action on an object: object positions (and the hand's) over time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinretarget.checks import as_numbers, positive
from kinretarget.errors import InvalidInputError
from kinretarget.timeseries import check_time, first_frames

__all__ = ["ObjectDemo", "check_positions"]


def check_positions(positions: object, what: str, n_frames: int | None = None) -> np.ndarray:
    """``positions`` as a read-only ``(T, 3)`` float array [m] of finite values.

    Raises:
        InvalidInputError: not numbers, another shape (or not ``n_frames`` rows), NaN or infinite values.
    """
    P = np.array(as_numbers(what, positions, "m"), dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise InvalidInputError(f"{what} must have shape (T, 3) [m], got shape {P.shape}")
    if n_frames is not None and P.shape[0] != n_frames:
        raise InvalidInputError(f"{what} has {P.shape[0]} frames, the times {n_frames}")
    bad = ~np.isfinite(P).all(axis=1)
    if bad.any():
        raise InvalidInputError(f"{what} has NaN or infinite values at frames {first_frames(bad)}")
    P.setflags(write=False)
    return P


@dataclass(frozen=True, init=False)
class ObjectDemo:
    """One demonstration: where the manipulated object (and the hand) was at each frame.

    Attributes:
        positions: ``(T, 3)`` the object's positions [m] (any fixed world frame).
        times: ``(T,)`` strictly increasing time stamps [s].
        hand: ``(T, 3)`` the dominant hand's positions [m] in the same frame, or ``None``.
    """

    positions: np.ndarray
    times: np.ndarray
    hand: np.ndarray | None

    def __init__(self, positions: object, times: object, hand: object | None = None) -> None:
        """Check and keep the arrays (read-only copies).

        Raises:
            InvalidInputError: a wrong shape, NaN or infinite values, times not strictly increasing,
                fewer than 2 frames, or hand positions of another length.
        """
        t = check_time(times, "ObjectDemo")
        if t.shape[0] < 2:
            raise InvalidInputError(f"ObjectDemo needs at least 2 frames, got {t.shape[0]}")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "positions", check_positions(positions, "ObjectDemo.positions", t.shape[0]))
        H = None if hand is None else check_positions(hand, "ObjectDemo.hand", t.shape[0])
        object.__setattr__(self, "hand", H)

    @classmethod
    def at_rate(cls, positions: object, rate: float, hand: object | None = None) -> ObjectDemo:
        """A demonstration sampled at ``rate`` [Hz] from time 0.

        Raises:
            InvalidInputError: a rate that is not a positive number, or what the constructor refuses.
        """
        r = positive("ObjectDemo.at_rate: rate", rate, "Hz")
        P = check_positions(positions, "ObjectDemo.positions")
        return cls(P, np.arange(P.shape[0]) / r, hand)

    @property
    def n_frames(self) -> int:
        """The number of frames ``T``."""
        return int(self.times.shape[0])

    def until(self, time: float) -> ObjectDemo:
        """The frames up to ``time`` [s] (at least the first two): what an online observer has seen."""
        n = max(2, int(np.searchsorted(self.times, time, side="right")))
        hand = None if self.hand is None else self.hand[:n]
        return ObjectDemo(self.positions[:n], self.times[:n], hand)
