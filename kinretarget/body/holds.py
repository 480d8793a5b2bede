"""What the whole body does where a limb has no valid pose (issue 19 §2).

- :func:`hold_lower_body`: where a leg has no valid pose on its knee circle (the selector holds its last
  valid pose), the legs *and the base* hold the last frame where both legs were valid (at the clip's
  start, the first; a short run of valid frames between holds is held too). Holding the leg's
  joints alone while the base moved on put its foot up to 0.1 m into the floor (talos, romeo: Bandai
  ``guide_happy_001``, ``slash_normal_002``); with the base held both feet stay where they stood.
- :func:`arms_clear`: an arm in collision with a leg is moved clear by the smallest single-joint move.
- :func:`hold_invalid`: a frame still invalid after both takes the previous valid frame's joints.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.status import PoseStatus

if TYPE_CHECKING:
    from kinretarget.body.targets import BodyTargets
    from kinretarget.collision import SelfCollision
    from kinretarget.poses import TrackResult
    from kinretarget.robots import Robot

__all__ = ["CLEAR_STEPS", "MIN_FREE_RUN", "arms_clear", "clearing_moves", "hold_invalid", "hold_lower_body"]


def hold_lower_body(
    targets: BodyTargets, legs: TrackResult, robot: Robot
) -> tuple[BodyTargets, np.ndarray, np.ndarray]:
    """The targets with the base held, and the legs' configurations ``(T, nq)`` with both legs held, where a
    leg is held by its selector (at the last frame where neither was); and those ``(T,)`` frames.

    A run of fewer than :data:`MIN_FREE_RUN` frames where neither leg is held, between held frames (or
    between the clip's start and held frames), is held too: a leg that only just finds a pose is a poor
    frame to hold. A run of held frames at the clip's start takes the first frame after it (the robot waits
    there). A clip held throughout is left as it is.
    """
    T = legs.q.shape[0]
    held = np.zeros(T, dtype=bool)
    for status in legs.status.values():
        held |= np.asarray(status) & int(PoseStatus.HELD) != 0
    Q = np.array(legs.q, dtype=float)
    if not held.any():
        return targets, Q, held
    held = _short_gaps_held(held)
    legs_q = np.concatenate([leg.q_index for leg in robot.legs.values()])
    R, p = targets.R_world_base.copy(), targets.p_world_base.copy()
    free = np.flatnonzero(~held)
    last = int(free[0]) if free.size else -1  # the run at the start holds the first free frame after it
    for t in range(T):
        if not held[t]:
            last = t
        elif last >= 0:
            Q[t, legs_q] = Q[last, legs_q]
            R[t], p[t] = R[last], p[last]
    return replace(targets, R_world_base=R, p_world_base=p), Q, held


#: The fewest frames in a row where neither leg is held for :func:`hold_lower_body` to hold one of them.
MIN_FREE_RUN = 3


def _short_gaps_held(held: np.ndarray) -> np.ndarray:
    """``held (T,)`` with each run of free frames shorter than :data:`MIN_FREE_RUN` that ends in a held frame
    (it starts at the clip's start or after a held frame) counted as held."""
    out = held.copy()
    edges = np.flatnonzero(np.diff(np.r_[1, held.astype(np.int8), 1]))  # where held and free alternate
    for start, stop in zip(edges[0::2], edges[1::2], strict=True):  # free runs [start, stop)
        if stop < held.size and stop - start < MIN_FREE_RUN:
            out[start:stop] = True
    return out


#: [rad] the single-joint moves :func:`arms_clear` tries, smallest first
CLEAR_STEPS = np.arange(1, 17) * 0.05


def arms_clear(checker: SelfCollision | None, q: np.ndarray) -> np.ndarray:
    """``q`` ``(nq,)`` with each arm that collides there (with a leg the first frame put against it: romeo's
    hanging hand in its thigh) moved clear by the smallest single-joint move of :data:`CLEAR_STEPS` that
    is valid, within the joint's limits. The arms start from it: from an arm in collision, and with no valid
    pose for the demonstrator's hand at its thigh, the arm would hold the colliding pose, and every frame
    with it (romeo, Bandai ``bye_old_001``: the whole clip)."""
    if checker is None:
        return q
    out = q.copy()
    for side in checker.robot.arms:
        if checker.arm_in_collision(side, out):
            out = next(clearing_moves(checker, side, out), out)
    return out


def clearing_moves(checker: SelfCollision, side: str, q: np.ndarray) -> Iterator[np.ndarray]:
    """The valid configurations ``q`` with one joint of the ``side`` arm moved by a step of
    :data:`CLEAR_STEPS` (either way, within its limits), smallest step first."""
    model = checker.robot.model
    for step in CLEAR_STEPS:
        for i in checker.robot.arms[side].q_index:
            for sign in (1.0, -1.0):
                candidate = q.copy()
                candidate[i] += sign * step
                inside = model.lowerPositionLimit[i] <= candidate[i] <= model.upperPositionLimit[i]
                if inside and not checker.arm_in_collision(side, candidate):
                    yield candidate


def hold_invalid(Q: np.ndarray, invalid: np.ndarray, q_valid: np.ndarray) -> np.ndarray:
    """Frames of ``Q`` flagged ``invalid`` take the joints of the previous valid frame (``q_valid``
    before the first), in place; the base is kept. Returns the ``(T,)`` frames held."""
    previous = q_valid
    for t in range(Q.shape[0]):
        if invalid[t]:
            Q[t, 7:] = previous[7:]
        else:
            previous = Q[t]
    return invalid.copy()
