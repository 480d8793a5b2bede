r"""Recognising and learning behaviours while they unfold (003 §5.3-5.4, Table 1, Fig. 8-9).

Confidence. For memorised behaviour ``i`` at normalised DTW distance :math:`d_i` [m]
(:mod:`kinretarget.recognition.dtw`),

.. math:: c_i = \exp(-d_i / \tau) \in [0, 1], \qquad c_i = 1 \iff d_i = 0 \quad (c_i = 0 \text{ for } d_i = \infty),

not normalised across behaviours: like 003's Table 1, a performance identical to a memorised behaviour
scores 1 and every other behaviour keeps its own value; "none stands out" is then visible as several
similar values. ``tau`` [m] is the repertoire's own scale: the median, over memorised behaviours, of the
normalised distance to their nearest other memorised behaviour (symmetrised by the smaller of the two
directions). A performance as far from a behaviour as two neighbouring known behaviours are from each
other gets :math:`e^{-1} \approx 0.37`, so confidences read the same whatever the units, the robot's size
or the encoding; with fewer than two behaviours ``tau`` is :data:`DEFAULT_TAU_PER_ARM` times the number
of arms. Online (:meth:`Recognizer.update`) the open-end distance is used, so a partly seen behaviour is
already scored against the best-matching prefix of each memorised one (Fig. 8); a whole performance
(:meth:`Recognizer.recognize`, :meth:`Recognizer.result` with ``complete=True``) uses the full distance,
both ends aligned, so that a behaviour that is a prefix of another (raising a hand, then waving) is not
mistaken for it.

Novelty (003 §5.4, "none of the confidence values stands out"): with :math:`c_{(1)} \ge c_{(2)}` the two
highest confidences, the performance is recognised as the best behaviour when

.. math:: c_{(1)} \ge c_\text{min} \quad\text{and}\quad c_{(1)} - c_{(2)} \ge \text{margin},

and is novel otherwise. The first condition is a distance threshold, :math:`d_{(1)} \le -\tau \ln
c_\text{min}`; the second asks that the runner-up be clearly worse. Defaults: :data:`DEFAULT_MIN_CONFIDENCE`
= 0.25 (:math:`d_{(1)} \le 1.39\,\tau`) and :data:`DEFAULT_MARGIN` = 0.05, chosen on the Bandai gestures
(wrist paths, normal-style repertoire): performances of other styles are recognised at ``d`` between 0.1
and 0.4 m with ``tau`` about 0.35 m, while a withheld gesture lies 0.7-0.8 m from everything.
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
    DEFAULT_MARGIN,
    DEFAULT_MIN_CONFIDENCE,
    DEFAULT_TAU_PER_ARM,
    Recognition,
    confidences_of,
    repertoire_tau,
)
from kinretarget.recognition.dtw import Metric, OnlineDtw
from kinretarget.recognition.repertoire import Repertoire

__all__ = [
    "DEFAULT_MARGIN",
    "DEFAULT_MIN_CONFIDENCE",
    "DEFAULT_TAU_PER_ARM",
    "Recognition",
    "Recognizer",
    "confidences_of",
    "repertoire_tau",
]


class Recognizer:
    """Online recognition against a repertoire, with learning of novel behaviours.

    Args:
        repertoire: the memorised behaviours; :meth:`learn` adds to it.
        band: Sakoe-Chiba half-width as a fraction of each memorised length, or ``None`` (no band).
        metric: local cost, ``"euclidean"`` (sum over arms of wrist distances [m]) or ``"sqeuclidean"``.
        tau: confidence scale [m]; ``None`` derives it from the repertoire (module docstring) and
            re-derives it whenever the repertoire changes.
        min_confidence: lowest best confidence of a recognised performance.
        margin: lowest lead of the best confidence over the second.
        skip_repeats: ignore an observed frame equal to the previous one (self-transitions); default true
            for a cells repertoire, so a raw stream of cell centres can be fed frame by frame.

    Raises:
        InvalidInputError: a bad band, tau, min_confidence or margin.
        UnknownNameError: a metric other than those of :data:`~kinretarget.recognition.dtw.METRICS`.
    """

    def __init__(
        self,
        repertoire: Repertoire,
        band: float | None = None,
        metric: Metric = "euclidean",
        tau: float | None = None,
        min_confidence: float = DEFAULT_MIN_CONFIDENCE,
        margin: float = DEFAULT_MARGIN,
        *,
        skip_repeats: bool | None = None,
    ) -> None:
        if not isinstance(repertoire, Repertoire):
            raise InvalidInputError(f"a Recognizer needs a Repertoire, got {type(repertoire).__name__}")
        if tau is not None and not (isinstance(tau, (int, float)) and math.isfinite(tau) and tau > 0):
            raise InvalidInputError(f"tau must be a positive distance [m] or None, got {tau!r}")
        for name, value in (("min_confidence", min_confidence), ("margin", margin)):
            if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
                raise InvalidInputError(f"{name} must be in [0, 1], got {value!r}")
        self.repertoire = repertoire
        self.band = band
        self.metric: Metric = metric
        self.min_confidence = float(min_confidence)
        self.margin = float(margin)
        self.skip_repeats = repertoire.encoding is Encoding.CELLS if skip_repeats is None else bool(skip_repeats)
        self._tau_fixed = None if tau is None else float(tau)
        self._previous: dict[str, tuple[Behaviour, int]] = {}
        self._previous_matrix: np.ndarray | None = None
        self._revision = -1
        self._build()

    # ------------------------------------------------------------------------------------------ state

    def _build(self) -> None:
        rep = self.repertoire
        behaviours = list(rep)
        self.names: tuple[str, ...] = tuple(b.name for b in behaviours)
        self._behaviours = behaviours
        self._dtw = OnlineDtw([b.sequence for b in behaviours], self.metric, self.band, arms=len(rep.arms))
        self._pairwise: np.ndarray | None = None
        if self._tau_fixed is None:
            self.tau = repertoire_tau(self.pairwise, len(rep.arms))
        else:
            self.tau = self._tau_fixed
        self._revision = rep.revision
        self._observed: list[np.ndarray] = []
        self._conf = np.zeros(len(behaviours))

    def _pairwise_distances(self) -> np.ndarray:
        """``(n, n)`` symmetric normalised full distances, reusing the pairs of unchanged behaviours."""
        behaviours = self._behaviours
        n = len(behaviours)
        M = np.zeros((n, n))
        prev = self._previous
        same = [k for k, b in enumerate(behaviours) if prev.get(b.name, (None, -1))[0] is b]
        kept = set(same)
        new = [k for k in range(n) if k not in kept]
        if same and self._previous_matrix is not None:
            old = [prev[behaviours[k].name][1] for k in same]
            M[np.ix_(same, same)] = self._previous_matrix[np.ix_(old, old)]
        if len(new) > n // 2:
            # a fresh build: each pair once, the earlier behaviour played against the later ones
            for a in range(n - 1):
                d = self._dtw.evaluate(behaviours[a].sequence, first=a + 1).normalised[a + 1 :]
                M[a, a + 1 :] = d
                M[a + 1 :, a] = d
        else:
            for a in new:
                d = self._dtw.evaluate(behaviours[a].sequence).normalised
                M[a, :] = d
                M[:, a] = d
                M[a, a] = 0.0
        self._previous = {b.name: (b, k) for k, b in enumerate(behaviours)}
        self._previous_matrix = M
        return M

    @property
    def pairwise(self) -> np.ndarray:
        """``(n, n)`` normalised full distances [m] between memorised behaviours, symmetric.

        Each pair is computed once (the earlier name played against the later, or a newly added behaviour
        against the others) and kept while both behaviours stay unchanged, so :meth:`learn` costs one row.
        """
        if self._pairwise is None:
            self._pairwise = self._pairwise_distances()
        return self._pairwise.copy()

    @property
    def t(self) -> int:
        """Observed frames since :meth:`reset` (repeats skipped do not count)."""
        return self._dtw.t

    def reset(self) -> None:
        """Start a new performance; picks up changes of the repertoire."""
        if self._revision != self.repertoire.revision:
            self._build()
        self._dtw.reset()
        self._observed = []
        self._conf = np.zeros(len(self.names))

    def update(self, frame: Any) -> np.ndarray:
        """Take one observed frame ``(A, 3)`` [m]; returns the confidences ``(n,)`` (open-end, names order).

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
        x = self._dtw.check_frame(frame)
        if self.skip_repeats and self._observed and bool((x == self._observed[-1]).all()):
            return self._conf.copy()
        self._observed.append(x)
        d = self._dtw.update(x)
        self._conf = confidences_of(d, self.tau)
        return self._conf.copy()

    @property
    def confidences(self) -> np.ndarray:
        """``(n,)`` the latest confidences (zeros before any frame)."""
        return self._conf.copy()

    @property
    def distances(self) -> np.ndarray:
        """``(n,)`` the latest open-end normalised distances [m] (``inf`` before any frame)."""
        return self._dtw.open_end

    @property
    def observed(self) -> np.ndarray:
        """``(t, A, 3)`` the frames observed since :meth:`reset` [m]."""
        if not self._observed:
            return np.zeros((0, len(self.repertoire.arms), 3))
        return np.stack(self._observed)

    def best(self) -> str:
        """The behaviour with the highest confidence now (first in name order on ties).

        Raises:
            InvalidInputError: nothing observed yet, or an empty repertoire.
        """
        if not self.names:
            raise InvalidInputError("the repertoire is empty: there is no best behaviour (learn one first)")
        if not self._observed:
            raise InvalidInputError("no frame observed since reset(): call update(frame) first")
        return self.names[int(np.argmax(self._conf))]

    def _verdict(self, distances: np.ndarray, complete: bool) -> Recognition:
        conf = confidences_of(distances, self.tau)
        if conf.size == 0:
            return Recognition(self.names, distances, conf, None, True, 0.0, complete, self.tau)
        order = np.argsort(-conf, kind="stable")
        c1 = float(conf[order[0]])
        c2 = float(conf[order[1]]) if conf.size > 1 else 0.0
        lead = c1 - c2
        novel = not (c1 >= self.min_confidence and lead >= self.margin)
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
        return self._verdict(d, complete)

    def novel(self, *, complete: bool = True) -> bool:
        """Whether what was observed since :meth:`reset` is novel (see :meth:`result`)."""
        return self.result(complete=complete).novel

    def learn(self, name: str, source: str = "learnt online", *, force: bool = False) -> Behaviour:
        """Add what was observed since :meth:`reset` to the repertoire as ``name`` (003 §5.4), then reset.

        Args:
            name: the new behaviour's name.
            source: its provenance.
            force: learn it even when it was recognised as a known behaviour.

        Raises:
            InvalidInputError: nothing observed; the performance was recognised (and not ``force``); the
                name is taken.
        """
        verdict = self.result(complete=True)
        if not verdict.novel and not force:
            raise InvalidInputError(
                f"the performance was recognised as {verdict.best!r} ({verdict}): it is not novel. "
                "Pass force=True to learn it anyway"
            )
        behaviour = self.repertoire.behaviour(name, self.observed, source)
        self.repertoire.add(behaviour)
        self.reset()
        return behaviour

    @property
    def input_kind(self) -> InputKind:
        """What a frame holds: the repertoire's encoding, ``"cells"`` or ``"paths"`` (``(A, 3)`` [m])."""
        kind: InputKind = "cells" if self.repertoire.encoding is Encoding.CELLS else "paths"
        return kind

    def fit(self, performances: Sequence[Behaviour | Any], names: Sequence[str] | None = None) -> tuple[str, ...]:
        """Learn from demonstrations (the :class:`~kinretarget.learner.BehaviourLearner` protocol); resets.

        Labelled (``names``): each performance becomes the behaviour of its name. Unlabelled (``None``): each
        performance in turn is recognised against what is known so far and learnt as
        ``behaviour-<k>`` when it is novel (003 §5.4); a recognised one adds nothing.

        Args:
            performances: :class:`Behaviour` objects of the repertoire's encoding or ``(T, A, 3)``
                sequences [m].
            names: one name per performance, or ``None``.

        Returns:
            The names of the behaviours added, in order.

        Raises:
            InvalidInputError: names of another length than the performances, a name given twice or
                already in the repertoire, or a bad sequence.
        """
        sequences = [self._as_observed(x) for x in performances]
        if names is not None:
            given = [str(n) for n in names]
            if len(given) != len(sequences):
                raise InvalidInputError(f"{len(given)} names for {len(sequences)} performances: give one name each")
            twice = sorted({n for n in given if given.count(n) > 1})
            if twice:
                raise InvalidInputError(f"names given more than once: {twice}; the repertoire keeps one per name")
            new = [self.repertoire.behaviour(n, x, "fit") for n, x in zip(given, sequences, strict=True)]
            for b in new:
                self.repertoire.add(b)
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

    def _as_observed(self, performance: Behaviour | Any) -> np.ndarray:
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
            x = as_sequence(performance, "performance", arms=len(self.repertoire.arms))
        if self.skip_repeats and x.shape[0] > 1:
            change = np.ones(x.shape[0], dtype=bool)
            change[1:] = np.any(x[1:] != x[:-1], axis=(1, 2))
            x = x[change]
        return x

    def recognize(self, performance: Behaviour | Any) -> Recognition:
        """The verdict on a whole performance (full distances); the online state is untouched.

        Args:
            performance: a :class:`Behaviour` of the repertoire's encoding, or a ``(T, A, 3)`` sequence [m].

        Raises:
            InvalidInputError: nothing learnt yet (an empty repertoire: :meth:`fit` or :meth:`learn`
                first), a bad sequence, another encoding or arms, or a repertoire changed during a
                performance.
        """
        self._sync()
        if not self.names:
            # online, an empty memory calls everything novel so that 003's learning can start; asked
            # for a verdict on a whole performance, there is nothing to compare it with
            raise InvalidInputError(
                f"the recognizer knows no behaviour yet ({self.repertoire!r}): fit or learn some before "
                "recognising a performance"
            )
        trace = self._dtw.evaluate(self._as_observed(performance))
        return self._verdict(trace.normalised, True)

    def confidence_trace(self, performance: Behaviour | Any) -> np.ndarray:
        """``(T, n)`` online confidences after each frame of a performance (003 Fig. 8); state untouched."""
        self._sync()
        trace = self._dtw.evaluate(self._as_observed(performance))
        return confidences_of(trace.open_trace, self.tau)

    def _sync(self) -> None:
        if self._revision != self.repertoire.revision:
            if self._dtw.t:
                raise InvalidInputError("the repertoire changed during a performance: call reset() first")
            self._build()
