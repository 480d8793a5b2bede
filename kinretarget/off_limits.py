"""Arm joints kept off their position limits: :func:`keep_off_limits` (a controller overshoots a plan that
rides a limit)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.trajectory import JointTrajectory, robot_joints

if TYPE_CHECKING:
    from kinretarget.collision import SelfCollision
    from kinretarget.robots import Robot


__all__ = ["OffLimits", "keep_off_limits"]


@dataclass(frozen=True)
class OffLimits:
    """What :func:`keep_off_limits` did.

    Attributes:
        margin: the distance kept from the position limits [rad].
        moved: frames whose arm joints were moved inside the margin.
        kept: frames left as they were because the moved pose collided.
        largest_shift: the largest change of a joint [rad].
    """

    margin: float
    moved: tuple[int, ...]
    kept: tuple[int, ...]
    largest_shift: float


def keep_off_limits(
    trajectory: JointTrajectory,
    robot: Robot,
    checker: SelfCollision | None = None,
    *,
    margin: float = 0.03,
) -> tuple[JointTrajectory, OffLimits]:
    """``trajectory`` with every arm joint kept ``margin`` inside its position limits.

    A motion that runs along a limit arrives there with speed, and a position controller overshoots it by a
    few hundredths of a radian (G1's shoulder pitch in PyBullet: 0.01-0.03 rad). Each arm joint's value is
    clipped to ``[lower + margin, upper - margin]`` (to the middle of a range narrower than ``2 margin``);
    a frame whose clipped pose collides (the selector's checker) keeps its pose. The hand moves by at most
    ``margin`` times the arm's length.

    Args:
        trajectory: a trajectory of ``robot``.
        robot: its robot.
        checker: the collision checker (default: ``SelfCollision.build(robot)``, the pose selector's).
        margin: distance from the limits [rad], >= 0.

    Raises:
        InvalidInputError: a trajectory of another robot; a negative or non-finite ``margin``.
    """
    from kinretarget.collision import SelfCollision

    trajectory.check_robot(robot)
    if not (isinstance(margin, int | float) and math.isfinite(margin) and margin >= 0.0):
        raise InvalidInputError(f"margin must be a finite number >= 0 [rad], got {margin!r}")
    model = robot.model
    names = [n for side in trajectory.arms if side in robot.arms for n in robot.arms[side].joint_names]
    one_dof = {name for name, _, nq in robot_joints(robot) if nq == 1}  # an unbounded joint has no limits
    cols = [trajectory.joint_names.index(n) for n in names if n in trajectory.joint_names and n in one_dof]
    idx = [model.joints[model.getJointId(trajectory.joint_names[c])].idx_q for c in cols]
    lo, hi = model.lowerPositionLimit[idx], model.upperPositionLimit[idx]
    finite = np.isfinite(lo) & np.isfinite(hi)
    mid = 0.5 * (lo + hi)
    low = np.where(finite, np.minimum(lo + margin, mid), -np.inf)
    high = np.where(finite, np.maximum(hi - margin, mid), np.inf)
    P = trajectory.positions.copy()
    P[:, cols] = np.clip(P[:, cols], low, high)
    moved = np.flatnonzero((trajectory.positions != P).any(axis=1))
    if moved.size == 0 or margin == 0.0:
        return trajectory, OffLimits(float(margin), (), (), 0.0)
    checker = SelfCollision.build(robot) if checker is None else checker
    candidate = replace(trajectory, positions=P)
    colliding = checker.in_collision_batch(candidate.configurations(robot)[moved])
    kept = moved[colliding]
    P[kept] = trajectory.positions[kept]
    out = replace(trajectory, positions=P)
    done = moved[~colliding]
    shift = float(np.abs(P - trajectory.positions).max()) if done.size else 0.0
    return out, OffLimits(float(margin), tuple(int(k) for k in done), tuple(int(k) for k in kept), shift)
