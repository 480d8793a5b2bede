"""Segmentation by object motion (001 §II-A): the frames t1..t2 in which the object moves.

A demonstration is three parts for the hand (reach, manipulate, withdraw: A, B, C) and for the object
(still, moving, still: D, E, F). The object moves from the first frame ``t1`` whose speed is above the
threshold to the last ``t2`` before it stays below it; the segment E is translated so that the object
starts at the origin (``O_t - O_t1``), which is what makes pushes anywhere on the table comparable.

The speed is taken on positions smoothed by a Savitzky-Golay filter (a finite difference of raw marker
positions is mostly noise); the threshold is the larger of a share of the peak speed and an absolute
floor (:class:`~kinretarget.actions.params.SegmentParams`). Runs above it shorter than ``min_duration``
are spurious and dropped; runs separated by pauses shorter than ``min_rest`` are one motion. The motion
that displaces the object farthest is the segment: one demonstration shows one action (001 assumes one
object moved at a time), and a spurious motion left by noise (or a marker glitch) moves it by little.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinretarget.actions.demo import ObjectDemo
from kinretarget.actions.params import SegmentParams
from kinretarget.actions.smoothing import savgol
from kinretarget.errors import InvalidInputError

__all__ = ["Segment", "arc_lengths", "segment_motion", "smoothed_speed"]


def arc_lengths(path: np.ndarray) -> np.ndarray:
    """``(n,)`` the cumulative arc length [m] of a path ``(n, 3)`` [m] from its first point (0 there)."""
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


@dataclass(frozen=True)
class Segment:
    """The object's motion in one demonstration (segment E), starting at the origin.

    Attributes:
        start: the frame ``t1`` the object starts to move (index into the demonstration).
        stop: the last frame ``t2`` it moves (inclusive).
        times: ``(n,)`` the times [s] of frames ``start..stop``.
        positions: ``(n, 3)`` the object's measured positions minus :attr:`origin` [m].
        smoothed: ``(n, 3)`` the smoothed positions minus :attr:`origin` [m] (the first is 0).
        origin: ``(3,)`` the smoothed object position at ``t1`` [m], in the demonstration's frame.
        hand: ``(n, 3)`` the hand's positions minus :attr:`origin` [m] (segment B), or ``None``.
        threshold: the speed threshold used [m/s].
        still_moving: whether the object was still moving at the demonstration's last frame (an online
            observer's partial view).
    """

    start: int
    stop: int
    times: np.ndarray
    positions: np.ndarray
    smoothed: np.ndarray
    origin: np.ndarray
    hand: np.ndarray | None
    threshold: float
    still_moving: bool

    @property
    def n_frames(self) -> int:
        """The number of frames ``n`` of the segment."""
        return int(self.times.shape[0])

    @property
    def arc_lengths(self) -> np.ndarray:
        """``(n,)`` the cumulative arc length [m] of the smoothed path (0 at ``t1``)."""
        return arc_lengths(self.smoothed)

    @property
    def arc_length(self) -> float:
        """The arc length [m] the object travelled from ``t1`` to ``t2`` (smoothed path)."""
        return float(self.arc_lengths[-1])


def _window(times: np.ndarray, span: float) -> int:
    """The odd number of frames (at least 5, at most all) closest to ``span`` [s] at the median step."""
    n = times.shape[0]
    frames = round(span / float(np.median(np.diff(times))))
    frames = max(5, frames + 1 - frames % 2)
    return min(frames, n if n % 2 else n - 1)


def smoothed_speed(demo: ObjectDemo, params: SegmentParams) -> tuple[np.ndarray, np.ndarray]:
    """The smoothed object positions ``(T, 3)`` [m] and their speed ``(T,)`` [m/s].

    The filter is quadratic over :attr:`~SegmentParams.smoothing` seconds at the median frame step, and
    the velocity is its derivative (2.6 times less noisy than a finite difference of the smoothed
    positions, measured); the frames are taken as evenly spaced at that step.

    Raises:
        InvalidInputError: fewer than ``params.min_frames`` frames.
    """
    if demo.n_frames < params.min_frames:
        raise InvalidInputError(
            f"a demonstration needs at least {params.min_frames} frames (SegmentParams.min_frames), got {demo.n_frames}"
        )
    window = _window(demo.times, params.smoothing)
    smooth = savgol(demo.positions, window, 2)
    step = float(np.median(np.diff(demo.times)))
    velocity = savgol(demo.positions, window, 2, deriv=1, delta=step)
    speed = np.linalg.norm(velocity, axis=1)
    return smooth, speed


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The ``(first, last)`` frames (inclusive) of each run of ``True`` in ``mask``."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), (np.flatnonzero(edges == -1) - 1).tolist(), strict=True))


def _motions(times: np.ndarray, moving: np.ndarray, params: SegmentParams) -> list[tuple[int, int]]:
    """The motions: runs of ``moving`` frames lasting ``min_duration``, joined across short pauses."""
    runs = [(a, b) for a, b in _runs(moving) if times[b] - times[a] >= params.min_duration]
    joined: list[tuple[int, int]] = []
    for a, b in runs:
        if joined and times[a] - times[joined[-1][1]] < params.min_rest:
            joined[-1] = (joined[-1][0], b)
        else:
            joined.append((a, b))
    return joined


def segment_motion(demo: ObjectDemo, params: SegmentParams | None = None) -> Segment:
    """The segment E of ``demo``: the object's main motion, translated to start at the origin.

    Args:
        demo: the demonstration.
        params: the thresholds (default :class:`SegmentParams`).

    Raises:
        InvalidInputError: too few frames, an object that never moves (its peak speed is below
            ``min_speed``), or no motion lasting ``min_duration``.
    """
    params = params if params is not None else SegmentParams()
    if not isinstance(demo, ObjectDemo):
        raise InvalidInputError(f"segment_motion needs an ObjectDemo, got {type(demo).__name__}")
    smooth, speed = smoothed_speed(demo, params)
    peak = float(speed.max())
    if peak < params.min_speed:
        raise InvalidInputError(
            f"the object never moves: its peak speed {peak:.4f} m/s is below SegmentParams.min_speed "
            f"= {params.min_speed:g} m/s (are the positions in metres?)"
        )
    threshold = max(params.relative_speed * peak, params.min_speed)
    motions = _motions(demo.times, speed > threshold, params)
    if not motions:
        raise InvalidInputError(
            f"the object never moves for {params.min_duration:g} s (SegmentParams.min_duration) above "
            f"{threshold:.4f} m/s; its peak speed is {peak:.4f} m/s"
        )
    # the farthest-moving motion: noise that outlasts min_duration moves the object by millimetres
    a, b = max(motions, key=lambda ab: float(np.linalg.norm(smooth[ab[1]] - smooth[ab[0]])))
    origin = smooth[a].copy()
    hand = None if demo.hand is None else demo.hand[a : b + 1] - origin
    return Segment(
        start=a,
        stop=b,
        times=demo.times[a : b + 1].copy(),
        positions=demo.positions[a : b + 1] - origin,
        smoothed=smooth[a : b + 1] - origin,
        origin=origin,
        hand=hand,
        threshold=threshold,
        still_moving=b == demo.n_frames - 1,
    )
