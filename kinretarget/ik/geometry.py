"""Arm geometry: the constants of one arm chain, and its exact forward kinematics by screws.

All in the world frame of the robot at its reference posture, arm joints at zero:

- ``S``: shoulder centre, where the three shoulder axes ``a1, a2, a3`` meet (or, for a shoulder whose
  axes do not meet, the nearest spherical idealisation: see :func:`kinretarget.arms.Arm.build`).
- ``E``: elbow point, the foot of the perpendicular from ``S`` onto the elbow axis ``a4``. It moves with
  the upper arm only, so ``l1 = |E - S|`` is constant.
- ``W``: wrist point. Relative to ``E`` it has a part ``h`` along ``a4`` and a part ``w_perp`` (length
  ``rho``) that the elbow rotates; ``l2 = |W - E|`` is constant. ``h != 0``, or an elbow axis that misses
  the upper-arm line, is an elbow offset (icub, talos); the closed form needs no special case for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from kinretarget.jit import njit

Axis = tuple[float, float, float]


def _dot(a: Axis, b: Axis) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Axis, b: Axis) -> Axis:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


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

    @cached_property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``axes (4, 3)``, ``points (4, 3)``, ``E (3,)``, ``W (3,)`` as arrays, for the compiled loops."""
        return (np.array(self.axes), np.array(self.points), np.array(self.E), np.array(self.W))

    def idealised(self) -> ArmGeometry:
        """The nearest spherical idealisation: the same arm with every shoulder axis moved through ``S``."""
        return replace(self, points=(self.S, self.S, self.S, self.points[3]), shoulder_offset=0.0)

    @property
    def d_max(self) -> float:
        """Largest shoulder-to-wrist distance [m]."""
        return math.sqrt(self.l1**2 + self.l2**2 + 2.0 * self.l1 * self.rho)

    @property
    def d_min(self) -> float:
        """Smallest shoulder-to-wrist distance [m]; at least 1 mm, so the folded arm stays well conditioned."""
        return max(math.sqrt(max(self.l1**2 + self.l2**2 - 2.0 * self.l1 * self.rho, 0.0)), 1e-3)

    @property
    def c12(self) -> float:
        return _dot(self.axes[0], self.axes[1])

    @property
    def wp(self) -> Axis:
        """The wrist's part perpendicular to the elbow axis, relative to ``E``, at ``q4 = 0`` [m]."""
        a = self.axes[3]
        w = (self.W[0] - self.E[0], self.W[1] - self.E[1], self.W[2] - self.E[2])
        h = _dot(w, a)
        return (w[0] - h * a[0], w[1] - h * a[1], w[2] - h * a[2])

    @property
    def p3(self) -> Axis:
        """A fixed unit vector perpendicular to ``a3`` (reference for the third shoulder angle)."""
        a = self.axes[2]
        trial: Axis = (1.0, 0.0, 0.0) if abs(a[0]) < 0.9 else (0.0, 1.0, 0.0)
        v = _cross(a, trial)
        n = math.sqrt(_dot(v, v))
        return (v[0] / n, v[1] / n, v[2] / n)


def screw_forward(
    g: ArmGeometry, q: np.ndarray, jacobian: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Exact forward kinematics of the arm chain by products of exponentials (compiled loop).

    Uses the true joint axes (not the spherical idealisation), so it equals Pinocchio's forward
    kinematics with the other joints at the reference posture (the tests check this).

    Args:
        g: arm geometry.
        q: arm joint values, ``(N, 4)`` [rad].
        jacobian: also return the positional Jacobians.

    Returns:
        Wrist ``(N, 3)``, elbow point ``(N, 3)`` [m] and, when asked, their Jacobians ``(N, 3, 4)``.
    """
    axes, points, E0, W0 = g.arrays
    N = q.shape[0]
    W = np.empty((N, 3))
    E = np.empty((N, 3))
    JW = np.zeros((N, 3, 4))
    JE = np.zeros((N, 3, 4))
    _screw_loop(axes, points, E0, W0, np.ascontiguousarray(q, dtype=float), W, E, JW, JE)
    if not jacobian:
        return W, E, None, None
    return W, E, JW, JE


@njit(cache=True)
def _screw_loop(
    axes: np.ndarray,
    points: np.ndarray,
    E0: np.ndarray,
    W0: np.ndarray,
    q: np.ndarray,
    W: np.ndarray,
    E: np.ndarray,
    JW: np.ndarray,
    JE: np.ndarray,
) -> None:
    for n in range(q.shape[0]):
        screw_one(axes, points, E0, W0, q[n], W[n], E[n], JW[n], JE[n])


@njit(cache=True)
def screw_one(
    axes: np.ndarray,
    points: np.ndarray,
    E0: np.ndarray,
    W0: np.ndarray,
    q: np.ndarray,
    W: np.ndarray,
    E: np.ndarray,
    JW: np.ndarray,
    JE: np.ndarray,
) -> None:
    """Forward kinematics of one arm configuration ``q (4,)`` into ``W, E (3,)`` and ``JW, JE (3, 4)``.

    The Jacobians are always filled (a few dozen flops): a flag would make numba compile the function once
    per literal value its callers pass, ~6 s each.
    """
    R = np.zeros((3, 3))
    R[0, 0] = R[1, 1] = R[2, 2] = 1.0
    Ri = np.empty((3, 3))
    Rn = np.empty((3, 3))
    t = np.zeros(3)
    a_now = np.empty((4, 3))
    p_now = np.empty((4, 3))
    for i in range(4):
        a = axes[i]
        p = points[i]
        # joint i's axis and a point on it, moved by joints 1..i-1
        for r in range(3):
            a_now[i, r] = R[r, 0] * a[0] + R[r, 1] * a[1] + R[r, 2] * a[2]
            p_now[i, r] = R[r, 0] * p[0] + R[r, 1] * p[1] + R[r, 2] * p[2] + t[r]
        if i == 3:
            for r in range(3):
                E[r] = R[r, 0] * E0[0] + R[r, 1] * E0[1] + R[r, 2] * E0[2] + t[r]
        # Rodrigues rotation about a, then about the line through p: x -> Ri x + (p - Ri p)
        c = math.cos(q[i])
        s = math.sin(q[i])
        x, y, z = a[0], a[1], a[2]
        Ri[0, 0], Ri[0, 1], Ri[0, 2] = c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s
        Ri[1, 0], Ri[1, 1], Ri[1, 2] = y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s
        Ri[2, 0], Ri[2, 1], Ri[2, 2] = z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)
        ti0 = p[0] - (Ri[0, 0] * p[0] + Ri[0, 1] * p[1] + Ri[0, 2] * p[2])
        ti1 = p[1] - (Ri[1, 0] * p[0] + Ri[1, 1] * p[1] + Ri[1, 2] * p[2])
        ti2 = p[2] - (Ri[2, 0] * p[0] + Ri[2, 1] * p[1] + Ri[2, 2] * p[2])
        for r in range(3):
            t[r] += R[r, 0] * ti0 + R[r, 1] * ti1 + R[r, 2] * ti2
        for r in range(3):
            for cc in range(3):
                Rn[r, cc] = R[r, 0] * Ri[0, cc] + R[r, 1] * Ri[1, cc] + R[r, 2] * Ri[2, cc]
        for r in range(3):  # element-wise: a slice assignment compiles numba's shape-error formatting
            for cc in range(3):
                R[r, cc] = Rn[r, cc]
    for r in range(3):
        W[r] = R[r, 0] * W0[0] + R[r, 1] * W0[1] + R[r, 2] * W0[2] + t[r]
    for i in range(4):
        dx = W[0] - p_now[i, 0]
        dy = W[1] - p_now[i, 1]
        dz = W[2] - p_now[i, 2]
        JW[0, i] = a_now[i, 1] * dz - a_now[i, 2] * dy
        JW[1, i] = a_now[i, 2] * dx - a_now[i, 0] * dz
        JW[2, i] = a_now[i, 0] * dy - a_now[i, 1] * dx
        if i < 3:
            ex = E[0] - p_now[i, 0]
            ey = E[1] - p_now[i, 1]
            ez = E[2] - p_now[i, 2]
            JE[0, i] = a_now[i, 1] * ez - a_now[i, 2] * ey
            JE[1, i] = a_now[i, 2] * ex - a_now[i, 0] * ez
            JE[2, i] = a_now[i, 0] * ey - a_now[i, 1] * ex
        else:
            JE[0, i] = 0.0
            JE[1, i] = 0.0
            JE[2, i] = 0.0
