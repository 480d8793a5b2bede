"""Time series on both sides of retargeting: a human :class:`Demonstration` and a robot :class:`JointTrajectory`.

A demonstration is a few body keypoints per frame, in metres in the kinretarget world (z up, x forward,
y left, REP 103), read from BVH, C3D or arrays files by :func:`kinretarget.io.read_demonstration`. A joint
trajectory is the robot's answer: the angles of its 1-dof joints per frame, with the pose-status flags of
each arm (:class:`kinretarget.status.PoseStatus`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.formats import read_joint_trajectory_fields, write_demonstration_file, write_joint_trajectory_file
from kinretarget.status import POSE_STATUS_BITS, PoseStatus, flag_names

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

#: The standard keypoint names, in their canonical order.
KEYPOINTS: tuple[str, ...] = (
    "pelvis",
    "torso",
    "neck",
    "head",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
)
SIDES: tuple[str, ...] = ("left", "right")
#: Names a keypoint may not take: they are the other entries of a demonstration file.
RESERVED: tuple[str, ...] = ("time", "source", "skeleton", "filled")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_MIN_SHOULDER_WIDTH = 1e-6  # [m] below this the shoulder line gives no heading


def missing_keypoints(names: Sequence[str] | Mapping[str, object]) -> list[str]:
    """The required keypoints that ``names`` lacks (``"pelvis or torso"`` for an alternative), empty if none."""
    have = set(names)
    missing = [" or ".join(alts) for alts in (("pelvis", "torso"), ("neck", "head")) if not have & set(alts)]
    limbs = [f"{side}_{part}" for side in SIDES for part in ("shoulder", "elbow", "wrist")]
    return missing + [name for name in limbs if name not in have]


def _check_time(time: object, what: str) -> np.ndarray:
    try:
        t = np.array(time, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what}: time must be an array of numbers [s]: {exc}") from exc
    if t.ndim != 1 or t.shape[0] < 1:
        raise InvalidInputError(f"{what}: time must have shape (T,) with T >= 1 frames, got shape {t.shape}")
    if not np.isfinite(t).all():
        raise InvalidInputError(f"{what}: time has NaN or infinite values at frames {_first(~np.isfinite(t))}")
    steps = np.diff(t)
    if (steps <= 0).any():
        i = int(np.argmax(steps <= 0))
        raise InvalidInputError(
            f"{what}: time must be strictly increasing; frame {i + 1} (t = {float(t[i + 1])!r} s) does not come "
            f"after frame {i} (t = {float(t[i])!r} s). Sort the frames or drop the duplicates."
        )
    t.setflags(write=False)
    return t


def _first(mask: np.ndarray, n: int = 5) -> str:
    idx = np.flatnonzero(mask)
    shown = ", ".join(str(i) for i in idx[:n])
    return shown + (f", ... ({idx.size} in all)" if idx.size > n else "")


def _frame_rate(time: np.ndarray) -> float:
    if time.shape[0] < 2:
        return math.nan
    return float(1.0 / np.median(np.diff(time)))


def facing_rotation(p_left_shoulder: np.ndarray, p_right_shoulder: np.ndarray) -> np.ndarray:
    """The turn ``R (3, 3)`` about z that puts the shoulder line along +y: the body then faces +x.

    Raises:
        InvalidInputError: the shoulder line is vertical (no heading).
    """
    d = np.asarray(p_left_shoulder, dtype=float) - np.asarray(p_right_shoulder, dtype=float)
    if math.hypot(d[0], d[1]) < _MIN_SHOULDER_WIDTH:
        raise InvalidInputError("the shoulder line is vertical, so the facing direction is unknown")
    angle = math.pi / 2 - math.atan2(d[1], d[0])
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _interpolation(time: np.ndarray, t_new: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower sample index ``i`` and weight ``w`` of ``t_new`` in ``time``: ``x(t) = (1 - w) x[i] + w x[i + 1]``."""
    if time.shape[0] == 1:
        return np.zeros(t_new.shape[0], dtype=np.intp), np.zeros(t_new.shape[0])
    i = np.clip(np.searchsorted(time, t_new, side="right") - 1, 0, time.shape[0] - 2)
    w = np.clip((t_new - time[i]) / (time[i + 1] - time[i]), 0.0, 1.0)
    return i, w


@dataclass(frozen=True, eq=False)
class Demonstration:
    """A human demonstration: body keypoints per frame in the kinretarget world.

    Positions are in metres, z up, x forward, y left (REP 103); a reader turns the file so that the
    demonstrator faces +x in the first frame. Arrays are copied and made read-only.

    Attributes:
        time: ``(T,)`` time stamps [s], strictly increasing.
        keypoints: name -> ``(T, 3)`` positions [m]. At least ``pelvis`` (or ``torso``), ``neck`` (or
            ``head``) and, per side, ``shoulder``, ``elbow`` and ``wrist`` (see :data:`KEYPOINTS`); other
            names (identifiers) are kept too.
        source: the file it was read from, or a description.
        skeleton: the skeleton preset's name, or ``"custom"``.
        filled: ``(T,)`` True where a gap of the source (a C3D marker that was not seen) was filled by
            interpolation; all False by default.
        calibration_frames: how many leading frames are a calibration pose (a T-pose before the motion,
            see :mod:`kinretarget.io.calibration`), kept by ``read_demonstration(..., calibration="keep")``;
            0 when there are none or they were dropped (the default).
    """

    time: np.ndarray
    keypoints: dict[str, np.ndarray]
    source: str = ""
    skeleton: str = "custom"
    filled: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    calibration_frames: int = 0

    def __post_init__(self) -> None:
        what = f"demonstration {self.source!r}" if self.source else "demonstration"
        time = _check_time(self.time, what)
        T = time.shape[0]
        if not isinstance(self.keypoints, Mapping) or not self.keypoints:
            raise InvalidInputError(f"{what}: keypoints must be a non-empty mapping name -> (T, 3) positions [m]")
        for name in self.keypoints:
            if not isinstance(name, str) or not _NAME.match(name) or name in RESERVED:
                raise InvalidInputError(
                    f"{what}: keypoint name {name!r} must be an identifier (letters, digits, '_') other than "
                    f"{', '.join(RESERVED)}; the standard names are {', '.join(KEYPOINTS)}"
                )
        order = {n: i for i, n in enumerate(KEYPOINTS)}
        names = sorted(self.keypoints, key=lambda n: (order.get(n, len(order)), n))
        keypoints: dict[str, np.ndarray] = {}
        for name in names:
            try:
                p = np.array(self.keypoints[name], dtype=float)
            except (TypeError, ValueError) as exc:
                raise InvalidInputError(f"{what}: keypoint {name!r} must be an array of numbers [m]: {exc}") from exc
            if p.shape != (T, 3):
                raise InvalidInputError(
                    f"{what}: keypoint {name!r} must have shape (T, 3) = ({T}, 3) like time, got {p.shape}"
                )
            bad = ~np.isfinite(p).all(axis=1)
            if bad.any():
                raise InvalidInputError(
                    f"{what}: keypoint {name!r} has NaN or infinite positions in {int(bad.sum())} frames "
                    f"(frames {_first(bad)}); fill the gaps first (read_demonstration(..., fill_gaps=True) for "
                    "C3D) or drop those frames"
                )
            p.setflags(write=False)
            keypoints[name] = p
        missing = missing_keypoints(keypoints)
        if missing:
            raise InvalidInputError(
                f"{what}: missing required keypoints: {', '.join(missing)} (has: {', '.join(names)}). Map them "
                "from the file's joints with skeleton={'left_wrist': 'MyHand_L', ...}"
            )
        filled = np.zeros(T, dtype=bool) if np.size(self.filled) == 0 else np.array(self.filled, dtype=bool)
        if filled.shape != (T,):
            raise InvalidInputError(f"{what}: filled must have shape (T,) = ({T},), got {filled.shape}")
        filled.setflags(write=False)
        n_calibration = self.calibration_frames
        if not isinstance(n_calibration, (int, np.integer)) or isinstance(n_calibration, bool):
            raise InvalidInputError(
                f"{what}: calibration_frames must be a whole number of frames, got {n_calibration!r}"
            )
        if not 0 <= n_calibration <= T:
            raise InvalidInputError(
                f"{what}: calibration_frames must be between 0 and the {T} frames, got {n_calibration}"
            )
        object.__setattr__(self, "calibration_frames", int(n_calibration))
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "keypoints", keypoints)
        object.__setattr__(self, "filled", filled)
        object.__setattr__(self, "source", str(self.source))
        object.__setattr__(self, "skeleton", str(self.skeleton))

    @classmethod
    def from_arrays(
        cls,
        time: Sequence[float] | np.ndarray,
        keypoints: Mapping[str, Sequence[Sequence[float]] | np.ndarray],
        *,
        source: str = "arrays",
        skeleton: str = "custom",
        filled: Sequence[bool] | np.ndarray | None = None,
        calibration_frames: int = 0,
    ) -> Demonstration:
        """A demonstration from plain arrays: ``time (T,)`` [s] and name -> ``(T, 3)`` [m], kinretarget axes.

        Raises:
            InvalidInputError: a wrong shape, a NaN, time not increasing, a required keypoint missing.
        """
        return cls(
            time=np.asarray(time),
            keypoints={k: np.asarray(v) for k, v in keypoints.items()},
            source=source,
            skeleton=skeleton,
            filled=np.zeros(0, dtype=bool) if filled is None else np.asarray(filled),
            calibration_frames=calibration_frames,
        )

    # -- access ---------------------------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        """Number of frames ``T``."""
        return int(self.time.shape[0])

    @property
    def frame_rate(self) -> float:
        """Frames per second [Hz] (from the median time step; NaN for a single frame)."""
        return _frame_rate(self.time)

    @property
    def duration(self) -> float:
        """Time from the first to the last frame [s]."""
        return float(self.time[-1] - self.time[0])

    @property
    def names(self) -> tuple[str, ...]:
        """Keypoint names: the standard ones in :data:`KEYPOINTS` order, then any others sorted."""
        return tuple(self.keypoints)

    def __getitem__(self, name: str) -> np.ndarray:
        """Positions ``(T, 3)`` [m] of keypoint ``name``.

        Raises:
            UnknownNameError: no such keypoint (the message lists them).
        """
        if name not in self.keypoints:
            raise UnknownNameError("keypoint", name, self.keypoints, hint=f"demonstration {self.source!r}")
        return self.keypoints[name]

    def __contains__(self, name: object) -> bool:
        return name in self.keypoints

    def __repr__(self) -> str:
        calibration = f", calibration_frames={self.calibration_frames}" if self.calibration_frames else ""
        return (
            f"Demonstration({self.source!r}, skeleton={self.skeleton!r}, n_frames={self.n_frames}, "
            f"frame_rate={self.frame_rate:.6g}{calibration}, names={list(self.names)})"
        )

    # -- derived --------------------------------------------------------------------------------------
    def _replace(
        self, time: np.ndarray, keypoints: dict[str, np.ndarray], filled: np.ndarray, calibration_frames: int
    ) -> Demonstration:
        return Demonstration(
            time,
            keypoints,
            source=self.source,
            skeleton=self.skeleton,
            filled=filled,
            calibration_frames=calibration_frames,
        )

    def slice(self, start: int | None = None, stop: int | None = None, step: int | None = None) -> Demonstration:
        """The frames ``start:stop:step`` (Python slice semantics; time stamps are kept, not shifted).

        The calibration frames kept are counted in the result's ``calibration_frames`` (0 when the slice
        starts past them).

        Raises:
            InvalidInputError: a non-positive step, or no frame left.
        """
        if step is not None and step <= 0:
            raise InvalidInputError(f"slice step must be a positive number of frames, got {step}")
        s = slice(start, stop, step)
        time = self.time[s]
        if time.shape[0] == 0:
            raise InvalidInputError(
                f"slice({start}, {stop}, {step}) leaves no frame of the {self.n_frames} of {self.source!r}"
            )
        n_calibration = int(np.count_nonzero(np.arange(self.n_frames)[s] < self.calibration_frames))
        return self._replace(time, {k: v[s] for k, v in self.keypoints.items()}, self.filled[s], n_calibration)

    def resample(self, rate: float) -> Demonstration:
        """The demonstration at ``rate`` frames per second [Hz], by linear interpolation.

        The new frames start at the first time stamp and do not go past the last one. A new frame is
        flagged ``filled`` when either of the frames it interpolates from is, and counted in
        ``calibration_frames`` when it comes before the first frame of the motion (it draws on a
        calibration frame).

        The result may have at most 10 million frames (some 23 hours at 120 Hz, 2.8 hours at 1 kHz): a rate
        that would give more is refused before anything is allocated.

        Raises:
            InvalidInputError: ``rate`` is not a positive finite number, or it would give more than 10 million
                frames (the message gives the largest rate this demonstration allows).
        """
        max_frames = 10_000_000  # 240 MB per keypoint in float64
        if not (
            isinstance(rate, (int, float, np.floating, np.integer))
            and not isinstance(rate, bool)
            and math.isfinite(rate)
            and rate > 0
        ):
            raise InvalidInputError(f"resample rate must be a positive number of frames per second [Hz], got {rate!r}")
        # the small slack keeps the last frame when the duration is a whole number of new steps
        steps = self.duration * float(rate) + 1e-9
        if not steps < max_frames:  # also an infinite product of a huge rate
            raise InvalidInputError(
                f"resample rate {float(rate):g} Hz would turn the {self.duration:g} s of {self.source!r} "
                f"({self.n_frames} frames at {self.frame_rate:g} Hz) into {steps:.3g} frames, more than the "
                f"{max_frames:,} a demonstration may have; use at most {(max_frames - 1) / self.duration:g} Hz, or "
                "slice the demonstration first"
            )
        n = math.floor(steps) + 1
        t_new = self.time[0] + np.arange(n) / float(rate)
        i, w = _interpolation(self.time, t_new)
        j = np.minimum(i + 1, self.n_frames - 1)
        wk = w[:, None]
        keypoints = {k: (1.0 - wk) * v[i] + wk * v[j] for k, v in self.keypoints.items()}
        filled = (self.filled[i] & (w < 1.0)) | (self.filled[j] & (w > 0.0))
        # a new frame before the motion's first one draws on a calibration frame
        c = self.calibration_frames
        n_calibration = int(np.searchsorted(t_new, self.time[c])) if 0 < c < self.n_frames else (c and t_new.size)
        return self._replace(t_new, keypoints, filled, n_calibration)

    def face_forward(self, frame: int = 0) -> Demonstration:
        """The demonstration turned about the world z axis (through the origin) to face +x in ``frame``.

        The readers do this for the first frame; call it again after dropping frames. (The CMU clips
        start with a T-pose whose heading is not the motion's: :func:`kinretarget.io.read_demonstration`
        drops it and faces the motion's first frame, see :mod:`kinretarget.io.calibration`.)

        Raises:
            InvalidInputError: ``frame`` out of range, or a vertical shoulder line in it.
        """
        if not -self.n_frames <= frame < self.n_frames:
            raise InvalidInputError(f"frame {frame} is out of range for {self.n_frames} frames")
        R = facing_rotation(self["left_shoulder"][frame], self["right_shoulder"][frame])
        keypoints = {k: v @ R.T for k, v in self.keypoints.items()}
        return self._replace(self.time, keypoints, self.filled, self.calibration_frames)

    def arm_lengths(self, side: str) -> tuple[float, float]:
        """Upper-arm (shoulder-elbow) and forearm (elbow-wrist) lengths [m], medians over frames.

        Raises:
            UnknownNameError: ``side`` is not ``"left"`` or ``"right"``.
        """
        if side not in SIDES:
            raise UnknownNameError("side", side, SIDES)
        p_shoulder, p_elbow, p_wrist = (self[f"{side}_{part}"] for part in ("shoulder", "elbow", "wrist"))
        upper = float(np.median(np.linalg.norm(p_elbow - p_shoulder, axis=1)))
        fore = float(np.median(np.linalg.norm(p_wrist - p_elbow, axis=1)))
        return upper, fore

    def body_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """The demonstrator's own frame per frame: ``R_world_body (T, 3, 3)`` and ``p_world_torso (T, 3)`` [m].

        The body frame has z up (world up), y left (from the right to the left shoulder, made horizontal)
        and x = y × z forward, so it turns with the person but does not lean. Its origin is the ``torso``
        keypoint (the ``pelvis`` when there is no torso). A point in the body frame is
        ``R_world_body.T @ (p_world - p_world_torso)`` (see :meth:`in_body_frame`). In a frame whose
        shoulder line is vertical the heading of the nearest earlier frame (or the first later one) is kept.

        Raises:
            InvalidInputError: the shoulder line is vertical in every frame.
        """
        d_world = self["left_shoulder"] - self["right_shoulder"]
        y = d_world.copy()
        y[:, 2] = 0.0
        norm = np.linalg.norm(y, axis=1)
        ok = norm > _MIN_SHOULDER_WIDTH
        if not ok.any():
            raise InvalidInputError(
                f"demonstration {self.source!r}: the shoulder line is vertical in every frame: no heading"
            )
        idx = np.maximum.accumulate(np.where(ok, np.arange(self.n_frames), -1))
        idx[idx < 0] = int(np.argmax(ok))
        y = y[idx] / norm[idx, None]
        z = np.broadcast_to(np.array([0.0, 0.0, 1.0]), y.shape)
        x = np.cross(y, z)
        R_world_body = np.stack([x, y, z], axis=-1)
        p_world_torso = np.array(self["torso"] if "torso" in self.keypoints else self["pelvis"])
        return R_world_body, p_world_torso

    def in_body_frame(self, name: str) -> np.ndarray:
        """Positions ``(T, 3)`` [m] of keypoint ``name`` in the body frame of :meth:`body_frames`."""
        R_world_body, p_world_torso = self.body_frames()
        p_body: np.ndarray = np.einsum("tji,tj->ti", R_world_body, self[name] - p_world_torso)
        return p_body

    # -- files ----------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write to ``.npz`` or ``.csv`` (by suffix), atomically; the formats: :mod:`kinretarget.formats`.

        Raises:
            InvalidInputError: another suffix.
            MotionFileError: the file cannot be written.
        """
        return write_demonstration_file(
            path,
            time=self.time,
            keypoints=self.keypoints,
            source=self.source,
            skeleton=self.skeleton,
            filled=self.filled,
        )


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


@dataclass(frozen=True, eq=False)
class JointSteps:
    """The steps of a joint trajectory between consecutive frames, against the joints' velocity limits.

    Step ``k`` goes from frame ``k`` to frame ``k + 1``.

    Attributes:
        time: the trajectory's time stamps ``(T,)`` [s].
        joint_names: its joints.
        limits: their velocity limits ``(n,)`` [rad/s].
        step: per step, the largest joint change ``(T-1,)`` [rad].
        ratio: per step, the largest ratio of a joint's speed to its velocity limit ``(T-1,)`` (> 1: too
            fast for the robot).
        joint: per step, the index of the joint with that ratio ``(T-1,)``.
    """

    time: np.ndarray
    joint_names: tuple[str, ...]
    limits: np.ndarray
    step: np.ndarray
    ratio: np.ndarray
    joint: np.ndarray

    def above(self, fraction: float = 1.0) -> np.ndarray:
        """Indices of the steps faster than ``fraction`` of a joint's limit (small rounding allowed)."""
        out: np.ndarray = np.flatnonzero(self.ratio > fraction * (1.0 + 1e-9))
        return out

    def joints_above(self, fraction: float = 1.0) -> dict[str, int]:
        """Per joint, how many steps it was the fastest joint of and above ``fraction`` of its limit."""
        k = self.above(fraction)
        names, counts = np.unique(self.joint[k], return_counts=True)
        return {self.joint_names[int(j)]: int(c) for j, c in zip(names, counts, strict=True)}

    def summary(self) -> dict[str, Any]:
        """Plain figures: step percentiles [rad], the largest ratio, the steps above the limit and their joints."""
        if self.step.size == 0:
            return {"steps": 0, "frames_above_limit": 0, "max_step_rad": 0.0, "max_ratio": 0.0}
        k = int(np.argmax(self.ratio))
        return {
            "steps": int(self.step.size),
            "median_step_rad": float(np.median(self.step)),
            "p99_step_rad": float(np.percentile(self.step, 99)),
            "max_step_rad": float(self.step.max()),
            "max_ratio": float(self.ratio[k]),
            "max_ratio_step": k,
            "max_ratio_joint": self.joint_names[int(self.joint[k])],
            "frames_above_limit": int(self.above().size),
            "joints_above_limit": self.joints_above(),
        }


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
    """

    time: np.ndarray
    joint_names: tuple[str, ...]
    positions: np.ndarray
    robot: str
    arms: tuple[str, ...] = ("left", "right")
    status: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int32))

    def __post_init__(self) -> None:
        if not isinstance(self.robot, str) or not self.robot or self.robot != self.robot.strip():
            raise InvalidInputError(f"joint trajectory: robot must be a non-empty name, got {self.robot!r}")
        what = f"joint trajectory of {self.robot!r}"
        if any(c in self.robot for c in ",;#\n\r"):
            raise InvalidInputError(f"{what}: the robot name must not contain , ; # or a line break")
        time = _check_time(self.time, what)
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
                f"{what}: positions have NaN or infinite values in frames {_first(bad.any(axis=1))} "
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
                f"{int(status[unknown].flat[0])} in frames {_first(unknown.any(axis=1))}"
            )
        status = status.astype(np.int32)
        for a in (positions, status):
            a.setflags(write=False)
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
    ) -> JointTrajectory:
        """A trajectory from full configurations ``Q (T, nq)`` of ``robot``.

        Args:
            robot: the robot ``Q`` belongs to.
            time: ``(T,)`` time stamps [s].
            Q: ``(T, nq)`` Pinocchio configurations; the free-flyer base (if any) is dropped.
            status: ``(T, len(arms))`` flags, or per side a ``(T,)`` array (like ``TrackResult.status``);
                None: all ``OK``.
            arms: the status columns' sides (default: the mapping's keys, else the robot's arms).

        Raises:
            InvalidInputError: ``Q`` or ``status`` of the wrong shape.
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
        return Q

    # -- access ---------------------------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        """Number of frames ``T``."""
        return int(self.time.shape[0])

    @property
    def frame_rate(self) -> float:
        """Frames per second [Hz] (from the median time step; NaN for a single frame)."""
        return _frame_rate(self.time)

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
        """The same poses, each step slowed only as much as it must be so that no joint steps faster than
        ``fraction`` of its velocity limit; steps that already do keep their duration."""
        if not (math.isfinite(fraction) and fraction > 0.0):
            raise InvalidInputError(f"fraction must be a positive number, got {fraction}")
        if self.n_frames < 2:
            return self
        dt = np.diff(self.time) * np.maximum(1.0, self._step_ratios(robot) / fraction)
        time = self.time[0] + np.concatenate([[0.0], np.cumsum(dt)])
        return JointTrajectory(time, self.joint_names, self.positions, self.robot, self.arms, self.status)

    def slowed_to_limits(self, robot: Robot, fraction: float = 1.0) -> JointTrajectory:
        """The same poses, slowed uniformly so that no joint steps faster than ``fraction`` of its velocity
        limit (returned unchanged when it already does)."""
        if not (math.isfinite(fraction) and fraction > 0.0):
            raise InvalidInputError(f"fraction must be a positive number, got {fraction}")
        scale = max(1.0, self.speed_ratio(robot) / fraction)
        t0 = self.time[0]
        return JointTrajectory(
            t0 + (self.time - t0) * scale, self.joint_names, self.positions, self.robot, self.arms, self.status
        )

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
