"""Moves between frames as the executor plays them: checked, and straightened where they graze the body.

:mod:`kinretarget.transitions` makes every *straight* move between consecutive frames collision-free. The
executor does not play straight moves: it plays the curve of :mod:`kinretarget.interpolation`, each joint
monotone between its two frame values but not in proportion to the others, so the path stays in the box
of the step's two frames and may leave the straight segment enough to graze (iCub's two hands passing
each other in ``bow_happy``: the frames 1.8-10 mm apart, the played curve 1.9 mm inside PyBullet's hulls).

The repair uses a property of the curve's slopes: where three consecutive frames lie on one straight
segment, every joint's two secant slopes there are proportional to its share of the segment, and so is
the curve's velocity at the middle frame (a weighted harmonic mean of the two). Frames inserted at
``FRACTIONS`` of a straight move therefore keep the curve *on* the segment between them, whatever the
time stamps (the retiming may change them afterwards): only the first and the last quarter may leave it,
each inside the box of a quarter of the step. A move whose curve still grazes after the timing is redone
is split again; each round shrinks what may leave the segment four times. It is the last step of both
:func:`kinretarget.executable.make_executable` and the whole body's ``make_whole_body_executable`` (whose
floating base the executor plays apart from the joints: an inserted frame carries it at its share).
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.checks import positive
from kinretarget.errors import InvalidInputError
from kinretarget.interpolation import base_between, play, rates
from kinretarget.status import PoseStatus
from kinretarget.trajectory import JointTrajectory
from kinretarget.transitions import ConfigurationCheck, colliding_segments

if TYPE_CHECKING:
    from kinretarget.robots import Robot

__all__ = ["FRACTIONS", "PlayedMoves", "colliding_played_moves", "free_played_moves", "split_moves"]

#: Where a grazing move is split, as shares of its step (time and straight segment alike).
FRACTIONS = (0.25, 0.75)


def colliding_played_moves(checker: ConfigurationCheck, trajectory: JointTrajectory, step: float = 0.02) -> np.ndarray:
    """``(T - 1,)`` whether the played curve between consecutive frames collides.

    The curve is sampled so that no joint moves by more than ``step`` [rad] between samples (the number of
    samples of a step follows its peak speed); the frames themselves are not checked.

    Raises:
        InvalidInputError: a trajectory of another robot; a bad ``step``.
    """
    step = positive("step", step, "rad")
    trajectory.check_robot(checker.robot)
    T = trajectory.n_frames
    out = np.zeros(max(T - 1, 0), dtype=bool)
    if T < 2:
        return out
    h = np.diff(trajectory.time)
    travel = rates(trajectory.time, trajectory.positions).peak_speed.max(axis=1, initial=0.0) * h
    pieces = np.maximum(np.ceil(travel / step).astype(np.int64), 1)
    move = np.repeat(np.arange(T - 1), pieces - 1)
    if move.size == 0:
        return out
    first = np.repeat(np.cumsum(pieces - 1) - (pieces - 1), pieces - 1)
    share = (np.arange(move.size) - first + 1) / np.repeat(pieces, pieces - 1)
    t = trajectory.time[move] + share * h[move]
    q, _ = play(trajectory.time, trajectory.positions, t)
    samples = JointTrajectory(t, trajectory.joint_names, q, trajectory.robot)
    hit = checker.in_collision_batch(samples.configurations(checker.robot))
    out[np.unique(move[hit])] = True
    return out


def split_moves(trajectory: JointTrajectory, moves: np.ndarray) -> JointTrajectory:
    """``trajectory`` with frames inserted at :data:`FRACTIONS` of each move in ``moves`` (move ``k``: frame
    ``k`` to ``k + 1``), on its straight segment and at the same shares of its time, with the end frame's
    status plus :attr:`~kinretarget.status.PoseStatus.DETOUR`; a floating base at the same shares of its
    own move (:func:`~kinretarget.interpolation.base_between`: where the executor plays it).

    Raises:
        InvalidInputError: a move index outside the trajectory.
    """
    moves = np.unique(np.asarray(moves, dtype=np.int64))
    T = trajectory.n_frames
    if moves.size and (moves[0] < 0 or moves[-1] > T - 2):
        raise InvalidInputError(f"moves must be indices in [0, {T - 2}] (the trajectory has {T} frames)")
    share = np.asarray(FRACTIONS)
    # new frames at position k + share for every split move k: one sort puts them in place
    key = np.concatenate([np.arange(T, dtype=float), (moves[:, None] + share[None, :]).ravel()])
    order = np.argsort(key, kind="stable")
    k, s = np.repeat(moves, share.size), np.tile(share, moves.size)
    P, t = trajectory.positions, trajectory.time
    inserted_P = P[k] + s[:, None] * (P[k + 1] - P[k])
    inserted_t = t[k] + s * (t[k + 1] - t[k])
    status = trajectory.status
    if status.size:
        status = np.concatenate([status, status[k + 1] | int(PoseStatus.DETOUR)])[order]
    base = trajectory.base
    if base is not None:
        base = np.concatenate([base, base_between(base[k], base[k + 1], s)])[order]
    return JointTrajectory(
        np.concatenate([t, inserted_t])[order],
        trajectory.joint_names,
        np.concatenate([P, inserted_P])[order],
        trajectory.robot,
        trajectory.arms,
        status,
        base,
    )


@dataclass(frozen=True)
class PlayedMoves:
    """What :func:`free_played_moves` did.

    Attributes:
        grazing: moves whose played curve collided at the first check (indices into the input).
        rounds: split-and-retime rounds made.
        inserted: frames inserted.
        left: moves of the result whose played curve still collides (indices into the result): their
            straight move collides too, or the rounds ran out.
        seconds: wall time.
    """

    grazing: tuple[int, ...]
    rounds: int
    inserted: int
    left: tuple[int, ...]
    seconds: float

    @property
    def ok(self) -> bool:
        """Whether every played move of the result is free."""
        return not self.left


def free_played_moves(
    trajectory: JointTrajectory,
    robot: Robot,
    checker: ConfigurationCheck | None = None,
    *,
    retimer: Callable[[JointTrajectory], JointTrajectory] | None = None,
    step: float = 0.02,
    rounds: int = 6,
) -> tuple[JointTrajectory, PlayedMoves]:
    """``trajectory`` with every move whose played curve collides split until it does not (module docstring).

    Args:
        trajectory: a trajectory of ``robot`` whose straight moves are free
            (:func:`kinretarget.transitions.repair_transitions`).
        robot: its robot.
        checker: the collision checker (default: ``SelfCollision.build(robot)``, the pose selector's; a whole
            body's: :class:`~kinretarget.body.executable.BodyChecker`).
        retimer: redoes the timing after frames were inserted (e.g. :func:`kinretarget.timing.retime`); None
            keeps the inserted frames at their shares of the step's time.
        step: check resolution [rad].
        rounds: split rounds at most.

    Raises:
        InvalidInputError: a trajectory of another robot; a bad ``step`` or ``rounds``.
    """
    from kinretarget.collision import SelfCollision

    step = positive("step", step, "rad")
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 0:
        raise InvalidInputError(f"rounds must be a non-negative integer, got {rounds!r}")
    trajectory.check_robot(robot)
    t0 = _time.perf_counter()
    checker = SelfCollision.build(robot) if checker is None else checker
    n_before = trajectory.n_frames
    left = np.flatnonzero(colliding_played_moves(checker, trajectory, step))
    grazing = tuple(int(k) for k in left)
    done = 0
    while left.size and done < rounds:
        # a move whose straight segment collides cannot be straightened onto it
        ends = trajectory.configurations(robot)[np.stack([left, left + 1], axis=1).ravel()]
        if trajectory.base is not None:
            ends[:, :7] = robot.q_neutral[:7]  # checked where the played samples are: the base at the origin
        splittable = left[~colliding_segments(checker, ends, step)[0::2]]
        if not splittable.size:
            break
        trajectory = split_moves(trajectory, splittable)
        if retimer is not None:
            trajectory = retimer(trajectory)
        done += 1
        left = np.flatnonzero(colliding_played_moves(checker, trajectory, step))
    seconds = _time.perf_counter() - t0
    return trajectory, PlayedMoves(grazing, done, trajectory.n_frames - n_before, tuple(int(k) for k in left), seconds)
