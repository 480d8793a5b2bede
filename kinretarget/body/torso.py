"""The robot's torso pitch and roll from the demonstrator's spine, and the frame its arms are read in.

The demonstrator's *chest* frame (:meth:`~kinretarget.demonstration.Demonstration.chest_frames`: z from
the pelvis to the neck, y the shoulder line made orthogonal to z) leans; its *body* frame
(:meth:`~kinretarget.demonstration.Demonstration.body_frames`: z up, y the shoulder line made horizontal)
does not. The spine's direction in the body frame is the lean.

The robot's lean joints are the torso joints (:attr:`~kinretarget.specs.RobotSpec.torso`) whose axis at the
neutral posture is along the base's y (pitch) or x (roll), after the yaw joint that
:mod:`kinretarget.body.targets` turns (its frame after the yaw is the demonstrator's body frame). In chain
order, each takes the angle that brings the robot's chest axis nearest the demonstrator's spine, given the
joints before it (closed form, :func:`lean_angles`), clipped :data:`LIMIT_MARGIN` inside its limits, then
each step capped at the joint's velocity limit. The spine's direction is smoothed first by a Gaussian of
:data:`SMOOTHING` (a BVH's joint positions are clean: on the CMU clip it moves the lean by 0.06 degrees
rms; it takes the frame-to-frame jitter of marker data).

The arms are then read in the frame that leans as the robot does (:attr:`TorsoLean.R_world_arms`: the body
frame turned by the robot's achieved lean), and so is the head (:func:`chest_head_angles`). Where the
joints take the whole lean, the robot's arms relative to its chest are the demonstrator's relative to its
chest; where a limit stops them, the arms keep their direction in the world, as an upright torso's do.

A robot without lean joints (romeo, hoap), or a demonstration without a spine (no pelvis/torso or no
neck/head), gets ``None``: the torso stays upright and the arms are read in the body frame, as before.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from kinretarget.body.ankles import joint_axis
from kinretarget.body.head import LIMIT_MARGIN, head_joints

if TYPE_CHECKING:
    from kinretarget.demonstration import Demonstration
    from kinretarget.robots import Robot

__all__ = [
    "LIMIT_MARGIN",
    "SMOOTHING",
    "LeanJoint",
    "TorsoLean",
    "chest_head_angles",
    "demonstrator_spine",
    "lean_angles",
    "lean_joints",
    "lean_rotations",
    "torso_lean",
]

#: the Gaussian's standard deviation that smooths the spine's direction [s]
SMOOTHING = 0.025
_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class LeanJoint:
    """A torso joint that leans the chest.

    Attributes:
        name: the joint.
        kind: ``"pitch"`` (axis along the base's y) or ``"roll"`` (along x).
        axis: its axis ``(3,)`` in the base frame at the neutral posture.
        idx_q: its index in the configuration.
        lower: its lower limit, :data:`LIMIT_MARGIN` inside [rad].
        upper: its upper limit, likewise [rad].
        velocity: its velocity limit [rad/s].
        neutral: its neutral value [rad].
    """

    name: str
    kind: str
    axis: np.ndarray
    idx_q: int
    lower: float
    upper: float
    velocity: float
    neutral: float


@dataclass(frozen=True)
class TorsoLean:
    """The demonstrator's lean and what the robot's torso takes of it, per frame.

    Attributes:
        pitch: ``(T,)`` the demonstrator's forward lean in its body frame [rad] (NaN: no spine).
        roll: ``(T,)`` its lean to its left [rad].
        angles: per lean joint, its value ``(T,)`` [rad].
        limited: per lean joint, ``(T,)`` frames where its limits or its velocity limit stopped it short.
        R_world_arms: ``(T, 3, 3)`` the frame the arms are read in: the body frame leaning as the robot.
    """

    pitch: np.ndarray
    roll: np.ndarray
    angles: dict[str, np.ndarray]
    limited: dict[str, np.ndarray]
    R_world_arms: np.ndarray

    def summary(self) -> dict[str, Any]:
        """The demonstrator's lean and the joints' angles [deg] and limited shares, as plain numbers."""

        def stats(a: np.ndarray) -> dict[str, float]:
            a = np.degrees(np.abs(a[np.isfinite(a)])) if np.isfinite(a).any() else np.zeros(1)
            return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "max": float(a.max())}

        return {
            "demonstrator_pitch_deg": stats(self.pitch),
            "demonstrator_roll_deg": stats(self.roll),
            "joints_deg": {name: stats(a) for name, a in self.angles.items()},
            "limited_share": {name: float(v.mean()) for name, v in self.limited.items()},
        }


def lean_joints(robot: Robot) -> tuple[LeanJoint, ...]:
    """The robot's first pitching and first rolling torso joints, in chain order (empty if none)."""
    model = robot.model
    data = model.createData()
    pin.forwardKinematics(model, data, robot.q_neutral)
    found: dict[str, LeanJoint] = {}
    for name in robot.spec.torso:
        j = robot.joint_id(name)
        axis = data.oMi[j].rotation @ joint_axis(model, j)
        kind = "pitch" if abs(float(axis[1])) > 0.9 else "roll" if abs(float(axis[0])) > 0.9 else ""
        if not kind or kind in found:
            continue  # the yaw joint is the targets' (the twist of the shoulders against the hips)
        i, v = model.joints[j].idx_q, model.joints[j].idx_v
        found[kind] = LeanJoint(
            name=name,
            kind=kind,
            axis=axis / np.linalg.norm(axis),
            idx_q=i,
            lower=float(model.lowerPositionLimit[i]) + LIMIT_MARGIN,
            upper=float(model.upperPositionLimit[i]) - LIMIT_MARGIN,
            velocity=float(model.velocityLimit[v]),
            neutral=float(robot.q_neutral[i]),
        )
    return tuple(sorted(found.values(), key=lambda joint: robot.joint_id(joint.name)))  # parents first


def demonstrator_spine(demo: Demonstration) -> np.ndarray | None:
    """The demonstrator's spine direction ``(T, 3)`` (unit) in its body frame, smoothed over
    :data:`SMOOTHING`; NaN where the keypoints do not give one; ``None`` without spine keypoints."""
    names = demo.keypoints
    if not ({"pelvis", "torso"} & set(names) and {"neck", "head"} & set(names)):
        return None
    R_world_body, _ = demo.body_frames()
    with np.errstate(invalid="ignore", divide="ignore"):  # coincident keypoints: NaN, handled below
        z_world = demo.chest_frames()[:, :, 2]
    z = np.einsum("tji,tj->ti", R_world_body, z_world)
    ok = np.isfinite(z).all(axis=1)
    if demo.n_frames > 1 and ok.any():
        dt = float(np.median(np.diff(demo.time)))
        filled = np.where(ok[:, None], z, z[ok].mean(axis=0))  # a gap does not spread NaN through the filter
        z = gaussian_filter1d(filled, SMOOTHING / max(dt, 1e-9), axis=0, mode="nearest")
        z[~ok] = np.nan
    with np.errstate(invalid="ignore"):
        out: np.ndarray = z / np.linalg.norm(z, axis=1, keepdims=True)
    return out


def _turn(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations ``(T, 3, 3)`` by ``angle (T,)`` [rad] about the unit ``axis (3,)``."""
    out: np.ndarray = Rotation.from_rotvec(np.outer(angle, axis)).as_matrix()
    return out


def lean_angles(spine: np.ndarray, joints: tuple[LeanJoint, ...]) -> dict[str, np.ndarray]:
    """Per lean joint (in chain order), the angle ``(T,)`` [rad] that brings the chest's axis nearest
    ``spine (T, 3)`` (body frame) given the joints before it, clipped to its limits (neutral where the spine
    is NaN).

    Each joint turns ``up`` about its axis ``a`` towards ``a × up``; the best angle for a remaining direction
    ``w`` is ``atan2(w · (a × up), w · up)``, and ``w`` is then turned back by the angle taken. With a roll
    then a pitch (g1) that is the exact roll-pitch decomposition of the spine; with a pitch alone (talos),
    the spine's lean projected on the sagittal plane.
    """
    w = spine.copy()
    ok = np.isfinite(w).all(axis=1)
    w[~ok] = _UP
    out: dict[str, np.ndarray] = {}
    for joint in joints:
        side = np.cross(joint.axis, _UP)
        best = np.arctan2(w @ side, w @ _UP)
        angle = np.clip(np.where(ok, joint.neutral + best, joint.neutral), joint.lower, joint.upper)
        out[joint.name] = angle
        w = np.einsum("tji,tj->ti", _turn(joint.axis, angle - joint.neutral), w)  # what the later joints take
    return out


def _rate_limited(angle: np.ndarray, time: np.ndarray, speed: float) -> np.ndarray:
    """``angle (T,)`` [rad] followed with steps of at most ``speed`` [rad/s] over the steps of ``time`` [s]."""
    step = speed * np.diff(time)
    jumps = np.abs(np.diff(angle)) > step
    if not jumps.any():
        return angle
    out = angle.copy()
    for t in range(1, angle.size):  # rare (human leans are far below the joints' limits): a plain loop
        out[t] = min(max(angle[t], out[t - 1] - step[t - 1]), out[t - 1] + step[t - 1])
    return out


def lean_rotations(joints: tuple[LeanJoint, ...], angles: dict[str, np.ndarray]) -> np.ndarray:
    """The chest's rotation ``(T, 3, 3)`` relative to its neutral posture (after the yaw joint) for the lean
    joints' ``angles``: the product of each joint's turn, in chain order."""
    T = next(iter(angles.values())).shape[0]
    R = np.broadcast_to(np.eye(3), (T, 3, 3))
    for joint in joints:
        R = R @ _turn(joint.axis, angles[joint.name] - joint.neutral)
    return np.array(R)


def torso_lean(demo: Demonstration, robot: Robot) -> TorsoLean | None:
    """The robot's lean joints' angles for ``demo`` and the frame its arms are read in (see the module);
    ``None`` without lean joints or spine keypoints (the torso stays upright, as before)."""
    joints = lean_joints(robot)
    spine = demonstrator_spine(demo) if joints else None
    if spine is None:
        return None
    clipped = lean_angles(spine, joints)
    unclipped = lean_angles(spine, tuple(_unlimited(j) for j in joints))
    time = np.asarray(demo.time, dtype=float)
    angles = {j.name: _rate_limited(clipped[j.name], time, j.velocity) for j in joints}
    limited = {name: np.abs(angles[name] - unclipped[name]) > 1e-6 for name in angles}
    R_world_body, _ = demo.body_frames()
    return TorsoLean(
        pitch=np.arctan2(spine[:, 0], spine[:, 2]),
        roll=np.arctan2(spine[:, 1], np.hypot(spine[:, 0], spine[:, 2])),
        angles=angles,
        limited=limited,
        R_world_arms=R_world_body @ lean_rotations(joints, angles),
    )


def _unlimited(joint: LeanJoint) -> LeanJoint:
    """``joint`` without position limits (what the demonstrator's lean would need)."""
    return LeanJoint(joint.name, joint.kind, joint.axis, joint.idx_q, -np.inf, np.inf, joint.velocity, joint.neutral)


def chest_head_angles(demo: Demonstration, robot: Robot, R_world_chest: np.ndarray) -> dict[str, np.ndarray]:
    """Per head joint moved, its angle ``(T,)`` [rad]: as :func:`~kinretarget.body.head.head_angles`, with the
    head's direction read in the robot's leaning chest frame ``R_world_chest (T, 3, 3)`` instead of the
    upright body frame (a bow the torso takes is not nodded a second time by the head)."""
    if not robot.spec.head or "head" not in demo.keypoints or "neck" not in demo.keypoints:
        return {}
    d = np.einsum("tji,tj->ti", R_world_chest, demo["head"] - demo["neck"])
    d = np.where(np.linalg.norm(d, axis=1)[:, None] > 1e-9, d, np.nan)
    pitch = np.arctan2(d[:, 0], d[:, 2])
    roll = np.arctan2(d[:, 1], np.hypot(d[:, 0], d[:, 2]))
    model = robot.model
    out: dict[str, np.ndarray] = {}
    joints = head_joints(robot)
    for kind, angle in (("pitch", pitch), ("roll", roll)):
        if kind not in joints:
            continue
        name, sign = joints[kind]
        i = model.joints[robot.joint_id(name)].idx_q
        lo, hi = float(model.lowerPositionLimit[i]) + LIMIT_MARGIN, float(model.upperPositionLimit[i]) - LIMIT_MARGIN
        out[name] = np.clip(np.where(np.isfinite(angle), sign * angle, float(robot.q_neutral[i])), lo, hi)
    return out
