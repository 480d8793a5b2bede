"""The gestural language (004 §3.4): primitives of every kinematic space, linked back together.

:meth:`GesturalLanguage.build` takes joint trajectories, a chain, its grouping and :class:`LanguageParams`:

1. **strokes** (:func:`~kinretarget.spaces.segment.segment`) and their vectors M
   (:func:`~kinretarget.spaces.encode.encode`);
2. **validity**: a stroke is kept only when its decoded motion (the cubic spline through its via points,
   what a primitive executes) stays inside the chain's joint limits on every joint, checked exactly
   (:func:`~kinretarget.spaces.encode.spline_range`, tolerance 1e-9 rad). The decoding is linear in the
   via points and the limits are a box, one interval per joint, so *every node of every tree (a mean of
   valid strokes) and every combination of valid parts of different joints is valid too*: that is the
   meaning of "valid" for the new combinations of §3.4.4, and it holds by construction;
3. **primitives**: in every space of the hierarchy, the space's block of M is clustered
   (:mod:`~kinretarget.spaces.cluster`) at ε̂ = ε · d;
4. **reconstruction** (§3.4.4, Fig. 3-7): each stroke is mapped, in every space, to the top-most node
   within ζ̂ = ζ · d on its own path in that space's trees (``assignment``, see
   :meth:`~kinretarget.spaces.forest.Forest.path_search`); in every compound space J(x:z) with halves
   J(x:y), J(y+1:z), the pair (the stroke's primitive in J(x:y), its primitive in J(y+1:z)) is a
   **link**, a primitive of J(x:z) ⟨P_j, P_k⟩. A link stands for every combination of a node under P_j
   with a node under P_k (the generalisation: motions not in the data), and the strokes that made it are
   among them (each stroke's own leaves lie under its primitives);
5. **transition graphs** (§3.4.6, Fig. 3-9): in every space, an edge from the primitive of stroke i to
   that of stroke i + 1 for every continuous pair, weighted by how often it occurs; cycles and self-loops
   are allowed. The thesis divides every weight by the number of edges of the graph
   (:attr:`TransitionGraph.thesis_weight`); :attr:`TransitionGraph.probability` normalises per source
   node instead, so that each node's outgoing weights sum to 1 (the chance of what follows it).

Queries (:meth:`GesturalLanguage.lookup`, Fig. 3-8) are separate from the build. ``save``/``load`` use
one ``.npz`` file (:mod:`~kinretarget.spaces.language_file`, documented in :meth:`GesturalLanguage.save`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.spaces.encode import decode, encode, spline_range
from kinretarget.spaces.forest import Forest
from kinretarget.spaces.graphs import Links, TransitionGraph, link_spaces, transition_graphs
from kinretarget.spaces.language_file import FORMAT, FORMAT_VERSION, LanguageParts, read_language, write_language
from kinretarget.spaces.params import LanguageParams, as_limits, chain_limits
from kinretarget.spaces.segment import Strokes, segment
from kinretarget.spaces.spaces import KinematicSpace, SpaceHierarchy
from kinretarget.trajectory import JointTrajectory

if TYPE_CHECKING:
    from kinretarget.robots import Robot

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "LIMIT_TOL",
    "GesturalLanguage",
    "LanguageParams",
    "Links",
    "TransitionGraph",
    "chain_limits",
]

LIMIT_TOL = 1e-9  # [rad] a decoded motion may pass a joint limit by this much (rounding)


@dataclass(frozen=True, eq=False)
class GesturalLanguage:
    """Primitives, links and transition graphs of a chain's kinematic spaces (see the module docstring).

    Build with :meth:`build` (from trajectories) or :meth:`from_vectors` (from encoded strokes); read
    with :meth:`load`.

    Attributes:
        hierarchy: the kinematic spaces.
        params: the build parameters.
        lower: ``(J,)`` lower joint limits [rad] used for validity; ``upper``: upper.
        data: ``(N, J * n_via)`` the encoded (valid) strokes, joint-major: every space's leaves.
        strokes: where each of them comes from.
        forests: per space, its cluster trees.
        assignment: ``(N, S)`` each stroke's primitive (node) in each space.
        links: per space, its :class:`Links` (None for single joints).
        link_of: ``(N, S)`` each stroke's link in each compound space (-1 in single-joint spaces).
        graphs: per space, its :class:`TransitionGraph`.
        rejected: strokes dropped because their decoded motion leaves the joint limits, per chain joint
            (a stroke can count for several joints); ``n_rejected``: how many strokes in all.
        robots: the robots of the trajectories.
    """

    hierarchy: SpaceHierarchy
    params: LanguageParams
    lower: np.ndarray
    upper: np.ndarray
    data: np.ndarray
    strokes: Strokes
    forests: tuple[Forest, ...]
    assignment: np.ndarray
    links: tuple[Links | None, ...]
    link_of: np.ndarray
    graphs: tuple[TransitionGraph, ...]
    rejected: dict[str, int] = field(default_factory=dict)
    n_rejected: int = 0
    robots: tuple[str, ...] = ()

    # -- build ----------------------------------------------------------------------------------------
    @classmethod
    def build(
        cls,
        trajectories: Sequence[JointTrajectory],
        chain: Sequence[str],
        *,
        grouping: Sequence[int] | Sequence[Sequence[str]] | None = None,
        params: LanguageParams | None = None,
        limits: Robot | tuple[np.ndarray, np.ndarray] | None = None,
    ) -> GesturalLanguage:
        """Learn a language from joint trajectories.

        Args:
            trajectories: any robot's trajectories that have every chain joint (uniformly sampled).
            chain: the joint names, base to tip.
            grouping: morphological groups (sizes or name lists; see :class:`SpaceHierarchy`).
            params: thresholds, via points, segmentation and clustering (default :class:`LanguageParams`).
            limits: the joint limits that define validity: a Robot (its limits for the chain), a pair
                ``(lower (J,), upper (J,))`` [rad], or None (no limits: every stroke is valid).

        Raises:
            InvalidInputError: no trajectories, bad parameters or limits, no stroke found.
            UnknownNameError: a chain joint that a trajectory or the robot lacks.
        """
        p = LanguageParams() if params is None else params
        if not isinstance(p, LanguageParams):
            raise InvalidInputError(f"params must be LanguageParams, got {type(p).__name__}")
        hierarchy = SpaceHierarchy.build(chain, grouping)
        bounds = as_limits(limits, hierarchy.chain)
        if isinstance(trajectories, JointTrajectory) or not isinstance(trajectories, Sequence) or not trajectories:
            raise InvalidInputError("trajectories must be a non-empty sequence of JointTrajectory")
        strokes = segment(
            trajectories,
            hierarchy.chain,
            p.segmenter,
            min_duration=p.min_duration,
            max_duration=p.max_duration,
            continuity_tol=p.continuity_tol,
        )
        if not len(strokes):
            raise InvalidInputError(
                f"no stroke found in {len(trajectories)} trajectories ({strokes.n_short} too short, "
                f"{strokes.n_long} too long); lower the segmenter's epsilon or widen the duration limits"
            )
        vectors = encode(trajectories, hierarchy.chain, strokes, p.n_via)
        robots = tuple(sorted({t.robot for t in trajectories}))
        return cls._from_encoded(vectors, hierarchy, p, bounds, strokes, robots)

    @classmethod
    def from_vectors(
        cls,
        vectors: np.ndarray,
        chain: Sequence[str],
        *,
        grouping: Sequence[int] | Sequence[Sequence[str]] | None = None,
        params: LanguageParams | None = None,
        limits: Robot | tuple[np.ndarray, np.ndarray] | None = None,
        strokes: Strokes | None = None,
    ) -> GesturalLanguage:
        """Learn a language from encoded strokes ``(N, J * n_via)`` (joint-major, ``params.n_via``).

        ``strokes`` (one per row) gives continuity for the transition graphs; None: isolated strokes.

        Raises:
            InvalidInputError: vectors of the wrong shape or with NaN, strokes that do not match.
        """
        p = LanguageParams() if params is None else params
        if not isinstance(p, LanguageParams):
            raise InvalidInputError(f"params must be LanguageParams, got {type(p).__name__}")
        hierarchy = SpaceHierarchy.build(chain, grouping)
        bounds = as_limits(limits, hierarchy.chain)
        M = np.asarray(vectors, dtype=float)
        width = len(hierarchy.chain) * p.n_via
        if M.ndim != 2 or M.shape[1] != width or not M.shape[0]:
            raise InvalidInputError(
                f"vectors must have shape (N >= 1, {width}) for {len(hierarchy.chain)} joints x {p.n_via} via "
                f"points, got {M.shape}"
            )
        if not np.isfinite(M).all():
            raise InvalidInputError("vectors contain NaN or infinite values")
        if strokes is None:
            n = M.shape[0]
            zeros = np.zeros(n, dtype=np.int64)
            strokes = Strokes(np.arange(n), zeros, zeros + 1, np.ones(n), np.zeros(n, dtype=bool))
        if len(strokes) != M.shape[0]:
            raise InvalidInputError(f"{len(strokes)} strokes for {M.shape[0]} vectors")
        return cls._from_encoded(M, hierarchy, p, bounds, strokes, ())

    @classmethod
    def _from_encoded(
        cls,
        M: np.ndarray,
        hierarchy: SpaceHierarchy,
        p: LanguageParams,
        limits: tuple[np.ndarray, np.ndarray],
        strokes: Strokes,
        robots: tuple[str, ...],
    ) -> GesturalLanguage:
        lower, upper = limits
        lo, hi = spline_range(M, p.n_via)  # (N, J)
        outside = (lo < lower - LIMIT_TOL) | (hi > upper + LIMIT_TOL)
        bad: np.ndarray = np.asarray(outside.any(axis=1))
        rejected = {name: int(c) for name, c in zip(hierarchy.chain, outside.sum(axis=0), strict=True) if c}
        if bad.all():
            raise InvalidInputError(
                f"all {M.shape[0]} strokes leave the joint limits (per joint: {rejected}); check the limits"
            )
        M = np.ascontiguousarray(M[~bad])
        strokes = strokes.select(~bad)
        N, n = M.shape[0], p.n_via
        S = len(hierarchy)
        forests = []
        assignment = np.empty((N, S), dtype=np.int64)
        leaves = np.arange(N)
        for s in hierarchy:
            d = s.dimension(n)
            forest = p.clusterer.cluster(M[:, s.columns(n)], p.epsilon * d)
            forests.append(forest)
            assignment[:, s.index] = forest.path_search(leaves, p.zeta * d)
        links, link_of = link_spaces(hierarchy, assignment)
        graphs = transition_graphs(hierarchy, assignment, strokes)
        return cls(
            hierarchy,
            p,
            lower,
            upper,
            M,
            strokes,
            tuple(forests),
            assignment,
            links,
            link_of,
            graphs,
            rejected,
            int(bad.sum()),
            robots,
        )

    # -- access ---------------------------------------------------------------------------------------
    def space(self, key: int | str) -> KinematicSpace:
        """A space by index or name (``"J(4:6)"``).

        Raises:
            UnknownNameError: no such space.
        """
        return self.hierarchy[key]

    def forest(self, key: int | str) -> Forest:
        """The cluster trees of a space."""
        return self.forests[self.space(key).index]

    def threshold(self, key: int | str) -> tuple[float, float]:
        """``(ε̂, ζ̂)`` of a space."""
        d = self.space(key).dimension(self.params.n_via)
        return self.params.epsilon * d, self.params.zeta * d

    def project(self, key: int | str, vectors: np.ndarray) -> np.ndarray:
        """The block of a space in whole-chain vectors ``(..., J * n_via)``."""
        V = np.asarray(vectors, dtype=float)
        width = len(self.hierarchy.chain) * self.params.n_via
        if V.shape[-1] != width:
            raise InvalidInputError(f"whole-chain vectors have {width} columns, got shape {V.shape}")
        out: np.ndarray = V[..., self.space(key).columns(self.params.n_via)]
        return out

    @property
    def n_strokes(self) -> int:
        """N, the strokes the language was learnt from."""
        return int(self.data.shape[0])

    def summary(self) -> list[dict[str, Any]]:
        """Per space: name, dimension, thresholds, nodes, roots, links, graph edges."""
        out = []
        for s, f, lk, g in zip(self.hierarchy, self.forests, self.links, self.graphs, strict=True):
            eh, zh = self.threshold(s.index)
            out.append(
                {
                    "space": s.name,
                    "joints": list(s.joints),
                    "dimension": f.dimension,
                    "epsilon_hat": eh,
                    "zeta_hat": zh,
                    "nodes": f.n_nodes,
                    "roots": int(f.roots.size),
                    "primitives_used": int(np.unique(self.assignment[:, s.index]).size),
                    "links": len(lk) if lk is not None else 0,
                    "edges": len(g),
                }
            )
        return out

    # -- queries --------------------------------------------------------------------------------------
    def lookup(self, key: int | str, vectors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fig. 3-8 in one space: the primitive (node) of each vector ``(Q, d)`` and its distance.

        Vectors may also be whole-chain ``(Q, J * n_via)``: the space's block is taken.
        """
        s = self.space(key)
        V = np.asarray(vectors, dtype=float)
        if (
            V.ndim >= 1
            and V.shape[-1] == len(self.hierarchy.chain) * self.params.n_via
            and s is not self.hierarchy.root
        ):
            V = self.project(s.index, V)
        return self.forests[s.index].search(V, self.threshold(s.index)[1])

    def primitive(self, key: int | str, node: int) -> np.ndarray:
        """The vector ``(d,)`` of a node of a space."""
        f = self.forest(key)
        f.check_node(node)
        out: np.ndarray = f.values[int(node)]
        return out

    def motion(self, key: int | str, node: int, u: np.ndarray | int = 50) -> np.ndarray:
        """The joint motion ``(len(u), joints)`` [rad] of a node, on unit time (the cubic spline)."""
        return decode(self.primitive(key, node), self.params.n_via, u)

    def compose(self, key: int | str, link: int, left: int | None = None, right: int | None = None) -> np.ndarray:
        """A combination of a link of a compound space: ⟨left, right⟩ ``(d,)``.

        Args:
            key: the compound space.
            link: the link's row in ``links[space]``.
            left: a node under the link's left primitive (default: the primitive itself).
            right: a node under its right primitive (default: the primitive itself).

        Raises:
            InvalidInputError: a single-joint space, a link out of range, a node not under the primitive.
        """
        s = self.space(key)
        lk = self.links[s.index]
        if lk is None or s.children is None:
            raise InvalidInputError(f"{s.name} is a single-joint space: it has no links")
        if isinstance(link, bool) or not isinstance(link, (int, np.integer)) or not 0 <= int(link) < len(lk):
            raise InvalidInputError(f"link must be an integer in 0..{len(lk) - 1} for {s.name}, got {link!r}")
        parts = []
        for half, top, node in ((s.children[0], lk.left[link], left), (s.children[1], lk.right[link], right)):
            f = self.forests[half]
            q = int(top) if node is None else node
            f.check_node(q)
            if int(top) not in f.ancestors(q):
                raise InvalidInputError(
                    f"node {q} of {self.hierarchy[half].name} is not under the link's primitive {int(top)}"
                )
            parts.append(f.values[q])
        return np.concatenate(parts)

    def members(self, key: int | str, link: int) -> tuple[np.ndarray, np.ndarray]:
        """The strokes (leaves) under the two primitives of a link: any pair of them is a combination."""
        s = self.space(key)
        lk = self.links[s.index]
        if lk is None or s.children is None:
            raise InvalidInputError(f"{s.name} is a single-joint space: it has no links")
        a, b = s.children
        return self.forests[a].leaves(int(lk.left[link])), self.forests[b].leaves(int(lk.right[link]))

    def n_combinations(self, key: int | str) -> int:
        """Leaf-level combinations all links of a compound space stand for (pairs may repeat across links)."""
        s = self.space(key)
        lk = self.links[s.index]
        if lk is None or s.children is None:
            return 0
        a, b = s.children
        return int(np.sum(self.forests[a].size[lk.left] * self.forests[b].size[lk.right]))

    def is_valid(self, key: int | str, vectors: np.ndarray) -> np.ndarray:
        """Whether each vector's decoded motion stays inside the joint limits of the space's joints."""
        s = self.space(key)
        lo, hi = spline_range(np.atleast_2d(np.asarray(vectors, dtype=float)), self.params.n_via)
        lower, upper = self.lower[s.first : s.last + 1], self.upper[s.first : s.last + 1]
        if lo.shape[-1] != s.n_joints:
            raise InvalidInputError(f"{s.name} vectors have {s.dimension(self.params.n_via)} columns")
        out: np.ndarray = np.asarray(((lo >= lower - LIMIT_TOL) & (hi <= upper + LIMIT_TOL)).all(axis=-1))
        return out

    # -- files ----------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the language to ``path`` (``.npz``), atomically.

        The file's members: :func:`~kinretarget.spaces.language_file.write_language`.

        Raises:
            MotionFileError: the file cannot be written.
        """
        return write_language(path, LanguageParts(*(getattr(self, name) for name in LanguageParts._fields)))

    @classmethod
    def load(cls, path: str | Path) -> GesturalLanguage:
        """Read a language written by :meth:`save`.

        Raises:
            MotionFileError: a missing, corrupt or foreign file, a newer format version, inconsistent arrays.
        """
        return cls(*read_language(path))
