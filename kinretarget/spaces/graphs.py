"""What a gestural language learns between its primitives: the links of compound spaces (:class:`Links`)
and the transition graphs of the strokes' order (:class:`TransitionGraph`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from kinretarget.spaces.segment import Strokes
    from kinretarget.spaces.spaces import SpaceHierarchy

__all__ = ["Links", "TransitionGraph", "UniqueRows", "link_spaces", "transition_graphs", "unique_rows"]


@dataclass(frozen=True, eq=False)
class Links:
    """The linked primitives ⟨P_j, P_k⟩ of one compound space (§3.4.4), one row per distinct pair.

    Attributes:
        space: the compound space's index; ``halves``: the indices of its two sub-spaces.
        left: ``(L,)`` node in the first half's forest; ``right``: in the second half's.
        count: ``(L,)`` strokes that made each link.
    """

    space: int
    halves: tuple[int, int]
    left: np.ndarray
    right: np.ndarray
    count: np.ndarray

    def __len__(self) -> int:
        return int(self.left.shape[0])


@dataclass(frozen=True, eq=False)
class TransitionGraph:
    """The weighted transition graph Λ of one space (Fig. 3-9): primitive -> following primitive.

    Attributes:
        space: the space's index.
        source: ``(E,)`` node of the first stroke of each edge; ``target``: of the next one.
        count: ``(E,)`` how many continuous pairs of strokes gave the edge.
    """

    space: int
    source: np.ndarray
    target: np.ndarray
    count: np.ndarray

    def __len__(self) -> int:
        return int(self.source.shape[0])

    @property
    def nodes(self) -> np.ndarray:
        """The primitives on the graph, sorted."""
        return np.union1d(self.source, self.target)

    @property
    def probability(self) -> np.ndarray:
        """``(E,)`` count / (total count out of the edge's source): each node's out-weights sum to 1."""
        if not len(self):
            return np.zeros(0)
        _, inv = np.unique(self.source, return_inverse=True)
        out: np.ndarray = self.count / np.bincount(inv, weights=self.count)[inv]
        return out

    @property
    def thesis_weight(self) -> np.ndarray:
        """``(E,)`` count / number of edges, Fig. 3-9 step (b)."""
        return self.count / max(len(self), 1)

    def successors(self, node: int) -> tuple[np.ndarray, np.ndarray]:
        """The primitives that follow ``node`` and their probabilities (most likely first)."""
        rows = np.flatnonzero(self.source == node)
        p = self.probability[rows]
        order = np.argsort(-p, kind="stable")
        return self.target[rows][order], p[order]

    def matrix(self) -> tuple[np.ndarray, np.ndarray]:
        """``(nodes (n,), P (n, n))``: the row-stochastic matrix over :attr:`nodes` (zero rows for sinks)."""
        nodes = self.nodes
        P = np.zeros((nodes.size, nodes.size))
        np.add.at(P, (np.searchsorted(nodes, self.source), np.searchsorted(nodes, self.target)), self.probability)
        return nodes, P


class UniqueRows(NamedTuple):
    """What :func:`unique_rows` returns."""

    rows: np.ndarray
    """The distinct rows, sorted ``(U, D)``."""
    inverse: np.ndarray
    """The distinct row of each input row ``(N,)``."""
    counts: np.ndarray
    """How often each distinct row occurs ``(U,)``."""


def unique_rows(rows: np.ndarray) -> UniqueRows:
    """Distinct rows (sorted), the row of each input and the counts."""
    if not rows.shape[0]:
        return UniqueRows(rows.reshape(0, rows.shape[1]), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    uniq, inv, count = np.unique(rows, axis=0, return_inverse=True, return_counts=True)
    return UniqueRows(uniq, np.asarray(inv, dtype=np.int64).reshape(-1), count.astype(np.int64))


def link_spaces(hierarchy: SpaceHierarchy, assignment: np.ndarray) -> tuple[tuple[Links | None, ...], np.ndarray]:
    """The links of every space (None for single joints) and each stroke's link ``(N, S)`` (-1: none).

    Args:
        hierarchy: the kinematic spaces.
        assignment: ``(N, S)`` each stroke's primitive (node) in each space.
    """
    links: list[Links | None] = []
    link_of = np.full(assignment.shape, -1, dtype=np.int64)
    for s in hierarchy:
        if s.children is None:
            links.append(None)
            continue
        a, b = s.children
        uniq, inv, count = unique_rows(assignment[:, [a, b]])
        links.append(Links(s.index, (a, b), uniq[:, 0].copy(), uniq[:, 1].copy(), count))
        link_of[:, s.index] = inv
    return tuple(links), link_of


def transition_graphs(
    hierarchy: SpaceHierarchy, assignment: np.ndarray, strokes: Strokes
) -> tuple[TransitionGraph, ...]:
    """The transition graph of every space: an edge per continuous pair of strokes, counted (Fig. 3-9)."""
    pairs = strokes.pairs()
    graphs = []
    for s in hierarchy:
        rows = np.stack([assignment[pairs[:, 0], s.index], assignment[pairs[:, 1], s.index]], axis=1)
        uniq, _, count = unique_rows(rows)
        graphs.append(TransitionGraph(s.index, uniq[:, 0].copy(), uniq[:, 1].copy(), count))
    return tuple(graphs)
