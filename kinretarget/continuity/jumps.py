"""What a jump is: :func:`arm_jumps` (a step of an arm too fast and too large for what its hand does)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from kinretarget.arms import Arm

__all__ = ["arm_jumps", "hand_steps", "wrap"]


def arm_jumps(
    arm: Arm,
    limits: np.ndarray,
    q_arm: np.ndarray,
    targets: np.ndarray,
    time: np.ndarray,
    hand_factor: float,
    min_jump: float,
    max_step: float = math.inf,
) -> np.ndarray:
    """Which steps of one arm are jumps (see :mod:`kinretarget.continuity`).

    Args:
        arm: the arm.
        limits: its four joints' velocity limits ``(4,)`` [rad/s].
        q_arm: its joint values ``(T, 4)`` [rad].
        targets: its wrist targets ``(T, 3)`` [m].
        time: time stamps ``(T,)`` [s].
        hand_factor: a step is a jump only if its largest joint change exceeds this many times the hand's
            displacement over the arm's length [rad].
        min_jump: and only if that change exceeds this [rad] (smaller fast steps are a fast gesture's,
            which retiming slows; a flip is a large step within one frame).
        max_step: a step counts as too fast above this too, whatever the velocity limit [rad] (a URDF's
            limit can be far above what a joint should do in one frame: icub's is 100 rad/s).

    Returns:
        ``(T-1,)`` booleans; step ``k`` goes from frame ``k`` to ``k + 1``.
    """
    if q_arm.shape[0] < 2:
        return np.zeros(0, dtype=bool)
    dq = np.abs(np.diff(q_arm, axis=0))
    ratio = (dq / np.minimum(np.diff(time)[:, None] * limits, max_step)).max(axis=1)
    hand = hand_steps(arm, targets)
    largest = dq.max(axis=1)
    out: np.ndarray = (ratio > 1.0 + 1e-9) & (largest > hand_factor * hand) & (largest > min_jump)
    return out


def hand_steps(arm: Arm, targets: np.ndarray) -> np.ndarray:
    """The hand's displacement per step over the arm's length ``(T-1,)`` [rad], from wrist targets
    ``(T, 3)`` [m]: what a step's joints must at least turn to follow the hand."""
    out: np.ndarray = np.linalg.norm(np.diff(targets, axis=0), axis=1) / (arm.upper_arm_length + arm.forearm_length)
    return out


def wrap(a: np.ndarray) -> np.ndarray:
    """Angles ``a`` [rad] wrapped to ``[-pi, pi)``."""
    out: np.ndarray = (a + np.pi) % (2.0 * np.pi) - np.pi
    return out
