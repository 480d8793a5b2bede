"""The ankle joints that turn a foot's sole to a wanted normal: flat on the ground in stance.

With the hip and knee placed (the ankle point on the knee circle), the foot's orientation is the ankle
joints' to choose. Two ankle axes (pitch and roll) set the sole's normal, a direction: the one-rotation-
pair problem of Paden and Kahan (subproblem 2: ``exp(w1 t1) exp(w2 t2) p = n`` for two axes ``w1``,
``w2`` through the ankle, in the world at the current pose). It is solved in closed form, per frame, with
the solution nearest the previous frame's angles, then clipped to the joints' limits. The foot's yaw
about the normal is not an ankle's to set: it follows the hip and the knee's swivel.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields

import numpy as np
import pinocchio as pin

from kinretarget.errors import InvalidInputError
from kinretarget.robots import Robot

__all__ = [
    "AnkleChain",
    "AnkleGeometry",
    "AnkleSolution",
    "ankle_geometry",
    "ankles_for",
    "foot_placements",
    "joint_axis",
    "rotation_pair",
    "solve_ankles",
]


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


@dataclass(frozen=True)
class AnkleGeometry:
    """One foot's ankle axes and foot placement per frame, at the frames' poses with the ankle angles at 0: all
    the foot needs for any ankle angles (a product of exponentials), from one forward-kinematics pass.

    Attributes:
        w1, w2: ``(T, 3)`` the two ankle axes (unit), in the frame of the configurations' base.
        c1, c2: ``(T, 3)`` a point on each axis (the joint's origin) [m].
        R0, p0: ``(T, 3, 3)`` and ``(T, 3)`` the foot frame's placement at ankle angles 0 [m].
        n0: ``(T, 3)`` the sole's normal at ankle angles 0.
    """

    w1: np.ndarray
    w2: np.ndarray
    c1: np.ndarray
    c2: np.ndarray
    R0: np.ndarray
    p0: np.ndarray
    n0: np.ndarray

    def rows(self, index: np.ndarray) -> AnkleGeometry:
        """The geometry of the frames ``index`` (copies)."""
        return AnkleGeometry(*(getattr(self, f.name)[index] for f in fields(self)))

    def put(self, index: np.ndarray, other: AnkleGeometry) -> None:
        """Frames ``index`` take ``other``'s rows, in place (the arrays are shared, the fields are not)."""
        for f in fields(self):
            getattr(self, f.name)[index] = getattr(other, f.name)


def ankle_geometry(
    robot: Robot, chains: Mapping[str, AnkleChain], Q: np.ndarray, data: pin.Data | None = None
) -> dict[str, AnkleGeometry]:
    """Per chain, the :class:`AnkleGeometry` of the poses ``Q (T, nq)`` (their ankle angles taken as 0), all
    chains from one forward-kinematics pass: vectorised over the frames where every joint from the root to
    the feet is a free flyer or a 1-dof revolute joint, Pinocchio frame by frame otherwise."""
    model = robot.model
    Q = np.array(Q, dtype=float)
    for chain in chains.values():
        Q[:, chain.q_index] = 0.0
    joints = [j for chain in chains.values() for j in chain.joint_ids]
    frames = [chain.foot_frame_id for chain in chains.values()]
    placed = _placements(model, joints, Q)
    if placed is None:
        R_joint, p_joint, R_foot, p_foot = _placements_pinocchio(model, joints, frames, Q, data)
    else:
        R_joint, p_joint = np.stack([placed[j][0] for j in joints]), np.stack([placed[j][1] for j in joints])
        R_foot, p_foot = np.empty((len(frames), Q.shape[0], 3, 3)), np.empty((len(frames), Q.shape[0], 3))
        for k, f in enumerate(frames):
            R, p = placed[model.frames[f].parentJoint]
            M = model.frames[f].placement
            R_foot[k], p_foot[k] = R @ M.rotation, R @ M.translation + p
    out = {}
    for c, (side, chain) in enumerate(chains.items()):
        w1, w2 = (R_joint[2 * c + k] @ chain.axes[k] for k in (0, 1))
        out[side] = AnkleGeometry(
            w1, w2, p_joint[2 * c], p_joint[2 * c + 1], R_foot[c], p_foot[c], R_foot[c] @ chain.n_foot
        )
    return out


_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_AXES = {name: axis for name, axis in zip(("JointModelRX", "JointModelRY", "JointModelRZ"), np.eye(3), strict=True)}


def _placements(
    model: pin.Model, joints: Sequence[int], Q: np.ndarray
) -> dict[int, tuple[np.ndarray, np.ndarray]] | None:
    """The world placements ``R (T, 3, 3)``, ``p (T, 3)`` of ``joints`` and their ancestors along ``Q (T, nq)``,
    vectorised over the frames; ``None`` where a joint on the way is neither revolute (1 dof) nor a root free
    flyer (Pinocchio must place it)."""
    out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    T = Q.shape[0]

    def place(j: int) -> tuple[np.ndarray, np.ndarray] | None:
        if j in out:
            return out[j]
        joint, M = model.joints[j], model.jointPlacements[j]
        parent = model.parents[j]
        name, i = joint.shortname(), joint.idx_q
        if parent == 0 and name == "JointModelFreeFlyer":
            x, y, z, w = (Q[:, i + 3 + k] for k in range(4))
            R_joint = np.stack(
                [
                    np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
                    np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
                    np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
                ],
                axis=1,
            )
            out[j] = (M.rotation @ R_joint, Q[:, i : i + 3] @ M.rotation.T + M.translation)
            return out[j]
        if name not in _REVOLUTE:
            return None
        up = (np.tile(np.eye(3), (T, 1, 1)), np.zeros((T, 3))) if parent == 0 else place(parent)
        if up is None:
            return None
        R_parent, p_parent = up
        R_fixed = R_parent @ M.rotation
        axis = np.tile(_AXES[name] if name in _AXES else joint_axis(model, j), (T, 1))
        out[j] = (R_fixed @ _turns(axis, Q[:, i]), R_parent @ M.translation + p_parent)
        return out[j]

    for j in joints:
        if place(j) is None:
            return None
    return out


def _placements_pinocchio(
    model: pin.Model, joints: Sequence[int], frames: Sequence[int], Q: np.ndarray, data: pin.Data | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The placements of ``joints`` and ``frames`` along ``Q (T, nq)``, Pinocchio frame by frame."""
    data = model.createData() if data is None else data
    T = Q.shape[0]
    R_joint, p_joint = np.empty((len(joints), T, 3, 3)), np.empty((len(joints), T, 3))
    R_foot, p_foot = np.empty((len(frames), T, 3, 3)), np.empty((len(frames), T, 3))
    for t in range(T):
        pin.forwardKinematics(model, data, Q[t])
        for k, j in enumerate(joints):
            M = data.oMi[j]
            R_joint[k, t], p_joint[k, t] = M.rotation, M.translation
        for k, f in enumerate(frames):
            M = pin.updateFramePlacement(model, data, f)
            R_foot[k, t], p_foot[k, t] = M.rotation, M.translation
    return R_joint, p_joint, R_foot, p_foot


def _turns(w: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(T, 3, 3)`` by ``angle (T,)`` [rad] about unit axes ``w (T, 3)`` (Rodrigues)."""
    c, s = np.cos(angle)[:, None, None], np.sin(angle)[:, None, None]
    K = np.zeros((w.shape[0], 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    out: np.ndarray = c * np.eye(3) + s * K + (1.0 - c) * np.einsum("ti,tj->tij", w, w)
    return out


def foot_placements(g: AnkleGeometry, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The foot frame's placement ``R (T, 3, 3)``, ``p (T, 3)`` [m] at ankle angles ``q (T, 2)`` [rad]: each
    ankle turns what is below it about its axis (a product of exponentials on the zero-angle geometry)."""
    G1, G2 = _turns(g.w1, q[:, 0]), _turns(g.w2, q[:, 1])
    R = G1 @ G2 @ g.R0
    below = np.einsum("tij,tj->ti", G2, g.p0 - g.c2) + g.c2  # the foot turned by the lower ankle
    p = np.einsum("tij,tj->ti", G1, below - g.c1) + g.c1
    return R, p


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
    g = ankle_geometry(robot, {"foot": chain}, Q)["foot"]
    return ankles_for(chain, g, n)


def ankles_for(chain: AnkleChain, g: AnkleGeometry, n: np.ndarray, *, continuous: bool = True) -> AnkleSolution:
    """:func:`solve_ankles` on the geometry ``g`` of the poses, for unit normals ``n (T, 3)``; inputs are not
    checked. ``continuous``: the solution nearest the previous frame's (the first: nearest zero); else each
    frame's nearest zero (frames solved one by one)."""
    (a1, a2), (b1, b2), _ = rotation_pair(g.w1, g.w2, g.n0, n)
    T = n.shape[0]
    if not continuous:
        zero = np.zeros(2)
        q = np.where(
            (_turn_sum(a1, a2, zero) <= _turn_sum(b1, b2, zero))[:, None], np.stack([a1, a2], 1), np.stack([b1, b2], 1)
        )
        q = np.clip(q, chain.lower, chain.upper)
        return AnkleSolution(q=q, error=_normal_error(g.w1, g.w2, g.n0, q, n))
    q = np.empty((T, 2))
    lo1, lo2, hi1, hi2 = (float(x) for x in (*chain.lower, *chain.upper))
    two_pi = 2.0 * math.pi
    p1 = p2 = 0.0
    # plain floats: this loop runs once per frame and numpy's per-call cost would be most of it
    for t, (x1, x2, y1, y2) in enumerate(zip(a1.tolist(), a2.tolist(), b1.tolist(), b2.tolist(), strict=True)):
        da = abs(math.remainder(x1 - p1, two_pi)) + abs(math.remainder(x2 - p2, two_pi))
        db = abs(math.remainder(y1 - p1, two_pi)) + abs(math.remainder(y2 - p2, two_pi))
        u1, u2 = (x1, x2) if da <= db else (y1, y2)
        p1, p2 = min(max(u1, lo1), hi1), min(max(u2, lo2), hi2)
        q[t, 0], q[t, 1] = p1, p2
    return AnkleSolution(q=q, error=_normal_error(g.w1, g.w2, g.n0, q, n))


def _turn_sum(x1: np.ndarray, x2: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``|wrap(x1 - ref_1)| + |wrap(x2 - ref_2)|`` ``(T,)`` [rad]."""
    out: np.ndarray = np.abs(np.remainder(x1 - ref[0] + np.pi, 2.0 * np.pi) - np.pi) + np.abs(
        np.remainder(x2 - ref[1] + np.pi, 2.0 * np.pi) - np.pi
    )
    return out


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
