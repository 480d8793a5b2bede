"""The floating base's speeds along a whole-body trajectory, against caps and the joints' velocity limits."""

from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple

import numpy as np

from kinretarget.robots import Robot
from kinretarget.trajectory import JointTrajectory

__all__ = ["Speeds", "base_speeds", "capped", "speeds"]


class Speeds(NamedTuple):
    """A trajectory's steps against the limits."""

    steps_over: int  # joint steps above a velocity limit
    base_steps_over: int  # steps whose base moves or turns faster than a cap
    velocity_ratio: float  # the largest share of a joint's velocity limit
    base_speed: float  # the base's largest linear speed [m/s]
    base_turn: float  # the base's largest angular speed [rad/s]
    duration: float  # [s]


def base_speeds(time: np.ndarray, base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per step ``(T-1,)``: the base's linear speed [m/s] and angular speed [rad/s] (the rotation angle
    between consecutive orientations over the step's duration)."""
    h = np.diff(time)
    linear = np.linalg.norm(np.diff(base[:, :3], axis=0), axis=1) / h
    a, b = base[:-1, 3:], base[1:, 3:]
    b = np.where((np.sum(a * b, axis=1) < 0.0)[:, None], -b, b)
    # 4 atan2(|a - b|, |a + b|) is the angle between unit quaternions, accurate also for small angles
    angle = 4.0 * np.arctan2(np.linalg.norm(a - b, axis=1), np.linalg.norm(a + b, axis=1))
    return linear, angle / h


def capped(trajectory: JointTrajectory, max_speed: float, max_turn: float) -> JointTrajectory:
    """``trajectory`` with each step lengthened until its base moves within ``max_speed`` [m/s] and turns
    within ``max_turn`` [rad/s]; the other steps keep their duration."""
    assert trajectory.base is not None  # checked by the caller
    linear, angular = base_speeds(trajectory.time, trajectory.base)
    h = np.diff(trajectory.time) * np.maximum(1.0, np.maximum(linear / max_speed, angular / max_turn))
    return replace(trajectory, time=trajectory.time[0] + np.concatenate([[0.0], np.cumsum(h)]))


def speeds(trajectory: JointTrajectory, robot: Robot, caps: tuple[float, float]) -> Speeds:
    """The steps of a trajectory (with a base) against the joints' velocity limits and the base's ``caps``."""
    assert trajectory.base is not None  # checked by the caller
    duration = float(trajectory.time[-1] - trajectory.time[0])
    if trajectory.n_frames < 2:
        return Speeds(0, 0, 0.0, 0.0, 0.0, duration)
    ratio = trajectory.steps(robot).ratio
    linear, angular = base_speeds(trajectory.time, trajectory.base)
    over = (linear > caps[0] * (1.0 + 1e-9)) | (angular > caps[1] * (1.0 + 1e-9))
    top, steps = float(ratio.max(initial=0.0)), int((ratio > 1.0 + 1e-9).sum())
    return Speeds(steps, int(over.sum()), top, float(linear.max()), float(angular.max()), duration)
