"""Valid arm poses: alternative swivel angles on the elbow circle when a pose breaks a limit or collides.

Seed 003, Appendix B ("Joint limits detection", "Collision detection", eq. 9, Fig. 10): the hand must be
where the target says, but the elbow is free on its circle. When the IK pose of an arm breaks a joint
limit or collides, ``N`` alternative swivels are tested in symmetric pairs around the current elbow,
dense near it and exponentially sparser away from it (eq. 9):

    offset_i = +-pi / 100^((n - i) / n),  i = 1..n,  n = N / 2

and the nearest valid one is taken; if none is valid the arm holds its last valid pose. When the pose is
valid, the two nearest alternatives are tested too and the elbow moves to the lower one if that one is
valid ("more natural poses").

Joint limits come out of the closed form for every candidate at once (one batched solve of all ``N + 1``
swivels); collisions are checked only for candidates inside the limits, nearest first (by swivel offset
plus joint-space distance from the previous pose), until one is
free. Both arms are handled in each frame; each is checked against the other arm's current pose.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from kinretarget.checks import as_numbers, check_plausible
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.ik.fast import (
    MAX_ARCS,
    Candidates,
    OnePose,
    intervals_one,
    nearest_inside,
    refine_candidates,
    solve_batch,
    solve_single,
)
from kinretarget.status import PoseStatus, Status

if TYPE_CHECKING:
    from kinretarget.arms import Arm
    from kinretarget.collision import SelfCollision
    from kinretarget.options import Side
    from kinretarget.robots import Robot

_UNUSABLE = int(Status.OUTSIDE_LIMITS | Status.NOT_CONVERGED)  # outside the limits, or refinement failed
_MOVED, _CLAMPED = int(Status.SWIVEL_MOVED), int(Status.CLAMPED)
_NEAR_ONE_BY_ONE = 4  # offset arms: alternatives solved one at a time before the rest are batched


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


__all__ = ["ArmPose", "PoseResult", "PoseSelector", "PoseStatus", "TrackResult", "alternative_offsets"]


_F_ALTERNATIVE, _F_HELD, _F_CLAMPED = int(PoseStatus.ALTERNATIVE), int(PoseStatus.HELD), int(PoseStatus.CLAMPED)
_F_LOWERED, _F_JUMPED = int(PoseStatus.LOWERED), int(PoseStatus.JUMPED)


def alternative_offsets(n_alternatives: int) -> np.ndarray:
    """Swivel offsets [rad] of 003 eq. 9, nearest first, in symmetric pairs ``(+o, -o)``.

    Args:
        n_alternatives: ``N``, an even number >= 2.
    """
    if n_alternatives < 2 or n_alternatives % 2:
        raise InvalidInputError(f"alternatives must be an even number >= 2 (symmetric pairs), got {n_alternatives}")
    n = n_alternatives // 2
    i = np.arange(1, n + 1)
    magnitudes = np.pi / 100.0 ** ((n - i) / n)  # i = 1: pi / 100^((n-1)/n), the nearest; i = n: pi
    out: np.ndarray = np.stack([magnitudes, -magnitudes], axis=1).reshape(-1)
    return out


class ArmPose(NamedTuple):
    """One arm's selection in one frame: its :class:`PoseStatus` flags, the swivel [rad] (NaN: held with no
    swivel before) and the offset from the IK's swivel [rad]."""

    status: int
    swivel: float
    offset: float


@dataclass(frozen=True)
class PoseResult:
    """One frame: the full configuration and, per arm, status flags, swivel [rad] and offset used [rad]."""

    q: np.ndarray
    status: dict[str, int]
    swivel: dict[str, float]
    offset: dict[str, float]

    def names(self, side: Side) -> list[str]:
        """Readable status flags of one arm."""
        s = self.status[side]
        return [f.name for f in PoseStatus if f and s & f and f.name] or ["OK"]


@dataclass(frozen=True)
class TrackResult:
    """A whole path: configurations ``q (T, nq)``, and per arm ``(T,)`` status, swivel and offset [rad]."""

    q: np.ndarray
    status: dict[str, np.ndarray]
    swivel: dict[str, np.ndarray]
    offset: dict[str, np.ndarray]

    def count(self, side: Side, flag: PoseStatus) -> int:
        """Frames of one arm with ``flag`` set (``OK``: frames with no flag)."""
        s = self.status[side]
        return int(np.count_nonzero(s == 0 if flag == PoseStatus.OK else s & int(flag)))


@dataclass
class PoseSelector:
    """Pose selection with alternatives on the elbow circle (003 eq. 9).

    Attributes:
        robot: the robot.
        checker: self-collision checker (default: convex hulls with the spec's margin).
        alternatives: ``N``, swivels tested when a pose is invalid (even).
        lower_elbow: try the two nearest alternatives of a valid pose and take the lower one if valid.
        max_swivel_step: largest swivel change per frame [rad] when tracking: a larger change of the IK's
            swivel is capped to it if the capped pose is valid; a frame that must change more (beyond the
            lower-elbow nudge of one smallest offset) is flagged
            ``JUMPED``.
    """

    robot: Robot
    checker: SelfCollision | None = None
    alternatives: int = 20
    lower_elbow: bool = True
    max_swivel_step: float = 0.2
    _offsets: np.ndarray = field(init=False, repr=False)
    _query: dict[str, Callable[[np.ndarray], bool]] = field(init=False, repr=False)
    _scratch: np.ndarray = field(init=False, repr=False)
    _arcs: np.ndarray = field(init=False, repr=False)
    _nearest: float = field(init=False, repr=False)
    _jump: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.checker is None:
            from kinretarget.collision import SelfCollision

            self.checker = SelfCollision.build(self.robot)
        if not (math.isfinite(self.max_swivel_step) and self.max_swivel_step > 0.0):
            raise InvalidInputError(f"max_swivel_step must be a positive angle [rad], got {self.max_swivel_step}")
        self._offsets = alternative_offsets(self.alternatives)
        # resolved once: the per-arm checks without input checks (the selector checks its inputs itself)
        self._query = {side: self.checker.arm_query(side) for side in self.robot.arms}
        self._scratch = np.empty(self.robot.model.nq)
        self._arcs = np.empty((MAX_ARCS, 2))
        self._nearest = float(self._offsets[0])
        self._jump = self.max_swivel_step + self._nearest

    def check_targets(self, targets: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Wrist targets ``(..., 3)`` [m] per arm as float arrays.

        Raises:
            UnknownNameError: an arm the robot does not have.
            InvalidInputError: not numbers, a wrong shape, NaN or infinite values, or a coordinate beyond
                :data:`~kinretarget.checks.MAX_COORDINATE` (1 km: a unit mistake).
        """
        out = {}
        for side, target in targets.items():
            if side not in self.robot.arms:
                raise UnknownNameError("arm", side, self.robot.arms, hint=f"robot {self.robot.name!r}")
            p = np.array(as_numbers(f"the {side} target", target, "m"))  # a copy
            if p.ndim == 0 or p.shape[-1] != 3:
                raise InvalidInputError(f"the {side} target must have shape (..., 3) [m], got {p.shape}")
            if not np.isfinite(p).all():
                raise InvalidInputError(f"the {side} target contains NaN or infinite values")
            check_plausible(p, f"the {side} target")
            out[side] = p
        return out

    def check_q(self, q: np.ndarray, name: str) -> np.ndarray:
        """A configuration ``(nq,)`` as a float array (``name`` for the message).

        Raises:
            InvalidInputError: a wrong shape, NaN or infinite values.
        """
        a = np.array(q, dtype=float)
        if a.shape != (self.robot.model.nq,):
            raise InvalidInputError(f"{name} must have shape ({self.robot.model.nq},), got {a.shape}")
        if not np.isfinite(a).all():
            raise InvalidInputError(f"{name} contains NaN or infinite values")
        return a

    def solve(
        self,
        targets: Mapping[str, np.ndarray],
        q_previous: np.ndarray,
        swivel_previous: Mapping[str, float] | None = None,
    ) -> PoseResult:
        """Select a valid pose for one frame.

        Args:
            targets: wrist target ``(3,)`` [m] per arm side (arms not named keep their values from ``q_previous``).
            q_previous: the previous full configuration ``(nq,)`` (the pose held when nothing is valid).
            swivel_previous: previous swivel per arm [rad], to cap the swivel change and flag jumps.

        Returns:
            The frame's configuration and per-arm status.
        """
        P = self.check_targets(targets)
        for side, p in P.items():
            if p.shape != (3,):
                raise InvalidInputError(f"solve takes one target (3,) per arm; the {side} one has shape {p.shape}")
        return self._frame(P, self.check_q(q_previous, "q_previous"), swivel_previous or {})

    def _frame(
        self,
        targets: dict[str, np.ndarray],
        q: np.ndarray,
        swivel_previous: Mapping[str, float],
        swivel_wanted: Mapping[str, float] | None = None,
    ) -> PoseResult:
        """One frame on checked inputs; ``q`` (a copy the caller gives away) becomes the result."""
        status: dict[str, int] = {}
        swivel: dict[str, float] = {}
        offset: dict[str, float] = {}
        for side, target in targets.items():
            psi_prev = swivel_previous.get(side)
            if psi_prev is not None and not math.isfinite(psi_prev):
                psi_prev = None
            wanted = None if swivel_wanted is None else swivel_wanted.get(side)
            if wanted is not None and not math.isfinite(wanted):
                wanted = None
            status[side], swivel[side], offset[side] = self._arm(side, target, q, psi_prev, wanted)
        return PoseResult(q=q, status=status, swivel=swivel, offset=offset)

    def select_arm(
        self, side: Side, target: np.ndarray, q: np.ndarray, swivel_previous: float, swivel_wanted: float
    ) -> ArmPose:
        """One arm's pose for one frame, written into ``q`` in place; inputs are not checked (hot loops).

        Args:
            side: a side of ``robot.arms``.
            target: wrist target ``(3,)`` float64 [m].
            q: the configuration ``(nq,)`` with the arm at its previous pose and the other arm at this
                frame's pose (checked against); the arm's selected pose is written into it.
            swivel_previous: the previous swivel [rad] (NaN: none).
            swivel_wanted: the swivel the pose should have [rad] (NaN: the one nearest the previous pose).

        Returns:
            The :class:`PoseStatus` flags, the swivel [rad] and the offset from the IK's swivel [rad].
        """
        psi_prev = swivel_previous if math.isfinite(swivel_previous) else None
        wanted = swivel_wanted if math.isfinite(swivel_wanted) else None
        return self._arm(side, target, q, psi_prev, wanted)

    def _free(self, side: str, q: np.ndarray, q_arm: np.ndarray) -> bool:
        """Whether ``q`` with arm ``side`` at ``q_arm`` is free of collision for that arm."""
        scratch = self._scratch
        scratch[:] = q
        scratch[self.robot.arms[side].q_index] = q_arm
        return not self._query[side](scratch)

    def _arm(
        self, side: str, target: np.ndarray, q: np.ndarray, psi_prev: float | None, wanted: float | None
    ) -> ArmPose:
        """Select arm ``side``'s pose in ``q`` (in place); return its status flags, swivel and offset [rad].

        ``wanted`` is the swivel the IK pose should have (e.g. the demonstrator's); ``None``: the one
        nearest the previous pose (003 step 3).
        """
        arm = self.robot.arms[side]
        q_prev_arm = q[arm.q_index]  # a copy (fancy indexing)
        first = solve_single(arm, target, wanted, q_prev_arm)
        if first.status & _MOVED:
            first = solve_single(arm, target, None, q_prev_arm)  # the wanted swivel cannot be held there
        flags = _F_CLAMPED if first.status & _CLAMPED else 0  # plain ints: enum arithmetic costs microseconds
        free = False  # first is known to be usable and free
        if psi_prev is not None:
            # continuity: the swivel moves by at most max_swivel_step per frame unless it must
            step = _wrap(first.swivel - psi_prev)
            if abs(step) > self.max_swivel_step:
                capped = psi_prev + math.copysign(self.max_swivel_step, step)
                alt = solve_single(arm, first.wrist, capped, q_prev_arm)
                if alt.status & (_UNUSABLE | _MOVED) == 0 and self._free(side, q, alt.q):
                    first, free = alt, True  # not checked again below (~40 % of a resumed plan's checks)
        psi0 = first.swivel
        chosen_q: np.ndarray | None = None
        chosen_psi = psi0
        if free or (first.status & _UNUSABLE == 0 and self._free(side, q, first.q)):
            chosen_q = first.q
            if self.lower_elbow:
                for o in self._lower_offsets(psi0):
                    near = solve_single(arm, first.wrist, psi0 + o, first.q)
                    if near.elbow[2] >= first.elbow[2] - 1e-9:
                        continue
                    if near.status & (_UNUSABLE | _MOVED | _CLAMPED) == 0 and self._free(side, q, near.q):
                        chosen_q, chosen_psi = near.q, psi0 + o
                        flags |= _F_LOWERED
                        break
        else:
            chosen_q, chosen_psi = self._alternative(side, arm, first, q, q_prev_arm)
            if chosen_q is not None:
                flags |= _F_ALTERNATIVE
        if chosen_q is None:
            return ArmPose(flags | _F_HELD, float("nan") if psi_prev is None else psi_prev, 0.0)
        q[arm.q_index] = chosen_q
        psi = _wrap(chosen_psi)
        if psi_prev is not None and abs(_wrap(psi - psi_prev)) > self._jump:
            flags |= _F_JUMPED  # a lowering nudge on top of a capped step is no jump
        return ArmPose(flags, psi, chosen_psi - psi0)

    def _lower_offsets(self, psi0: float) -> tuple[float, ...]:
        """Of the two nearest alternatives, those nearer the lowest elbow (swivel 0), nearest it first.

        On the elbow circle the elbow's height grows with ``|psi|`` (``psi = 0`` is the lowest elbow), so
        only these can be lower; the caller still compares the solved heights (offset shoulders).
        """
        o = self._nearest
        now = abs(psi0)
        up, down = abs(_wrap(psi0 + o)), abs(_wrap(psi0 - o))
        if up > down:
            up, down, o = down, up, -o
        if down < now:
            return (o, -o)
        return (o,) if up < now else ()

    def _alternative(
        self, side: str, arm: Arm, first: OnePose, q: np.ndarray, q_prev_arm: np.ndarray
    ) -> tuple[np.ndarray | None, float]:
        """The nearest valid alternative swivel of an invalid pose (003 eq. 9), or ``None``."""
        psi0 = first.swivel
        arcs = np.zeros((0, 2))
        if arm.spherical:
            # closed form: the arcs of the circle where every joint is inside its limits; none, and no
            # swivel can help (nothing is tested)
            arcs = self._arcs
            k = intervals_one(arm.constants, first.wrist, arcs)
            if k == 0:
                return None, psi0
            arcs = arcs[:k]
        offsets = self._offsets
        start = 0
        if not arm.spherical:
            # the nearest few one by one from the previous pose (the compiled tracking path: most invalid
            # poses are repaired by one of them); the rest in one batch only if they are needed
            start = min(_NEAR_ONE_BY_ONE, offsets.size)
            for k in range(start):
                one = solve_single(arm, first.wrist, psi0 + float(offsets[k]), q_prev_arm)
                if one.status & (_UNUSABLE | _MOVED | _CLAMPED) == 0 and self._free(side, q, one.q):
                    return one.q, psi0 + float(offsets[k])
        if start < offsets.size:
            cands = self._candidates(arm, first.wrist, psi0, offsets[start:], q_prev_arm)
            # nearest first by swivel offset plus joint-space distance from the previous pose [rad]: an
            # alternative on another IK branch, a flip away, comes after a farther swivel on this one
            usable = np.flatnonzero(cands.usable)
            rank = np.abs(offsets[start:][usable]) + np.abs(cands.q[usable] - q_prev_arm).max(axis=1)
            for k in usable[np.argsort(rank, kind="stable")]:
                if self._free(side, q, cands.q[k]):
                    return cands.q[k], psi0 + float(offsets[start + k])
        # the samples of eq. 9 can step over a narrow arc inside the limits: try each arc's nearest point
        for psi in nearest_inside(arcs, psi0, inset=1e-4):
            one = solve_single(arm, first.wrist, float(psi), q_prev_arm)
            if one.status & _UNUSABLE == 0 and self._free(side, q, one.q):
                return one.q, psi0 + _wrap(float(psi) - psi0)
        return None, psi0

    @staticmethod
    def _candidates(
        arm: Arm, wrist: np.ndarray, psi0: float, offsets: np.ndarray, q_prev_arm: np.ndarray
    ) -> Candidates:
        """All alternatives of one arm in one batched solve (limits and convergence come with it)."""
        n = offsets.size
        targets = np.ascontiguousarray(np.broadcast_to(wrist, (n, 3)))
        if arm.spherical:
            ref = np.ascontiguousarray(np.broadcast_to(q_prev_arm, (n, 4)))
            cf = solve_batch(arm.constants, targets, psi0 + offsets, ref, ref_is_previous=True)
            return Candidates(cf.q, cf.elbow, cf.inside)
        # an offset arm refines each from the closed form (seeded from the previous pose, the alternatives
        # far from it would stay in its basin)
        return refine_candidates(arm, targets, psi0 + offsets, None)

    def track(
        self,
        target_paths: Mapping[str, np.ndarray],
        q_start: np.ndarray,
        swivels: Mapping[str, np.ndarray] | None = None,
        rest: np.ndarray | None = None,
    ) -> TrackResult:
        """Select valid poses along whole paths, frame by frame, with continuity.

        Args:
            target_paths: wrist paths ``(T, 3)`` [m] per arm side, all of the same length.
            q_start: configuration before the first frame ``(nq,)``; it should be valid (it is held
                when the first frame has no valid pose).
            swivels: wanted swivel ``(T,)`` [rad] per arm (e.g. the demonstrator's elbow, measured with
                :func:`kinretarget.ik.refine.swivel_angles`); NaN or a missing arm: the swivel nearest the
                previous pose. Alternatives, the lower-elbow move and the per-frame cap work as without.
            rest: ``(T, nq)`` the configuration of the joints this selector does not set, per frame (e.g.
                the arms' poses while the legs are selected: they are checked against them); default: those
                of ``q_start`` throughout.

        Returns:
            Configurations ``(T, nq)`` and per-arm ``(T,)`` status, swivel and offset.
        """
        paths = self.check_targets(target_paths)
        lengths = {p.shape[0] for p in paths.values()}
        if len(lengths) != 1 or any(p.ndim != 2 or p.shape[1] != 3 for p in paths.values()):
            raise InvalidInputError(f"target paths must all have shape (T, 3); got {[p.shape for p in paths.values()]}")
        T = lengths.pop()
        wanted: dict[str, np.ndarray] = {}
        for side, psi in (swivels or {}).items():
            if side not in paths:
                raise UnknownNameError("arm", side, paths, hint="swivels are given for arms that have target paths")
            a = as_numbers(f"the {side} swivels", psi, "rad")
            if a.shape != (T,):
                raise InvalidInputError(f"the {side} swivels must have shape ({T},) like the paths, got {a.shape}")
            wanted[side] = a
        q = self.check_q(q_start, "q_start")
        if rest is not None:
            rest = np.asarray(rest, dtype=float)
            if rest.shape != (T, q.size) or not np.isfinite(rest).all():
                raise InvalidInputError(
                    f"rest must be {T} finite configurations (T, nq) = ({T}, {q.size}), got {rest.shape}"
                )
            own = np.concatenate([arm.q_index for side, arm in self.robot.arms.items() if side in paths])
        out_q = np.empty((T, q.size))
        status = {side: np.zeros(T, dtype=np.int32) for side in paths}
        swivel = {side: np.zeros(T) for side in paths}
        offset = {side: np.zeros(T) for side in paths}
        prev_swivel: dict[str, float] = {}
        for t in range(T):
            want = {side: float(a[t]) for side, a in wanted.items()} if wanted else None
            q_frame = q.copy()
            if rest is not None:
                q_frame = rest[t].copy()
                q_frame[own] = q[own]
            res = self._frame({side: p[t] for side, p in paths.items()}, q_frame, prev_swivel, want)
            q = res.q
            out_q[t] = q
            for side in paths:
                status[side][t] = res.status[side]
                swivel[side][t] = res.swivel[side]
                offset[side][t] = res.offset[side]
                if np.isfinite(res.swivel[side]):
                    prev_swivel[side] = res.swivel[side]
        return TrackResult(q=out_q, status=status, swivel=swivel, offset=offset)
