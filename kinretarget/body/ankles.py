"""The ankle joints that turn a foot's sole to a wanted normal: flat on the ground in stance.

With the hip and knee placed (the ankle point on the knee circle), the foot's orientation is the ankle
joints' to choose. Two ankle axes (pitch and roll) set the sole's normal, a direction: the one-rotation-
pair problem of Paden and Kahan (subproblem 2: ``exp(w1 t1) exp(w2 t2) p = n`` for two axes ``w1``,
``w2`` through the ankle, in the world at the current pose). It is solved in closed form, per frame, with
the solution nearest the previous frame's angles, then clipped to the joints' limits. The foot's yaw
about the normal is not an ankle's to set: it follows the hip and the knee's swivel.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from kinretarget.errors import InvalidInputError
from kinretarget.robots import Robot

__all__ = ["AnkleChain", "AnkleSolution", "joint_axis", "rotation_pair", "solve_ankles"]


def _rotation_angle(w: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Subproblem 1, row-wise: the angle ``(N,)`` [rad] about unit ``w (N, 3)`` that turns ``u`` towards ``v``."""
    u_p = u - w * np.sum(w * u, axis=1, keepdims=True)
    v_p = v - w * np.sum(w * v, axis=1, keepdims=True)
    out: np.ndarray = np.arctan2(np.sum(w * np.cross(u_p, v_p), axis=1), np.sum(u_p * v_p, axis=1))
    return out


def rotation_pair(
    w1: np.ndarray, w2: np.ndarray, p: np.ndarray, n: np.ndarray
) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray], np.ndarray]:
    """Paden-Kahan subproblem 2 for unit vectors, row-wise: ``exp(w1 t1) exp(w2 t2) p = n``.

    Args:
        w1, w2: ``(N, 3)`` unit axes (not parallel), in one frame at ``t1 = t2 = 0``.
        p, n: ``(N, 3)`` unit vectors: the direction now and the one wanted.

    Returns:
        The two solutions ``(t1, t2)`` ``(N,)`` each [rad] and ``(N,)`` True where ``n`` is reachable
        exactly (elsewhere both are the nearest direction's).
    """
    c = np.sum(w1 * w2, axis=1)
    den = c * c - 1.0
    a = (c * np.sum(w2 * p, axis=1) - np.sum(w1 * n, axis=1)) / den
    b = (c * np.sum(w1 * n, axis=1) - np.sum(w2 * p, axis=1)) / den
    cross = np.cross(w1, w2)
    g2 = (1.0 - a * a - b * b - 2.0 * a * b * c) / np.sum(cross * cross, axis=1)
    exact = g2 >= -1e-12
    g = np.sqrt(np.maximum(g2, 0.0))
    out = []
    for sign in (1.0, -1.0):
        z = a[:, None] * w1 + b[:, None] * w2 + (sign * g)[:, None] * cross
        t2 = _rotation_angle(w2, p, z)
        t1 = _rotation_angle(w1, z, n)
        out.append((t1, t2))
    return out[0], out[1], exact


@dataclass(frozen=True)
class AnkleChain:
    """A foot's two ankle joints and its sole normal.

    Attributes:
        joint_ids: the two ankle joints' Pinocchio ids, in chain order.
        q_index: their configuration indices ``(2,)``.
        lower, upper: their position limits ``(2,)`` [rad].
        foot_frame_id: the frame of the link that carries the sole.
        n_foot: the sole's normal in the foot frame ``(3,)`` (world up at the neutral posture).
        axes: ``(2, 3)`` each joint's rotation axis in its own frame.
    """

    joint_ids: tuple[int, int]
    q_index: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    foot_frame_id: int
    n_foot: np.ndarray
    axes: np.ndarray

    @staticmethod
    def build(robot: Robot, joints: Sequence[str], foot_frame: str) -> AnkleChain:
        """The chain of ``joints`` (two 1-dof revolute joint names) ending at ``foot_frame``.

        Raises:
            InvalidInputError: not two joints, or not 1-dof ones.
            UnknownNameError: a joint or the frame is not in the model.
        """
        if len(joints) != 2:
            raise InvalidInputError(
                f"robot {robot.name!r}: a foot's sole normal needs two ankle joints (pitch and roll), "
                f"got {list(joints)}"
            )
        ids = tuple(robot.joint_id(j) for j in joints)
        for j, name in zip(ids, joints, strict=True):
            if robot.model.joints[j].nq != 1:
                raise InvalidInputError(f"robot {robot.name!r}: ankle joint {name!r} is not a 1-dof joint")
        q_index = np.array([robot.model.joints[j].idx_q for j in ids])
        frame_id = robot.frame_id(foot_frame)
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, robot.q_neutral)
        n_foot = data.oMf[frame_id].rotation.T @ np.array([0.0, 0.0, 1.0])
        return AnkleChain(
            joint_ids=(ids[0], ids[1]),
            q_index=q_index,
            lower=robot.model.lowerPositionLimit[q_index].copy(),
            upper=robot.model.upperPositionLimit[q_index].copy(),
            foot_frame_id=frame_id,
            n_foot=n_foot,
            axes=np.stack([joint_axis(robot.model, j) for j in ids]),
        )


@dataclass(frozen=True)
class AnkleSolution:
    """The ankle angles per frame and where the wanted normal was not met.

    Attributes:
        q: ``(T, 2)`` the two ankle angles [rad], within their limits.
        error: ``(T,)`` angle between the sole's normal and the wanted one [rad] (0 where met).
    """

    q: np.ndarray
    error: np.ndarray


def _axes(robot: Robot, chain: AnkleChain, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per frame of ``Q (T, nq)`` (ankle angles at 0): the two ankle axes and the sole's normal in the world."""
    model, data = robot.model, robot.model.createData()
    T = Q.shape[0]
    w = np.empty((2, T, 3))
    p = np.empty((T, 3))
    for t in range(T):
        pin.forwardKinematics(model, data, Q[t])
        for k, j in enumerate(chain.joint_ids):
            w[k, t] = data.oMi[j].rotation @ chain.axes[k]
        pin.updateFramePlacement(model, data, chain.foot_frame_id)
        p[t] = data.oMf[chain.foot_frame_id].rotation @ chain.n_foot
    return w[0], w[1], p


def joint_axis(model: pin.Model, j: int) -> np.ndarray:
    """The rotation axis ``(3,)`` of revolute joint ``j`` in its own frame.

    With only joint ``j`` moving at unit speed, its spatial velocity (in its frame) is its motion subspace.
    """
    data = model.createData()
    v = np.zeros(model.nv)
    v[model.joints[j].idx_v] = 1.0
    pin.forwardKinematics(model, data, pin.neutral(model), v)
    axis = np.array(data.v[j].angular)
    norm = float(np.linalg.norm(axis))
    if norm < 1e-9:
        raise InvalidInputError(f"joint {model.names[j]!r} is not a revolute joint (it has no rotation axis)")
    out: np.ndarray = axis / norm
    return out


def solve_ankles(robot: Robot, chain: AnkleChain, Q: np.ndarray, n_world: np.ndarray) -> AnkleSolution:
    """Ankle angles that turn the sole's normal to ``n_world (T, 3)`` for the poses ``Q (T, nq)``.

    The ankle angles in ``Q`` are ignored (taken as 0). Of the two solutions the one nearest the previous
    frame's angles is kept (the first frame: nearest zero), then clipped to the limits.

    Raises:
        InvalidInputError: shapes that do not match, or a zero wanted normal.
    """
    Q = np.array(Q, dtype=float)
    n = np.asarray(n_world, dtype=float)
    if Q.ndim != 2 or Q.shape[1] != robot.model.nq or n.shape != (Q.shape[0], 3):
        raise InvalidInputError(
            f"solve_ankles takes Q (T, {robot.model.nq}) and n_world (T, 3), got {Q.shape}, {n.shape}"
        )
    norm = np.linalg.norm(n, axis=1)
    if not (np.isfinite(norm).all() and (norm > 1e-9).all()):
        raise InvalidInputError("solve_ankles: the wanted sole normals must be finite, non-zero vectors")
    n = n / norm[:, None]
    Q[:, chain.q_index] = 0.0
    w1, w2, p = _axes(robot, chain, Q)
    (a1, a2), (b1, b2), _ = rotation_pair(w1, w2, p, n)
    T = Q.shape[0]
    q = np.empty((T, 2))
    previous = np.zeros(2)
    for t in range(T):
        A, B = np.array([a1[t], a2[t]]), np.array([b1[t], b2[t]])
        da = np.abs(np.angle(np.exp(1j * (A - previous)))).sum()
        db = np.abs(np.angle(np.exp(1j * (B - previous)))).sum()
        q[t] = np.clip(A if da <= db else B, chain.lower, chain.upper)
        previous = q[t]
    return AnkleSolution(q=q, error=_normal_error(w1, w2, p, q, n))


def _rotate(w: np.ndarray, angle: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rodrigues, row-wise: ``v (N, 3)`` turned by ``angle (N,)`` [rad] about unit ``w (N, 3)``."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    out: np.ndarray = v * c + np.cross(w, v) * s + w * np.sum(w * v, axis=1, keepdims=True) * (1.0 - c)
    return out


def _normal_error(w1: np.ndarray, w2: np.ndarray, p: np.ndarray, q: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Per frame, the angle [rad] between ``exp(w1 q1) exp(w2 q2) p`` (the sole's normal at the chosen
    angles ``q (T, 2)``) and ``n``."""
    got = _rotate(w1, q[:, 0], _rotate(w2, q[:, 1], p))
    out: np.ndarray = np.arccos(np.clip(np.sum(got * n, axis=1), -1.0, 1.0))
    return out
