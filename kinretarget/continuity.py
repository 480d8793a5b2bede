"""Continuity: frames that make a motion, planned with lookahead where frame-by-frame selection jumps.

:meth:`kinretarget.poses.PoseSelector.track` picks each frame's pose from the previous one. Every pose is
valid, but near a shoulder singularity, or where the demonstrator's elbow leads the arm into a limit, the
nearest valid pose of the next frame can be far away in joint space: the shoulder flips by 3 rad while the
hand path looks perfect (Unitree G1 waving both hands). Such a step is a **jump**: faster than a joint's
velocity limit at the clip's frame rate, larger than ``min_jump`` and more than ``hand_factor`` times
what the hand's own motion asks of the arm (so that a fast gesture, which only needs slowing, is not one).

:class:`ContinuityPlanner` repairs each jump with lookahead. Over a window of frames around it (``before``
and ``after`` [s]), ``tracks`` candidate poses per frame follow the wanted swivel (the demonstrator's
elbow, else the frame-by-frame one) at fixed offsets evenly around the elbow circle, each track solved
from its own previous pose (so it keeps its IK branch and its joints' turns), plus the frame-by-frame
pose itself. A shortest path over the candidates (dynamic programming, one stage per frame) picks one
pose per frame:

    cost = sum over steps of  mean_j r_j^2 + overspeed_weight * sum_j max(r_j - 1, 0)^2 (+ jump_weight if a jump)
         + sum over frames of deviation_weight * (swivel - wanted swivel)^2  (+ hold_weight if held)

with ``r_j = |dq_j| / (v_j dt)`` a joint's step as a share of its velocity limit ``v_j``; a step that is a
jump by :func:`arm_jumps` costs ``jump_weight`` more, so that a flip is never spread over several steps
that are each too fast. Candidates outside the joint limits or in self-collision (the selector's checker,
against the other arm's pose in that frame) are not nodes: validity is a hard constraint; a candidate
that is the frame-by-frame pose (to 1e-9 rad) is left to that pose's node. The path starts from the pose
before the window. It is first asked to end on the frame-by-frame pose of the window's last frame: where
that leaves no jump, nothing after the window changes. Otherwise it ends free, and frame-by-frame
selection resumes from its last pose until it meets the old trajectory again. The frame-by-frame pose is
a node of every frame, so the plan never costs more than what it replaces.

Planned frames carry :attr:`~kinretarget.status.PoseStatus.PLANNED`. A jump that no valid path avoids
stays, flagged :attr:`~kinretarget.status.PoseStatus.JUMPED` on the frame it enters: never a silent jump.
:func:`kinretarget.bridges.bridge_jumps` then makes each such jump a smooth, collision-free move from rest
to rest, and :func:`kinretarget.off_limits.keep_off_limits` keeps the joints off their position limits.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.ik.fast import FLAG, circle_basis_one, refine_candidates, solve_one
from kinretarget.jit import njit
from kinretarget.poses import PoseSelector, TrackResult
from kinretarget.status import PoseStatus

if TYPE_CHECKING:
    from kinretarget.arms import Arm

__all__ = [
    "ContinuityPlanner",
    "PlanReport",
    "arm_jumps",
]

_HELD, _CLAMPED = int(PoseStatus.HELD), int(PoseStatus.CLAMPED)
_PLANNED, _JUMPED = int(PoseStatus.PLANNED), int(PoseStatus.JUMPED)
_SAME = 1e-9  # [rad]: a candidate this close to the frame-by-frame pose in every joint is that pose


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
    """Which steps of one arm are jumps (see the module docstring).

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
    hand = np.linalg.norm(np.diff(targets, axis=0), axis=1) / (arm.upper_arm_length + arm.forearm_length)
    largest = dq.max(axis=1)
    out: np.ndarray = (ratio > 1.0 + 1e-9) & (largest > hand_factor * hand) & (largest > min_jump)
    return out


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


@njit(cache=True)
def _step_cost(a: np.ndarray, b: np.ndarray, limit: np.ndarray, jump: float, overspeed: float, weight: float) -> float:
    """Cost of the step ``a -> b`` of four joints with step limits ``limit`` [rad]; a step larger than
    ``jump`` [rad] and above a limit is a jump (:func:`arm_jumps`) and costs ``weight`` more (module
    docstring)."""
    s = 0.0
    o = 0.0
    largest = 0.0
    fast = False
    for j in range(4):
        d = abs(b[j] - a[j])
        r = d / limit[j]
        s += r * r
        if r > 1.0:
            o += (r - 1.0) * (r - 1.0)
            fast = fast or r > 1.0 + 1e-9
        largest = max(largest, d)
    c = 0.25 * s + overspeed * o
    if fast and largest > jump:
        c += weight
    return c


@njit(cache=True)
def _viterbi(
    node: np.ndarray,
    cand: np.ndarray,
    before: np.ndarray,
    has_before: bool,
    limits: np.ndarray,
    jumps: np.ndarray,
    overspeed: float,
    weight: float,
) -> np.ndarray:
    """The cheapest path through ``node (L, K)`` (inf: not a node) over candidates ``cand (L, K, 4)``;
    ``limits (L, 4)``: the step limits into each frame [rad]; ``jumps (L,)``: the smallest jump into each
    frame [rad]. Ties go to the lower index."""
    L, K = node.shape
    cost = np.empty(K)
    new = np.empty(K)
    back = np.zeros((L, K), dtype=np.int64)
    for k in range(K):
        c = node[0, k]
        if has_before and c < np.inf:
            c += _step_cost(before, cand[0, k], limits[0], jumps[0], overspeed, weight)
        cost[k] = c
    for t in range(1, L):
        for k in range(K):
            best, arg = np.inf, 0
            if node[t, k] < np.inf:
                for i in range(K):
                    if cost[i] < np.inf:
                        c = cost[i] + _step_cost(cand[t - 1, i], cand[t, k], limits[t], jumps[t], overspeed, weight)
                        if c < best:
                            best, arg = c, i
            new[k] = best + node[t, k]
            back[t, k] = arg
        for k in range(K):  # element-wise: slice assignments compile numba's shape-error formatting
            cost[k] = new[k]
    path = np.empty(L, dtype=np.int64)
    last = 0  # the first cheapest, as np.argmin (written out: argmin adds ~1 s to the first compile)
    for k in range(1, K):
        if cost[k] < cost[last]:
            last = k
    path[L - 1] = last
    for t in range(L - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return path


@njit(cache=True)
def _swivels(S: np.ndarray, elbow: np.ndarray, wrist: np.ndarray) -> np.ndarray:
    """Swivels [rad] of elbows ``(M, 3)`` about the lines from ``S (3,)`` to wrists ``(M, 3)``, by the IK's
    convention (:func:`kinretarget.ik.refine.swivel_angles`, compiled for the small batches of a plan)."""
    out = np.empty(elbow.shape[0])
    for m in range(elbow.shape[0]):
        vx, vy, vz = wrist[m, 0] - S[0], wrist[m, 1] - S[1], wrist[m, 2] - S[2]
        d = math.sqrt(vx * vx + vy * vy + vz * vz)
        if d == 0.0:
            d = 1.0
        e1, e2 = circle_basis_one((vx / d, vy / d, vz / d))
        rx, ry, rz = elbow[m, 0] - S[0], elbow[m, 1] - S[1], elbow[m, 2] - S[2]
        out[m] = math.atan2(rx * e2[0] + ry * e2[1] + rz * e2[2], rx * e1[0] + ry * e1[1] + rz * e1[2])
    return out


@njit(cache=True)
def _spherical_tracks(
    C: np.ndarray,
    S: np.ndarray,
    P: np.ndarray,
    ref: np.ndarray,
    offsets: np.ndarray,
    cap: float,
    q_before: np.ndarray,
    elbow_before: np.ndarray,
    cand: np.ndarray,
    psi: np.ndarray,
    inside: np.ndarray,
    clamped: np.ndarray,
) -> None:
    """The candidate tracks of a spherical arm over a window (closed form), into ``cand (L, >=M, 4)``,
    ``psi``, ``inside`` and ``clamped (L, >=M)``.

    Each track keeps its elbow where it was (the previous elbow on the new circle) and turns towards its
    offset from the wanted swivel ``ref (L,)`` by at most ``cap`` [rad] per frame, solved with the branch
    nearest its own previous pose: tracks move continuously in space, whatever the circle's reference
    direction does.
    """
    L, M = P.shape[0], offsets.shape[0]
    prev = np.empty((M, 4))
    elbow = np.empty((M, 3))
    for m in range(M):  # element-wise, as in _viterbi
        for j in range(4):
            prev[m, j] = q_before[j]
        for j in range(3):
            elbow[m, j] = elbow_before[j]
    one = np.empty((1, 3))
    for t in range(L):
        one[0, 0], one[0, 1], one[0, 2] = P[t, 0], P[t, 1], P[t, 2]
        for m in range(M):
            here = _swivels(S, elbow[m : m + 1], one)[0]
            d = (ref[t] + offsets[m] - here + math.pi) % (2.0 * math.pi) - math.pi
            p = here + min(max(d, -cap), cap)
            out = solve_one(C, P[t, 0], P[t, 1], P[t, 2], p, FLAG[1], prev[m, 0], prev[m, 1], prev[m, 2],
                            prev[m, 3], FLAG[1], FLAG[0])  # fmt: skip
            prev[m, 0], prev[m, 1], prev[m, 2], prev[m, 3] = out[0], out[1], out[2], out[3]
            cand[t, m, 0], cand[t, m, 1], cand[t, m, 2], cand[t, m, 3] = out[0], out[1], out[2], out[3]
            elbow[m, 0], elbow[m, 1], elbow[m, 2] = out[4], out[5], out[6]
            psi[t, m] = p
            clamped[t, m] = out[8]
            inside[t, m] = out[9]


def _wrap(a: np.ndarray) -> np.ndarray:
    out: np.ndarray = (a + np.pi) % (2.0 * np.pi) - np.pi
    return out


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
    """Lookahead planning of the swivel around jumps (see the module docstring).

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
                    selector, side, limits, P, want, time, a, b, q_before, Q, status, swivel, offset
                )
                # a plan that ends on the frame-by-frame pose hands the next frame the same inputs: unchanged
                end = b if kept_last else self._resume(selector, side, P, want, b, Q, status, swivel, offset)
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
                selector, side, limits, paths[side], wanted[side], time, 0, T, q0[arm.q_index], Q, *arrays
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
        side: str,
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
        robot = selector.robot
        checker = selector.checker
        assert checker is not None  # PoseSelector builds one
        arm = robot.arms[side]
        idx = arm.q_index
        query = checker.arm_query(side)  # one row at a time: a batch's threads cost more than a few checks
        M, L = self.tracks, b - a
        offsets = _wrap(2.0 * np.pi * np.arange(M) / M)
        greedy_psi = swivel[side][a:b]
        ref = np.where(np.isfinite(want[a:b]), want[a:b], greedy_psi)
        ref = np.where(np.isfinite(ref), ref, 0.0)
        cand = np.empty((L, M + 1, 4))
        psi = np.empty((L, M + 1))
        valid = np.zeros((L, M + 1), dtype=bool)
        clamped = np.zeros((L, M + 1), dtype=bool)
        _, elbow0 = arm.forward_fast(q_before[None, :])
        cap = selector.max_swivel_step
        if arm.spherical:
            _spherical_tracks(
                arm.constants, arm.shoulder, np.ascontiguousarray(P[a:b]), ref, offsets, cap,
                np.ascontiguousarray(q_before, dtype=float), elbow0[0], cand, psi, valid, clamped,
            )  # fmt: skip
        else:
            prev = np.repeat(q_before[None, :], M, axis=0)
            prev_elbow = np.repeat(elbow0, M, axis=0)
            for t in range(L):
                Pm = np.ascontiguousarray(np.broadcast_to(P[a + t], (M, 3)))
                here = _swivels(arm.shoulder, prev_elbow, Pm)
                psis = here + np.clip(_wrap(ref[t] + offsets - here), -cap, cap)
                q, elbow, inside = refine_candidates(arm, Pm, psis, prev)
                prev = np.where(inside[:, None], q, prev)
                prev_elbow = np.where(inside[:, None], elbow, prev_elbow)
                cand[t, :M], psi[t, :M], valid[t, :M] = q, psis, inside
        cand[:, M], psi[:, M], valid[:, M] = Q[a:b][:, idx], greedy_psi, True  # the frame-by-frame poses
        # a candidate that is the frame-by-frame pose is that pose: its node stands in (no check, and a plan
        # through it keeps the frame-by-frame flags)
        valid[:, :M] &= np.abs(cand[:, :M] - cand[:, M:]).max(axis=2) > _SAME
        node = self.deviation_weight * _wrap(psi - ref[:, None]) ** 2
        node[:, M] = np.where(np.isfinite(greedy_psi), node[:, M], 0.0)
        node[:, M] += np.where(status[side][a:b] & _HELD != 0, self.hold_weight, 0.0)
        step_limits = np.minimum(
            limits * np.diff(time)[max(a - 1, 0) : b - 1, None], self.max_step
        )  # (L, 4), or (L-1, 4) from frame 0
        lo = max(a - 1, 0)
        hand = np.linalg.norm(np.diff(P[lo:b], axis=0), axis=1) / (arm.upper_arm_length + arm.forearm_length)
        jump_steps = np.maximum(self.hand_factor * hand, self.min_jump)  # as arm_jumps
        if a == 0:  # no step into frame 0: unused
            step_limits = np.vstack([step_limits[:1], step_limits])
            jump_steps = np.concatenate([jump_steps[:1], jump_steps])
        checked = np.zeros_like(valid)
        checked[:, M] = True  # the frame-by-frame poses are valid
        start = q_before if a > 0 else None
        frames = Q[a:b]

        def free_path(node: np.ndarray) -> np.ndarray:
            def shortest(costs: np.ndarray) -> np.ndarray:
                return self._shortest_path(costs, cand, start, step_limits, jump_steps)

            return self._free_path(np.where(valid, node, np.inf), shortest, cand, frames, idx, query, valid, checked)

        rows = np.arange(L)
        # first a plan that rejoins the frame-by-frame poses by the window's last frame: where it leaves no
        # jump, nothing after the window changes (no selection resumed)
        joined = node.copy()
        joined[L - 1, :M] = np.inf
        path = free_path(joined)
        seq = np.vstack([q_before[None, :], cand[rows, path]]) if a > 0 else cand[rows, path]
        if arm_jumps(arm, limits, seq, P[lo:b], time[lo:b], self.hand_factor, self.min_jump, self.max_step).any():
            path = free_path(node)  # the free end; the selection resumes after it
        keep = path == M
        Q[np.arange(a, b)[:, None], idx[None, :]] = cand[rows, path]
        new_status = np.where(clamped[rows, path], _CLAMPED, 0) | _PLANNED
        status[side][a:b] = np.where(keep, status[side][a:b], new_status).astype(np.int32)
        swivel[side][a:b] = np.where(keep, greedy_psi, _wrap(psi[rows, path]))
        offset[side][a:b] = np.where(keep, offset[side][a:b], _wrap(psi[rows, path] - ref))
        return bool(keep[-1])

    @staticmethod
    def _free_path(
        node: np.ndarray,
        shortest: Callable[[np.ndarray], np.ndarray],
        cand: np.ndarray,
        frames: np.ndarray,
        idx: np.ndarray,
        query: Callable[[np.ndarray], bool],
        valid: np.ndarray,
        checked: np.ndarray,
    ) -> np.ndarray:
        """The ``shortest`` path over ``node (L, K)`` whose nodes are free of self-collision. Collisions are
        checked lazily: only the nodes of the current shortest path, until it is free (most candidates are;
        checking every one would cost more than all the rest). ``valid`` and ``checked`` (L, K) are updated;
        ``frames (L, nq)`` are the full configurations the arm's candidates ``cand`` are checked in."""
        rows = np.arange(node.shape[0])
        while True:
            path = shortest(node)
            new = ~checked[rows, path]
            if not new.any():
                return path
            t_new = rows[new]
            full = frames[t_new].copy()
            full[:, idx] = cand[t_new, path[new]]
            hit = np.array([query(row) for row in full], dtype=bool)
            checked[t_new, path[new]] = True
            valid[t_new[hit], path[new][hit]] = False
            node[t_new[hit], path[new][hit]] = np.inf

    def _shortest_path(
        self,
        node: np.ndarray,
        cand: np.ndarray,
        q_before: np.ndarray | None,
        step_limits: np.ndarray,
        jump_steps: np.ndarray,
    ) -> np.ndarray:
        """Dynamic programming over ``node (L, K)`` costs (inf: not a node) and candidates ``cand (L, K, 4)``,
        from ``q_before (4,)`` (``None``: a free start); row ``t`` of ``step_limits (L, 4)`` and
        ``jump_steps (L,)`` bound the step into frame ``t`` and give its smallest jump [rad]. Returns the
        chosen candidate per frame ``(L,)``."""
        before = np.zeros(4) if q_before is None else np.ascontiguousarray(q_before, dtype=float)
        path: np.ndarray = _viterbi(
            np.ascontiguousarray(node), np.ascontiguousarray(cand), before, q_before is not None,
            np.ascontiguousarray(step_limits), np.ascontiguousarray(jump_steps, dtype=float),
            float(self.overspeed_weight), float(self.jump_weight),
        )  # fmt: skip
        return path

    @staticmethod
    def _resume(
        selector: PoseSelector,
        side: str,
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
