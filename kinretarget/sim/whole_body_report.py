"""What a whole-body execution did: :class:`WholeBodyExecution`, with a :class:`FootReport` per foot.

The report of :func:`~kinretarget.sim.whole_body.execute_whole_body`: per foot its penetration into the
ground and its stances (:class:`Stance`, each with its slip), the joints' tracking errors, the base's drift
and fall (a free base), the self-contacts and limit violations, and a verdict against
:class:`WholeBodyThresholds` (:attr:`WholeBodyExecution.feasible`, :meth:`WholeBodyExecution.failures`);
:meth:`WholeBodyExecution.summary` prints it for a person.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Literal, get_args

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.sim.events import Contact, Fall, LimitViolation
from kinretarget.trajectory import JointTrajectory

__all__ = ["BASE_MODES", "BaseMode", "FootReport", "Stance", "WholeBodyExecution", "WholeBodyThresholds"]

#: How the floating base moves: along the plan (``"kinematic"``) or by the physics alone (``"free"``).
BaseMode = Literal["kinematic", "free"]
BASE_MODES: tuple[BaseMode, ...] = get_args(BaseMode)


@dataclass(frozen=True)
class WholeBodyThresholds:
    """What :attr:`WholeBodyExecution.feasible` accepts, and what counts as touching or falling.

    Attributes:
        penetration: deepest foot penetration into the ground [m].
        slip: largest slip of one stance [m].
        joint_error: largest joint tracking error [rad].
        base_drift: largest distance of a free base from its planned position [m].
        touch: a foot closer to the ground than this touches it [m].
        fall_height: a free base lower than planned by more than this has fallen [m].
        fall_tilt: a free base tilted from its planned orientation by more than this has fallen [rad].
        limit_tolerance: excursions beyond a joint limit up to this are not reported [rad].
    """

    penetration: float = 0.005
    slip: float = 0.01
    joint_error: float = 0.1
    base_drift: float = 0.05
    touch: float = 0.001
    fall_height: float = 0.1
    fall_tilt: float = 0.5
    limit_tolerance: float = 0.01

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise InvalidInputError(f"threshold {name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True)
class Stance:
    """A run of physics steps during which a foot touched the ground.

    Attributes:
        start: when it began [s], on the trajectory's clock (before the first stamp: in the hold).
        duration: how long it lasted [s].
        slip: the foot's horizontal displacement under its contact centroid, summed over the steps [m].
        first_frame, last_frame: the trajectory frames played (the hold counts as frame 0).
        planned_slip: the same sum along the planned foot motion, at the same points of the foot [m]: what
            the plan itself slides (a foot turned about the vertical in stance, say); NaN: not known.
    """

    start: float
    duration: float
    slip: float
    first_frame: int
    last_frame: int
    planned_slip: float = math.nan


@dataclass(frozen=True, eq=False)
class FootReport:
    """One foot's ground contact during an execution.

    Attributes:
        side: the leg's side (or the key given in ``feet``).
        link: the foot link (checked against the ground with the links welded below it).
        penetration: per trajectory frame, the deepest penetration into the ground ``(T,)`` [m] (0: none).
        stances: the stances, in time order.
        max_penetration: the deepest penetration [m]; ``max_slip``: the largest slip of a stance [m].
    """

    side: str
    link: str
    penetration: np.ndarray
    stances: tuple[Stance, ...]
    max_penetration: float
    max_slip: float


@dataclass(frozen=True, eq=False)
class WholeBodyExecution:
    """What the simulated body did with a whole-body trajectory (see the module docstring).

    Attributes:
        robot: the robot's name.
        base_mode: ``"kinematic"`` or ``"free"``.
        realised: the realised joints at the trajectory's stamps, and the base (the plan's when kinematic).
        feet: per foot, its :class:`FootReport`.
        joint_rms, joint_max: per joint of ``realised.joint_names``, RMS and largest tracking error [rad].
        base_drift: the largest distance of the base origin from the planned one [m] (0 for a kinematic base).
        fall: a free base's fall (against the planned pose), or None.
        contacts: self-collision episodes (none when self-collision is not simulated).
        limit_violations: joint-limit violation episodes.
        ground_links: links other than the feet that went into the ground: their deepest penetration [m].
        thresholds: the verdict's thresholds.
        settings: the simulation, control and ground parameters used, and the simulation's ``notes``.
        wall_time: wall-clock time of the physics loop [s]; ``simulated_time``: simulated time [s].
        joint_max_frame: per joint of ``realised.joint_names``, the frame of its largest error (empty: unknown).
    """

    robot: str
    base_mode: BaseMode
    realised: JointTrajectory
    feet: dict[str, FootReport]
    joint_rms: np.ndarray
    joint_max: np.ndarray
    base_drift: float
    fall: Fall | None
    contacts: tuple[Contact, ...]
    limit_violations: tuple[LimitViolation, ...]
    ground_links: dict[str, float]
    thresholds: WholeBodyThresholds
    settings: dict[str, Any] = field(default_factory=dict)
    wall_time: float = 0.0
    simulated_time: float = 0.0
    joint_max_frame: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))

    @property
    def max_penetration(self) -> float:
        """The deepest foot penetration [m]."""
        return max((f.max_penetration for f in self.feet.values()), default=0.0)

    @property
    def max_slip(self) -> float:
        """The largest slip of a stance of any foot [m]."""
        return max((f.max_slip for f in self.feet.values()), default=0.0)

    @property
    def max_joint_error(self) -> float:
        """The largest joint tracking error [rad]."""
        return float(self.joint_max.max(initial=0.0))

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second of the physics loop."""
        return self.simulated_time / self.wall_time if self.wall_time > 0.0 else math.inf

    def failures(self) -> tuple[str, ...]:
        """What makes the motion infeasible, a line each (none: feasible)."""
        th, out = self.thresholds, []
        for name, value, limit, unit, scale, where in (
            ("foot penetration", self.max_penetration, th.penetration, "mm", 1000.0, ""),
            ("foot slip", self.max_slip, th.slip, "mm", 1000.0, self._worst_slip()),
            ("joint error", self.max_joint_error, th.joint_error, "rad", 1.0, self._worst_joint()),
            ("base drift", self.base_drift, th.base_drift, "mm", 1000.0, ""),
        ):
            if value > limit:
                out.append(f"{name} {scale * value:.4g} {unit} > {scale * limit:.4g} {unit}{where}")
        out += [f"{len(self.contacts)} self-contact episodes"] if self.contacts else []
        out += [f"{len(self.limit_violations)} joint-limit violations"] if self.limit_violations else []
        out += [f"links in the ground: {', '.join(sorted(self.ground_links))}"] if self.ground_links else []
        out += [self.fall.culprit().description] if self.fall is not None else []
        return tuple(out)

    def _worst_slip(self) -> str:
        """Where the largest slip was, what the plan slid there, how many stances slipped beyond the threshold."""
        stances = [(foot.side, s) for foot in self.feet.values() for s in foot.stances]
        if not stances:
            return ""
        side, worst = max(stances, key=lambda item: item[1].slip)
        over = sum(s.slip > self.thresholds.slip for _, s in stances)
        planned = "" if math.isnan(worst.planned_slip) else f", planned {1000 * worst.planned_slip:.4g} mm"
        return f" ({side} foot, {_frames(worst)}{planned}; {over} of {len(stances)} stances over)"

    def _worst_joint(self) -> str:
        """The joint of the largest tracking error, and its frame when known."""
        names = self.realised.joint_names
        if not names:
            return ""
        j = int(np.argmax(self.joint_max))
        return f" ({names[j]}, frame {self.joint_max_frame[j]})" if len(self.joint_max_frame) == len(names) else ""

    @property
    def feasible(self) -> bool:
        """Within every threshold, no self-contact, no limit violation, no other link in the ground, no fall."""
        return not self.failures()

    def summary(self) -> str:
        """A few lines for a person: the verdict, each foot (penetration and slip in mm), joints, events, base."""
        names, control = self.realised.joint_names, self.settings.get("control", {})
        lines = [
            f"whole-body execution on {self.robot!r}, {self.base_mode} base: "
            f"{'feasible' if self.feasible else 'NOT feasible'} ({self.realised.n_frames} frames, "
            f"{self.simulated_time:.2f} s simulated, {self.real_time_factor:.1f}x real time; "
            f"{control.get('mode', '?')} control)"
        ]
        lines += [f"  {foot.side} foot ({foot.link}): {_foot_text(foot)}" for foot in self.feet.values()]
        if names:
            lines.append(
                f"  joints: RMS error median {np.median(self.joint_rms):.4f} rad, largest RMS "
                f"{self.joint_rms.max():.4f} rad; max error {self.max_joint_error:.4f} rad{self._worst_joint()}"
            )
        events: tuple[Contact | LimitViolation, ...]
        for title, events in (("self-collision contacts", self.contacts), ("limit violations", self.limit_violations)):
            lines.append(f"  {title}: {len(events)}")
            lines += [f"    {e.culprit().description}" for e in events[:5]]
            lines += [f"    ... and {len(events) - 5} more"] if len(events) > 5 else []
        if self.ground_links:
            deepest = sorted(self.ground_links.items(), key=lambda item: -item[1])
            lines.append("  other links in the ground: " + ", ".join(f"{n} {1000 * d:.1f} mm" for n, d in deepest))
        if self.base_mode == "free":
            lines.append(f"  base drift from the plan: {1000 * self.base_drift:.1f} mm")
            lines.append(f"  FELL: {self.fall.culprit().description}" if self.fall is not None else "  did not fall")
        if not self.feasible:
            lines.append("  not feasible: " + "; ".join(self.failures()))
        return "\n".join(lines)


def _frames(stance: Stance) -> str:
    """The frames a stance played, as text."""
    a, b = stance.first_frame, stance.last_frame
    return f"frame {a}" if a == b else f"frames {a}-{b}"


def _foot_text(foot: FootReport) -> str:
    """One foot's line of :meth:`WholeBodyExecution.summary`: penetration, stances, the worst slip [mm]."""
    text = f"deepest penetration {1000 * foot.max_penetration:.1f} mm, {len(foot.stances)} stances"
    if foot.stances:
        worst = max(foot.stances, key=lambda s: s.slip)
        planned = "" if math.isnan(worst.planned_slip) else f", planned {1000 * worst.planned_slip:.1f} mm"
        text += (
            f", largest slip {1000 * worst.slip:.1f} mm (t = {worst.start:.2f} s for {worst.duration:.2f} s, "
            f"{_frames(worst)}{planned}); median slip {1000 * float(np.median([s.slip for s in foot.stances])):.1f} mm"
        )
    return text
