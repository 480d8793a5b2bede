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
from functools import cached_property
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin

from kinretarget.ik.chain import Refiner, RefineResult
from kinretarget.ik.geometry import screw_forward
from kinretarget.ik.numerics import circle_basis
from kinretarget.ik.refine_kernels import (
    _DAMPING,
    _MAX_IT,
    _MAX_STEP,
    _TOL,
    N_OPTIONS,
    SWIVEL_STEP_TOL,
    prioritised_step,
    refine_rows,
    task_rows,
    track_pose,
)

if TYPE_CHECKING:
    from kinretarget.ik.chain import ArmChain

__all__ = [
    "DEFAULT_REFINER",
    "DampedLeastSquares",
    "PinocchioDampedLeastSquares",
    "RefineResult",
    "Refiner",
    "SwivelFrame",
    "Tracked",
    "swivel_about",
    "swivel_angles",
    "swivel_frame",
    "track_one",
]


class SwivelFrame(NamedTuple):
    """The shoulder centre ``(3,)`` [m] and the swivel reference directions ``e1``, ``e2 (N, 3)`` of wrists."""

    shoulder: np.ndarray
    e1: np.ndarray
    e2: np.ndarray


def swivel_frame(arm: ArmChain, wrist: np.ndarray) -> SwivelFrame:
    """The shoulder centre and the swivel reference directions ``e1, e2 (N, 3)`` for wrists ``(N, 3)`` [m]."""
    S = arm.shoulder
    v = wrist - S
    n = v / np.linalg.norm(v, axis=1, keepdims=True)
    e1, e2 = circle_basis(n)
    return SwivelFrame(S, e1, e2)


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

    @cached_property
    def options(self) -> np.ndarray:
        """The settings as the compiled kernels read them (:mod:`kinretarget.ik.refine_kernels`)."""
        out = np.empty(N_OPTIONS)
        out[_TOL], out[_MAX_IT] = self.tol, self.max_iterations
        out[_DAMPING], out[_MAX_STEP] = self.damping, self.max_step
        return out

    def refine(self, arm: ArmChain, q0: np.ndarray, target: np.ndarray, psi: np.ndarray) -> RefineResult:
        q = np.array(q0, dtype=float)
        target = np.ascontiguousarray(target, dtype=float)
        _, e1, e2 = swivel_frame(arm, target)
        iterations = refine_rows(arm.constants, q, target, np.ascontiguousarray(psi, dtype=float), e1, e2, self.options)
        wrist, elbow, _, _ = screw_forward(arm.geometry, q)
        error = np.linalg.norm(wrist - target, axis=1)
        return RefineResult(q, elbow, wrist, iterations, error, error < max(self.tol, 1e-9))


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
        return RefineResult(q_out, elbow, wrist, iterations, error, error < max(self.tol, 1e-9))


class Tracked(NamedTuple):
    """One offset-arm target tracked from the previous pose (:func:`track_one`).

    Attributes:
        q: joint values ``(4,)`` [rad]; ``elbow``, ``wrist``: the points they give ``(3,)`` [m].
        iterations: refinement iterations used.
        error: distance of the wrist from the target [m].
        swivel_asked: the swivel the refinement held [rad] (the previous elbow's where none was given).
        swivel: the swivel reached [rad].
        inside: every joint inside its limits.
    """

    q: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    iterations: int
    error: float
    swivel_asked: float
    swivel: float
    inside: bool


def track_one(
    arm: ArmChain,
    target: np.ndarray,
    previous: np.ndarray,
    *,
    swivel: float | None = None,
    refiner: DampedLeastSquares = DEFAULT_REFINER,
) -> Tracked:
    """Refine one target of an offset arm from the previous pose, in one compiled call; nothing is checked.

    Args:
        arm: the arm.
        target: wrist target ``(3,)`` float64 [m], world frame.
        previous: previous arm joint values ``(4,)`` float64 [rad], the seed.
        swivel: the swivel to hold [rad]; ``None``: the previous real elbow's, about the new
            shoulder-to-target line.
        refiner: the settings (tolerance, iterations, damping, step).
    """
    q = np.empty(4)
    elbow = np.empty(3)
    wrist = np.empty(3)
    psi = math.nan if swivel is None else swivel
    it, err, asked, reached, inside = track_pose(arm.constants, target, psi, previous, refiner.options, q, elbow, wrist)
    return Tracked(q, elbow, wrist, it, err, asked, reached, inside)
