"""The robot side of retargeting: a :class:`JointTrajectory`, the angles of a robot's 1-dof joints per frame.

A joint trajectory is the robot's answer to a :class:`~kinretarget.demonstration.Demonstration`: the
angles of its 1-dof joints per frame, with the pose-status flags of each arm
(:class:`kinretarget.status.PoseStatus`). The demonstration's names are importable from here too (they
lived here first): ``from kinretarget.trajectory import Demonstration`` keeps working.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.demonstration import KEYPOINTS, RESERVED, SIDES, Demonstration, facing_rotation, missing_keypoints
from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.formats import read_joint_trajectory_fields, write_joint_trajectory_file
from kinretarget.interpolation import stamps, steps_within_speeds
from kinretarget.joint_steps import JointSteps
from kinretarget.status import POSE_STATUS_BITS, PoseStatus, flag_names
from kinretarget.timeseries import check_time, first_frames, frame_rate

if TYPE_CHECKING:
    from kinretarget.robots import Robot

__all__ = [
    "KEYPOINTS",
    "RESERVED",
    "SIDES",
    "Demonstration",
    "JointSteps",
    "JointTrajectory",
    "facing_rotation",
    "missing_keypoints",
    "robot_joints",
]


def _check_names(names: object, what: str, kind: str) -> tuple[str, ...]:
    if isinstance(names, str) or not isinstance(names, (Sequence, np.ndarray)):
        raise InvalidInputError(f"{what}: {kind} must be a sequence of names, got {names!r}")
    out = tuple(str(n) for n in names)
    for n in out:
        if not n or n != n.strip() or any(c in n for c in ",;#\n\r\"'"):
            raise InvalidInputError(
                f"{what}: {kind} {n!r} must be non-empty, without surrounding spaces and without any of , ; # \" '"
            )
    dup = sorted({n for n in out if out.count(n) > 1})
    if dup:
        raise InvalidInputError(f"{what}: {kind} must be unique; repeated: {', '.join(dup)}")
    return out


def robot_joints(robot: Robot) -> list[tuple[str, int, int]]:
    """The robot's named 1-dof joints in Pinocchio order: ``(name, idx_q, nq)``.

    ``nq`` is 1 for a revolute or prismatic joint and 2 for an unbounded revolute one (stored by
    Pinocchio as ``cos, sin``). The free flyer and other multi-dof joints are not listed.
    """
    model = robot.model
    out = []
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nv == 1 and jm.nq in (1, 2):
            out.append((str(model.names[j]), int(jm.idx_q), int(jm.nq)))
    return out


def _checked_base(base: object, T: int, what: str) -> np.ndarray:
    """``base`` as a ``(T, 7)`` array of finite positions and unit quaternions (normalised).

    Raises:
        InvalidInputError: another shape, NaN, or a quaternion far from unit length.
    """
    try:
        out = np.array(base, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what}: base must be an array of numbers (T, 7): {exc}") from exc
    if out.shape != (T, 7) or not np.isfinite(out).all():
        raise InvalidInputError(
            f"{what}: base must be (T, 7) = ({T}, 7) finite values (position [m], quaternion x, y, z, w), "
            f"got shape {out.shape}"
        )
    norm = np.linalg.norm(out[:, 3:], axis=1)
    bad = ~(np.abs(norm - 1.0) <= 1e-3)
    if bad.any():
        raise InvalidInputError(
            f"{what}: the base quaternions must have unit length; frames {first_frames(bad)} do not "
            f"(length {float(norm[bad][0]):.4g})"
        )
    # normalised only where it is off by more than rounding: x / |x| is not idempotent in floating point,
    # and a saved base must load back bit-identical
    off = np.abs(norm - 1.0) > 1e-12
    out[off, 3:] /= norm[off, None]
    return out


def _free_flyer(robot: Robot, Q: np.ndarray) -> np.ndarray:
    """The free-flyer pose ``Q[:, :7]`` of a floating-base robot.

    Raises:
        InvalidInputError: the robot's base is fixed.
    """
    if robot.spec.base != "free":
        raise InvalidInputError(f"robot {robot.name!r} has a fixed base: there is no base pose to keep (with_base)")
    out: np.ndarray = Q[:, :7]
    return out


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """A robot motion: the angles of the robot's 1-dof joints per frame, with per-arm pose status.

    Attributes:
        time: ``(T,)`` time stamps [s], strictly increasing.
        joint_names: the robot's 1-dof joint names, in Pinocchio order for a trajectory made by
            :meth:`from_configurations` (any order is accepted: joints are matched by name).
        positions: ``(T, n)`` joint positions [rad] (m for a prismatic joint).
        robot: the robot's name.
        arms: the arm sides the status columns belong to, e.g. ``("left", "right")``.
        status: ``(T, len(arms))`` int32 flags of :class:`kinretarget.status.PoseStatus` per frame and arm.
        base: ``(T, 7)`` the floating base's pose per frame, position [m] then unit quaternion
            ``(x, y, z, w)`` (Pinocchio's free-flyer layout), or ``None`` for a base that stays where the
            robot stands (an arms-only trajectory, a fixed-base robot).
    """

    time: np.ndarray
    joint_names: tuple[str, ...]
    positions: np.ndarray
    robot: str
    arms: tuple[str, ...] = ("left", "right")
    status: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int32))
    base: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.robot, str) or not self.robot or self.robot != self.robot.strip():
            raise InvalidInputError(f"joint trajectory: robot must be a non-empty name, got {self.robot!r}")
        what = f"joint trajectory of {self.robot!r}"
        if any(c in self.robot for c in ",;#\n\r"):
            raise InvalidInputError(f"{what}: the robot name must not contain , ; # or a line break")
        time = check_time(self.time, what)
        T = time.shape[0]
        joint_names = _check_names(self.joint_names, what, "joint names")
        arms = _check_names(self.arms, what, "arms")
        try:
            positions = np.array(self.positions, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"{what}: positions must be an array of numbers [rad]: {exc}") from exc
        if positions.shape != (T, len(joint_names)):
            raise InvalidInputError(
                f"{what}: positions must have shape (T, n joints) = ({T}, {len(joint_names)}), got {positions.shape}"
            )
        bad = ~np.isfinite(positions)
        if bad.any():
            cols = sorted({joint_names[c] for c in np.nonzero(bad)[1]})
            raise InvalidInputError(
                f"{what}: positions have NaN or infinite values in frames {first_frames(bad.any(axis=1))} "
                f"(joints {', '.join(cols[:10])})"
            )
        status = np.zeros((T, len(arms)), dtype=np.int32) if np.size(self.status) == 0 else np.array(self.status)
        if status.shape != (T, len(arms)):
            raise InvalidInputError(
                f"{what}: status must have shape (T, n arms) = ({T}, {len(arms)}), got {status.shape}"
            )
        integral = status.dtype.kind in "iub" or (
            status.dtype.kind == "f" and bool(np.isfinite(status).all()) and bool((status == np.round(status)).all())
        )
        if status.size and not integral:
            raise InvalidInputError(f"{what}: status must hold integer PoseStatus flags, got dtype {status.dtype}")
        status = status.astype(np.int64)
        known = POSE_STATUS_BITS
        unknown = (status < 0) | (status & ~known != 0)
        if unknown.any():
            raise InvalidInputError(
                f"{what}: status flags must be sums of PoseStatus values (bits of {known}), got "
                f"{int(status[unknown].flat[0])} in frames {first_frames(unknown.any(axis=1))}"
            )
        status = status.astype(np.int32)
        base = None if self.base is None else _checked_base(self.base, T, what)
        for a in (positions, status) if base is None else (positions, status, base):
            a.setflags(write=False)
        object.__setattr__(self, "base", base)
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "joint_names", joint_names)
        object.__setattr__(self, "arms", arms)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "status", status)

    # -- robot <-> trajectory -------------------------------------------------------------------------
    @classmethod
    def from_configurations(
        cls,
        robot: Robot,
        time: Sequence[float] | np.ndarray,
        Q: np.ndarray,
        status: np.ndarray | Mapping[str, np.ndarray] | None = None,
        *,
        arms: Sequence[str] | None = None,
        with_base: bool = False,
    ) -> JointTrajectory:
        """A trajectory from full configurations ``Q (T, nq)`` of ``robot``.

        Args:
            robot: the robot ``Q`` belongs to.
            time: ``(T,)`` time stamps [s].
            Q: ``(T, nq)`` Pinocchio configurations; the free-flyer base (if any) is dropped unless
                ``with_base``.
            status: ``(T, len(arms))`` flags, or per side a ``(T,)`` array (like ``TrackResult.status``);
                None: all ``OK``.
            arms: the status columns' sides (default: the mapping's keys, else the robot's arms).
            with_base: keep the free-flyer's pose ``Q[:, :7]`` as the trajectory's ``base``.

        Raises:
            InvalidInputError: ``Q`` or ``status`` of the wrong shape, ``with_base`` on a fixed-base robot.
            UnknownNameError: an arm the robot does not have.
        """
        Q = np.asarray(Q, dtype=float)
        nq = robot.model.nq
        if Q.ndim != 2 or Q.shape[1] != nq:
            raise InvalidInputError(f"Q must have shape (T, nq) = (T, {nq}) for robot {robot.name!r}, got {Q.shape}")
        if isinstance(status, Mapping):
            sides = tuple(arms) if arms is not None else tuple(status)
            missing = [s for s in sides if s not in status]
            if missing:
                raise InvalidInputError(f"status has no column for arms {missing}; it has {list(status)}")
            S: np.ndarray | None = np.stack([np.asarray(status[s]) for s in sides], axis=1) if sides else None
        else:
            sides = tuple(arms) if arms is not None else tuple(robot.arms)
            S = None if status is None else np.asarray(status)
        for side in sides:
            robot.arm(side)
        joints = robot_joints(robot)
        cols = [np.arctan2(Q[:, i + 1], Q[:, i]) if n == 2 else Q[:, i] for _, i, n in joints]
        positions = np.stack(cols, axis=1) if cols else np.zeros((Q.shape[0], 0))
        return cls(
            time=np.asarray(time),
            joint_names=tuple(name for name, _, _ in joints),
            positions=positions,
            robot=robot.name,
            arms=sides,
            status=np.zeros((0, 0), dtype=np.int32) if S is None else S,
            base=_free_flyer(robot, Q) if with_base else None,
        )

    def check_robot(self, robot: Robot) -> None:
        """Refuse a robot other than the one this trajectory is for.

        Raises:
            InvalidInputError: ``robot`` is another robot (the message says which one to load).
        """
        if robot.name != self.robot:
            raise InvalidInputError(
                f"this joint trajectory is for robot {self.robot!r}, not {robot.name!r}; "
                f"use kinretarget.load_robot({self.robot!r}) (or retarget again for {robot.name!r})"
            )

    def configurations(self, robot: Robot) -> np.ndarray:
        """Full configurations ``(T, nq)`` of ``robot``, joints matched by name.

        Joints other than the named 1-dof ones (the free-flyer base) take their values from
        ``robot.q_neutral``.

        Raises:
            InvalidInputError: ``robot`` is another robot, or its 1-dof joints are not the trajectory's.
        """
        self.check_robot(robot)
        joints = {name: (i, n) for name, i, n in robot_joints(robot)}
        not_in_robot = [n for n in self.joint_names if n not in joints]
        not_in_traj = [n for n in joints if n not in set(self.joint_names)]
        if not_in_robot or not_in_traj:
            raise InvalidInputError(
                f"the trajectory's joints do not fit robot {robot.name!r}: "
                + "; ".join(
                    part
                    for part in (
                        f"the robot has no joints {', '.join(not_in_robot)}" if not_in_robot else "",
                        f"the trajectory has no values for {', '.join(not_in_traj)}" if not_in_traj else "",
                    )
                    if part
                )
            )
        Q = np.tile(robot.q_neutral, (self.n_frames, 1))
        for k, name in enumerate(self.joint_names):
            i, n = joints[name]
            if n == 2:
                Q[:, i] = np.cos(self.positions[:, k])
                Q[:, i + 1] = np.sin(self.positions[:, k])
            else:
                Q[:, i] = self.positions[:, k]
        if self.base is not None and robot.spec.base == "free":
            Q[:, :7] = self.base
        return Q

    # -- access ---------------------------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        """Number of frames ``T``."""
        return int(self.time.shape[0])

    @property
    def frame_rate(self) -> float:
        """Frames per second [Hz] (from the median time step; NaN for a single frame)."""
        return frame_rate(self.time)

    def __getitem__(self, joint: str) -> np.ndarray:
        """Positions ``(T,)`` [rad] of one joint.

        Raises:
            UnknownNameError: no such joint.
        """
        if joint not in self.joint_names:
            raise UnknownNameError("joint", joint, self.joint_names, hint=f"trajectory of {self.robot!r}")
        return self.positions[:, self.joint_names.index(joint)]

    def arm_status(self, side: str) -> np.ndarray:
        """Status flags ``(T,)`` of one arm.

        Raises:
            UnknownNameError: no such arm in the trajectory.
        """
        if side not in self.arms:
            raise UnknownNameError("arm", side, self.arms, hint=f"trajectory of {self.robot!r}")
        return self.status[:, self.arms.index(side)]

    def status_names(self, frame: int, side: str) -> list[str]:
        """Readable :class:`~kinretarget.status.PoseStatus` flags of one frame and arm (``["OK"]`` if none)."""
        return flag_names(PoseStatus, int(self.arm_status(side)[frame]))

    def velocities(self) -> np.ndarray:
        """Joint velocities ``(T, n)`` [rad/s] by finite differences (central inside, one-sided at the ends)."""
        if self.n_frames < 2:
            return np.zeros_like(self.positions)
        v: np.ndarray = np.gradient(self.positions, self.time, axis=0)
        return v

    def max_speed(self) -> float:
        """The largest joint speed over frames and joints [rad/s] (0 for a single frame or no joint)."""
        v = self.velocities()
        return float(np.abs(v).max()) if v.size else 0.0

    def _step_ratios(self, robot: Robot) -> np.ndarray:
        """Per step ``(T-1,)``: the largest ratio of a joint's speed to its velocity limit."""
        return self.steps(robot).ratio

    def steps(self, robot: Robot) -> JointSteps:
        """The joint steps between consecutive frames, against the robot's velocity limits
        (:meth:`~kinretarget.robots.Robot.velocity_limits`).

        Raises:
            InvalidInputError: ``robot`` is another robot.
            UnknownNameError: a joint of the trajectory is not in ``robot``.
        """
        self.check_robot(robot)
        limits = robot.velocity_limits(self.joint_names)
        if self.n_frames < 2 or not self.joint_names:
            z = np.zeros(max(self.n_frames - 1, 0))
            return JointSteps(self.time, self.joint_names, limits, z, z.copy(), np.zeros(z.shape, dtype=int))
        dq = np.abs(np.diff(self.positions, axis=0))
        ratios = dq / (np.diff(self.time)[:, None] * limits)
        joint = np.argmax(ratios, axis=1)
        rows = np.arange(dq.shape[0])
        return JointSteps(self.time, self.joint_names, limits, dq.max(axis=1), ratios[rows, joint], joint)

    def speed_ratio(self, robot: Robot) -> float:
        """The largest ratio of a joint's step speed to its URDF velocity limit (> 1: too fast for the robot)."""
        r = self._step_ratios(robot)
        return float(r.max()) if r.size else 0.0

    def retimed_to_limits(self, robot: Robot, fraction: float = 1.0) -> JointTrajectory:
        """The same poses, each step slowed only as much as it must be so that no joint moves faster than
        ``fraction`` of its velocity limit, on the curve the executor plays between frames
        (:mod:`kinretarget.interpolation`: a step between two rests peaks at 1.5 times its mean speed);
        steps that already do keep their duration."""
        if not (math.isfinite(fraction) and fraction > 0.0):
            raise InvalidInputError(f"fraction must be a positive number, got {fraction}")
        if self.n_frames < 2:
            return self
        stepped = stamps(self.time[0], np.diff(self.time) * np.maximum(1.0, self._step_ratios(robot) / fraction))
        dt = steps_within_speeds(stepped, self.positions, fraction * robot.velocity_limits(self.joint_names))
        time = stamps(self.time[0], dt)
        return JointTrajectory(time, self.joint_names, self.positions, self.robot, self.arms, self.status, self.base)

    def slowed_to_limits(self, robot: Robot, fraction: float = 1.0) -> JointTrajectory:
        """The same poses, slowed uniformly so that no joint steps faster than ``fraction`` of its velocity
        limit (returned unchanged when it already does)."""
        if not (math.isfinite(fraction) and fraction > 0.0):
            raise InvalidInputError(f"fraction must be a positive number, got {fraction}")
        scale = max(1.0, self.speed_ratio(robot) / fraction)
        t0 = self.time[0]
        t = t0 + (self.time - t0) * scale
        return JointTrajectory(t, self.joint_names, self.positions, self.robot, self.arms, self.status, self.base)

    def __repr__(self) -> str:
        return (
            f"JointTrajectory(robot={self.robot!r}, n_frames={self.n_frames}, n_joints={len(self.joint_names)}, "
            f"arms={list(self.arms)})"
        )

    # -- files ----------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write to ``.npz`` or ``.csv`` (by suffix), atomically; the formats: :mod:`kinretarget.formats`.

        Raises:
            InvalidInputError: another suffix.
            MotionFileError: the file cannot be written.
        """
        return write_joint_trajectory_file(
            path,
            time=self.time,
            joint_names=self.joint_names,
            positions=self.positions,
            robot=self.robot,
            arms=self.arms,
            status=self.status,
            base=self.base,
        )

    @classmethod
    def load(cls, path: str | Path) -> JointTrajectory:
        """Read a trajectory written by :meth:`save` (``.npz`` or ``.csv``).

        Raises:
            MotionFileError: the file is missing or malformed (the message says what is wrong).
        """
        fields = read_joint_trajectory_fields(path)
        try:
            return cls(**fields)
        except InvalidInputError as exc:
            raise MotionFileError(f"{path}: {exc}") from exc
