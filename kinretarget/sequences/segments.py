r"""Locally linear models of joint velocities, and the segments they cut a movement into (000 §3.1).

A segment of ``n`` frames starting at frame ``s`` models the velocity of the primitive's ``k`` joints as
linear in time, :math:`\dot q(\tau) = a + b\,\tau` (:math:`\tau` [s] since the segment's first frame):
000's "hyperplane" over the velocities, ``a`` [rad/s] and the slope ``b`` [rad/s²] per joint. The model
is fitted through its integral, the configuration
:math:`q(\tau) = q_s + c + a\,\tau + b\,\tau^2 / 2`, by least squares over the segment's frames, so that
the noise of differentiated angles (amplified by the frame rate) does not enter the fit. The *fit
error* is the root-mean-square over the segment's frames of the Euclidean distance [rad] between the
observed configuration and the model's: the velocity residual accumulated over the segment, 000's
"cumulative distance". A segment grows frame by frame while its fit error stays within the error bound;
the first frame that would exceed it closes the segment at the frame before (the last valid one, whose
model configuration is the segment's final configuration), and a new segment starts there.

The fit needs only running sums of the frames' moments, so an online segmenter costs the same at every
frame. :class:`OnlineSegmenter` (frame by frame) and :func:`segment_movement` (a whole movement, by
cumulative sums) add the same numbers in the same order, so they cut a movement at the same frames and
give bit-identical segments.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinretarget.sequences.params import PrimitiveParams

__all__ = ["GramTable", "OnlineSegmenter", "Segment", "reconstruct", "segment_movement"]

_FIRST_WINDOW = 128  # frames of cumulative sums computed at once (most segments fit); doubled while one goes on


@dataclass(frozen=True)
class Segment:
    """One locally linear model of a primitive's joint velocities.

    Attributes:
        start: the segment's first frame.
        stop: its last frame (inclusive; the next segment starts there).
        frame_time: the time between frames [s].
        q_initial: ``(k,)`` the model's configuration at ``start`` [rad] (000's initial configuration).
        q_final: ``(k,)`` the model's configuration at ``stop`` [rad] (000's final configuration).
        velocity: ``(k,)`` the model's velocity at ``start`` [rad/s].
        slope: ``(k,)`` the model's velocity slope [rad/s²] (000's slope coefficients).
        fit_error: root-mean-square distance [rad] of the observed configurations from the model's
            (from running sums: below about 1e-7 rad it is rounding).
        moving: the configuration changes by at least ``min_travel``: the joints are involved.
        parameters: ``(3k,)`` the vector handed to the specializers: ``q_initial``, ``q_final`` and
            ``slope_weight * slope`` [rad].
    """

    start: int
    stop: int
    frame_time: float
    q_initial: np.ndarray
    q_final: np.ndarray
    velocity: np.ndarray
    slope: np.ndarray
    fit_error: float
    moving: bool
    parameters: np.ndarray

    @property
    def n_frames(self) -> int:
        """Frames the segment covers (both ends included)."""
        return self.stop - self.start + 1

    @property
    def duration(self) -> float:
        """Time from the first to the last frame [s]."""
        return (self.stop - self.start) * self.frame_time

    def path(self) -> np.ndarray:
        """``(n_frames, k)`` the configurations [rad] the model integrates to, frame by frame."""
        tau = np.arange(self.n_frames)[:, None] * self.frame_time
        out: np.ndarray = self.q_initial + self.velocity * tau + 0.5 * self.slope * tau * tau
        return out


# -- the fit from running sums --------------------------------------------------------------------------
# A segment's sums are 4k numbers: per joint, the sums of dq, tau dq, tau^2 dq and dq^2 over its frames,
# where dq = q - (the segment's first frame) [rad] and tau the time since that frame [s]. The normal
# equations' matrix depends on the number of frames n only: its inverses are a table (GramTable). Only +,
# *, / and sqrt are used, in one order, so that a batch of sums (segment_movement) and one sum
# (OnlineSegmenter) give the same bits.


class GramTable:
    """The inverses of the quadratic fit's normal equations by segment length, for one frame time.

    Row ``n - 1`` holds the six distinct entries of the inverse for a segment of ``n`` frames (zeros below
    3 frames, where the fit is exact and the system singular). Grown on demand; rows never change.

    Args:
        frame_time: the time between frames [s].
    """

    def __init__(self, frame_time: float) -> None:
        self.frame_time = frame_time
        self._rows = np.zeros((0, 6))

    def rows(self, n: int) -> np.ndarray:
        """``(n, 6)`` the inverses for segments of 1 .. ``n`` frames."""
        if self._rows.shape[0] < n:
            size = max(n, 2 * self._rows.shape[0], 64)
            t = (np.arange(size) * self.frame_time)[:, None]
            t2 = t * t
            s = np.cumsum(np.concatenate([np.ones_like(t), t, t2, t2 * t, t2 * t2], axis=1), axis=0)
            g00, g01, g11, g12, g22 = s[:, 0], s[:, 1], s[:, 2], 0.5 * s[:, 3], 0.25 * s[:, 4]
            g02 = 0.5 * g11
            cof = np.stack(
                [
                    g11 * g22 - g12 * g12,
                    g02 * g12 - g01 * g22,
                    g01 * g12 - g02 * g11,
                    g00 * g22 - g02 * g02,
                    g01 * g02 - g00 * g12,
                    g00 * g11 - g01 * g01,
                ],
                axis=1,
            )
            det = g00 * cof[:, 0] + g01 * cof[:, 1] + g02 * cof[:, 2]
            solvable = (np.arange(size) >= 2)[:, None]  # 3 frames or more
            self._rows = np.where(solvable, cof / np.where(solvable, det[:, None], 1.0), 0.0)
        return self._rows[:n]


def _joint_rows(tau: np.ndarray | float, dq: np.ndarray) -> np.ndarray:
    """The sums' terms ``(..., 4k)`` of frames at ``tau`` [s] (a number, or ``(m, 1)``) with offsets ``dq (..., k)``."""
    t2 = tau * tau
    return np.concatenate([dq, tau * dq, t2 * dq, dq * dq], axis=-1)


def _fit(inverse: np.ndarray, sums: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Coefficients ``c, a, b`` ``(..., k)`` and the residual sum of squares ``(...)`` [rad²] of segments.

    ``inverse (..., 6)``: the segments' :class:`GramTable` rows; ``sums (..., 4k)``: their sums.
    """
    i00, i01, i02 = inverse[..., 0:1], inverse[..., 1:2], inverse[..., 2:3]
    i11, i12, i22 = inverse[..., 3:4], inverse[..., 4:5], inverse[..., 5:6]
    r0, r1, r2 = sums[..., 0:k], sums[..., k : 2 * k], 0.5 * sums[..., 2 * k : 3 * k]
    c = i00 * r0 + i01 * r1 + i02 * r2
    a = i01 * r0 + i11 * r1 + i12 * r2
    b = i02 * r0 + i12 * r1 + i22 * r2
    left = sums[..., 3 * k : 4 * k] - (c * r0 + a * r1 + b * r2)
    rss = left[..., 0]
    for j in range(1, k):  # an explicit order: a reduction's order may depend on the array's shape
        rss = rss + left[..., j]
    return c, a, b, rss


def _over(
    inverse: np.ndarray, sums: np.ndarray, n: np.ndarray | float, tau: np.ndarray | float, dq: np.ndarray,
    params: PrimitiveParams,
) -> np.ndarray:  # fmt: skip
    """Whether segments of ``n`` frames, whose last frame is at ``tau`` [s] with offset ``dq (..., k)``, break
    a bound: the fit error above ``error_bound``, or the last frame farther than ``end_bound`` [rad] from the
    model (the joints have left it: a movement that starts after a long hold)."""
    k = dq.shape[-1]
    c, a, b, rss = _fit(inverse, sums, k)
    error = np.sqrt(np.maximum(rss, 0.0) / n)
    off = dq - (c + a * tau + 0.5 * b * (tau * tau))
    end = off[..., 0] * off[..., 0]
    for j in range(1, k):  # an explicit order, as in _fit
        end = end + off[..., j] * off[..., j]
    out: np.ndarray = (error > params.error_bound) | (np.sqrt(end) > params.end_bound)
    return out


def _make_segment(
    start: int, n: int, q_start: np.ndarray, sums: np.ndarray, table: GramTable, params: PrimitiveParams
) -> Segment:
    """The segment of ``n`` frames from frame ``start`` (observed at ``q_start (k,)``) with sums ``(4k,)``."""
    k, dt = q_start.shape[0], table.frame_time
    if n >= 3:
        c, a, b, rss = _fit(table.rows(n)[n - 1], sums, k)
        error = float(np.sqrt(max(float(rss), 0.0) / n))
    else:  # one frame: a point; two: the line through both, exact
        c, b = np.zeros(k), np.zeros(k)
        a = sums[k : 2 * k] / (dt * dt) if n == 2 else np.zeros(k)
        error = 0.0
    tau_end = (n - 1) * dt
    q_initial = q_start + c
    q_final = q_initial + a * tau_end + 0.5 * b * (tau_end * tau_end)
    moving = bool(np.linalg.norm(q_final - q_initial) >= params.min_travel)
    phi = np.concatenate([q_initial, q_final, params.slope_weight * b])
    arrays = [q_initial, q_final, np.array(a), np.array(b), phi]
    for x in arrays:
        x.setflags(write=False)
    return Segment(start, start + n - 1, dt, arrays[0], arrays[1], arrays[2], arrays[3], error, moving, arrays[4])


class OnlineSegmenter:
    """A base primitive's segmentation, frame by frame (the module docstring gives the rule).

    Args:
        n_joints: the primitive's joints ``k``.
        table: the normal equations of the frame time (shared by the primitives of one hierarchy).
        params: the error bound and the other :class:`PrimitiveParams`.
    """

    def __init__(self, n_joints: int, table: GramTable, params: PrimitiveParams) -> None:
        self.n_joints = n_joints
        self.table = table
        self.params = params
        self.reset()

    def reset(self) -> None:
        """Forget the movement seen so far."""
        self._t = -1  # the latest frame's index
        self._start = 0
        self._q_start = np.zeros(self.n_joints)
        self._q_last = np.zeros(self.n_joints)
        self._sums = np.zeros(4 * self.n_joints)

    def push(self, q: np.ndarray) -> Segment | None:
        """Take the primitive's configuration ``(k,)`` [rad] at the next frame; returns the segment it closed."""
        self._t += 1
        if self._t == 0:
            self._start, self._q_start, self._q_last = 0, q, q
            self._sums = _joint_rows(0.0, q - q)
            return None
        n = self._t - self._start  # frames of the segment before this one
        tau, dq = n * self.table.frame_time, q - self._q_start
        grown = self._sums + _joint_rows(tau, dq)
        closed = None
        tested = n + 1 >= self.params.min_frames
        if tested and bool(_over(self.table.rows(n + 1)[n], grown, n + 1, tau, dq, self.params)):
            closed = _make_segment(self._start, n, self._q_start, self._sums, self.table, self.params)
            # the next segment starts at the last valid frame, as segment_movement's does
            self._start, self._q_start = self._t - 1, self._q_last
            first = _joint_rows(0.0, self._q_last - self._q_last)
            grown = first + _joint_rows(1 * self.table.frame_time, q - self._q_last)
        self._sums = grown
        self._q_last = q
        return closed

    def finish(self) -> Segment | None:
        """The segment still open (the movement has ended), or ``None`` before any frame; state untouched."""
        if self._t < 0:
            return None
        return _make_segment(self._start, self._t - self._start + 1, self._q_start, self._sums, self.table, self.params)


def segment_movement(Q: np.ndarray, table: GramTable, params: PrimitiveParams) -> tuple[Segment, ...]:
    """The segments of a whole movement ``Q (T, k)`` [rad] of one primitive's joints, in order.

    The same segments, bit for bit, as :class:`OnlineSegmenter` fed frame by frame then finished.
    Consecutive segments share their boundary frame; together they cover frames ``0 .. T-1``.
    """
    T = Q.shape[0]
    dt = table.frame_time
    segments: list[Segment] = []
    start = 0
    while True:
        left = T - start
        n = min(_FIRST_WINDOW, left)
        # row i: the sums of the segment of i + 1 frames from start, added one frame at a time as online
        sums = np.cumsum(_joint_rows((np.arange(n) * dt)[:, None], Q[start : start + n] - Q[start]), axis=0)
        tested = params.min_frames - 1  # a segment shorter than min_frames grows untested
        while True:
            tau = (np.arange(tested, n) * dt)[:, None]
            dq = Q[start + tested : start + n] - Q[start]
            lengths = np.arange(tested + 1, n + 1)[:, None]
            over = np.flatnonzero(_over(table.rows(n)[tested:], sums[tested:], lengths[:, 0], tau, dq, params))
            if over.size or n == left:
                break
            grown = min(2 * n, left)
            more = _joint_rows((np.arange(n, grown) * dt)[:, None], Q[start + n : start + grown] - Q[start])
            sums = np.concatenate([sums, np.cumsum(np.concatenate([sums[-1:], more]), axis=0)[1:]])
            tested, n = n, grown
        valid = tested + int(over[0]) if over.size else n  # frames of the segment
        segments.append(_make_segment(start, valid, Q[start], sums[valid - 1], table, params))
        if not over.size:
            return tuple(segments)
        start += valid - 1


def reconstruct(segments: tuple[Segment, ...] | list[Segment], n_frames: int, n_joints: int) -> np.ndarray:
    """``(n_frames, k)`` the configurations [rad] the segments' models integrate to (000 Fig. 4, centre).

    A boundary frame shared by two segments takes the later one's value; frames no segment covers are NaN
    (none, for the segments of :func:`segment_movement` of a movement of ``n_frames``).
    """
    out = np.full((n_frames, n_joints), np.nan)
    for seg in segments:
        out[seg.start : seg.stop + 1] = seg.path()
    return out
