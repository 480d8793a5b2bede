"""The synthetic aerobic-style sequences of 000 §4.2-4.3, as joint poses of a robot.

An aerobic sequence is a list of key poses of both arms (sideways stretch, vertically up, ...); each
movement from one key pose to the next takes about half a second (000 §4.2) along a minimum-jerk profile
and is followed by a short hold. A pose is given as the arm's shoulder joints directly (pitch, roll
outward, upper-arm roll [deg], mirrored for the right arm), clipped to the robot's position limits, with
the elbow straight; the other joints stay at the robot's neutral values. A *performance* adds zero-mean
Gaussian noise to the participating joints (the shoulders, 000 §4.3) at every frame, clipped again.

On ``hoap`` (arm down at zero, shoulder pitch -90 deg forward, roll +90 deg sideways for the left arm)
"up" asks for -180 deg of pitch and gets the limit, -162 deg.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.checks import positive
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.sequences.primitives import SHOULDER_JOINTS, frame_joints, frame_limits, neutral_frame
from kinretarget.trajectory import JointTrajectory

if TYPE_CHECKING:
    from kinretarget.robots import Robot

__all__ = [
    "AEROBIC_POSES",
    "AEROBIC_SEQUENCES",
    "AerobicSequence",
    "AerobicTiming",
    "key_frames",
    "perform",
    "performance_trajectory",
]

#: Key poses of one arm: (shoulder pitch, shoulder roll outward, upper-arm roll) [deg].
AEROBIC_POSES: Mapping[str, tuple[float, float, float]] = {
    "down": (0.0, 0.0, 0.0),
    "side": (0.0, 90.0, 0.0),  # the sideways stretch
    "front": (-90.0, 0.0, 0.0),
    "up": (-180.0, 0.0, 0.0),  # vertically up (clipped to the limits)
    "high": (0.0, 135.0, 0.0),  # sideways, halfway up
}


@dataclass(frozen=True)
class AerobicSequence:
    """A sequence of key poses of both arms.

    Attributes:
        name: the sequence's name.
        poses: ``(left, right)`` key pose names (:data:`AEROBIC_POSES`), the first one the start.
    """

    name: str
    poses: tuple[tuple[str, str], ...]

    def __post_init__(self) -> None:
        if len(self.poses) < 2:
            raise InvalidInputError(
                f"aerobic sequence {self.name!r} needs two key poses or more, got {len(self.poses)}"
            )
        for pair in self.poses:
            for pose in pair:
                if pose not in AEROBIC_POSES:
                    raise UnknownNameError("aerobic pose", pose, AEROBIC_POSES, hint=f"sequence {self.name!r}")

    @property
    def n_movements(self) -> int:
        """Movements between consecutive key poses."""
        return len(self.poses) - 1


def _both(*poses: str) -> tuple[tuple[str, str], ...]:
    return tuple((p, p) for p in poses)


#: The 8 sequences of the experiment (000 §4.3), both arms, 3 or 4 movements each.
AEROBIC_SEQUENCES: tuple[AerobicSequence, ...] = (
    AerobicSequence("jumping-jack", _both("down", "side", "up", "side", "down")),
    AerobicSequence("front-raise", _both("down", "front", "up", "front", "down")),
    AerobicSequence(
        "left-stretch", (("down", "down"), ("side", "down"), ("up", "down"), ("side", "down"), ("down", "down"))
    ),
    AerobicSequence(
        "right-reach", (("down", "down"), ("down", "front"), ("down", "up"), ("down", "front"), ("down", "down"))
    ),
    AerobicSequence(
        "alternate", (("down", "down"), ("side", "down"), ("side", "side"), ("down", "side"), ("down", "down"))
    ),
    AerobicSequence("cross", (("down", "down"), ("front", "side"), ("side", "front"), ("down", "down"))),
    AerobicSequence("side-front", _both("down", "side", "front", "down")),
    AerobicSequence("high-v", _both("down", "high", "down", "high", "down")),
)


@dataclass(frozen=True)
class AerobicTiming:
    """How long the parts of a performance take.

    Attributes:
        movement: one movement between key poses [s] (000 §4.2: about half a second).
        hold: the pause at each key pose after a movement [s].
        rest: the stillness before the first and after the last movement [s].
    """

    movement: float = 0.5
    hold: float = 0.1
    rest: float = 0.2

    def __post_init__(self) -> None:
        positive("AerobicTiming.movement", self.movement, "s")
        for name in ("hold", "rest"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value < 1e3:
                raise InvalidInputError(f"AerobicTiming.{name} must be a duration in [0, 1000) s, got {value!r}")


def _arm_columns(robot: Robot, side: str, frame: tuple[str, ...]) -> list[int]:
    return [frame.index(j) for j in robot.arm(side).joint_names]


def key_frames(robot: Robot, sequence: AerobicSequence) -> np.ndarray:
    """``(K, n)`` the sequence's key poses as frames of ``robot`` [rad], clipped to its limits."""
    frame = frame_joints(robot)
    out = np.tile(neutral_frame(robot), (len(sequence.poses), 1))
    for side, mirror in (("left", 1.0), ("right", -1.0)):
        cols = _arm_columns(robot, side, frame)
        for r, pair in enumerate(sequence.poses):
            pitch, roll, twist = AEROBIC_POSES[pair[0] if side == "left" else pair[1]]
            out[r, cols[:SHOULDER_JOINTS]] = np.radians([pitch, mirror * roll, mirror * twist])
            out[r, cols[SHOULDER_JOINTS:]] = 0.0  # the elbow straight
    clipped: np.ndarray = np.clip(out, *frame_limits(robot))
    return clipped


def perform(
    robot: Robot,
    sequence: AerobicSequence,
    *,
    rate: float = 100.0,
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
    timing: AerobicTiming | None = None,
) -> np.ndarray:
    """One performance of ``sequence`` on ``robot``: frames ``(T, n)`` [rad] at ``rate`` [Hz].

    Args:
        robot: the robot (arms ``left`` and ``right``).
        sequence: the key poses.
        rate: frames per second [Hz].
        noise: the standard deviation [rad] of the Gaussian noise on the shoulder joints, every frame.
        rng: draws the noise (needed when ``noise > 0``).
        timing: the durations (default :class:`AerobicTiming`).

    Raises:
        InvalidInputError: a bad rate or noise, or noise without a generator.
    """
    rate = positive("rate", rate, "Hz")
    if isinstance(noise, bool) or not isinstance(noise, (int, float)) or not 0.0 <= noise < 1.0:
        raise InvalidInputError(f"noise must be a standard deviation in [0, 1) rad, got {noise!r}")
    if noise > 0 and not isinstance(rng, np.random.Generator):
        raise InvalidInputError("noisy performances need rng, a numpy.random.Generator (np.random.default_rng(seed))")
    timing = timing if timing is not None else AerobicTiming()
    keys = key_frames(robot, sequence)
    n_move = max(2, round(timing.movement * rate))
    u = np.arange(1, n_move + 1) / n_move
    profile = (10.0 - 15.0 * u + 6.0 * u * u) * u * u * u  # minimum jerk
    still = round(timing.rest * rate)
    parts = [np.tile(keys[0], (still + 1, 1))]
    for a, b in itertools.pairwise(keys):
        parts.append(a + (b - a) * profile[:, None])
        parts.append(np.tile(b, (round(timing.hold * rate), 1)))
    parts.append(np.tile(keys[-1], (still, 1)))
    X = np.concatenate(parts)
    if noise > 0 and rng is not None:
        frame = frame_joints(robot)
        cols = [c for side in ("left", "right") for c in _arm_columns(robot, side, frame)[:SHOULDER_JOINTS]]
        X[:, cols] += rng.normal(0.0, noise, size=(X.shape[0], len(cols)))
        X = np.clip(X, *frame_limits(robot))
    return X


def performance_trajectory(robot: Robot, frames: np.ndarray, rate: float = 100.0) -> JointTrajectory:
    """Frames ``(T, n)`` [rad] of ``robot`` at ``rate`` [Hz] as a joint trajectory."""
    time = np.arange(frames.shape[0]) / positive("rate", rate, "Hz")
    return JointTrajectory(time, frame_joints(robot), frames, robot.name)
