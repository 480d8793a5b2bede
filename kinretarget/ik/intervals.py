"""Closed-form swivel intervals: the elbow-circle arcs on which every joint of an arm is inside its limits.

For a fixed wrist target and elbow branch, the shoulder rotation is ``R(psi) = Rot(n, psi - beta) R_base``
(:mod:`kinretarget.ik.kernel`), so every quantity ``u^T R(psi) x`` is ``g + A cos(psi - beta) +
B sin(psi - beta)``: trigonometric in the swivel ``psi``. A shoulder joint reaches a limit value ``c``
exactly where such a quantity takes a fixed value (``R = Rot(a1, t1) Rot(a2, t2) Rot(a3, t3)``):

- ``t1 = c``: ``(Rot(a1, c) a2)^T R a3 = a2^T a3`` (``Rot(a1, c)^T R`` must keep ``a3`` on its cone about ``a2``);
- ``t2 = c``: ``a1^T R a3 = a1^T Rot(a2, c) a3``;
- ``t3 = c``: ``a1^T R Rot(a3, -c) a2 = a1^T a2``.

Each has at most two roots in ``psi``; the elbow joint does not depend on ``psi`` at all. The roots of all
limits of both elbow branches cut the circle into arcs on which being inside the limits cannot change, and
one closed-form solve at each arc's midpoint classifies it. The result is exact for arms whose shoulder
axes meet; for an offset shoulder it describes the idealised arm (sampling with refinement stays the
general path there).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.checks import as_numbers, check_plausible
from kinretarget.errors import InvalidInputError
from kinretarget.ik.kernel import LIMITS_FIRST, UNBOUNDED, _branch_frame, solve_pose, wrap_one
from kinretarget.ik.layout import _A1, _A2, _A3, _DMAX, _DMIN, _E, _HI, _L1, _L2, _LO, _PHI0, _QN, _RHO, _S
from kinretarget.ik.numerics import TWO_PI, circle_basis_one, dot3, rotate3, vec3
from kinretarget.jit import njit

if TYPE_CHECKING:
    from kinretarget.ik.chain import ArmChain

__all__ = ["MAX_ARCS", "intervals_one", "nearest_inside", "swivel_intervals"]

_MAX_ROOTS = 24  # 2 elbow branches x 3 joints x 2 limits x 2 roots
MAX_ARCS = _MAX_ROOTS  # rows of an ``out`` array that always suffice for :func:`intervals_one`
Vec = tuple[float, float, float]


@njit(cache=True)
def _roots(
    u: Vec,
    x: Vec,
    rhs: float,
    frame: tuple[Vec, Vec, Vec, Vec, Vec, Vec, float],
    out: np.ndarray,
    m: int,
) -> int:
    """Append the swivels where ``u^T R(psi) x = rhs`` to ``out[m:]``; return the new count."""
    n, e1, e2, u0, w0, k0, beta = frame
    g = dot3(u, n) * dot3(u0, x)
    wx, kx = dot3(w0, x), dot3(k0, x)
    ue1, ue2 = dot3(u, e1), dot3(u, e2)
    A = wx * ue1 + kx * ue2
    B = wx * ue2 - kx * ue1
    r = math.sqrt(A * A + B * B)
    if r < 1e-14:
        return m  # constant in psi: no boundary
    t = (rhs - g) / r
    if t > 1.0 or t < -1.0:
        return m
    base, delta = math.atan2(B, A), math.acos(t)
    out[m] = base + delta + beta
    out[m + 1] = base - delta + beta
    return m + 2


@njit(cache=True)
def _inside_at(C: np.ndarray, target: np.ndarray, psi: float) -> bool:
    return solve_pose(C, target, psi, C[_QN : _QN + 4], LIMITS_FIRST)[9]


@njit(cache=True)
def _limit_roots(C: np.ndarray, target: np.ndarray, roots: np.ndarray) -> int:
    """The swivels where a shoulder joint reaches a limit, for both elbow branches, into ``roots``.

    Returns:
        Their number, or -1 where neither elbow branch is inside the elbow's limits (no swivel helps).
    """
    S = vec3(C, _S)
    a1, a2, a3 = vec3(C, _A1), vec3(C, _A2), vec3(C, _A3)
    l1, l2, rho, phi0 = C[_L1], C[_L2], C[_RHO], C[_PHI0]
    vx, vy, vz = target[0] - S[0], target[1] - S[1], target[2] - S[2]
    d = math.sqrt(vx * vx + vy * vy + vz * vz)
    n = (0.0, 0.0, -1.0) if d < 1e-12 else (vx / d, vy / d, vz / d)
    d = min(max(d, C[_DMIN]), C[_DMAX])
    kappa = min(max((d * d - l1 * l1 - l2 * l2) / (2.0 * l1 * rho), -1.0), 1.0)
    alpha = math.acos(kappa)
    s_alpha = math.sqrt(max(1.0 - kappa * kappa, 0.0))
    e1, e2 = circle_basis_one(n)
    es = (C[_E] - S[0], C[_E + 1] - S[1], C[_E + 2] - S[2])
    b = (d * d + l1 * l1 - l2 * l2) / (2.0 * d)
    m = 0
    any_branch = False
    c12, c23 = dot3(a1, a2), dot3(a2, a3)
    for branch in range(2):
        sigma = 1.0 if branch == 0 else -1.0
        if not wrap_one(sigma * alpha - phi0, C[_LO + 3], C[_HI + 3])[1]:
            continue
        any_branch = True
        u0, w0, k0, cb, sb, _, _ = _branch_frame(C, sigma, d, kappa, s_alpha, b, es)
        frame = (n, e1, e2, u0, w0, k0, math.atan2(sb, cb))
        for j in range(3):
            lo, hi = C[_LO + j], C[_HI + j]
            if lo < -UNBOUNDED or hi > UNBOUNDED or hi - lo >= TWO_PI:
                continue  # no limit on this joint: no boundary
            for c in (lo, hi):
                cc, sc = math.cos(c), math.sin(c)
                if j == 0:
                    m = _roots(rotate3(a1, a2, cc, sc), a3, c23, frame, roots, m)
                elif j == 1:
                    m = _roots(a1, a3, dot3(a1, rotate3(a2, a3, cc, sc)), frame, roots, m)
                else:
                    m = _roots(a1, rotate3(a3, a2, cc, -sc), c12, frame, roots, m)
    return m if any_branch else -1


@njit(cache=True)
def _sort_wrapped(r: np.ndarray, m: int) -> None:
    """Wrap ``r[:m]`` into ``[-pi, pi)`` and sort it, in place (insertion sort: ``m <= 24``; ``np.sort``
    would add ~5 s to the first compilation)."""
    for i in range(m):
        x = r[i] - TWO_PI * math.floor((r[i] + math.pi) / TWO_PI)
        j = i
        while j > 0 and r[j - 1] > x:
            r[j] = r[j - 1]
            j -= 1
        r[j] = x


@njit(cache=True)
def _feasible_arcs(C: np.ndarray, target: np.ndarray, r: np.ndarray, m: int, out: np.ndarray) -> int:
    """The arcs between the sorted swivels ``r[:m]`` that are inside the limits, merged, into ``out``."""
    k = 0
    for i in range(m):
        start = r[i]
        end = r[i + 1] if i + 1 < m else r[0] + TWO_PI
        if end - start < 1e-12 or not _inside_at(C, target, 0.5 * (start + end)):
            continue
        if k > 0 and abs(out[k - 1, 1] - start) < 1e-12:
            out[k - 1, 1] = end  # adjacent feasible arcs (a root that is no boundary)
        else:
            out[k, 0], out[k, 1] = start, end
            k += 1
    if k > 1 and abs(out[k - 1, 1] - TWO_PI - out[0, 0]) < 1e-12:
        # the last arc runs on across pi into the first: one arc, kept last (its start is the largest)
        out[k - 1, 1] = out[0, 1] + TWO_PI
        for i in range(k - 1):
            out[i, 0], out[i, 1] = out[i + 1, 0], out[i + 1, 1]
        k -= 1
    if k == 1 and out[0, 1] - out[0, 0] >= TWO_PI - 1e-12:
        out[0, 0], out[0, 1] = -math.pi, math.pi
    return k


@njit(cache=True)
def intervals_one(C: np.ndarray, target: np.ndarray, out: np.ndarray) -> int:
    """The feasible swivel arcs of one (clamped) target; see the module docstring.

    Args:
        C: the packed chain array.
        target: wrist target ``(3,)`` [m].
        out: ``(>= 12, 2)`` array (:data:`MAX_ARCS` rows always suffice) filled with arcs ``(start, end)``
            [rad], ``start`` in ``[-pi, pi)``, ``start < end <= start + 2 pi``, in increasing ``start``.

    Returns:
        The number of arcs (0: no swivel is inside the limits; one arc of length 2 pi: every swivel is).
    """
    roots = np.empty(_MAX_ROOTS)
    m = _limit_roots(C, target, roots)
    if m < 0:
        return 0
    if m == 0:
        if _inside_at(C, target, 0.0):
            out[0, 0], out[0, 1] = -math.pi, math.pi
            return 1
        return 0
    _sort_wrapped(roots, m)
    return _feasible_arcs(C, target, roots, m, out)


def swivel_intervals(arm: ArmChain, p_world_wrist: np.ndarray) -> np.ndarray:
    """The swivel arcs on which every joint of ``arm`` is inside its limits, for one wrist target.

    Exact for spherical shoulders; for an offset shoulder the arcs of its idealised (spherical) arm.
    A target out of reach is clamped onto the reachable shell first, as the IK does.

    Args:
        arm: the arm.
        p_world_wrist: wrist target ``(3,)`` [m], world frame.

    Returns:
        Arcs ``(k, 2)`` ``[start, end]`` [rad], ``start`` in ``[-pi, pi)`` and ``start < end``; the end of
        an arc that runs across ``pi`` is above ``pi``. Empty: no swivel is inside the limits.

    Raises:
        InvalidInputError: not 3 finite numbers, or a coordinate beyond
            :data:`~kinretarget.checks.MAX_COORDINATE` [m].
    """
    p = as_numbers("the wrist target", p_world_wrist, "m")
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise InvalidInputError(f"the wrist target must be 3 finite numbers [m], got {p!r}")
    check_plausible(p, "the wrist target")
    out = np.empty((MAX_ARCS, 2))
    k = intervals_one(arm.constants, np.array(p, dtype=float), out)
    result: np.ndarray = out[:k].copy()
    return result


def nearest_inside(arcs: np.ndarray, psi: float, inset: float = 1e-6) -> np.ndarray:
    """For each arc, the swivel inside it nearest to ``psi`` (at least ``inset`` [rad] from its ends).

    Returns:
        ``(k,)`` swivels [rad] in ``[-pi, pi)``, nearest to ``psi`` first.
    """
    if arcs.size == 0:
        return np.zeros(0)
    start, end = arcs[:, 0] + inset, arcs[:, 1] - inset
    # psi's representative at or above each arc's start
    rel = (psi - start) % TWO_PI
    length = np.maximum(end - start, 0.0)
    inside = rel <= length
    # outside: the nearer end, measured both ways round the circle
    to_end = rel - length
    to_start = TWO_PI - rel
    pick = np.where(inside, start + rel, np.where(to_end <= to_start, end, start))
    gap = np.where(inside, 0.0, np.minimum(to_end, to_start))
    wrapped = (pick + np.pi) % TWO_PI - np.pi
    result: np.ndarray = wrapped[np.argsort(gap, kind="stable")]
    return result
