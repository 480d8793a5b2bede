"""Jumps no plan avoided, made smooth moves: :func:`bridge_jumps` (the frames the lookahead plan of
:mod:`kinretarget.continuity` leaves flagged ``JUMPED``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.status import PoseStatus
from kinretarget.trajectory import JointTrajectory, robot_joints

if TYPE_CHECKING:
    from kinretarget.collision import SelfCollision
    from kinretarget.robots import Robot

_JUMPED = int(PoseStatus.JUMPED)

__all__ = ["JumpBridges", "bridge_jumps"]


@dataclass(frozen=True)
class JumpBridges:
    """What :func:`bridge_jumps` did.

    Attributes:
        bridged: the frames (of the input) whose incoming jump became a smooth move.
        planned: of those, the ones whose straight move collided (or passed poses the arms cannot hold) and
            that follow another path.
        failed: jumps left as they were (no collision-free path found).
        inserted: frames inserted.
        added_time: how much longer the trajectory became [s].
    """

    bridged: tuple[int, ...]
    planned: tuple[int, ...]
    failed: tuple[int, ...]
    inserted: int
    added_time: float


def bridge_jumps(
    trajectory: JointTrajectory,
    robot: Robot,
    checker: SelfCollision | None = None,
    *,
    fraction: float = 0.5,
    step: float = 0.02,
    seed: int = 0,
    hold_fraction: float | None = None,
) -> tuple[JointTrajectory, JumpBridges]:
    """``trajectory`` with each jump that no plan avoided (a frame flagged ``JUMPED``) made a smooth move.

    The move from the frame before follows the straight line in joint space, or, where that collides, a
    collision-free path (:func:`kinretarget.transitions.free_path`); with ``hold_fraction``, where it
    passes poses the arms cannot hold, a path through holdable ones
    (:func:`kinretarget.holding.holdable_path`: talos' arm lifted through the horizontal stalled there,
    1.7 rad below the plan). It is timed by a minimum-jerk profile whose
    peak speed is ``fraction`` of the joints' velocity limits: it starts and ends at rest, so a controller
    can follow it (a jump retimed to a constant speed at the limit makes the arm overshoot). The move's
    frames are inserted, flagged ``DETOUR``; the frames after it are delayed by the time it adds.

    Args:
        trajectory: a trajectory of ``robot`` (e.g. from :meth:`kinretarget.retarget.Retargeter.retarget`).
        robot: its robot.
        checker: the collision checker (default: ``SelfCollision.build(robot)``, the pose selector's).
        fraction: peak speed as a share of the velocity limits, in ``(0, 1]``.
        step: collision check resolution [rad].
        seed: the path planner's seed.
        hold_fraction: the share of the effort limits gravity may take along a move (None: not checked).

    Raises:
        InvalidInputError: a trajectory of another robot; a bad ``fraction`` or ``hold_fraction``.
    """
    from kinretarget.collision import SelfCollision
    from kinretarget.holding import holdable_path
    from kinretarget.transitions import free_path

    trajectory.check_robot(robot)
    for label, value in (("fraction", fraction), ("hold_fraction", 1.0 if hold_fraction is None else hold_fraction)):
        if not (isinstance(value, int | float) and 0.0 < value <= 1.0):
            raise InvalidInputError(f"{label} must be in (0, 1], got {value!r}")
    frames = np.flatnonzero((trajectory.status & _JUMPED).any(axis=1))
    frames = frames[frames > 0]
    if frames.size == 0:
        return trajectory, JumpBridges((), (), (), 0, 0.0)
    checker = SelfCollision.build(robot) if checker is None else checker
    Q = trajectory.configurations(robot)
    v = _speed_limits(robot, Q.shape[1])
    dt = float(np.median(np.diff(trajectory.time)))
    time = trajectory.time
    splice = _Splice(Q, time, trajectory.status)
    bridged, planned, failed = [], [], []
    for f in frames:
        try:
            if hold_fraction is None:
                path = free_path(checker, Q[f - 1], Q[f], step=step, seed=seed + int(f))
            else:
                path = holdable_path(checker, Q[f - 1], Q[f], fraction=hold_fraction, step=step, seed=seed + int(f))
        except InvalidInputError:  # an end frame in collision (not a selector's frame): leave it
            path = None
        if path is None:
            failed.append(int(f))
            continue
        lengths = (np.abs(np.diff(path, axis=0)) / v).max(axis=1)  # [s] per segment at the limits
        duration = 1.875 * float(lengths.sum()) / fraction  # min-jerk: peak speed 1.875 x the mean
        if duration <= float(time[f] - time[f - 1]):
            continue
        bridged.append(int(f))
        if path.shape[0] > 2:
            planned.append(int(f))
        splice.insert(int(f), _min_jerk_frames(path, lengths, duration, dt), duration)
    out = splice.trajectory(robot, trajectory.arms)
    added = out.n_frames - trajectory.n_frames
    return out, JumpBridges(tuple(bridged), tuple(planned), tuple(failed), added, splice.shift)


def _speed_limits(robot: Robot, nq: int) -> np.ndarray:
    """Per configuration coordinate ``(nq,)``, its 1-dof joint's velocity limit [rad/s] (inf for the rest)."""
    v = np.full(nq, np.inf)
    one = [(name, i) for name, i, n in robot_joints(robot) if n == 1]
    v[[i for _, i in one]] = robot.velocity_limits([name for name, _ in one])
    return v


def _min_jerk_frames(path: np.ndarray, lengths: np.ndarray, duration: float, dt: float) -> np.ndarray:
    """The inner frames ``(n - 1, nq)`` of a move along ``path (K, nq)`` whose segments take ``lengths
    (K - 1,)`` [s] at the limits, timed by a minimum-jerk profile over ``duration`` [s] in about ``dt`` [s]
    steps (at least two)."""
    from kinretarget.timing import min_jerk

    n = max(math.ceil(duration / dt), 2)
    s = min_jerk(np.arange(1, n) / n)[0] * lengths.sum()  # arc length of the inner samples [s]
    knots = np.concatenate([[0.0], np.cumsum(lengths)])
    return np.stack([np.interp(s, knots, path[:, j]) for j in range(path.shape[1])], axis=1)


class _Splice:
    """A trajectory's frames with moves inserted before some of them, the frames after each move delayed by
    the time it adds."""

    def __init__(self, Q: np.ndarray, time: np.ndarray, status: np.ndarray) -> None:
        self.Q, self.time, self.status = Q, time, status
        self.blocks_q: list[np.ndarray] = []
        self.blocks_t: list[np.ndarray] = []
        self.blocks_s: list[np.ndarray] = []
        self.last = 0  # the first frame not yet in the blocks
        self.shift = 0.0  # [s] added so far

    def insert(self, f: int, inner: np.ndarray, duration: float) -> None:
        """Replace the step into frame ``f`` by the frames ``inner (n - 1, nq)`` of a move of ``duration``
        [s] from frame ``f - 1``, flagged ``DETOUR``."""
        n = inner.shape[0] + 1
        time, status, shift = self.time, self.status, self.shift
        self.blocks_q += [self.Q[self.last : f], inner]
        self.blocks_t += [time[self.last : f] + shift, time[f - 1] + shift + duration * np.arange(1, n) / n]
        self.blocks_s += [status[self.last : f], np.repeat(status[f : f + 1] | int(PoseStatus.DETOUR), n - 1, axis=0)]
        self.shift += duration - float(time[f] - time[f - 1])
        self.last = f

    def trajectory(self, robot: Robot, arms: tuple[str, ...]) -> JointTrajectory:
        """The frames with the moves, as a trajectory of ``robot``."""
        last = self.last
        return JointTrajectory.from_configurations(
            robot,
            np.concatenate([*self.blocks_t, self.time[last:] + self.shift]),
            np.concatenate([*self.blocks_q, self.Q[last:]]),
            np.concatenate([*self.blocks_s, self.status[last:]]),
            arms=arms,
        )
