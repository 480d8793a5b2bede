"""How a joint trajectory is played between its frames: one smooth curve that the executor commands and
the retiming bounds.

Linear interpolation between frames changes the velocity in no time at every frame: a position servo then
asks for what it takes to follow, which the arms' motors have and a light wrist's do not (iCub's wrists,
0.45-0.65 N m, were thrown 0.2 rad past their limits by a shoulder that started a 0.67 rad step from rest).
Each joint is instead played as a piecewise cubic Hermite curve through the frames:

* at every interior frame its velocity is the PCHIP slope (Fritsch and Butland's monotone slopes, as
  ``scipy.interpolate.PchipInterpolator`` computes them): zero where the joint turns back or stops,
  otherwise a weighted harmonic mean of the two steps' slopes;
* at the first and the last frame it is at rest, as the executor holds the robot there;
* with those slopes no joint overshoots between two frames: it stays between their two values, so a
  frame-to-frame step never passes a limit that both frames respect.

The curve is C1 (its acceleration jumps at frames, linearly in between). :func:`rates` gives what the
retiming needs (the velocities at the frames, both one-sided accelerations and each step's peak speed);
:func:`play` samples the curve for the executor.

The path between two frames is not the straight segment in joint space that the collision checks between
frames sample: each joint moves monotonically between its two values, but not in proportion to the others.
The difference is bounded by the step itself: the path stays in the box of the step's two frames.

A floating base is played apart from the joints: its position linearly between frames, its orientation by
slerp (:func:`base_between`; the whole-body executor does the same).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.timeseries import check_time

__all__ = ["Rates", "base_between", "frame_velocities", "play", "rates", "stamps", "steps_within_speeds"]


def _checked(time: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``time (T,)`` strictly increasing and finite, ``P (T, n)`` finite; else :class:`InvalidInputError`."""
    t = check_time(time, "played curve")
    values = np.asarray(P, dtype=float)
    if values.ndim != 2 or values.shape[0] != t.size:
        raise InvalidInputError(f"played curve: joint values must have shape ({t.size}, n), got {values.shape}")
    if not np.isfinite(values).all():
        raise InvalidInputError("played curve: joint values must be finite (NaN or infinite values found)")
    return t, values


def frame_velocities(time: np.ndarray, P: np.ndarray) -> np.ndarray:
    """The curve's velocity at every frame ``(T, n)`` [rad/s]: PCHIP slopes inside, zero at both ends.

    Args:
        time: strictly increasing stamps ``(T,)`` [s].
        P: joint values ``(T, n)`` [rad].

    Raises:
        InvalidInputError: stamps not strictly increasing, values of another shape, or not finite.
    """
    time, P = _checked(time, P)
    if time.size < 3:
        return np.zeros_like(P, dtype=float)
    from scipy.interpolate import PchipInterpolator  # here: scipy.interpolate loads scipy.spatial (slow start)

    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):  # scipy's own zero-slope cases
        V: np.ndarray = PchipInterpolator(time, P, axis=0).derivative()(time)
    V[0] = 0.0
    V[-1] = 0.0
    return V


@dataclass(frozen=True)
class Rates:
    """The curve's rates at its frames and over its steps.

    Attributes:
        velocity: at each frame ``(T, n)`` [rad/s].
        acceleration: at each frame, the larger in magnitude of the accelerations just before and just after
            it (per joint) ``(T, n)`` [rad/s^2]; the acceleration is linear within a step, so these bound it.
        peak_speed: the largest speed of each joint during each step ``(T-1, n)`` [rad/s].
    """

    velocity: np.ndarray
    acceleration: np.ndarray
    peak_speed: np.ndarray


def rates(time: np.ndarray, P: np.ndarray) -> Rates:
    """The curve's velocities, accelerations and peak speeds (see :class:`Rates`) for frames ``P (T, n)``
    at ``time (T,)`` [s] (checked as in :func:`frame_velocities`)."""
    time, P = _checked(time, P)
    n = P.shape[1]
    if time.size < 2:
        zero = np.zeros((time.size, n))
        return Rates(zero, zero.copy(), np.zeros((0, n)))
    V = frame_velocities(time, P)
    h = np.diff(time)[:, None]
    D = np.diff(P, axis=0) / h
    v0, v1 = V[:-1], V[1:]
    after = (6.0 * D - 4.0 * v0 - 2.0 * v1) / h  # at the start of each step
    before = (-6.0 * D + 2.0 * v0 + 4.0 * v1) / h  # at its end
    plus = np.vstack([after, np.zeros((1, n))])
    minus = np.vstack([np.zeros((1, n)), before])
    A = np.where(np.abs(plus) >= np.abs(minus), plus, minus)
    # the speed is quadratic in a step: its extreme is at an end or where the acceleration changes sign
    peak = np.maximum(np.abs(v0), np.abs(v1))
    with np.errstate(divide="ignore", invalid="ignore"):
        s = after / (after - before)  # the acceleration's root, as a fraction of the step
    inside = (s > 0.0) & (s < 1.0)
    s = np.where(inside, s, 0.0)
    v_mid = v0 + after * h * s - 0.5 * (after - before) * h * s**2
    peak = np.where(inside, np.maximum(peak, np.abs(v_mid)), peak)
    return Rates(V, A, peak)


def play(time: np.ndarray, P: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The curve's positions and velocities ``(len(t), n)`` at times ``t`` [s], at rest outside the frames.

    Args:
        time: strictly increasing stamps ``(T,)`` [s].
        P: joint values ``(T, n)`` [rad].
        t: the times to sample [s].

    Raises:
        InvalidInputError: as :func:`frame_velocities`.
    """
    time, P = _checked(time, P)
    t = np.asarray(t, dtype=float)
    if time.size < 2:
        return np.repeat(P[:1], t.size, axis=0), np.zeros((t.size, P.shape[1]))
    from scipy.interpolate import CubicHermiteSpline

    tc = np.clip(t, time[0], time[-1])
    curve = CubicHermiteSpline(time, P, frame_velocities(time, P), axis=0)
    q: np.ndarray = curve(tc)
    v: np.ndarray = curve.derivative()(tc)
    v[(t <= time[0]) | (t >= time[-1])] = 0.0
    return q, v


def stamps(t0: float, h: np.ndarray) -> np.ndarray:
    """Time stamps ``(len(h) + 1,)`` [s] from ``t0`` [s] and step durations ``h`` [s]."""
    out: np.ndarray = t0 + np.concatenate([[0.0], np.cumsum(h)])
    return out


def steps_within_speeds(time: np.ndarray, P: np.ndarray, speed: np.ndarray, passes: int = 20) -> np.ndarray:
    """Step durations ``(T-1,)`` [s], each at least its own, for which no joint's peak speed on the curve
    exceeds ``speed (n,)`` [rad/s].

    A step too fast is stretched by its ratio; that changes the slopes at its frames, and so its
    neighbours' peaks, so the stretch is repeated (``passes`` times at most, then the rest uniformly).
    """
    h = np.diff(time)
    for _ in range(passes):
        ratio = (rates(stamps(0.0, h), P).peak_speed / speed).max(axis=1, initial=0.0)
        if ratio.max(initial=0.0) <= 1.0 + 1e-6:
            return h
        h = h * np.maximum(ratio, 1.0)
    ratio = (rates(stamps(0.0, h), P).peak_speed / speed).max(initial=0.0)
    return h * max(1.0, float(ratio))


def base_between(a: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Base poses ``(K, 7)`` at shares ``s (K,)`` of the moves from poses ``a`` to ``b`` (``(7,)`` or ``(K, 7)``:
    position [m], unit quaternion ``x y z w``): the position linear, the orientation by slerp, the shorter way."""
    s = np.asarray(s, dtype=float)
    a, b = (np.broadcast_to(np.asarray(x, dtype=float), (s.size, 7)) for x in (a, b))
    p = a[:, :3] + s[:, None] * (b[:, :3] - a[:, :3])
    qa, qb = a[:, 3:], b[:, 3:]
    qb = np.where((np.sum(qa * qb, axis=1) < 0.0)[:, None], -qb, qb)
    theta = np.arccos(np.clip(np.sum(qa * qb, axis=1), -1.0, 1.0))
    # slerp's weights sin(x theta) / sin(theta), written with sinc: the same formula for theta -> 0
    w0, w1 = (x * np.sinc(x * theta / np.pi) / np.sinc(theta / np.pi) for x in (1.0 - s, s))
    q = w0[:, None] * qa + w1[:, None] * qb
    return np.hstack([p, q / np.linalg.norm(q, axis=1, keepdims=True)])
