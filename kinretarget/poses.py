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
swivels); collisions are checked only for candidates inside the limits, nearest first, until one is
free. Both arms are handled in each frame; each is checked against the other arm's current pose.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.ik.kernel import elbow_feasible, solve_batch
from kinretarget.ik.offset import refine_candidates
from kinretarget.ik.solution import Status

if TYPE_CHECKING:
    from kinretarget.arms import Arm
    from kinretarget.collision import SelfCollision
    from kinretarget.robots import Robot

_UNUSABLE = int(Status.OUTSIDE_LIMITS | Status.NOT_CONVERGED)


def _usable(status: int) -> bool:
    """An IK answer inside the limits whose refinement (if any) converged."""
    return status & _UNUSABLE == 0


class _Candidates(NamedTuple):
    """Alternative poses of one arm: ``q (n, 4)``, ``elbow (n, 3)``, ``usable (n,)`` (limits, convergence)."""

    q: np.ndarray
    elbow: np.ndarray
    usable: np.ndarray


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2.0 * np.pi) - np.pi)


__all__ = ["PoseResult", "PoseSelector", "PoseStatus", "TrackResult", "alternative_offsets"]


class PoseStatus(enum.IntFlag):
    """Per frame and arm; ``OK`` (0) means the IK pose (or its lowered neighbour) was valid."""

    OK = 0
    ALTERNATIVE = 1  #: the IK pose was invalid; an alternative swivel was used (see ``offset``)
    HELD = 2  #: no alternative was valid: the arm holds its last valid pose
    CLAMPED = 4  #: the target was out of reach and was moved onto the reachable shell
    LOWERED = 8  #: the pose was valid and the elbow moved to the lower neighbouring swivel
    JUMPED = 16  #: the swivel had to change by more than ``max_swivel_step`` since the previous frame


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


@dataclass(frozen=True)
class PoseResult:
    """One frame: the full configuration and, per arm, status flags, swivel [rad] and offset used [rad]."""

    q: np.ndarray
    status: dict[str, int]
    swivel: dict[str, float]
    offset: dict[str, float]

    def names(self, side: str) -> list[str]:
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

    def count(self, side: str, flag: PoseStatus) -> int:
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

    def __post_init__(self) -> None:
        if self.checker is None:
            from kinretarget.collision import SelfCollision

            self.checker = SelfCollision.build(self.robot)
        self._offsets = alternative_offsets(self.alternatives)

    def _check_targets(self, targets: Mapping[str, np.ndarray]) -> None:
        for side in targets:
            if side not in self.robot.arms:
                raise UnknownNameError("arm", side, self.robot.arms, hint=f"robot {self.robot.name!r}")

    @staticmethod
    def _candidates(
        arm: Arm, wrist: np.ndarray, psi0: float, offsets: np.ndarray, q_prev_arm: np.ndarray, near: bool
    ) -> _Candidates:
        n = offsets.size
        targets = np.ascontiguousarray(np.broadcast_to(wrist, (n, 3)))
        ref = np.ascontiguousarray(np.broadcast_to(q_prev_arm, (n, 4)))
        if arm.spherical:
            # the compiled closed form directly: a few candidates do not need the general entry point
            cf = solve_batch(arm.constants, targets, psi0 + offsets, ref, True)
            return _Candidates(cf.q, cf.elbow, cf.inside)
        # an offset arm refines each candidate: from the previous pose for the two nearest ones (the
        # compiled tracking path, one call each), from the closed form for the alternatives (seeded from
        # the previous pose they would stay in its basin)
        if near:
            sols = [arm.solve(wrist, swivel=psi0 + o, previous=q_prev_arm) for o in offsets]
            bad = _UNUSABLE | int(Status.SWIVEL_MOVED | Status.CLAMPED)
            return _Candidates(
                np.array([x.q for x in sols]),
                np.array([x.elbow for x in sols]),
                np.array([int(x.status) & bad == 0 for x in sols]),
            )
        q, elbow, usable = refine_candidates(arm, targets, psi0 + offsets, None)
        return _Candidates(q, elbow, usable)

    def _valid(self, side: str, q: np.ndarray, q_arm: np.ndarray) -> bool:
        """Whether ``q`` with this arm at ``q_arm`` is free of collision for the arm."""
        assert self.checker is not None  # set in __post_init__
        q_try = q.copy()
        q_try[self.robot.arms[side].q_index] = q_arm
        return not self.checker.arm_in_collision(side, q_try)

    def solve(
        self,
        targets: Mapping[str, np.ndarray],
        q_previous: np.ndarray,
        swivel_previous: Mapping[str, float] | None = None,
    ) -> PoseResult:
        """Select a valid pose for one frame.

        Args:
            targets: wrist target [m] per arm side (arms not named keep their values from ``q_previous``).
            q_previous: the previous full configuration ``(nq,)`` (the pose held when nothing is valid).
            swivel_previous: previous swivel per arm [rad], to flag jumps.

        Returns:
            The frame's configuration and per-arm status.
        """
        self._check_targets(targets)
        q = np.array(q_previous, dtype=float)
        if q.shape != (self.robot.model.nq,):
            raise InvalidInputError(f"q_previous must have shape ({self.robot.model.nq},), got {q.shape}")
        status: dict[str, int] = {}
        swivel: dict[str, float] = {}
        offset: dict[str, float] = {}
        for side, target in targets.items():
            arm = self.robot.arms[side]
            q_prev_arm = q[arm.q_index].copy()
            first = arm.solve(np.asarray(target, dtype=float), previous=q_prev_arm)
            flags = PoseStatus.CLAMPED if not bool(first.reached) else PoseStatus.OK
            psi_prev = None if swivel_previous is None else swivel_previous.get(side)
            if psi_prev is not None and np.isfinite(psi_prev):
                # continuity: the swivel moves by at most max_swivel_step per frame unless it must
                step = _wrap(float(first.swivel) - psi_prev)
                if abs(step) > self.max_swivel_step:
                    capped = psi_prev + np.clip(step, -self.max_swivel_step, self.max_swivel_step)
                    alt = arm.solve(first.wrist, swivel=capped, previous=q_prev_arm)
                    bad = _UNUSABLE | int(Status.SWIVEL_MOVED)
                    if int(alt.status) & bad == 0 and self._valid(side, q, alt.q):
                        first = alt
            psi0 = float(first.swivel)
            chosen_q: np.ndarray | None = None
            chosen_psi = psi0
            if _usable(int(first.status)) and self._valid(side, q, first.q):
                chosen_q = first.q
                if self.lower_elbow:
                    # the two nearest alternatives: move to the lower one if it is valid
                    near = self._candidates(arm, first.wrist, psi0, self._offsets[:2], first.q, near=True)
                    for k in np.argsort(near.elbow[:, 2]):
                        if near.elbow[k, 2] >= first.elbow[2] - 1e-9:
                            break
                        if near.usable[k] and self._valid(side, q, near.q[k]):
                            chosen_q, chosen_psi = near.q[k], psi0 + self._offsets[k]
                            flags |= PoseStatus.LOWERED
                            break
            elif arm.spherical and not elbow_feasible(arm.constants, *first.wrist.tolist()):
                pass  # the elbow angle is outside its limits whatever the swivel: hold, testing nothing
            else:
                # all N alternatives in one batched solve (limits come with it), nearest first
                cands = self._candidates(arm, first.wrist, psi0, self._offsets, q_prev_arm, near=False)
                for k in range(self._offsets.size):
                    if cands.usable[k] and self._valid(side, q, cands.q[k]):
                        chosen_q, chosen_psi = cands.q[k], psi0 + self._offsets[k]
                        flags |= PoseStatus.ALTERNATIVE
                        break
            if chosen_q is None:
                flags |= PoseStatus.HELD
                swivel[side] = float("nan") if swivel_previous is None else swivel_previous.get(side, float("nan"))
                offset[side] = 0.0
            else:
                q[arm.q_index] = chosen_q
                swivel[side] = _wrap(chosen_psi)
                offset[side] = float(chosen_psi - psi0)
                if swivel_previous is not None and side in swivel_previous and np.isfinite(swivel_previous[side]):
                    step = abs((swivel[side] - swivel_previous[side] + np.pi) % (2 * np.pi) - np.pi)
                    if step > self.max_swivel_step + abs(self._offsets[0]):  # a lowering nudge on top is fine
                        flags |= PoseStatus.JUMPED
            status[side] = int(flags)
        return PoseResult(q=q, status=status, swivel=swivel, offset=offset)

    def track(self, target_paths: Mapping[str, np.ndarray], q_start: np.ndarray) -> TrackResult:
        """Select valid poses along whole paths, frame by frame, with continuity.

        Args:
            target_paths: wrist paths ``(T, 3)`` [m] per arm side, all of the same length.
            q_start: configuration before the first frame ``(nq,)``; it should be valid (it is held
                when the first frame has no valid pose).

        Returns:
            Configurations ``(T, nq)`` and per-arm ``(T,)`` status, swivel and offset.
        """
        self._check_targets(target_paths)
        paths = {side: np.asarray(p, dtype=float) for side, p in target_paths.items()}
        lengths = {p.shape[0] for p in paths.values()}
        if len(lengths) != 1 or any(p.ndim != 2 or p.shape[1] != 3 for p in paths.values()):
            raise InvalidInputError(f"target paths must all have shape (T, 3); got {[p.shape for p in paths.values()]}")
        T = lengths.pop()
        q = np.array(q_start, dtype=float)
        out_q = np.empty((T, q.size))
        status = {side: np.zeros(T, dtype=np.int32) for side in paths}
        swivel = {side: np.zeros(T) for side in paths}
        offset = {side: np.zeros(T) for side in paths}
        prev_swivel: dict[str, float] = {}
        for t in range(T):
            res = self.solve({side: p[t] for side, p in paths.items()}, q, prev_swivel)
            q = res.q
            out_q[t] = q
            for side in paths:
                status[side][t] = res.status[side]
                swivel[side][t] = res.swivel[side]
                offset[side][t] = res.offset[side]
                if np.isfinite(res.swivel[side]):
                    prev_swivel[side] = res.swivel[side]
        return TrackResult(q=out_q, status=status, swivel=swivel, offset=offset)
