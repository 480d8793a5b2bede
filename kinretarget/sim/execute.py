"""Execute a joint trajectory in a :class:`~kinretarget.sim.world.Simulation` and report what the body did.

The motion is played as seed 004 §5.4.1 does it: a smooth interpolation (minimum jerk) from the current
state to the trajectory's first pose, a short hold there, the trajectory itself (linear between its
samples, its slope as the desired velocity), then optionally a minimum-jerk return to the neutral posture.
Joints the trajectory does not name hold their neutral values throughout.

The :class:`Execution` compares the realised motion with the planned one at the trajectory's own time
stamps: joint errors, hand errors in Cartesian space (Pinocchio forward kinematics of both), and lists the
events that make a motion infeasible on the body: self-collision contacts, joint-limit violations and, for
a free base, a fall.

Every event and worst error names the trajectory frames that were playing (:meth:`Execution.culprits`).
A physics step belongs to frame ``i`` when its time ``τ`` is in ``[t[i], t[i + 1])``: the move from
frame ``i`` to frame ``i + 1`` was being played (the last frame from its stamp on). Steps of the approach,
the hold and the return play no frame: their frame is ``None``. Tracking errors are measured at the
frames' own stamps, so the worst error's frame is the frame where it was measured.
"""

from __future__ import annotations

import json
import math
import numbers
import time as wallclock
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import pinocchio as pin

from kinretarget.atomic import atomic_write_text
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.sim.control import BoundController, Controller, PositionControl
from kinretarget.sim.world import Simulation
from kinretarget.timing import min_jerk
from kinretarget.trajectory import JointTrajectory

if TYPE_CHECKING:
    from kinretarget.collision import SelfCollision

__all__ = ["Contact", "Culprit", "Execution", "Fall", "LimitViolation", "TrajectoryLike", "execute", "min_jerk"]

PHASES = ("approach", "hold", "trajectory", "return")


class TrajectoryLike(Protocol):
    """What :func:`execute` needs of a trajectory (:class:`kinretarget.trajectory.JointTrajectory` has it)."""

    @property
    def time(self) -> np.ndarray:
        """``(T,)`` time stamps [s], strictly increasing."""

    @property
    def joint_names(self) -> Sequence[str]:
        """Names of the 1-dof joints of the columns of :attr:`positions`."""

    @property
    def positions(self) -> np.ndarray:
        """``(T, n)`` joint positions [rad]."""

    @property
    def robot(self) -> str:
        """The name of the robot the trajectory was made for."""


@dataclass(frozen=True)
class Contact:
    """One self-collision episode of a link pair: its deepest point.

    Contacts push the links apart, so the penetration stays small (often well under a millimetre) even when
    an arm presses on the torso for a second: the duration says as much as the depth.

    Attributes:
        time: when the pair first touched [s], on the trajectory's clock (before its first stamp: approach
            or hold).
        link_a, link_b: the links (sorted).
        penetration: the deepest penetration of the episode [m].
        duration: how long the pair stayed in contact [s].
        phase: the phase it started in: ``"approach"``, ``"hold"``, ``"trajectory"`` or ``"return"``.
        first_frame, last_frame: the first and last trajectory frames played while in contact (see the
            module's docstring); ``None`` when the whole episode fell in the approach, hold or return.
    """

    time: float
    link_a: str
    link_b: str
    penetration: float
    duration: float
    phase: str
    first_frame: int | None = None
    last_frame: int | None = None


@dataclass(frozen=True)
class LimitViolation:
    """One episode of a joint beyond its limit: its worst sample.

    Attributes:
        time: when it was worst [s], on the trajectory's clock.
        joint: the joint.
        value: the joint position then [rad].
        limit: the limit it passed [rad].
        duration: how long it stayed beyond [s].
        phase: the execution phase.
        frame: the trajectory frame playing at the worst sample (``None``: approach, hold or return).
        first_frame, last_frame: the first and last frames played during the episode (``None``: none).
    """

    time: float
    joint: str
    value: float
    limit: float
    duration: float
    phase: str
    frame: int | None = None
    first_frame: int | None = None
    last_frame: int | None = None


@dataclass(frozen=True)
class Fall:
    """The free base fell: its height dropped or it tilted beyond the thresholds.

    Attributes:
        time: the first time a threshold was crossed [s], on the trajectory's clock.
        height_drop: the base's height loss then [m] (relative to the start).
        tilt: the base's tilt then [rad] (angle of its start-up axis from the vertical).
        phase: the execution phase.
        frame: the trajectory frame playing then (``None``: approach, hold or return).
    """

    time: float
    height_drop: float
    tilt: float
    phase: str
    frame: int | None = None


@dataclass(frozen=True)
class Culprit:
    """A failure or a worst tracking error of an execution, tied to the trajectory frames playing then.

    Attributes:
        kind: ``"joint_error"``, ``"hand_error"``, ``"contact"``, ``"limit_violation"`` or ``"fall"``.
        subject: the joint (joint error, limit violation), the arm side (hand error), the link pair
            ``"link_a/link_b"`` (contact), or ``"base"`` (fall).
        value: the largest joint error [rad] or hand distance [m], the deepest penetration [m], the joint
            position at the worst sample beyond the limit [rad], or the base's height drop [m].
        time: when [s], on the trajectory's clock: the worst frame's stamp for an error, the event's time
            for an event (first touch of a contact, worst sample of a limit violation, start of a fall).
        frame: the frame of the worst error, of a limit violation's worst sample or of a fall; a contact's
            first frame. ``None`` when it happened outside the trajectory phase (approach, hold, return).
        first_frame, last_frame: the frames played during the episode (an error or a fall: ``frame``).
        phase: the execution phase (``"trajectory"`` for the errors, measured at the frames' stamps).
        description: one line for a person, e.g. ``"max joint error 0.8123 rad at frame 40 (t = 1.33 s,
            left_shoulder_pitch)"``.
    """

    kind: str
    subject: str
    value: float
    time: float
    frame: int | None
    first_frame: int | None
    last_frame: int | None
    phase: str
    description: str


def _frames_text(first: int | None, last: int | None, phase: str) -> str:
    if first is None or last is None:
        return f"in the {phase} (no trajectory frame)"
    return f"frame {first}" if first == last else f"frames {first}-{last}"


def _json_default(value: object) -> object:
    """numpy scalars and arrays as plain numbers and lists (for :func:`json.dumps`)."""
    if isinstance(value, (np.ndarray, np.generic)):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


@dataclass(frozen=True, eq=False)
class Execution:
    """What the simulated body did with a planned joint trajectory.

    Attributes:
        robot: the robot's name.
        planned: the trajectory as commanded (its own joints; the others held neutral).
        realised: the realised positions of the same joints at the same time stamps.
        joint_rms, joint_max: per joint of ``planned.joint_names``, RMS and largest tracking error [rad].
        hand_planned, hand_realised: per arm, the wrist frame's world positions ``(T, 3)`` [m] by Pinocchio
            forward kinematics of the planned and of the realised configurations (realised base included).
        hand_rms, hand_max: per arm, RMS and largest distance between the two [m].
        contacts: self-collision episodes (empty when self-collision was not simulated).
        limit_violations: joint-limit violation episodes.
        fall: the fall of a free base, or None.
        base_drift: largest distance of the base from its start [m].
        settings: the simulation and control parameters used.
        notes: what a user should know (model repairs, excluded pairs).
        wall_time: wall-clock time of the physics loop [s]; ``simulated_time``: simulated time [s].
        joint_max_frame: per joint of ``planned.joint_names``, the frame of its largest tracking error
            (``joint_max``); empty for a report built without it (then taken from ``realised - planned``,
            unwrapped).
    """

    robot: str
    planned: JointTrajectory
    realised: JointTrajectory
    joint_rms: np.ndarray
    joint_max: np.ndarray
    hand_planned: dict[str, np.ndarray]
    hand_realised: dict[str, np.ndarray]
    hand_rms: dict[str, float]
    hand_max: dict[str, float]
    contacts: tuple[Contact, ...]
    limit_violations: tuple[LimitViolation, ...]
    fall: Fall | None
    base_drift: float
    settings: dict[str, Any] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    wall_time: float = 0.0
    simulated_time: float = 0.0
    joint_max_frame: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))

    @property
    def feasible(self) -> bool:
        """No self-collision, no joint-limit violation and no fall."""
        return not self.contacts and not self.limit_violations and self.fall is None

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second of the physics loop."""
        return self.simulated_time / self.wall_time if self.wall_time > 0.0 else math.inf

    def hand_offset(self, side: str) -> np.ndarray:
        """Mean realised minus planned wrist position ``(3,)`` [m] of one arm (``[2] < 0``: the hand sags).

        Raises:
            UnknownNameError: no such arm.
        """
        if side not in self.hand_planned:
            raise UnknownNameError("arm", side, self.hand_planned, hint=f"execution on {self.robot!r}")
        offset: np.ndarray = (self.hand_realised[side] - self.hand_planned[side]).mean(axis=0)
        return offset

    def _joint_max_frames(self) -> np.ndarray:
        if len(self.joint_max_frame) == len(self.planned.joint_names):
            return np.asarray(self.joint_max_frame, dtype=np.intp)
        error = np.abs(self.realised.positions - self.planned.positions)
        frames: np.ndarray = np.argmax(error, axis=0) if error.size else np.zeros(0, dtype=np.intp)
        return frames

    @property
    def hand_max_frame(self) -> dict[str, int]:
        """Per arm, the frame of the largest distance between the realised and the planned wrist."""
        return {
            side: int(np.argmax(np.linalg.norm(self.hand_realised[side] - self.hand_planned[side], axis=1)))
            for side in self.hand_planned
        }

    def culprits(self, joints: int = 1) -> tuple[Culprit, ...]:
        """The worst tracking errors and every event, each with the trajectory frames that were playing.

        First the ``joints`` joints with the largest tracking errors (largest first), then each hand's
        largest error, then the contacts, limit violations and fall in time order.

        Raises:
            InvalidInputError: ``joints`` < 0.
        """
        if joints < 0:
            raise InvalidInputError(f"joints must be >= 0 (how many joints' worst errors to list), got {joints}")
        t = self.planned.time
        names = self.planned.joint_names
        out: list[Culprit] = []
        frames = self._joint_max_frames()
        for j in np.argsort(-self.joint_max, kind="stable")[:joints].tolist():
            f = int(frames[j])
            value = float(self.joint_max[j])
            out.append(
                Culprit(
                    "joint_error",
                    names[j],
                    value,
                    float(t[f]),
                    f,
                    f,
                    f,
                    "trajectory",
                    f"max joint error {value:.4f} rad at frame {f} (t = {t[f]:.2f} s, {names[j]})",
                )
            )
        for side, f in self.hand_max_frame.items():
            value = float(self.hand_max[side])
            out.append(
                Culprit(
                    "hand_error",
                    side,
                    value,
                    float(t[f]),
                    f,
                    f,
                    f,
                    "trajectory",
                    f"max {side} hand error {1000 * value:.1f} mm at frame {f} (t = {t[f]:.2f} s)",
                )
            )
        events: list[Culprit] = []
        for c in self.contacts:
            events.append(
                Culprit(
                    "contact",
                    f"{c.link_a}/{c.link_b}",
                    c.penetration,
                    c.time,
                    c.first_frame,
                    c.first_frame,
                    c.last_frame,
                    c.phase,
                    f"contact {c.link_a}/{c.link_b} {_frames_text(c.first_frame, c.last_frame, c.phase)} "
                    f"(t = {c.time:.3f} s, {c.phase}): for {c.duration:.3f} s, "
                    f"up to {1000 * c.penetration:.2f} mm deep",
                )
            )
        for v in self.limit_violations:
            where = f"at frame {v.frame}" if v.frame is not None else f"in the {v.phase} (no trajectory frame)"
            episode = (
                f", {_frames_text(v.first_frame, v.last_frame, v.phase)}"
                if v.first_frame is not None and v.first_frame != v.last_frame
                else ""
            )
            events.append(
                Culprit(
                    "limit_violation",
                    v.joint,
                    v.value,
                    v.time,
                    v.frame,
                    v.first_frame,
                    v.last_frame,
                    v.phase,
                    f"limit {v.joint} = {v.value:.4f} rad beyond {v.limit:.4f} rad {where} "
                    f"(t = {v.time:.3f} s, {v.phase}, for {v.duration:.3f} s{episode})",
                )
            )
        if self.fall is not None:
            fa = self.fall
            where = f"at frame {fa.frame}" if fa.frame is not None else f"in the {fa.phase} (no trajectory frame)"
            events.append(
                Culprit(
                    "fall",
                    "base",
                    fa.height_drop,
                    fa.time,
                    fa.frame,
                    fa.frame,
                    fa.frame,
                    fa.phase,
                    f"fall {where} (t = {fa.time:.3f} s, {fa.phase}): height drop {fa.height_drop:.3f} m, "
                    f"tilt {fa.tilt:.3f} rad",
                )
            )
        return tuple(out + sorted(events, key=lambda c: c.time))

    def summary(self) -> str:
        """A few lines for a person: feasibility, worst errors and events, with the frames they happened at."""
        names = self.planned.joint_names
        culprits = self.culprits()
        lines = [
            f"execution on {self.robot!r}: {'feasible' if self.feasible else 'NOT feasible'} "
            f"({self.planned.n_frames} frames, {self.simulated_time:.2f} s simulated, "
            f"{self.real_time_factor:.1f}x real time; {self.settings.get('control', {}).get('mode', '?')} control)"
        ]
        if names:
            worst = int(np.argmax(self.joint_max))
            lines.append(
                f"  joints: RMS error median {np.median(self.joint_rms):.4f} rad, largest RMS "
                f"{self.joint_rms.max():.4f} rad; max error {self.joint_max[worst]:.4f} rad ({names[worst]})"
            )
        for side in self.hand_planned:
            dz = self.hand_offset(side)[2]
            lines.append(
                f"  {side} hand: RMS error {1000 * self.hand_rms[side]:.1f} mm, "
                f"max {1000 * self.hand_max[side]:.1f} mm, mean height offset {1000 * dz:+.1f} mm"
            )
        errors = [c for c in culprits if c.kind in ("joint_error", "hand_error")]
        if errors:
            lines.append("  worst errors, at the trajectory's frames:")
            lines.extend(f"    {c.description}" for c in errors)
        for kind, title in (("contact", "self-collision contacts"), ("limit_violation", "joint-limit violations")):
            events = [c for c in culprits if c.kind == kind]
            lines.append(f"  {title}: {len(events)}")
            lines.extend(f"    {c.description}" for c in events[:5])
            if len(events) > 5:
                lines.append(f"    ... and {len(events) - 5} more")
        lines.extend(f"  FELL: {c.description}" for c in culprits if c.kind == "fall")
        lines.append(f"  base drift: {1000 * self.base_drift:.1f} mm")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """The report as plain JSON-able values (errors, events, settings; not the sampled positions)."""
        names = self.planned.joint_names
        return {
            "robot": self.robot,
            "feasible": self.feasible,
            "frames": self.planned.n_frames,
            "simulated_time": self.simulated_time,
            "wall_time": self.wall_time,
            "settings": self.settings,
            "joint_rms": {n: float(x) for n, x in zip(names, self.joint_rms, strict=True)},
            "joint_max": {n: float(x) for n, x in zip(names, self.joint_max, strict=True)},
            "hand_rms": dict(self.hand_rms),
            "hand_max": dict(self.hand_max),
            "hand_offset": {side: self.hand_offset(side).tolist() for side in self.hand_planned},
            "contacts": [c.__dict__ for c in self.contacts],
            "limit_violations": [v.__dict__ for v in self.limit_violations],
            "fall": None if self.fall is None else self.fall.__dict__,
            "base_drift": self.base_drift,
            "notes": list(self.notes),
            "joint_max_frame": {n: int(f) for n, f in zip(names, self._joint_max_frames(), strict=True)},
            "hand_max_frame": self.hand_max_frame,
            "culprits": [c.__dict__ for c in self.culprits()],
        }

    def to_json(self) -> str:
        """:meth:`to_dict` as JSON text."""
        return json.dumps(self.to_dict(), indent=1, default=_json_default)

    def save_json(self, path: str | Path) -> Path:
        """Write :meth:`to_json` atomically (a temporary file in the same folder, then a rename)."""
        return atomic_write_text(path, self.to_json())


def _check_trajectory(sim: Simulation, trajectory: TrajectoryLike) -> tuple[np.ndarray, tuple[str, ...], np.ndarray]:
    """Time ``(T,)``, joint names and positions ``(T, n)`` of a trajectory for ``sim``'s robot, validated."""
    robot = sim.robot
    name = getattr(trajectory, "robot", None)
    if name != robot.name:
        raise InvalidInputError(
            f"this trajectory is for robot {name!r}, but the simulation runs {robot.name!r}; "
            f"simulate it with kinretarget.load_robot({name!r}) or retarget again for {robot.name!r}"
        )
    names = tuple(str(n) for n in trajectory.joint_names)
    for n in names:
        if n not in sim.joints.names:
            raise UnknownNameError(
                "joint",
                n,
                sim.joints.names,
                hint=f"robot {robot.name!r} has no 1-dof joint of that name; the trajectory cannot be executed",
            )
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise InvalidInputError(f"the trajectory names joints more than once: {', '.join(dup)}")
    t = np.asarray(trajectory.time, dtype=float)
    if t.ndim != 1 or t.size < 1 or not np.isfinite(t).all() or (np.diff(t) <= 0).any():
        raise InvalidInputError("trajectory time must be (T,) finite, strictly increasing time stamps [s], T >= 1")
    Q = np.asarray(trajectory.positions, dtype=float)
    if Q.shape != (t.size, len(names)) or not np.isfinite(Q).all():
        raise InvalidInputError(
            f"trajectory positions must be finite with shape (T, n) = ({t.size}, {len(names)}), got {Q.shape}"
        )
    return t, names, Q


def _check_durations(**durations: float) -> None:
    for what, value in durations.items():
        if not (isinstance(value, numbers.Real) and math.isfinite(value) and value >= 0.0):
            raise InvalidInputError(f"{what} must be a finite duration >= 0 [s], got {value!r}")


def _interp_rows(t_grid: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Rows ``values (N, ...)`` sampled at ``t_grid (N,)``, linearly interpolated at ``t`` (clamped at the ends)."""
    if t_grid.size == 1:
        return np.repeat(values[:1], t.size, axis=0)
    i = np.clip(np.searchsorted(t_grid, t, side="right") - 1, 0, t_grid.size - 2)
    w = np.clip((t - t_grid[i]) / (t_grid[i + 1] - t_grid[i]), 0.0, 1.0)
    w = w.reshape((-1,) + (1,) * (values.ndim - 1))
    out: np.ndarray = (1.0 - w) * values[i] + w * values[i + 1]
    return out


def _episodes(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` index ranges of the runs of True in a 1-D mask."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist(), strict=True))


@dataclass(frozen=True)
class _Plan:
    """The desired state at the end of every physics step, and where the phases end (step counts)."""

    q: np.ndarray  # (N, n) [rad]
    v: np.ndarray  # (N, n) [rad/s]
    edges: tuple[int, int, int]  # last step of the approach, of the hold, of the trajectory
    t_start: float  # the time of the state before the first step [s], on the trajectory's clock
    time: np.ndarray  # (T,) the trajectory's stamps [s]
    h: float  # the physics time step [s]

    def phase(self, k: int) -> str:
        """The phase the state after ``k`` steps belongs to."""
        return PHASES[int(np.searchsorted(np.array(self.edges), k, side="left"))] if k > 0 else PHASES[0]

    def frames(self, steps: np.ndarray) -> np.ndarray:
        """The trajectory frame playing at the state after each of ``steps`` steps; ``-1`` outside the trajectory.

        In the trajectory phase (``edges[1] < k <= edges[2]``) the state after ``k`` steps is at
        ``τ = t[0] + (k - edges[1]) h`` and belongs to frame ``i`` with ``t[i] <= τ < t[i + 1]`` (the last
        frame from its stamp on); a step landing on a stamp up to rounding belongs to that stamp's frame.
        """
        k = np.asarray(steps, dtype=np.intp)
        tau = self.time[0] + (k - self.edges[1]) * self.h
        i = np.searchsorted(self.time, tau + 1e-9 * self.h, side="right") - 1
        i = np.clip(i, 0, self.time.size - 1)
        inside = (k > self.edges[1]) & (k <= self.edges[2])
        out: np.ndarray = np.where(inside, i, -1).astype(np.intp)
        return out

    def frame(self, k: int) -> int | None:
        """:meth:`frames` of one step, ``None`` outside the trajectory."""
        f = int(self.frames(np.array([k]))[0])
        return None if f < 0 else f

    def frame_range(self, start: int, stop: int) -> tuple[int | None, int | None]:
        """The first and last frames played by the states after ``start`` to ``stop - 1`` steps (``None``: none)."""
        f = self.frames(np.arange(start, stop))
        f = f[f >= 0]
        return (int(f.min()), int(f.max())) if f.size else (None, None)


def _min_jerk_segment(path: np.ndarray, steps: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities ``(steps, n)`` at the end of each step of a minimum-jerk move along the
    waypoints ``path (K, n)`` (K >= 2), timed by its length in the largest joint change per segment."""
    s, ds = min_jerk(np.arange(1, steps + 1) / max(steps, 1))
    seg = np.diff(path, axis=0)
    lengths = np.abs(seg).max(axis=1)
    total = float(lengths.sum())
    if path.shape[0] == 2 or total == 0.0:
        delta = path[-1] - path[0]
        return path[0] + s[:, None] * delta, ds[:, None] * delta / max(steps * h, h)
    knots = np.concatenate([[0.0], np.cumsum(lengths)])
    arc = s * total
    q = np.stack([np.interp(arc, knots, path[:, j]) for j in range(path.shape[1])], axis=1)
    k = np.clip(np.searchsorted(knots, arc, side="right") - 1, 0, lengths.size - 1)
    direction = seg[k] / np.where(lengths[k] > 0.0, lengths[k], 1.0)[:, None]
    return q, direction * (ds * total / max(steps * h, h))[:, None]


def _waypoints(sim: Simulation, checker: SelfCollision | None, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Joint values ``(K, n)`` from ``a`` to ``b``: the straight move, or where it collides (``checker``) a
    collision-free path (:func:`kinretarget.transitions.free_path`) if one is found."""
    straight = np.stack([a, b])
    if checker is None or np.array_equal(a, b):
        return straight
    from kinretarget.transitions import colliding_segments, free_path

    joints = sim.joints
    Q = np.tile(sim.robot.q_neutral, (2, 1))
    joints.set_in_configuration(Q, straight)
    try:
        if not colliding_segments(checker, Q)[0]:
            return straight
        path = free_path(checker, Q[0], Q[1])
    except InvalidInputError:  # an end in collision, or a continuous joint that moves: the straight move
        return straight
    return straight if path is None else joints.joints_from_configuration(path)


def _plan(
    approach_path: np.ndarray,
    return_path: np.ndarray,
    t: np.ndarray,
    Qd: np.ndarray,
    h: float,
    approach: float,
    hold: float,
    return_duration: float,
) -> _Plan:
    """Minimum jerk from ``q0`` to ``Qd[0]`` (along ``approach_path``, whose ends they are), a hold, ``Qd``
    linear between its stamps, minimum jerk to neutral (along ``return_path``)."""
    n_approach, n_hold, n_return = round(approach / h), round(hold / h), round(return_duration / h)
    n_traj = math.ceil((t[-1] - t[0]) / h - 1e-9)
    q_approach, v_approach = _min_jerk_segment(approach_path, n_approach, h)
    t_steps = t[0] + np.arange(1, n_traj + 1) * h
    q_traj = _interp_rows(t, Qd, t_steps)
    if t.size > 1:
        slope = np.diff(Qd, axis=0) / np.diff(t)[:, None]
        segment = np.clip(np.searchsorted(t, t_steps, side="left") - 1, 0, t.size - 2)
        v_traj = np.where((t_steps <= t[-1])[:, None], slope[segment], 0.0)
    else:
        v_traj = np.zeros_like(q_traj)
    q_return, v_return = _min_jerk_segment(return_path, n_return, h)
    q = np.concatenate([q_approach, np.tile(Qd[0], (n_hold, 1)), q_traj, q_return])
    v = np.concatenate([v_approach, np.zeros((n_hold, Qd.shape[1])), v_traj, v_return])
    edges = (n_approach, n_approach + n_hold, n_approach + n_hold + n_traj)
    return _Plan(q, v, edges, float(t[0] - (n_approach + n_hold) * h), t, h)


@dataclass(frozen=True)
class _Record:
    """What the physics loop saw after every step (row 0: before the first)."""

    q: np.ndarray  # (N + 1, n) joint positions [rad]
    base: np.ndarray  # (N + 1, 7) root link poses, x y z qx qy qz qw [m]
    contacts: list[tuple[int, str, str, float]]  # (step, link_a, link_b, penetration [m])
    wall_time: float  # [s]


def _run(sim: Simulation, bound: BoundController, plan: _Plan, contact_tolerance: float) -> _Record:
    """The control loop: command, step, read the state (and the contacts), for every planned step."""
    n_steps = plan.q.shape[0]
    q, v = sim.joint_state()
    q_rec = np.empty((n_steps + 1, q.size))
    base_rec = np.empty((n_steps + 1, 7))
    q_rec[0] = q
    base_rec[0] = sim.base_com_state()
    contacts: list[tuple[int, str, str, float]] = []
    started = wallclock.perf_counter()
    for k in range(n_steps):
        bound.apply(plan.q[k], plan.v[k], q, v)
        sim.step()
        q, v = sim.joint_state()
        q_rec[k + 1] = q
        base_rec[k + 1] = sim.base_com_state()  # raw: converted once, after the loop
        if sim.self_collision:
            contacts.extend((k + 1, a, b, depth) for a, b, depth in sim.self_contacts(contact_tolerance))
    wall = wallclock.perf_counter() - started
    return _Record(q_rec, sim.base_poses_from_com(base_rec), contacts, wall)


def _wrist_positions(sim: Simulation, Q: np.ndarray) -> dict[str, np.ndarray]:
    """Per arm, the wrist frame's world positions ``(T, 3)`` [m] at Pinocchio configurations ``Q (T, nq)``."""
    robot = sim.robot
    model = robot.model
    data = model.createData()
    out = {side: np.empty((Q.shape[0], 3)) for side in robot.arms}
    for i, q in enumerate(Q):
        pin.forwardKinematics(model, data, q)
        for side, arm in robot.arms.items():
            out[side][i] = pin.updateFramePlacement(model, data, arm.wrist_frame_id).translation
    return out


def _limit_violations(sim: Simulation, record: _Record, plan: _Plan, tolerance: float) -> list[LimitViolation]:
    """One event per joint and episode beyond a limit by more than ``tolerance``, at its worst sample."""
    joints, h = sim.joints, sim.time_step
    events = []
    for limit, sign in ((joints.lower, -1.0), (joints.upper, 1.0)):
        excess = sign * (record.q - limit[None, :])  # > 0 beyond the limit
        for j in np.flatnonzero((excess > tolerance).any(axis=0)):
            for start, stop in _episodes(excess[:, j] > tolerance):
                k = start + int(np.argmax(excess[start:stop, j]))
                first, last = plan.frame_range(start, stop)
                events.append(
                    LimitViolation(
                        time=plan.t_start + k * h,
                        joint=joints.names[j],
                        value=float(record.q[k, j]),
                        limit=float(limit[j]),
                        duration=(stop - start) * h,
                        phase=plan.phase(k),
                        frame=plan.frame(k),
                        first_frame=first,
                        last_frame=last,
                    )
                )
    return sorted(events, key=lambda e: e.time)


def _contact_episodes(record: _Record, plan: _Plan, h: float) -> list[Contact]:
    """One event per link pair and run of consecutive steps in contact, with its deepest penetration."""
    depth: dict[tuple[str, str], np.ndarray] = {}
    n = record.q.shape[0]
    for k, a, b, d in record.contacts:
        per_step = depth.setdefault((a, b), np.zeros(n))
        per_step[k] = max(per_step[k], d, np.finfo(float).tiny)  # a touch of zero depth still counts
    events = []
    for (a, b), per_step in depth.items():
        for start, stop in _episodes(per_step > 0.0):
            first, last = plan.frame_range(start, stop)
            events.append(
                Contact(
                    time=plan.t_start + start * h,
                    link_a=a,
                    link_b=b,
                    penetration=float(per_step[start:stop].max()),
                    duration=(stop - start) * h,
                    phase=plan.phase(start),
                    first_frame=first,
                    last_frame=last,
                )
            )
    return sorted(events, key=lambda e: e.time)


def _fall(record: _Record, plan: _Plan, h: float, fall_height: float, fall_tilt: float) -> Fall | None:
    """The first step at which the base dropped more than ``fall_height`` or tilted more than ``fall_tilt``."""
    p_base, quats = record.base[:, :3], record.base[:, 3:]
    R0 = pin.Quaternion(quats[0, 3], *quats[0, :3]).matrix()
    up_in_base = R0.T @ np.array([0.0, 0.0, 1.0])
    # the world z of the base axis that pointed up at the start, for every recorded orientation
    ups_z = np.array([(pin.Quaternion(w, x, y, z).matrix() @ up_in_base)[2] for x, y, z, w in quats])
    tilt = np.arccos(np.clip(ups_z, -1.0, 1.0))
    drop = p_base[0, 2] - p_base[:, 2]
    fallen = (drop > fall_height) | (tilt > fall_tilt)
    if not fallen.any():
        return None
    k = int(np.argmax(fallen))
    return Fall(plan.t_start + k * h, float(drop[k]), float(tilt[k]), plan.phase(k), plan.frame(k))


def execute(
    sim: Simulation,
    trajectory: TrajectoryLike,
    controller: Controller | None = None,
    *,
    approach: float = 1.0,
    hold: float = 0.25,
    return_to_neutral: bool = True,
    return_duration: float = 1.0,
    contact_tolerance: float = 0.0,
    limit_tolerance: float = 0.01,
    fall_height: float = 0.1,
    fall_tilt: float = 0.5,
    checker: SelfCollision | None = None,
) -> Execution:
    """Play a joint trajectory on the simulated robot and compare what it did with the plan.

    Args:
        sim: the simulation; the motion starts from its current state.
        trajectory: a :class:`~kinretarget.trajectory.JointTrajectory` (or anything with ``time``,
            ``joint_names``, ``positions`` and ``robot``); joints are matched by name.
        controller: the control mode (default :class:`~kinretarget.sim.control.PositionControl`).
        approach: duration of the minimum-jerk move from the current state to the first pose [s].
        hold: time held at the first pose before the trajectory starts [s].
        return_to_neutral: end with a minimum-jerk move back to the neutral posture.
        return_duration: duration of that move [s].
        contact_tolerance: penetrations up to this depth are not reported [m].
        limit_tolerance: excursions beyond a joint limit up to this are not reported [rad].
        fall_height: a free base that drops more than this has fallen [m].
        fall_tilt: a free base that tilts more than this has fallen [rad].
        checker: the collision checker for the approach and the return: where their straight move collides
            they follow a collision-free path. Default: the simulation's
            (:meth:`~kinretarget.sim.world.Simulation.collision_checker`) when it checks self-collision.

    Returns:
        The :class:`Execution` report; events are timed on the trajectory's clock and name the frames of
        ``trajectory`` that were playing (:meth:`Execution.culprits`).

    Raises:
        InvalidInputError: the trajectory is for another robot, malformed, or an argument is out of range.
        UnknownNameError: the trajectory names a joint the robot does not have.
    """
    if not sim.connected:
        raise InvalidInputError("the simulation is closed; build a new Simulation")
    t, names, P = _check_trajectory(sim, trajectory)
    _check_durations(
        approach=approach,
        hold=hold,
        return_duration=return_duration,
        contact_tolerance=contact_tolerance,
        limit_tolerance=limit_tolerance,
        fall_height=fall_height,
        fall_tilt=fall_tilt,
    )
    bound = (controller if controller is not None else PositionControl()).bind(sim)
    joints, robot, h = sim.joints, sim.robot, sim.time_step
    cols = np.array([joints.position(n) for n in names], dtype=np.intp)
    Qd = np.tile(joints.q_neutral, (t.size, 1))  # the trajectory's joints; the others neutral
    Qd[:, cols] = P
    q0, _ = sim.joint_state()
    if checker is None and sim.self_collision:
        checker = sim.collision_checker()
    back = _waypoints(sim, checker, Qd[-1], joints.q_neutral) if return_to_neutral else np.stack([Qd[-1], Qd[-1]])
    paths = (_waypoints(sim, checker, q0, Qd[0]), back)
    plan = _plan(*paths, t, Qd, h, approach, hold, return_duration if return_to_neutral else 0.0)
    record = _run(sim, bound, plan, contact_tolerance)

    # The realised joints and base at the trajectory's stamps; the errors.
    tau = plan.t_start + np.arange(record.q.shape[0]) * h  # the time of each recorded state
    realised_all = _interp_rows(tau, record.q, t)
    realised = realised_all[:, cols]
    error = realised - P
    wrap = joints.continuous[cols]
    error[:, wrap] = (error[:, wrap] + np.pi) % (2.0 * np.pi) - np.pi
    Q_plan = np.tile(robot.q_neutral, (t.size, 1))
    joints.set_in_configuration(Q_plan, Qd)
    Q_real = np.tile(robot.q_neutral, (t.size, 1))
    joints.set_in_configuration(Q_real, realised_all)
    if sim.base == "free":
        base_at = _interp_rows(tau, record.base, t)
        T_model_world = robot.T_world_model.inverse()
        for i, xyzquat in enumerate(base_at):
            xyzquat[3:] /= np.linalg.norm(xyzquat[3:])
            Q_real[i, :7] = pin.SE3ToXYZQUAT(T_model_world * pin.XYZQUATToSE3(xyzquat))
    hand_planned, hand_realised = _wrist_positions(sim, Q_plan), _wrist_positions(sim, Q_real)
    distance = {side: np.linalg.norm(hand_realised[side] - hand_planned[side], axis=1) for side in robot.arms}

    p_base = record.base[:, :3]
    settings: dict[str, Any] = {
        "base": sim.base,
        "gravity": sim.gravity,
        "time_step": h,
        "self_collision": sim.self_collision,
        "control": bound.describe(),
        "approach": plan.edges[0] * h,
        "hold": (plan.edges[1] - plan.edges[0]) * h,
        "return_duration": (plan.q.shape[0] - plan.edges[2]) * h,
        "contact_tolerance": contact_tolerance,
        "limit_tolerance": limit_tolerance,
        "fall_height": fall_height,
        "fall_tilt": fall_tilt,
    }
    return Execution(
        robot=robot.name,
        planned=JointTrajectory(time=t, joint_names=names, positions=P, robot=robot.name, arms=()),
        realised=JointTrajectory(time=t, joint_names=names, positions=realised, robot=robot.name, arms=()),
        joint_rms=np.sqrt(np.mean(error**2, axis=0)),
        joint_max=np.abs(error).max(axis=0),
        joint_max_frame=np.argmax(np.abs(error), axis=0).astype(np.intp),
        hand_planned=hand_planned,
        hand_realised=hand_realised,
        hand_rms={side: float(np.sqrt(np.mean(d**2))) for side, d in distance.items()},
        hand_max={side: float(d.max()) for side, d in distance.items()},
        contacts=tuple(_contact_episodes(record, plan, h)),
        limit_violations=tuple(_limit_violations(sim, record, plan, limit_tolerance)),
        fall=_fall(record, plan, h, fall_height, fall_tilt) if sim.base == "free" else None,
        base_drift=float(np.linalg.norm(p_base - p_base[0], axis=1).max()),
        settings=settings,
        notes=tuple(sim.notes),
        wall_time=record.wall_time,
        simulated_time=plan.q.shape[0] * h,
    )
