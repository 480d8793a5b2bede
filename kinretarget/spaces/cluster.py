"""Primitives: the clusterers that build the cluster trees of one kinematic space (004 §3.4.3, Fig. 3-6).

Two clusterers build a :class:`~kinretarget.spaces.forest.Forest` (the trees and their lookup, Fig. 3-8),
with one interface (``cluster(X, threshold) -> Forest``):

- :class:`NearestPairs`, Fig. 3-6: passes over the nodes Ψ; in each pass every node still in Ψ, in
  order, finds its nearest node still in Ψ and, when they are closer than ε̂, both leave Ψ and their
  average joins it after the pass; until a pass merges nothing. Node = (a + b) / 2.

  *Guarantee*: the two children of every node are less than ε̂ apart, so each child is within ε̂/2 of
  its parent and every leaf is within k · ε̂/2 of its ancestor k levels up; two nodes of a tree of height
  l are within l · ε̂ (the thesis's bound); and the roots are pairwise at least ε̂ apart (the last pass
  found no pair to merge).

  *Speed*: each pass asks a KD-tree (``scipy.spatial.cKDTree``) for the ``neighbours`` nearest
  nodes within ε̂ instead of scanning Ψ (equal vectors share one KD-tree point; a node whose listed
  candidates were all merged earlier in the pass scans the rest). After the first pass only the new
  nodes and the old ones within ε̂ of a new node can merge (the others are pairwise at least ε̂ apart,
  see the code), so later passes touch only those. The greedy pass is compiled (numba). The result is
  the same node for node as the plain O(N²)-per-pass loop.
- :class:`Upgma`, eq. 2.6: average-linkage agglomeration (``scipy.cluster.hierarchy.linkage(method=
  "average")``), keeping the merges whose average leaf-to-leaf distance is below ε̂. Node = the mean of
  its leaves (the size-weighted mean of its children). *Guarantee*: the mean distance between the leaves
  of two merged children is below ε̂, hence so is the distance between their means; every leaf is within
  k · ε̂ of its ancestor k levels up; the leaves of two different trees are at least ε̂ apart on average.
  Memory O(N²): at most ``max_points`` vectors.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from scipy.cluster.hierarchy import linkage
from scipy.spatial import cKDTree

from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.jit import njit
from kinretarget.spaces.forest import Forest, node_values, non_negative, pair_mean

__all__ = ["CLUSTERERS", "Clusterer", "Forest", "NearestPairs", "Upgma", "clusterer_from_dict", "node_values"]

_SLACK = 1e-7  # relative widening of KD-tree radius queries: their rounding must never lose a candidate


def _check_data(X: np.ndarray, threshold: float) -> tuple[np.ndarray, float]:
    A = np.asarray(X, dtype=float)
    if A.ndim != 2 or A.shape[1] < 1:
        raise InvalidInputError(f"clustering needs data of shape (N, d) with d >= 1, got {A.shape}")
    if not np.isfinite(A).all():
        raise InvalidInputError("clustering data contain NaN or infinite values")
    return np.ascontiguousarray(A), non_negative(threshold, "the clustering threshold")


@njit(cache=True)
def _lowest_alive(
    g: int, skip: int, gptr: np.ndarray, gstart: np.ndarray, members: np.ndarray, alive: np.ndarray
) -> int:
    """The lowest alive member of group ``g`` other than ``skip``, or -1 (advances the group's cursor)."""
    p = gptr[g]
    end = gstart[g + 1]
    while p < end and not alive[members[p]]:
        p += 1
    gptr[g] = p
    while p < end:
        m = members[p]
        if alive[m] and m != skip:
            return m
        p += 1
    return -1


@njit(cache=True)
def _pass(  # noqa: C901 (a numba kernel: one merge pass without calls back into Python)
    U: np.ndarray,
    group: np.ndarray,
    gstart: np.ndarray,
    members: np.ndarray,
    gidx: np.ndarray,
    threshold: float,
) -> np.ndarray:
    """One Fig. 3-6 pass over the active nodes, whose distinct values are the rows of ``U (G, d)``.

    Node ``a`` (in order) has the value ``U[group[a]]``; group ``g`` holds nodes
    ``members[gstart[g]:gstart[g + 1]]`` (increasing); ``gidx (G, k)`` lists each group's KD-tree
    neighbour groups within the threshold, nearest first, ``G`` past the last. Each alive node takes its
    nearest alive node (the lowest index on a tie: a twin of the same value if one is alive) and both merge
    when they are closer than ``threshold``. Returns the merged pairs ``(m, 2)`` in merge order.
    """
    A = group.shape[0]
    G, k = gidx.shape
    d = U.shape[1]
    alive = np.ones(A, dtype=np.bool_)
    gptr = gstart[:-1].copy()
    pairs = np.empty((A // 2, 2), dtype=np.int64)
    n = 0
    for a in range(A):
        if not alive[a]:
            continue
        g = group[a]
        best = _lowest_alive(g, a, gptr, gstart, members, alive)
        if best >= 0:
            best_d = 0.0
        else:
            best_d = np.inf
            seen = 0
            for c in range(k):
                h = gidx[g, c]
                if h >= G:
                    break
                seen += 1
                if h == g:
                    continue
                m = _lowest_alive(h, -1, gptr, gstart, members, alive)
                if m < 0:
                    continue
                s = 0.0
                for j in range(d):
                    t = U[g, j] - U[h, j]
                    s += t * t
                dh = np.sqrt(s)
                if dh < best_d or (dh == best_d and m < best):
                    best, best_d = m, dh
            if best < 0 and seen == k:
                # every listed group is used up; more may lie beyond the list: scan them all (rare)
                for h in range(G):
                    if h == g:
                        continue
                    s = 0.0
                    for j in range(d):
                        t = U[g, j] - U[h, j]
                        s += t * t
                    dh = np.sqrt(s)
                    if dh < threshold and dh <= best_d:
                        m = _lowest_alive(h, -1, gptr, gstart, members, alive)
                        if m >= 0 and (dh < best_d or m < best):
                            best, best_d = m, dh
        if best >= 0 and best_d < threshold:
            alive[a] = False
            alive[best] = False
            pairs[n, 0] = a
            pairs[n, 1] = best
            n += 1
    return pairs[:n]


@runtime_checkable
class Clusterer(Protocol):
    """Anything that turns data ``(N, d)`` and a threshold ε̂ into a :class:`Forest`."""

    name: ClassVar[str]
    weighted: ClassVar[bool]  # node = size-weighted mean of its children (else their plain average)

    def cluster(self, X: np.ndarray, threshold: float) -> Forest:
        """The forest of ``X`` at effective threshold ``threshold``."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """The parameters, with ``"method": name``."""
        ...


@dataclass(frozen=True)
class NearestPairs:
    """Fig. 3-6: repeated passes merging each node with its nearest neighbour closer than ε̂.

    Attributes:
        neighbours: KD-tree candidates asked per node and pass (more only costs time; the result does
            not depend on it).
    """

    neighbours: int = 16
    name: ClassVar[str] = "nearest-pairs"
    weighted: ClassVar[bool] = False

    def __post_init__(self) -> None:
        if isinstance(self.neighbours, bool) or not isinstance(self.neighbours, int) or self.neighbours < 2:
            raise InvalidInputError(f"neighbours must be an integer >= 2, got {self.neighbours!r}")

    def to_dict(self) -> dict[str, Any]:
        """The parameters, with ``"method": name``."""
        return {"method": self.name, **asdict(self)}

    def cluster(self, X: np.ndarray, threshold: float) -> Forest:
        """The forest of ``X (N, d)`` at ε̂ = ``threshold`` (see the module docstring).

        Raises:
            InvalidInputError: data of the wrong shape or with NaN, a negative threshold.
        """
        data, thr = _check_data(X, threshold)
        N = data.shape[0]
        V = np.empty((max(2 * N - 1, N), data.shape[1]))
        V[:N] = data
        merges: list[np.ndarray] = []
        n_nodes = N
        psi = np.arange(N, dtype=np.int64)  # Ψ, in its order: always increasing node ids
        first_new = 0  # nodes >= first_new were made by the last pass (all of them before the first)
        bound = thr * (1.0 + _SLACK)
        while psi.size > 1 and thr > 0.0:
            new = psi[psi >= first_new]
            old = psi[psi < first_new]
            if old.size:
                # old nodes are pairwise >= thr apart (each found nothing closer when its turn came, and
                # the others stayed), so only the new nodes and the old ones near them can merge now
                gap, _ = cKDTree(V[new]).query(V[old], k=1, distance_upper_bound=bound)
                active = np.concatenate([old[np.isfinite(gap)], new])
                active.sort()
            else:
                active = new
            A = active.size
            if A < 2:
                break
            # twins (equal vectors) share one KD-tree point: a data set with many repeats stays fast
            U, group = np.unique(V[active], axis=0, return_inverse=True)
            group = np.asarray(group, dtype=np.int64).reshape(-1)
            order = np.argsort(group, kind="stable")  # members of each group, increasing
            gstart = np.concatenate([[0], np.cumsum(np.bincount(group, minlength=U.shape[0]))]).astype(np.int64)
            k = min(self.neighbours, U.shape[0])
            _, gidx = cKDTree(U).query(U, k=k, distance_upper_bound=bound)
            gidx = np.asarray(gidx, dtype=np.int64).reshape(U.shape[0], k)
            pairs = _pass(U, group, gstart, order.astype(np.int64), gidx, thr)
            m = pairs.shape[0]
            if m == 0:
                break
            made = active[pairs]  # (m, 2) node ids, in merge order
            ids = np.arange(n_nodes, n_nodes + m)
            V[ids] = pair_mean(V[made[:, 0]], V[made[:, 1]])
            merges.append(made)
            gone = np.zeros(n_nodes, dtype=bool)
            gone[made.ravel()] = True
            psi = np.concatenate([psi[~gone[psi]], ids])
            first_new = n_nodes
            n_nodes += m
        all_merges = np.concatenate(merges) if merges else np.zeros((0, 2), dtype=np.int64)
        forest = Forest.from_merges(data, all_merges, thr, self.name, weighted=False)
        return forest


@dataclass(frozen=True)
class Upgma:
    """UPGMA (004 eq. 2.6) through ``scipy.cluster.hierarchy.linkage(method="average")``, cut at ε̂.

    Attributes:
        max_points: refuse more vectors than this (the pairwise distances take N²/2 numbers).
    """

    max_points: int = 20_000
    name: ClassVar[str] = "upgma"
    weighted: ClassVar[bool] = True

    def __post_init__(self) -> None:
        if isinstance(self.max_points, bool) or not isinstance(self.max_points, int) or self.max_points < 2:
            raise InvalidInputError(f"max_points must be an integer >= 2, got {self.max_points!r}")

    def to_dict(self) -> dict[str, Any]:
        """The parameters, with ``"method": name``."""
        return {"method": self.name, **asdict(self)}

    def cluster(self, X: np.ndarray, threshold: float) -> Forest:
        """The forest of the UPGMA merges of ``X (N, d)`` whose average distance is below ``threshold``.

        Raises:
            InvalidInputError: bad data or threshold, more than ``max_points`` vectors.
        """
        data, thr = _check_data(X, threshold)
        N = data.shape[0]
        if self.max_points < N:
            raise InvalidInputError(
                f"UPGMA on {N} vectors needs {N * (N - 1) // 2 * 8 / 1e9:.1f} GB of pairwise distances; at most "
                f"max_points={self.max_points} are allowed. Use NearestPairs (KD-tree based) for large data"
            )
        merges = np.zeros((0, 2), dtype=np.int64)
        if N >= 2:
            Z = linkage(data, method="average", metric="euclidean")
            # average linkage has no inversions: the merges below the threshold are a prefix of Z
            keep = int(np.searchsorted(Z[:, 2], thr, side="left"))
            merges = Z[:keep, :2].astype(np.int64)
        return Forest.from_merges(data, merges, thr, self.name, weighted=True)


CLUSTERERS: dict[str, type[NearestPairs] | type[Upgma]] = {NearestPairs.name: NearestPairs, Upgma.name: Upgma}


def clusterer_from_dict(d: dict[str, Any]) -> Clusterer:
    """The clusterer that ``to_dict`` described.

    Raises:
        UnknownNameError: an unknown ``method``.
        InvalidInputError: wrong parameters.
    """
    params = dict(d)
    method = params.pop("method", None)
    if method not in CLUSTERERS:
        raise UnknownNameError("clustering method", str(method), CLUSTERERS)
    try:
        return CLUSTERERS[method](**params)
    except TypeError as exc:
        raise InvalidInputError(f"bad parameters for clustering method {method!r}: {exc}") from exc
