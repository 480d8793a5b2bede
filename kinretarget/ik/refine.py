"""Numeric refinement for arms whose shoulder axes do not meet (talos, g1).

The closed form solves the nearest spherical idealisation; a refiner then moves the four real joints
until the wrist is on the target while the swivel angle stays the requested one. The task has exactly
four equations for four joints: wrist position (3) and swivel (1, weighted by the circle radius so that
it is in metres and fades out at full stretch, where the swivel means nothing).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
import pinocchio as pin

from kinretarget.ik.geometry import screw_forward
from kinretarget.ik.kernel import circle_basis

if TYPE_CHECKING:
    from kinretarget.arms import Arm

REACHED_TOL = 1e-6  # [m] phase-1 error below which the target counts as reached
SWIVEL_ITERATIONS = 60  # null-space steps towards the requested swivel
POLISH_ITERATIONS = 12
SWIVEL_STEP_TOL = 1e-9
SWIVEL_DAMPING = 1e-3  # [m] damping of the null-space swivel step
SWIVEL_MAX_STEP = (
    0.05  # [rad] largest null-space swivel step per iteration  # [rad] joint step below which the swivel has settled
)
RefineResult = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


class Refiner(Protocol):
    """Moves analytic joint values ``q0 (N, 4)`` until the wrist reaches ``target (N, 3)`` at swivel ``psi (N,)``."""

    def refine(self, arm: Arm, q0: np.ndarray, target: np.ndarray, psi: np.ndarray) -> RefineResult:
        """Returns ``(q, elbow, wrist, iterations, error [m], converged)``, one row per sample."""
        ...


def _swivel_frame(arm: Arm, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    S = arm.shoulder
    v = target - S
    n = v / np.linalg.norm(v, axis=1, keepdims=True)
    e1, e2 = circle_basis(n)
    return S, e1, e2


def swivel_about(arm: Arm, elbow: np.ndarray, wrist: np.ndarray) -> np.ndarray:
    """Swivel angles [rad] of elbow points ``(N, 3)`` about the lines from ``arm.shoulder`` to ``wrist (N, 3)``."""
    S, e1, e2 = _swivel_frame(arm, wrist)
    rel = elbow - S
    result: np.ndarray = np.arctan2(np.einsum("ij,ij->i", rel, e2), np.einsum("ij,ij->i", rel, e1))
    return result


def _residual_rows(
    W: np.ndarray,
    E: np.ndarray,
    JW: np.ndarray,
    JE: np.ndarray,
    target: np.ndarray,
    psi: np.ndarray,
    S: np.ndarray,
    e1: np.ndarray,
    e2: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Stack the 4-row residual and Jacobian (position; radius-weighted swivel)."""
    rel = E - S
    x = np.einsum("ij,ij->i", rel, e1)
    y = np.einsum("ij,ij->i", rel, e2)
    radius = np.sqrt(x * x + y * y)
    dpsi = np.arctan2(y, x) - psi
    dpsi = (dpsi + np.pi) % (2.0 * np.pi) - np.pi
    dx = np.einsum("ij,ijk->ik", e1, JE)
    dy = np.einsum("ij,ijk->ik", e2, JE)
    safe = np.maximum(radius, 1e-12)[:, None]
    row = (x[:, None] * dy - y[:, None] * dx) / safe  # radius * d(psi)/dq
    r = np.concatenate([W - target, (radius * dpsi)[:, None]], axis=1)
    J = np.concatenate([JW, row[:, None, :]], axis=1)
    return r, J


def _step(r: np.ndarray, J: np.ndarray, damping: float, max_step: float) -> np.ndarray:
    """Prioritised damped least squares: the wrist position first, the swivel in its null space.

    With four joints and three position equations the null space is one-dimensional, so the swivel is
    kept exactly where the real arm can keep it and as near as possible where it cannot (near the reach
    limits an offset shoulder cannot hold every swivel), without ever spoiling the position.
    """
    Jp = J[:, :3, :]
    js = J[:, 3, :]
    JpT = np.swapaxes(Jp, 1, 2)
    A = Jp @ JpT + damping**2 * np.eye(3)
    Jp_pinv = JpT @ np.linalg.inv(A)  # (N, 4, 3)
    dq_p = -(Jp_pinv @ r[:, :3, None])[:, :, 0]
    Nmat = np.eye(J.shape[2]) - Jp_pinv @ Jp
    jn = (js[:, None, :] @ Nmat)[:, 0, :]  # swivel row restricted to the null space
    rs = r[:, 3] + np.einsum("ij,ij->i", js, dq_p)
    # the swivel step is damped and capped on its own: where the null space barely moves the swivel
    # (near full stretch) it must not swamp the position step
    denom = np.einsum("ij,ij->i", jn, jn) + SWIVEL_DAMPING**2
    dq_s = -jn * (rs / denom)[:, None]
    big_s = np.max(np.abs(dq_s), axis=1, keepdims=True)
    dq_s *= np.minimum(1.0, SWIVEL_MAX_STEP / np.maximum(big_s, 1e-300))
    big = np.max(np.abs(dq_p), axis=1, keepdims=True)
    dq_p *= np.minimum(1.0, max_step / np.maximum(big, 1e-300))
    return dq_p + dq_s


ResidualFn = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def _lm_position(residual: ResidualFn, q: np.ndarray, iterations: np.ndarray, max_iter: int, tol: float) -> np.ndarray:
    """Levenberg-Marquardt on the wrist position only, in place; accepts only steps that lower the error.

    Returns:
        The final position error per sample [m].
    """
    all_cost = np.zeros(q.shape[0])
    active = np.arange(q.shape[0])
    lam = np.full(q.shape[0], 1e-4)
    r, J = residual(active, q)
    cost = np.sum(r[:, :3] ** 2, axis=1)
    all_cost[active] = cost
    for _ in range(max_iter):
        keep = cost > tol * tol
        active, r, J, cost = active[keep], r[keep], J[keep], cost[keep]
        if active.size == 0:
            break
        Jp = J[:, :3, :]
        JpT = np.swapaxes(Jp, 1, 2)
        # minimum-norm damped step: (J^T J + lam I)^-1 J^T r == J^T (J J^T + lam I)^-1 r
        dq = -(JpT @ np.linalg.solve(Jp @ JpT + lam[active, None, None] * np.eye(3), r[:, :3, None]))[:, :, 0]
        q_try = q[active] + dq
        r_try, J_try = residual(active, q_try)
        cost_try = np.sum(r_try[:, :3] ** 2, axis=1)
        better = cost_try < cost
        q[active[better]] = q_try[better]
        r[better], J[better], cost[better] = r_try[better], J_try[better], cost_try[better]
        lam[active] = np.where(better, np.maximum(lam[active] / 4.0, 1e-12), lam[active] * 8.0)
        all_cost[active] = cost
        iterations[active] += 1
    result: np.ndarray = np.sqrt(all_cost)
    return result


def _newton_position(
    residual: ResidualFn,
    q: np.ndarray,
    active: np.ndarray,
    iterations: np.ndarray,
    max_iter: int,
    tol: float,
    damping: float,
    max_step: float,
) -> None:
    """Minimum-norm Newton steps on the wrist position of the ``active`` samples, in place."""
    for _ in range(max_iter):
        r, J = residual(active, q[active])
        keep = np.linalg.norm(r[:, :3], axis=1) >= tol
        active, r, J = active[keep], r[keep], J[keep]
        if active.size == 0:
            return
        Jp = J[:, :3, :]
        JpT = np.swapaxes(Jp, 1, 2)
        dq = -(JpT @ np.linalg.solve(Jp @ JpT + damping**2 * np.eye(3), r[:, :3, None]))[:, :, 0]
        big = np.max(np.abs(dq), axis=1, keepdims=True)
        q[active] += dq * np.minimum(1.0, max_step / np.maximum(big, 1e-300))
        iterations[active] += 1


@dataclass(frozen=True)
class DampedLeastSquares:
    """Batched damped least squares (Levenberg-Marquardt) on the arm's exact screw model.

    The screw model is the arm's Pinocchio kinematics (axes and points read from Pinocchio once, with
    the rest of the body at the reference posture); the tests check it against Pinocchio's forward
    kinematics. All samples iterate together in numpy.

    Attributes:
        tol: wrist position tolerance [m].
        max_iterations: iteration cap; samples still above ``tol`` are flagged not converged.
        damping: Levenberg-Marquardt damping [m].
        max_step: largest joint step per iteration [rad].
    """

    tol: float = 1e-10
    max_iterations: int = 60
    damping: float = 1e-6
    max_step: float = 0.3

    def refine(self, arm: Arm, q0: np.ndarray, target: np.ndarray, psi: np.ndarray) -> RefineResult:
        q = np.array(q0, dtype=float)
        N = q.shape[0]
        S, e1, e2 = _swivel_frame(arm, target)
        iterations = np.zeros(N, dtype=np.int32)

        def residual(idx: np.ndarray, qa: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            W, E, JW, JE = screw_forward(arm.geometry, qa, jacobian=True)
            assert JW is not None and JE is not None  # jacobian=True returns them
            return _residual_rows(W, E, JW, JE, target[idx], psi[idx], S, e1[idx], e2[idx])

        # phase 1: any exact wrist position, by Levenberg-Marquardt with adaptive damping on the
        # position alone (a requested swivel may be impossible near the reach limit of an offset arm)
        err1 = _lm_position(residual, q, iterations, self.max_iterations, self.tol)
        # phase 2: slide along the self-motion manifold towards the swivel, holding the position;
        # only where phase 1 reached the target (elsewhere the arm rests at its closest point)
        reached = np.flatnonzero(err1 < REACHED_TOL)
        active = reached
        for _ in range(SWIVEL_ITERATIONS):
            r, J = residual(active, q[active])
            dq = _step(r, J, self.damping, self.max_step)
            err = np.linalg.norm(r[:, :3], axis=1)
            done = (err < self.tol) & (np.max(np.abs(dq), axis=1) < SWIVEL_STEP_TOL)
            active, dq = active[~done], dq[~done]
            if active.size == 0:
                break
            q[active] += dq
            iterations[active] += 1
        # phase 3: position-only minimum-norm Newton steps; quadratic from phase 2's result
        _newton_position(residual, q, reached, iterations, POLISH_ITERATIONS, self.tol, self.damping, self.max_step)
        wrist, elbow, _, _ = screw_forward(arm.geometry, q)
        error = np.linalg.norm(wrist - target, axis=1)
        return q, elbow, wrist, iterations, error, error < max(self.tol, 1e-9)


@dataclass(frozen=True)
class PinocchioDampedLeastSquares:
    """The same damped least squares, one sample at a time, on Pinocchio's own Jacobians.

    Slower than :class:`DampedLeastSquares`; it exists as the reference implementation and for models
    whose arm kinematics the screw model cannot express (joints between the arm joints that move).

    Attributes:
        tol: wrist position tolerance [m].
        max_iterations: iteration cap.
        damping: Levenberg-Marquardt damping [m].
        max_step: largest joint step per iteration [rad].
    """

    tol: float = 1e-10
    max_iterations: int = 60
    damping: float = 1e-6
    max_step: float = 0.3

    def refine(self, arm: Arm, q0: np.ndarray, target: np.ndarray, psi: np.ndarray) -> RefineResult:
        model = arm.model
        data = model.createData()
        N = q0.shape[0]
        S, e1, e2 = _swivel_frame(arm, target)
        q_out = np.array(q0, dtype=float)
        elbow = np.zeros((N, 3))
        wrist = np.zeros((N, 3))
        iterations = np.zeros(N, dtype=np.int32)
        error = np.zeros(N)
        q = arm.q_reference.copy()
        parent = arm._elbow_parent
        p_local = arm._p_parent_elbow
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
                r, J = _residual_rows(
                    W[None],
                    E[None],
                    JW[:3, arm.v_index][None],
                    JE[:, arm.v_index][None],
                    target[i : i + 1],
                    psi[i : i + 1],
                    S,
                    e1[i : i + 1],
                    e2[i : i + 1],
                )
                error[i] = float(np.linalg.norm(r[0, :3]))
                dq = _step(r, J, self.damping, self.max_step)[0]
                if (error[i] < self.tol and np.max(np.abs(dq)) < SWIVEL_STEP_TOL) or it == self.max_iterations:
                    break
                q[arm.q_index] += dq
                iterations[i] += 1
            q_out[i] = q[arm.q_index]
            elbow[i] = data.oMi[parent].act(p_local)
            wrist[i] = data.oMf[arm.wrist_frame_id].translation
        return q_out, elbow, wrist, iterations, error, error < max(self.tol, 1e-9)
