"""The robot's head from the demonstrator's: its nod and its tilt (issue 19 §1).

The demonstrator's head is the direction from its ``neck`` keypoint to its ``head`` keypoint, in its
body frame (:meth:`~kinretarget.demonstration.Demonstration.body_frames`: upright, turning with the
shoulders). Its *pitch* is the lean of that direction forward, its *roll* the lean to the side. The
body frame does not lean with the spine, and the robot's torso stays upright (its arms are retargeted in
that frame), so a bow shows as the robot's head nodding.

The robot's head joints are :attr:`~kinretarget.specs.RobotSpec.head`. At the neutral posture, the first
whose axis is along the base's y nods, and the first along its x tilts. Each takes the demonstrator's
angle with the sign of its axis, clipped :data:`LIMIT_MARGIN` inside its limits. Other head joints (a
yaw) stay neutral: two keypoints give no turn of the head about its own axis.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from kinretarget.body.ankles import joint_axis

if TYPE_CHECKING:
    from kinretarget.demonstration import Demonstration
    from kinretarget.robots import Robot

__all__ = ["LIMIT_MARGIN", "demonstrator_head", "head_angles", "head_joints"]

#: how far inside its limits a head joint is kept [rad]
LIMIT_MARGIN = 0.05


def demonstrator_head(demo: Demonstration) -> tuple[np.ndarray, np.ndarray]:
    """The demonstrator's head pitch (forward positive) and roll (to its left positive) ``(T,)`` [rad], in
    its body frame; NaN where the neck and the head keypoints coincide."""
    R_world_body, _ = demo.body_frames()
    d = np.einsum("tji,tj->ti", R_world_body, demo["head"] - demo["neck"])
    norm = np.linalg.norm(d, axis=1)
    d = np.where(norm[:, None] > 1e-9, d, np.nan)
    pitch = np.arctan2(d[:, 0], d[:, 2])
    roll = np.arctan2(d[:, 1], np.hypot(d[:, 0], d[:, 2]))
    return pitch, roll


def head_joints(robot: Robot) -> dict[str, tuple[str, float]]:
    """``{"pitch": (joint, sign), "roll": (joint, sign)}`` of the robot's head (either may be missing): the
    first head joint whose axis at the neutral posture is along the base's y (x), and the sign that turns
    the demonstrator's angle into the joint's (a forward nod, a tilt to the left, alike)."""
    model = robot.model
    data = model.createData()
    pin.forwardKinematics(model, data, robot.q_neutral)
    out: dict[str, tuple[str, float]] = {}
    for name in robot.spec.head:
        j = robot.joint_id(name)
        axis = data.oMi[j].rotation @ joint_axis(model, j)
        if abs(float(axis[1])) > 0.9 and "pitch" not in out:
            out["pitch"] = (name, float(np.sign(axis[1])))  # about +y, +z turns towards +x: forward
        elif abs(float(axis[0])) > 0.9 and "roll" not in out:
            out["roll"] = (name, -float(np.sign(axis[0])))  # about +x, +z turns towards -y: to the right
    return out


def head_angles(demo: Demonstration, robot: Robot) -> dict[str, np.ndarray]:
    """Per head joint moved, its angle ``(T,)`` [rad]: the demonstrator's pitch and roll
    (:func:`demonstrator_head`) on the robot's nodding and tilting joints (:func:`head_joints`); a frame
    without a head direction keeps the joint's neutral value. Empty without head joints or keypoints."""
    if not robot.spec.head or "head" not in demo.keypoints or "neck" not in demo.keypoints:
        return {}
    pitch, roll = demonstrator_head(demo)
    model = robot.model
    out: dict[str, np.ndarray] = {}
    for kind, angle in (("pitch", pitch), ("roll", roll)):
        if kind not in (joints := head_joints(robot)):
            continue
        name, sign = joints[kind]
        i = model.joints[robot.joint_id(name)].idx_q
        lo, hi = float(model.lowerPositionLimit[i]) + LIMIT_MARGIN, float(model.upperPositionLimit[i]) - LIMIT_MARGIN
        neutral = float(robot.q_neutral[i])
        out[name] = np.clip(np.where(np.isfinite(angle), sign * angle, neutral), lo, hi)
    return out
