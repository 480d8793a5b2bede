"""The steps of a joint trajectory between frames, against the joints' velocity limits (:class:`JointSteps`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["JointSteps"]


@dataclass(frozen=True, eq=False)
class JointSteps:
    """The steps of a joint trajectory between consecutive frames, against the joints' velocity limits.

    Step ``k`` goes from frame ``k`` to frame ``k + 1``.

    Attributes:
        time: the trajectory's time stamps ``(T,)`` [s].
        joint_names: its joints.
        limits: their velocity limits ``(n,)`` [rad/s].
        step: per step, the largest joint change ``(T-1,)`` [rad].
        ratio: per step, the largest ratio of a joint's speed to its velocity limit ``(T-1,)`` (> 1: too
            fast for the robot).
        joint: per step, the index of the joint with that ratio ``(T-1,)``.
    """

    time: np.ndarray
    joint_names: tuple[str, ...]
    limits: np.ndarray
    step: np.ndarray
    ratio: np.ndarray
    joint: np.ndarray

    def above(self, fraction: float = 1.0) -> np.ndarray:
        """Indices of the steps faster than ``fraction`` of a joint's limit (small rounding allowed)."""
        out: np.ndarray = np.flatnonzero(self.ratio > fraction * (1.0 + 1e-9))
        return out

    def joints_above(self, fraction: float = 1.0) -> dict[str, int]:
        """Per joint, how many steps it was the fastest joint of and above ``fraction`` of its limit."""
        k = self.above(fraction)
        names, counts = np.unique(self.joint[k], return_counts=True)
        return {self.joint_names[int(j)]: int(c) for j, c in zip(names, counts, strict=True)}

    def summary(self) -> dict[str, Any]:
        """Plain figures: step percentiles [rad], the largest ratio, the steps above the limit and their joints."""
        if self.step.size == 0:
            return {"steps": 0, "frames_above_limit": 0, "max_step_rad": 0.0, "max_ratio": 0.0}
        k = int(np.argmax(self.ratio))
        return {
            "steps": int(self.step.size),
            "median_step_rad": float(np.median(self.step)),
            "p99_step_rad": float(np.percentile(self.step, 99)),
            "max_step_rad": float(self.step.max()),
            "max_ratio": float(self.ratio[k]),
            "max_ratio_step": k,
            "max_ratio_joint": self.joint_names[int(self.joint[k])],
            "frames_above_limit": int(self.above().size),
            "joints_above_limit": self.joints_above(),
        }
