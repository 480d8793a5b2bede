"""The cluster trees of one kinematic space (004 §3.4.3) and their lookup (Fig. 3-8): :class:`Forest`.

A :class:`Forest` holds the trees Γ = {T₁, ..., T_q} of a space: nodes ``0..N-1`` are the leaves (the
data's vectors, in data order), nodes ``N, N+1, ...`` the merges in the order they were made; a node's
value is the mean of its two children (the clusterers that build one: :mod:`kinretarget.spaces.cluster`).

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

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from kinretarget.errors import InvalidInputError
from kinretarget.jit import njit

__all__ = ["Forest", "node_values", "non_negative", "pair_mean"]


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
            V[rows] = pair_mean(V[a], V[b])
    return V


def pair_mean(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(a + b) / 2``, the node value of Fig. 3-6 (one expression for the build and the file: bit-identical)."""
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
        self.check_node(node)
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
        self.check_node(node)
        out = [int(node)]
        while self.parent[out[-1]] >= 0:
            out.append(int(self.parent[out[-1]]))
        return np.array(out, dtype=np.int64)

    def check_node(self, node: int) -> None:
        """Raise InvalidInputError unless ``node`` is an integer node index of this forest."""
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
        zh = non_negative(zeta_hat, "zeta_hat")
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
        zh = non_negative(zeta_hat, "zeta_hat")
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


def non_negative(value: object, what: str) -> float:
    """``value`` as a float if it is a finite number >= 0 (a threshold); else InvalidInputError naming ``what``."""
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what} must be a non-negative number, got {value!r}") from exc
    if not (np.isfinite(v) and v >= 0.0):
        raise InvalidInputError(f"{what} must be a non-negative finite number, got {value!r}")
    return v
