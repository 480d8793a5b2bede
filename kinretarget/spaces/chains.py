"""Chains of a robot for the feature search (004 Fig. 4-1): batch forward kinematics, the gaze plane and
bilateral symmetry (mirror joints and their signs).

See :mod:`kinretarget.spaces.search` for the method.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.options import SIDES, Side
from kinretarget.spaces._kernels import chain_points
from kinretarget.spaces.language import GesturalLanguage
from kinretarget.trajectory import robot_joints

if TYPE_CHECKING:
    from kinretarget.robots import Robot

__all__ = ["ChainKinematics", "ChainSteps", "SideChain", "chain_side", "check_state", "gaze_plane", "mirror_signs"]


class ChainSteps(NamedTuple):
    """A chain's kinematics with some joints free (:meth:`ChainKinematics.steps`), tip to base, in the
    layout the compiled chain kernels take (``chain_points(A, *steps, out)``)."""

    cols: np.ndarray
    """Per step, the chain column of the joint's angle ``(S,)`` (``-1``: held at the state)."""
    axes: np.ndarray
    """Per step, the joint's axis ``(S, 3)``."""
    Rs: np.ndarray
    """Per step, the rotation of the joint's placement in its parent ``(S, 3, 3)``."""
    ps: np.ndarray
    """Per step, the translation of that placement ``(S, 3)`` [m]."""
    tip: np.ndarray
    """The frame's position in the deepest moving joint's frame ``(3,)`` [m]."""
    Rb: np.ndarray
    """The rotation of the top-most moving joint's parent in the world ``(3, 3)``."""
    pb: np.ndarray
    """Its position in the world ``(3,)`` [m]."""


def check_state(robot: Robot, state: object) -> np.ndarray:
    """``state`` as a float configuration ``(nq,)`` [rad, m] of ``robot``.

    Raises:
        InvalidInputError: not numbers, the wrong length, NaN or infinite values.
    """
    try:
        q = np.asarray(state, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"state must be a configuration (nq,): {exc}") from exc
    if q.shape != (robot.model.nq,) or not np.isfinite(q).all():
        raise InvalidInputError(f"state must be a finite configuration ({robot.model.nq},) of {robot.name!r}")
    return q


def _local_axis(model: Any, j: int) -> np.ndarray:
    jm = model.joints[j]
    short = jm.shortname()
    for tag, axis in (("RX", (1.0, 0.0, 0.0)), ("RY", (0.0, 1.0, 0.0)), ("RZ", (0.0, 0.0, 1.0))):
        if short.endswith(tag) or short.endswith("RUB" + tag[1]):
            return np.array(axis)
    if "RevoluteUnaligned" in short:
        return np.asarray(jm.extract().axis, dtype=float).copy()
    raise InvalidInputError(f"joint {model.names[j]!r} ({short}) is not a revolute joint")


def chain_side(robot: Robot, chain: Sequence[str]) -> Side:
    """The arm whose joints the chain holds (``"left"`` or ``"right"``).

    Raises:
        InvalidInputError: the chain holds no arm joint of ``robot``.
    """
    for side in SIDES:  # the sides an arm can have (a chain holds the joints of one arm)
        arm = robot.arms.get(side)
        if arm is not None and arm.joint_names[0] in chain:
            return side
    raise InvalidInputError(f"the chain {list(chain)} holds none of {robot.name!r}'s arm joints")


_SIDE_WORDS = (("left", "right"), ("Left", "Right"), ("LEFT", "RIGHT"))
_SIDE_PREFIXES = (("l_", "r_"), ("L", "R"))


def _mirror_name(name: str, names: Sequence[str]) -> str:
    """The joint of ``names`` that mirrors ``name``: a side word swapped anywhere (``arm_left_1`` ↔
    ``arm_right_1``) or a side prefix (``l_`` ↔ ``r_``, ``LARM`` ↔ ``RARM``); ``name`` itself when no swap
    names a joint (a joint on the body's midline)."""
    found = []
    for a, b in _SIDE_WORDS:
        for x, y in ((a, b), (b, a)):
            if x in name:
                found.append(name.replace(x, y))
    for a, b in _SIDE_PREFIXES:
        for x, y in ((a, b), (b, a)):
            if name.startswith(x):
                found.append(y + name[len(x) :])
    hits = [n for n in dict.fromkeys(found) if n in names]
    return hits[0] if hits else name


def mirror_signs(robot: Robot, chain: Sequence[str]) -> tuple[tuple[str, ...], np.ndarray]:
    """The mirror chain of ``chain`` (``left`` ↔ ``right`` names) and the sign of each joint's angle ``(J,)``.

    A joint's mirror is the robot's joint whose name swaps a side word (``left``/``right`` in any case,
    anywhere) or a side prefix (``l_``/``r_``, ``L``/``R``); a joint without one is its own mirror.

    θ_mirror = sign · θ: through the sagittal mirror (y → −y, an improper map) a rotation about axis a
    by θ becomes one about M a by −θ, so the sign is −1 where the mirror joint's world axis (at the
    neutral posture) is M a and +1 where it is −M a.

    Raises:
        UnknownNameError: a mirror joint the robot lacks.
        InvalidInputError: a joint whose mirror has an unrelated axis (the robot is not symmetric).
    """
    import pinocchio as pin

    model, data = robot.model, robot.data
    pin.forwardKinematics(model, data, robot.q_neutral)
    names = [model.names[j] for j in range(model.njoints)]
    M = np.diag([1.0, -1.0, 1.0])
    mirror = tuple(_mirror_name(n, names) for n in chain)
    signs = np.empty(len(chain))
    for k, (a, b) in enumerate(zip(chain, mirror, strict=True)):
        for n in (a, b):
            if n not in names:
                raise UnknownNameError("joint", n, names[1:], hint=f"robot {robot.name!r}")
        ja, jb = names.index(a), names.index(b)
        axis_a = M @ (data.oMi[ja].rotation @ _local_axis(model, ja))
        axis_b = data.oMi[jb].rotation @ _local_axis(model, jb)
        dot = float(axis_a @ axis_b)
        if abs(abs(dot) - 1.0) > 1e-6:
            raise InvalidInputError(f"joints {a!r} and {b!r} are not mirror images (axes at {dot:+.3f})")
        signs[k] = -1.0 if dot > 0 else 1.0
    return mirror, signs


def gaze_plane(robot: Robot, state: np.ndarray, side: Side = "right") -> np.ndarray:
    """The frontal plane of the gaze at ``state``: ``(3, 2)`` world directions of its y and z axes.

    The plane is the y-z plane of the frame the arm's shoulder hangs from (the parent joint frame of its
    first joint; cog: the chest, after torso roll): the robot looks along that frame's x axis.
    """
    import pinocchio as pin

    arm = robot.arm(side)
    model, data = robot.model, robot.data
    pin.forwardKinematics(model, data, np.asarray(state, dtype=float))
    R = data.oMi[int(model.parents[arm.joint_ids[0]])].rotation
    out: np.ndarray = np.array(R[:, 1:3])
    return out


class ChainKinematics:
    """Batch forward kinematics of one frame along a chain, from the robot's Pinocchio model.

    The chain's joints vary per sample; every other joint on the frame's path is held at a state. The
    frame's position is carried down the path tip to base: in joint j's frame v becomes
    ``R_j (Rot(a_j, θ_j) v) + p_j`` (``jointPlacements[j]`` and the joint axis a_j) for a chain joint and
    ``liMi[j] v`` at the state for a held one (a numba kernel, one point at a time). Only the stretch
    between the deepest and the top-most joint that moves is evaluated per sample: the frame starts in the
    deepest one's frame and ends through ``oMi`` at the state.
    Equal to ``pinocchio.updateFramePlacement`` to rounding (tested).
    """

    def __init__(self, robot: Robot, chain: Sequence[str], frame: str) -> None:
        """Kinematics of ``frame`` of ``robot`` as a function of the ``chain`` joints.

        Raises:
            UnknownNameError: a frame or joint the robot lacks.
            InvalidInputError: a chain joint that does not move the frame, or not revolute.
        """
        model = robot.model
        if not model.existFrame(frame):
            raise UnknownNameError("frame", frame, [f.name for f in model.frames], hint=f"robot {robot.name!r}")
        self.robot = robot
        self.frame_id = int(model.getFrameId(frame))
        path = []
        j = int(model.frames[self.frame_id].parentJoint)
        while j > 0:
            path.append(j)
            j = int(model.parents[j])
        path.reverse()
        names = [model.names[j] for j in path]
        missing = [n for n in chain if n not in names]
        if missing:
            raise InvalidInputError(f"chain joints {missing} do not move frame {frame!r}")
        first = min(names.index(n) for n in chain)
        self.path = path[first:]
        self.base_joint = int(model.parents[path[first]])
        self.column = [list(chain).index(model.names[j]) if model.names[j] in chain else -1 for j in self.path]
        self.axes = [
            _local_axis(model, j) if c >= 0 else np.zeros(3) for j, c in zip(self.path, self.column, strict=True)
        ]
        self.placements = [
            (np.array(model.jointPlacements[j].rotation), np.array(model.jointPlacements[j].translation))
            for j in self.path
        ]
        self.q_cols = np.array([model.joints[model.getJointId(n)].idx_q for n in chain])

    def positions(self, state: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """World positions ``(..., 3)`` [m] of the frame for chain angles ``(..., J)`` [rad], the rest at ``state``."""
        A = np.asarray(angles, dtype=float)
        shape = A.shape[:-1]
        A = A.reshape(-1, A.shape[-1])
        q = np.asarray(state, dtype=float)
        # only the joints between the deepest and the top-most one that moves need the batch: below, the
        # frame is fixed in the deepest moving joint's frame; above, Pinocchio's oMi at the state holds
        moving = np.flatnonzero(np.any(q[self.q_cols] != A, axis=0))
        steps = self.steps(q, moving)
        if steps is None:  # steps() left the robot's data at the state
            fixed = np.array(self.robot.data.oMf[self.frame_id].translation)
            return np.broadcast_to(fixed, (*shape, 3)).copy()
        v = np.empty((A.shape[0], 3))
        chain_points(np.ascontiguousarray(A), *steps, v)
        return v.reshape(*shape, 3)

    def steps(self, state: np.ndarray, moving: Sequence[int] | np.ndarray) -> ChainSteps | None:
        """The kinematics with the chain columns ``moving`` free and every other joint at ``state``.

        Returns:
            The :class:`ChainSteps` (a held joint's placement is the one at the state); None when nothing
            moves. The robot's data is left at ``state``.
        """
        import pinocchio as pin

        model, data = self.robot.model, self.robot.data
        pin.forwardKinematics(model, data, np.asarray(state, dtype=float))
        pin.updateFramePlacement(model, data, self.frame_id)
        free = set(int(k) for k in moving)
        rows_moving = [i for i, c in enumerate(self.column) if c >= 0 and c in free]
        if not rows_moving:
            return None
        top, bottom = rows_moving[0], rows_moving[-1]
        tip = np.array(data.oMi[self.path[bottom]].actInv(data.oMf[self.frame_id]).translation)
        rows = range(bottom, top - 1, -1)  # tip to base
        free_col = [self.column[i] if self.column[i] in free else -1 for i in rows]
        cols = np.array(free_col, dtype=np.int64)
        axes = np.array([self.axes[i] for i in rows]).reshape(-1, 3)
        # a moving joint: its placement in its parent, then the rotation; a held one: liMi at the state
        Rs = np.array(
            [
                self.placements[i][0] if c >= 0 else data.liMi[self.path[i]].rotation
                for i, c in zip(rows, free_col, strict=True)
            ]
        ).reshape(-1, 3, 3)
        ps = np.array(
            [
                self.placements[i][1] if c >= 0 else data.liMi[self.path[i]].translation
                for i, c in zip(rows, free_col, strict=True)
            ]
        ).reshape(-1, 3)
        base = data.oMi[int(model.parents[self.path[top]])]
        return ChainSteps(cols, axes, Rs, ps, tip, np.array(base.rotation), np.array(base.translation))


class SideChain:
    """One arm's chain of a language: mirrored when the language was learnt on the other arm, with its joint
    signs, kinematics and limits (in the language's coordinates)."""

    def __init__(self, language: GesturalLanguage, robot: Robot, side: Side) -> None:
        chain = language.hierarchy.chain
        native = chain_side(robot, chain)
        if side == native:
            self.chain, self.signs = tuple(chain), np.ones(len(chain))
        else:
            self.chain, self.signs = mirror_signs(robot, chain)
        self.side = side
        self.kin = ChainKinematics(robot, self.chain, robot.arm(side).wrist_frame)
        joints = {name: (i, n) for name, i, n in robot_joints(robot)}
        for name in self.chain:
            if name not in joints:
                raise UnknownNameError("joint", name, joints, hint=f"robot {robot.name!r}")
            if joints[name][1] != 1:
                raise InvalidInputError(f"chain joint {name!r} is continuous; mimicry needs bounded revolute joints")
        self.q_index = np.array([joints[n][0] for n in self.chain])
        lo = robot.model.lowerPositionLimit[self.q_index]
        hi = robot.model.upperPositionLimit[self.q_index]
        # limits in the language's (canonical) coordinates: a negated joint swaps its bounds
        self.lower = np.where(self.signs > 0, lo, -hi)
        self.upper = np.where(self.signs > 0, hi, -lo)
        model = robot.model
        v = np.array([model.velocityLimit[model.joints[model.getJointId(n)].idx_v] for n in self.chain])
        self.velocity = np.where(np.isfinite(v) & (v > 0), v, np.inf)  # [rad/s]; none given: no limit
