"""Base primitives (000 §3.1): which joints each owns, and where they sit in a frame.

A frame is the robot's 1-dof joint values ``(n,)`` [rad] in a fixed order, by default that of a
:class:`~kinretarget.trajectory.JointTrajectory` of the robot (:func:`frame_joints`). A primitive owns
some of them (000 §4.3: the 3 shoulder joints of one arm, :func:`shoulder_primitives`) and reads its
configuration from each frame; how it cuts a movement into linear velocity models is
:mod:`kinretarget.sequences.segments`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.trajectory import robot_joints

if TYPE_CHECKING:
    from kinretarget.robots import Robot

__all__ = [
    "BasePrimitive",
    "arm_primitives",
    "frame_joints",
    "frame_limits",
    "make_primitive",
    "neutral_frame",
    "shoulder_primitives",
]

#: Shoulder joints per arm: the first three of an arm's four (three shoulder rotations, then the elbow).
SHOULDER_JOINTS = 3


@dataclass(frozen=True)
class BasePrimitive:
    """A base primitive: a name, the joints it owns and their columns in a frame.

    Attributes:
        name: unique within a hierarchy (``"left shoulder"``).
        joints: the joint names, in the order of the primitive's configuration.
        columns: where each joint is in a frame ``(n,)``.
    """

    name: str
    joints: tuple[str, ...]
    columns: tuple[int, ...]

    @property
    def n_joints(self) -> int:
        """The joints ``k`` the primitive owns."""
        return len(self.joints)

    def configurations(self, frames: np.ndarray) -> np.ndarray:
        """The primitive's configurations ``(..., k)`` [rad] of frames ``(..., n)``."""
        out: np.ndarray = frames[..., list(self.columns)]
        return out


def frame_joints(robot: Robot) -> tuple[str, ...]:
    """The joints of a frame of ``robot``: its 1-dof joints in Pinocchio order (a joint trajectory's)."""
    return tuple(name for name, _, _ in robot_joints(robot))


def frame_limits(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """The lower and upper position limits ``(n,)`` [rad] of a frame's joints (a continuous one: unbounded)."""
    joints = robot_joints(robot)
    model = robot.model
    lower = np.array([model.lowerPositionLimit[i] if n == 1 else -np.inf for _, i, n in joints])
    upper = np.array([model.upperPositionLimit[i] if n == 1 else np.inf for _, i, n in joints])
    return lower, upper


def neutral_frame(robot: Robot) -> np.ndarray:
    """``(n,)`` the robot's neutral posture as a frame (:func:`frame_joints` order) [rad]."""
    q = robot.q_neutral
    return np.array([q[i] if n == 1 else np.arctan2(q[i + 1], q[i]) for _, i, n in robot_joints(robot)])


def make_primitive(name: str, joints: Sequence[str], frame: Sequence[str], robot: str = "") -> BasePrimitive:
    """A primitive named ``name`` owning ``joints``, read from frames laid out as ``frame``.

    Raises:
        UnknownNameError: a joint not in ``frame`` (the message lists the valid ones).
        InvalidInputError: an empty name, no joints, or a joint given twice.
    """
    if not isinstance(name, str) or not name.strip():
        raise InvalidInputError(f"a base primitive needs a non-empty name, got {name!r}")
    if isinstance(joints, str):
        raise InvalidInputError(
            f"primitive {name!r}: joints must be a sequence of joint names, got the string {joints!r}"
        )
    joints = tuple(str(j) for j in joints)
    if not joints:
        raise InvalidInputError(f"primitive {name!r} owns no joints: give one joint name or more")
    repeated = sorted({j for j in joints if joints.count(j) > 1})
    if repeated:
        raise InvalidInputError(f"primitive {name!r} names joints more than once: {', '.join(repeated)}")
    index = {j: c for c, j in enumerate(frame)}
    for j in joints:
        if j not in index:
            where = f"robot {robot!r}" if robot else "the frame"
            raise UnknownNameError("joint", j, frame, hint=f"the 1-dof joints of {where}; primitive {name!r}")
    return BasePrimitive(name, joints, tuple(index[j] for j in joints))


def shoulder_primitives(robot: Robot, frame: Sequence[str] | None = None) -> tuple[BasePrimitive, ...]:
    """One primitive per arm of ``robot`` owning its three shoulder joints (000 §4.3), arms in side order.

    Args:
        robot: the robot.
        frame: the frame layout (default :func:`frame_joints`).
    """
    layout = tuple(frame) if frame is not None else frame_joints(robot)
    return tuple(
        make_primitive(f"{side} shoulder", robot.arm(side).joint_names[:SHOULDER_JOINTS], layout, robot.name)
        for side in sorted(robot.arms)
    )


def arm_primitives(robot: Robot, frame: Sequence[str] | None = None) -> dict[str, tuple[str, ...]]:
    """Primitive name -> joints for :meth:`~kinretarget.sequences.MovementSequences.for_robot`: one per arm,
    its three shoulder joints and its elbow (the arm's first four joints), arms in side order.

    Real gestures move the forearm as much as the upper arm: on the Bandai gestures retargeted onto hoap
    (development part) these primitives recognise more than the shoulders alone (docs/sequences.md).

    Args:
        robot: the robot.
        frame: the frame layout (default :func:`frame_joints`): each joint is checked to be in it.
    """
    layout = tuple(frame) if frame is not None else frame_joints(robot)
    out = {f"{side} arm": tuple(robot.arm(side).joint_names[: SHOULDER_JOINTS + 1]) for side in sorted(robot.arms)}
    for name, joints in out.items():
        make_primitive(name, joints, layout, robot.name)
    return out
