"""Strokes as fixed-size vectors (004 eq. 3.3-3.4) and back.

A stroke of frames ``start..stop`` is put on unit time, u = (t - t_start) / (t_stop - t_start), and
interpolated per joint by a cubic spline through all its frames (``scipy.interpolate.CubicSpline``,
"not-a-knot" ends). The spline is sampled at ``n_via`` evenly spaced via times u_v = v / (n_via - 1),
v = 0..n_via-1 (the thesis uses 3 to 5), so the first and last via points are the stroke's first and last
configurations exactly.

**Ordering.** The vector of a chain of J joints is joint-major, as eq. 3.4 concatenates the single-joint
trajectories: M = ⟨Θ⃗₁, ..., Θ⃗_J⟩ with Θ⃗ₖ = ⟨θₖ(u₀), ..., θₖ(u_{n-1})⟩, so column ``k * n_via + v`` holds
joint ``k`` at via time ``v`` (:func:`column`) and a consecutive sub-chain is a contiguous block of columns.

**Decoding.** The motion a vector stands for is the cubic spline ("not-a-knot") through its via points on
unit time (:func:`decode`); it is linear in the via points, so the mean of vectors decodes to the mean of
their motions. :func:`spline_range` gives each joint's exact extremes along it (for joint-limit checks).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache

import numpy as np
from scipy.interpolate import CubicSpline

from kinretarget.errors import InvalidInputError
from kinretarget.spaces.segment import Strokes, chain_positions
from kinretarget.trajectory import JointTrajectory

__all__ = ["MAX_VIA", "column", "decode", "encode", "encode_stroke", "spline_range", "via_times"]

MAX_VIA = 50  # more via points than this is no longer an encoding
_EVEN = 1e-9  # [unit time] normalised frame times this close to an even grid are taken as on it


def check_n_via(n_via: object) -> int:
    """``n_via`` as an int in 2..MAX_VIA.

    Raises:
        InvalidInputError: anything else.
    """
    if isinstance(n_via, bool) or not isinstance(n_via, (int, np.integer)) or not 2 <= int(n_via) <= MAX_VIA:
        raise InvalidInputError(
            f"n_via (via points per joint) must be an integer in 2..{MAX_VIA} (004: 3-5), got {n_via!r}"
        )
    return int(n_via)


def via_times(n_via: int) -> np.ndarray:
    """The via times ``(n_via,)`` on unit time: evenly spaced from 0 to 1."""
    return np.linspace(0.0, 1.0, check_n_via(n_via))


def column(joint: int, via: int, n_via: int) -> int:
    """The column of joint ``joint`` (chain index) at via point ``via`` in an encoded vector."""
    return joint * n_via + via


def encode_stroke(time: np.ndarray, positions: np.ndarray, n_via: int) -> np.ndarray:
    """The vector ``(J * n_via,)`` [rad] of one stroke: its frames ``time (L,)`` [s], ``positions (L, J)``.

    Raises:
        InvalidInputError: fewer than 2 frames, shapes that do not match, time not increasing.
    """
    n = check_n_via(n_via)
    t = np.asarray(time, dtype=float)
    q = np.asarray(positions, dtype=float)
    if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.shape[0] or t.shape[0] < 2:
        raise InvalidInputError(f"a stroke needs time (L,) and positions (L, J) with L >= 2, got {t.shape}, {q.shape}")
    if not (np.diff(t) > 0).all():
        raise InvalidInputError("a stroke's time stamps must be strictly increasing")
    u = (t - t[0]) / (t[-1] - t[0])
    via: np.ndarray = CubicSpline(u, q, axis=0)(via_times(n))
    return np.ascontiguousarray(via.T).reshape(-1)


def encode(
    trajectories: Sequence[JointTrajectory], chain: Sequence[str], strokes: Strokes, n_via: int = 5
) -> np.ndarray:
    """The vectors M ``(N, J * n_via)`` [rad] of ``strokes`` of ``trajectories`` (joint-major columns).

    Strokes whose normalised frame times are within 1e-9 of an even grid (uniform sampling, up to the
    rounding of the time stamps) are splined on that grid, all strokes of one length in one solve.

    Raises:
        InvalidInputError: a stroke that does not fit its trajectory.
        UnknownNameError: a chain joint a trajectory lacks.
    """
    n = check_n_via(n_via)
    J = len(chain)
    out = np.empty((len(strokes), J * n))
    if not len(strokes):
        return out
    if int(strokes.source.max()) >= len(trajectories) or int(strokes.source.min()) < 0:
        raise InvalidInputError(
            f"strokes refer to trajectory {int(strokes.source.max())}; there are {len(trajectories)}"
        )
    uv = via_times(n)
    # gather every stroke's frames; strokes on an even grid are splined together, by length
    windows: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}  # length -> [(stroke ids, (G, L, J))]
    for k in np.unique(strokes.source):
        traj = trajectories[int(k)]
        q = chain_positions(traj, chain)
        mine = np.flatnonzero(strokes.source == k)
        if int(strokes.stop[mine].max()) >= traj.n_frames:
            raise InvalidInputError(
                f"a stroke ends after the last frame of trajectory {int(k)} ({traj.n_frames} frames)"
            )
        lengths = strokes.stop[mine] - strokes.start[mine] + 1
        for L in np.unique(lengths):
            group = mine[lengths == L]
            idx = strokes.start[group][:, None] + np.arange(int(L))[None, :]  # (G, L) frames
            t = traj.time[idx]
            u = (t - t[:, :1]) / (t[:, -1:] - t[:, :1])
            even = np.max(np.abs(u - np.linspace(0.0, 1.0, int(L))), axis=1) <= _EVEN
            if even.any():
                windows.setdefault(int(L), []).append((group[even], q[idx[even]]))
            for g in np.flatnonzero(~even):
                out[group[g]] = np.swapaxes(CubicSpline(u[g], q[idx[g]], axis=0)(uv), 0, 1).reshape(-1)
    for L, parts in windows.items():
        ids = np.concatenate([p[0] for p in parts])
        Y = np.concatenate([p[1] for p in parts])  # (G, L, J)
        via = CubicSpline(np.linspace(0.0, 1.0, L), Y, axis=1)(uv)  # (G, n, J)
        out[ids] = np.swapaxes(via, 1, 2).reshape(-1, J * n)
    return out


@cache
def _basis(n_via: int) -> CubicSpline:
    """The decoding spline of the unit vectors: ``c (4, n_via - 1, n_via)`` per piece and via point."""
    return CubicSpline(via_times(n_via), np.eye(n_via), axis=0)


def _blocks(vectors: np.ndarray, n_via: int) -> np.ndarray:
    V = np.asarray(vectors, dtype=float)
    if V.ndim not in (1, 2) or V.shape[-1] % n_via:
        raise InvalidInputError(f"encoded vectors must have shape (..., J * n_via) with n_via = {n_via}, got {V.shape}")
    return V.reshape(*V.shape[:-1], V.shape[-1] // n_via, n_via)


def decode(vectors: np.ndarray, n_via: int, u: np.ndarray | int = 50) -> np.ndarray:
    """The motions of encoded vectors at unit times ``u``: ``(..., len(u), J)`` [rad].

    Args:
        vectors: ``(J * n_via,)`` or ``(N, J * n_via)``.
        n_via: via points per joint.
        u: unit times in [0, 1], or a number of evenly spaced ones.
    """
    n = check_n_via(n_via)
    times = np.linspace(0.0, 1.0, u) if isinstance(u, (int, np.integer)) else np.asarray(u, dtype=float)
    B = _basis(n)(times)  # (len(u), n)
    out: np.ndarray = np.einsum("...jv,tv->...tj", _blocks(vectors, n), B)
    return out


def spline_range(vectors: np.ndarray, n_via: int) -> tuple[np.ndarray, np.ndarray]:
    """Each joint's exact minimum and maximum along the decoded motion: two ``(..., J)`` arrays [rad].

    The spline is cubic per piece; its extremes are at the via points or where the derivative of a
    piece vanishes inside it (the roots of a quadratic, solved in closed form for all pieces at once).
    """
    n = check_n_via(n_via)
    V = _blocks(vectors, n)  # (..., J, n)
    cs = _basis(n)
    coef = np.einsum("kpv,...jv->...jpk", cs.c, V)  # (..., J, P, 4): a s^3 + b s^2 + c s + d on s in [0, h]
    a, b, c, d = (coef[..., i] for i in range(4))
    h = np.diff(cs.x)  # (P,)
    # roots of 3a s^2 + 2b s + c; a tiny |a| falls back to the linear root
    A, B, C = 3.0 * a, 2.0 * b, c
    disc = B * B - 4.0 * A * C
    sq = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        quad = np.abs(A) > 1e-12 * (np.abs(B) + np.abs(C) + 1e-300)
        r1 = np.where(quad, (-B + sq) / (2.0 * A), np.where(B != 0.0, -C / B, 0.0))
        r2 = np.where(quad, (-B - sq) / (2.0 * A), r1)
    lo, hi = V.min(axis=-1), V.max(axis=-1)
    for r in (r1, r2):
        inside = (disc >= 0.0) & (r > 0.0) & (r < h)
        s = np.where(inside, r, 0.0)
        val = ((a * s + b) * s + c) * s + d
        val = np.where(inside, val, d)  # d: the piece's value at its start, a via point
        lo = np.minimum(lo, val.min(axis=-1))
        hi = np.maximum(hi, val.max(axis=-1))
    return lo, hi
