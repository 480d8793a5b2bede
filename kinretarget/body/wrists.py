"""The wrist joints of an arm and their vectorised forward kinematics (issue 19; used by :mod:`.hands`).

:func:`wrist_chain` finds them from the model: the revolute joints after the arm's elbow joint, up to three,
while each is the only moving child of the one before (g1 roll, pitch, yaw; talos ``arm_*_5/6/7``; romeo
``*WristRoll/Yaw/Pitch``; icub ``*_wrist_prosup/pitch/yaw``; hoap has none). The hand point is the mean of
the origins of the frames the last one carries (away from its origin; the fingers have joints of their
own). The *roll joint* is the wrist joint whose axis at the neutral posture is along the forearm.

:class:`WristChain` evaluates the wrist → hand vector for every frame at once, in the elbow joint's frame,
from the joints' placements in the model (Rodrigues' formula per joint, one matrix product over all frames),
and its derivative by the wrist angles for the Gauss-Newton steps of :mod:`.hands`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from kinretarget.body.ankles import joint_axis
from kinretarget.body.head import LIMIT_MARGIN
from kinretarget.demonstration import unit_rows

if TYPE_CHECKING:
    from kinretarget.robots import Robot

__all__ = ["WristChain", "wrist_chain"]

_ROLL_AXIS = 0.9  # |cos| of the angle between a joint axis and the forearm for a roll joint


def _rodrigues_terms(R_parent: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """``R_parent @ Rot(axis, q) = A + cos(q) B + sin(q) C`` (Rodrigues): ``[A | B | C]`` as ``(3, 9)``, ``axis``
    a unit vector. One matrix product per joint and frame then serves the whole batch."""
    aa = np.outer(axis, axis)
    cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.concatenate([R_parent @ aa, R_parent @ (np.eye(3) - aa), R_parent @ cross], axis=1)


def _rows(R: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``R (T, 3, 3) @ M`` for one ``M`` ``(3,)`` or ``(3, m)``, as a single product over all rows."""
    T = R.shape[0]
    out: np.ndarray = (R.reshape(3 * T, 3) @ M).reshape(T, 3, *M.shape[1:])
    return out


@dataclass(frozen=True)
class WristChain:
    """One arm's wrist joints and its hand, in the frame of the arm's elbow joint.

    Attributes:
        side: the arm.
        names: the wrist joints, in chain order.
        idx_q: their indices in the configuration ``(k,)``.
        axes: their axes in their own frames ``(k, 3)``.
        R_parent: each joint's placement's rotation in its parent's frame (the first: the elbow's) ``(k, 3, 3)``.
        p_parent: its translation ``(k, 3)`` [m].
        wrist_joint: the index in the chain of the joint that carries the arm's wrist frame (-1: the elbow).
        p_wrist: the wrist frame's origin in that joint's frame ``(3,)`` [m].
        p_hand: the hand point in the last joint's frame ``(3,)`` [m].
        roll: the index in the chain of the roll joint (-1: none).
        lower: the joints' lower limits, :data:`LIMIT_MARGIN` inside ``(k,)`` [rad].
        upper: their upper limits, likewise ``(k,)`` [rad].
        velocity: their velocity limits ``(k,)`` [rad/s].
        neutral: their neutral values ``(k,)`` [rad].
        elbow: the elbow joint's id; shoulder: the arm's first joint's id; wrist_frame: the wrist frame's id.
    """

    side: str
    names: tuple[str, ...]
    idx_q: np.ndarray
    axes: np.ndarray
    R_parent: np.ndarray
    p_parent: np.ndarray
    wrist_joint: int
    p_wrist: np.ndarray
    p_hand: np.ndarray
    roll: int
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    neutral: np.ndarray
    elbow: int
    shoulder: int
    wrist_frame: int

    @cached_property
    def _terms(self) -> np.ndarray:
        """Per joint, its :func:`_rodrigues_terms` ``(k, 3, 9)`` (constants of the chain)."""
        return np.array([_rodrigues_terms(R, a) for R, a in zip(self.R_parent, self.axes, strict=True)])

    def hand_direction(self, q: np.ndarray) -> np.ndarray:
        """The wrist → hand point vectors ``(T, 3)`` [m] in the elbow joint's frame at wrist angles ``q (T, k)``."""
        return self._walk(q, jacobian=False)[0]

    def unit_direction_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The unit hand directions ``(T, 3)`` (:meth:`hand_direction`, normalised) and their derivatives by
        the wrist angles ``(T, 3, k)`` [1/rad]: a joint turns the hand point about its axis, and the wrist
        point with it when the wrist frame is on or beyond it."""
        v, J = self._walk(q, jacobian=True)
        n = np.linalg.norm(v, axis=1)
        u = v / n[:, None]
        # d(v / |v|) = (I - u u^T) dv / |v|
        J_u = (J - u[:, :, None] * np.einsum("ti,tik->tk", u, J)[:, None, :]) / n[:, None, None]
        return u, J_u

    def _walk(self, q: np.ndarray, jacobian: bool) -> tuple[np.ndarray, np.ndarray]:
        """The wrist → hand vectors ``(T, 3)`` and, if ``jacobian``, their derivatives ``(T, 3, k)`` (else empty)."""
        T, k = q.shape[0], len(self.names)
        R = np.broadcast_to(np.eye(3), (T, 3, 3))
        p = np.zeros((T, 3))
        wrist = np.broadcast_to(self.p_wrist, (T, 3)) if self.wrist_joint < 0 else None
        origins, axes = [], []
        for i in range(k):
            p = p + _rows(R, self.p_parent[i])
            RABC = _rows(R, self._terms[i])
            c, s = np.cos(q[:, i])[:, None, None], np.sin(q[:, i])[:, None, None]
            R = RABC[:, :, 0:3] + c * RABC[:, :, 3:6] + s * RABC[:, :, 6:9]
            if i == self.wrist_joint:
                wrist = p + _rows(R, self.p_wrist)
            if jacobian:  # a joint's origin and axis do not move with its own angle
                origins.append(p)
                axes.append(_rows(R, self.axes[i]))
        assert wrist is not None
        hand = p + _rows(R, self.p_hand)
        v: np.ndarray = hand - wrist
        J = np.empty((T, 3, k if jacobian else 0))
        for i in range(J.shape[2]):  # the wrist point turns with the joints up to its own
            J[:, :, i] = np.cross(axes[i], v if i <= self.wrist_joint else hand - origins[i])
        return v, J


def wrist_chain(robot: Robot, side: str) -> WristChain | None:
    """The wrist joints of arm ``side`` and its hand point (see the module); ``None`` without wrist joints or
    a hand point (hoap: its hand is on the elbow's link)."""
    model = robot.model
    arm = robot.arms[side]
    elbow = arm.joint_ids[3]
    chain: list[int] = []
    j = elbow
    while len(chain) < 3:
        moving = [c for c in range(1, model.njoints) if model.parents[c] == j and model.nqs[c] == 1]
        moving = [c for c in moving if float(model.velocityLimit[model.joints[c].idx_v]) > 0.0]
        if len(moving) != 1:
            break
        j = moving[0]
        chain.append(j)
    frames = [f for f in model.frames if chain and f.parentJoint == chain[-1]]
    tips = [np.array(f.placement.translation) for f in frames if np.linalg.norm(f.placement.translation) > 1e-3]
    if not chain or not tips:
        return None
    wf = model.getFrameId(robot.spec.arms[side].wrist_frame)
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.q_neutral)
    forearm = unit_rows(data.oMf[wf].translation - data.oMi[elbow].translation)
    idx_q = np.array([model.joints[c].idx_q for c in chain])
    axes = np.array([joint_axis(model, c) for c in chain])
    world_axes = [data.oMi[c].rotation @ a for c, a in zip(chain, axes, strict=True)]
    rolls = [i for i, a in enumerate(world_axes) if abs(float(a @ forearm)) > _ROLL_AXIS]
    parent = int(model.frames[wf].parentJoint)
    return WristChain(
        side=side,
        names=tuple(model.names[c] for c in chain),
        idx_q=idx_q,
        axes=axes,
        R_parent=np.array([model.jointPlacements[c].rotation for c in chain]),
        p_parent=np.array([model.jointPlacements[c].translation for c in chain]),
        wrist_joint=chain.index(parent) if parent in chain else -1,
        p_wrist=np.array(model.frames[wf].placement.translation),
        p_hand=np.mean(tips, axis=0),
        roll=rolls[0] if rolls else -1,
        lower=model.lowerPositionLimit[idx_q] + LIMIT_MARGIN,
        upper=model.upperPositionLimit[idx_q] - LIMIT_MARGIN,
        velocity=np.array([float(model.velocityLimit[model.joints[c].idx_v]) for c in chain]),
        neutral=np.clip(robot.q_neutral[idx_q], model.lowerPositionLimit[idx_q], model.upperPositionLimit[idx_q]),
        elbow=elbow,
        shoulder=arm.joint_ids[0],
        wrist_frame=wf,
    )
