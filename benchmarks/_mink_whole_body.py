"""GMR-style whole-body baseline: a mink differential-IK QP over every joint and the floating base.

The method of GMR (General Motion Retargeting, Ze et al. 2025), written for kinretarget's robots and
keypoints, as the baseline the whole-body retargeter is compared with in the same run:

1. :func:`human_targets` scales the human to the robot and turns its keypoints into per-frame targets of
   robot frames (pelvis pose, foot poses, hand and head positions);
2. :class:`MinkWholeBody` tracks them frame by frame with ``mink.solve_ik`` on a MuJoCo model of the
   robot's URDF (free joint for the base): weighted :class:`mink.FrameTask` s (position costs high on the
   pelvis and feet, medium on the hands, as GMR's tables), a small :class:`mink.PostureTask`, a
   :class:`mink.ConfigurationLimit`, a few QP steps per frame warm-started from the previous frame
   (GMR's rule: step while the task error drops by more than 1 mm, at most 10 steps), and returns
   Pinocchio-order configurations (:class:`QposMap` converts MuJoCo's ``qpos``). GMR runs two such stages
   per frame, its first table's tasks and then its second's; this baseline runs one, with the second
   table's weights (:class:`TaskWeights`), so it takes fewer QP steps per frame than GMR: it is the faster
   of the two, and a ratio against it understates one against GMR.

Scaling (:func:`human_targets`). One length ratio ``s = robot leg / human leg`` (hip centre - knee - ankle,
the human's median over the clip) scales the body about the world origin, ``S(p) = s p + dz e_z``, as GMR
scales about its root with one body factor; ``dz`` puts the lowest human ankle of the clip at the robot's
sole height (its foot frames' height above the lowest point of their collision geometry at the neutral
posture). Per frame, with the trunk frame ``R_trunk`` (y along the hip and shoulder lines, z from the hip
centre to the shoulder centre):

- pelvis (the root link): position ``S(hip centre) + R_trunk d``, ``d`` the robot's root from its hip
  centre at the neutral posture (the automatic counterpart of GMR's hand-set offsets); orientation
  ``R_trunk`` times the root's neutral orientation;
- feet (``LegSpec.foot_frame``): position ``S(ankle)``; orientation flat, turned by the yaw of the
  ankle -> toe direction;
- hands (``ArmSpec.wrist_frame``): position the robot's shoulder as the trunk carries it, plus the human's
  shoulder -> wrist vector scaled by ``robot arm / human arm`` (GMR scales arms by their own factor about
  the root; anchoring at the shoulder keeps the targets reachable on a robot whose shoulders are not where
  the scaled human's are);
- head: the link after the last head joint, or, for a robot without one, the point between its shoulders
  on the last torso link (the root without a torso); placed at the robot's neutral distance from its hip
  centre along the human's hip centre -> head (resp. shoulder centre) direction.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import mink
import mujoco
import numpy as np
import numpy.typing as npt
import pinocchio as pin
import qpsolvers
from _whole_body_metrics import PositionTarget, foot_geometry, sole_heights, stance_flags

from kinretarget.arms import Arm
from kinretarget.demonstration import Demonstration
from kinretarget.mujoco_model import FREE_JOINT_NAME, build_mujoco_model
from kinretarget.robots import Robot

__all__ = [
    "ROLES",
    "MinkWholeBody",
    "QposMap",
    "TargetFrame",
    "TaskWeights",
    "WholeBodyTargets",
    "human_targets",
    "target_frames",
    "world_legs",
]

ROLES = ("pelvis", "left_foot", "right_foot", "left_hand", "right_hand", "head")
"""The robot frames a target is given for."""
ORIENTED = ("pelvis", "left_foot", "right_foot")
"""The roles with an orientation target (the others are positions only)."""
SIDES = ("left", "right")
# [m or rad] the first frame, started from the neutral posture, is solved to convergence
_FIRST_MIN_IMPROVEMENT = 1e-7
# the QP solvers in order of preference (daqp: dense active-set, the fastest on these small dense QPs)
_SOLVER_PREFERENCE = ("daqp", "proxqp", "quadprog", "osqp", "clarabel", "cvxopt")


# -- the frames and the targets ---------------------------------------------------------------------


@dataclass(frozen=True)
class TargetFrame:
    """A point fixed in a robot link that a target is for.

    Attributes:
        frame: the link (Pinocchio BODY frame, MuJoCo body of the same name).
        p_frame_point: the point in the link's frame [m] ``(3,)``, zeros for the link origin.
    """

    frame: str
    p_frame_point: np.ndarray = field(default_factory=lambda: np.zeros(3))


def _child_link(robot: Robot, joint: str) -> str:
    """The link (BODY frame) a joint moves first."""
    jid = robot.joint_id(joint)
    return next(str(f.name) for f in robot.model.frames if f.parentJoint == jid and f.type == pin.FrameType.BODY)


def _neutral_frames(robot: Robot) -> pin.Data:
    """Pinocchio data with every frame placed at the neutral posture (base at the origin)."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q_neutral)
    return data


def target_frames(robot: Robot) -> dict[str, TargetFrame]:
    """The robot frame of each role (:data:`ROLES`); see the module docstring for the choice of the head.

    Raises:
        ValueError: the robot has no free base or lacks legs or arms on a side.
    """
    model = robot.model
    if robot.spec.base != "free" or model.joints[1].shortname() != "JointModelFreeFlyer":
        raise ValueError(f"robot {robot.name!r}: the whole-body baseline needs a free-flyer base")
    if set(robot.spec.legs) != set(SIDES) or set(robot.spec.arms) != set(SIDES):
        raise ValueError(f"robot {robot.name!r}: the whole-body baseline needs two legs and two arms")
    root = next(str(f.name) for f in model.frames if f.parentJoint == 1 and f.type == pin.FrameType.BODY)
    frames = {"pelvis": TargetFrame(root)}
    for side in SIDES:
        frames[f"{side}_foot"] = TargetFrame(robot.spec.legs[side].foot_frame)
        frames[f"{side}_hand"] = TargetFrame(robot.spec.arms[side].wrist_frame)
    if robot.spec.head:
        frames["head"] = TargetFrame(_child_link(robot, robot.spec.head[-1]))
    else:
        link = _child_link(robot, robot.spec.torso[-1]) if robot.spec.torso else root
        p_world_between = 0.5 * (robot.arms["left"].shoulder + robot.arms["right"].shoulder)
        frames["head"] = TargetFrame(link, _neutral_frames(robot).oMf[robot.frame_id(link)].actInv(p_world_between))
    return frames


@dataclass(frozen=True)
class WholeBodyTargets:
    """Per-frame targets of the robot frames of :func:`target_frames`, in the robot's world (z up) [m].

    Attributes:
        time: ``(T,)`` time stamps [s].
        frames: role -> the frame (and point) the target is for.
        p_world: role -> ``(T, 3)`` target positions [m].
        R_world: role -> ``(T, 3, 3)`` target orientations, for :data:`ORIENTED` roles.
        stance: ``(T, 2)`` stance flags of the human's left and right feet.
        leg_scale: robot leg over human leg length [-]: the body's scale.
        arm_scale: robot arm over human arm length [-]: the scale of the shoulder -> wrist vectors.
        ground_offset: ``dz`` added to every scaled height [m].
    """

    time: np.ndarray
    frames: Mapping[str, TargetFrame]
    p_world: Mapping[str, np.ndarray]
    R_world: Mapping[str, np.ndarray]
    stance: np.ndarray
    leg_scale: float
    arm_scale: float
    ground_offset: float

    @property
    def n_frames(self) -> int:
        """Number of frames ``T``."""
        return len(self.time)

    @property
    def dt(self) -> float:
        """Median frame period [s]."""
        return float(np.median(np.diff(self.time))) if len(self.time) > 1 else 1.0

    def position_targets(self, roles: Sequence[str] = ROLES) -> dict[str, PositionTarget]:
        """The position targets of ``roles``, as :func:`_whole_body_metrics.summary` takes them."""
        return {r: PositionTarget(self.frames[r].frame, self.p_world[r], self.frames[r].p_frame_point) for r in roles}

    def slice(self, start: int, stop: int) -> WholeBodyTargets:
        """The frames ``start:stop``."""
        s = slice(start, stop)
        return WholeBodyTargets(
            self.time[s],
            self.frames,
            {r: p[s] for r, p in self.p_world.items()},
            {r: R[s] for r, R in self.R_world.items()},
            self.stance[s],
            self.leg_scale,
            self.arm_scale,
            self.ground_offset,
        )


def _unit(v: np.ndarray) -> np.ndarray:
    """Rows of ``v (..., 3)`` normalised."""
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def trunk_frames(demo: Demonstration) -> np.ndarray:
    """The human trunk's orientation per frame ``R_world_trunk (T, 3, 3)``.

    y along the mean of the hip line and the shoulder line (right to left), z from the hip centre to the
    shoulder centre made orthogonal to y, x = y x z (forward).
    """
    lateral = _unit(demo["left_hip"] - demo["right_hip"]) + _unit(demo["left_shoulder"] - demo["right_shoulder"])
    y = _unit(lateral)
    up = 0.5 * (demo["left_shoulder"] + demo["right_shoulder"]) - 0.5 * (demo["left_hip"] + demo["right_hip"])
    z = _unit(up - np.sum(up * y, axis=1, keepdims=True) * y)
    return np.stack([np.cross(y, z), y, z], axis=2)


def _yaw_rotations(yaw: np.ndarray) -> np.ndarray:
    """Rotations about world z by ``yaw (T,)`` [rad], ``(T, 3, 3)``."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.zeros((len(yaw), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    return R


def _limb_length(demo: Demonstration, names: tuple[str, str, str]) -> float:
    """Median over the clip and the two sides of a human limb's two segment lengths, summed [m]."""
    lengths = []
    for side in SIDES:
        a, b, c = (demo[f"{side}_{n}"] for n in names)
        lengths.append(np.linalg.norm(b - a, axis=1) + np.linalg.norm(c - b, axis=1))
    return float(np.median(np.concatenate(lengths)))


def world_legs(robot: Robot) -> dict[str, Arm]:
    """The legs measured in the world at the neutral posture (the hip centre as ``shoulder``, thigh and shank
    as ``upper_arm_length`` and ``forearm_length``), whatever frame ``robot.legs`` is measured in."""
    return {s: Arm.build(robot.model, robot.spec.legs[s].chain, robot.q_neutral, robot_name=robot.name) for s in SIDES}


def human_targets(demo: Demonstration, robot: Robot) -> WholeBodyTargets:
    """GMR-style targets of the robot frames from the human keypoints (scaling: the module docstring).

    Args:
        demo: the demonstration, with hips, knees, ankles and toes besides the upper body.
        robot: a free-base robot with legs and arms.

    Returns:
        The targets; ``stance`` from the human ankles (:func:`_whole_body_metrics.stance_flags`).
    """
    frames = target_frames(robot)
    data = _neutral_frames(robot)
    legs = world_legs(robot)
    leg_robot = np.mean([legs[s].upper_arm_length + legs[s].forearm_length for s in SIDES])
    arm_robot = np.mean([robot.arms[s].upper_arm_length + robot.arms[s].forearm_length for s in SIDES])
    s_leg = float(leg_robot) / _limb_length(demo, ("hip", "knee", "ankle"))
    s_arm = float(arm_robot) / _limb_length(demo, ("shoulder", "elbow", "wrist"))
    feet = [foot_geometry(robot, frames[f"{s}_foot"].frame) for s in SIDES]
    z_ankle_low = min(float(demo[f"{s}_ankle"][:, 2].min()) for s in SIDES)
    dz = float(np.mean(sole_heights(robot, feet))) - s_leg * z_ankle_low

    def scaled(p: np.ndarray) -> np.ndarray:
        return s_leg * p + np.array([0.0, 0.0, dz])

    R_trunk = trunk_frames(demo)
    hips_human = 0.5 * (demo["left_hip"] + demo["right_hip"])
    hips_robot = 0.5 * (legs["left"].shoulder + legs["right"].shoulder)
    M_root = data.oMf[robot.frame_id(frames["pelvis"].frame)]
    p_world: dict[str, np.ndarray] = {}
    R_world: dict[str, np.ndarray] = {}
    p_world["pelvis"] = scaled(hips_human) + R_trunk @ (M_root.translation - hips_robot)
    R_world["pelvis"] = R_trunk @ M_root.rotation
    for side in SIDES:
        ankle, toe = demo[f"{side}_ankle"], demo[f"{side}_toe"]
        p_world[f"{side}_foot"] = scaled(ankle)
        yaw = np.arctan2(toe[:, 1] - ankle[:, 1], toe[:, 0] - ankle[:, 0])
        R_world[f"{side}_foot"] = _yaw_rotations(yaw) @ data.oMf[robot.frame_id(frames[f"{side}_foot"].frame)].rotation
        shoulder_robot = scaled(hips_human) + R_trunk @ (robot.arms[side].shoulder - hips_robot)
        p_world[f"{side}_hand"] = shoulder_robot + s_arm * (demo[f"{side}_wrist"] - demo[f"{side}_shoulder"])
    head = frames["head"]
    p_world_head = data.oMf[robot.frame_id(head.frame)].act(head.p_frame_point)
    human_head = (
        demo["head"] if robot.spec.head else 0.5 * (demo["left_shoulder"] + demo["right_shoulder"])
    ) - hips_human
    p_world["head"] = scaled(hips_human) + np.linalg.norm(p_world_head - hips_robot) * _unit(human_head)
    ankles = np.stack([demo["left_ankle"], demo["right_ankle"]], axis=1)
    stance = stance_flags(ankles, float(np.median(np.diff(demo.time))) if demo.n_frames > 1 else 1.0)
    return WholeBodyTargets(np.array(demo.time), frames, p_world, R_world, stance, s_leg, s_arm, dz)


# -- Pinocchio <-> MuJoCo configurations --------------------------------------------------------------


def _quat_mul_wxyz(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products of quaternions ``(..., 4)`` stored ``w, x, y, z``."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


class QposMap:
    """Convert configurations between a Pinocchio free-flyer model and its MuJoCo twin.

    Pinocchio: ``q[0:3]`` base position, ``q[3:7]`` quaternion ``x, y, z, w``, then the joints in
    Pinocchio's order (a continuous joint as ``cos, sin``). MuJoCo: the free joint's ``x, y, z, w, x, y, z``,
    then its joints in its own order, matched by name. Pinocchio's model is re-oriented into the kinretarget
    world (``T_world_model``, applied to the free-flyer's placement): the MuJoCo base pose is
    ``T_world_model * M(q[0:7])``.

    Args:
        model: the Pinocchio model (free-flyer first).
        mj_model: the MuJoCo model of the same URDF with a free joint :data:`FREE_JOINT_NAME`.
        T_world_model: the re-orientation of the Pinocchio model.

    Raises:
        ValueError: a Pinocchio joint missing from the MuJoCo model, or of a kind not handled.
    """

    def __init__(self, model: pin.Model, mj_model: mujoco.MjModel, T_world_model: pin.SE3) -> None:
        self.nq, self.mj_nq = model.nq, mj_model.nq
        self.p_world_model = np.array(T_world_model.translation)
        self.R_world_model = np.array(T_world_model.rotation)
        q = pin.Quaternion(self.R_world_model)
        self.quat_world_model = np.array([q.w, q.x, q.y, q.z])
        single, pair = [], []
        self.base_adr = -1
        for j in range(1, model.njoints):
            name, joint = str(model.names[j]), model.joints[j]
            jid = int(mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, name))
            if jid < 0:
                raise ValueError(f"joint {name!r} of the Pinocchio model is not in the MuJoCo model")
            adr = int(mj_model.jnt_qposadr[jid])
            if joint.shortname() == "JointModelFreeFlyer":
                if j != 1 or name != FREE_JOINT_NAME:
                    raise ValueError(f"the free-flyer must be the first joint, {FREE_JOINT_NAME!r}; got {name!r}")
                self.base_adr = adr
            elif joint.nq == 1:
                single.append((joint.idx_q, adr))
            elif joint.nq == 2 and joint.nv == 1:  # continuous: cos, sin
                pair.append((joint.idx_q, adr))
            else:
                raise ValueError(f"joint {name!r} ({joint.shortname()}) is not handled")
        if self.base_adr < 0:
            raise ValueError("the Pinocchio model has no free-flyer")
        self._single = np.array(single, dtype=int).reshape(-1, 2)
        self._pair = np.array(pair, dtype=int).reshape(-1, 2)
        self.qpos0 = np.array(mj_model.qpos0)

    def to_mujoco(self, Q: npt.ArrayLike) -> np.ndarray:
        """Pinocchio configurations ``(..., nq)`` as MuJoCo ``qpos (..., mj_nq)``."""
        A = np.asarray(Q, dtype=float)
        out = np.broadcast_to(self.qpos0, (*A.shape[:-1], self.mj_nq)).copy()
        b = self.base_adr
        out[..., b : b + 3] = A[..., 0:3] @ self.R_world_model.T + self.p_world_model
        quat_wxyz = np.concatenate([A[..., 6:7], A[..., 3:6]], axis=-1)
        out[..., b + 3 : b + 7] = _quat_mul_wxyz(np.broadcast_to(self.quat_world_model, quat_wxyz.shape), quat_wxyz)
        out[..., self._single[:, 1]] = A[..., self._single[:, 0]]
        out[..., self._pair[:, 1]] = np.arctan2(A[..., self._pair[:, 0] + 1], A[..., self._pair[:, 0]])
        return out

    def to_pinocchio(self, qpos: npt.ArrayLike) -> np.ndarray:
        """MuJoCo ``qpos (..., mj_nq)`` as Pinocchio configurations ``(..., nq)`` (unit base quaternion)."""
        A = np.asarray(qpos, dtype=float)
        out = np.zeros((*A.shape[:-1], self.nq))
        b = self.base_adr
        out[..., 0:3] = (A[..., b : b + 3] - self.p_world_model) @ self.R_world_model
        conj = self.quat_world_model * np.array([1.0, -1.0, -1.0, -1.0])
        quat = _quat_mul_wxyz(np.broadcast_to(conj, (*A.shape[:-1], 4)), A[..., b + 3 : b + 7])
        quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
        out[..., 3:6], out[..., 6] = quat[..., 1:4], quat[..., 0]
        out[..., self._single[:, 0]] = A[..., self._single[:, 1]]
        out[..., self._pair[:, 0]] = np.cos(A[..., self._pair[:, 1]])
        out[..., self._pair[:, 0] + 1] = np.sin(A[..., self._pair[:, 1]])
        return out


# -- the IK ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TaskWeights:
    """Task costs (GMR's SMPL-X -> G1 table, its second stage, where a task of ours has a counterpart).

    Attributes:
        pelvis_position: [1/m]. pelvis_orientation: [1/rad].
        foot_position: [1/m]. foot_orientation: [1/rad].
        hand_position: [1/m] (GMR: 10 on the wrists, elbows and shoulders).
        head_position: [1/m] (GMR has no head task; medium, as its other upper-body positions).
        posture: [1/rad] per joint, towards the neutral posture (not in GMR: it keeps the joints no task
            sees, e.g. fingers, where they are).
    """

    pelvis_position: float = 100.0
    pelvis_orientation: float = 10.0
    foot_position: float = 100.0
    foot_orientation: float = 50.0
    hand_position: float = 10.0
    head_position: float = 10.0
    posture: float = 0.1

    def costs(self, role: str) -> tuple[float, float]:
        """Position and orientation costs of a role."""
        if role == "pelvis":
            return self.pelvis_position, self.pelvis_orientation
        if role.endswith("_foot"):
            return self.foot_position, self.foot_orientation
        if role.endswith("_hand"):
            return self.hand_position, 0.0
        return self.head_position, 0.0


def pick_solver(solver: str | None = None) -> str:
    """The QP backend: ``solver`` if installed, else the first installed of the preference list.

    Raises:
        ValueError: ``solver`` is not installed, or no QP solver is.
    """
    available = list(qpsolvers.available_solvers)
    if solver is not None:
        if solver not in available:
            raise ValueError(f"QP solver {solver!r} is not installed; available: {available}")
        return solver
    for name in _SOLVER_PREFERENCE:
        if name in available:
            return name
    if not available:
        raise ValueError("no QP solver is installed for qpsolvers; install daqp")
    return available[0]


def _site_name(role: str) -> str:
    return f"kinretarget_target_{role}"


class MinkWholeBody:
    """GMR's differential IK: every joint and the free base, tracking :class:`WholeBodyTargets` frame by frame.

    Built once per robot (MuJoCo model with a site per target point, tasks, limits, name maps); :meth:`solve`
    then runs the QP steps only. Per frame the targets are set and ``mink.solve_ik`` steps are taken from
    the previous frame's solution while the task error (positions [m] and orientations [rad] of the costed
    components, stacked) drops by more than ``min_improvement``, at most ``max_iters`` steps (``first_iters``
    on the first frame, which starts from the neutral posture with the base on the pelvis target).
    Position-only tasks get the frame's current orientation as their target before each step, so their
    error is the pure translation (mink's SE(3) log would otherwise couple the unused rotation in).

    Args:
        robot: a free-base robot with legs and arms.
        weights: task costs.
        max_iters: QP steps per frame (GMR: 10).
        first_iters: QP steps on the first frame (taken until the error stops dropping by 1e-7).
        min_improvement: smallest error drop that earns another step (GMR: 1e-3).
        damping: ``solve_ik``'s Levenberg-Marquardt damping on every DOF (GMR: 0.5).
        lm_damping: the frame tasks' error-scaled damping (GMR: 1).
        limit_gain: :class:`mink.ConfigurationLimit` gain, in (0, 1].
        solver: qpsolvers backend (default: :func:`pick_solver`).

    Attributes:
        iterations: ``(T,)`` QP steps per frame of the last :meth:`solve`.
        elapsed_s: wall time of the last :meth:`solve` [s] (the solves only).
    """

    def __init__(
        self,
        robot: Robot,
        *,
        weights: TaskWeights | None = None,
        max_iters: int = 10,
        first_iters: int = 100,
        min_improvement: float = 1e-3,
        damping: float = 0.5,
        lm_damping: float = 1.0,
        limit_gain: float = 0.95,
        solver: str | None = None,
    ) -> None:
        self.robot = robot
        self.weights = weights or TaskWeights()
        self.frames = target_frames(robot)
        self.max_iters, self.first_iters, self.min_improvement = max_iters, first_iters, min_improvement
        self.damping = damping
        self.solver = pick_solver(solver)
        sites = [(_site_name(r), tf.frame, tf.p_frame_point) for r, tf in self.frames.items()]
        self.mj_model = build_mujoco_model(
            robot.urdf_path, robot.package_dirs, free_base=True, collision_meshes=False, sites=sites
        )
        self.qmap = QposMap(robot.model, self.mj_model, robot.T_world_model)
        self.qpos_neutral = self.qmap.to_mujoco(robot.q_neutral)
        self.configuration = mink.Configuration(self.mj_model, self.qpos_neutral.copy())
        self.tasks: dict[str, mink.FrameTask] = {}
        for role in self.frames:
            position_cost, orientation_cost = self.weights.costs(role)
            self.tasks[role] = mink.FrameTask(
                _site_name(role), "site", position_cost, orientation_cost, lm_damping=lm_damping
            )
        self.site_ids = {r: self.mj_model.site(_site_name(r)).id for r in self.frames}
        self.posture = mink.PostureTask(self.mj_model, cost=self.weights.posture)
        self.posture.set_target(self.qpos_neutral)
        self.limits: list[mink.Limit] = [mink.ConfigurationLimit(self.mj_model, gain=limit_gain)]
        self._task_list: list[mink.Task] = [*self.tasks.values(), self.posture]
        self._p_target: dict[str, np.ndarray] = {r: np.zeros(3) for r in self.frames}
        self.iterations = np.zeros(0, dtype=int)
        self.elapsed_s = 0.0

    def _set_targets(self, targets: WholeBodyTargets, t: int) -> None:
        """Frame ``t``'s targets into the tasks (orientations of the position-only ones: see the class)."""
        for role, task in self.tasks.items():
            self._p_target[role] = targets.p_world[role][t]
            if role in ORIENTED:
                rotation = mink.SO3.from_matrix(targets.R_world[role][t])
                task.set_target(mink.SE3.from_rotation_and_translation(rotation, self._p_target[role]))
        self._align_position_targets()

    def _align_position_targets(self) -> None:
        """Give each position-only task the current orientation of its site."""
        data = self.configuration.data
        for role, task in self.tasks.items():
            if role not in ORIENTED:
                rotation = mink.SO3.from_matrix(data.site_xmat[self.site_ids[role]].reshape(3, 3))
                task.set_target(mink.SE3.from_rotation_and_translation(rotation, self._p_target[role]))

    def _error(self) -> float:
        """Norm of the stacked task errors (positions [m]; orientations [rad] of the oriented tasks)."""
        data = self.configuration.data
        parts = []
        for role, task in self.tasks.items():
            if role in ORIENTED:
                parts.append(task.compute_error(self.configuration))
            else:
                parts.append(data.site_xpos[self.site_ids[role]] - self._p_target[role])
        return float(np.linalg.norm(np.concatenate(parts)))

    def _step_frame(self, budget: int, min_improvement: float, first: bool = False) -> int:
        """QP steps on the current targets (GMR's stopping rule; on the ``first`` frame, an error that grows
        does not stop the steps, only one that stalls); returns the number taken."""
        configuration = self.configuration
        error = self._error()
        for k in range(budget):
            try:
                velocity = mink.solve_ik(
                    configuration, self._task_list, 1.0, self.solver, damping=self.damping, limits=self.limits
                )
            except mink.NoSolutionFound:
                return k
            configuration.integrate_inplace(velocity, 1.0)
            new_error = self._error()
            if error - new_error <= min_improvement and (not first or abs(error - new_error) <= min_improvement):
                return k + 1
            error = new_error
            self._align_position_targets()
        return budget

    def solve(self, targets: WholeBodyTargets) -> np.ndarray:
        """Track the targets; the wall time of the solves is kept in :attr:`elapsed_s`.

        Args:
            targets: from :func:`human_targets` for this robot.

        Returns:
            ``Q (T, nq)``, Pinocchio-order configurations with the base (unit quaternion ``x, y, z, w``).

        Raises:
            ValueError: the targets are for other frames.
        """
        if {r: tf.frame for r, tf in targets.frames.items()} != {r: tf.frame for r, tf in self.frames.items()}:
            raise ValueError("the targets are for other robot frames than this IK's (built for another robot?)")
        T = targets.n_frames
        qpos = np.empty((T, self.mj_model.nq))
        iterations = np.zeros(T, dtype=int)
        start = self.qpos_neutral.copy()
        start[self.qmap.base_adr : self.qmap.base_adr + 3] = targets.p_world["pelvis"][0]
        M_root = pin.Quaternion(targets.R_world["pelvis"][0])
        start[self.qmap.base_adr + 3 : self.qmap.base_adr + 7] = [M_root.w, M_root.x, M_root.y, M_root.z]
        clock = time.perf_counter()
        self.configuration.update(start)
        for t in range(T):
            self._set_targets(targets, t)
            if t == 0:
                iterations[t] = self._step_frame(self.first_iters, _FIRST_MIN_IMPROVEMENT, first=True)
            else:
                iterations[t] = self._step_frame(self.max_iters, self.min_improvement)
            qpos[t] = self.configuration.data.qpos
        self.elapsed_s = time.perf_counter() - clock
        self.iterations = iterations
        return self.qmap.to_pinocchio(qpos)
