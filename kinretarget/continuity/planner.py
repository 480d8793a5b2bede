"""The lookahead planner: :class:`ContinuityPlanner` repairs a track's jumps window by window
(:mod:`kinretarget.continuity`), and :class:`PlanReport` says what it did."""

from __future__ import annotations

import math
import time as _time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from kinretarget.continuity.candidates import WindowCandidates, window_candidates
from kinretarget.continuity.jumps import arm_jumps, hand_steps, wrap
from kinretarget.continuity.paths import free_path, path_over, shortest_path, step_costs
from kinretarget.errors import InvalidInputError
from kinretarget.poses import PoseSelector, TrackResult
from kinretarget.status import PoseStatus

if TYPE_CHECKING:
    from kinretarget.arms import Arm
    from kinretarget.options import Side

__all__ = ["ContinuityPlanner", "PlanReport"]

_HELD, _CLAMPED = int(PoseStatus.HELD), int(PoseStatus.CLAMPED)
_PLANNED, _JUMPED = int(PoseStatus.PLANNED), int(PoseStatus.JUMPED)


def _checked(
    selector: PoseSelector,
    targets: Mapping[str, np.ndarray],
    swivels: Mapping[str, np.ndarray] | None,
    q_start: np.ndarray,
    track: TrackResult,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], np.ndarray]:
    """The plan's inputs checked as :meth:`PoseSelector.track` checks its own: per arm of ``track`` the
    targets ``(T, 3)`` and wanted swivels ``(T,)`` (NaN where none), and ``q_start (nq,)``."""
    T = track.q.shape[0]
    paths = selector.check_targets(targets)
    missing = [side for side in track.status if side not in paths]
    if missing:
        raise InvalidInputError(f"targets must be given for every arm of the track; missing: {', '.join(missing)}")
    wanted: dict[str, np.ndarray] = {}
    for side in track.status:
        if paths[side].shape != (T, 3):
            raise InvalidInputError(
                f"the {side} targets must have shape ({T}, 3) like the track, got {paths[side].shape}"
            )
        w = np.full(T, np.nan) if swivels is None or side not in swivels else np.asarray(swivels[side], dtype=float)
        if w.shape != (T,):
            raise InvalidInputError(f"the {side} swivels must have shape ({T},) like the track, got {w.shape}")
        wanted[side] = w
    return paths, wanted, selector.check_q(q_start, "q_start")


@dataclass(frozen=True)
class PlanReport:
    """What the continuity plan did to one path.

    Attributes:
        windows: per arm, the planned windows of frames ``(start, stop)``.
        changed: per arm, the frames whose pose changed (planned or re-selected after a window).
        jumps_before: per arm, the jumps of the frame-by-frame selection.
        jumps_after: per arm, the jumps left (flagged ``JUMPED``).
        seconds: planning time [s].
    """

    windows: dict[str, list[tuple[int, int]]]
    changed: dict[str, int]
    jumps_before: dict[str, int]
    jumps_after: dict[str, int]
    seconds: float

    def summary(self) -> dict[str, Any]:
        """The figures as plain numbers."""
        return {
            "windows": {s: len(w) for s, w in self.windows.items()},
            "frames_changed": dict(self.changed),
            "jumps_before": dict(self.jumps_before),
            "jumps_after": dict(self.jumps_after),
            "seconds": self.seconds,
        }


@dataclass(frozen=True)
class ContinuityPlanner:
    """Lookahead planning of the swivel around jumps (see :mod:`kinretarget.continuity`).

    Attributes:
        tracks: candidate swivel offsets per frame, evenly around the elbow circle.
        before: window before a jump [s].
        after: window after a jump [s].
        deviation_weight: cost of 1 rad^2 of swivel deviation from the wanted swivel, per frame, in units
            of a step at the velocity limit (squared share).
        overspeed_weight: cost of a step's squared excess over a velocity limit, per joint.
        hold_weight: cost of a frame that holds (its wrist is not at the target).
        jump_weight: cost of a step that is a jump (:func:`arm_jumps`), on top of its overspeed: a flip
            spread over several steps that are each too fast costs more than one jump.
        hand_factor, min_jump, max_step: see :func:`arm_jumps` [-, rad, rad]; ``max_step`` also bounds
            the steps of the plan's cost.
    """

    tracks: int = 12
    before: float = 0.4
    after: float = 0.2
    deviation_weight: float = 1.0
    overspeed_weight: float = 1e3
    hold_weight: float = 10.0
    jump_weight: float = 1e4
    hand_factor: float = 3.0
    min_jump: float = 0.25
    max_step: float = 1.0

    def __post_init__(self) -> None:
        if not (isinstance(self.tracks, int) and self.tracks >= 2):
            raise InvalidInputError(f"tracks must be an integer >= 2, got {self.tracks!r}")
        for name in (
            "before",
            "after",
            "deviation_weight",
            "overspeed_weight",
            "hold_weight",
            "jump_weight",
            "hand_factor",
            "min_jump",
            "max_step",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
                raise InvalidInputError(f"{name} must be a finite number >= 0, got {v!r}")
        if self.max_step <= 0.0:
            raise InvalidInputError(f"max_step must be a positive angle [rad], got {self.max_step!r}")

    def plan(
        self,
        selector: PoseSelector,
        targets: Mapping[str, np.ndarray],
        track: TrackResult,
        time: np.ndarray,
        q_start: np.ndarray,
        swivels: Mapping[str, np.ndarray] | None = None,
    ) -> tuple[TrackResult, PlanReport]:
        """Repair the jumps of a frame-by-frame track.

        Args:
            selector: the selector that made ``track`` (its checker and settings resume after a window).
            targets: the wrist targets ``(T, 3)`` [m] per arm that ``track`` followed.
            track: the frame-by-frame result.
            time: time stamps ``(T,)`` [s], increasing.
            q_start: the configuration before the first frame ``(nq,)``.
            swivels: the wanted swivels ``(T,)`` [rad] per arm (NaN: none), as given to ``track``.

        Returns:
            The planned track and what the plan did.
        """
        t0 = _time.perf_counter()
        robot = selector.robot
        T = track.q.shape[0]
        time = np.asarray(time, dtype=float)
        if time.shape != (T,) or (T > 1 and not np.all(np.diff(time) > 0.0)):
            raise InvalidInputError(f"time must be increasing with shape ({T},) like the track, got {time.shape}")
        paths, wanted, q0 = _checked(selector, targets, swivels, q_start, track)
        Q = track.q.copy()
        status = {s: a.copy() for s, a in track.status.items()}
        swivel = {s: a.copy() for s, a in track.swivel.items()}
        offset = {s: a.copy() for s, a in track.offset.items()}
        windows: dict[str, list[tuple[int, int]]] = {}
        changed: dict[str, int] = {}
        before: dict[str, int] = {}
        after: dict[str, int] = {}
        for side in status:
            arm = robot.arms[side]
            limits = robot.velocity_limits(arm.joint_names)
            P, want = paths[side], wanted[side]
            old = Q[:, arm.q_index].copy()
            jumps = self._jumps(arm, limits, old, P, time)
            before[side] = int(jumps.sum())
            windows[side] = []
            k0 = 0
            while True:
                ks = np.flatnonzero(jumps[k0:])
                if ks.size == 0:
                    break
                k = k0 + int(ks[0])  # the jump from frame k to k + 1
                a, b = self._window(time, k)
                q_before = Q[a - 1, arm.q_index] if a > 0 else q0[arm.q_index]
                kept = (Q[:, arm.q_index], status[side].copy(), swivel[side].copy(), offset[side].copy())
                kept_last = self._plan_window(
                    selector, arm.side, limits, P, want, time, a, b, q_before, Q, status, swivel, offset
                )
                # a plan that ends on the frame-by-frame pose hands the next frame the same inputs: unchanged
                end = b if kept_last else self._resume(selector, arm.side, P, want, b, Q, status, swivel, offset)
                # only the steps into frames a .. end changed
                lo, hi = max(a - 1, 0), min(end + 1, T)
                planned = jumps.copy()
                planned[lo : hi - 1] = self._jumps(arm, limits, Q[lo:hi, arm.q_index], P[lo:hi], time[lo:hi])
                if planned.sum() > jumps.sum():
                    # cheaper by the cost (a flip spread over frames that are each too fast) but more
                    # jumps: the frame-by-frame poses stay
                    Q[:, arm.q_index] = kept[0]
                    status[side][:], swivel[side][:], offset[side][:] = kept[1], kept[2], kept[3]
                    k0 = k + 1
                    continue
                windows[side].append((a, b))
                jumps = planned
                k0 = max(k + 1, b - 1)
            # JUMPED now means a jump that no plan avoided
            status[side] &= ~np.int32(_JUMPED)
            status[side][1:][jumps] |= _JUMPED
            after[side] = int(jumps.sum())
            changed[side] = int(np.any(np.abs(Q[:, arm.q_index] - old) > 1e-12, axis=1).sum())
        report = PlanReport(windows, changed, before, after, _time.perf_counter() - t0)
        return TrackResult(q=Q, status=status, swivel=swivel, offset=offset), report

    def warm_up(
        self, selector: PoseSelector, targets: Mapping[str, np.ndarray], track: TrackResult, time: np.ndarray
    ) -> None:
        """Plan one window over all frames of a short ``track`` of every arm, on copies, whether it jumps or
        not: the plan's compiled kernels are then loaded (or compiled) before a real clip is timed."""
        paths, wanted, q0 = _checked(selector, targets, None, selector.robot.q_neutral, track)
        T = track.q.shape[0]
        for side in track.status:
            arm = selector.robot.arms[side]
            Q = track.q.copy()
            arrays = [{s: a.copy() for s, a in d.items()} for d in (track.status, track.swivel, track.offset)]
            limits = selector.robot.velocity_limits(arm.joint_names)
            self._plan_window(
                selector, arm.side, limits, paths[side], wanted[side], time, 0, T, q0[arm.q_index], Q, *arrays
            )

    def _jumps(self, arm: Arm, limits: np.ndarray, q_arm: np.ndarray, P: np.ndarray, time: np.ndarray) -> np.ndarray:
        return arm_jumps(arm, limits, q_arm, P, time, self.hand_factor, self.min_jump, self.max_step)

    def _window(self, time: np.ndarray, k: int) -> tuple[int, int]:
        """Frames ``[a, b)`` around the jump from frame ``k`` to ``k + 1``."""
        a = int(np.searchsorted(time, time[k] - self.before, side="left"))
        b = int(np.searchsorted(time, time[k + 1] + self.after, side="right"))
        return min(a, k), max(b, k + 2)

    def _plan_window(
        self,
        selector: PoseSelector,
        side: Side,
        limits: np.ndarray,
        P: np.ndarray,
        want: np.ndarray,
        time: np.ndarray,
        a: int,
        b: int,
        q_before: np.ndarray,
        Q: np.ndarray,
        status: dict[str, np.ndarray],
        swivel: dict[str, np.ndarray],
        offset: dict[str, np.ndarray],
    ) -> bool:
        """The shortest path over the candidates of frames ``[a, b)``, written into ``Q`` and the arrays.
        Returns whether its last frame kept the frame-by-frame pose."""
        arm = selector.robot.arms[side]
        idx = arm.q_index
        window = window_candidates(
            selector, arm, self.tracks, P[a:b], want[a:b], swivel[side][a:b], Q[a:b][:, idx], q_before
        )
        node = self._node_costs(window, status[side][a:b])
        lo = max(a - 1, 0)  # the steps into the window's frames start at frame lo (none into frame 0)
        step_limits, jump_steps = self._step_bounds(arm, limits, P[lo:b], time[lo:b], from_first=a == 0)
        start = q_before if a > 0 else None
        checker = selector.checker
        assert checker is not None  # PoseSelector builds one
        query = checker.arm_query_batch(side)
        frames = Q[a:b]

        # the steps' costs do not change as collisions are found: computed once for every shortest path
        table = step_costs(window.q, start, step_limits, jump_steps, self.overspeed_weight, self.jump_weight)

        def free(costs: np.ndarray) -> np.ndarray:
            def shortest(c: np.ndarray) -> np.ndarray:
                return path_over(c, table, start is not None)

            return free_path(np.where(window.valid, costs, np.inf), shortest, window, frames, idx, query)

        # first a plan that rejoins the frame-by-frame poses by the window's last frame: where it leaves no
        # jump, nothing after the window changes (no selection resumed)
        joined = node.copy()
        joined[-1, : window.greedy] = np.inf
        path = free(joined)
        rows = np.arange(b - a)
        seq = np.vstack([q_before[None, :], window.q[rows, path]]) if a > 0 else window.q[rows, path]
        if self._jumps(arm, limits, seq, P[lo:b], time[lo:b]).any():
            path = free(node)  # the free end; the selection resumes after it
        return _write_plan(window, path, a, b, idx, Q, status[side], swivel[side], offset[side])

    def _node_costs(self, window: WindowCandidates, held_flags: np.ndarray) -> np.ndarray:
        """The candidates' own costs ``(L, M + 1)``: their swivels' deviation from the wanted one, none for
        a frame-by-frame pose without a swivel, and ``hold_weight`` for one that holds (its status flags
        ``held_flags (L,)``)."""
        M = window.greedy
        node: np.ndarray = self.deviation_weight * wrap(window.psi - window.ref[:, None]) ** 2
        node[:, M] = np.where(np.isfinite(window.psi[:, M]), node[:, M], 0.0)
        node[:, M] += np.where(held_flags & _HELD != 0, self.hold_weight, 0.0)
        return node

    def _step_bounds(
        self, arm: Arm, limits: np.ndarray, P: np.ndarray, time: np.ndarray, *, from_first: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per frame of the window, the step limits ``(L, 4)`` [rad] of the step into it and its smallest
        jump ``(L,)`` [rad] (as :func:`arm_jumps`), from the targets ``P`` and stamps ``time`` of the frame
        before the window on (``from_first``: the window starts at frame 0, whose unused row is a copy)."""
        step_limits = np.minimum(limits * np.diff(time)[:, None], self.max_step)
        jump_steps = np.maximum(self.hand_factor * hand_steps(arm, P), self.min_jump)
        if from_first:  # no step into frame 0: unused
            step_limits = np.vstack([step_limits[:1], step_limits])
            jump_steps = np.concatenate([jump_steps[:1], jump_steps])
        return step_limits, jump_steps

    def _shortest_path(
        self,
        node: np.ndarray,
        cand: np.ndarray,
        q_before: np.ndarray | None,
        step_limits: np.ndarray,
        jump_steps: np.ndarray,
    ) -> np.ndarray:
        """:func:`~kinretarget.continuity.paths.shortest_path` with this planner's weights."""
        return shortest_path(node, cand, q_before, step_limits, jump_steps, self.overspeed_weight, self.jump_weight)

    @staticmethod
    def _resume(
        selector: PoseSelector,
        side: Side,
        P: np.ndarray,
        want: np.ndarray,
        b: int,
        Q: np.ndarray,
        status: dict[str, np.ndarray],
        swivel: dict[str, np.ndarray],
        offset: dict[str, np.ndarray],
    ) -> int:
        """Frame-by-frame selection from frame ``b`` on, from the plan's last pose, until it meets the old
        trajectory again (from there on it would choose the same poses). Returns the first frame it did
        not change."""
        idx = selector.robot.arms[side].q_index
        T = Q.shape[0]
        psi_prev = float(swivel[side][b - 1]) if b > 0 else math.nan
        for f in range(b, T):
            q = Q[f].copy()
            q[idx] = Q[f - 1, idx]
            flags, psi, off = selector.select_arm(side, P[f], q, psi_prev, float(want[f]))
            same = bool(np.all(np.abs(q[idx] - Q[f, idx]) <= 1e-12))
            Q[f, idx] = q[idx]
            status[side][f], swivel[side][f], offset[side][f] = flags, psi, off
            if same:
                return f
            if math.isfinite(psi):
                psi_prev = psi
        return T


def _write_plan(
    window: WindowCandidates,
    path: np.ndarray,
    a: int,
    b: int,
    idx: np.ndarray,
    Q: np.ndarray,
    status: np.ndarray,
    swivel: np.ndarray,
    offset: np.ndarray,
) -> bool:
    """Write the ``path`` over the candidates of frames ``[a, b)`` into ``Q (T, nq)`` and one arm's
    ``status``, ``swivel`` and ``offset`` ``(T,)``; its frames on a frame-by-frame pose keep their flags
    and swivels. Returns whether the last frame kept the frame-by-frame pose."""
    rows = np.arange(b - a)
    keep = path == window.greedy
    psi = window.psi[rows, path]
    Q[np.arange(a, b)[:, None], idx[None, :]] = window.q[rows, path]
    new_status = np.where(window.clamped[rows, path], _CLAMPED, 0) | _PLANNED
    status[a:b] = np.where(keep, status[a:b], new_status).astype(np.int32)
    swivel[a:b] = np.where(keep, swivel[a:b], wrap(psi))
    offset[a:b] = np.where(keep, offset[a:b], wrap(psi - window.ref))
    return bool(keep[-1])
