"""Stance detection: when a demonstrator's foot stands on the ground (height and speed of the foot).

A foot is in stance in a frame where it is low (its ankle and toe within ``height`` of their lowest
heights in the clip, the ground estimate) and slow (the horizontal speed of the ankle-toe midpoint below
``speed``, smoothed over a few frames); stance and swing phases shorter than ``min_phase`` are absorbed by
their neighbours (a foot does not lift for one frame). The rule is the one of most retargeters' contact
labels (height plus velocity thresholds); its limits: a foot that slides on the ground fast (a
pivot, a skate) counts as swing, a foot resting on a raised object as swing, and a clip in which the
feet never touch the ground (a sitting, a jump throughout) has its lowest heights taken for the ground.

:func:`swing_lift` is the least height a robot's foot keeps above the floor in swing, reached
:data:`SWING_RISE` after the foot leaves its stance: a foot that the demonstrator slides along the ground
between two stances (a shuffle, a pivot the detector calls swing) steps instead of dragging its sole over
the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d

from kinretarget.demonstration import Demonstration
from kinretarget.errors import InvalidInputError

__all__ = ["DEFAULT_STANCE", "SWING_CLEARANCE", "StanceParams", "demonstrator_ground", "detect_stance", "phases"]
__all__ += ["SWING_RISE", "smoothstep", "stance_distance", "swing_lift"]


@dataclass(frozen=True)
class StanceParams:
    """The thresholds of :func:`detect_stance`.

    Attributes:
        height: a foot within this height of its lowest is low [m].
        speed: a foot slower than this moves too little to be swinging [m/s].
        min_phase: stance or swing phases shorter than this are absorbed by their neighbours [s].
        ground_percentile: the percentile of the feet's heights taken as the ground (robust to a few
            frames of noise below the floor) [%].
    """

    height: float = 0.05
    speed: float = 0.35
    min_phase: float = 0.1
    ground_percentile: float = 1.0

    def __post_init__(self) -> None:
        for name in ("height", "speed", "min_phase"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InvalidInputError(f"StanceParams.{name} must be a positive number, got {value!r}")
        if not 0.0 <= self.ground_percentile < 50.0:
            raise InvalidInputError(
                f"StanceParams.ground_percentile must be in [0, 50) [%], got {self.ground_percentile!r}"
            )


#: The default thresholds.
DEFAULT_STANCE = StanceParams()

#: The least height of a swinging foot above the floor, mid-swing, in the demonstrator's metres [m] (scaled
#: to the robot with its legs): a walker's minimum toe clearance is 1-2 cm.
SWING_CLEARANCE = 0.02
#: How long a foot takes to rise to the swing clearance after a stance, and to come down before one [s].
SWING_RISE = 0.05


def phases(mask: np.ndarray) -> list[tuple[int, int, bool]]:
    """The runs of equal values of a ``(T,)`` bool mask: ``(start, end, value)`` with ``end`` exclusive."""
    if mask.size == 0:
        return []
    edges = np.flatnonzero(np.diff(mask.astype(np.int8))) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [mask.size]])
    return [(int(a), int(b), bool(mask[a])) for a, b in zip(starts, ends, strict=True)]


def _absorb_short(mask: np.ndarray, min_frames: int) -> np.ndarray:
    """``mask`` with runs shorter than ``min_frames`` flipped, shortest first, until none is left (the
    first and last runs are kept: they may be cut by the clip)."""
    out = mask.copy()
    while True:
        runs = phases(out)
        inner = [(b - a, a, b) for a, b, _ in runs[1:-1] if b - a < min_frames]
        if not inner:
            return out
        _, a, b = min(inner)
        out[a:b] = ~out[a:b]


def demonstrator_ground(demo: Demonstration, params: StanceParams = DEFAULT_STANCE) -> dict[str, float]:
    """The demonstrator's ground heights: the low percentile of its ``ankle`` and ``toe`` heights over the
    clip and both feet [m], keyed ``"ankle"`` and ``"toe"`` (the heights above the floor of those points
    when the foot stands on it are not known: each point's own lowest is its ground height).
    """
    out = {}
    for part in ("ankle", "toe"):
        z = np.concatenate([demo[f"{side}_{part}"][:, 2] for side in ("left", "right")])
        out[part] = float(np.percentile(z, params.ground_percentile))
    return out


def detect_stance(demo: Demonstration, params: StanceParams = DEFAULT_STANCE) -> dict[str, np.ndarray]:
    """Per foot (``"left"``, ``"right"``), ``(T,)`` True where it is in stance.

    Raises:
        InvalidInputError: the demonstration has no leg keypoints (``*_ankle``, ``*_toe``).
    """
    missing = [f"{s}_{p}" for s in ("left", "right") for p in ("ankle", "toe") if f"{s}_{p}" not in demo.keypoints]
    if missing:
        raise InvalidInputError(
            f"demonstration {demo.source!r} has no {', '.join(missing)}: stance needs the feet; read it with a "
            "skeleton preset that names the legs (cmu, bandai, mixamo) or map them (left_hip, left_knee, "
            "left_ankle, left_toe, ...)"
        )
    ground = demonstrator_ground(demo, params)
    T = demo.n_frames
    dt = float(np.median(np.diff(demo.time))) if T > 1 else 1.0
    window = max(1, round(0.05 / dt))  # ~50 ms of smoothing of the speed
    out: dict[str, np.ndarray] = {}
    for side in ("left", "right"):
        ankle, toe = demo[f"{side}_ankle"], demo[f"{side}_toe"]
        low = np.minimum(ankle[:, 2] - ground["ankle"], toe[:, 2] - ground["toe"]) < params.height
        mid = 0.5 * (ankle[:, :2] + toe[:, :2])
        if T > 1:
            v = np.linalg.norm(np.gradient(mid, demo.time, axis=0), axis=1)
            v = uniform_filter1d(v, window, mode="nearest")
        else:
            v = np.zeros(T)
        stance = low & (v < params.speed)
        out[side] = _absorb_short(stance, max(1, round(params.min_phase / dt)))
    return out


def smoothstep(x: np.ndarray) -> np.ndarray:
    """``3 x² - 2 x³`` of ``x`` in [0, 1]: from 0 to 1 with no slope at either end (a foot easing between
    stance and swing)."""
    out: np.ndarray = x * x * (3.0 - 2.0 * x)
    return out


def swing_lift(stance: np.ndarray, height: float, rise: int) -> np.ndarray:
    """The least height ``(T,)`` [m] a foot keeps above the floor, frame by frame: 0 in stance; in each swing
    phase ``height``, reached from each end of the phase by a smoothstep over ``rise`` frames (over half the
    phase if it is shorter), so that the sole leaves the floor as it eases off its lock (no jump, no slope at
    the ends). A foot with no stance in the clip gets none (its ground is only a guess, :func:`detect_stance`).

    Args:
        stance: ``(T,)`` the foot's stance flags.
        height: the bump's height [m], at least 0.
        rise: the frames the foot takes to rise to ``height``, at least 1.

    Raises:
        InvalidInputError: ``height`` is negative or not finite, or ``rise`` is under 1.
    """
    if not (math.isfinite(height) and height >= 0.0):
        raise InvalidInputError(f"the swing clearance must be a height >= 0 [m], got {height!r}")
    if rise < 1:
        raise InvalidInputError(f"the swing's rise must be at least 1 frame, got {rise!r}")
    stance = np.asarray(stance, dtype=bool)
    out = np.zeros(stance.size)
    if not stance.any():
        return out
    for a, b, on in phases(stance):
        if not on:
            i = np.arange(1, b - a + 1)
            ramp = min(float(rise), (b - a + 1) / 2.0)
            x = np.minimum(1.0, np.minimum(i, b - a + 1 - i) / ramp)
            out[a:b] = height * smoothstep(x)
    return out


def stance_distance(stance: np.ndarray) -> np.ndarray:
    """Per frame, how many frames away the nearest stance frame is (0 in stance; large if none)."""
    T = stance.size
    idx = np.arange(T)
    if not stance.any():
        return np.full(T, T, dtype=float)
    on = np.flatnonzero(stance)
    k = np.clip(np.searchsorted(on, idx), 1, on.size) - 1
    before = np.abs(idx - on[k])
    after = np.abs(on[np.minimum(k + 1, on.size - 1)] - idx)
    out: np.ndarray = np.minimum(before, after).astype(float)
    return out
