"""Activation of primitives for the feature search (004 §3.4.7, §4.3): by the state or by the transition
graph, trickling up the trees and across the links; the candidates a search ranks, and its parameters.

See :mod:`kinretarget.spaces.search` for the method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING, Literal, NamedTuple, get_args

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.options import SIDES, Side, choice
from kinretarget.spaces._kernels import mark_active, project_candidates
from kinretarget.spaces.chains import SideChain
from kinretarget.spaces.encode import decode, spline_range
from kinretarget.spaces.language import LIMIT_TOL, GesturalLanguage

if TYPE_CHECKING:
    from kinretarget.robots import Robot

__all__ = [
    "SOURCES",
    "ActivationSource",
    "Candidates",
    "Projected",
    "SearchParams",
    "SpaceCandidates",
    "activate",
    "projected",
]

#: What activates a primitive: the state (strokes starting near it), or the transition graph (the
#: successors of the state-activated primitives).
ActivationSource = Literal["state", "transitions"]
SOURCES: tuple[ActivationSource, ...] = get_args(ActivationSource)


@dataclass(frozen=True)
class SearchParams:
    """How the feature search activates, limits and ranks primitives (004 §3.4.7, §4.3).

    Attributes:
        activation: a stroke activates its primitives when its start is within this RMS distance over the
            space's joints of the current state [rad] (004 §5.4.1 found it had to be high).
        source: ``"state"`` (activation by the state) or ``"transitions"`` (the transition-graph
            successors of the state-activated primitives).
        spaces: names of the spaces searched; None: the whole chain and its two halves.
        sides: the arms used (a language learnt on one arm also drives the other).
        bias: larger-space bias; score = F · (1 + bias · (1 − J_s / J)).
        min_extent: α filter: projected paths whose largest distance from their mean is below this are
            dropped [m] (α ≤ 1 / min_extent).
        n_samples: samples of the time-normalised curves.
        max_candidates: per space and side, at most this many primitives (the nearest starts first).
        links: also search the links of compound spaces (new combinations of their halves' primitives).

    Raises:
        InvalidInputError: a negative or non-finite number, too few samples or candidates, no sides.
        UnknownNameError: an unknown source or side (the message lists the valid ones).
    """

    activation: float = 0.6
    source: ActivationSource = "state"
    spaces: tuple[str, ...] | None = None
    sides: tuple[Side, ...] = ("right", "left")
    bias: float = 0.25
    min_extent: float = 0.03
    n_samples: int = 32
    max_candidates: int = 1500
    links: bool = True

    def __post_init__(self) -> None:
        for name in ("activation", "bias", "min_extent"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise InvalidInputError(f"{name} must be a non-negative finite number, got {v!r}")
        choice("activation source", self.source, SOURCES)
        for name, lo in (("n_samples", 4), ("max_candidates", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise InvalidInputError(f"{name} must be an integer >= {lo}, got {v!r}")
        if isinstance(self.sides, str) or not self.sides:
            raise InvalidInputError(f"sides must be a non-empty tuple of {SIDES}, got {self.sides!r}")
        for side in self.sides:
            choice("side", side, SIDES, hint="SearchParams.sides")


def _starts(values: np.ndarray, n_via: int) -> np.ndarray:
    return values[:, ::n_via]  # via point 0 of every joint (joint-major blocks)


def _state_mask(language: GesturalLanguage, space: int, theta: np.ndarray, activation: float) -> np.ndarray:
    """``(n_nodes,)`` the state-activated primitives of a space and their ancestors, as a mask."""
    s = language.hierarchy[space]
    f = language.forests[s.index]
    mark = np.zeros(f.n_nodes, dtype=np.bool_)
    th = np.ascontiguousarray(theta[s.first : s.last + 1], dtype=float)
    mark_active(
        f.values,
        f.n_leaves,
        language.params.n_via,
        th,
        float(activation),
        language.assignment[:, s.index],
        f.parent,
        mark,
    )
    return mark


def _active_mask(
    language: GesturalLanguage, space: int, theta: np.ndarray, activation: float, source: ActivationSource
) -> np.ndarray:
    mark = _state_mask(language, space, theta, activation)
    if source == "transitions":
        g = language.graphs[space]
        after = np.zeros_like(mark)
        after[g.target[mark[g.source]]] = True
        return after
    return mark


def activate(
    language: GesturalLanguage,
    space: int | str,
    theta: np.ndarray,
    activation: float,
    source: ActivationSource = "state",
) -> np.ndarray:
    """The active primitives (nodes, sorted) of one space for the chain state ``theta (J,)`` [rad].

    Strokes starting within ``activation`` (RMS over the space's joints) of ``theta`` activate their
    primitive, and activation trickles up to every ancestor; ``source="transitions"``: the targets of the
    transition-graph edges leaving those primitives instead.

    Raises:
        InvalidInputError: ``theta`` is not the chain's state.
        UnknownNameError: an unknown space or ``source``.
    """
    s = language.space(space)
    th = np.asarray(theta, dtype=float)
    if th.shape != (len(language.hierarchy.chain),):
        raise InvalidInputError(f"theta must be the chain's state ({len(language.hierarchy.chain)},), got {th.shape}")
    checked = choice("activation source", source, SOURCES)
    return np.flatnonzero(_active_mask(language, s.index, th, activation, checked))


@dataclass(frozen=True)
class Candidates:
    """Primitives of one space as whole-chain angle vectors, ready to project.

    Attributes:
        space: the space's index; ``kind``: ``(C,)`` 0 for a node of its forest, 1 for a link.
        index: ``(C,)`` the node or the link's row; ``vectors``: ``(C, d)`` the space's block [rad].
    """

    space: int
    kind: np.ndarray
    index: np.ndarray
    vectors: np.ndarray


class Projected(NamedTuple):
    """The candidates of one space on one arm, projected (:func:`projected`)."""

    candidates: Candidates
    curves: np.ndarray  #: ``(C, n_samples, 2)`` their normalised projected paths
    alpha: np.ndarray  #: ``(C,)`` their scale factors [1/m] (before the α filter)


class SpaceCandidates(NamedTuple):
    """What a search from a state compares the input with in one space and arm
    (:meth:`~kinretarget.spaces.search.FeatureSearch.candidates`)."""

    side: Side
    space: str  #: the space's name
    candidates: Candidates
    curves: np.ndarray  #: ``(C, n_samples, 2)`` the normalised projected paths
    alpha: np.ndarray  #: ``(C,)`` the scale factors [1/m] (before the α filter)


def _candidates(language: GesturalLanguage, space: int, theta: np.ndarray, p: SearchParams) -> Candidates:
    s = language.space(space)
    f = language.forests[s.index]
    nodes = np.flatnonzero(_active_mask(language, s.index, theta, p.activation, p.source))
    kinds = [np.zeros(nodes.size, dtype=np.int64)]
    index = [nodes]
    vectors = [f.values[nodes]]
    lk = language.links[s.index]
    if p.links and lk is not None and s.children is not None:
        a, b = s.children
        left = _active_mask(language, a, theta, p.activation, p.source)
        right = _active_mask(language, b, theta, p.activation, p.source)
        rows = np.flatnonzero(left[lk.left] & right[lk.right])
        kinds.append(np.ones(rows.size, dtype=np.int64))
        index.append(rows)
        vectors.append(
            np.concatenate([language.forests[a].values[lk.left[rows]], language.forests[b].values[lk.right[rows]]], 1)
        )
    V = np.concatenate(vectors)
    K, rows_all = np.concatenate(kinds), np.concatenate(index)
    if V.shape[0] > p.max_candidates:
        th = np.asarray(theta)[s.first : s.last + 1]
        keep = np.argsort(np.linalg.norm(_starts(V, language.params.n_via) - th, axis=1), kind="stable")
        keep = np.sort(keep[: p.max_candidates])
        V, K, rows_all = V[keep], K[keep], rows_all[keep]
    return Candidates(s.index, K, rows_all, V)


@cache
def _basis_matrix(n_via: int, n_samples: int) -> np.ndarray:
    out: np.ndarray = decode(np.eye(n_via), n_via, n_samples)[:, :, 0].T  # (n_samples, n_via)
    return out


def projected(
    language: GesturalLanguage,
    robot: Robot,
    arm: SideChain,
    space: int,
    q: np.ndarray,
    plane: np.ndarray,
    p: SearchParams,
) -> Projected:
    """The active candidates of a space on one arm, their normalised projected paths and α."""
    s = language.hierarchy[space]
    n, block = language.params.n_via, slice(s.first, s.last + 1)
    theta = q[arm.q_index] * arm.signs  # the state in the language's coordinates
    c = _candidates(language, space, theta, p)
    # every primitive keeps inside the limits the language was built with; the mirrored motion must keep
    # inside this arm's too, which needs a check (exact: spline extremes) only where they are narrower
    narrower = (arm.lower[block] > language.lower[block]) | (arm.upper[block] < language.upper[block])
    if c.vectors.shape[0] and narrower.any():
        lo, hi = spline_range(c.vectors, n)
        ok = (lo >= arm.lower[block] - LIMIT_TOL).all(1) & (hi <= arm.upper[block] + LIMIT_TOL).all(1)
        c = Candidates(space, c.kind[ok], c.index[ok], c.vectors[ok])
    C = c.vectors.shape[0]
    curves, alpha = np.zeros((C, p.n_samples, 2)), np.full(C, np.inf)
    steps = arm.kin.steps(q, range(s.first, s.last + 1)) if C else None
    if steps is not None:
        cols, *rest = steps
        cols = np.where(cols >= 0, cols - s.first, -1)  # columns of the space's block
        project_candidates(
            np.ascontiguousarray(c.vectors),
            _basis_matrix(n, p.n_samples),
            np.ascontiguousarray(arm.signs[block]),
            cols,
            *rest,
            np.ascontiguousarray(plane),
            curves,
            alpha,
        )
    return Projected(c, curves, alpha)
