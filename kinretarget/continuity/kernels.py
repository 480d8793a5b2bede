"""The continuity plan's compiled kernels: the step cost, the table of a window's steps and the shortest
path over its candidates (:func:`step_table`, :func:`viterbi`), swivels of small batches, and the
closed-form candidate tracks of a spherical arm."""

from __future__ import annotations

import math

import numpy as np

from kinretarget.ik.fast import (
    LIMIT_TOL,
    PREVIOUS,
    REFINE_TOL,
    circle_basis_one,
    refine_one,
    screw_one,
    solve_pose,
    wrap_one,
)
from kinretarget.jit import njit

__all__ = ["offset_tracks", "spherical_tracks", "step_cost", "step_table", "swivels", "viterbi"]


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
def step_table(
    cand: np.ndarray,
    before: np.ndarray,
    has_before: bool,
    limits: np.ndarray,
    jumps: np.ndarray,
    overspeed: float,
    weight: float,
) -> np.ndarray:
    """The cost of every step of a window ``(L, K, K)``: entry ``[t, k, i]`` of the step from candidate ``i``
    of frame ``t - 1`` to candidate ``k`` of frame ``t`` (row 0: from ``before`` in ``[0, k, 0]``, if
    ``has_before``), over candidates ``cand (L, K, 4)``; ``limits (L, 4)`` and ``jumps (L,)`` as in
    :func:`viterbi`. A plan runs several shortest paths over the same steps (one per collision found)."""
    L, K = cand.shape[0], cand.shape[1]
    table = np.zeros((L, K, K))
    if has_before:
        for k in range(K):
            table[0, k, 0] = step_cost(before, cand[0, k], limits[0], jumps[0], overspeed, weight)
    for t in range(1, L):
        for k in range(K):
            for i in range(K):
                table[t, k, i] = step_cost(cand[t - 1, i], cand[t, k], limits[t], jumps[t], overspeed, weight)
    return table


@njit(cache=True)
def viterbi(node: np.ndarray, table: np.ndarray, has_before: bool) -> np.ndarray:
    """The cheapest path through ``node (L, K)`` (inf: not a node) with the step costs of
    :func:`step_table`. Ties go to the lower index."""
    L, K = node.shape
    cost = np.empty(K)
    new = np.empty(K)
    back = np.zeros((L, K), dtype=np.int64)
    for k in range(K):
        c = node[0, k]
        if has_before and c < np.inf:
            c += table[0, k, 0]
        cost[k] = c
    for t in range(1, L):
        for k in range(K):
            best, arg = np.inf, 0
            if node[t, k] < np.inf:
                for i in range(K):
                    if cost[i] < np.inf:
                        c = cost[i] + table[t, k, i]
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


@njit(cache=True)
def _swivel_of(S: np.ndarray, elbow: np.ndarray, wrist: np.ndarray) -> float:
    """The swivel [rad] of one ``elbow (3,)`` about the line from ``S`` to ``wrist (3,)``, operation for
    operation as :func:`kinretarget.ik.refine.swivel_angles` computes it with numpy (its ``einsum`` adds the
    three products as ``(x + z) + y``, measured): the offset tracks' swivel test gives the same answers."""
    v0, v1, v2 = wrist[0] - S[0], wrist[1] - S[1], wrist[2] - S[2]
    d = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if not d > 0.0:
        d = 1.0
    e1, e2 = circle_basis_one((v0 / d, v1 / d, v2 / d))
    r0, r1, r2 = elbow[0] - S[0], elbow[1] - S[1], elbow[2] - S[2]
    y = (r0 * e2[0] + r2 * e2[2]) + r1 * e2[1]
    x = (r0 * e1[0] + r2 * e1[2]) + r1 * e1[1]
    return math.atan2(y, x)


@njit(cache=True)
def offset_tracks(
    C: np.ndarray,
    S: np.ndarray,
    P: np.ndarray,
    ref: np.ndarray,
    offsets: np.ndarray,
    cap: float,
    q_before: np.ndarray,
    elbow_before: np.ndarray,
    options: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    cand: np.ndarray,
    psi: np.ndarray,
    inside: np.ndarray,
) -> None:
    """The candidate tracks of an offset arm over a window (refined numerically), into ``cand (L, >=M, 4)``,
    ``psi`` and ``inside (L, >=M)``: what :func:`spherical_tracks` does in closed form, each frame's ``M``
    tracks as :func:`kinretarget.ik.fast.refine_candidates` refines them from their previous poses (the
    same kernels in the same order, in one compiled call per window instead of ~20 numpy calls per frame);
    a track that leaves the joint limits ``lower``, ``upper (4,)`` [rad] (or whose refinement fails) stays
    where it was. ``options``: the refiner's (``DEFAULT_REFINER.options``)."""
    L, M = P.shape[0], offsets.shape[0]
    converged_below = max(options[REFINE_TOL], 1e-9)
    prev = np.empty((M, 4))
    elbow = np.empty((M, 3))
    for m in range(M):  # element-wise, as in viterbi
        for j in range(4):
            prev[m, j] = q_before[j]
        for j in range(3):
            elbow[m, j] = elbow_before[j]
    wrists = np.empty((M, 3))
    q = np.empty(4)
    W, E = np.empty(3), np.empty(3)
    JW, JE = np.empty((3, 4)), np.empty((3, 4))
    e1, e2 = np.empty(3), np.empty(3)
    for t in range(L):
        for m in range(M):
            wrists[m, 0], wrists[m, 1], wrists[m, 2] = P[t, 0], P[t, 1], P[t, 2]
        here = swivels(S, elbow, wrists)
        v0, v1, v2 = P[t, 0] - S[0], P[t, 1] - S[1], P[t, 2] - S[2]
        d = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        a, b = circle_basis_one((v0 / d, v1 / d, v2 / d))  # the target's swivel frame
        e1[0], e1[1], e1[2] = a
        e2[0], e2[1], e2[2] = b
        for m in range(M):
            w = (ref[t] + offsets[m] - here[m] + math.pi) % (2.0 * math.pi) - math.pi
            p = here[m] + min(max(w, -cap), cap)
            for j in range(4):
                q[j] = prev[m, j]
            refine_one(C, q, P[t], p, e1, e2, options)
            screw_one(C, q, W, E, JW, JE)
            dx, dy, dz = W[0] - P[t, 0], W[1] - P[t, 1], W[2] - P[t, 2]
            ok = math.sqrt(dx * dx + dy * dy + dz * dz) < converged_below
            for j in range(4):
                q[j] = wrap_one(q[j], lower[j], upper[j])[0]
                ok = ok and q[j] >= lower[j] - LIMIT_TOL and q[j] <= upper[j] + LIMIT_TOL
            ok = ok and abs((_swivel_of(S, E, W) - p + math.pi) % (2.0 * math.pi) - math.pi) < 1e-6
            for j in range(4):
                cand[t, m, j] = q[j]
            psi[t, m] = p
            inside[t, m] = ok
            if ok:
                for j in range(4):
                    prev[m, j] = q[j]
                for j in range(3):
                    elbow[m, j] = E[j]
