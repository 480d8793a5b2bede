"""The events of an execution that make a motion infeasible on the body, and the culprits they name.

A self-collision episode (:class:`Contact`), a joint beyond its limit (:class:`LimitViolation`) and, for a
free base, a fall (:class:`Fall`), each with the execution phase (:data:`Phase`) and the trajectory frames
that were playing (see :mod:`kinretarget.sim.execute` for how steps belong to frames). Each event is also
a :class:`Culprit` (its ``culprit()``), as :meth:`~kinretarget.sim.report.Execution.culprits` lists them
beside the worst tracking errors.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

__all__ = ["PHASES", "Contact", "Culprit", "CulpritKind", "Fall", "LimitViolation", "Phase"]

#: The phases of an execution: the move to the first pose, the hold there, the trajectory, the return.
Phase = Literal["approach", "hold", "trajectory", "return"]
PHASES: tuple[Phase, ...] = get_args(Phase)
#: What a :class:`Culprit` is: a worst tracking error (of a joint, of a hand) or an event.
CulpritKind = Literal["joint_error", "hand_error", "contact", "limit_violation", "fall"]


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

    kind: CulpritKind
    subject: str
    value: float
    time: float
    frame: int | None
    first_frame: int | None
    last_frame: int | None
    phase: Phase
    description: str


def _frames_text(first: int | None, last: int | None, phase: Phase) -> str:
    if first is None or last is None:
        return f"in the {phase} (no trajectory frame)"
    return f"frame {first}" if first == last else f"frames {first}-{last}"


def _at_frame(frame: int | None, phase: Phase) -> str:
    return f"at frame {frame}" if frame is not None else f"in the {phase} (no trajectory frame)"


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
    phase: Phase
    first_frame: int | None = None
    last_frame: int | None = None

    def culprit(self) -> Culprit:
        """This contact as a culprit: the link pair, its deepest penetration, its first frame."""
        pair = f"{self.link_a}/{self.link_b}"
        frames = _frames_text(self.first_frame, self.last_frame, self.phase)
        return Culprit(
            kind="contact",
            subject=pair,
            value=self.penetration,
            time=self.time,
            frame=self.first_frame,
            first_frame=self.first_frame,
            last_frame=self.last_frame,
            phase=self.phase,
            description=f"contact {pair} {frames} (t = {self.time:.3f} s, {self.phase}): for {self.duration:.3f} s, "
            f"up to {1000 * self.penetration:.2f} mm deep",
        )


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
    phase: Phase
    frame: int | None = None
    first_frame: int | None = None
    last_frame: int | None = None

    def culprit(self) -> Culprit:
        """This violation as a culprit: the joint, its worst value and frame, the frames of the episode."""
        episode = (
            f", {_frames_text(self.first_frame, self.last_frame, self.phase)}"
            if self.first_frame is not None and self.first_frame != self.last_frame
            else ""
        )
        return Culprit(
            kind="limit_violation",
            subject=self.joint,
            value=self.value,
            time=self.time,
            frame=self.frame,
            first_frame=self.first_frame,
            last_frame=self.last_frame,
            phase=self.phase,
            description=f"limit {self.joint} = {self.value:.4f} rad beyond {self.limit:.4f} rad "
            f"{_at_frame(self.frame, self.phase)} (t = {self.time:.3f} s, {self.phase}, for {self.duration:.3f} s"
            f"{episode})",
        )


@dataclass(frozen=True)
class Fall:
    """The free base fell: its height dropped or it tilted beyond the thresholds.

    The reference is the base's pose at the start for :func:`~kinretarget.sim.execute.execute` (a base that
    should stay where it stands), its planned pose at that time for
    :func:`~kinretarget.sim.whole_body.execute_whole_body` (a base that moves with the motion).

    Attributes:
        time: the first time a threshold was crossed [s], on the trajectory's clock.
        height_drop: the base's height loss then [m], below the reference's height.
        tilt: the base's tilt then [rad]: the angle from the vertical of the base axis that is vertical in the
            reference orientation.
        phase: the execution phase.
        frame: the trajectory frame playing then (``None``: approach, hold or return).
    """

    time: float
    height_drop: float
    tilt: float
    phase: Phase
    frame: int | None = None

    def culprit(self) -> Culprit:
        """This fall as a culprit: the base, its height drop, the frame it started in."""
        return Culprit(
            kind="fall",
            subject="base",
            value=self.height_drop,
            time=self.time,
            frame=self.frame,
            first_frame=self.frame,
            last_frame=self.frame,
            phase=self.phase,
            description=f"fall {_at_frame(self.frame, self.phase)} (t = {self.time:.3f} s, {self.phase}): "
            f"height drop {self.height_drop:.3f} m, tilt {self.tilt:.3f} rad",
        )
