"""The soles and the floor (issue 19 §2): a tilted sole lifted, and the base raised where one stays in it.

:class:`SoleFloor` holds what the whole-body retargeter needs to keep the soles out of the floor:

- :meth:`SoleFloor.lift`: a sole that an ankle limit leaves tilted into the floor has its ankle raised until
  its lowest point is on it (the heel or the toe lifts, as a person's does);
- :meth:`SoleFloor.reach_down`: where a sole is still in the floor (an ankle at its limit in a deep lunge
  whose raised ankle has no valid leg pose, a leg held by its selector), the base goes up by what the
  deepest point needs (:func:`floor_raise`: ramps at most :data:`RAISE_SPEED`), and each leg the raise
  would lift off the floor reaches down by as much, where a valid pose does.

The retargeter ends with :func:`floor_raise` on the final frames: the base alone, the joints unchanged, so
every frame and move stays as valid as it was (self-collision does not depend on the base). The price is a
foot left above the floor where its leg could not reach down (reported as floating stance frames).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from kinretarget.body.ankles import AnkleChain, AnkleGeometry, ankle_geometry, ankles_for, foot_placements
from kinretarget.body.feet import Foot
from kinretarget.body.report import FootPaths
from kinretarget.body.targets import BodyTargets
from kinretarget.collision import SelfCollision
from kinretarget.errors import InvalidInputError
from kinretarget.robots import Robot

__all__ = ["FLOOR_TOLERANCE", "RAISE_SPEED", "SoleFloor", "floor_raise", "raised_further"]

#: How fast the raise may grow or shrink [m/s]: a person's brisk rise from a squat.
RAISE_SPEED = 0.5
#: How deep a foot may go before its ankle is raised, and how far a leg must be lifted off the floor
#: before it reaches down [m].
FLOOR_TOLERANCE = 5e-4
_LIFT_ROUNDS = 6  # three left romeo's stance soles 1-2.5 mm under the floor where the shank turns as it rises


def floor_raise(lowest: Mapping[str, np.ndarray], time: np.ndarray, max_speed: float = RAISE_SPEED) -> np.ndarray:
    """How far to raise the base per frame so that no foot is below the floor.

    The result is the smallest raise that is at least what each frame needs and changes by at most
    ``max_speed`` times each step's duration (the slope-limited upper envelope of the need).

    Args:
        lowest: per foot ``(T,)`` the height of its lowest point [m] (below 0: in the floor).
        time: ``(T,)`` increasing time stamps [s].
        max_speed: the raise's largest rate of change [m/s], positive.

    Returns:
        ``(T,)`` the raise [m], 0 where nothing is needed.

    Raises:
        InvalidInputError: shapes that differ, stamps that do not increase, a speed that is not positive.
    """
    t = np.asarray(time, dtype=float)
    if t.ndim != 1 or not np.isfinite(t).all() or (t.size > 1 and not (np.diff(t) > 0).all()):
        raise InvalidInputError("floor_raise needs increasing finite time stamps (T,) [s]")
    if not (np.isfinite(max_speed) and max_speed > 0):
        raise InvalidInputError(f"max_speed must be a positive speed [m/s], got {max_speed!r}")
    heights = [np.asarray(v, dtype=float) for v in lowest.values()]
    if not heights or any(h.shape != t.shape or not np.isfinite(h).all() for h in heights):
        raise InvalidInputError(f"floor_raise needs, per sole, finite heights of shape {t.shape} like the stamps")
    need = np.maximum(0.0, -np.min(np.stack(heights), axis=0))
    if not need.any():
        return need
    # c(t): the raise's allowance from the start; max_k (need_k - |c_t - c_k|) over k <= t and k >= t
    c = np.concatenate([[0.0], np.cumsum(np.diff(t) * max_speed)])
    before = np.maximum.accumulate(need + c) - c
    after = np.maximum.accumulate((need - c)[::-1])[::-1] + c
    out: np.ndarray = np.maximum(np.maximum(before, after), need)  # exactly the need where it is the peak
    return out


def raised_further(
    targets: BodyTargets, feet: FootPaths, raised: np.ndarray
) -> tuple[BodyTargets, FootPaths, np.ndarray]:
    """The base raised further wherever ``feet`` (the final frames' feet, placed by ``targets``' base, which
    ``raised (T,)`` [m] already lifted) are still in the floor; the joints are not touched, and the whole raise
    stays within :data:`RAISE_SPEED`.

    Returns:
        The targets and the feet with the base raised, and the whole raise ``(T,)`` [m].
    """
    residual = np.maximum(0.0, -np.min(np.stack(list(feet.lowest.values())), axis=0))
    total = floor_raise({"base": -(raised + residual)}, targets.time)
    extra = total - raised
    if not extra.any():
        return targets, feet, total
    up = extra[:, None] * np.array([0.0, 0.0, 1.0])
    moved = FootPaths({s: p + up for s, p in feet.p_world_sole.items()}, {s: z + extra for s, z in feet.lowest.items()})
    return replace(targets, p_world_base=targets.p_world_base + up), moved, total


@dataclass(frozen=True)
class SoleFloor:
    """The legs' soles against the floor, for poses in the base frame (the base upright: its z is the world's).

    Attributes:
        robot: the robot (full configurations).
        legs: the robot seen with its legs as the limbs (:func:`~kinretarget.body.limbs.legs_view`).
        ankles: per leg its ankle chain.
        feet: per leg its sole.
        checker: the legs' checker: a re-solved leg is kept only where it is free.
        data: Pinocchio data of ``robot``, used as scratch.
    """

    robot: Robot
    legs: Robot
    ankles: dict[str, AnkleChain]
    feet: dict[str, Foot]
    checker: SelfCollision
    data: pin.Data

    def lowest(self, side: str, g: AnkleGeometry, q: np.ndarray) -> np.ndarray:
        """Per frame, the height ``(T,)`` [m] of the ``side`` foot's lowest point (base frame;
        :meth:`~kinretarget.body.feet.Foot.lowest`) for the poses of geometry ``g`` at ankle angles ``q (T, 2)``."""
        return self.feet[side].lowest(*foot_placements(g, q))

    def _moved(
        self, side: str, Q: np.ndarray, t: np.ndarray, dz: np.ndarray, normals: np.ndarray
    ) -> tuple[np.ndarray, AnkleGeometry, np.ndarray]:
        """Leg ``side`` of frames ``t`` with its ankle moved up by ``dz (n,)`` [m] (base frame), re-solved with
        its swivel, its ankles set for the sole ``normals (T, 3)``: the configurations ``(n, nq)``, their ankle
        geometry, and the indices (into ``t``) of those that solved exactly and are free."""
        leg, chain = self.legs.arms[side], self.ankles[side]
        q_leg = np.ascontiguousarray(Q[t][:, leg.q_index])
        ankle, _ = leg.forward_fast(q_leg)
        ankle[:, 0] += dz  # chain +x is the world's up
        solution = leg.solve(ankle, previous=q_leg)
        candidate = Q[t]
        candidate[:, leg.q_index] = solution.q
        g_new = ankle_geometry(self.robot, {side: chain}, candidate, self.data)[side]
        candidate[:, chain.q_index] = ankles_for(chain, g_new, normals[t], continuous=False).q
        ok = np.flatnonzero(np.asarray(solution.status) == 0)
        if ok.size:
            ok = ok[~self.checker.in_collision_batch(candidate[ok])]
        return candidate, g_new, ok

    def lift(
        self, side: str, Q: np.ndarray, frames: np.ndarray, base_z: np.ndarray, normals: np.ndarray, g: AnkleGeometry
    ) -> np.ndarray:
        """Frames whose tilted sole goes into the floor: the ankle raised until the lowest point is on it,
        kept if valid; ``Q (T, nq)`` and the geometry ``g`` in place, all frames at once.

        Returns:
            Which of ``frames`` were lifted ``(n,)``.
        """
        chain = self.ankles[side]
        out = np.zeros(frames.size, dtype=bool)
        active = np.arange(frames.size)  # the frames still going down, as indices of ``frames``
        for _ in range(_LIFT_ROUNDS):  # the shank turns a little as the ankle rises: a few rounds settle it
            t = frames[active]
            low = self.lowest(side, g.rows(t), Q[t][:, chain.q_index]) + base_z[t]
            down = low <= -FLOOR_TOLERANCE
            active, t, low = active[down], t[down], low[down]
            if not active.size:
                break
            candidate, g_new, ok = self._moved(side, Q, t, FLOOR_TOLERANCE - low, normals)  # a hair above it
            Q[t[ok]] = candidate[ok]
            g.put(t[ok], g_new.rows(ok))
            out[active[ok]] = True
            active = active[ok]
        return out

    def reach_down(
        self,
        Q: np.ndarray,
        geometry: dict[str, AnkleGeometry],
        base_z: np.ndarray,
        normals: dict[str, np.ndarray],
        time: np.ndarray,
    ) -> np.ndarray:
        """The base's raise ``(T,)`` [m] (:func:`floor_raise`) that takes every sole of the poses ``Q (T, nq)``
        out of the floor; each leg the raise would lift off the floor by more than :data:`FLOOR_TOLERANCE`
        reaches down by as much, kept where valid and its sole not in the floor. ``Q`` and ``geometry`` in
        place; ``normals`` per leg the soles' wanted normals ``(T, 3)`` (base frame)."""
        lowest = {side: self.lowest(side, g, Q[:, self.ankles[side].q_index]) + base_z for side, g in geometry.items()}
        raised = floor_raise(lowest, time)
        frames = np.flatnonzero(raised > FLOOR_TOLERANCE)
        for side, chain in self.ankles.items():
            drop = raised[frames] - np.maximum(0.0, -lowest[side][frames])  # how far the sole would float
            down = drop > FLOOR_TOLERANCE
            t = frames[down]
            if not t.size:
                continue
            candidate, g_new, ok = self._moved(side, Q, t, -drop[down], normals[side])
            if ok.size:
                low = self.lowest(side, g_new.rows(ok), candidate[ok][:, chain.q_index]) + base_z[t[ok]]
                ok = ok[low + raised[t[ok]] > -FLOOR_TOLERANCE]
            Q[t[ok]] = candidate[ok]
            geometry[side].put(t[ok], g_new.rows(ok))
        return raised
