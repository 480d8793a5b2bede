"""The continuity plan's compiled kernels: the step cost and the shortest path over a window's candidates
(:func:`viterbi`), swivels of small batches, and the closed-form candidate tracks of a spherical arm."""

from __future__ import annotations

import math

import numpy as np

from kinretarget.ik.fast import PREVIOUS, circle_basis_one, solve_pose
from kinretarget.jit import njit

__all__ = ["spherical_tracks", "step_cost", "swivels", "viterbi"]


@njit(cache=True)
def step_cost(a: np.ndarray, b: np.ndarray, limit: np.ndarray, jump: float, overspeed: float, weight: float) -> float:
    """Cost of the step ``a -> b`` of four joints with step limits ``limit`` [rad]; a step larger than
    ``jump`` [rad] and above a limit is a jump (:func:`kinretarget.continuity.arm_jumps`) and costs
    ``weight`` more (:mod:`kinretarget.continuity`)."""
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
def viterbi(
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
            c += step_cost(before, cand[0, k], limits[0], jumps[0], overspeed, weight)
        cost[k] = c
    for t in range(1, L):
        for k in range(K):
            best, arg = np.inf, 0
            if node[t, k] < np.inf:
                for i in range(K):
                    if cost[i] < np.inf:
                        c = cost[i] + step_cost(cand[t - 1, i], cand[t, k], limits[t], jumps[t], overspeed, weight)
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
def swivels(S: np.ndarray, elbow: np.ndarray, wrist: np.ndarray) -> np.ndarray:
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
def spherical_tracks(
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
    for m in range(M):  # element-wise, as in viterbi
        for j in range(4):
            prev[m, j] = q_before[j]
        for j in range(3):
            elbow[m, j] = elbow_before[j]
    one = np.empty((1, 3))
    for t in range(L):
        one[0, 0], one[0, 1], one[0, 2] = P[t, 0], P[t, 1], P[t, 2]
        for m in range(M):
            here = swivels(S, elbow[m : m + 1], one)[0]
            d = (ref[t] + offsets[m] - here + math.pi) % (2.0 * math.pi) - math.pi
            p = here + min(max(d, -cap), cap)
            out = solve_pose(C, P[t], p, prev[m], PREVIOUS)  # the previous pose's branch, limits not first
            prev[m, 0], prev[m, 1], prev[m, 2], prev[m, 3] = out[0], out[1], out[2], out[3]
            cand[t, m, 0], cand[t, m, 1], cand[t, m, 2], cand[t, m, 3] = out[0], out[1], out[2], out[3]
            elbow[m, 0], elbow[m, 1], elbow[m, 2] = out[4], out[5], out[6]
            psi[t, m] = p
            clamped[t, m] = out[8]
            inside[t, m] = out[9]
