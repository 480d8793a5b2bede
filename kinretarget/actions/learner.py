"""The parametric-action learner of seed 001: each demonstration updates λM and is classified as it comes.

:meth:`ActionLearner.present` runs the whole of 001 §II-A on one demonstration: segmentation by object
motion (:mod:`~kinretarget.actions.segment`), Algorithm 1 (:mod:`~kinretarget.actions.cover`), the merge
into λM (:mod:`~kinretarget.actions.merge`), then the Viterbi paths of every sequence seen so far on the
new λM (:mod:`~kinretarget.actions.decode`; a merge can change the paths of earlier sequences), their
primitives and classes (:mod:`~kinretarget.actions.classes`). The number of classes is not given: it is
what the graph has after each demonstration.

A class keeps its label while it lives: the label belongs to the class's first demonstration, so a class
that joins an older one takes the older label, and labels are never reused.

The parameter of a sequence is the distance the object moved: the arc length of its segment (001 §I and
§III: "parametrized by the distance the object was moved"). 001 §II also says "the arc length associated
with the final state"; that reading, the mean arc length at which λM's final state of the path ends, is
:attr:`Classification.final_arc_length`: it is quantised by θ and an estimate of the same distance
(docs/actions.md compares them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinretarget.actions.classes import (
    PrimitiveGraph,
    String,
    longest_common_substring,
    primitive_graph,
    state_changes,
)
from kinretarget.actions.cover import cover_path
from kinretarget.actions.decode import Decoder, OnlineViterbi
from kinretarget.actions.demo import ObjectDemo, check_positions
from kinretarget.actions.merge import ActionModel, Merge
from kinretarget.actions.params import ActionParams
from kinretarget.actions.segment import Segment, segment_motion
from kinretarget.checks import as_numbers, positive
from kinretarget.errors import InvalidInputError, UnknownNameError

__all__ = ["EXPLAINED_CHI2", "ActionLearner", "ClassGaussians", "Classification"]

#: 99.9 % of a 3-D Gaussian's frames lie within this squared Mahalanobis distance of its mean (chi-square, 3
#: degrees of freedom)
EXPLAINED_CHI2 = 16.27

_LCS_CACHE = 200_000  # pairs of strings kept (per learner) before the cache is cleared


@dataclass(frozen=True)
class Classification:
    """What the learner says about one demonstration.

    Attributes:
        label: its class (``None``: it fits no class yet, e.g. only the first few millimetres were seen).
        parameter: the distance the object moved [m] (the arc length of its segment).
        final_arc_length: the arc length [m] associated with the last state of its path in λM.
        states: its Viterbi path with the runs collapsed.
        segment: its segment (the object's motion, from the origin).
        merge: what it did to λM (``None`` when it was only classified).
        explained: the share of its frames inside their state's ellipsoid (squared Mahalanobis distance at
            most :data:`EXPLAINED_CHI2`): a motion no class has shown is decoded through the nearest states
            all the same, and only this tells (:class:`~kinretarget.actions.behaviours.ActionBehaviours`).
    """

    label: int | None
    parameter: float
    final_arc_length: float
    states: String
    segment: Segment
    merge: Merge | None = None
    explained: float = 1.0


@dataclass(frozen=True)
class ClassGaussians:
    """The states of one class in path order: what a generator makes a path of.

    Attributes:
        means: ``(K, 3)`` their means [m], from the origin (where the object starts).
        covariances: ``(K, 3, 3)`` their covariances [m²].
        arcs: ``(K,)`` the mean arc length [m] of their frames (increasing).
        states: their indices in λM.
    """

    means: np.ndarray
    covariances: np.ndarray
    arcs: np.ndarray
    states: tuple[int, ...]


class ActionLearner:
    """Online learning of parametric actions from object motion (001 §II).

    Args:
        params: the thresholds of every step (default :class:`~kinretarget.actions.params.ActionParams`).
    """

    def __init__(self, params: ActionParams | None = None) -> None:
        self.params = params if params is not None else ActionParams()
        if not isinstance(self.params, ActionParams):
            raise InvalidInputError(f"params must be an ActionParams, got {self.params!r}")
        self.model = ActionModel(self.params.cover.covariance_floor)
        self.segments: list[Segment] = []
        #: each presented demonstration's class label (``None``: no class), as of the latest presentation
        self.labels: list[int | None] = []
        self.strings: list[String] = []
        self.graph: PrimitiveGraph | None = None  #: the primitive graph of the last relabelling
        self._label_of_first: dict[int, int] = {}
        self._state_labels: dict[int, frozenset[int]] = {}
        self._decoder: Decoder | None = None
        self._lcs: dict[tuple[String, String], String] = {}
        self.reset()

    # -- learning -----------------------------------------------------------------------------------------------
    def present(self, demo: ObjectDemo) -> Classification:
        """Learn from one demonstration and classify it.

        Raises:
            InvalidInputError: a demonstration the segmentation refuses (too few frames, no motion).
        """
        segment = segment_motion(demo, self.params.segment)
        covering = cover_path(segment.positions, segment.arc_lengths, self.params.cover)
        merge = self.model.merge(covering, self.params.merge.kl_threshold)
        self.segments.append(segment)
        decoder = self._current_decoder()
        paths = [decoder.decode(s.positions)[1] for s in self.segments]
        self.strings = [state_changes(p) for p in paths]
        self._relabel()
        return self._classification(self.labels[-1], paths[-1], segment, merge)

    def fit(self, demos: list[ObjectDemo]) -> list[Classification]:
        """:meth:`present` each demonstration in turn; the classification of each as it came."""
        return [self.present(d) for d in demos]

    def _current_decoder(self) -> Decoder:
        if self._decoder is None or self._decoder.version != self.model.version:
            self._decoder = Decoder(self.model)
        return self._decoder

    def _cached_lcs(self, a: String, b: String) -> String:
        key = (a, b)
        if key not in self._lcs:
            if len(self._lcs) >= _LCS_CACHE:
                self._lcs.clear()
            self._lcs[key] = longest_common_substring(a, b)
        return self._lcs[key]

    def _relabel(self) -> None:
        """The classes of every sequence from the primitive graph, keeping labels (module docstring)."""
        origin = frozenset(np.flatnonzero(self.model.mean_arcs < self.params.cover.arc_step).tolist())
        graph = primitive_graph(self.strings, self._cached_lcs, origin)
        self.graph = graph
        first: dict[int, int] = {}
        for i, c in enumerate(graph.classes):
            if c >= 0:
                first.setdefault(c, i)
        for i in sorted(first.values()):
            if i not in self._label_of_first:
                self._label_of_first[i] = max(self._label_of_first.values(), default=-1) + 1
        self.labels = [None if c < 0 else self._label_of_first[first[c]] for c in graph.classes]
        owners: dict[int, set[int]] = {}
        for p, c in enumerate(graph.components):
            if c >= 0:
                for s in graph.primitives[p]:
                    owners.setdefault(s, set()).add(self._label_of_first[first[c]])
        self._state_labels = {s: frozenset(v) for s, v in owners.items()}

    # -- classifying ---------------------------------------------------------------------------------------------
    def _classification(
        self, label: int | None, path: np.ndarray, segment: Segment, merge: Merge | None
    ) -> Classification:
        states = state_changes(path)
        reach = float(self.model.reaches[states[-1]])
        d2 = self._current_decoder().squared_distances(segment.positions, path)
        explained = float(np.mean(d2 <= EXPLAINED_CHI2))
        return Classification(label, segment.arc_length, reach, states, segment, merge, explained)

    def state_classes(self, state: int) -> frozenset[int]:
        """The labels of the classes whose primitives hold λM's state ``state`` (none: no class owns it)."""
        return self._state_labels.get(state, frozenset())

    def _vote(self, states: String) -> int | None:
        """The class owning most of ``states`` (ties: the one owning the latest of them)."""
        votes: dict[int, int] = {}
        latest: dict[int, int] = {}
        for i, s in enumerate(states):
            for label in self._state_labels.get(s, ()):
                votes[label] = votes.get(label, 0) + 1
                latest[label] = i
        if not votes:
            return None
        return max(votes, key=lambda k: (votes[k], latest[k]))

    def classify(self, demo: ObjectDemo) -> Classification:
        """The class and parameter of a demonstration, without learning from it (its states' classes vote).

        Raises:
            InvalidInputError: nothing learnt yet, or a demonstration the segmentation refuses.
        """
        if not self.segments:
            raise InvalidInputError("classify: nothing learnt yet (present a demonstration first)")
        segment = segment_motion(demo, self.params.segment)
        path = self._current_decoder().decode(segment.positions)[1]
        return self._classification(self._vote(state_changes(path)), path, segment, None)

    def parameter_of(self, demo: ObjectDemo) -> float:
        """The parameter [m] of a demonstration: the distance its object moved (the arc length of its segment)."""
        return segment_motion(demo, self.params.segment).arc_length

    # -- online ----------------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Start watching a new demonstration frame by frame (:meth:`update`)."""
        self._positions: list[np.ndarray] = []
        self._times: list[float] = []
        self._online: OnlineViterbi | None = None

    def update(self, position: object, time: float) -> Classification | None:
        """Take one frame of the object [m] at ``time`` [s]; the classification of what was seen since
        :meth:`reset` (``None`` while the object has not moved, or before anything is learnt).

        Raises:
            InvalidInputError: a position that is not 3 finite numbers, a time not after the last one.
        """
        p = check_positions(as_numbers("update: position", position, "m").reshape(1, -1), "update: position")[0]
        t = float(as_numbers("update: time", time, "s"))
        if self._times and not t > self._times[-1]:
            raise InvalidInputError(f"update: time {t!r} s is not after the last frame's {self._times[-1]!r} s")
        self._positions.append(p)
        self._times.append(t)
        if not self.segments or len(self._times) < self.params.segment.min_frames:
            return None
        try:
            segment = segment_motion(ObjectDemo(np.array(self._positions), np.array(self._times)), self.params.segment)
        except InvalidInputError:
            return None  # the object has not moved yet
        decoder = self._current_decoder()
        if self._online is None or self._online.version != decoder.version:
            self._online = OnlineViterbi(decoder)
        # the same start and origin: the segment's earlier frames are those already decoded
        path = self._online.decode(segment.positions, (segment.start, segment.origin.tobytes()))
        return self._classification(self._vote(state_changes(path)), path, segment, None)

    # -- the classes, for generation --------------------------------------------------------------------------------
    @property
    def classes(self) -> tuple[int, ...]:
        """The labels of the classes there are now, in order."""
        return tuple(sorted({label for label in self.labels if label is not None}))

    def members(self, label: int) -> tuple[int, ...]:
        """The demonstrations (indices, in the order presented) of class ``label``.

        Raises:
            UnknownNameError: no such class.
        """
        self._check_label(label)
        return tuple(i for i, k in enumerate(self.labels) if k == label)

    def _check_label(self, label: int) -> None:
        if label not in self.classes:
            raise UnknownNameError("action class", str(label), [str(k) for k in self.classes])

    def class_gaussians(self, label: int) -> ClassGaussians:
        """The states only class ``label``'s paths pass through, ordered by their arc length.

        Raises:
            UnknownNameError: no such class.
        """
        self._check_label(label)
        states = sorted(
            {s for i in self.members(label) for s in self.strings[i] if self._state_labels.get(s) == {label}}
        )
        arcs = self.model.mean_arcs[states]
        order = np.argsort(arcs, kind="stable")
        chosen = [states[i] for i in order]
        return ClassGaussians(self.model.means[chosen], self.model.covariances[chosen], arcs[order], tuple(chosen))

    def object_path(self, label: int, distance: float, n_points: int = 50) -> np.ndarray:
        """``(n_points, 3)`` an object path [m] of class ``label`` moving ``distance`` [m] from the origin.

        The path runs from the origin through the class's mean path, its states' means averaged per
        stretch of θ along the arc (weighted by their frames), evenly sampled by arc length, and stops at
        ``distance``; beyond the farthest state it goes straight on along the direction of its last 3 θ.
        Add the object's start position to place it.

        Raises:
            UnknownNameError: no such class.
            InvalidInputError: a distance that is not positive, or fewer than 2 points.
        """
        d = positive("object_path: distance", distance, "m")
        if isinstance(n_points, bool) or not isinstance(n_points, int) or n_points < 2:
            raise InvalidInputError(f"object_path: n_points must be an integer >= 2, got {n_points!r}")
        g = self.class_gaussians(label)
        step = self.params.cover.arc_step
        bins = np.floor(g.arcs / step).astype(int)
        weights = self.model.counts[list(g.states)]
        knots = [np.zeros(3)]
        for b in np.unique(bins):
            w = weights[bins == b]
            knots.append((g.means[bins == b] * w[:, None]).sum(axis=0) / w.sum())
        K = np.array(knots)
        lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(K, axis=0), axis=1))])
        if lengths[-1] < d:  # straight on past the farthest state, along the last 3 θ (one step is noisy)
            back = int(np.searchsorted(lengths, lengths[-1] - 3.0 * step, side="right")) - 1
            last = K[-1] - K[max(0, min(back, K.shape[0] - 2))]
            K = np.vstack([K, K[-1] + (d - lengths[-1]) * last / np.linalg.norm(last)])
            lengths = np.append(lengths, d)
        s = np.linspace(0.0, d, n_points)
        out: np.ndarray = np.column_stack([np.interp(s, lengths, K[:, i]) for i in range(3)])
        return out
