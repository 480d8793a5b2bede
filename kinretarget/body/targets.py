"""The robot's pelvis and ankle targets from a demonstration: scaled by leg length, feet on the ground.

Per frame (all lengths scaled by ``s`` = robot leg length / demonstrator leg length, about the point of
the floor under the demonstrator's hips in the first frame, which becomes the world origin):

1. **heading**: the robot's base turns with the demonstrator's hips and stays upright (its pelvis does not
   tilt); a torso yaw joint (``RobotSpec.torso``, the one whose axis is vertical) takes the twist of the
   shoulders against the hips, within its limits, so that the shoulders turn with the demonstrator's body
   frame (:meth:`~kinretarget.demonstration.Demonstration.body_frames`, from the shoulders): the frame the
   arms are retargeted in. What the joint cannot take (a robot without one, a twist beyond its limits)
   turns the base instead.
2. **hips**: the robot's hip centre goes where the demonstrator's is, scaled; its height above the
   robot's ankle height is the demonstrator's hip height above its ankles' ground height, scaled.
3. **ankles**: likewise; never below the robot's ankle height (the foot's sole on the floor). During a
   stance phase (:func:`~kinretarget.body.stance.detect_stance`) the ankle target is locked where the
   phase began, at the ankle height: the foot does not slide; after the phase the target returns to the
   demonstration's over ``blend`` seconds. In swing the sole keeps at least
   :func:`~kinretarget.body.stance.swing_lift` above the floor (``clearance``, scaled): a foot the
   demonstrator drags along the ground between two stances steps instead.
4. **reach**: where an ankle target is beyond its leg's reach, the pelvis is lowered (smoothly, over a
   few frames around the need) until both reach; what is still out of reach (a step wider than the
   robot's legs) is brought onto the reach sphere and flagged.
5. **lean**: the torso's pitch and roll joints take the lean of the demonstrator's spine in its body frame
   (:func:`~kinretarget.body.torso.torso_lean`); the arms and the head are then read in the body frame
   leaning as the robot's chest does (``BodyTargets.lean``).
6. **head**: the robot's nodding and tilting head joints take the demonstrator's head pitch and roll in
   its body frame (:func:`~kinretarget.body.head.head_angles`), leaning with the torso where it leans.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.ndimage import maximum_filter1d, uniform_filter1d

from kinretarget.arms import Arm
from kinretarget.body.ankles import joint_axis
from kinretarget.body.head import head_angles
from kinretarget.body.stance import (
    DEFAULT_STANCE,
    SWING_CLEARANCE,
    SWING_RISE,
    StanceParams,
    demonstrator_ground,
    detect_stance,
    phases,
    smoothstep,
    stance_distance,
    swing_lift,
)
from kinretarget.body.torso import TorsoLean, chest_head_angles, torso_lean
from kinretarget.demonstration import Demonstration
from kinretarget.errors import InvalidInputError
from kinretarget.robots import Robot

__all__ = ["BodyTargets", "body_targets", "leg_length"]

_SIDES = ("left", "right")
_KNEE_BIAS = 0.02  # [m] see _knee_direction
_FEET_GAP = 0.03  # [m] the least room between the soles' inner edges, side to side
_PIVOT = 0.6  # [rad] how far the base may turn from a stance foot before the foot pivots with it
_REACH_SHARE = 0.98  # of the leg's full reach: a straight knee is on its limit and singular


@dataclass(frozen=True)
class BodyTargets:
    """What the robot's pelvis and feet should do, per frame.

    Attributes:
        time: ``(T,)`` [s].
        scale: robot leg length / demonstrator leg length.
        torso: per torso joint moved, its angle ``(T,)`` [rad] (the yaw: the twist of the shoulders against
            the hips; the pitch and roll: the spine's lean).
        R_world_base: ``(T, 3, 3)`` the base's orientation (a turn about z).
        p_world_base: ``(T, 3)`` the base's position [m].
        p_world_ankle: per side ``(T, 3)`` the ankle's target [m].
        p_base_knee: per side ``(T, 3)`` the demonstrator's knee relative to its hip, in the base's axes
            [m, unscaled]: the direction the robot's knee should point.
        n_world_sole: per side ``(T, 3)`` the wanted sole normal (up in stance).
        stance: per side ``(T,)`` the demonstrator's stance phases.
        lowered: ``(T,)`` how far the pelvis was lowered so that the legs reach [m].
        out_of_reach: per side ``(T,)`` frames whose ankle target was brought into reach.
        head: per head joint moved, its angle ``(T,)`` [rad] (:func:`~kinretarget.body.head.head_angles`).
        lean: the torso's lean and the frame the arms are read in (``None``: upright, the body frame).
    """

    time: np.ndarray
    scale: float
    torso: dict[str, np.ndarray]
    R_world_base: np.ndarray
    p_world_base: np.ndarray
    p_world_ankle: dict[str, np.ndarray]
    p_base_knee: dict[str, np.ndarray]
    n_world_sole: dict[str, np.ndarray]
    stance: dict[str, np.ndarray]
    lowered: np.ndarray
    out_of_reach: dict[str, np.ndarray]
    head: dict[str, np.ndarray] = field(default_factory=dict)
    lean: TorsoLean | None = None

    def p_base_ankle(self, side: str) -> np.ndarray:
        """The ankle target in the base frame ``(T, 3)`` [m]: the leg's IK target in the model frame."""
        d = self.p_world_ankle[side] - self.p_world_base
        out: np.ndarray = np.einsum("tji,tj->ti", self.R_world_base, d)
        return out

    def n_base_sole(self, side: str) -> np.ndarray:
        """The wanted sole normal in the base frame ``(T, 3)``."""
        out: np.ndarray = np.einsum("tji,tj->ti", self.R_world_base, self.n_world_sole[side])
        return out


def leg_length(demo: Demonstration) -> float:
    """The demonstrator's leg length [m]: the median over frames and legs of hip-knee plus knee-ankle."""
    lengths = [
        np.linalg.norm(demo[f"{s}_knee"] - demo[f"{s}_hip"], axis=1)
        + np.linalg.norm(demo[f"{s}_ankle"] - demo[f"{s}_knee"], axis=1)
        for s in _SIDES
    ]
    return float(np.median(np.concatenate(lengths)))


def _knee_direction(demo: Demonstration, side: str, stance: np.ndarray, yaw_base: np.ndarray) -> np.ndarray:
    """Where the robot's knee should point ``(T, 3)`` [a direction].

    In swing: the demonstrator's knee's offset from its own hip-ankle line (the robot's leg points
    elsewhere: the knee's position projected on the robot's knee circle would mostly measure that
    difference), nudged ``_KNEE_BIAS`` forward along its foot (where the leg is straight that offset is
    noise, and the foot says where the knee points).

    In stance: along the foot, whose yaw the knee's swivel sets. The foot keeps the yaw it landed with
    while the base turns up to ``_PIVOT`` from it; beyond, it turns with the base, held ``_PIVOT`` away (a
    person who turns on the spot pivots on its feet; locked throughout, the robot's hip would take the
    whole turn, up to 2 rad of hip yaw on the CMU clip; following the demonstrator's foot throughout, the
    stance feet of the CMU clip turned 60 degrees back and forth and slid in PyBullet).
    """
    forward = demo[f"{side}_toe"] - demo[f"{side}_ankle"]
    forward[:, 2] = 0.0
    forward /= np.maximum(np.linalg.norm(forward, axis=1), 1e-9)[:, None]
    axis = demo[f"{side}_ankle"] - demo[f"{side}_hip"]
    axis /= np.maximum(np.linalg.norm(axis, axis=1), 1e-9)[:, None]
    knee = demo[f"{side}_knee"] - demo[f"{side}_hip"]
    offset = knee - np.sum(knee * axis, axis=1, keepdims=True) * axis
    out: np.ndarray = offset + _KNEE_BIAS * forward
    yaw_foot = np.arctan2(forward[:, 1], forward[:, 0])
    for a, b, on in phases(stance):
        if not on:
            continue
        yaw = float(yaw_foot[a])
        for t in range(a, b):
            relative = math.remainder(yaw - float(yaw_base[t]), 2.0 * math.pi)
            yaw = float(yaw_base[t]) + min(max(relative, -_PIVOT), _PIVOT)
            out[t] = (math.cos(yaw), math.sin(yaw), 0.0)
    return out


def _reach(leg: Arm) -> tuple[float, float]:
    """The nearest and farthest the ankle gets from the hip centre within the knee's limits [m] (the
    chain's ``reach`` ignores the limits; a knee that cannot straighten shortens the leg)."""
    knee = np.linspace(leg.lower[3], leg.upper[3], 181)
    q = np.zeros((knee.size, 4))
    q[:, 3] = knee
    ankle, _ = leg.forward_fast(q)
    d = np.linalg.norm(ankle - leg.shoulder, axis=1)
    return float(d.min()), float(d.max())


def _check_legs(demo: Demonstration) -> None:
    missing = [f"{s}_{p}" for s in _SIDES for p in ("hip", "knee", "ankle", "toe") if f"{s}_{p}" not in demo.keypoints]
    if missing:
        raise InvalidInputError(
            f"demonstration {demo.source!r} has no {', '.join(missing)}, so its legs cannot be retargeted; read it "
            "with a skeleton preset that names the legs (cmu, bandai, mixamo) or give those keypoints, or "
            "retarget its arms only (body='arms')"
        )


def _ease(n: int) -> np.ndarray:
    """``n`` weights rising smoothly from 0 to 1 (both ends excluded)."""
    out: np.ndarray = 0.5 - 0.5 * np.cos(np.pi * (np.arange(1, n + 1) / (n + 1)))
    return out


def _locked(p: np.ndarray, stance: np.ndarray, z_ground: float, blend: int) -> np.ndarray:
    """The ankle path ``p (T, 3)`` locked in each stance phase where it began (z at the ground), eased from
    ``p`` onto the lock over ``blend`` frames before the phase and back to ``p`` over ``blend`` after it (a
    foot does not drop onto the floor in one frame)."""
    out = p.copy()
    runs = [(a, b) for a, b, on in phases(stance) if on]
    locks = []
    for a, b in runs:
        lock = np.array([p[a, 0], p[a, 1], z_ground])
        out[a:b] = lock
        locks.append(lock)
    for _, b in runs:  # out of each stance, from the lock back to the demonstration
        n = min(blend, p.shape[0] - b)
        if n > 0:
            w = _ease(n)[:, None]
            out[b : b + n] = (1.0 - w) * out[b - 1] + w * p[b : b + n]
    for (a, _), lock in zip(runs, locks, strict=True):  # into each stance, onto its lock
        n = min(blend, a)
        if n > 0:
            before = ~stance[a - n : a]
            w = _ease(n)[:, None]
            eased = (1.0 - w) * out[a - n : a] + w * lock
            out[a - n : a][before] = eased[before]
    return out


def _sole_normals(demo: Demonstration, side: str, stance: np.ndarray, blend: int) -> np.ndarray:
    """The sole normal per frame: up in stance; in swing tilted by the demonstrator's foot pitch (the
    ankle-to-toe line against its median in stance) about the foot's horizontal side axis, eased in and
    out over ``blend`` frames around each stance (a foot does not flatten in one frame)."""
    f = demo[f"{side}_toe"] - demo[f"{side}_ankle"]
    horizontal = np.linalg.norm(f[:, :2], axis=1)
    pitch = np.arctan2(-f[:, 2], np.maximum(horizontal, 1e-9))
    rest = float(np.median(pitch[stance])) if stance.any() else float(np.median(pitch))
    x = np.minimum(stance_distance(stance) / max(blend, 1), 1.0)
    phi = (pitch - rest) * smoothstep(x)  # 0 in stance, 1 from blend frames away
    forward = f[:, :2] / np.maximum(horizontal, 1e-9)[:, None]
    n = np.zeros((f.shape[0], 3))
    n[:, :2] = np.sin(phi)[:, None] * forward
    n[:, 2] = np.cos(phi)
    return n


def _tilted_lift(n: np.ndarray, p_ankle_sole: np.ndarray) -> np.ndarray:
    """Per frame, the height ``(T,)`` [m] the ankle must keep so that a sole whose corners are
    ``p_ankle_sole (k, 3)`` (relative to the ankle, world axes, flat), turned from up to the normal
    ``n (T, 3)`` by the shortest rotation, keeps every corner above the ground."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, n)  # sin(angle) * unit axis
    s = np.linalg.norm(axis, axis=1)
    c = n[:, 2]
    k = axis / np.maximum(s, 1e-12)[:, None]
    # Rodrigues' rotation of each corner, z component only
    dot = p_ankle_sole @ k.T  # (corners, T)
    cross_z = k[:, 0][None, :] * p_ankle_sole[:, 1:2] - k[:, 1][None, :] * p_ankle_sole[:, 0:1]
    rz = p_ankle_sole[:, 2:3] * c[None, :] + cross_z * s[None, :] + k[:, 2][None, :] * dot * (1.0 - c[None, :])
    out: np.ndarray = -rz.min(axis=0)
    return out


def _lowering(d: dict[str, np.ndarray], reach: Mapping[str, float], dt: float) -> np.ndarray:
    """How far to lower the pelvis per frame so that each leg vector ``d (T, 3)`` (hip to ankle target,
    world) is within its ``reach`` [m], smoothed (a max over ~0.2 s, then a mean) and never less than
    needed."""
    need = np.zeros(next(iter(d.values())).shape[0])
    for side, v in d.items():
        r = reach[side]
        flat = np.sum(v[:, :2] ** 2, axis=1)
        room = np.sqrt(np.maximum(r * r - flat, 0.0))
        need = np.maximum(need, -v[:, 2] - room)  # v_z < 0: the ankle is below the hip
    need = np.maximum(need, 0.0)
    w = max(1, round(0.2 / dt))
    smooth = uniform_filter1d(maximum_filter1d(need, 2 * w + 1, mode="nearest"), 2 * w + 1, mode="nearest")
    out: np.ndarray = np.maximum(smooth, need)
    return out


def _yaw(R: np.ndarray) -> np.ndarray:
    """The heading ``(T,)`` [rad] of frames ``R (T, 3, 3)`` whose x is forward."""
    out: np.ndarray = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    return out


def _turn(yaw: np.ndarray) -> np.ndarray:
    """Turns about z ``(T, 3, 3)`` by ``yaw (T,)`` [rad]."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.zeros((yaw.size, 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    return R


def _torso_yaw(robot: Robot) -> tuple[str, float, float, float] | None:
    """The robot's torso yaw joint: its name, the sign of its axis' z, its limits [rad]; None if it has none."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, robot.q_neutral)
    for name in robot.spec.torso:
        j = robot.joint_id(name)
        axis = data.oMi[j].rotation @ joint_axis(robot.model, j)
        if abs(float(axis[2])) > 0.9:
            i = robot.model.joints[j].idx_q
            lo, hi = float(robot.model.lowerPositionLimit[i]), float(robot.model.upperPositionLimit[i])
            return name, float(np.sign(axis[2])), lo, hi
    return None


def _headings(demo: Demonstration, robot: Robot) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The base's orientation ``(T, 3, 3)`` and the torso yaw joint's angle (step 1)."""
    R_body, _ = demo.body_frames()
    hips = demo["left_hip"] - demo["right_hip"]
    yaw_hips = np.arctan2(hips[:, 1], hips[:, 0]) - np.pi / 2.0
    twist = np.angle(np.exp(1j * (_yaw(R_body) - yaw_hips)))
    joint = _torso_yaw(robot)
    if joint is None:
        return R_body, {}
    name, sign, lo, hi = joint
    angle = np.clip(sign * twist, lo, hi)
    return R_body @ _turn(-sign * angle), {name: angle}


def _keep_apart(
    p: dict[str, np.ndarray], R: np.ndarray, p_world_base: np.ndarray, p_ankle_sole: Mapping[str, np.ndarray]
) -> None:
    """Ankle paths ``p`` (per side ``(T, 3)``, world) moved apart sideways, in the base's axes and in place,
    where the left one is not at least ``_FEET_GAP`` plus half of each sole's width left of the right one.

    A person's feet can stand one in front of the other, or cross; scaled from a robot's wider hips they
    put its legs into each other, and no pose on the knee circle is then free (talos on a Bandai bye-bye:
    the right leg held from the first frame to the last while the base moved on).
    """
    width = {k: float(np.ptp(np.asarray(p_ankle_sole[k])[:, 1])) for k in _SIDES}
    gap = _FEET_GAP + 0.5 * (width["left"] + width["right"])
    y = {k: np.einsum("ti,ti->t", R[:, :, 1], p[k] - p_world_base) for k in _SIDES}  # the base's y of each
    short = np.maximum(gap - (y["left"] - y["right"]), 0.0)
    for k, sign in (("left", 0.5), ("right", -0.5)):
        p[k] += (sign * short)[:, None] * R[:, :, 1]


def _into_reach(ankle: np.ndarray, hip: np.ndarray, leg: Arm) -> np.ndarray:
    """Ankle targets ``(T, 3)`` farther from ``hip (T, 3)`` than the leg reaches (or nearer than a fully
    bent knee allows) moved onto that sphere along their direction, in place; returns the ``(T,)`` frames
    moved."""
    near_limit, far_limit = _reach(leg)
    v = ankle - hip
    n = np.linalg.norm(v, axis=1)
    far = n > _REACH_SHARE * far_limit * (1.0 + 1e-9)
    near = n < near_limit * 1.05
    fix = far | near
    if fix.any():
        length = np.where(far, _REACH_SHARE * far_limit, near_limit * 1.05)
        ankle[fix] = hip[fix] + v[fix] * (length[fix] / np.maximum(n[fix], 1e-12))[:, None]
    return fix


def _scale(demo: Demonstration, robot: Robot) -> float:
    """The robot's leg length over the demonstrator's.

    Raises:
        InvalidInputError: the demonstrator's legs have no length.
    """
    length = leg_length(demo)
    if not (math.isfinite(length) and length > 1e-3):
        raise InvalidInputError(f"demonstration {demo.source!r}: its legs have no length; check the leg keypoints")
    return float(np.mean([robot.legs[k].upper_arm_length + robot.legs[k].forearm_length for k in _SIDES])) / length


def _base_path(
    demo: Demonstration, R: np.ndarray, s: float, c_hips: np.ndarray, ground: float, z_ankle: float
) -> np.ndarray:
    """The base's position ``(T, 3)`` [m] that puts the robot's hip centre (``c_hips (3,)`` in the base
    frame) where the demonstrator's is, scaled by ``s`` about the floor under its first frame's hips, its
    height above the robot's ankle height ``z_ankle`` [m] the scaled height above the demonstrator's
    ankles' ``ground`` [m]."""
    hips = 0.5 * (demo["left_hip"] + demo["right_hip"])
    p_world_hips = s * (hips - np.array([hips[0, 0], hips[0, 1], ground]))
    p_world_hips[:, 2] += z_ankle
    out: np.ndarray = p_world_hips - np.einsum("tij,j->ti", R, c_hips)
    return out


def body_targets(
    demo: Demonstration,
    robot: Robot,
    p_ankle_sole: Mapping[str, np.ndarray],
    *,
    stance_params: StanceParams = DEFAULT_STANCE,
    blend: float = 0.1,
    clearance: float = SWING_CLEARANCE,
) -> BodyTargets:
    """The robot's base and ankle targets for ``demo`` (see the module's steps).

    Args:
        demo: the demonstration, with leg keypoints.
        robot: the robot, with legs.
        p_ankle_sole: per side, the corners ``(k, 3)`` [m] of the robot's sole relative to its ankle point,
            in world axes at the neutral posture (flat: the ankle height is minus their z).
        stance_params: the stance detection's thresholds.
        blend: how long a foot takes to return to the demonstration after a stance [s].
        clearance: the least height of a swinging sole above the floor once it has risen, in the
            demonstrator's metres (scaled with the legs; 0: none) [m].

    Raises:
        InvalidInputError: the demonstration or the robot has no legs; ``clearance`` is negative.
    """
    _check_legs(demo)
    ankle_height = {k: float(-np.asarray(p_ankle_sole[k])[:, 2].min()) for k in _SIDES}
    if not robot.legs:
        raise InvalidInputError(f"robot {robot.name!r} has no legs in its spec; retarget its arms only")
    T = demo.n_frames
    dt = float(np.median(np.diff(demo.time))) if T > 1 else 1.0 / 30.0
    legs = robot.legs
    s = _scale(demo, robot)
    R, torso = _headings(demo, robot)
    stance = detect_stance(demo, stance_params)
    c = {k: legs[k].shoulder for k in _SIDES}  # the hip centres in the base frame
    ground = demonstrator_ground(demo, stance_params)["ankle"]
    p_world_base = _base_path(
        demo, R, s, 0.5 * (c["left"] + c["right"]), ground, float(np.mean(list(ankle_height.values())))
    )
    frames = max(1, round(blend / dt))
    rise = max(1, round(SWING_RISE / dt))
    # the leg vectors scaled from the robot's own hips: its feet keep its hip width, not the person's
    swing = {
        k: p_world_base + np.einsum("tij,j->ti", R, c[k]) + s * (demo[f"{k}_ankle"] - demo[f"{k}_hip"]) for k in _SIDES
    }
    _keep_apart(swing, R, p_world_base, p_ankle_sole)
    ankles, normals = {}, {}
    for k in _SIDES:
        normals[k] = _sole_normals(demo, k, stance[k], frames)
        n_base = np.einsum("tji,tj->ti", R, normals[k])  # the corners are in the base's axes
        lift = _tilted_lift(n_base, np.asarray(p_ankle_sole[k], dtype=float))
        ankles[k] = _locked(swing[k], stance[k], ankle_height[k], frames)
        # never below the floor: a flat sole at the ankle height, a tilted one higher (its toe or heel); in
        # swing at least the clearance higher
        ankles[k][:, 2] = np.maximum(ankles[k][:, 2], lift + swing_lift(stance[k], s * clearance, rise))
    reach = {k: _REACH_SHARE * _reach(legs[k])[1] for k in _SIDES}
    hip_world = {k: p_world_base + np.einsum("tij,j->ti", R, c[k]) for k in _SIDES}
    lowered = _lowering({k: ankles[k] - hip_world[k] for k in _SIDES}, reach, dt)
    down = lowered[:, None] * np.array([0.0, 0.0, 1.0])
    p_world_base = p_world_base - down
    out_of_reach = {k: _into_reach(ankles[k], hip_world[k] - down, legs[k]) for k in _SIDES}
    knees = {k: np.einsum("tji,tj->ti", R, _knee_direction(demo, k, stance[k], _yaw(R))) for k in _SIDES}
    lean = torso_lean(demo, robot)
    return BodyTargets(
        time=np.asarray(demo.time, dtype=float),
        scale=s,
        torso=torso | (lean.angles if lean is not None else {}),
        R_world_base=R,
        p_world_base=p_world_base,
        p_world_ankle=ankles,
        p_base_knee=knees,
        n_world_sole=normals,
        stance=stance,
        lowered=lowered,
        out_of_reach=out_of_reach,
        head=head_angles(demo, robot) if lean is None else chest_head_angles(demo, robot, lean.R_world_arms),
        lean=lean,
    )
