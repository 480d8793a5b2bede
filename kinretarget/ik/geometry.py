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
from typing import NamedTuple

import numpy as np

from kinretarget.ik.layout import (
    _A1,
    _A2,
    _A3,
    _A4,
    _A12,
    _AXES,
    _E,
    _HI,
    _LO,
    _P3,
    _PTS,
    _QN,
    _S,
    _SPHI,
    _W,
    _WP,
    _WQ,
    N_CONSTANTS,
)
from kinretarget.jit import njit

__all__ = ["ArmGeometry", "ScrewForward", "screw_forward", "screw_one"]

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
    def packed(self) -> np.ndarray:
        """The constants as the one flat array every compiled kernel reads (:mod:`kinretarget.ik.layout`)."""
        C = np.zeros(N_CONSTANTS)
        a1, a2, a3, a4 = (np.asarray(a) for a in self.axes)
        wp = np.asarray(self.wp)
        C[_S : _S + 3] = self.S
        C[_A1 : _A1 + 3] = a1
        C[_A2 : _A2 + 3] = a2
        C[_A3 : _A3 + 3] = a3
        C[_A4 : _A4 + 3] = a4
        C[_E : _E + 3] = self.E
        C[_WP : _WP + 3] = wp
        C[_WQ : _WQ + 3] = np.cross(a4, wp)
        C[_P3 : _P3 + 3] = self.p3
        C[_A12 : _A12 + 3] = np.cross(a1, a2)
        C[_LO : _LO + 4] = self.lower
        C[_HI : _HI + 4] = self.upper
        C[_QN : _QN + 4] = self.q_neutral
        c12 = float(a1 @ a2)
        # the scalars _L1 ... _SPHI, in their order
        C[_SPHI - 12 : _SPHI + 1] = [
            self.l1,
            self.l2,
            self.h,
            self.rho,
            self.phi0,
            self.d_min,
            self.d_max,
            c12,
            1.0 / (1.0 - c12 * c12),
            float(a2 @ a3),
            1.0 if abs(self.h) > 1e-12 else 0.0,
            math.cos(self.phi0),
            math.sin(self.phi0),
        ]
        C[_PTS : _PTS + 12] = np.ravel(self.points)
        C[_W : _W + 3] = self.W
        return C

    @cached_property
    def q_neutral_array(self) -> np.ndarray:
        """:attr:`q_neutral` as a ``(4,)`` array (a view of :attr:`packed`), the kernels' default reference."""
        return self.packed[_QN : _QN + 4]

    def idealised(self) -> ArmGeometry:
        """The nearest spherical idealisation: the same arm with every shoulder axis moved through ``S``."""
        return self._idealised

    @cached_property
    def _idealised(self) -> ArmGeometry:
        # built once: the offset fixed point solves on it six times per batch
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


class ScrewForward(NamedTuple):
    """Forward kinematics of a batch: ``wrist``, ``elbow (N, 3)`` [m] and, when asked, their positional
    Jacobians ``J_wrist``, ``J_elbow (N, 3, 4)`` [m/rad] (else ``None``)."""

    wrist: np.ndarray
    elbow: np.ndarray
    J_wrist: np.ndarray | None
    J_elbow: np.ndarray | None


def screw_forward(g: ArmGeometry, q: np.ndarray, *, jacobian: bool = False) -> ScrewForward:
    """Exact forward kinematics of the arm chain by products of exponentials (compiled loop).

    Uses the true joint axes (not the spherical idealisation), so it equals Pinocchio's forward
    kinematics with the other joints at the reference posture (the tests check this).

    Args:
        g: arm geometry.
        q: arm joint values, ``(N, 4)`` [rad].
        jacobian: also return the positional Jacobians.
    """
    N = q.shape[0]
    W = np.empty((N, 3))
    E = np.empty((N, 3))
    JW = np.zeros((N, 3, 4))
    JE = np.zeros((N, 3, 4))
    _screw_loop(g.packed, np.ascontiguousarray(q, dtype=float), W, E, JW, JE)
    if not jacobian:
        return ScrewForward(W, E, None, None)
    return ScrewForward(W, E, JW, JE)


@njit(cache=True)
def _screw_loop(C: np.ndarray, q: np.ndarray, W: np.ndarray, E: np.ndarray, JW: np.ndarray, JE: np.ndarray) -> None:
    for n in range(q.shape[0]):
        screw_one(C, q[n], W[n], E[n], JW[n], JE[n])


@njit(cache=True)
def screw_one(C: np.ndarray, q: np.ndarray, W: np.ndarray, E: np.ndarray, JW: np.ndarray, JE: np.ndarray) -> None:
    """Forward kinematics of one arm configuration ``q (4,)`` into ``W, E (3,)`` and ``JW, JE (3, 4)``.

    ``C`` is the packed chain array (axes, points, elbow and wrist points). The Jacobians are always filled
    (a few dozen flops): a flag would make numba compile the function once per literal value its callers
    pass, ~6 s each.
    """
    R = np.zeros((3, 3))
    R[0, 0] = R[1, 1] = R[2, 2] = 1.0
    Ri = np.empty((3, 3))
    Rn = np.empty((3, 3))
    t = np.zeros(3)
    a_now = np.empty((4, 3))
    p_now = np.empty((4, 3))
    for i in range(4):
        ia, ip = _AXES + 3 * i, _PTS + 3 * i
        x, y, z = C[ia], C[ia + 1], C[ia + 2]  # joint i's axis
        p0, p1, p2 = C[ip], C[ip + 1], C[ip + 2]  # and a point on it
        # both moved by joints 1..i-1
        for r in range(3):
            a_now[i, r] = R[r, 0] * x + R[r, 1] * y + R[r, 2] * z
            p_now[i, r] = R[r, 0] * p0 + R[r, 1] * p1 + R[r, 2] * p2 + t[r]
        if i == 3:
            for r in range(3):
                E[r] = R[r, 0] * C[_E] + R[r, 1] * C[_E + 1] + R[r, 2] * C[_E + 2] + t[r]
        # Rodrigues rotation about the axis, then about the line through the point: x -> Ri x + (p - Ri p)
        c = math.cos(q[i])
        s = math.sin(q[i])
        Ri[0, 0], Ri[0, 1], Ri[0, 2] = c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s
        Ri[1, 0], Ri[1, 1], Ri[1, 2] = y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s
        Ri[2, 0], Ri[2, 1], Ri[2, 2] = z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)
        ti0 = p0 - (Ri[0, 0] * p0 + Ri[0, 1] * p1 + Ri[0, 2] * p2)
        ti1 = p1 - (Ri[1, 0] * p0 + Ri[1, 1] * p1 + Ri[1, 2] * p2)
        ti2 = p2 - (Ri[2, 0] * p0 + Ri[2, 1] * p1 + Ri[2, 2] * p2)
        for r in range(3):
            t[r] += R[r, 0] * ti0 + R[r, 1] * ti1 + R[r, 2] * ti2
        for r in range(3):
            for cc in range(3):
                Rn[r, cc] = R[r, 0] * Ri[0, cc] + R[r, 1] * Ri[1, cc] + R[r, 2] * Ri[2, cc]
        for r in range(3):  # element-wise: a slice assignment compiles numba's shape-error formatting
            for cc in range(3):
                R[r, cc] = Rn[r, cc]
    for r in range(3):
        W[r] = R[r, 0] * C[_W] + R[r, 1] * C[_W + 1] + R[r, 2] * C[_W + 2] + t[r]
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
