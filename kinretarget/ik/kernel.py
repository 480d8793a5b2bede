"""The analytic elbow-circle IK of seed 003, Appendix B: one scalar kernel, compiled with numba.

The same function serves one target (called directly: a few microseconds) and a batch (a compiled
loop over targets, spread over the cores). It reads the arm's constants from the packed chain array
(:mod:`kinretarget.ik.layout`), built once per arm. :func:`solve_pose` is how callers call it (chain array,
target, swivel, reference joint values, options); :func:`solve_one` is the same with every number apart.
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

import numpy as np

from kinretarget.ik.layout import (
    _A1,
    _A2,
    _A2X,
    _A3,
    _A4,
    _A12,
    _C12,
    _CPHI,
    _DMAX,
    _DMIN,
    _E,
    _H,
    _HAS_H,
    _HI,
    _INV,
    _L1,
    _L2,
    _LO,
    _P3,
    _PHI0,
    _RHO,
    _S,
    _SPHI,
    _WP,
    _WQ,
)
from kinretarget.ik.numerics import (
    FLAG,
    TWO_PI,
    circle_basis_one,
    comb3,
    cross3,
    dot3,
    rotate3,
    sp1,
    vec3,
)
from kinretarget.jit import njit

__all__ = [
    "FLAG",
    "LIMITS_FIRST",
    "LIMIT_TOL",
    "PREVIOUS",
    "PoseTuple",
    "elbow_feasible",
    "nearest_turn",
    "solve_one",
    "solve_pose",
    "wrap_one",
]

UNBOUNDED = 1e10  # a limit beyond this [rad] means "no limit": wrap to [-pi, pi) instead
# [rad] a value this close beyond a limit is on it up to rounding (at full stretch, acos turns a 1e-16
# relative error in the reach into ~1e-8 rad of elbow angle) and is set onto the limit
LIMIT_TOL = 1e-7

# the options of solve_pose, bits of one int (an int dispatches fast; a kernel's flags stay inside it)
PREVIOUS = 1  # the reference joint values are the previous pose: they set a swivel not given (003 step 3)
#               and, where the limits allow more than a turn, the turn of each joint
LIMITS_FIRST = 2  # a candidate with every joint inside its limits wins over a nearer one outside

#: What the closed-form kernel returns for one target, flat (a tuple of scalars costs no allocation):
#: ``q1, q2, q3, q4`` [rad], the elbow point ``x, y, z`` [m], the swivel [rad], ``clamped``, ``inside``
#: (every joint inside its limits) and the wrist target after clamping ``x, y, z`` [m].
PoseTuple = tuple[float, float, float, float, float, float, float, float, bool, bool, float, float, float]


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
    wp, wq, a4 = vec3(C, _WP), vec3(C, _WQ), vec3(C, _A4)
    l1, h, rho, cphi, sphi = C[_L1], C[_H], C[_RHO], C[_CPHI], C[_SPHI]
    # cos and sin of q4 = sigma alpha - phi0 from cos(alpha) = kappa, without trigonometry
    c4 = kappa * cphi + sigma * s_alpha * sphi
    s4 = sigma * s_alpha * cphi - kappa * sphi
    W4 = comb3(wp, c4, wq, s4, a4, h)
    # normalised by its own length, not by d: where the elbow's cosine was snapped to full stretch,
    # |W4 + es| is the stretched reach while d is up to 1e-12 shorter, and a u0 that long made the
    # shoulder's subproblem lose a component of ~1e-7 (the wrist 3e-8 m off the target)
    ux, uy, uz = W4[0] + es[0], W4[1] + es[1], W4[2] + es[2]
    iu = 1.0 / math.sqrt(ux * ux + uy * uy + uz * uz)
    u0 = (ux * iu, uy * iu, uz * iu)
    ua = dot3(u0, a4)
    w0 = (a4[0] - ua * u0[0], a4[1] - ua * u0[1], a4[2] - ua * u0[2])
    iw = 1.0 / math.sqrt(dot3(w0, w0))
    w0 = (w0[0] * iw, w0[1] * iw, w0[2] * iw)
    k0 = cross3(u0, w0)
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


# long: one compiled pass over the four candidates (see the docstring); split, it would compile slower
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
) -> PoseTuple:
    """Solve one wrist target ``(px, py, pz)``; see the module docstring and :func:`solve_pose`.

    The scalar form, for compiled callers that hold the numbers apart (``kinretarget.continuity``); a
    swivel is used only with ``has_psi``, ``r0 ... r3`` are the reference joint values, and the two last
    flags are :data:`PREVIOUS` and :data:`LIMITS_FIRST`. One function of ~140 lines, not split: the five
    steps share a dozen intermediate values, and a kernel split into callees returning them as tuples
    compiles more slowly (this one already takes ~4 s) with nothing gained at run time.

    Returns:
        The :data:`PoseTuple` of the best of the four candidates.
    """
    S = vec3(C, _S)
    a1, a2, a3, a4 = vec3(C, _A1), vec3(C, _A2), vec3(C, _A3), vec3(C, _A4)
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
    p3, a12 = vec3(C, _P3), vec3(C, _A12)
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
            x = rotate3(a3, a4, math.cos(r2), math.sin(r2))
            x = rotate3(a2, x, math.cos(r1), math.sin(r1))
            x = rotate3(a1, x, math.cos(r0), math.sin(r0))
            xe1, xe2 = dot3(x, e1), dot3(x, e2)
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
        y = comb3(n, dot3(u0, a3), w, dot3(w0, a3), k, dot3(k0, a3))
        Rp3 = comb3(n, dot3(u0, p3), w, dot3(w0, p3), k, dot3(k0, p3))
        el = comb3(n, dot3(u0, es), w, dot3(w0, es), k, dot3(k0, es))
        # 5. Paden-Kahan 2: Rot(a1, t1) Rot(a2, t2) a3 = y, two solutions (+-gamma)
        a1y = dot3(a1, y)
        al = (a1y - c12 * a2x) * inv
        be = (a2x - c12 * a1y) * inv
        gam = math.sqrt(max((1.0 - al * al - be * be - 2.0 * al * be * c12) * inv, 0.0))
        locked = dot3(y, y) - a1y * a1y < 1e-18  # y along a1 leaves t1 free: keep the reference
        for sgn in (1.0, -1.0):
            z = comb3(a1, al, a2, be, a12, sgn * gam)
            if locked:
                t1, ct1, st1 = r0, math.cos(r0), math.sin(r0)
            else:
                t1, ct1, st1 = sp1(a1, z, y)
            t2, ct2, st2 = sp1(a2, a3, z)
            # t3 from Rot(a3, t3) p3 = Rot(a2, -t2) Rot(a1, -t1) R p3
            v3 = rotate3(a1, Rp3, ct1, -st1)
            v3 = rotate3(a2, v3, ct2, -st2)
            t3 = sp1(a3, p3, v3)[0]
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


@njit(cache=True, inline="always")  # inlined: a few reads around the call, compiled into each caller
def solve_pose(C: np.ndarray, target: np.ndarray, swivel: float, reference: np.ndarray, options: int) -> PoseTuple:
    """Solve one wrist target with the closed form: :func:`solve_one` with its arguments grouped.

    Args:
        C: the packed chain array (:mod:`kinretarget.ik.layout`).
        target: wrist target ``(3,)`` [m], world frame.
        swivel: the swivel [rad]; NaN: none given (from ``reference`` with :data:`PREVIOUS`, else the
            lowest elbow).
        reference: joint values ``(4,)`` [rad] the nearest branch is chosen by (the previous pose, or the
            neutral posture ``C[_QN:_QN + 4]``).
        options: :data:`PREVIOUS` and :data:`LIMITS_FIRST`, or-ed.
    """
    given = swivel == swivel
    return solve_one(
        C, target[0], target[1], target[2], swivel if given else 0.0, given,
        reference[0], reference[1], reference[2], reference[3],
        (options & PREVIOUS) != 0, (options & LIMITS_FIRST) != 0,
    )  # fmt: skip
