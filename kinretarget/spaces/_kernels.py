"""Compiled kernels of the feature search (:mod:`kinretarget.spaces.search`).

- :func:`sincos`: sine and cosine of one angle without a libm call (Cody-Waite reduction by π/2, Taylor
  polynomials on [-π/4, π/4]); within 2.3e-16 of ``math.sin``/``math.cos`` for |θ| < 1e5 rad (tested). The
  projection of a search evaluates about 1.3 M of them: 4.7 ns a pair on one core here, libm's 23.6 ns.
- :func:`mark_active`: the state activation of one space (strokes starting near the state, their
  primitives, every ancestor) in one pass over the leaves and one over the nodes.
- :func:`project_candidates`: decoding, forward kinematics, projection and normalisation of every
  candidate primitive of a space, one candidate per thread iteration.
- :func:`rms_distance`: the metric F of many curves against one;
- :func:`chain_points`: the same kinematics for arbitrary angles, one point per thread iteration
  (:class:`~kinretarget.spaces.search.ChainKinematics`).
"""

from __future__ import annotations

import math

import numpy as np

from kinretarget.jit import njit, prange

__all__ = ["chain_points", "mark_active", "place", "project_candidates", "rms_distance", "rotate", "sincos"]

_PIO2_HI = 1.57079632673412561417e00  # π/2 in two parts (fdlibm's pio2_1, pio2_1t): exact k·π/2 for small k
_PIO2_LO = 6.07710050650619224932e-11
_TWO_OVER_PI = 0.63661977236758134308


# Taylor coefficients (-1)^k / (2k+1)! and (-1)^k / (2k)!, k = 1..7 and 1..8: the first neglected terms are
# below 2e-17 on [-π/4, π/4]
_S = (-1 / 6, 1 / 120, -1 / 5040, 1 / 362880, -1 / 39916800, 1 / 6227020800, -1 / 1307674368000)
_C = (-1 / 2, 1 / 24, -1 / 720, 1 / 40320, -1 / 3628800, 1 / 479001600, -1 / 87178291200, 1 / 20922789888000)
_S1, _S2, _S3, _S4, _S5, _S6, _S7 = _S
_C1, _C2, _C3, _C4, _C5, _C6, _C7, _C8 = _C


_ROUND = 6755399441055744.0  # 1.5 * 2^52: (x + _ROUND) - _ROUND is x rounded to the nearest integer, |x| < 2^51
_FAST = {"contract"}  # fused multiply-adds only: no reassociation, which would undo the rounding trick


@njit(cache=True, inline="always", fastmath=_FAST)
def sincos(theta: float) -> tuple[float, float]:  # pragma: no cover - compiled
    """``(sin θ, cos θ)`` [θ in rad, |θ| < 1e5]; absolute error at most 2.3e-16.

    Branch-free (selects, not jumps): the angles of a batch fall in every quadrant, and mispredicted
    branches had doubled the cost.
    """
    k = (theta * _TWO_OVER_PI + _ROUND) - _ROUND
    r = (theta - k * _PIO2_HI) - k * _PIO2_LO  # θ = k·π/2 + r, r in [-π/4, π/4]
    r2 = r * r
    s = r + r * r2 * (_S1 + r2 * (_S2 + r2 * (_S3 + r2 * (_S4 + r2 * (_S5 + r2 * (_S6 + r2 * _S7))))))
    c = 1.0 + r2 * (_C1 + r2 * (_C2 + r2 * (_C3 + r2 * (_C4 + r2 * (_C5 + r2 * (_C6 + r2 * (_C7 + r2 * _C8)))))))
    j = k - 4.0 * ((k * 0.25 + _ROUND) - _ROUND)  # k mod 4 in {-2, -1, 0, 1, 2}
    odd = j == 1.0 or j == -1.0
    a = c if odd else s  # sin(k·π/2 + r) is ±a, cos is ±b
    b = s if odd else c
    return (-a if (j < 0.0 or j == 2.0) else a), (-b if (j == 1.0 or j == 2.0 or j == -2.0) else b)


@njit(cache=True, inline="always", fastmath=_FAST)
def rotate(
    ax: float, ay: float, az: float, si: float, co: float, x: float, y: float, z: float
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """Rodrigues: the point ``(x, y, z)`` rotated about the unit axis ``a`` by the angle of ``(sin, cos)``."""
    dot = (ax * x + ay * y + az * z) * (1.0 - co)
    cx, cy, cz = ay * z - az * y, az * x - ax * z, ax * y - ay * x
    return x * co + cx * si + ax * dot, y * co + cy * si + ay * dot, z * co + cz * si + az * dot


@njit(cache=True, inline="always", fastmath=_FAST)
def place(R: np.ndarray, p: np.ndarray, x: float, y: float, z: float) -> tuple[float, float, float]:  # pragma: no cover
    """The point ``(x, y, z)`` through the placement ``R v + p``."""
    return (
        R[0, 0] * x + R[0, 1] * y + R[0, 2] * z + p[0],
        R[1, 0] * x + R[1, 1] * y + R[1, 2] * z + p[1],
        R[2, 0] * x + R[2, 1] * y + R[2, 2] * z + p[2],
    )


@njit(cache=True)
def mark_active(
    values: np.ndarray,
    n_leaves: int,
    n_via: int,
    theta: np.ndarray,
    activation: float,
    assignment: np.ndarray,
    parent: np.ndarray,
    mark: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Mark (``mark (n_nodes,)``, all False on entry) the primitives of the leaves that start near ``theta``.

    A leaf (stroke) is near when the RMS over the space's joints of its first via points (columns
    ``k * n_via``) minus ``theta (J_s,)`` is at most ``activation`` [rad]; its primitive ``assignment[i]`` and
    every ancestor are marked. Parents come after their children (the forest's invariant), so one pass in
    node order carries a mark to the root.
    """
    J = theta.shape[0]
    limit = activation * activation * J
    for i in range(n_leaves):
        d2 = 0.0
        for k in range(J):
            e = values[i, k * n_via] - theta[k]
            d2 += e * e
        if d2 <= limit:
            mark[assignment[i]] = True
    for node in range(mark.shape[0]):
        if mark[node] and parent[node] >= 0:
            mark[parent[node]] = True


@njit(cache=True, parallel=True, fastmath=_FAST)
def project_candidates(
    vectors: np.ndarray,
    basis: np.ndarray,
    signs: np.ndarray,
    cols: np.ndarray,
    axes: np.ndarray,
    Rs: np.ndarray,
    ps: np.ndarray,
    tip: np.ndarray,
    Rb: np.ndarray,
    pb: np.ndarray,
    plane: np.ndarray,
    curves: np.ndarray,
    alpha: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """The normalised projected paths ``curves (C, T, 2)`` and factors ``alpha (C,)`` of ``vectors (C, J_s·n)``.

    Per candidate and sample t: each joint's angle is ``signs[k] · Σ_v basis[t, v] vectors[c, k·n + v]`` (the
    decoded spline, in the arm's coordinates); the tip is carried through the steps (tip to base: a moving
    step rotates about its axis by the angle of column ``cols[s]`` and then applies its placement ``Rs[s],
    ps[s]``; a held one, ``cols[s] < 0``, only the placement), then the base pose ``Rb, pb``; the world point
    is projected on ``plane (3, 2)``. The path's mean is removed and it is scaled by α = 1 / (its largest
    distance from the mean); a path that does not move gets α = inf and stays at the origin.
    """
    T, n = basis.shape
    for c in prange(vectors.shape[0]):
        # all samples advance one step at a time: independent points, so the loop over t pipelines (one
        # point alone would wait on each step's result)
        X, Y, Z = np.full(T, tip[0]), np.full(T, tip[1]), np.full(T, tip[2])
        SN, CS = np.empty(T), np.empty(T)
        for s in range(cols.shape[0]):
            k = cols[s]
            R = Rs[s]
            if k >= 0:
                # three short loops rather than one long one: each keeps many independent samples in flight
                # (sincos alone has a 28 ns latency but a 5 ns throughput)
                sign = signs[k]
                for t in range(T):
                    th = 0.0
                    for v in range(n):
                        th += basis[t, v] * vectors[c, k * n + v]
                    SN[t] = sign * th
                for t in range(T):
                    SN[t], CS[t] = sincos(SN[t])
                ax, ay, az = axes[s, 0], axes[s, 1], axes[s, 2]
                for t in range(T):
                    X[t], Y[t], Z[t] = rotate(ax, ay, az, SN[t], CS[t], X[t], Y[t], Z[t])
            p = ps[s]
            for t in range(T):
                X[t], Y[t], Z[t] = place(R, p, X[t], Y[t], Z[t])
        # the base pose and the plane: (u, w) = plane^T (Rb v + pb)
        mx, my = 0.0, 0.0
        for t in range(T):
            wx, wy, wz = place(Rb, pb, X[t], Y[t], Z[t])
            u = wx * plane[0, 0] + wy * plane[1, 0] + wz * plane[2, 0]
            w = wx * plane[0, 1] + wy * plane[1, 1] + wz * plane[2, 1]
            curves[c, t, 0], curves[c, t, 1] = u, w
            mx += u
            my += w
        mx /= T
        my /= T
        radius = 0.0
        for t in range(T):
            dx, dy = curves[c, t, 0] - mx, curves[c, t, 1] - my
            curves[c, t, 0], curves[c, t, 1] = dx, dy
            radius = max(radius, math.sqrt(dx * dx + dy * dy))
        a = 1.0 / radius if radius > 0.0 else math.inf
        scale = a if radius > 0.0 else 0.0
        alpha[c] = a
        for t in range(T):
            curves[c, t, 0] *= scale
            curves[c, t, 1] *= scale


@njit(cache=True, parallel=True)
def rms_distance(target: np.ndarray, curves: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``out[c] = sqrt(mean_t ‖target[t] − curves[c, t]‖²)`` for ``target (T, 2)``, ``curves (C, T, 2)``."""
    T = target.shape[0]
    for c in prange(curves.shape[0]):
        acc = 0.0
        for t in range(T):
            dx = target[t, 0] - curves[c, t, 0]
            dy = target[t, 1] - curves[c, t, 1]
            acc += dx * dx + dy * dy
        out[c] = math.sqrt(acc / T)


@njit(cache=True, parallel=True)
def chain_points(
    A: np.ndarray,
    cols: np.ndarray,
    axes: np.ndarray,
    Rs: np.ndarray,
    ps: np.ndarray,
    tip: np.ndarray,
    Rb: np.ndarray,
    pb: np.ndarray,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """``out[i]``: the tip carried through the steps (tip to base) for angles ``A[i]``, then the base pose.

    The steps are those of :func:`project_candidates` (a moving step, ``cols[s] >= 0``, rotates by the angle
    in column ``cols[s]`` of ``A`` before its placement), one point at a time.
    """
    for i in prange(A.shape[0]):
        x, y, z = tip[0], tip[1], tip[2]
        for s in range(cols.shape[0]):
            c = cols[s]
            if c >= 0:
                si, co = sincos(A[i, c])
                x, y, z = rotate(axes[s, 0], axes[s, 1], axes[s, 2], si, co, x, y, z)
            x, y, z = place(Rs[s], ps[s], x, y, z)
        out[i, 0], out[i, 1], out[i, 2] = place(Rb, pb, x, y, z)
