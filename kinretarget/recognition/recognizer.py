r"""Recognising and learning behaviours while they unfold (003 §5.3-5.4, Table 1, Fig. 8-9).

What is compared. Each memorised behaviour is an *exemplar* of a gesture (its label; several exemplars
may share one). A performance and the exemplars are mapped by the same causal feature map
(:mod:`kinretarget.recognition.features`): for wrist paths, by default, centred and scaled positions and
directions of motion with the arms weighted by how much each moves (:class:`StyleFeatures`, what makes
recognition work across performers); for grid cells, the cell centres themselves (:class:`RawFeatures`,
003's comparison). DTW (:mod:`kinretarget.recognition.dtw`) gives a normalised distance to every
exemplar (by default divided by the two lengths' sum for paths, by the path length for cells), and a
gesture's distance :math:`d_i` is that of its nearest exemplar. A rule of :mod:`~.discriminant`, fitted
whenever the repertoire changes, corrects them before the confidences below are taken: for paths, learnt
from how different performers' exemplars lie (:class:`CrossPerformerDiscriminant`); for cells, none.

Confidence. For gesture ``i``,

.. math:: c_i = \exp(-d_i / \tau) \in [0, 1], \qquad c_i = 1 \iff d_i = 0 \quad (c_i = 0 \text{ for } d_i = \infty),

not normalised across gestures: like 003's Table 1, a performance identical to an exemplar scores 1 and
every other gesture keeps its own value. ``tau`` is the repertoire's own scale: the median, over
exemplars, of the normalised distance to the nearest exemplar of another gesture (symmetrised by the
smaller of the two directions), so confidences read the same whatever the units, the robot's size or
the encoding; with fewer than two gestures it is :data:`DEFAULT_TAU_PER_ARM` times the number of arms.
Online (:meth:`Recognizer.update`) the open-end distance is used, so a partly seen behaviour is already
scored against the best-matching prefix of each exemplar (Fig. 8); a whole performance
(:meth:`Recognizer.recognize`, :meth:`Recognizer.result` with ``complete=True``) uses the full distance,
both ends aligned, so that a behaviour that is a prefix of another (raising a hand, then waving) is not
mistaken for it.

Novelty (003 §5.4): a rule of :mod:`kinretarget.recognition.novelty`, calibrated on the repertoire
whenever it changes, on the distances as measured (not corrected): for paths, a distance threshold per
gesture scaled by how far apart its exemplars are (:class:`SpreadRule`); for cells, 003's "no confidence
stands out" (:class:`ConfidenceRule`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.learner import InputKind, unlabelled_name
from kinretarget.recognition.behaviour import Behaviour, Encoding, as_sequence
from kinretarget.recognition.confidence import (
    DEFAULT_TAU_PER_ARM,
    Recognition,
    confidences_of,
    repertoire_tau,
)
from kinretarget.recognition.discriminant import CrossPerformerDiscriminant, GestureRule, NearestExemplar
from kinretarget.recognition.dtw import DtwTrace, Metric, Normalisation, OnlineDtw, check_frame
from kinretarget.recognition.exemplars import ExemplarDistances
from kinretarget.recognition.features import FeatureMap, default_features
from kinretarget.recognition.novelty import ConfidenceRule, Judge, NoveltyRule, SpreadRule
from kinretarget.recognition.repertoire import Repertoire

__all__ = [
    "DEFAULT_TAU_PER_ARM",
    "Recognition",
    "Recognizer",
    "confidences_of",
    "repertoire_tau",
]

_MIN_FRAMES = 2  # a whole performance of one frame has no motion to recognise


class Recognizer:
    """Online recognition against a repertoire, with learning of novel behaviours.

    Args:
        repertoire: the memorised behaviours; :meth:`learn` adds to it.
        band: Sakoe-Chiba half-width as a fraction of each memorised length, or ``None`` (no band).
        metric: local cost, ``"euclidean"`` (sum over groups of distances) or ``"sqeuclidean"``.
        tau: confidence scale; ``None`` derives it from the repertoire (module docstring) and re-derives
            it whenever the repertoire changes.
        novelty: the novelty rule; ``None``: :class:`SpreadRule` for paths, :class:`ConfidenceRule` for cells.
        features: the feature map; ``None``: :func:`default_features`.
        normalisation: ``"lengths"`` or ``"path"``; ``None``: lengths for paths, path for cells.
        skip_repeats: ignore an observed frame equal to the previous one (self-transitions); default true
            for a cells repertoire, so a raw stream of cell centres can be fed frame by frame.
        gesture_rule: which gesture the distances point at (:mod:`~kinretarget.recognition.discriminant`);
            ``None``: :class:`CrossPerformerDiscriminant` for paths, :class:`NearestExemplar` for cells.

    Raises:
        InvalidInputError: a bad band, tau or gesture rule.
        UnknownNameError: a metric or normalisation not among :mod:`~kinretarget.recognition.dtw`'s.
    """

    def __init__(
        self,
        repertoire: Repertoire,
        band: float | None = None,
        metric: Metric = "euclidean",
        tau: float | None = None,
        *,
        novelty: NoveltyRule | None = None,
        features: FeatureMap | None = None,
        normalisation: Normalisation | None = None,
        skip_repeats: bool | None = None,
        gesture_rule: GestureRule | None = None,
    ) -> None:
        if not isinstance(repertoire, Repertoire):
            raise InvalidInputError(f"a Recognizer needs a Repertoire, got {type(repertoire).__name__}")
        if tau is not None and not (isinstance(tau, (int, float)) and math.isfinite(tau) and tau > 0):
            raise InvalidInputError(f"tau must be a positive distance [m] or None, got {tau!r}")
        cells = repertoire.encoding is Encoding.CELLS
        self.repertoire = repertoire
        self.band = band
        self.metric: Metric = metric
        self.novelty: NoveltyRule = novelty if novelty is not None else (ConfidenceRule() if cells else SpreadRule())
        if gesture_rule is not None and not callable(getattr(gesture_rule, "fit", None)):
            raise InvalidInputError(
                f"gesture_rule must be a rule with a fit method (CrossPerformerDiscriminant(), NearestExemplar()), "
                f"got {gesture_rule!r}"
            )
        default_rule = NearestExemplar() if cells else CrossPerformerDiscriminant()
        self.gesture_rule: GestureRule = gesture_rule if gesture_rule is not None else default_rule
        self._features_fixed = features
        self.normalisation: Normalisation = normalisation or ("path" if cells else "lengths")
        self.skip_repeats = cells if skip_repeats is None else bool(skip_repeats)
        self._tau_fixed = None if tau is None else float(tau)
        self._distances = ExemplarDistances()  # every pair seen, kept: learning costs one row
        self._revision = -1
        self._build()

    # ------------------------------------------------------------------------------------------ state

    def _build(self) -> None:
        rep = self.repertoire
        behaviours = list(rep)
        self.features: FeatureMap = self._features_fixed or default_features(rep)
        self.names: tuple[str, ...] = rep.labels
        index = {name: k for k, name in enumerate(self.names)}
        self._gesture_of = np.array([index[b.label] for b in behaviours], dtype=np.int64)
        # an untagged exemplar is its own performer
        who = {p: k for k, p in enumerate(sorted({b.performer for b in behaviours if b.performer}))}
        self._performer_of = np.array(
            [who[b.performer] if b.performer else len(who) + k for k, b in enumerate(behaviours)], dtype=np.int64
        )
        self._behaviours = behaviours
        A = len(rep.arms)
        mapped = [self.features.transform(b.sequence) for b in behaviours]
        self._mapped = mapped
        weights = np.stack([f.final_weights for f in mapped]) if mapped else None
        self._dtw = OnlineDtw(
            [f.sequence for f in mapped],
            self.metric,
            self.band,
            arms=self.features.groups(A),
            weights=weights,
            normalisation=self.normalisation,
        )
        self._stream = self.features.stream(A)
        self._pairwise: np.ndarray | None = None
        pairwise = self.pairwise
        self.tau = self._tau_fixed if self._tau_fixed is not None else repertoire_tau(pairwise, A, self._gesture_of)
        known = (pairwise, self._gesture_of, len(self.names), self.tau, self._performer_of)
        self._judge: Judge = self.novelty.calibrate(*known)
        self.correction = self.gesture_rule.fit(*known)
        self._revision = rep.revision
        self._observed: list[np.ndarray] = []
        self._conf = np.zeros(len(self.names))

    def _by_gesture(self, distances: np.ndarray) -> np.ndarray:
        """``(C,)`` each gesture's nearest exemplar distance from ``(n,)`` exemplar distances."""
        out = np.full(len(self.names), np.inf)
        np.minimum.at(out, self._gesture_of, distances)
        return out

    @property
    def pairwise(self) -> np.ndarray:
        """``(n, n)`` normalised full distances between the exemplars (in :attr:`exemplars` order), symmetric.

        Each pair is computed once, both directions, and kept for as long as the recognizer lives (while
        the feature map stays the same), so :meth:`learn` costs one row and a column, and an exemplar
        removed and added back costs nothing.
        """
        if self._pairwise is None:
            self._pairwise = self._distances.matrix(self._behaviours, self._mapped, self._dtw, self.features)
        return self._pairwise.copy()

    @property
    def exemplars(self) -> tuple[str, ...]:
        """The exemplars' behaviour names, in the order of :attr:`pairwise`."""
        return tuple(b.name for b in self._behaviours)

    @property
    def t(self) -> int:
        """Observed frames since :meth:`reset` (repeats skipped do not count)."""
        return self._dtw.t

    def reset(self) -> None:
        """Start a new performance; picks up changes of the repertoire."""
        if self._revision != self.repertoire.revision:
            self._build()
        self._dtw.reset()
        self._stream.reset()
        self._observed = []
        self._conf = np.zeros(len(self.names))

    def update(self, frame: Any) -> np.ndarray:
        """Take one observed frame ``(A, 3)`` [m]; returns the confidences ``(C,)`` (open-end, names order).

        Raises:
            InvalidInputError: a frame of the wrong shape or with NaN / infinite values, or a repertoire
                changed since :meth:`reset`.
        """
        if self._revision != self.repertoire.revision:
            if self._dtw.t:
                raise InvalidInputError(
                    "the repertoire changed during a performance: call reset() before the next frame"
                )
            self._build()
        x = check_frame(frame, len(self.repertoire.arms), self._dtw.t)
        if self.skip_repeats and self._observed and bool((x == self._observed[-1]).all()):
            return self._conf.copy()
        self._observed.append(x)
        fx, wx = self._stream.update(x)
        d = self._by_gesture(self._dtw.update(fx, wx))
        self._conf = confidences_of(self.correction.apply(d), self.tau)
        return self._conf.copy()

    @property
    def confidences(self) -> np.ndarray:
        """``(C,)`` the latest confidences (zeros before any frame)."""
        return self._conf.copy()

    @property
    def distances(self) -> np.ndarray:
        """``(C,)`` the latest open-end normalised distances of each gesture (``inf`` before any frame)."""
        return self._by_gesture(self._dtw.open_end)

    @property
    def observed(self) -> np.ndarray:
        """``(t, A, 3)`` the frames observed since :meth:`reset` [m]."""
        if not self._observed:
            return np.zeros((0, len(self.repertoire.arms), 3))
        return np.stack(self._observed)

    def best(self) -> str:
        """The gesture with the highest confidence now (first in name order on ties).

        Raises:
            InvalidInputError: nothing observed yet, or an empty repertoire.
        """
        if not self.names:
            raise InvalidInputError("the repertoire is empty: there is no best behaviour (learn one first)")
        if not self._observed:
            raise InvalidInputError("no frame observed since reset(): call update(frame) first")
        return self.names[int(np.argmax(self._conf))]

    def _verdict(self, distances: np.ndarray, complete: bool) -> Recognition:
        conf = confidences_of(self.correction.apply(distances), self.tau)
        if conf.size == 0:
            return Recognition(self.names, distances, conf, None, True, 0.0, complete, self.tau)
        order = np.argsort(-conf, kind="stable")
        c1 = float(conf[order[0]])
        lead = c1 - (float(conf[order[1]]) if conf.size > 1 else 0.0)
        novel = self._judge.novel(distances, conf)
        return Recognition(self.names, distances, conf, self.names[int(order[0])], novel, lead, complete, self.tau)

    def result(self, *, complete: bool = True) -> Recognition:
        """The verdict on what was observed since :meth:`reset`.

        Args:
            complete: take the observation as a whole behaviour (full distances, both ends aligned); false
                scores it as a partial one (open-end distances, as :meth:`update` does).

        Raises:
            InvalidInputError: nothing observed yet.
        """
        if not self._observed:
            raise InvalidInputError("no frame observed since reset(): call update(frame) first")
        d = self._dtw.normalised if complete else self._dtw.open_end
        return self._verdict(self._by_gesture(d), complete)

    def why(self, verdict: Recognition) -> str:
        """One line on what a verdict of this recognizer rests on (the novelty rule's reading)."""
        return self._judge.why(verdict.distances, verdict.confidences)

    def novel(self, *, complete: bool = True) -> bool:
        """Whether what was observed since :meth:`reset` is novel (see :meth:`result`)."""
        return self.result(complete=complete).novel

    def learn(self, name: str, source: str = "learnt online", *, force: bool = False, performer: str = "") -> Behaviour:
        """Add what was observed since :meth:`reset` as an exemplar of gesture ``name`` (003 §5.4), then reset.

        A new name is a new gesture; a known one gets another exemplar (behaviour ``name#k``).

        Args:
            name: the gesture's name.
            source: its provenance.
            force: learn it even when it was recognised as a known behaviour.
            performer: who performed it (``""``: unknown).

        Raises:
            InvalidInputError: fewer than two frames observed; the performance was recognised (and not
                ``force``); an empty name.
        """
        verdict = self.result(complete=True)
        if not verdict.novel and not force:
            raise InvalidInputError(
                f"the performance was recognised as {verdict.best!r} ({verdict}): it is not novel. "
                "Pass force=True to learn it anyway"
            )
        observed = self._check_length(self.observed, "the performance observed since reset()")
        rep = self.repertoire
        behaviour = rep.behaviour(rep.free_name(str(name)), observed, source, str(name), performer)
        self.repertoire.add(behaviour)
        self.reset()
        return behaviour

    @property
    def input_kind(self) -> InputKind:
        """What a frame holds: the repertoire's encoding, ``"cells"`` or ``"paths"`` (``(A, 3)`` [m])."""
        kind: InputKind = "cells" if self.repertoire.encoding is Encoding.CELLS else "paths"
        return kind

    def fit(
        self,
        performances: Sequence[Behaviour | Any],
        names: Sequence[str] | None = None,
        *,
        performers: Sequence[str] | None = None,
    ) -> tuple[str, ...]:
        """Learn from demonstrations (the :class:`~kinretarget.learner.BehaviourLearner` protocol); resets.

        Labelled (``names``): each performance becomes an exemplar of the gesture of its name (a name given
        several times, or already known, gets several exemplars). Unlabelled (``None``): each performance
        in turn is recognised against what is known so far and learnt as ``behaviour-<k>`` when it is
        novel (003 §5.4); a recognised one adds nothing.

        Args:
            performances: :class:`Behaviour` objects of the repertoire's encoding or ``(T, A, 3)``
                sequences [m], each of two frames or more.
            names: one gesture name per performance, or ``None``.
            performers: who performed each (a person or a style; labelled only), or ``None`` (unknown).

        Returns:
            The gestures learnt, one per performance added, in order.

        Raises:
            InvalidInputError: names or performers of another length than the performances, an empty
                name, or a bad or too short sequence.
        """
        sequences = [self._as_observed(x, f"performance {k}") for k, x in enumerate(performances)]
        if names is not None:
            given = [str(n) for n in names]
            if len(given) != len(sequences):
                raise InvalidInputError(f"{len(given)} names for {len(sequences)} performances: give one name each")
            who = [""] * len(given) if performers is None else [str(p) for p in performers]
            if len(who) != len(given):
                raise InvalidInputError(f"{len(who)} performers for {len(given)} performances: give one each")
            rep = self.repertoire
            for label, x, performer in zip(given, sequences, who, strict=True):
                rep.add(rep.behaviour(rep.free_name(label), x, "fit", label, performer))
            self.reset()
            return tuple(given)
        learnt: list[str] = []
        for x in sequences:
            self.reset()
            if len(self.names) and not self.recognize(x).novel:
                continue
            k = len(self.repertoire)
            while unlabelled_name(k) in self.repertoire:
                k += 1
            self.repertoire.add(self.repertoire.behaviour(unlabelled_name(k), x, "fit (unlabelled)"))
            learnt.append(unlabelled_name(k))
        self.reset()
        return tuple(learnt)

    # ---------------------------------------------------------------------------------------- offline

    @staticmethod
    def _check_length(x: np.ndarray, what: str) -> np.ndarray:
        if x.shape[0] < _MIN_FRAMES:
            raise InvalidInputError(
                f"{what} has {x.shape[0]} frame(s): a performance needs at least {_MIN_FRAMES} to be compared "
                "(record a longer one)"
            )
        return x

    def _as_observed(self, performance: Behaviour | Any, what: str = "performance") -> np.ndarray:
        if isinstance(performance, Behaviour):
            rep = self.repertoire
            cells = rep.encoding is Encoding.CELLS
            if (
                performance.encoding is not rep.encoding
                or performance.arms != rep.arms
                or performance.robot != rep.robot
                or (cells and performance.grid != rep.grid)
            ):
                raise InvalidInputError(
                    f"behaviour {performance.name!r} ({performance.encoding.value}, robot {performance.robot!r}, "
                    f"grid {performance.grid!r}, arms {performance.arms}) cannot be compared with the {rep!r}: "
                    "encode the performance on the repertoire's robot and grid"
                )
            x = performance.sequence
        else:
            x = as_sequence(performance, what, arms=len(self.repertoire.arms))
        self._check_length(x, what)
        if self.skip_repeats and x.shape[0] > 1:
            change = np.ones(x.shape[0], dtype=bool)
            change[1:] = np.any(x[1:] != x[:-1], axis=(1, 2))
            x = x[change]
        return x

    def _trace(self, performance: Behaviour | Any) -> DtwTrace:
        mapped = self.features.transform(self._as_observed(performance))
        return self._dtw.evaluate(mapped.sequence, weights=mapped.weights)

    def recognize(self, performance: Behaviour | Any) -> Recognition:
        """The verdict on a whole performance (full distances); the online state is untouched.

        Args:
            performance: a :class:`Behaviour` of the repertoire's encoding, or a ``(T, A, 3)`` sequence [m].

        Raises:
            InvalidInputError: nothing learnt yet (an empty repertoire: :meth:`fit` or :meth:`learn`
                first), a bad sequence or one of fewer than two frames, another encoding or arms, or a
                repertoire changed during a performance.
        """
        self._sync()
        if not self.names:
            # online, an empty memory calls everything novel so that 003's learning can start; asked
            # for a verdict on a whole performance, there is nothing to compare it with
            raise InvalidInputError(
                f"the recognizer knows no behaviour yet ({self.repertoire!r}): fit or learn some before "
                "recognising a performance"
            )
        return self._verdict(self._by_gesture(self._trace(performance).normalised), True)

    def confidence_trace(self, performance: Behaviour | Any) -> np.ndarray:
        """``(T, C)`` online confidences after each frame of a performance (003 Fig. 8); state untouched."""
        self._sync()
        open_trace = self._trace(performance).open_trace
        out = np.full((open_trace.shape[0], len(self.names)), np.inf)
        for c in range(len(self.names)):
            out[:, c] = open_trace[:, self._gesture_of == c].min(axis=1)
        return confidences_of(self.correction.apply(out), self.tau)

    def _sync(self) -> None:
        if self._revision != self.repertoire.revision:
            if self._dtw.t:
                raise InvalidInputError("the repertoire changed during a performance: call reset() first")
            self._build()
