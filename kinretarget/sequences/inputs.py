"""What a movement-sequence hierarchy accepts: frames ``(n,)`` and performances ``(T, n)`` [rad] at its rate.

A performance is an array of frames in the hierarchy's joint order, or a
:class:`~kinretarget.trajectory.JointTrajectory` of the hierarchy's robot (its joints are matched by
name, its frame rate must be the hierarchy's). Every check raises
:class:`~kinretarget.errors.InvalidInputError` (or :class:`~kinretarget.errors.UnknownNameError`) saying
what was wrong and how to fix it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from kinretarget.checks import as_numbers
from kinretarget.errors import InvalidInputError
from kinretarget.timeseries import first_frames
from kinretarget.trajectory import JointTrajectory

__all__ = ["FrameLayout"]

_RATE_TOLERANCE = 0.01  # a performance's frame steps may differ from the hierarchy's by 1 %


@dataclass(frozen=True)
class FrameLayout:
    """The frames a hierarchy reads: its robot, joint order, rate and the shortest performance.

    Attributes:
        robot: the robot's name.
        joint_names: the joints of a frame, in order.
        rate: frames per second [Hz].
        min_frames: the fewest frames of a whole performance (a primitive's shortest tested segment).
    """

    robot: str
    joint_names: tuple[str, ...]
    rate: float
    min_frames: int

    @property
    def n_joints(self) -> int:
        """``n``, the values of a frame."""
        return len(self.joint_names)

    def frame(self, frame: Any, index: int | None = None) -> np.ndarray:
        """``frame`` as a float array ``(n,)`` [rad].

        Raises:
            InvalidInputError: not numbers, another shape, or NaN / infinite values.
        """
        where = f"frame {index}" if index is not None else "a frame"
        x = as_numbers(where, frame, "rad")
        if x.shape != (self.n_joints,):
            raise InvalidInputError(
                f"{where} must hold the {self.n_joints} joint values ({', '.join(self.joint_names[:4])}, ...) [rad] of "
                f"robot {self.robot!r}, shape ({self.n_joints},); got shape {x.shape}"
            )
        if not np.isfinite(x).all():
            bad = [self.joint_names[c] for c in np.flatnonzero(~np.isfinite(x))]
            raise InvalidInputError(f"{where} has NaN or infinite values for joints {', '.join(bad[:6])}")
        return x

    def _from_trajectory(self, trajectory: JointTrajectory, what: str) -> np.ndarray:
        if trajectory.robot != self.robot:
            raise InvalidInputError(
                f"{what} is a joint trajectory of robot {trajectory.robot!r}; this hierarchy learns robot "
                f"{self.robot!r}: retarget the demonstration to {self.robot!r} first"
            )
        missing = [j for j in self.joint_names if j not in trajectory.joint_names]
        if missing:
            raise InvalidInputError(
                f"{what} has no values for joints {', '.join(missing[:6])} of the hierarchy's frames"
            )
        if trajectory.n_frames >= 2:
            steps = np.diff(trajectory.time)
            dt = 1.0 / self.rate
            if np.abs(steps - dt).max() > _RATE_TOLERANCE * dt:
                raise InvalidInputError(
                    f"{what} has frame steps from {steps.min():.4g} s to {steps.max():.4g} s; this hierarchy reads "
                    f"frames every {dt:.4g} s ({self.rate:g} Hz): resample the trajectory to {self.rate:g} Hz"
                )
        columns = [trajectory.joint_names.index(j) for j in self.joint_names]
        return np.asarray(trajectory.positions[:, columns], dtype=float)

    def performance(self, performance: Any, what: str = "performance") -> np.ndarray:
        """``performance`` as frames ``(T, n)`` [rad], ``T >= min_frames``.

        Raises:
            InvalidInputError: not numbers or another shape, NaN / infinite values, too few frames, or a joint
                trajectory of another robot, without the frames' joints, or at another rate.
        """
        if isinstance(performance, JointTrajectory):
            X = self._from_trajectory(performance, what)
        else:
            X = as_numbers(what, performance, "rad")
            if X.ndim != 2 or X.shape[1] != self.n_joints:
                raise InvalidInputError(
                    f"{what} must be frames of shape (T, {self.n_joints}): the joint values [rad] of robot "
                    f"{self.robot!r} in the order of the hierarchy's joint_names; got shape {X.shape}"
                )
        if X.shape[0] < self.min_frames:
            raise InvalidInputError(
                f"{what} has {X.shape[0]} frame(s): a performance needs at least {self.min_frames} "
                f"({self.min_frames / self.rate:.3g} s at {self.rate:g} Hz) for a primitive to fit a movement; "
                "record a longer one"
            )
        bad = ~np.isfinite(X)
        if bad.any():
            joints = sorted({self.joint_names[c] for c in np.nonzero(bad)[1]})
            raise InvalidInputError(
                f"{what} has NaN or infinite values in frames {first_frames(bad.any(axis=1))} (joints "
                f"{', '.join(joints[:6])}); fill or drop those frames"
            )
        return X
