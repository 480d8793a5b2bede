"""Primitives: the binary cluster trees of one kinematic space (004 §3.4.3, Fig. 3-6, Fig. 3-8).

A :class:`Forest` holds the trees Γ = {T₁, ..., T_q} of a space: nodes ``0..N-1`` are the leaves (the
data's vectors, in data order), nodes ``N, N+1, ...`` the merges in the order they were made; a node's
value is the mean of its two children. Two clusterers build one, with one interface
(``cluster(X, threshold) -> Forest``):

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

**Lookup** (Fig. 3-8, :meth:`Forest.search`): start with the roots; take the nearest; stop when it is
closer than ζ̂ or a leaf, else continue among its two children. It is a greedy descent, not an exhaustive
search: the node it returns is within ζ̂ of the query or is a leaf, and its distance is at most
max(ζ̂, D* + (h + h*) · ε̂/2) for NearestPairs trees (D*: the distance to the nearest node of all trees;
h, h*: the heights of the chosen tree and of the tree holding that nearest node; for UPGMA trees
max(ζ̂, D* + (h + h*) · ε̂)). :meth:`Forest.path_search` is the lookup of a vector that *is* a leaf: the
top-most node on that leaf's own root-to-leaf path within ζ̂, which is what Fig. 3-8 returns whenever its
descent follows that path.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import cached_property
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from scipy.cluster.hierarchy import linkage
from scipy.spatial import cKDTree

from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.jit import njit

__all__ = ["CLUSTERERS", "Clusterer", "Forest", "NearestPairs", "Upgma", "clusterer_from_dict", "node_values"]

_SLACK = 1e-7  # relative widening of KD-tree radius queries: their rounding must never lose a candidate


@njit(cache=True)
def _structure(children: np.ndarray, n_leaves: int) -> tuple[np.ndarray, ...]:
    """Parent, leaf count, height, depth, leaf order and leaf span of every node of a forest."""
    n = children.shape[0]
    parent = np.full(n, -1, dtype=np.int64)
    size = np.ones(n, dtype=np.int64)
    height = np.zeros(n, dtype=np.int64)
    for q in range(n_leaves, n):
        a, b = children[q, 0], children[q, 1]
        parent[a] = q
        parent[b] = q
        size[q] = size[a] + size[b]
        height[q] = 1 + max(height[a], height[b])
    depth = np.zeros(n, dtype=np.int64)
    for q in range(n - 1, -1, -1):  # parents come after their children
        if parent[q] >= 0:
            depth[q] = depth[parent[q]] + 1
    # leaves in depth-first order, so that every node's leaves are one contiguous span of ``order``
    order = np.empty(n_leaves, dtype=np.int64)
    span = np.zeros((n, 2), dtype=np.int64)
    stack = np.empty(n + 1, dtype=np.int64)
    pos = 0
    for r in range(n):
        if parent[r] >= 0:
            continue
        top = 0
        stack[0] = r
        while top >= 0:
            q = stack[top]
            top -= 1
            if q < n_leaves:
                span[q, 0] = pos
                span[q, 1] = pos + 1
                order[pos] = q
                pos += 1
            else:
                span[q, 0] = pos
                top += 1
                stack[top] = children[q, 1]
                top += 1
                stack[top] = children[q, 0]
    for q in range(n_leaves, n):
        span[q, 1] = span[q, 0] + size[q]
    return parent, size, height, depth, order, span


def node_values(leaves: np.ndarray, children: np.ndarray, weighted: bool) -> np.ndarray:
    """All node values ``(n_nodes, d)``: the leaves, then each merge the mean of its children.

    ``weighted``: the size-weighted mean (UPGMA: the mean of its leaves); else (a + b) / 2 (Fig. 3-6).
    The same operations in the same order every time: values recomputed from a file are bit-identical.
    """
    N = leaves.shape[0]
    n = children.shape[0]
    V = np.empty((n, leaves.shape[1]))
    V[:N] = leaves
    if n == N:
        return V
    _, size, height, _, _, _ = _structure(children, N)
    # a merge's height exceeds its children's: by increasing height, children are always ready
    for g in range(1, int(height.max()) + 1):
        rows = np.flatnonzero(height == g)
        a, b = children[rows, 0], children[rows, 1]
        if weighted:
            sa, sb = size[a][:, None].astype(float), size[b][:, None].astype(float)
            V[rows] = (sa * V[a] + sb * V[b]) / (sa + sb)
        else:
            V[rows] = _pair_mean(V[a], V[b])
    return V


def _pair_mean(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out: np.ndarray = 0.5 * (a + b)
    return out


@dataclass(frozen=True, eq=False)
class Forest:
    """The cluster trees of one kinematic space.

    Attributes:
        values: ``(n_nodes, d)`` node vectors: leaves ``0..N-1`` first (the data, in order), then the merges.
        children: ``(n_nodes, 2)`` the two children of each merge; ``-1`` for leaves.
        threshold: the effective clustering threshold ε̂ it was built with.
        method: the clusterer's name.
        n_leaves: N.
    """

    values: np.ndarray
    children: np.ndarray
    threshold: float
    method: str
    n_leaves: int

    def __post_init__(self) -> None:
        V = np.asarray(self.values, dtype=float)
        C = np.asarray(self.children, dtype=np.int64)
        N = int(self.n_leaves)
        if V.ndim != 2 or C.shape != (V.shape[0], 2) or not 0 <= N <= V.shape[0]:
            raise InvalidInputError(
                f"a forest needs values (n, d), children (n, 2), n_leaves <= n; got {V.shape}, {C.shape}, {N}"
            )
        if N and ((C[:N] != -1).any() or (C[N:] < 0).any() or (C[N:] >= np.arange(N, V.shape[0])[:, None]).any()):
            raise InvalidInputError("forest children must be -1 for leaves and earlier nodes for merges")
        if C.shape[0] > N and np.bincount(C[N:].ravel(), minlength=V.shape[0]).max() > 1:
            raise InvalidInputError("forest: a node is the child of two merges")
        for a in (V, C):
            a.setflags(write=False)
        object.__setattr__(self, "values", V)
        object.__setattr__(self, "children", C)
        object.__setattr__(self, "n_leaves", N)
        object.__setattr__(self, "threshold", float(self.threshold))

    @classmethod
    def from_merges(
        cls, leaves: np.ndarray, merges: np.ndarray, threshold: float, method: str, weighted: bool
    ) -> Forest:
        """A forest from its leaves ``(N, d)`` and merges ``(M, 2)`` (node ``N + m`` joins ``merges[m]``)."""
        X = np.asarray(leaves, dtype=float)
        m = np.asarray(merges, dtype=np.int64).reshape(-1, 2)
        children = np.concatenate([np.full((X.shape[0], 2), -1, dtype=np.int64), m])
        return cls(node_values(X, children, weighted), children, threshold, method, X.shape[0])

    # -- structure ------------------------------------------------------------------------------------
    @cached_property
    def _arrays(self) -> tuple[np.ndarray, ...]:
        out = _structure(self.children, self.n_leaves)
        for a in out:
            a.setflags(write=False)
        return out

    @property
    def n_nodes(self) -> int:
        """Leaves and merges."""
        return int(self.values.shape[0])

    @property
    def dimension(self) -> int:
        """d."""
        return int(self.values.shape[1])

    @property
    def parent(self) -> np.ndarray:
        """``(n_nodes,)`` parent of each node, ``-1`` for roots."""
        return self._arrays[0]

    @property
    def size(self) -> np.ndarray:
        """``(n_nodes,)`` number of leaves under each node (1 for a leaf)."""
        return self._arrays[1]

    @property
    def height(self) -> np.ndarray:
        """``(n_nodes,)`` edges down to the deepest leaf under each node (0 for a leaf)."""
        return self._arrays[2]

    @property
    def depth(self) -> np.ndarray:
        """``(n_nodes,)`` edges up to each node's root (0 for a root)."""
        return self._arrays[3]

    @cached_property
    def roots(self) -> np.ndarray:
        """The roots (the canonical primitives), in node order."""
        r = np.flatnonzero(self.parent < 0)
        r.setflags(write=False)
        return r

    def is_leaf(self, nodes: np.ndarray | int) -> np.ndarray:
        """True for leaves."""
        return np.asarray(nodes) < self.n_leaves

    def leaves(self, node: int) -> np.ndarray:
        """The leaves under ``node``, in depth-first order (the data indices of its members)."""
        self._check_node(node)
        order, span = self._arrays[4], self._arrays[5]
        out: np.ndarray = order[span[node, 0] : span[node, 1]]
        return out

    def contains(self, node: np.ndarray | int, leaf: np.ndarray | int) -> np.ndarray:
        """Whether ``leaf`` is under ``node`` (element-wise; a leaf is under itself)."""
        span = self._arrays[5]
        pos = span[np.asarray(leaf), 0]
        n = np.asarray(node)
        out: np.ndarray = (span[n, 0] <= pos) & (pos < span[n, 1])
        return out

    def ancestors(self, node: int) -> np.ndarray:
        """``node`` and its ancestors, up to its root."""
        self._check_node(node)
        out = [int(node)]
        while self.parent[out[-1]] >= 0:
            out.append(int(self.parent[out[-1]]))
        return np.array(out, dtype=np.int64)

    def _check_node(self, node: int) -> None:
        if isinstance(node, bool) or not isinstance(node, (int, np.integer)) or not 0 <= int(node) < self.n_nodes:
            raise InvalidInputError(f"node must be an integer in 0..{self.n_nodes - 1}, got {node!r}")

    # -- lookup ---------------------------------------------------------------------------------------
    @cached_property
    def _root_tree(self) -> cKDTree:
        return cKDTree(self.values[self.roots])

    def _queries(self, X: np.ndarray) -> np.ndarray:
        Q = np.asarray(X, dtype=float)
        single = Q.ndim == 1
        Q = Q.reshape(1, -1) if single else Q
        if Q.ndim != 2 or Q.shape[1] != self.dimension:
            raise InvalidInputError(f"queries must have shape (Q, {self.dimension}) for this space, got {np.shape(X)}")
        if not np.isfinite(Q).all():
            raise InvalidInputError("queries contain NaN or infinite values")
        return Q

    def search(self, X: np.ndarray, zeta_hat: float) -> tuple[np.ndarray, np.ndarray]:
        """Fig. 3-8 for each query: nearest root, then down to the nearer child until within ζ̂ or a leaf.

        Args:
            X: ``(Q, d)`` queries (encoded trajectories of this space).
            zeta_hat: the effective reconstruction threshold ζ̂ (``ζ · d``).

        Returns:
            The primitive ``(Q,)`` (node) of each query and its distance ``(Q,)``.
        """
        Q = self._queries(X)
        zh = _non_negative(zeta_hat, "zeta_hat")
        if self.n_nodes == 0:
            raise InvalidInputError("cannot search an empty forest")
        dist, k = self._root_tree.query(Q)
        node = self.roots[np.asarray(k, dtype=np.int64)]
        dist = np.asarray(dist, dtype=float)
        while True:
            go = ~(dist < zh) & (node >= self.n_leaves)
            if not go.any():
                break
            rows = np.flatnonzero(go)
            kids = self.children[node[rows]]  # (G, 2)
            d = np.linalg.norm(self.values[kids] - Q[rows, None, :], axis=2)
            pick = np.argmin(d, axis=1)  # the first child on a tie
            node[rows] = kids[np.arange(rows.size), pick]
            dist[rows] = d[np.arange(rows.size), pick]
        return node, dist

    def path_search(self, leaves: np.ndarray, zeta_hat: float) -> np.ndarray:
        """For each leaf, the top-most node on its root-to-leaf path within ζ̂ of it (the leaf if none).

        Args:
            leaves: ``(Q,)`` leaf indices.
            zeta_hat: ζ̂.
        """
        zh = _non_negative(zeta_hat, "zeta_hat")
        lv = np.asarray(leaves, dtype=np.int64).reshape(-1)
        if lv.size and (lv.min() < 0 or lv.max() >= self.n_leaves):
            raise InvalidInputError(f"leaves must be in 0..{self.n_leaves - 1}")
        best = lv.copy()
        cur = lv.copy()
        x = self.values[lv]
        alive = np.ones(lv.size, dtype=bool)
        while True:
            # climb one level everywhere; a node within zeta_hat replaces the best so far (higher wins)
            up = self.parent[cur]
            alive &= up >= 0
            if not alive.any():
                break
            rows = np.flatnonzero(alive)
            cur[rows] = up[rows]
            near = np.linalg.norm(self.values[cur[rows]] - x[rows], axis=1) < zh
            best[rows[near]] = cur[rows[near]]
        return best


def _non_negative(value: object, what: str) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what} must be a non-negative number, got {value!r}") from exc
    if not (np.isfinite(v) and v >= 0.0):
        raise InvalidInputError(f"{what} must be a non-negative finite number, got {value!r}")
    return v


def _check_data(X: np.ndarray, threshold: float) -> tuple[np.ndarray, float]:
    A = np.asarray(X, dtype=float)
    if A.ndim != 2 or A.shape[1] < 1:
        raise InvalidInputError(f"clustering needs data of shape (N, d) with d >= 1, got {A.shape}")
    if not np.isfinite(A).all():
        raise InvalidInputError("clustering data contain NaN or infinite values")
    return np.ascontiguousarray(A), _non_negative(threshold, "the clustering threshold")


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
            V[ids] = _pair_mean(V[made[:, 0]], V[made[:, 1]])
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
