"""Cutting joint trajectories into strokes (004 §3.3.2).

Every segmenter looks at the chain's joint velocities, computed by central differences and low-pass
filtered by a zero-phase Butterworth filter (``scipy.signal.butter`` + ``filtfilt``; default cutoff
4 Hz, order 2, so an effective order 4 with no delay: human arm gestures carry little above 4 Hz, and the
PoseSelector's frame-to-frame elbow corrections sit above it). Three criteria share one interface
(:class:`Segmenter`: ``segments(time, positions) -> (K, 2)`` first and last frame of each stroke):

- :class:`ZeroVelocity` (eq. 3.2, the thesis's choice): rest where Z(t) = Σᵢ|θ̇ᵢ(t)| < ε; a stroke is a
  maximal run of moving frames plus the rest frame on each side, so it starts and ends at rest;
- :class:`SumOfSquares` (Fod et al. 2000): the same with E(t) = Σᵢ θ̇ᵢ(t)² < ε;
- :class:`ZeroAcceleration` (after Bindiganavale & Badler 1998): cuts where the filtered speed
  s(t) = Σᵢ|θ̇ᵢ(t)| stops falling (its derivative, the acceleration, crosses zero upwards: a local minimum
  of s); a piece between two cuts is a stroke when its peak speed reaches ε.

:func:`segment` then drops strokes shorter than ``min_duration`` or longer than ``max_duration`` [s] and
marks a stroke *continuous* with the previous one of the same trajectory when the previous one's last
configuration and its first match within ``continuity_tol`` [rad] on every joint (004 eq. 3.5).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from scipy.signal import butter, filtfilt

from kinretarget.checks import positive
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.trajectory import JointTrajectory

__all__ = [
    "DEFAULT_CUTOFF",
    "SEGMENTERS",
    "Segmenter",
    "Strokes",
    "SumOfSquares",
    "ZeroAcceleration",
    "ZeroVelocity",
    "chain_positions",
    "filtered_velocities",
    "segment",
    "segmenter_from_dict",
]

DEFAULT_CUTOFF = 4.0  # [Hz] low-pass cutoff of the joint velocities
_STEP_JITTER = 0.01  # relative spread of the time steps accepted as uniform sampling


def _check_filter(cutoff: float, order: int) -> None:
    positive("cutoff", cutoff, "Hz")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 1 <= order <= 8:
        raise InvalidInputError(f"the Butterworth order must be an integer in 1..8, got {order!r}")


def chain_positions(trajectory: JointTrajectory, chain: Sequence[str]) -> np.ndarray:
    """Positions ``(T, J)`` [rad] of the chain's joints, in chain order.

    Raises:
        InvalidInputError: ``trajectory`` is not a :class:`JointTrajectory`.
        UnknownNameError: a chain joint the trajectory does not have (the message lists its joints).
    """
    if not isinstance(trajectory, JointTrajectory):
        raise InvalidInputError(f"expected a JointTrajectory, got {type(trajectory).__name__}")
    index = {name: k for k, name in enumerate(trajectory.joint_names)}
    cols = []
    for name in chain:
        if name not in index:
            raise UnknownNameError("joint", name, trajectory.joint_names, hint=f"trajectory of {trajectory.robot!r}")
        cols.append(index[name])
    return np.ascontiguousarray(trajectory.positions[:, cols])


def filtered_velocities(
    time: np.ndarray, positions: np.ndarray, cutoff: float = DEFAULT_CUTOFF, order: int = 2
) -> np.ndarray:
    """Joint velocities ``(T, J)`` [rad/s], central differences then a zero-phase Butterworth low-pass.

    Args:
        time: ``(T,)`` time stamps [s], uniformly sampled (steps within 1 % of their median).
        positions: ``(T, J)`` joint positions [rad].
        cutoff: low-pass cutoff [Hz], below the Nyquist frequency.
        order: Butterworth order (``filtfilt`` runs it forwards and backwards: twice the order, no delay).

    Raises:
        InvalidInputError: shapes that do not match, non-uniform sampling, or a cutoff at or above Nyquist.
    """
    _check_filter(cutoff, order)
    t = np.asarray(time, dtype=float)
    q = np.asarray(positions, dtype=float)
    if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.shape[0]:
        raise InvalidInputError(f"time (T,) and positions (T, J) must match, got {t.shape} and {q.shape}")
    if t.shape[0] < 3:
        return np.zeros_like(q)
    steps = np.diff(t)
    dt = float(np.median(steps))
    if not dt > 0 or float(np.max(np.abs(steps - dt))) > _STEP_JITTER * dt:
        raise InvalidInputError(
            f"segmentation needs uniformly sampled frames: time steps range from {steps.min():.6g} to "
            f"{steps.max():.6g} s (median {dt:.6g} s); resample the trajectory first"
        )
    rate = 1.0 / dt
    if cutoff >= 0.5 * rate:
        raise InvalidInputError(
            f"the velocity filter cutoff {cutoff:g} Hz must be below the Nyquist frequency {0.5 * rate:g} Hz "
            f"of {rate:g} frames per second"
        )
    v = np.gradient(q, t, axis=0)
    b, a = butter(order, cutoff, fs=rate)
    # short trajectories: filtfilt's default padding (3 * (order + 1) frames) would not fit
    padlen = min(3 * max(len(a), len(b)), t.shape[0] - 1)
    out: np.ndarray = filtfilt(b, a, v, axis=0, padlen=padlen)
    return out


def _runs(mask: np.ndarray) -> np.ndarray:
    """First and last index ``(K, 2)`` of each maximal run of True in a boolean ``(T,)`` array."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    starts = np.flatnonzero(d == 1)
    stops = np.flatnonzero(d == -1) - 1
    return np.stack([starts, stops], axis=1)


@runtime_checkable
class Segmenter(Protocol):
    """Anything that cuts ``(time (T,), positions (T, J))`` into strokes ``(K, 2)`` (first, last frame)."""

    name: ClassVar[str]

    def segments(self, time: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """First and last frame ``(K, 2)`` of every stroke, in time order (before duration limits)."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """The parameters, with ``"method": name``, for files."""
        ...


@dataclass(frozen=True)
class _Threshold:
    """A rest threshold on a signal of the filtered velocities: strokes are the runs above it."""

    epsilon: float = 1.0
    cutoff: float = DEFAULT_CUTOFF
    order: int = 2
    name: ClassVar[str] = ""
    unit: ClassVar[str] = ""

    def __post_init__(self) -> None:
        positive(f"{self.name} epsilon", self.epsilon, self.unit)
        _check_filter(self.cutoff, self.order)

    def signal(self, time: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """The rest signal ``(T,)`` compared with ``epsilon``."""
        raise NotImplementedError

    def segments(self, time: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """Maximal runs of frames at or above ``epsilon``, each widened by one rest frame on either side."""
        moving = self.signal(time, positions) >= self.epsilon
        runs = _runs(moving)
        if runs.size:
            runs[:, 0] = np.maximum(runs[:, 0] - 1, 0)
            runs[:, 1] = np.minimum(runs[:, 1] + 1, moving.shape[0] - 1)
        return runs

    def to_dict(self) -> dict[str, Any]:
        """The parameters, with ``"method": name``."""
        return {"method": self.name, **asdict(self)}


@dataclass(frozen=True)
class ZeroVelocity(_Threshold):
    """Zero-velocity crossing (004 eq. 3.2): rest where Z(t) = Σᵢ|θ̇ᵢ(t)| < ``epsilon`` [rad/s].

    Attributes:
        epsilon: rest threshold on the summed joint speeds [rad/s].
        cutoff: velocity low-pass cutoff [Hz].
        order: Butterworth order.
    """

    name: ClassVar[str] = "zero-velocity"
    unit: ClassVar[str] = "rad/s"

    def signal(self, time: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """Z(t) ``(T,)`` [rad/s]."""
        out: np.ndarray = np.abs(filtered_velocities(time, positions, self.cutoff, self.order)).sum(axis=1)
        return out


@dataclass(frozen=True)
class SumOfSquares(_Threshold):
    """Sum-of-squares velocity (Fod et al. 2000): rest where E(t) = Σᵢ θ̇ᵢ(t)² < ``epsilon`` [rad²/s²].

    Attributes:
        epsilon: rest threshold on the summed squared joint speeds [rad²/s²].
        cutoff: velocity low-pass cutoff [Hz].
        order: Butterworth order.
    """

    name: ClassVar[str] = "sum-of-squares"
    unit: ClassVar[str] = "rad²/s²"

    def signal(self, time: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """E(t) ``(T,)`` [rad²/s²]."""
        out: np.ndarray = np.square(filtered_velocities(time, positions, self.cutoff, self.order)).sum(axis=1)
        return out


@dataclass(frozen=True)
class ZeroAcceleration:
    """Zero-acceleration crossing: cuts at the local minima of the filtered speed s(t) = Σᵢ|θ̇ᵢ(t)|.

    A cut is a frame where the speed stops decreasing (``s[t-1] > s[t] <= s[t+1]``: its rate of change,
    the acceleration, crosses zero upwards); the first and last frames bound the trajectory. The piece
    between two consecutive cuts is a stroke when its peak speed reaches ``epsilon``: the pieces of a
    pause, where only noise moves, are not strokes. Consecutive strokes share their cut frame.

    Attributes:
        epsilon: the peak speed a stroke must reach [rad/s].
        cutoff: velocity low-pass cutoff [Hz].
        order: Butterworth order.
    """

    epsilon: float = 1.0
    cutoff: float = DEFAULT_CUTOFF
    order: int = 2
    name: ClassVar[str] = "zero-acceleration"

    def __post_init__(self) -> None:
        positive(f"{self.name} epsilon", self.epsilon, "rad/s")
        _check_filter(self.cutoff, self.order)

    def signal(self, time: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """s(t) ``(T,)`` [rad/s]."""
        out: np.ndarray = np.abs(filtered_velocities(time, positions, self.cutoff, self.order)).sum(axis=1)
        return out

    def segments(self, time: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """Pieces between consecutive speed minima whose peak speed reaches ``epsilon``."""
        s = self.signal(time, positions)
        T = s.shape[0]
        if T < 2:
            return np.zeros((0, 2), dtype=np.intp)
        minima = np.flatnonzero((s[1:-1] < s[:-2]) & (s[1:-1] <= s[2:])) + 1
        cuts = np.unique(np.concatenate([[0], minima, [T - 1]]))
        pieces = np.stack([cuts[:-1], cuts[1:]], axis=1)
        # each piece's maximum over [cut_i, cut_i+1): the end frame left out is a minimum anyway
        peak = np.maximum.reduceat(s, pieces[:, 0])
        keep = peak >= self.epsilon
        return pieces[keep]

    def to_dict(self) -> dict[str, Any]:
        """The parameters, with ``"method": name``."""
        return {"method": self.name, **asdict(self)}


SEGMENTERS: Mapping[str, type[ZeroVelocity] | type[SumOfSquares] | type[ZeroAcceleration]] = {
    cls.name: cls for cls in (ZeroVelocity, SumOfSquares, ZeroAcceleration)
}


def segmenter_from_dict(d: Mapping[str, Any]) -> Segmenter:
    """The segmenter that ``to_dict`` described.

    Raises:
        UnknownNameError: an unknown ``method``.
        InvalidInputError: wrong parameters.
    """
    params = dict(d)
    method = params.pop("method", None)
    if method not in SEGMENTERS:
        raise UnknownNameError("segmentation method", str(method), SEGMENTERS)
    try:
        return SEGMENTERS[method](**params)
    except TypeError as exc:
        raise InvalidInputError(f"bad parameters for segmentation method {method!r}: {exc}") from exc


@dataclass(frozen=True, eq=False)
class Strokes:
    """The strokes of a list of trajectories (arrays of length ``N``, in trajectory then time order).

    Attributes:
        source: index of the trajectory each stroke comes from.
        start: its first frame; ``stop``: its last frame (inclusive).
        duration: ``time[stop] - time[start]`` [s].
        continues: True when the stroke continues the previous one (same trajectory, the previous one's
            last configuration within ``continuity_tol`` of this one's first, on every joint).
        n_short: strokes dropped as shorter than ``min_duration``; ``n_long``: longer than ``max_duration``.
        continuity_tol: the tolerance used [rad].
    """

    source: np.ndarray
    start: np.ndarray
    stop: np.ndarray
    duration: np.ndarray
    continues: np.ndarray
    n_short: int = 0
    n_long: int = 0
    continuity_tol: float = 0.05

    def __post_init__(self) -> None:
        n = np.shape(self.source)[0] if np.ndim(self.source) == 1 else -1
        arrays = {
            "source": np.asarray(self.source, dtype=np.int64),
            "start": np.asarray(self.start, dtype=np.int64),
            "stop": np.asarray(self.stop, dtype=np.int64),
            "duration": np.asarray(self.duration, dtype=float),
            "continues": np.asarray(self.continues, dtype=bool),
        }
        for key, a in arrays.items():
            if a.shape != (n,):
                raise InvalidInputError(f"strokes: {key} must have shape (N,) like source, got {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, key, a)
        if n and ((arrays["stop"] <= arrays["start"]).any() or (arrays["start"] < 0).any()):
            raise InvalidInputError("strokes: every stroke needs 0 <= start < stop (first and last frame)")

    def __len__(self) -> int:
        return int(self.source.shape[0])

    def pairs(self) -> np.ndarray:
        """Consecutive continuous strokes ``(P, 2)``: rows ``(i - 1, i)`` where stroke ``i`` continues."""
        i = np.flatnonzero(self.continues)
        return np.stack([i - 1, i], axis=1)

    def sequences(self) -> list[np.ndarray]:
        """The continuous sequences S_j (004 eq. 3.5): stroke indices, one array per sequence."""
        if not len(self):
            return []
        starts = np.flatnonzero(~self.continues)
        return np.split(np.arange(len(self)), starts[1:])

    def select(self, keep: np.ndarray) -> Strokes:
        """The strokes where ``keep (N,)`` is True; a kept stroke continues only a kept predecessor."""
        keep = np.asarray(keep, dtype=bool)
        if keep.shape != (len(self),):
            raise InvalidInputError(f"keep must have shape ({len(self)},), got {keep.shape}")
        prev_kept = np.concatenate([[False], keep[:-1]])
        continues = self.continues & prev_kept
        return Strokes(
            self.source[keep],
            self.start[keep],
            self.stop[keep],
            self.duration[keep],
            continues[keep],
            self.n_short,
            self.n_long,
            self.continuity_tol,
        )


def segment(
    trajectories: Sequence[JointTrajectory],
    chain: Sequence[str],
    segmenter: Segmenter | None = None,
    *,
    min_duration: float = 0.2,
    max_duration: float = 4.0,
    continuity_tol: float = 0.05,
) -> Strokes:
    """Cut trajectories into strokes of the chain's joints.

    Args:
        trajectories: joint trajectories (any robot) that have every joint of ``chain``.
        chain: joint names; the segmentation signal sums over them.
        segmenter: the criterion (default :class:`ZeroVelocity` with ε = 1 rad/s).
        min_duration: shorter strokes are dropped (spurious twitches) [s].
        max_duration: longer strokes are dropped (protracted motions) [s].
        continuity_tol: largest joint difference [rad] between one stroke's last configuration and the
            next one's first for the two to form a continuous sequence.

    Raises:
        InvalidInputError: no trajectories, bad durations or tolerance, a non-uniformly sampled trajectory.
        UnknownNameError: a chain joint a trajectory lacks.
    """
    seg = ZeroVelocity() if segmenter is None else segmenter
    if not isinstance(seg, Segmenter):
        raise InvalidInputError(f"segmenter must have segments(time, positions) and to_dict(), got {seg!r}")
    lo = positive("min_duration", min_duration, "s")
    hi = positive("max_duration", max_duration, "s")
    if lo >= hi:
        raise InvalidInputError(f"min_duration ({lo:g} s) must be below max_duration ({hi:g} s)")
    tol = float(continuity_tol)
    if not (math.isfinite(tol) and tol >= 0.0):
        raise InvalidInputError(f"continuity_tol must be a non-negative angle [rad], got {continuity_tol!r}")
    if isinstance(trajectories, JointTrajectory) or not isinstance(trajectories, Sequence) or not trajectories:
        raise InvalidInputError("trajectories must be a non-empty sequence of JointTrajectory")
    parts: list[np.ndarray] = []
    n_short = n_long = 0
    for k, traj in enumerate(trajectories):
        q = chain_positions(traj, chain)
        cuts = np.asarray(seg.segments(traj.time, q), dtype=np.int64).reshape(-1, 2)
        duration = traj.time[cuts[:, 1]] - traj.time[cuts[:, 0]]
        short, long = duration < lo, duration > hi
        n_short += int(short.sum())
        n_long += int(long.sum())
        cuts = cuts[~(short | long)]
        if not cuts.size:
            continue
        end_q, start_q = q[cuts[:-1, 1]], q[cuts[1:, 0]]
        matches = np.max(np.abs(end_q - start_q), axis=1, initial=0.0) <= tol
        continues = np.concatenate([[False], matches])
        parts.append(
            np.column_stack([np.full(len(cuts), k), cuts, traj.time[cuts[:, 1]] - traj.time[cuts[:, 0]], continues])
        )
    table = np.concatenate(parts) if parts else np.zeros((0, 5))
    return Strokes(
        source=table[:, 0].astype(np.int64),
        start=table[:, 1].astype(np.int64),
        stop=table[:, 2].astype(np.int64),
        duration=table[:, 3],
        continues=table[:, 4].astype(bool),
        n_short=n_short,
        n_long=n_long,
        continuity_tol=tol,
    )
