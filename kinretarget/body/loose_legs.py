"""Which legs standing in a colliding move may still detour, and whether a detour keeps their soles up.

:func:`kinretarget.body.executable.make_whole_body_executable` never moves a leg whose foot stands still
through a move: its foot stays where the frames put it. A leg is *loose* in a move when the frames do not
hold its foot still anyway: it stands at only one end (lifting off or touching down), or its sole's corners
move by more than :data:`FOOT_STILL` between the two frames (an ankle that tilts the sole in stance, a held
leg let go). A loose leg detours only as a last resort, when no detour of the arms and swing legs is found.
Any leg's detour (swing or loose) keeps each point of its foot's collision geometry no lower than the lower
of the two frames' (and than the floor, ``z = 0``), within :data:`BELOW`, along its edges.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping

import numpy as np
import pinocchio as pin

from kinretarget.body.feet import Foot, robot_feet
from kinretarget.interpolation import base_between
from kinretarget.robots import Robot

__all__ = ["BELOW", "DIP_JUMP", "FOOT_STILL", "SoleCheck", "densified", "with_base"]

#: How far a sole's corners may move between two frames for its foot to count as standing still [m].
FOOT_STILL = 0.005
#: How far under its bound a point of a foot may pass on a detour [m]: the reports' threshold of a foot
#: below the floor (docs/whole_body.md counts frames more than 1 mm under it).
BELOW = 1e-3
#: A leg whose joints change by more than this in a move [rad] is sampled along it for a foot in the floor:
#: under it a leg's own motion keeps its foot within ~L θ² / 8 (0.3 mm for a 1 m leg) of its chord.
DIP_JUMP = 0.05


class SoleCheck:
    """The soles' corners in the world at whole-body configurations (the base included) of ``robot``."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.feet: dict[str, Foot] = robot_feet(robot)
        self._data = robot.model.createData()

    def corners(self, q: np.ndarray, side: str) -> np.ndarray:
        """The ``side`` sole's corners ``(k, 3)`` in the world [m] at ``q`` ``(nq,)``."""
        return self.all_corners(q, (side,))[side]

    def all_corners(self, q: np.ndarray, sides: tuple[str, ...]) -> dict[str, np.ndarray]:
        """Per side of ``sides``, its sole's corners ``(k, 3)`` in the world [m] at ``q`` ``(nq,)``: one
        forward-kinematics pass for them all."""
        pin.framesForwardKinematics(self.robot.model, self._data, q)
        return {side: self.feet[side].p_world_sole(self._data.oMf[self.feet[side].frame_id]) for side in sides}

    def states(self, qa: np.ndarray, qb: np.ndarray, stands: Mapping[str, tuple[bool, bool]]) -> dict[str, str]:
        """Per leg, as a checker side (``"left_leg"``), in the move ``qa -> qb``: ``"swing"`` (its foot is
        down at neither end), ``"loose"`` or ``"still"`` (module docstring); ``stands``: per leg (``"left"``),
        whether its foot stands at ``qa`` and at ``qb``."""
        ca, cb = self.all_corners(qa, tuple(stands)), self.all_corners(qb, tuple(stands))
        out = {}
        for side, (a, b) in stands.items():
            moved = a != b or float(np.abs(ca[side] - cb[side]).max()) > FOOT_STILL
            out[f"{side}_leg"] = "swing" if not (a or b) else "loose" if moved else "still"
        return out

    def heights(self, q: np.ndarray, sides: tuple[str, ...]) -> dict[str, np.ndarray]:
        """Per side of ``sides``, the heights ``(m,)`` [m] of its foot's geometry at ``q`` ``(nq,)``
        (:meth:`~kinretarget.body.feet.Foot.heights`)."""
        pin.framesForwardKinematics(self.robot.model, self._data, q)
        return {side: self.feet[side].heights(self._data.oMf[self.feet[side].frame_id]) for side in sides}

    def bounds(self, qa: np.ndarray, qb: np.ndarray, sides: tuple[str, ...]) -> dict[str, np.ndarray]:
        """Per side of ``sides`` (checker sides, ``"left_leg"``), the lowest each point of its foot
        (:meth:`heights`) may go on a detour of the move ``qa -> qb`` [m]: the lower of its two ends' heights
        and the floor's, less :data:`BELOW`."""
        feet = tuple(s.removesuffix("_leg") for s in sides)
        ha, hb = self.heights(qa, feet), self.heights(qb, feet)
        return {side: np.minimum(np.minimum(ha[side], hb[side]), 0.0) - BELOW for side in feet}

    def dipping(self, Q: np.ndarray, base: np.ndarray, step: float) -> dict[int, tuple[str, ...]]:
        """Per move ``k`` (frame ``k`` to ``k + 1``) of ``Q (T, nq)`` (the base at the origin, its poses in
        ``base (T, 7)``), the legs (checker sides, ``"left_leg"``) whose foot goes under its :meth:`bounds` on
        the straight move, sampled at ``step`` [rad]; only the legs whose joints change by more than
        :data:`DIP_JUMP` are sampled (a leg let go after a hold, a jump between branches)."""
        out: dict[int, tuple[str, ...]] = {}
        jumps = {side: np.abs(np.diff(Q[:, leg.q_index], axis=0)).max(axis=1) for side, leg in self.robot.legs.items()}
        for k in np.flatnonzero(np.any(np.stack(list(jumps.values())) > DIP_JUMP, axis=0)).tolist():
            rows = with_base(densified(np.stack([np.r_[0.0, Q[k]], np.r_[1.0, Q[k + 1]]]), step), base[k], base[k + 1])
            bounds = self.bounds(
                rows[0], rows[-1], tuple(f"{s}_leg" for s, jump in jumps.items() if jump[k] > DIP_JUMP)
            )
            low = tuple(f"{side}_leg" for side in bounds if not self.above(rows[1:-1], {side: bounds[side]}))
            if low:
                out[k] = low
        return out

    def above(self, Q: np.ndarray, bounds: Mapping[str, np.ndarray]) -> bool:
        """Whether at every configuration of ``Q (K, nq)`` each point of the feet is at or above its bound."""
        feet = tuple(bounds)
        for q in Q:
            heights = self.heights(q, feet)
            if any(np.any(heights[side] < bounds[side]) for side in feet):
                return False
        return True


def densified(path: np.ndarray, step: float) -> np.ndarray:
    """``[s, q]`` waypoints ``(K, 1 + nq)`` with each straight edge cut into pieces of at most ``step`` [rad]
    in every joint (the ends kept; columns 1-7, the base at the origin, do not move): a sole checked at
    these points is checked along the edges."""
    rows = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(int(np.ceil(float(np.abs(b[8:] - a[8:]).max(initial=0.0)) / step)), 1)
        rows += [a + (np.arange(1, n) / n)[:, None] * (b - a), b[None]]  # b itself: the waypoints kept exactly
    return np.concatenate(rows)


def with_base(path: np.ndarray, base_a: np.ndarray, base_b: np.ndarray) -> np.ndarray:
    """Configurations ``(K, nq)`` of ``[s, q]`` waypoints ``(K, 1 + nq)`` whose base is at the origin, with the
    base put back at each waypoint's share ``s`` of its move from ``base_a`` to ``base_b`` ``(7,)``."""
    out = path[:, 1:].copy()
    out[:, :7] = base_between(base_a, base_b, path[:, 0])
    return out
