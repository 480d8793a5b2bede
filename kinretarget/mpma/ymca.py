"""The YMCA demonstration (seed 002 §4, Fig. 2): four letters as arm key poses, joined by minimum-jerk moves.

The paper's motion capture is not available, so the letters are key postures of a human demonstrator's
arms, each arm by two angles (:class:`ArmPose`): the shoulder's elevation in the frontal plane (0: arm
down at the side, π/2: horizontal, π: straight up) and the elbow's flexion (0: straight). A letter's
posture goes onto the robot's four named joints (one shoulder joint and the elbow per arm, as in the
paper) by each joint's range: the direction of motion away from the arm's rest is the side of zero where
the joint's range is larger (hoap's left shoulder roll opens to +2.8 rad, the right one to -2.8, both
elbows bend to -2.0), and every value is kept a margin inside the limits, so each target is a valid pose
of the robot. The postures are given in joint space, not retargeted from marker positions through
:class:`~kinretarget.retarget.Retargeter`: with two angles per arm there is no wrist path to map, and the
correspondence the retargeter solves (extrinsic to intrinsic frames) is the one the paper avoids by
feeding joint angles (§3.2).

Timing is Fig. 2's: the letters start at time steps 0, 48, 60 and 72 and the dance ends at 144; the
context signal is the letter's one-hot vector (1000, 0100, 0010, 0001). Each letter is a minimum-jerk
move from the previous posture (the rest posture before Y) followed by a hold; the A ends with a move back
to rest, so that the dance can be repeated epoch after epoch.

The full arm (``joints="full"``, :func:`arm_joints`): every joint of both arms' chains (hoap, talos: three
shoulder joints and the elbow per arm, eight in all); the letters drive the four joints above and the
others hold their neutral values (the key postures define two angles per arm only; the Bandai gestures,
:mod:`~kinretarget.mpma.bandai`, move every arm joint).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, get_args

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.mpma.plant import JointScale, joint_scale
from kinretarget.options import choice
from kinretarget.timing import min_jerk

if TYPE_CHECKING:
    from kinretarget.robots import Robot

__all__ = [
    "JOINT_CHOICES",
    "LETTERS",
    "REST",
    "SWITCHES",
    "ArmPose",
    "Dance",
    "DancePose",
    "JointChoice",
    "arm_joints",
    "default_joints",
    "make_dance",
    "neutral_angles",
    "ymca",
]

#: ``"four"``: one shoulder joint and the elbow per arm (the paper's); ``"full"``: every joint of both arms.
JointChoice = Literal["four", "full"]
JOINT_CHOICES: tuple[JointChoice, ...] = get_args(JointChoice)


@dataclass(frozen=True)
class ArmPose:
    """One arm of the demonstrator: shoulder elevation in the frontal plane and elbow flexion [rad]."""

    elevation: float
    flexion: float


@dataclass(frozen=True)
class DancePose:
    """Both arms of the demonstrator in one posture."""

    left: ArmPose
    right: ArmPose


#: The rest posture before and after the dance: arms down, elbows a little bent.
REST = DancePose(ArmPose(0.15, 0.3), ArmPose(0.15, 0.3))
#: Y: arms up in a V, straight; M: hands on the head; C: both arms curved to the dancer's left (the only
#: asymmetric letter, 002 §6); A: arms up, hands meeting above the head.
LETTERS: dict[str, DancePose] = {
    "Y": DancePose(ArmPose(2.4, 0.1), ArmPose(2.4, 0.1)),
    "M": DancePose(ArmPose(2.2, 1.9), ArmPose(2.2, 1.9)),
    "C": DancePose(ArmPose(2.7, 0.9), ArmPose(0.9, 1.0)),
    "A": DancePose(ArmPose(2.7, 1.0), ArmPose(2.7, 1.0)),
}
#: Fig. 2: the time steps where the letters start, and the end of the dance.
SWITCHES = (0, 48, 60, 72, 144)


@dataclass(frozen=True)
class Dance:
    """A demonstration for the architecture: target states, the context signal, the letters' spans.

    Attributes:
        states: the demonstrated states ``(T + 1, J)`` scaled to ``[0, 1]``; the target of time step
            ``t`` is ``states[t + 1]``, the plant starts at ``states[0]``.
        context: the context signal ``(T, C)`` of each time step.
        letters: the letters' names, one per context column.
        starts: the time step where each letter starts ``(C,)``.
        scale: the joints and their ranges (joint angles [rad] = ``scale.angles(states)``).
    """

    states: np.ndarray
    context: np.ndarray
    letters: tuple[str, ...]
    starts: tuple[int, ...]
    scale: JointScale

    def __post_init__(self) -> None:
        check_dance(self.states, self.context, len(self.scale.names))

    @property
    def n_steps(self) -> int:
        """``T``: time steps of one epoch."""
        return int(self.context.shape[0])

    def letter_at(self, t: int) -> str:
        """The letter playing at time step ``t``."""
        return self.letters[int(np.argmax(self.context[t]))]


def check_dance(states: np.ndarray, context: np.ndarray, n_joints: int) -> None:
    """Refuse states and context that do not fit each other or the joints.

    Raises:
        InvalidInputError: not finite, states outside ``[0, 1]`` or not ``(T + 1, J)``, or a context
            of another length than the ``T`` time steps.
    """
    if states.ndim != 2 or states.shape[1] != n_joints or states.shape[0] < 2:
        raise InvalidInputError(f"states must be (T + 1, {n_joints}) with T >= 1, got shape {states.shape}")
    if not np.isfinite(states).all() or states.min() < 0.0 or states.max() > 1.0:
        raise InvalidInputError("states must be finite and scaled to [0, 1] (NaN, infinite or out of range found)")
    if context.ndim != 2 or context.shape[0] != states.shape[0] - 1 or context.shape[1] < 1:
        raise InvalidInputError(
            f"the context signal must have one row per time step, ({states.shape[0] - 1}, C); got shape {context.shape}"
        )
    if not np.isfinite(context).all():
        raise InvalidInputError("the context signal must be finite (NaN or infinite found)")


def default_joints(robot: Robot) -> tuple[str, str, str, str]:
    """Left shoulder, left elbow, right shoulder, right elbow: each arm's second and fourth joint (hoap: the
    shoulder roll, which raises the arm sideways, and the elbow; talos: ``arm_*_2_joint``, the same
    sideways raise, and ``arm_*_4_joint``, the elbow)."""
    left, right = robot.arms["left"].joint_names, robot.arms["right"].joint_names
    return (left[1], left[3], right[1], right[3])


def arm_joints(robot: Robot, joints: Sequence[str] | str | None = None) -> tuple[str, ...]:
    """The joints a plant drives: ``None`` or ``"four"``: :func:`default_joints`; ``"full"``: every joint of
    the left arm's chain, then the right's (the shoulder joints and the elbow: the joints the retargeter
    moves; a wrist the robot may have is not in the chain); a sequence: those names as given.

    Raises:
        UnknownNameError: a string that is neither ``"four"`` nor ``"full"`` (a joint list is comma-split by
            the command line, not here).
    """
    if joints is None:
        return default_joints(robot)
    if isinstance(joints, str):
        which = choice("joint choice", joints, JOINT_CHOICES, hint="or give a list of joint names")
        if which == "four":
            return default_joints(robot)
        return tuple(robot.arms["left"].joint_names) + tuple(robot.arms["right"].joint_names)
    return tuple(str(j) for j in joints)


def neutral_angles(robot: Robot, names: Sequence[str]) -> np.ndarray:
    """The robot's neutral values of the 1-dof joints ``names`` ``(J,)`` [rad]."""
    model = robot.model
    return np.array([robot.q_neutral[model.joints[model.getJointId(n)].idx_q] for n in names], dtype=float)


def _to_joints(pose: DancePose, scale: JointScale, margin: float, key: np.ndarray, hold: np.ndarray) -> np.ndarray:
    """The demonstrator's posture as the robot's joint angles ``(J,)`` [rad]: the four ``key`` columns from
    the posture, the others ``hold``; every value ``margin`` of its range inside the limits."""
    human = np.array([pose.left.elevation, pose.left.flexion, pose.right.elevation, pose.right.flexion])
    q = hold.astype(float).copy()
    lower, upper = scale.lower[key], scale.upper[key]
    q[key] = np.where(np.abs(upper) >= np.abs(lower), 1.0, -1.0) * human
    inset = margin * scale.span
    return np.clip(q, scale.lower + inset, scale.upper - inset)


def _key_columns(
    scale: JointScale, key_columns: Sequence[int] | None, hold: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """The posture's four columns and the held values ``(J,)`` [rad] of every column, checked."""
    J = len(scale.names)
    if key_columns is None and J != 4:
        raise InvalidInputError(
            f"a dance posture drives 4 joints (shoulder, elbow per arm); with {J} joints {scale.names} say which "
            "4 columns it drives (key_columns) and what the others hold (hold)"
        )
    key = np.arange(4) if key_columns is None else np.asarray(key_columns, dtype=int)
    if key.shape != (4,) or len(set(key.tolist())) != 4 or key.min() < 0 or key.max() >= J:
        raise InvalidInputError(f"key_columns must be 4 distinct columns in [0, {J}), got {key_columns}")
    held = (scale.lower + scale.upper) / 2.0 if hold is None else np.asarray(hold, dtype=float)
    if held.shape != (J,) or not np.isfinite(held).all():
        raise InvalidInputError(f"hold must be {J} finite joint angles [rad], got shape {held.shape}")
    return key, held


def _move(q: np.ndarray, t: int, n: int, start: np.ndarray, end: np.ndarray) -> None:
    """Rows ``t + 1 .. t + n`` of ``q``: a minimum-jerk move from ``start`` to ``end`` (in place)."""
    s = min_jerk(np.arange(1, n + 1) / n)[0][:, None]
    q[t + 1 : t + n + 1] = start + s * (end - start)


def make_dance(
    scale: JointScale,
    poses: Sequence[DancePose],
    names: Sequence[str],
    starts: Sequence[int],
    *,
    move_steps: int = 8,
    margin: float = 0.03,
    key_columns: Sequence[int] | None = None,
    hold: np.ndarray | None = None,
) -> Dance:
    """A dance of postures ``poses`` (one per letter ``names``) starting at time steps ``starts`` (and one
    more: the end), each reached by a minimum-jerk move of ``move_steps`` from the one before (rest before
    the first), the last one ending with a move back to rest.

    Args:
        key_columns: the columns of the left shoulder, left elbow, right shoulder, right elbow (default
            0-3: four joints only).
        hold: ``(J,)`` [rad] what the other columns hold (default: the middle of their ranges).

    Raises:
        InvalidInputError: more than four joints without ``key_columns``, lists that do not fit, or starts
            that do not increase.
    """
    key_cols, held = _key_columns(scale, key_columns, hold)
    if len(poses) != len(names) or len(starts) != len(names) + 1 or starts[0] != 0:
        raise InvalidInputError("give one pose per letter and the letters' start steps from 0, plus the end")
    spans = np.diff(np.asarray(starts))
    if (spans < 2).any() or move_steps < 1:
        raise InvalidInputError(f"letter starts must increase by 2 or more and move_steps be >= 1: {starts}")
    key = [_to_joints(p, scale, margin, key_cols, held) for p in (REST, *poses, REST)]
    T = int(starts[-1])
    q = np.empty((T + 1, len(scale.names)))
    q[0] = key[0]
    for k, (a, b) in enumerate(itertools.pairwise(starts)):
        _move(q, a, min(move_steps, b - a), key[k], key[k + 1])
        q[a + min(move_steps, b - a) + 1 : b + 1] = key[k + 1]
    back = min(move_steps, int(spans[-1]) // 2)  # the last letter returns to rest in its last steps
    _move(q, T - back, back, key[-2], key[-1])
    context = np.zeros((T, len(names)))
    for k, (a, b) in enumerate(itertools.pairwise(starts)):
        context[a:b, k] = 1.0
    return Dance(np.clip(scale.scaled(q), 0.0, 1.0), context, tuple(names), tuple(int(s) for s in starts[:-1]), scale)


def ymca(robot: Robot, joints: Sequence[str] | str | None = None, *, move_steps: int = 8) -> Dance:
    """The YMCA of Fig. 2 on ``robot``'s ``joints`` (:func:`arm_joints`: default the four of
    :func:`default_joints`; ``"full"``: both whole arms, the joints outside the four at neutral; four other
    names: left shoulder, left elbow, right shoulder, right elbow in that order).

    Raises:
        UnknownNameError: a joint the robot lacks (the message lists the valid ones), or a choice other
            than ``"four"`` / ``"full"``.
        InvalidInputError: more or fewer than four joints that do not include the four of
            :func:`default_joints`.
    """
    names = arm_joints(robot, joints)
    scale = joint_scale(robot, names)
    four = default_joints(robot)
    if all(n in names for n in four):
        key: Sequence[int] | None = [names.index(n) for n in four]
    elif len(names) == 4:
        key = None  # four joints of the caller's: the posture's columns in order
    else:
        raise InvalidInputError(
            f"the YMCA drives one shoulder joint and the elbow per arm: {len(names)} joints {list(names)} must "
            f"include {list(four)} (or be exactly four: left shoulder, left elbow, right shoulder, right elbow)"
        )
    letters = tuple(LETTERS)
    return make_dance(
        scale,
        [LETTERS[n] for n in letters],
        letters,
        SWITCHES,
        move_steps=move_steps,
        key_columns=key,
        hold=neutral_angles(robot, names),
    )
