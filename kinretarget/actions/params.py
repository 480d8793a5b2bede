"""The thresholds of the parametric-action learner (seed 001 §II), one frozen dataclass per step.

Each class checks its values when it is made: a bad value raises
:class:`~kinretarget.errors.InvalidInputError` naming the field, its unit and the valid range.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from kinretarget.errors import InvalidInputError

__all__ = ["ActionParams", "CoverParams", "MergeParams", "SegmentParams"]


def _number(
    what: str, value: object, unit: str, *, low: float = 0.0, high: float = math.inf, open_low: bool = True
) -> float:
    """``value`` as a float in ``(low, high]`` (``[low, high]`` unless ``open_low``), else an error naming
    ``what``, ``unit`` and the range."""
    ok = not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
    v = float(value) if ok else math.nan  # type: ignore[arg-type]
    if math.isnan(v) or not (v > low if open_low else v >= low) or v > high:
        bracket = "(" if open_low else "["
        raise InvalidInputError(f"{what} must be a number in {bracket}{low:g}, {high:g}] [{unit}], got {value!r}")
    return v


@dataclass(frozen=True)
class SegmentParams:
    """When the object moves (001 §II-A: ``|V_t1| > thresh`` and ``|V_t2| < thresh``).

    Attributes:
        relative_speed: the speed threshold as a share of the demonstration's peak object speed, in
            ``(0, 1)``; the threshold is the larger of this share and :attr:`min_speed`. 0.05: a
            minimum-jerk push crosses it 6 % of its duration after it starts, by when it has moved 0.2 %
            of its distance (the part of the motion left out). Larger: later starts, earlier stops.
        min_speed: the lowest threshold [m/s], and the peak speed below which the object "never moves":
            it must stay above the speed noise of a still object after smoothing (2 mm of position noise
            at 100 Hz gives 7 mm/s with the default window; the default is 4 times that).
        min_duration: runs of frames above the threshold shorter than this [s] are spurious (a bump, a
            marker glitch) and discarded.
        min_rest: the object has stopped when it stays below the threshold this long [s]; a shorter
            pause inside a push does not end it.
        smoothing: the window [s] of the Savitzky-Golay filter (quadratic) that smooths the positions
            before the speed and the arc length are taken: a finite difference of raw positions turns 2 mm
            of noise at 100 Hz into 0.14 m/s of speed noise and doubles the arc length of a push.
        min_frames: a demonstration must have at least this many frames.
    """

    relative_speed: float = 0.05
    min_speed: float = 0.03
    min_duration: float = 0.1
    min_rest: float = 0.1
    smoothing: float = 0.25
    min_frames: int = 10

    def __post_init__(self) -> None:
        _number("SegmentParams.relative_speed", self.relative_speed, "1", high=0.99)
        _number("SegmentParams.min_speed", self.min_speed, "m/s", high=10.0)
        _number("SegmentParams.min_duration", self.min_duration, "s", high=60.0, open_low=False)
        _number("SegmentParams.min_rest", self.min_rest, "s", high=60.0, open_low=False)
        _number("SegmentParams.smoothing", self.smoothing, "s", high=10.0)
        m = self.min_frames
        if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or not 5 <= int(m) <= 10**6:
            raise InvalidInputError(f"SegmentParams.min_frames must be an integer in [5, 1000000], got {m!r}")


@dataclass(frozen=True)
class CoverParams:
    """How Algorithm 1 covers an object path with Gaussians.

    Attributes:
        arc_step: θ [m], the arc length of one Gaussian: a path of arc length ``L`` gets ``⌈L / θ⌉`` of
            them (001's ``⌈arcLen/θ⌉`` is a count, so θ is a length; docs/actions.md). Their boundaries
            are at multiples of θ from the start, so pushes in one direction share their first Gaussians
            whatever their distance. Smaller: more states, a finer parameter, more sensitivity to noise
            across the path; it must stay well above the position noise.
        covariance_floor: a standard deviation [m] whose square is added to every Gaussian's diagonal: the
            points of a straight, noise-free push lie on a line and their covariance is singular. It also
            sets how far apart (perpendicular to a path) two states must be to stay two states.
    """

    arc_step: float = 0.02
    covariance_floor: float = 0.002

    def __post_init__(self) -> None:
        _number("CoverParams.arc_step", self.arc_step, "m", high=10.0)
        _number("CoverParams.covariance_floor", self.covariance_floor, "m", high=1.0)


@dataclass(frozen=True)
class MergeParams:
    """When a new sequence's state merges with one of the model λM (001 §II-A, eq. 1).

    Attributes:
        kl_threshold: a new state whose Kullback-Leibler divergence [nats] to its nearest model state is
            below this merges with it; otherwise it is added. 0.7 nats: what a Gaussian of half a step
            gives against the full step it starts (a short push's last piece), with margin; two pushes
            at right angles are tens of nats apart. Larger: fewer states, directions that merge sooner.
    """

    kl_threshold: float = 2.0

    def __post_init__(self) -> None:
        _number("MergeParams.kl_threshold", self.kl_threshold, "nats", high=1e6)


@dataclass(frozen=True)
class ActionParams:
    """The three steps' parameters (:class:`SegmentParams`, :class:`CoverParams`, :class:`MergeParams`)."""

    segment: SegmentParams = SegmentParams()
    cover: CoverParams = CoverParams()
    merge: MergeParams = MergeParams()

    def __post_init__(self) -> None:
        for name, kind in (("segment", SegmentParams), ("cover", CoverParams), ("merge", MergeParams)):
            if not isinstance(getattr(self, name), kind):
                raise InvalidInputError(f"ActionParams.{name} must be a {kind.__name__}, got {getattr(self, name)!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain values for JSON."""
        return asdict(self)
