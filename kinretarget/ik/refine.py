"""Numeric refinement for arms whose shoulder axes do not meet (talos, g1).

The closed form solves the nearest spherical idealisation; a refiner then moves the four real joints
until the wrist is on the target while the swivel angle stays the requested one. The task has four
equations for four joints: wrist position (3) and swivel (1, weighted by the elbow circle's radius so
that it is in metres and fades out at full stretch, where the swivel means nothing). Position comes
first: near the reach limit an offset shoulder cannot hold every swivel, and the wrist must still land.

Three phases, per sample:

1. Levenberg-Marquardt on the position alone, accepting only steps that lower the error (robust from a
   seed centimetres away);
2. prioritised damped least squares: the position step, plus a swivel step inside the position's
   one-dimensional null space, damped and capped on its own (it slides along the self-motion manifold
   towards the requested swivel, as far as the arm allows);
3. minimum-norm Newton steps on the position (quadratic convergence to the tolerance).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
import pinocchio as pin

from kinretarget.ik.geometry import screw_forward, screw_one
from kinretarget.ik.kernel import cache_twin, circle_basis, circle_basis_one, nearest_turn, wrap_one
from kinretarget.jit import njit, prange

if TYPE_CHECKING:
    from kinretarget.ik.chain import ArmChain

REACHED_TOL = 1e-6  # [m] phase-1 error below which the target counts as reached (and phases 2-3 run)
SWIVEL_ITERATIONS = 60  # phase 2 steps at most
POLISH_ITERATIONS = 12  # phase 3 steps at most
SWIVEL_STEP_TOL = 1e-9  # [rad] a swivel step below this has settled
SWIVEL_DAMPING = 1e-3  # [m] damping of the null-space swivel step
SWIVEL_MAX_STEP = 0.1  # [rad] largest null-space swivel step per iteration
PARALLEL_MIN = 256  # samples from which the compiled loop spreads over the cores
RefineResult = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


class Refiner(Protocol):
    """Moves analytic joint values ``q0 (N, 4)`` until the wrist reaches ``target (N, 3)`` at swivel ``psi (N,)``."""

    def refine(self, arm: ArmChain, q0: np.ndarray, target: np.ndarray, psi: np.ndarray) -> RefineResult:
        """Returns ``(q, elbow, wrist, iterations, error [m], converged)``, one row per sample."""
        ...


def swivel_frame(arm: ArmChain, wrist: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The shoulder centre and the swivel reference directions ``e1, e2 (N, 3)`` for wrists ``(N, 3)``."""
    S = arm.shoulder
    v = wrist - S
    n = v / np.linalg.norm(v, axis=1, keepdims=True)
    e1, e2 = circle_basis(n)
    return S, e1, e2


def swivel_about(arm: ArmChain, elbow: np.ndarray, wrist: np.ndarray) -> np.ndarray:
    """Swivel angles [rad] of elbow points ``(N, 3)`` about the lines from ``arm.shoulder`` to ``wrist (N, 3)``."""
    return swivel_angles(np.broadcast_to(arm.shoulder, wrist.shape), elbow, wrist)


def swivel_angles(p_shoulder: np.ndarray, p_elbow: np.ndarray, p_wrist: np.ndarray) -> np.ndarray:
    """Swivel angles [rad] of elbows about their shoulder-to-wrist lines, by the IK's convention.

    ``0`` is the lowest elbow (the circle direction nearest -z), increasing right-handedly about the
    shoulder-to-wrist direction; points in any frame whose z is up (a robot's world, a person's body frame).

    Args:
        p_shoulder, p_elbow, p_wrist: points ``(N, 3)`` [m].
    """
    v = p_wrist - p_shoulder
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    n = v / np.where(norm > 0.0, norm, 1.0)
    e1, e2 = circle_basis(np.ascontiguousarray(n))
    rel = p_elbow - p_shoulder
    result: np.ndarray = np.arctan2(np.einsum("ij,ij->i", rel, e2), np.einsum("ij,ij->i", rel, e1))
    return result


@njit(cache=True)
def task_rows(
    W: np.ndarray,
    E: np.ndarray,
    JW: np.ndarray,
    JE: np.ndarray,
    target: np.ndarray,
    psi: float,
    S: np.ndarray,
    e1: np.ndarray,
    e2: np.ndarray,
    r: np.ndarray,
    J: np.ndarray,
) -> None:
    """Fill the 4-row residual ``r`` and Jacobian ``J (4, 4)``: position, then radius-weighted swivel."""
    x = (E[0] - S[0]) * e1[0] + (E[1] - S[1]) * e1[1] + (E[2] - S[2]) * e1[2]
    y = (E[0] - S[0]) * e2[0] + (E[1] - S[1]) * e2[1] + (E[2] - S[2]) * e2[2]
    radius = math.sqrt(x * x + y * y)
    dpsi = math.atan2(y, x) - psi
    dpsi = dpsi - 2.0 * math.pi * math.floor((dpsi + math.pi) / (2.0 * math.pi))
    safe = max(radius, 1e-12)
    for k in range(3):
        r[k] = W[k] - target[k]
    r[3] = radius * dpsi
    for j in range(4):
        for k in range(3):
            J[k, j] = JW[k, j]
        dx = e1[0] * JE[0, j] + e1[1] * JE[1, j] + e1[2] * JE[2, j]
        dy = e2[0] * JE[0, j] + e2[1] * JE[1, j] + e2[2] * JE[2, j]
        J[3, j] = (x * dy - y * dx) / safe  # radius * d(psi)/dq


@njit(cache=True)
def _inv3(A: np.ndarray, out: np.ndarray) -> None:
    """Inverse of a symmetric positive-definite 3x3 matrix (adjugate over determinant)."""
    a, b, c = A[0, 0], A[0, 1], A[0, 2]
    d, e, f = A[1, 0], A[1, 1], A[1, 2]
    g, h, i = A[2, 0], A[2, 1], A[2, 2]
    c0, c1, c2 = e * i - f * h, f * g - d * i, d * h - e * g
    inv = 1.0 / (a * c0 + b * c1 + c * c2)
    out[0, 0], out[0, 1], out[0, 2] = c0 * inv, (c * h - b * i) * inv, (b * f - c * e) * inv
    out[1, 0], out[1, 1], out[1, 2] = c1 * inv, (a * i - c * g) * inv, (c * d - a * f) * inv
    out[2, 0], out[2, 1], out[2, 2] = c2 * inv, (b * g - a * h) * inv, (a * e - b * d) * inv


@njit(cache=True)
def _damped_pinv(J: np.ndarray, lam: float, P: np.ndarray) -> None:
    """Damped pseudo-inverse of the position rows into ``P (4, 3)``: ``Jp^T (Jp Jp^T + lam I)^-1``."""
    A = np.empty((3, 3))
    Ai = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            s = 0.0
            for j in range(4):
                s += J[a, j] * J[b, j]
            A[a, b] = s + (lam if a == b else 0.0)
    _inv3(A, Ai)
    for j in range(4):
        for b in range(3):
            P[j, b] = J[0, j] * Ai[0, b] + J[1, j] * Ai[1, b] + J[2, j] * Ai[2, b]


@njit(cache=True)
def _position_step(r: np.ndarray, J: np.ndarray, lam: float, dq: np.ndarray) -> None:
    """Minimum-norm damped step on the position rows: ``dq = -Jp^T (Jp Jp^T + lam I)^-1 rp``."""
    P = np.empty((4, 3))
    _damped_pinv(J, lam, P)
    for j in range(4):
        dq[j] = -(P[j, 0] * r[0] + P[j, 1] * r[1] + P[j, 2] * r[2])


@njit(cache=True)
def prioritised_step(r: np.ndarray, J: np.ndarray, damping: float, max_step: float, dq: np.ndarray) -> None:
    """Position step, plus the swivel step inside the position's null space (damped and capped on its own)."""
    P = np.empty((4, 3))
    _damped_pinv(J, damping * damping, P)
    dq_p = np.empty(4)
    for j in range(4):
        dq_p[j] = -(P[j, 0] * r[0] + P[j, 1] * r[1] + P[j, 2] * r[2])
    jn = np.empty(4)  # swivel row restricted to the null space: js (I - P Jp)
    for j in range(4):
        s = J[3, j]
        for i in range(4):
            s -= J[3, i] * (P[i, 0] * J[0, j] + P[i, 1] * J[1, j] + P[i, 2] * J[2, j])
        jn[j] = s
    rs = r[3]
    for j in range(4):
        rs += J[3, j] * dq_p[j]
    denom = SWIVEL_DAMPING * SWIVEL_DAMPING
    for j in range(4):
        denom += jn[j] * jn[j]
    big_s = 0.0
    big_p = 0.0
    for j in range(4):
        big_s = max(big_s, abs(jn[j] * rs / denom))
        big_p = max(big_p, abs(dq_p[j]))
    fs = min(1.0, SWIVEL_MAX_STEP / max(big_s, 1e-300))
    fp = min(1.0, max_step / max(big_p, 1e-300))
    for j in range(4):
        dq[j] = dq_p[j] * fp - jn[j] * (rs / denom) * fs


@njit(cache=True)
def _refine_one(
    axes: np.ndarray,
    points: np.ndarray,
    E0: np.ndarray,
    W0: np.ndarray,
    S: np.ndarray,
    q: np.ndarray,
    target: np.ndarray,
    psi: float,
    e1: np.ndarray,
    e2: np.ndarray,
    tol: float,
    max_iterations: int,
    damping: float,
    max_step: float,
) -> int:
    """The three phases for one sample, ``q`` in place; returns the iterations used."""
    W = np.empty(3)
    E = np.empty(3)
    JW = np.empty((3, 4))
    JE = np.empty((3, 4))
    r = np.empty(4)
    J = np.empty((4, 4))
    dq = np.empty(4)
    q_try = np.empty(4)
    it = 0
    # phase 1: Levenberg-Marquardt on the position, accepting only improving steps
    screw_one(axes, points, E0, W0, q, W, E, JW, JE)
    task_rows(W, E, JW, JE, target, psi, S, e1, e2, r, J)
    cost = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    lam = 1e-4
    for _ in range(max_iterations):
        if cost <= tol * tol:
            break
        _position_step(r, J, lam, dq)
        for j in range(4):
            q_try[j] = q[j] + dq[j]
        screw_one(axes, points, E0, W0, q_try, W, E, JW, JE)
        c_try = (W[0] - target[0]) ** 2 + (W[1] - target[1]) ** 2 + (W[2] - target[2]) ** 2
        it += 1
        if c_try < cost:
            for j in range(4):
                q[j] = q_try[j]
            screw_one(axes, points, E0, W0, q, W, E, JW, JE)
            task_rows(W, E, JW, JE, target, psi, S, e1, e2, r, J)
            cost = c_try
            lam = max(lam / 4.0, 1e-12)
        else:
            lam *= 8.0
    if math.sqrt(cost) >= REACHED_TOL:
        return it  # out of reach, or stuck: the arm rests at its closest point
    # phase 2: slide towards the swivel along the self-motion manifold, holding the position
    for _ in range(SWIVEL_ITERATIONS):
        screw_one(axes, points, E0, W0, q, W, E, JW, JE)
        task_rows(W, E, JW, JE, target, psi, S, e1, e2, r, J)
        prioritised_step(r, J, damping, max_step, dq)
        err = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
        big = max(abs(dq[0]), abs(dq[1]), abs(dq[2]), abs(dq[3]))
        if err < tol and big < SWIVEL_STEP_TOL:
            break
        for j in range(4):
            q[j] += dq[j]
        it += 1
    # phase 3: minimum-norm Newton steps on the position
    for _ in range(POLISH_ITERATIONS):
        screw_one(axes, points, E0, W0, q, W, E, JW, JE)
        task_rows(W, E, JW, JE, target, psi, S, e1, e2, r, J)
        if math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]) < tol:
            break
        _position_step(r, J, damping * damping, dq)
        big = max(abs(dq[0]), abs(dq[1]), abs(dq[2]), abs(dq[3]))
        f = min(1.0, max_step / max(big, 1e-300))
        for j in range(4):
            q[j] += dq[j] * f
        it += 1
    return it


def _refine_loop(
    axes: np.ndarray,
    points: np.ndarray,
    E0: np.ndarray,
    W0: np.ndarray,
    S: np.ndarray,
    q: np.ndarray,
    target: np.ndarray,
    psi: np.ndarray,
    e1: np.ndarray,
    e2: np.ndarray,
    tol: float,
    max_iterations: int,
    damping: float,
    max_step: float,
    iterations: np.ndarray,
) -> None:
    for n in prange(q.shape[0]):
        iterations[n] = _refine_one(
            axes, points, E0, W0, S, q[n], target[n], psi[n], e1[n], e2[n], tol, max_iterations, damping, max_step
        )


_refine_serial = njit(cache=True)(_refine_loop)
_refine_parallel = njit(cache=True, parallel=True)(cache_twin(_refine_loop, "_parallel"))  # own cache files


@dataclass(frozen=True)
class DampedLeastSquares:
    """The three-phase damped least squares of the module docstring, compiled, on the arm's screw model.

    The screw model is the arm's Pinocchio kinematics (axes and points read from Pinocchio once, with
    the rest of the body at the reference posture); the tests check it against Pinocchio's forward
    kinematics.

    Attributes:
        tol: wrist position tolerance [m].
        max_iterations: Levenberg-Marquardt iterations at most (phase 1).
        damping: damping of the prioritised and Newton steps [m].
        max_step: largest joint step of the position part per iteration [rad].
    """

    tol: float = 1e-10
    max_iterations: int = 60
    damping: float = 1e-6
    max_step: float = 0.3

    def refine(self, arm: ArmChain, q0: np.ndarray, target: np.ndarray, psi: np.ndarray) -> RefineResult:
        q = np.array(q0, dtype=float)
        target = np.ascontiguousarray(target, dtype=float)
        N = q.shape[0]
        S, e1, e2 = swivel_frame(arm, target)
        axes, points, E0, W0 = arm.geometry.arrays
        iterations = np.zeros(N, dtype=np.int32)
        loop = _refine_parallel if N >= PARALLEL_MIN else _refine_serial
        loop(
            axes, points, E0, W0, np.ascontiguousarray(S, dtype=float), q, target,
            np.ascontiguousarray(psi, dtype=float), e1, e2, self.tol, self.max_iterations, self.damping,
            self.max_step, iterations,
        )  # fmt: skip
        wrist, elbow, _, _ = screw_forward(arm.geometry, q)
        error = np.linalg.norm(wrist - target, axis=1)
        return q, elbow, wrist, iterations, error, error < max(self.tol, 1e-9)


#: The refiner the IK uses when none is given (``Arm.solve(refiner=None)``, pose selection, grids).
DEFAULT_REFINER = DampedLeastSquares()


@dataclass(frozen=True)
class PinocchioDampedLeastSquares:
    """Phases 2 and 3 of the same refinement, one sample at a time, on Pinocchio's own Jacobians.

    Slower than :class:`DampedLeastSquares`; it is the reference implementation (the tests check that
    both agree) and serves models whose arm kinematics the screw model cannot express. It starts from
    the closed form's seed without phase 1's safeguards, so use it on seeds that are already close.

    Attributes:
        tol: wrist position tolerance [m].
        max_iterations: iteration cap.
        damping: damping [m].
        max_step: largest joint step per iteration [rad].
    """

    tol: float = 1e-10
    max_iterations: int = 60
    damping: float = 1e-6
    max_step: float = 0.3

    def refine(self, arm: ArmChain, q0: np.ndarray, target: np.ndarray, psi: np.ndarray) -> RefineResult:
        model = arm.model
        data = model.createData()
        N = q0.shape[0]
        S, e1, e2 = swivel_frame(arm, target)
        q_out = np.array(q0, dtype=float)
        elbow = np.zeros((N, 3))
        wrist = np.zeros((N, 3))
        iterations = np.zeros(N, dtype=np.int32)
        error = np.zeros(N)
        q = arm.q_reference.copy()
        parent = arm.elbow_parent
        p_local = arm.p_parent_elbow
        r = np.empty(4)
        J = np.empty((4, 4))
        dq = np.empty(4)
        for i in range(N):
            q[arm.q_index] = q_out[i]
            for it in range(self.max_iterations + 1):
                pin.computeJointJacobians(model, data, q)
                pin.updateFramePlacements(model, data)
                W = data.oMf[arm.wrist_frame_id].translation
                E = data.oMi[parent].act(p_local)
                JW = pin.getFrameJacobian(model, data, arm.wrist_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                Jp = pin.getJointJacobian(model, data, parent, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                offset = E - data.oMi[parent].translation
                JE = Jp[:3] - np.cross(offset, Jp[3:].T).T  # shift the reference point to the elbow
                task_rows(
                    W, E, np.ascontiguousarray(JW[:3, arm.v_index]), np.ascontiguousarray(JE[:, arm.v_index]),
                    target[i], float(psi[i]), S, e1[i], e2[i], r, J,
                )  # fmt: skip
                error[i] = float(np.linalg.norm(r[:3]))
                prioritised_step(r, J, self.damping, self.max_step, dq)
                if (error[i] < self.tol and np.max(np.abs(dq)) < SWIVEL_STEP_TOL) or it == self.max_iterations:
                    break
                q[arm.q_index] += dq
                iterations[i] += 1
            q_out[i] = q[arm.q_index]
            elbow[i] = data.oMi[parent].act(p_local)
            wrist[i] = data.oMf[arm.wrist_frame_id].translation
        return q_out, elbow, wrist, iterations, error, error < max(self.tol, 1e-9)


@njit(cache=True)
def _swivel_basis(S: np.ndarray, p: np.ndarray, e1: np.ndarray, e2: np.ndarray) -> None:
    """The swivel reference directions ``e1, e2`` for the line from ``S`` to ``p`` (in place)."""
    v0, v1, v2 = p[0] - S[0], p[1] - S[1], p[2] - S[2]
    d = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    a, b = circle_basis_one((v0 / d, v1 / d, v2 / d))
    e1[0], e1[1], e1[2] = a
    e2[0], e2[1], e2[2] = b


@njit(cache=True)
def track_one(
    axes: np.ndarray,
    points: np.ndarray,
    E0: np.ndarray,
    W0: np.ndarray,
    S: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    q_previous: np.ndarray,
    target: np.ndarray,
    psi: float,
    keep_previous_swivel: bool,
    tol: float,
    max_iterations: int,
    damping: float,
    max_step: float,
    q: np.ndarray,
    elbow: np.ndarray,
    wrist: np.ndarray,
) -> tuple[int, float, float, float, bool]:
    """One offset-arm target refined from the previous pose, all compiled (the tracking fast path).

    The swivel is ``psi``, or with ``keep_previous_swivel`` that of the previous real elbow about the new
    shoulder-to-target line. ``q``, ``elbow`` and ``wrist`` are filled in place; joint values are shifted
    by 2 pi into their limits where possible, to the turn nearest the previous value.

    Returns:
        Iterations used, the wrist error [m], the swivel asked for and the swivel reached [rad], and
        whether every joint is inside its limits.
    """
    e1 = np.empty(3)
    e2 = np.empty(3)
    JW = np.empty((3, 4))
    JE = np.empty((3, 4))
    _swivel_basis(S, target, e1, e2)
    for j in range(4):
        q[j] = q_previous[j]
    if keep_previous_swivel:
        screw_one(axes, points, E0, W0, q, wrist, elbow, JW, JE)
        x = (elbow[0] - S[0]) * e1[0] + (elbow[1] - S[1]) * e1[1] + (elbow[2] - S[2]) * e1[2]
        y = (elbow[0] - S[0]) * e2[0] + (elbow[1] - S[1]) * e2[1] + (elbow[2] - S[2]) * e2[2]
        psi = math.atan2(y, x)
    it = _refine_one(axes, points, E0, W0, S, q, target, psi, e1, e2, tol, max_iterations, damping, max_step)
    inside = True
    for j in range(4):
        q[j], ok = wrap_one(q[j], lower[j], upper[j])
        if ok:
            q[j] = nearest_turn(q[j], q_previous[j], lower[j], upper[j])
        inside = inside and ok
    screw_one(axes, points, E0, W0, q, wrist, elbow, JW, JE)
    err = math.sqrt((wrist[0] - target[0]) ** 2 + (wrist[1] - target[1]) ** 2 + (wrist[2] - target[2]) ** 2)
    _swivel_basis(S, wrist, e1, e2)
    x = (elbow[0] - S[0]) * e1[0] + (elbow[1] - S[1]) * e1[1] + (elbow[2] - S[2]) * e1[2]
    y = (elbow[0] - S[0]) * e2[0] + (elbow[1] - S[1]) * e2[1] + (elbow[2] - S[2]) * e2[2]
    return it, err, psi, math.atan2(y, x), inside
