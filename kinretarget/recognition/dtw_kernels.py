"""The compiled kernels of the dynamic time warping (:mod:`kinretarget.recognition.dtw`, which defines
the costs, the recurrence, the band and the normalisation).

The online engine keeps, for every memorised behaviour, the last column ``D(i, ·)`` of length ``m`` (and
``K``) in one buffer over the whole repertoire (an offsets array marks each behaviour), and one compiled
kernel updates them all per frame in ``O(sum m)``: a vectorised pass for the local costs of the new frame
against the whole buffer (stored coordinate-major), the recurrence down each column in place (branch-free
selects), then a vectorised pass for the open end. About 7 ns per memorised element and frame on a 2-core
AMD EPYC (``benchmarks/bench_recognition.py``).

The kernels take the metric (``sq``: squared euclidean) and the normalisation (``by_lengths``) as flags,
the group weights as arrays (``wx`` of the observed frame, ``wy`` per memorised behaviour: each group
costs ``max(wx, wy)`` times its distance), and update the columns in place.
"""

from __future__ import annotations

import math

import numpy as np

from kinretarget.jit import njit

__all__ = ["frame_costs", "open_end", "pair_distance", "run_columns", "step_columns"]


@njit(cache=True, error_model="numpy")
def frame_costs(
    x: np.ndarray,
    cols: np.ndarray,
    offsets: np.ndarray,
    first: int,
    wx: np.ndarray,
    wy: np.ndarray,
    sq: bool,
    cost: np.ndarray,
) -> None:
    """Local costs of frame ``x (G, 3)`` against the rows of behaviours ``first..n-1`` of ``cols (3G, N)``.

    The cost of group ``g`` is weighted by ``max(wx[g], wy[b, g])`` for behaviour ``b``.
    """
    for b in range(first, offsets.shape[0] - 1):
        o = offsets[b]
        m = offsets[b + 1] - o
        # slices indexed from 0: numba then knows every index is non-negative, drops its wrap-around check
        # and vectorises the loops (twice as fast as indexing from the offset)
        out = cost[o : o + m]
        for r in range(m):
            out[r] = 0.0
        for g in range(x.shape[0]):
            w = max(wx[g], wy[b, g])
            x0 = x[g, 0]
            x1 = x[g, 1]
            x2 = x[g, 2]
            c0 = cols[3 * g, o : o + m]
            c1 = cols[3 * g + 1, o : o + m]
            c2 = cols[3 * g + 2, o : o + m]
            if sq:
                for r in range(m):
                    dx = x0 - c0[r]
                    dy = x1 - c1[r]
                    dz = x2 - c2[r]
                    out[r] += w * (dx * dx + dy * dy + dz * dz)
            else:
                for r in range(m):
                    dx = x0 - c0[r]
                    dy = x1 - c1[r]
                    dz = x2 - c2[r]
                    out[r] += w * math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True, error_model="numpy")
def open_end(Db: np.ndarray, Kb: np.ndarray, i: int, by_lengths: bool) -> float:
    """``min_j D(i, j) / K(i, j)``, or ``min_j D(i, j) / (i + j + 2)`` (``by_lengths``), over one column."""
    best = np.inf
    if by_lengths:
        for j in range(Db.shape[0]):
            best = min(best, Db[j] / (i + j + 2.0))  # inf outside the band
    else:
        for j in range(Db.shape[0]):
            best = min(best, Db[j] / Kb[j])  # inf / 0 = inf outside the band
    return best


@njit(cache=True, error_model="numpy")
def step_columns(
    x: np.ndarray,
    cols: np.ndarray,
    offsets: np.ndarray,
    widths: np.ndarray,
    first: int,
    i: int,
    wx: np.ndarray,
    wy: np.ndarray,
    sq: bool,
    by_lengths: bool,
    D: np.ndarray,
    K: np.ndarray,
    cost: np.ndarray,
    open_d: np.ndarray,
    full_d: np.ndarray,
    full_k: np.ndarray,
) -> None:
    """Advance the columns of behaviours ``first..n-1`` from observed frame ``i - 1`` to ``i`` (in place).

    ``open_d`` gets the open-end normalised distances: ``min_j D / K`` (path) or ``min_j D / (i + j + 2)``
    (``by_lengths``).
    """
    inf = np.inf
    frame_costs(x, cols, offsets, first, wx, wy, sq, cost)
    for b in range(first, offsets.shape[0] - 1):
        o = offsets[b]
        m = offsets[b + 1] - o
        w = widths[b]
        lo = 0
        hi = m - 1
        if w >= 0:
            lo = max(0, i - w)
            hi = min(m - 1, i + w)
        Db = D[o : o + m]
        Kb = K[o : o + m]
        cb = cost[o : o + m]
        if i == 0:
            acc = 0.0
            for j in range(m):
                if j <= hi:
                    acc += cb[j]
                    Db[j] = acc
                    Kb[j] = j + 1.0
                else:
                    Db[j] = inf
                    Kb[j] = 0.0
        else:
            diag_d = inf  # D(i-1, j-1)
            diag_k = 0.0
            left_d = inf  # D(i, j-1)
            left_k = 0.0
            for j in range(m):
                up_d = Db[j]  # D(i-1, j), about to be overwritten
                up_k = Kb[j]
                # selects, not branches: the winner is data-dependent and would mispredict
                t1 = up_d < diag_d
                p_d = up_d if t1 else diag_d
                p_k = up_k if t1 else diag_k
                t2 = left_d < p_d
                p_d = left_d if t2 else p_d
                p_k = left_k if t2 else p_k
                new_d = p_d + cb[j]
                new_k = p_k + 1.0
                if j < lo or j > hi:
                    new_d = inf
                    new_k = 0.0
                Db[j] = new_d
                Kb[j] = new_k
                diag_d = up_d
                diag_k = up_k
                left_d = new_d
                left_k = new_k
        # the open end in its own pass: inside the recurrence it would lengthen the dependency chain
        open_d[b] = open_end(Db, Kb, i, by_lengths)
        full_d[b] = Db[m - 1]
        full_k[b] = Kb[m - 1]


@njit(cache=True, error_model="numpy")
def run_columns(
    xs: np.ndarray,
    cols: np.ndarray,
    offsets: np.ndarray,
    widths: np.ndarray,
    first: int,
    wxs: np.ndarray,
    wy: np.ndarray,
    sq: bool,
    by_lengths: bool,
    D: np.ndarray,
    K: np.ndarray,
    cost: np.ndarray,
    open_trace: np.ndarray,
    full_d: np.ndarray,
    full_k: np.ndarray,
) -> None:
    """Feed all frames ``xs (T, G, 3)`` (weights ``wxs (T, G)``) from a fresh state; open ends into ``open_trace``."""
    for i in range(xs.shape[0]):
        step_columns(
            xs[i],
            cols,
            offsets,
            widths,
            first,
            i,
            wxs[i],
            wy,
            sq,
            by_lengths,
            D,
            K,
            cost,
            open_trace[i],
            full_d,
            full_k,
        )


@njit(cache=True)
def pair_distance(x: np.ndarray, y: np.ndarray, w: int, sq: bool) -> tuple[float, int]:
    """Offline full DTW of ``x (n, A, 3)`` against ``y (m, A, 3)`` by rows of ``x``: ``(D(n-1, m-1), K(n-1, m-1))``."""
    n = x.shape[0]
    m = y.shape[0]
    inf = np.inf
    prev_d = np.full(m, inf)
    prev_k = np.zeros(m, dtype=np.int64)
    cur_d = np.full(m, inf)
    cur_k = np.zeros(m, dtype=np.int64)
    for i in range(n):
        lo = 0
        hi = m - 1
        if w >= 0:
            lo = max(0, i - w)
            hi = min(m - 1, i + w)
        for j in range(m):
            cur_d[j] = inf
            cur_k[j] = 0
        for j in range(lo, hi + 1):
            c = 0.0
            for a in range(x.shape[1]):
                s2 = 0.0
                for k in range(3):
                    diff = x[i, a, k] - y[j, a, k]
                    s2 += diff * diff
                c += s2 if sq else math.sqrt(s2)
            if i == 0 and j == 0:
                cur_d[j] = c
                cur_k[j] = 1
                continue
            p_d = inf
            p_k = 0
            if i > 0 and j > 0:
                p_d = prev_d[j - 1]
                p_k = prev_k[j - 1]
            if i > 0 and prev_d[j] < p_d:
                p_d = prev_d[j]
                p_k = prev_k[j]
            if j > 0 and cur_d[j - 1] < p_d:
                p_d = cur_d[j - 1]
                p_k = cur_k[j - 1]
            if p_d < inf:
                cur_d[j] = p_d + c
                cur_k[j] = p_k + 1
        prev_d, cur_d = cur_d, prev_d
        prev_k, cur_k = cur_k, prev_k
    return prev_d[m - 1], prev_k[m - 1]
