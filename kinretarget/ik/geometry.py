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

import numpy as np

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

    def idealised(self) -> ArmGeometry:
        """The nearest spherical idealisation: the same arm with every shoulder axis moved through ``S``."""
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
