"""The analytic elbow-circle IK of seed 003, Appendix B, as one kernel for batches and single targets.

Geometry (all in the world frame of the robot at its reference posture, arm joints at zero):

- ``S``: shoulder centre, where the three shoulder axes ``a1, a2, a3`` meet (or their least-squares
  meeting point for a non-spherical shoulder: the "nearest spherical idealisation").
- ``E``: elbow point, the foot of the perpendicular from ``S`` onto the elbow axis ``a4``. It moves
  with the upper arm only, so ``l1 = |E - S|`` is constant.
- ``W``: wrist point. Relative to ``E`` it has a part ``h`` along ``a4`` and a part ``w_perp`` (length
  ``rho``) that the elbow rotates; ``l2 = |W - E|`` is constant. ``h != 0`` or an elbow axis that misses
  the upper-arm line is an "elbow offset" (icub, talos); the kernel needs no special case for it.

Steps (003 App. B, with the radius derived from the law of cosines, not the misprinted formula):

1. Clamp ``d = |P - S|`` into ``[d_min, d_max]`` with ``d_max^2 = l1^2 + l2^2 + 2 l1 rho`` (and
   ``-`` for ``d_min``): the reach of this exact geometry, ``l1 + l2`` when there is no offset.
2. The elbow joint angle follows from ``d`` alone (Paden-Kahan subproblem 3): ``cos(phi0 + q4) =
   (d^2 - l1^2 - l2^2) / (2 l1 rho)``; two branches, ``+-``.
3. The elbow circle: centre ``S + b n``, ``b = (d^2 + l1^2 - l2^2) / (2 d)``, radius ``sqrt(l1^2 - b^2)``,
   in the plane perpendicular to ``n = (P - S)/d``. The swivel angle ``psi`` places the elbow on it:
   ``psi = 0`` is the lowest elbow (the circle direction closest to world -z), increasing
   right-handedly about ``n``. When ``n`` is vertical "lowest" is undefined and ``psi = 0`` points the
   elbow backward (world -x).
4. The shoulder rotation maps the model's (shoulder-to-wrist direction, elbow axis) frame onto the
   target's; it is then split into the three real joint rotations (Paden-Kahan subproblems 2 and 1),
   whatever their order and orientation. Of the two solutions, the one inside the limits is taken,
   then the one nearest the reference joint values (the previous ones, or the neutral posture).
5. Joint values are shifted by multiples of 2 pi into their limit interval where that is possible.

Where the swivel is not given but previous joint values are, the new elbow axis is the previous one
projected onto the plane perpendicular to ``n`` (003 step 3: ``x2' = (p x x2) x p``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from kinretarget.ik._vec import Vec, comb, comb3, cross, dot, rotate, scale, sub

TWO_PI = 2.0 * math.pi
UNBOUNDED = 1e10  # a limit beyond this [rad] means "no limit": wrap to (-pi, pi] instead
LIMIT_TOL = 1e-9  # [rad] slack when testing limits, so values on a limit count as inside
Axis = tuple[float, float, float]


@dataclass(frozen=True)
class ArmGeometry:
    """The constants of one arm for the kernel (world frame, reference posture, arm joints at zero).

    Attributes:
        S: shoulder centre [m].
        axes: unit axes of the four joints.
        points: a point on each joint axis [m].
        E: elbow point (foot of the perpendicular from ``S`` onto the elbow axis) [m].
        W: wrist point [m].
        l1: upper-arm length ``|E - S|`` [m].
        l2: forearm length ``|W - E|`` [m].
        h: wrist displacement along the elbow axis [m].
        rho: wrist distance from the elbow axis [m].
        phi0: angle [rad] about ``a4`` from ``E - S`` to the wrist's perpendicular part, at ``q4 = 0``.
        lower: lower joint limits [rad].
        upper: upper joint limits [rad].
        q_neutral: arm joint values of the neutral posture [rad] (branch tie-breaker).
        shoulder_offset: largest distance of a shoulder axis from ``S`` [m] (0 for a spherical shoulder).
    """

    S: Axis
    axes: tuple[Axis, Axis, Axis, Axis]
    points: tuple[Axis, Axis, Axis, Axis]
    E: Axis
    W: Axis
    l1: float
    l2: float
    h: float
    rho: float
    phi0: float
    lower: tuple[float, float, float, float]
    upper: tuple[float, float, float, float]
    q_neutral: tuple[float, float, float, float]
    shoulder_offset: float

    def idealised(self) -> ArmGeometry:
        """The nearest spherical idealisation: the same arm with every shoulder axis moved through ``S``."""
        from dataclasses import replace

        return replace(self, points=(self.S, self.S, self.S, self.points[3]), shoulder_offset=0.0)

    @property
    def d_max(self) -> float:
        """Largest shoulder-to-wrist distance [m]."""
        return math.sqrt(self.l1**2 + self.l2**2 + 2.0 * self.l1 * self.rho)

    @property
    def d_min(self) -> float:
        """Smallest shoulder-to-wrist distance [m] (at least 1 um, where the direction is still defined)."""
        return max(math.sqrt(max(self.l1**2 + self.l2**2 - 2.0 * self.l1 * self.rho, 0.0)), 1e-6)

    @property
    def c12(self) -> float:
        return dot(self.axes[0], self.axes[1])

    @property
    def wp(self) -> Axis:
        """The wrist's part perpendicular to the elbow axis, relative to ``E``, at ``q4 = 0`` [m]."""
        w = sub(self.W, self.E)
        return sub(w, scale(self.axes[3], dot(w, self.axes[3])))

    @property
    def p3(self) -> Axis:
        """A fixed unit vector perpendicular to ``a3`` (reference for the third shoulder angle)."""
        a = self.axes[2]
        trial: Axis = (1.0, 0.0, 0.0) if abs(a[0]) < 0.9 else (0.0, 1.0, 0.0)
        v = cross(a, trial)
        n = math.sqrt(dot(v, v))
        return (v[0] / n, v[1] / n, v[2] / n)


@dataclass(frozen=True)
class KernelConstants:
    """Everything derived from :class:`ArmGeometry` that the kernel reads, computed once."""

    g: ArmGeometry
    d_min: float
    d_max: float
    wp: Axis
    wq: Axis
    p3: Axis
    c12: float
    inv_1mc2: float
    a1xa2: Axis
    a2_x: float  # a2 . a3
    two_l1_rho: float
    l1sq_l2sq: float
    has_h: bool

    @staticmethod
    def of(g: ArmGeometry) -> KernelConstants:
        wp = g.wp
        c12 = g.c12
        return KernelConstants(
            g=g,
            d_min=g.d_min,
            d_max=g.d_max,
            wp=wp,
            wq=cross(g.axes[3], wp),
            p3=g.p3,
            c12=c12,
            inv_1mc2=1.0 / (1.0 - c12 * c12),
            a1xa2=cross(g.axes[0], g.axes[1]),
            a2_x=dot(g.axes[1], g.axes[2]),
            two_l1_rho=2.0 * g.l1 * g.rho,
            l1sq_l2sq=g.l1**2 + g.l2**2,
            has_h=abs(g.h) > 1e-12,
        )


def wrap_to_limits(xp: Any, q: Any, lo: float, hi: float) -> tuple[Any, Any]:
    """Shift ``q`` by multiples of 2 pi into ``[lo, hi]`` where possible.

    Returns:
        The shifted value (the representative nearest the interval when none is inside) and whether it
        is inside the limits.
    """
    if lo < -UNBOUNDED or hi > UNBOUNDED:
        t = q - TWO_PI * xp.floor((q + math.pi) / TWO_PI)
        return t, (t >= lo) & (t <= hi)
    t = q - TWO_PI * xp.floor((q - lo) / TWO_PI)  # t in [lo, lo + 2 pi)
    inside = t <= hi + LIMIT_TOL
    below = t - TWO_PI  # the representative just below lo
    use_below = (t - hi) > (lo - below)
    t = xp.where(inside, t, xp.where(use_below, below, t))
    return t, inside | (t >= lo - LIMIT_TOL) & (t <= hi + LIMIT_TOL)


def _sp1(xp: Any, k: Axis, u: Vec, v: Vec) -> Any:
    """Paden-Kahan subproblem 1: the angle about unit ``k`` that turns ``u`` onto ``v``'s half-plane."""
    ku = dot(k, u)
    kv = dot(k, v)
    return xp.arctan2(dot(k, cross(u, v)), dot(u, v) - ku * kv)


def circle_basis(xp: Any, n: Vec) -> tuple[Vec, Vec]:
    """Unit vectors ``e1`` (lowest elbow direction) and ``e2 = n x e1`` spanning the circle plane."""
    # -z projected onto the plane; for a vertical n fall back to -x (elbow backward)
    gx, gy, gz = n[2] * n[0], n[2] * n[1], n[2] * n[2] - 1.0
    norm2 = gx * gx + gy * gy + gz * gz
    vertical = norm2 < 1e-18
    fx, fy, fz = n[0] * n[0] - 1.0, n[0] * n[1], n[0] * n[2]  # -x projected
    gx = xp.where(vertical, fx, gx)
    gy = xp.where(vertical, fy, gy)
    gz = xp.where(vertical, fz, gz)
    inv = 1.0 / xp.sqrt(gx * gx + gy * gy + gz * gz)
    e1 = (gx * inv, gy * inv, gz * inv)
    return e1, cross(n, e1)


def solve_kernel(
    xp: Any,
    K: KernelConstants,
    P: Vec,
    psi: Any | None,
    ref: tuple[Any, Any, Any, Any] | None,
    ref_is_previous: bool,
    prefer_limits: bool = True,
) -> dict[str, Any]:
    """Solve the elbow-circle IK for targets ``P`` (component tuple; arrays or floats).

    Args:
        xp: ``numpy`` or :class:`~kinretarget.ik._vec.ScalarMath`.
        K: the arm's constants.
        P: wrist targets in the world frame [m].
        psi: swivel angles [rad], or ``None`` to take them from ``ref`` (if ``ref_is_previous``) or 0.
        ref: reference joint values for branch choice (previous values, or the neutral posture).
        ref_is_previous: whether ``ref`` are previous joint values (then they also set the swivel).
        prefer_limits: pick branches inside the limits first; ``False`` picks the nearest to ``ref`` only
            (for continuation, where a branch change would break the iteration).

    Returns:
        ``q`` (4 components), ``elbow`` (vec), ``psi``, ``clamped``, ``inside`` (all four in limits),
        ``target`` (the clamped target, vec).
    """
    g = K.g
    S = g.S
    lo, hi = g.lower, g.upper
    if ref is None:
        ref = g.q_neutral

    # 1. reach
    v = sub(P, S)
    d = xp.sqrt(dot(v, v))
    tiny = d < 1e-12
    dd = xp.where(tiny, 1.0, d)
    n = (xp.where(tiny, 0.0, v[0] / dd), xp.where(tiny, 0.0, v[1] / dd), xp.where(tiny, -1.0, v[2] / dd))
    clamped = (d > K.d_max * (1.0 + 1e-12)) | (d < K.d_min * (1.0 - 1e-12))
    d = xp.clip(d, K.d_min, K.d_max)
    target = comb(S, 1.0, n, d)

    # 2. elbow angle: two branches theta = phi0 + q4 = +-alpha
    kappa = xp.clip((d * d - K.l1sq_l2sq) / K.two_l1_rho, -1.0, 1.0)
    alpha = xp.arccos(kappa)
    s_alpha = xp.sqrt(xp.maximum(1.0 - kappa * kappa, 0.0))
    if ref_is_previous:
        r4 = ref[3]
    else:  # without history prefer the elbow nearest the middle of its range
        r4 = 0.5 * (lo[3] + hi[3]) if hi[3] - lo[3] < TWO_PI else ref[3]
    e1, e2 = circle_basis(xp, n)
    es = sub(g.E, S)
    b = (d * d + g.l1 * g.l1 - g.l2 * g.l2) / (2.0 * d)

    # each elbow branch (theta = +-alpha) gives two shoulder solutions: four candidates, of which the
    # one with every joint inside its limits wins, then the one nearest the reference values
    best: dict[str, Any] | None = None
    for sigma in (1.0, -1.0):
        q4, in4 = wrap_to_limits(xp, sigma * alpha - g.phi0, lo[3], hi[3])
        d4 = (q4 - r4) ** 2
        for cand in _shoulder_branches(xp, K, q4, sigma, s_alpha, d, b, n, e1, e2, es, psi, ref, ref_is_previous):
            inside = cand["inside"] & in4
            dist = cand["dist"] + d4
            if best is None:
                best = {**cand, "q4": q4, "inside": inside, "dist": dist}
                continue
            if prefer_limits:
                take = (inside > best["inside"]) | ((inside == best["inside"]) & (dist < best["dist"]))
            else:
                take = dist < best["dist"]
            for key in ("t1", "t2", "t3", "elbow_x", "elbow_y", "elbow_z", "psi"):
                best[key] = xp.where(take, cand[key], best[key])
            best["q4"] = xp.where(take, q4, best["q4"])
            best["inside"] = xp.where(take, inside, best["inside"])
            best["dist"] = xp.where(take, dist, best["dist"])
    assert best is not None  # four candidates were compared
    psi_out = best["psi"] - TWO_PI * xp.floor((best["psi"] + math.pi) / TWO_PI)
    return {
        "q": (best["t1"], best["t2"], best["t3"], best["q4"]),
        "elbow": (best["elbow_x"] + S[0], best["elbow_y"] + S[1], best["elbow_z"] + S[2]),
        "psi": psi_out,
        "clamped": clamped,
        "inside": best["inside"],
        "target": target,
    }


def _shoulder_branches(
    xp: Any,
    K: KernelConstants,
    q4: Any,
    sigma: float,
    s_alpha: Any,
    d: Any,
    b: Any,
    n: Vec,
    e1: Vec,
    e2: Vec,
    es: Vec,
    psi: Any | None,
    ref: tuple[Any, Any, Any, Any],
    ref_is_previous: bool,
) -> list[dict[str, Any]]:
    """The two shoulder solutions for one elbow branch (steps 3 to 5 of the module docstring)."""
    g = K.g
    a1, a2, a3, a4 = g.axes
    lo, hi = g.lower, g.upper
    # model frame at zero shoulder: u0 (shoulder->wrist), w0 (elbow axis, made perpendicular), k0
    W4 = comb3(K.wp, xp.cos(q4), K.wq, xp.sin(q4), a4, g.h)
    u0 = scale((W4[0] + es[0], W4[1] + es[1], W4[2] + es[2]), 1.0 / d)
    w0 = comb(a4, 1.0, u0, -dot(u0, a4))
    w0 = scale(w0, 1.0 / xp.sqrt(dot(w0, w0)))
    k0 = cross(u0, w0)
    # angle of the elbow's circle direction from w0 towards k0 (closed form; see the module docstring)
    tri = g.l1 * g.rho * s_alpha
    if not K.has_h:
        tri = xp.maximum(tri, 1e-300)  # keeps +-pi/2 at full stretch, where the elbow point is on the axis
    beta = xp.arctan2(sigma * tri, -b * g.h)
    # swivel and the target frame (n, w, k)
    if psi is None:
        psi = _swivel_from_previous(xp, K, ref, n, e1, e2, beta) if ref_is_previous else 0.0 * d
    ang = psi - beta
    ca = xp.cos(ang)
    sa = xp.sin(ang)
    w = comb(e1, ca, e2, sa)
    k = comb(e2, ca, e1, -sa)
    # shoulder rotation R = [n w k][u0 w0 k0]^T applied to a3, to p3 and to the elbow point
    y = comb3(n, dot(u0, a3), w, dot(w0, a3), k, dot(k0, a3))
    p3 = K.p3
    Rp3 = comb3(n, dot(u0, p3), w, dot(w0, p3), k, dot(k0, p3))
    elbow = comb3(n, dot(u0, es), w, dot(w0, es), k, dot(k0, es))
    # Paden-Kahan 2: Rot(a1, t1) Rot(a2, t2) a3 = y, two solutions (+-gamma)
    a1y = dot(a1, y)
    al = (a1y - K.c12 * K.a2_x) * K.inv_1mc2
    be = (K.a2_x - K.c12 * a1y) * K.inv_1mc2
    gam = xp.sqrt(xp.maximum((1.0 - al * al - be * be - 2.0 * al * be * K.c12) * K.inv_1mc2, 0.0))
    # gimbal lock: y along a1 leaves t1 free; keep the reference value there
    locked = dot(y, y) - a1y * a1y < 1e-18
    out = []
    for sgn in (1.0, -1.0):
        z = comb3(a1, al, a2, be, K.a1xa2, sgn * gam)
        t1 = xp.where(locked, ref[0], _sp1(xp, a1, z, y))
        t2 = _sp1(xp, a2, a3, z)
        # t3 from Rot(a3, t3) p3 = Rot(a2, -t2) Rot(a1, -t1) R p3
        v3 = rotate(a1, Rp3, xp.cos(t1), -xp.sin(t1))
        v3 = rotate(a2, v3, xp.cos(t2), -xp.sin(t2))
        t3 = _sp1(xp, a3, p3, v3)
        t1, i1 = wrap_to_limits(xp, t1, lo[0], hi[0])
        t2, i2 = wrap_to_limits(xp, t2, lo[1], hi[1])
        t3, i3 = wrap_to_limits(xp, t3, lo[2], hi[2])
        out.append(
            {
                "t1": t1,
                "t2": t2,
                "t3": t3,
                "inside": i1 & i2 & i3,
                "dist": (t1 - ref[0]) ** 2 + (t2 - ref[1]) ** 2 + (t3 - ref[2]) ** 2,
                "elbow_x": elbow[0],
                "elbow_y": elbow[1],
                "elbow_z": elbow[2],
                "psi": psi,
            }
        )
    return out


def _swivel_from_previous(
    xp: Any, K: KernelConstants, prev: tuple[Any, Any, Any, Any], n: Vec, e1: Vec, e2: Vec, beta: Any
) -> Any:
    """Swivel whose elbow axis is the previous one projected onto the circle plane (003 step 3)."""
    a1, a2, a3, a4 = K.g.axes
    # previous elbow axis: R_prev a4 with R_prev = Rot(a1,q1) Rot(a2,q2) Rot(a3,q3)
    x: Vec = a4
    x = rotate(a3, x, xp.cos(prev[2]), xp.sin(prev[2]))
    x = rotate(a2, x, xp.cos(prev[1]), xp.sin(prev[1]))
    x = rotate(a1, x, xp.cos(prev[0]), xp.sin(prev[0]))
    # w = cos(psi - beta) e1 + sin(psi - beta) e2 is the projected axis direction
    return beta + xp.arctan2(dot(x, e2), dot(x, e1))


def screw_forward(
    g: ArmGeometry, q: np.ndarray, jacobian: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Exact forward kinematics of the arm chain by products of exponentials (vectorised).

    Uses the true joint axes (not the spherical idealisation), so it equals Pinocchio's forward
    kinematics with the other joints at the reference posture (the tests check this).

    Args:
        g: arm geometry.
        q: arm joint values, ``(N, 4)`` [rad].
        jacobian: also return the positional Jacobians.

    Returns:
        Wrist ``(N, 3)``, elbow point ``(N, 3)`` [m] and, when asked, their Jacobians ``(N, 3, 4)``.
    """
    N = q.shape[0]
    R = np.broadcast_to(np.eye(3), (N, 3, 3))
    t = np.zeros((N, 3))
    axes_now = []
    points_now = []
    E = None
    for i in range(4):
        a = np.asarray(g.axes[i], dtype=float)
        p = np.asarray(g.points[i], dtype=float)
        # joint i's axis and a point on it, moved by joints 1..i-1
        axes_now.append(R @ a)
        points_now.append(np.einsum("nij,j->ni", R, p) + t)
        if i == 3:
            E = np.einsum("nij,j->ni", R, np.asarray(g.E, dtype=float)) + t
        Ri = _rodrigues(a, q[:, i])
        ti = p - np.einsum("nij,j->ni", Ri, p)  # rotation about the line through p
        t = np.einsum("nij,nj->ni", R, ti) + t
        R = R @ Ri
    W = np.einsum("nij,j->ni", R, np.asarray(g.W, dtype=float)) + t
    assert E is not None  # set at i == 3
    if not jacobian:
        return W, E, None, None
    JW = np.empty((N, 3, 4))
    JE = np.zeros((N, 3, 4))
    for i in range(4):
        JW[:, :, i] = _cross_rows(axes_now[i], W - points_now[i])
        if i < 3:
            JE[:, :, i] = _cross_rows(axes_now[i], E - points_now[i])
    return W, E, JW, JE


def _rodrigues(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(N, 3, 3)`` about one unit axis by angles ``(N,)``."""
    c = np.cos(angle)[:, None, None]
    s = np.sin(angle)[:, None, None]
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    result: np.ndarray = c * np.eye(3) + s * K + (1.0 - c) * np.outer(axis, axis)
    return result


def _cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack(
        [
            a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
        ],
        axis=1,
    )
