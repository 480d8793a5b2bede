"""The analytic elbow-circle IK of seed 003, Appendix B: one scalar kernel, compiled with numba.

The same function serves one target (called directly: a few microseconds) and a batch (a compiled
loop over targets, spread over the cores). Its constants are packed once per arm into a flat array.
The geometry (``S``, ``E``, ``W``, ``l1``, ``l2``, ``h``, ``rho``) is described in
:mod:`kinretarget.ik.geometry`.

Steps (003 App. B; the radius comes from the law of cosines, not the misprinted formula):

1. Clamp ``d = |P - S|`` into ``[d_min, d_max]`` with ``d_max^2 = l1^2 + l2^2 + 2 l1 rho`` (and ``-``
   for ``d_min``): the reach of this exact geometry, ``l1 + l2`` when there is no offset. Flag the clamp.
2. The elbow angle follows from ``d`` alone (Paden-Kahan subproblem 3):
   ``cos(phi0 + q4) = (d^2 - l1^2 - l2^2) / (2 l1 rho)``; two branches, ``+-``.
3. The elbow circle: centre ``S + b n``, ``b = (d^2 + l1^2 - l2^2) / (2 d)``, radius ``sqrt(l1^2 - b^2)``,
   in the plane perpendicular to ``n = (P - S)/d``. The swivel angle ``psi`` places the elbow on it:
   ``psi = 0`` is the lowest elbow (the circle direction closest to world -z), increasing right-handedly
   about ``n``. Where ``n`` is vertical, "lowest" is undefined and ``psi = 0`` points the elbow backward
   (world -x).
4. The shoulder rotation maps the model's (shoulder-to-wrist direction, elbow axis) frame onto the
   target's. The elbow axis's angle ``beta`` from the circle direction has the closed form
   ``atan2(sigma l1 rho sin(alpha), -b h)``, which stays defined at full stretch. The rotation is split
   into the three real joint rotations, whatever their order and orientation (Paden-Kahan subproblems
   2 and 1): two solutions.
5. Of the four candidates (two elbow branches times two shoulder solutions), the one with every joint
   inside its limits wins, then the one nearest the reference joint values (the previous ones, or the
   neutral posture; the elbow's reference without history is the middle of its range). Joint values are
   shifted by multiples of 2 pi into their limits where that is possible, and, when tracking, to the
   turn nearest the previous value where the limits allow more than one (or have none).

Where the swivel is not given but previous joint values are, the new elbow axis is the previous one
projected onto the circle plane (003 step 3: ``x2' = (p x x2) x p``).
"""

from __future__ import annotations

import math
import types
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from kinretarget.ik.geometry import ArmGeometry
from kinretarget.jit import njit, prange

TWO_PI = 2.0 * math.pi
UNBOUNDED = 1e10  # a limit beyond this [rad] means "no limit": wrap to [-pi, pi) instead
# [rad] a value this close beyond a limit is on it up to rounding (at full stretch, acos turns a 1e-16
# relative error in the reach into ~1e-8 rad of elbow angle) and is set onto the limit
LIMIT_TOL = 1e-7

# layout of the packed constants
_S, _A1, _A2, _A3, _A4, _E, _WP, _WQ, _P3, _A12 = 0, 3, 6, 9, 12, 15, 18, 21, 24, 27
_LO, _HI, _QN = 30, 34, 38
_L1, _L2, _H, _RHO, _PHI0, _DMIN, _DMAX, _C12, _INV, _A2X, _HAS_H, _CPHI, _SPHI = range(42, 55)
N_CONSTANTS = 55
# flags for calls from one kernel to another: numba compiles a callee once more for every pattern of
# literal arguments (``True``) it is called with, and solve_one takes ~4 s to compile; a flag read from
# this array is a plain bool, so every caller shares the one compilation
FLAG = np.array([False, True])


def pack(g: ArmGeometry) -> np.ndarray:
    """The arm's constants as one flat array for the compiled kernel."""
    C = np.zeros(N_CONSTANTS)
    a1, a2, a3, a4 = (np.asarray(a) for a in g.axes)
    wp = np.asarray(g.wp)
    C[_S : _S + 3] = g.S
    C[_A1 : _A1 + 3] = a1
    C[_A2 : _A2 + 3] = a2
    C[_A3 : _A3 + 3] = a3
    C[_A4 : _A4 + 3] = a4
    C[_E : _E + 3] = g.E
    C[_WP : _WP + 3] = wp
    C[_WQ : _WQ + 3] = np.cross(a4, wp)
    C[_P3 : _P3 + 3] = g.p3
    C[_A12 : _A12 + 3] = np.cross(a1, a2)
    C[_LO : _LO + 4] = g.lower
    C[_HI : _HI + 4] = g.upper
    C[_QN : _QN + 4] = g.q_neutral
    c12 = float(a1 @ a2)
    C[[_L1, _L2, _H, _RHO, _PHI0, _DMIN, _DMAX, _C12, _INV, _A2X, _HAS_H, _CPHI, _SPHI]] = [
        g.l1,
        g.l2,
        g.h,
        g.rho,
        g.phi0,
        g.d_min,
        g.d_max,
        c12,
        1.0 / (1.0 - c12 * c12),
        float(a2 @ a3),
        1.0 if abs(g.h) > 1e-12 else 0.0,
        math.cos(g.phi0),
        math.sin(g.phi0),
    ]
    return C


@njit(cache=True, inline="always")  # inlined: called with a literal offset, it compiled once per offset
def _v(C: np.ndarray, i: int) -> tuple[float, float, float]:
    return (C[i], C[i + 1], C[i + 2])


@njit(cache=True)
def _dot(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True)
def _cross(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True)
def _comb3(
    a: tuple[float, float, float],
    s: float,
    b: tuple[float, float, float],
    t: float,
    c: tuple[float, float, float],
    u: float,
) -> tuple[float, float, float]:
    return (a[0] * s + b[0] * t + c[0] * u, a[1] * s + b[1] * t + c[1] * u, a[2] * s + b[2] * t + c[2] * u)


@njit(cache=True)
def _rotate(
    axis: tuple[float, float, float], v: tuple[float, float, float], c: float, s: float
) -> tuple[float, float, float]:
    """Rotate ``v`` about the unit ``axis`` by the angle of cosine ``c`` and sine ``s`` (Rodrigues)."""
    return _comb3(v, c, _cross(axis, v), s, axis, _dot(axis, v) * (1.0 - c))


@njit(cache=True)
def _sp1(
    k: tuple[float, float, float], u: tuple[float, float, float], v: tuple[float, float, float]
) -> tuple[float, float, float]:
    """Paden-Kahan subproblem 1: the angle about unit ``k`` that turns ``u`` onto ``v``'s half-plane.

    Returns:
        The angle and its cosine and sine (from the same two numbers: no further trigonometry).
    """
    y = _dot(k, _cross(u, v))
    x = _dot(u, v) - _dot(k, u) * _dot(k, v)
    r = math.sqrt(x * x + y * y)
    if r == 0.0:
        return 0.0, 1.0, 0.0
    return math.atan2(y, x), x / r, y / r


@njit(cache=True)
def wrap_one(q: float, lo: float, hi: float) -> tuple[float, bool]:
    """Shift ``q`` by multiples of 2 pi into ``[lo, hi]`` where possible.

    Returns:
        The shifted value (the representative nearest the interval when none is inside) and whether it
        is inside.
    """
    if lo < -UNBOUNDED or hi > UNBOUNDED:
        t = q - TWO_PI * math.floor((q + math.pi) / TWO_PI)
        return t, t >= lo and t <= hi
    t = q - TWO_PI * math.floor((q - lo) / TWO_PI)  # t in [lo, lo + 2 pi)
    if t <= hi:
        return t, True
    if t <= hi + LIMIT_TOL:
        return hi, True  # on the limit up to rounding: at the limit exactly
    below = t - TWO_PI
    if below >= lo - LIMIT_TOL:
        return lo, True
    if t - hi > lo - below:
        t = below
    return t, False


@njit(cache=True)
def nearest_turn(q: float, ref: float, lo: float, hi: float) -> float:
    """The 2 pi-equivalent of ``q`` (inside ``[lo, hi]``) nearest ``ref`` that stays inside: where a joint's
    limits allow more than a turn, or none, tracking keeps unwrapping instead of jumping by 2 pi."""
    if lo < -UNBOUNDED or hi > UNBOUNDED:
        return ref + ((q - ref + math.pi) % TWO_PI - math.pi)
    if hi - lo < TWO_PI:  # one turn fits: q is the only one
        return q
    c = q + TWO_PI * math.floor((ref - q) / TWO_PI + 0.5)
    while c > hi:
        c -= TWO_PI
    while c < lo:
        c += TWO_PI
    return c if c <= hi else q


@njit(cache=True)
def elbow_feasible(C: np.ndarray, px: float, py: float, pz: float) -> bool:
    """Whether some elbow branch reaches the (clamped) target inside the elbow's limits.

    The elbow angle depends on the shoulder-to-wrist distance alone, not on the swivel: when neither
    branch is inside the limits, no swivel can help (the closed-form part of limit checking that pays).
    """
    d = math.sqrt((px - C[_S]) ** 2 + (py - C[_S + 1]) ** 2 + (pz - C[_S + 2]) ** 2)
    d = min(max(d, C[_DMIN]), C[_DMAX])
    l1, l2, rho = C[_L1], C[_L2], C[_RHO]
    alpha = math.acos(min(max((d * d - l1 * l1 - l2 * l2) / (2.0 * l1 * rho), -1.0), 1.0))
    lo, hi, phi0 = C[_LO + 3], C[_HI + 3], C[_PHI0]
    return wrap_one(alpha - phi0, lo, hi)[1] or wrap_one(-alpha - phi0, lo, hi)[1]


@njit(cache=True)
def circle_basis_one(n: tuple[float, float, float]) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Unit ``e1`` (lowest elbow direction: -z projected on the circle plane) and ``e2 = n x e1``."""
    gx, gy, gz = n[2] * n[0], n[2] * n[1], n[2] * n[2] - 1.0
    if gx * gx + gy * gy + gz * gz < 1e-18:  # vertical n: the elbow backward, -x projected
        gx, gy, gz = n[0] * n[0] - 1.0, n[0] * n[1], n[0] * n[2]
    inv = 1.0 / math.sqrt(gx * gx + gy * gy + gz * gz)
    e1 = (gx * inv, gy * inv, gz * inv)
    return e1, _cross(n, e1)


@njit(cache=True)
def _branch_frame(
    C: np.ndarray,
    sigma: float,
    d: float,
    kappa: float,
    s_alpha: float,
    b: float,
    es: tuple[float, float, float],
) -> tuple[
    tuple[float, float, float], tuple[float, float, float], tuple[float, float, float], float, float, float, float
]:
    """Steps 3-4 for one elbow branch ``sigma`` (+-1): the model frame at zero shoulder and ``beta``.

    Returns:
        ``u0`` (shoulder->wrist), ``w0`` (elbow axis, made perpendicular), ``k0 = u0 x w0``, the cosine and
        sine of ``beta``, and the two numbers ``beta = atan2(by, bx)`` comes from.
    """
    wp, wq, a4 = _v(C, _WP), _v(C, _WQ), _v(C, _A4)
    l1, h, rho, cphi, sphi = C[_L1], C[_H], C[_RHO], C[_CPHI], C[_SPHI]
    # cos and sin of q4 = sigma alpha - phi0 from cos(alpha) = kappa, without trigonometry
    c4 = kappa * cphi + sigma * s_alpha * sphi
    s4 = sigma * s_alpha * cphi - kappa * sphi
    W4 = _comb3(wp, c4, wq, s4, a4, h)
    # normalised by its own length, not by d: where the elbow's cosine was snapped to full stretch,
    # |W4 + es| is the stretched reach while d is up to 1e-12 shorter, and a u0 that long made the
    # shoulder's subproblem lose a component of ~1e-7 (the wrist 3e-8 m off the target)
    ux, uy, uz = W4[0] + es[0], W4[1] + es[1], W4[2] + es[2]
    iu = 1.0 / math.sqrt(ux * ux + uy * uy + uz * uz)
    u0 = (ux * iu, uy * iu, uz * iu)
    ua = _dot(u0, a4)
    w0 = (a4[0] - ua * u0[0], a4[1] - ua * u0[1], a4[2] - ua * u0[2])
    iw = 1.0 / math.sqrt(_dot(w0, w0))
    w0 = (w0[0] * iw, w0[1] * iw, w0[2] * iw)
    k0 = _cross(u0, w0)
    # beta = atan2(sigma l1 rho sin(alpha), -b h), kept as its cosine and sine; without an offset
    # along the elbow axis it is +-pi/2 exactly, also at full stretch where the elbow is on the axis
    by, bx = sigma * l1 * rho * s_alpha, -b * h
    br = math.sqrt(bx * bx + by * by)
    if C[_HAS_H] == 0.0:
        by, bx, cb, sb = sigma, 0.0, 0.0, sigma
    elif br > 0.0:
        cb, sb = bx / br, by / br
    else:
        cb, sb = 1.0, 0.0
    return u0, w0, k0, cb, sb, by, bx


@njit(cache=True)
def solve_one(
    C: np.ndarray,
    px: float,
    py: float,
    pz: float,
    psi_in: float,
    has_psi: bool,
    r0: float,
    r1: float,
    r2: float,
    r3: float,
    ref_is_previous: bool,
    prefer_limits: bool,
) -> tuple[float, float, float, float, float, float, float, float, bool, bool, float, float, float]:
    """Solve one wrist target ``(px, py, pz)``; see the module docstring.

    Returns:
        ``q1, q2, q3, q4, elbow_x, elbow_y, elbow_z, psi, clamped, inside, target_x, target_y, target_z``.
    """
    S = _v(C, _S)
    a1, a2, a3, a4 = _v(C, _A1), _v(C, _A2), _v(C, _A3), _v(C, _A4)
    l1, l2, rho, phi0 = C[_L1], C[_L2], C[_RHO], C[_PHI0]
    # 1. reach
    vx, vy, vz = px - S[0], py - S[1], pz - S[2]
    d = math.sqrt(vx * vx + vy * vy + vz * vz)
    if d < 1e-12:
        n = (0.0, 0.0, -1.0)
    else:
        n = (vx / d, vy / d, vz / d)
    clamped = d > C[_DMAX] * (1.0 + 1e-12) or d < C[_DMIN] * (1.0 - 1e-12)
    d = min(max(d, C[_DMIN]), C[_DMAX])
    # 2. elbow angle
    kappa = min(max((d * d - l1 * l1 - l2 * l2) / (2.0 * l1 * rho), -1.0), 1.0)
    # at full stretch the cosine is 1 by definition: rounding would leave acos ~1e-8 rad off (and the
    # wrist ~1e-8 m off the target), while the snap moves it by ~d * 1e-12 (folded, the elbow's frame
    # needs the small sine that rounding leaves: no snap there)
    if d >= C[_DMAX] * (1.0 - 1e-12):
        kappa = 1.0
    alpha = math.acos(kappa)
    s_alpha = math.sqrt(max(1.0 - kappa * kappa, 0.0))
    lo4, hi4 = C[_LO + 3], C[_HI + 3]
    if ref_is_previous or hi4 - lo4 >= TWO_PI:
        ref4 = r3
    else:
        ref4 = 0.5 * (lo4 + hi4)
    e1, e2 = circle_basis_one(n)
    es = (C[_E] - S[0], C[_E + 1] - S[1], C[_E + 2] - S[2])
    b = (d * d + l1 * l1 - l2 * l2) / (2.0 * d)
    p3, a12 = _v(C, _P3), _v(C, _A12)
    c12, inv, a2x = C[_C12], C[_INV], C[_A2X]
    c_psi, s_psi = (math.cos(psi_in), math.sin(psi_in)) if has_psi else (1.0, 0.0)

    best = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    best_in = False
    best_dist = math.inf
    for branch in range(2):
        sigma = 1.0 if branch == 0 else -1.0
        q4, in4 = wrap_one(sigma * alpha - phi0, lo4, hi4)
        if ref_is_previous and in4:
            q4 = nearest_turn(q4, r3, lo4, hi4)
        d4 = (q4 - ref4) ** 2
        u0, w0, k0, cb, sb, by, bx = _branch_frame(C, sigma, d, kappa, s_alpha, b, es)
        # 4. swivel and the target frame (n, w, k); ca, sa = cos, sin of (psi - beta)
        if has_psi:
            psi = psi_in
            ca, sa = c_psi * cb + s_psi * sb, s_psi * cb - c_psi * sb
        elif ref_is_previous:  # 003 step 3: the previous elbow axis, projected on the circle plane
            x = _rotate(a3, a4, math.cos(r2), math.sin(r2))
            x = _rotate(a2, x, math.cos(r1), math.sin(r1))
            x = _rotate(a1, x, math.cos(r0), math.sin(r0))
            xe1, xe2 = _dot(x, e1), _dot(x, e2)
            xr = math.sqrt(xe1 * xe1 + xe2 * xe2)
            if xr < 1e-12:  # previous axis along the target: any swivel is as near; keep the lowest
                ca, sa = cb, -sb
                psi = 0.0
            else:
                ca, sa = xe1 / xr, xe2 / xr
                psi = math.atan2(by, bx) + math.atan2(xe2, xe1)
        else:
            psi = 0.0
            ca, sa = cb, -sb
        w = (e1[0] * ca + e2[0] * sa, e1[1] * ca + e2[1] * sa, e1[2] * ca + e2[2] * sa)
        k = (e2[0] * ca - e1[0] * sa, e2[1] * ca - e1[1] * sa, e2[2] * ca - e1[2] * sa)
        # shoulder rotation R = [n w k][u0 w0 k0]^T applied to a3, p3 and the elbow point
        y = _comb3(n, _dot(u0, a3), w, _dot(w0, a3), k, _dot(k0, a3))
        Rp3 = _comb3(n, _dot(u0, p3), w, _dot(w0, p3), k, _dot(k0, p3))
        el = _comb3(n, _dot(u0, es), w, _dot(w0, es), k, _dot(k0, es))
        # 5. Paden-Kahan 2: Rot(a1, t1) Rot(a2, t2) a3 = y, two solutions (+-gamma)
        a1y = _dot(a1, y)
        al = (a1y - c12 * a2x) * inv
        be = (a2x - c12 * a1y) * inv
        gam = math.sqrt(max((1.0 - al * al - be * be - 2.0 * al * be * c12) * inv, 0.0))
        locked = _dot(y, y) - a1y * a1y < 1e-18  # y along a1 leaves t1 free: keep the reference
        for sgn in (1.0, -1.0):
            z = _comb3(a1, al, a2, be, a12, sgn * gam)
            if locked:
                t1, ct1, st1 = r0, math.cos(r0), math.sin(r0)
            else:
                t1, ct1, st1 = _sp1(a1, z, y)
            t2, ct2, st2 = _sp1(a2, a3, z)
            # t3 from Rot(a3, t3) p3 = Rot(a2, -t2) Rot(a1, -t1) R p3
            v3 = _rotate(a1, Rp3, ct1, -st1)
            v3 = _rotate(a2, v3, ct2, -st2)
            t3 = _sp1(a3, p3, v3)[0]
            t1, i1 = wrap_one(t1, C[_LO], C[_HI])
            t2, i2 = wrap_one(t2, C[_LO + 1], C[_HI + 1])
            t3, i3 = wrap_one(t3, C[_LO + 2], C[_HI + 2])
            if ref_is_previous:
                t1 = nearest_turn(t1, r0, C[_LO], C[_HI]) if i1 else t1
                t2 = nearest_turn(t2, r1, C[_LO + 1], C[_HI + 1]) if i2 else t2
                t3 = nearest_turn(t3, r2, C[_LO + 2], C[_HI + 2]) if i3 else t3
            inside = i1 and i2 and i3 and in4
            dist = (t1 - r0) ** 2 + (t2 - r1) ** 2 + (t3 - r2) ** 2 + d4
            if prefer_limits:
                take = (inside and not best_in) or (inside == best_in and dist < best_dist)
            else:
                take = dist < best_dist
            if take:
                best = (t1, t2, t3, q4, el[0], el[1], el[2], psi)
                best_in = inside
                best_dist = dist
    psi_out = best[7] - TWO_PI * math.floor((best[7] + math.pi) / TWO_PI)
    return (
        best[0],
        best[1],
        best[2],
        best[3],
        best[4] + S[0],
        best[5] + S[1],
        best[6] + S[2],
        psi_out,
        clamped,
        best_in,
        S[0] + n[0] * d,
        S[1] + n[1] * d,
        S[2] + n[2] * d,
    )


def _solve_loop(
    C: np.ndarray,
    P: np.ndarray,
    psi: np.ndarray,
    has_psi: bool,
    R: np.ndarray,
    ref_is_previous: bool,
    prefer_limits: bool,
    q: np.ndarray,
    elbow: np.ndarray,
    psi_out: np.ndarray,
    flags: np.ndarray,
    target: np.ndarray,
) -> None:
    for i in prange(P.shape[0]):
        out = solve_one(
            C,
            P[i, 0],
            P[i, 1],
            P[i, 2],
            psi[i] if has_psi else 0.0,
            has_psi,
            R[i, 0],
            R[i, 1],
            R[i, 2],
            R[i, 3],
            ref_is_previous,
            prefer_limits,
        )
        q[i, 0], q[i, 1], q[i, 2], q[i, 3] = out[0], out[1], out[2], out[3]
        elbow[i, 0], elbow[i, 1], elbow[i, 2] = out[4], out[5], out[6]
        psi_out[i] = out[7]
        flags[i, 0] = out[8]
        flags[i, 1] = out[9]
        target[i, 0], target[i, 1], target[i, 2] = out[10], out[11], out[12]


def cache_twin(f: Callable[..., Any], suffix: str) -> Callable[..., Any]:
    """``f`` under the name ``<name><suffix>``, for compiling one function twice with ``cache=True``.

    numba names a function's cache files after its qualified name and first line, and its cache key does
    not hold the ``parallel`` flag: compiled twice as itself, the serial and the parallel build share one
    cache entry per signature, and a process loads whichever was written last for both (batches on one
    core, or a few targets paying a thread start). The twin has its own cache files.
    """
    twin = types.FunctionType(f.__code__, f.__globals__, f.__name__ + suffix, f.__defaults__, f.__closure__)
    twin.__qualname__ = f.__qualname__ + suffix
    return twin


# one loop, compiled twice: threads pay off only on large batches (their start costs ~1 ms)
_solve_serial = njit(cache=True)(_solve_loop)
_solve_parallel = njit(cache=True, parallel=True)(cache_twin(_solve_loop, "_parallel"))
PARALLEL_MIN = 4096


class ClosedForm(NamedTuple):
    """Closed-form solutions of a batch: ``q (N, 4)``, ``elbow (N, 3)``, ``psi (N,)``, ``clamped (N,)``,
    ``inside (N,)`` (all four joints in limits), ``target (N, 3)`` (the target after clamping)."""

    q: np.ndarray
    elbow: np.ndarray
    psi: np.ndarray
    clamped: np.ndarray
    inside: np.ndarray
    target: np.ndarray


def solve_batch(
    C: np.ndarray,
    P: np.ndarray,
    psi: np.ndarray | None,
    ref: np.ndarray | None,
    ref_is_previous: bool,
    prefer_limits: bool = True,
) -> ClosedForm:
    """Solve ``P (N, 3)`` with the compiled kernel.

    Args:
        C: packed arm constants (:func:`pack`).
        P: wrist targets [m].
        psi: swivel angles ``(N,)`` [rad], or ``None`` (from ``ref`` if ``ref_is_previous``, else 0).
        ref: reference joint values ``(N, 4)`` [rad], or ``None`` for the neutral posture.
        ref_is_previous: whether ``ref`` are previous joint values (then they also set the swivel).
        prefer_limits: pick branches inside the limits first; ``False``: nearest ``ref`` only.
    """
    N = P.shape[0]
    P = np.ascontiguousarray(P, dtype=float)
    # a contiguous copy of the neutral posture, not a broadcast view: another layout is another compilation
    R = np.tile(C[_QN : _QN + 4], (N, 1)) if ref is None else np.ascontiguousarray(ref, dtype=float)
    has_psi = psi is not None
    psi_arr = np.zeros(1) if psi is None else np.ascontiguousarray(psi, dtype=float)
    q = np.empty((N, 4))
    elbow = np.empty((N, 3))
    psi_out = np.empty(N)
    flags = np.empty((N, 2), dtype=np.bool_)
    target = np.empty((N, 3))
    loop = _solve_parallel if N >= PARALLEL_MIN else _solve_serial
    loop(C, P, psi_arr, has_psi, R, ref_is_previous, prefer_limits, q, elbow, psi_out, flags, target)
    return ClosedForm(q, elbow, psi_out, flags[:, 0].copy(), flags[:, 1].copy(), target)


@njit(cache=True)
def _circle_basis_batch(n: np.ndarray, e1: np.ndarray, e2: np.ndarray) -> None:
    for i in range(n.shape[0]):
        a, b = circle_basis_one((n[i, 0], n[i, 1], n[i, 2]))
        e1[i, 0], e1[i, 1], e1[i, 2] = a
        e2[i, 0], e2[i, 1], e2[i, 2] = b


def circle_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The swivel reference directions ``e1, e2 (N, 3)`` for unit shoulder-to-wrist directions ``n (N, 3)``."""
    e1 = np.empty_like(n, dtype=float)
    e2 = np.empty_like(n, dtype=float)
    _circle_basis_batch(np.ascontiguousarray(n, dtype=float), e1, e2)
    return e1, e2


@njit(cache=True)
def _wrap_batch(q: np.ndarray, lo: float, hi: float, out: np.ndarray, inside: np.ndarray) -> None:
    for i in range(q.shape[0]):
        out[i], inside[i] = wrap_one(q[i], lo, hi)


def wrap_to_limits(q: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`wrap_one` over an array ``(N,)``: the shifted values and whether each is inside."""
    out = np.empty(q.shape[0])
    inside = np.empty(q.shape[0], dtype=np.bool_)
    _wrap_batch(np.ascontiguousarray(q, dtype=float), lo, hi, out, inside)
    return out, inside
