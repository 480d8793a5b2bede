"""What an execution in PyBullet did: :class:`Execution`, its events and the frames that caused them.

The :class:`Execution` compares the realised motion with the planned one at the trajectory's own time
stamps: joint errors, hand errors in Cartesian space (Pinocchio forward kinematics of both), and lists the
events that make a motion infeasible on the body: self-collision contacts (:class:`Contact`), joint-limit
violations (:class:`LimitViolation`) and, for a free base, a fall (:class:`Fall`); the events live in
:mod:`kinretarget.sim.events` and are exported here too. Every event and worst error names the trajectory
frames that were playing (:meth:`Execution.culprits`, :class:`Culprit`); see :mod:`kinretarget.sim.execute`
for how steps belong to frames.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from kinretarget.atomic import atomic_write_text
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.sim.events import PHASES, Contact, Culprit, CulpritKind, Fall, LimitViolation, Phase
from kinretarget.trajectory import JointTrajectory

__all__ = [
    "PHASES",
    "Contact",
    "Culprit",
    "CulpritKind",
    "Execution",
    "Fall",
    "LimitViolation",
    "Phase",
    "TrajectoryLike",
]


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


def _error_culprit(kind: CulpritKind, subject: str, value: float, time: float, frame: int, text: str) -> Culprit:
    """A worst tracking error as a culprit: measured at a frame's stamp, in the trajectory phase."""
    return Culprit(kind, subject, value, time, frame, frame, frame, "trajectory", text)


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
        events: list[Culprit] = [c.culprit() for c in self.contacts]
        events += [v.culprit() for v in self.limit_violations]
        if self.fall is not None:
            events.append(self.fall.culprit())
        return (*self._joint_culprits(joints), *self._hand_culprits(), *sorted(events, key=lambda c: c.time))

    def _joint_culprits(self, joints: int) -> list[Culprit]:
        """The ``joints`` largest joint errors, largest first, at the frames where they were measured."""
        t, names = self.planned.time, self.planned.joint_names
        frames = self._joint_max_frames()
        out = []
        for j in np.argsort(-self.joint_max, kind="stable")[:joints].tolist():
            f, value = int(frames[j]), float(self.joint_max[j])
            text = f"max joint error {value:.4f} rad at frame {f} (t = {t[f]:.2f} s, {names[j]})"
            out.append(_error_culprit("joint_error", names[j], value, float(t[f]), f, text))
        return out

    def _hand_culprits(self) -> list[Culprit]:
        """Each hand's largest error, at the frame where it was measured."""
        t = self.planned.time
        out = []
        for side, f in self.hand_max_frame.items():
            value = float(self.hand_max[side])
            text = f"max {side} hand error {1000 * value:.1f} mm at frame {f} (t = {t[f]:.2f} s)"
            out.append(_error_culprit("hand_error", side, value, float(t[f]), f, text))
        return out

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
