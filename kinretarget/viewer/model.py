"""The viewer's scene model: what every frame shows, computed without a browser or a web server.

A scene is one or more robot tracks (a :class:`~kinretarget.trajectory.JointTrajectory` on its robot,
placed side by side with a lateral offset; a whole-body trajectory's floating base moves the robot from
there) and, optionally, the demonstrator's skeleton (its keypoints scaled to the first robot's arm length,
or its legs' length beside a whole-body trajectory) beside them. The timeline is the first track's frames; the
other tracks and the skeleton follow it by *source frame*: the demonstration frame a trajectory frame
shows (frames that ``make_executable`` inserted, flagged ``DETOUR``, repeat the source frame before them).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from kinretarget.demonstration import Demonstration
from kinretarget.errors import InvalidInputError
from kinretarget.robots import Robot
from kinretarget.status import PoseStatus, flag_names
from kinretarget.trajectory import JointTrajectory

__all__ = [
    "BONES",
    "Badge",
    "SceneModel",
    "Skeleton",
    "Track",
    "TrackFrame",
    "badge",
    "build_scene",
    "source_frames",
]

#: The skeleton's bones between standard keypoints (a bone is drawn where both ends are in the clip).
BONES: tuple[tuple[str, str], ...] = (
    ("pelvis", "torso"),
    ("torso", "neck"),
    ("neck", "head"),
    ("neck", "left_shoulder"),
    ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_wrist"),
    ("neck", "right_shoulder"),
    ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_wrist"),
    ("pelvis", "left_hip"),
    ("left_hip", "left_knee"),
    ("left_knee", "left_ankle"),
    ("left_ankle", "left_toe"),
    ("pelvis", "right_hip"),
    ("right_hip", "right_knee"),
    ("right_knee", "right_ankle"),
    ("right_ankle", "right_toe"),
)
_FEET = ("left_ankle", "left_toe", "right_ankle", "right_toe")
_LEG_POINTS = tuple(f"{side}_{part}" for side in ("left", "right") for part in ("hip", "knee", "ankle", "toe"))

# the flag that colours an arm, most telling first: a held pose hides the motion, a detour is inserted
_COLOURS: tuple[tuple[PoseStatus, tuple[int, int, int]], ...] = (
    (PoseStatus.HELD, (220, 40, 40)),
    (PoseStatus.DETOUR, (150, 60, 220)),
    (PoseStatus.ALTERNATIVE, (255, 150, 0)),
    (PoseStatus.CLAMPED, (230, 210, 0)),
)
_OK_COLOUR = (40, 170, 80)


@dataclass(frozen=True)
class Badge:
    """The status badge of one arm in one frame: the flag names and the colour the arm is drawn in."""

    text: str
    colour: tuple[int, int, int]
    """RGB, 0-255."""


def badge(status: int) -> Badge:
    """The badge of a :class:`~kinretarget.status.PoseStatus` value: its flag names, coloured by the most
    telling of HELD, DETOUR, ALTERNATIVE, CLAMPED (green where none is set)."""
    colour = next((c for flag, c in _COLOURS if status & flag), _OK_COLOUR)
    return Badge(", ".join(flag_names(PoseStatus, int(status))), colour)


def source_frames(trajectory: JointTrajectory) -> np.ndarray:
    """Per trajectory frame, the index of the original (not inserted) frame it shows ``(T,)``.

    Frames flagged ``DETOUR`` on any arm were inserted by ``make_executable`` (bridges, detours); they
    show the original frame before them (the first original frame for leading inserted frames).
    """
    status = trajectory.status
    inserted = (status & int(PoseStatus.DETOUR)).any(axis=1) if status.size else np.zeros(trajectory.n_frames, bool)
    out: np.ndarray = np.maximum(np.cumsum(~inserted) - 1, 0)
    return out


@dataclass(frozen=True, eq=False)
class Track:
    """One trajectory on its robot, placed in the scene.

    Attributes:
        label: the name shown in the viewer (e.g. ``"hoap nusm"``).
        robot: the robot the trajectory is for.
        trajectory: the joint trajectory.
        offset: where the robot's base stands in the scene ``(3,)`` [m] (world frame).
        Q: the robot's full configuration per frame ``(T, nq)``.
        source: per frame, the original frame it shows (:func:`source_frames`).
        arm_points: per arm, the shoulder, elbow and wrist per frame in the scene ``(T, 3, 3)`` [m].
    """

    label: str
    robot: Robot
    trajectory: JointTrajectory
    offset: np.ndarray
    Q: np.ndarray
    source: np.ndarray
    arm_points: dict[str, np.ndarray]

    @classmethod
    def build(cls, robot: Robot, trajectory: JointTrajectory, label: str, offset: np.ndarray) -> Track:
        """The track of ``trajectory`` on ``robot`` at ``offset`` [m].

        Raises:
            InvalidInputError: the trajectory is for another robot, or its joints do not fit it.
        """
        Q = trajectory.configurations(robot)  # refuses another robot's trajectory
        offset = np.asarray(offset, dtype=float).reshape(3)
        return cls(label, robot, trajectory, offset, Q, source_frames(trajectory), _arm_points(robot, Q, offset))

    def frame_at_time(self, t: float) -> int:
        """The last frame of this track at or before time ``t`` [s] (its first frame before it)."""
        k = np.searchsorted(self.trajectory.time, t, side="right") - 1
        return int(np.clip(k, 0, self.trajectory.n_frames - 1))

    def frame_at_source(self, source: int) -> int:
        """The last frame of this track that shows original frame ``source`` (or the nearest before it)."""
        return int(np.clip(np.searchsorted(self.source, source, side="right") - 1, 0, self.trajectory.n_frames - 1))

    def joint_values(self, frame: int) -> dict[str, float]:
        """The trajectory's joint values of ``frame`` by name [rad]."""
        row = self.trajectory.positions[frame]
        return {name: float(v) for name, v in zip(self.trajectory.joint_names, row, strict=True)}

    def badges(self, frame: int) -> dict[str, Badge]:
        """Per arm, the status badge of ``frame``."""
        return {side: badge(int(self.trajectory.status[frame, i])) for i, side in enumerate(self.trajectory.arms)}

    def wrist_paths(self) -> dict[str, np.ndarray]:
        """Per arm, the robot's wrist path in the scene ``(T, 3)`` [m]."""
        return {side: p[:, 2] for side, p in self.arm_points.items()}

    def reachable_cells(self, side: str, max_points: int = 20000) -> np.ndarray:
        """The centres of the arm's reachable grid cells in the scene ``(K, 3)`` [m] (at most ``max_points``,
        every few cells of a larger grid); the grid is loaded from the cache or the shipped grids, or built.

        Raises:
            UnknownNameError: the robot has no such arm.
        """
        from kinretarget.grids import reach_grid

        arm = self.robot.arm(side)
        centres = reach_grid(self.robot, arm.side, progress=False).centres()
        step = max(1, int(np.ceil(centres.shape[0] / max_points)))
        out: np.ndarray = centres[::step] + arm.shoulder + self.offset
        return out


def _arm_points(robot: Robot, Q: np.ndarray, offset: np.ndarray) -> dict[str, np.ndarray]:
    """Per arm, shoulder, elbow and wrist ``(T, 3, 3)`` [m] by Pinocchio forward kinematics, offset."""
    model, data = robot.model, robot.model.createData()  # own data: the viewer's thread is not the robot's
    out = {side: np.empty((Q.shape[0], 3, 3)) for side in robot.arms}
    for k, q in enumerate(Q):
        pin.forwardKinematics(model, data, q)
        for side, arm in robot.arms.items():
            wrist = pin.updateFramePlacement(model, data, arm.wrist_frame_id).translation
            shoulder, elbow = data.oMi[arm.joint_ids[0]].translation, data.oMi[arm.joint_ids[3]].translation
            out[side][k] = (shoulder, elbow, wrist)
    for p in out.values():
        p += offset
    return out


@dataclass(frozen=True, eq=False)
class Skeleton:
    """The demonstrator's keypoints in the scene, scaled to a robot's arm length.

    Attributes:
        names: the keypoints, in column order.
        points: per frame, the keypoints in the scene ``(T, K, 3)`` [m].
        bones: the bones as index pairs into ``names``.
        scale: the scale applied (robot arm length over the demonstrator's).
    """

    names: tuple[str, ...]
    points: np.ndarray
    bones: tuple[tuple[int, int], ...]
    scale: float

    @classmethod
    def build(cls, demo: Demonstration, robot: Robot, offset: np.ndarray, *, ground_z: float | None = None) -> Skeleton:
        """``demo``'s keypoints scaled to ``robot``, its pelvis at frame 0 on ``offset`` [m].

        Args:
            demo: the demonstration.
            robot: the robot it is shown beside.
            offset: where the pelvis of frame 0 goes ``(3,)`` [m].
            ground_z: ``None``: scaled by the arms' lengths (an arms-only trajectory). A height [m]: the
                whole body, scaled by the legs' lengths (as whole-body retargeting scales it), standing
                on the ground at ``ground_z``: its lowest ankle or toe over the clip on it (``offset``'s
                height is then not used).

        Raises:
            InvalidInputError: zero-length arms (legs), or ``ground_z`` for a clip or robot without legs.
        """
        if ground_z is None:
            robot_limb = float(np.mean([a.upper_arm_length + a.forearm_length for a in robot.arms.values()]))
            demo_limb = float(np.mean([sum(demo.arm_lengths(side)) for side in ("left", "right")]))
        else:
            if not robot.legs or any(n not in demo for n in _LEG_POINTS):
                raise InvalidInputError(
                    f"{demo.source or 'demonstration'} on {robot.name}: the whole body needs leg keypoints and a "
                    "robot with legs; show the skeleton scaled by its arms instead"
                )
            robot_limb = float(np.mean([leg.upper_arm_length + leg.forearm_length for leg in robot.legs.values()]))
            demo_limb = _leg_length(demo)
        if not demo_limb > 0.0:
            raise InvalidInputError(f"{demo.source or 'demonstration'}: its limbs have zero length; cannot scale it")
        scale = robot_limb / demo_limb
        names = tuple(demo.names)
        raw = np.stack([demo[n] for n in names], axis=1)
        root = demo["pelvis" if "pelvis" in demo else "torso"][0]
        points = scale * (raw - root) + np.asarray(offset, dtype=float)
        if ground_z is not None:  # feet on the ground, not the pelvis at the robot's base height
            points[..., 2] += ground_z - min(float(points[:, names.index(n), 2].min()) for n in _FEET)
        index = {n: i for i, n in enumerate(names)}
        bones = tuple((index[a], index[b]) for a, b in BONES if a in index and b in index)
        return cls(names, points, bones, scale)

    @property
    def n_frames(self) -> int:
        return int(self.points.shape[0])

    def segments(self, frame: int) -> np.ndarray:
        """The bones of ``frame`` as line segments ``(B, 2, 3)`` [m]."""
        p = self.points[frame]
        return np.array([(p[i], p[j]) for i, j in self.bones]).reshape(-1, 2, 3)

    def wrist_paths(self) -> dict[str, np.ndarray]:
        """Per arm, the scaled demonstrator wrist path ``(T, 3)`` [m]."""
        return {s: self.points[:, self.names.index(f"{s}_wrist")] for s in ("left", "right")}


def _leg_length(demo: Demonstration) -> float:
    """The demonstrator's leg length [m]: the median over frames and legs of hip-knee plus knee-ankle (the
    length :mod:`kinretarget.body.targets` scales by)."""
    lengths = [
        np.linalg.norm(demo[f"{s}_knee"] - demo[f"{s}_hip"], axis=1)
        + np.linalg.norm(demo[f"{s}_ankle"] - demo[f"{s}_knee"], axis=1)
        for s in ("left", "right")
    ]
    return float(np.median(np.concatenate(lengths)))


@dataclass(frozen=True)
class TrackFrame:
    """What one track shows in one timeline frame."""

    label: str
    frame: int
    """The track's own frame index."""
    joints: dict[str, float]
    """Joint values by name [rad]."""
    badges: dict[str, Badge]
    arm_points: dict[str, np.ndarray]
    """Per arm, shoulder, elbow, wrist ``(3, 3)`` [m] in the scene."""


@dataclass(frozen=True, eq=False)
class SceneModel:
    """Every track and the skeleton, on one timeline (the first track's frames).

    Attributes:
        tracks: the robot tracks, the first one sets the timeline.
        skeleton: the demonstrator (``None`` without a demonstration).
        ground_z: the ground's height [m] (the lowest robot frame in the first frame).
        overlays: executions (PyBullet) drawn over the plan they executed: ``(index of the planned
            track, the realised motion as a track at the same place)``; they follow the timeline by time.
    """

    tracks: tuple[Track, ...]
    skeleton: Skeleton | None
    ground_z: float
    overlays: tuple[tuple[int, Track], ...] = ()

    @property
    def time(self) -> np.ndarray:
        """The timeline's time stamps ``(T,)`` [s]."""
        return self.tracks[0].trajectory.time

    @property
    def n_frames(self) -> int:
        return self.tracks[0].trajectory.n_frames

    @property
    def frame_rate(self) -> float:
        """The timeline's frame rate [Hz]."""
        return self.tracks[0].trajectory.frame_rate

    def check_frame(self, frame: int) -> int:
        """``frame`` as an index of the timeline.

        Raises:
            InvalidInputError: out of range.
        """
        if not 0 <= int(frame) < self.n_frames:
            raise InvalidInputError(f"frame {frame} is outside the timeline: give 0 to {self.n_frames - 1}")
        return int(frame)

    def source_of(self, frame: int) -> int:
        """The original frame the timeline's ``frame`` shows."""
        return int(self.tracks[0].source[self.check_frame(frame)])

    def skeleton_frame(self, frame: int) -> int | None:
        """The demonstration frame shown with the timeline's ``frame`` (``None`` without a skeleton)."""
        if self.skeleton is None:
            return None
        n_source = int(self.tracks[0].source[-1]) + 1
        source = self.source_of(frame)
        if n_source != self.skeleton.n_frames:  # the trajectory was resampled: follow by the share of the clip
            source = round(source * (self.skeleton.n_frames - 1) / max(n_source - 1, 1))
        return int(min(source, self.skeleton.n_frames - 1))

    def frame(self, frame: int) -> list[TrackFrame]:
        """What every track shows in the timeline's ``frame``."""
        source = self.source_of(frame)
        out = []
        for i, track in enumerate(self.tracks):
            k = frame if i == 0 else track.frame_at_source(source)
            points = {side: p[k] for side, p in track.arm_points.items()}
            out.append(TrackFrame(track.label, k, track.joint_values(k), track.badges(k), points))
        return out

    def overlay_frames(self, frame: int) -> list[int]:
        """Per overlay, its frame shown with the timeline's ``frame``: the one at the planned track's time."""
        frames = self.frame(frame)
        return [
            ghost.frame_at_time(float(self.tracks[i].trajectory.time[frames[i].frame])) for i, ghost in self.overlays
        ]


def _spacing(robots: Sequence[Robot]) -> float:
    """The lateral distance between two bodies in the scene [m]: three arm lengths of the largest robot."""
    return 3.0 * max(a.upper_arm_length + a.forearm_length for r in robots for a in r.arms.values())


def _ground(track: Track) -> float:
    """The lowest frame of the track's robot in its first frame [m] (its feet, for a standing robot)."""
    data = track.robot.model.createData()
    pin.framesForwardKinematics(track.robot.model, data, track.Q[0])
    return float(min(m.translation[2] for m in data.oMf))


def _skeleton(demo: Demonstration, track: Track, gap: float, ground_z: float) -> Skeleton:
    """The skeleton ``gap`` [m] to the left (+y) of ``track``'s robot: beside its base of frame 0 and scaled
    by the legs, feet on the ground, for a whole-body trajectory (with a base) of a robot with legs; else
    scaled by the arms, its pelvis at the robot's base height."""
    offset = track.offset + np.array([0.0, gap, 0.0])
    base = track.trajectory.base
    if base is None:
        return Skeleton.build(demo, track.robot, offset)
    offset = offset + track.robot.T_world_model.act(base[0, :3])
    whole = bool(track.robot.legs) and all(n in demo for n in _LEG_POINTS)
    return Skeleton.build(demo, track.robot, offset, ground_z=ground_z if whole else None)


def build_scene(
    trajectories: Sequence[tuple[JointTrajectory, Robot]],
    demo: Demonstration | None = None,
    labels: Sequence[str] | None = None,
    spacing: float | None = None,
    executed: Sequence[JointTrajectory | None] | None = None,
) -> SceneModel:
    """The scene of one or more trajectories (each on its robot) and, optionally, their demonstration.

    The first robot stands at the origin, the others to its right (-y) ``spacing`` apart (a whole-body
    trajectory's robot where its base takes it), the skeleton to its left (+y): scaled to the first
    robot's arm length, or beside a whole-body trajectory to its legs' length with its feet on the ground.

    Args:
        trajectories: ``(trajectory, robot)`` pairs; the first one sets the timeline.
        demo: the demonstration they were retargeted from (``None``: robots only).
        labels: a name per trajectory (default: ``robot`` and its index where a robot repeats).
        spacing: the lateral distance between bodies [m] (default: three arm lengths of the largest robot).
        executed: per trajectory, what its robot really did (``Execution.realised`` of
            :func:`kinretarget.sim.execute`), drawn over it; ``None`` where there is none.

    Raises:
        InvalidInputError: no trajectory, a trajectory for another robot than its pair's, labels or
            executions of the wrong count.
    """
    if not trajectories:
        raise InvalidInputError("the viewer needs at least one joint trajectory")
    robots = [r for _, r in trajectories]
    if labels is None:
        names = [r.name for r in robots]
        labels = [n if names.count(n) == 1 else f"{n} {i}" for i, n in enumerate(names)]
    if len(labels) != len(trajectories):
        raise InvalidInputError(f"{len(labels)} labels for {len(trajectories)} trajectories: give one per trajectory")
    gap = _spacing(robots) if spacing is None else float(spacing)
    if not np.isfinite(gap) or gap < 0.0:
        raise InvalidInputError(f"spacing must be a distance >= 0 [m], got {spacing!r}")
    tracks = tuple(
        Track.build(r, t, str(label), np.array([0.0, -i * gap, 0.0]))
        for i, ((t, r), label) in enumerate(zip(trajectories, labels, strict=True))
    )
    ground = min(_ground(t) for t in tracks)
    skeleton = None if demo is None else _skeleton(demo, tracks[0], gap, ground)
    executed = list(executed) if executed is not None else [None] * len(tracks)
    if len(executed) != len(tracks):
        raise InvalidInputError(f"{len(executed)} executions for {len(tracks)} trajectories: give one (or None) each")
    overlays = tuple(
        (i, Track.build(t.robot, real, f"{t.label} executed", t.offset))
        for i, (t, real) in enumerate(zip(tracks, executed, strict=True))
        if real is not None
    )
    return SceneModel(tracks, skeleton, ground, overlays)
