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
        planned: of those, the ones whose straight move collided and that follow a collision-free path.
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
) -> tuple[JointTrajectory, JumpBridges]:
    """``trajectory`` with each jump that no plan avoided (a frame flagged ``JUMPED``) made a smooth move.

    The move from the frame before follows the straight line in joint space, or, where that collides, a
    collision-free path (:func:`kinretarget.transitions.free_path`), timed by a minimum-jerk profile whose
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

    Raises:
        InvalidInputError: a trajectory of another robot; a bad ``fraction``.
    """
    from kinretarget.collision import SelfCollision
    from kinretarget.timing import min_jerk
    from kinretarget.transitions import free_path

    trajectory.check_robot(robot)
    if not (isinstance(fraction, int | float) and 0.0 < fraction <= 1.0):
        raise InvalidInputError(f"fraction must be in (0, 1], got {fraction!r}")
    frames = np.flatnonzero((trajectory.status & _JUMPED).any(axis=1))
    frames = frames[frames > 0]
    if frames.size == 0:
        return trajectory, JumpBridges((), (), (), 0, 0.0)
    checker = SelfCollision.build(robot) if checker is None else checker
    Q = trajectory.configurations(robot)
    v = np.full(Q.shape[1], np.inf)
    one = [(name, i) for name, i, n in robot_joints(robot) if n == 1]
    v[[i for _, i in one]] = robot.velocity_limits([name for name, _ in one])
    dt = float(np.median(np.diff(trajectory.time)))
    time, status = trajectory.time, trajectory.status
    blocks_q, blocks_t, blocks_s = [], [], []
    bridged, planned, failed = [], [], []
    last, shift = 0, 0.0
    for f in frames:
        a, b = Q[f - 1], Q[f]
        try:
            path = free_path(checker, a, b, step=step, seed=seed + int(f))
        except InvalidInputError:  # an end frame in collision (not a selector's frame): leave it
            path = None
        if path is None:
            failed.append(int(f))
            continue
        seg = np.abs(np.diff(path, axis=0)) / v  # [s] per segment and coordinate at the limits
        lengths = seg.max(axis=1)
        duration = 1.875 * float(lengths.sum()) / fraction  # min-jerk: peak speed 1.875 x the mean
        interval = float(time[f] - time[f - 1])
        if duration <= interval:
            continue
        bridged.append(int(f))
        if path.shape[0] > 2:
            planned.append(int(f))
        n = max(math.ceil(duration / dt), 2)
        s = min_jerk(np.arange(1, n) / n)[0] * lengths.sum()  # arc length of the inner samples [s]
        knots = np.concatenate([[0.0], np.cumsum(lengths)])
        inner = np.stack([np.interp(s, knots, path[:, j]) for j in range(path.shape[1])], axis=1)
        blocks_q += [Q[last:f], inner]
        blocks_t += [time[last:f] + shift, time[f - 1] + shift + duration * np.arange(1, n) / n]
        blocks_s += [status[last:f], np.repeat(status[f : f + 1] | int(PoseStatus.DETOUR), n - 1, axis=0)]
        shift += duration - interval
        last = int(f)
    blocks_q.append(Q[last:])
    blocks_t.append(time[last:] + shift)
    blocks_s.append(status[last:])
    out = JointTrajectory.from_configurations(
        robot, np.concatenate(blocks_t), np.concatenate(blocks_q), np.concatenate(blocks_s), arms=trajectory.arms
    )
    return out, JumpBridges(tuple(bridged), tuple(planned), tuple(failed), out.n_frames - trajectory.n_frames, shift)
