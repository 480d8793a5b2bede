"""The gesture rule learnt across performers (kinretarget.recognition.discriminant)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from test_recognition import bandai_paths, needs_bandai

from kinretarget.errors import InvalidInputError
from kinretarget.recognition import Recognizer, Repertoire
from kinretarget.recognition.discriminant import (
    CrossPerformerDiscriminant,
    DistanceCorrection,
    NearestExemplar,
    cross_performer_rows,
)


def biased_repertoire(n: int = 6, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two gestures by ``n`` performers each: gesture 0's performances are 2.0 apart, gesture 1's 1.0, and the two
    gestures 1.5 apart, so that the nearest exemplar of another performer calls every gesture-0 row gesture 1."""
    rng = np.random.default_rng(seed)
    g = np.repeat([0, 1], n)
    P = np.where(g[:, None] == g[None, :], np.where(g[:, None] == 0, 2.0, 1.0), 1.5)
    P = P + rng.uniform(0.0, 0.02, P.shape)
    P = (P + P.T) / 2
    np.fill_diagonal(P, 0.0)
    return P, g, np.arange(2 * n)


def nearest(rows: np.ndarray) -> np.ndarray:
    out: np.ndarray = rows.argmin(axis=1)
    return out


def test_cross_performer_rows_skip_the_same_performer_and_rows_without_their_gesture() -> None:
    # exemplars: 0 (gesture 0, performer A), 1 (gesture 0, B), 2 (gesture 1, A), 3 (gesture 1, A)
    P = np.array([[0, 4, 1, 2], [4, 0, 3, 5], [1, 3, 0, 6], [2, 5, 6, 0]], dtype=float)
    rows, y = cross_performer_rows(P, np.array([0, 0, 1, 1]), 2, np.array([0, 1, 0, 0]))
    # 0 (A) sees only 1 by another performer: one gesture, dropped; 1 (B) sees 0, 2 and 3: kept;
    # 2 and 3 (A) see only 1: their own gesture by another performer is missing, dropped
    np.testing.assert_array_equal(rows, [[4.0, 3.0]])
    np.testing.assert_array_equal(y, [0])


def test_a_bias_the_nearest_exemplar_gets_wrong_is_learnt() -> None:
    P, g, who = biased_repertoire()
    rows, y = cross_performer_rows(P, g, 2, who)
    assert (nearest(rows) == y).mean() == pytest.approx(0.5)  # every gesture-0 row is called gesture 1
    correction = CrossPerformerDiscriminant(strength=0.01).fit(P, g, 2, 1.5, who)
    assert not correction.is_identity
    np.testing.assert_array_equal(nearest(correction.apply(rows)), y)
    # a new performance of each gesture, as a new performer would show it
    np.testing.assert_array_equal(nearest(correction.apply(np.array([[1.98, 1.52], [1.49, 1.01]]))), [0, 1])


def test_a_stronger_penalty_stays_nearer_the_nearest_exemplar_rule() -> None:
    P, g, who = biased_repertoire()
    weak = CrossPerformerDiscriminant(strength=0.01).fit(P, g, 2, 1.5, who)
    strong = CrossPerformerDiscriminant(strength=10.0).fit(P, g, 2, 1.5, who)
    assert np.abs(strong.b).sum() + np.abs(strong.W).sum() < np.abs(weak.b).sum() + np.abs(weak.W).sum()


def test_one_performer_or_one_exemplar_per_gesture_gives_the_nearest_exemplar_rule() -> None:
    P, g, _ = biased_repertoire()
    one_performer = CrossPerformerDiscriminant().fit(P, g, 2, 1.5, np.zeros(len(g), dtype=int))
    one_each = CrossPerformerDiscriminant().fit(P[[0, 6]][:, [0, 6]], np.array([0, 1]), 2, 1.5, np.array([0, 1]))
    d = np.array([[0.3, 0.2], [np.inf, 1.0]])
    for correction in (one_performer, one_each, NearestExemplar().fit(P, g, 2, 1.5, np.arange(len(g)))):
        assert correction.is_identity
        np.testing.assert_array_equal(correction.apply(d), d)


@settings(max_examples=60, deadline=None)
@given(
    hnp.arrays(
        float,
        st.tuples(st.integers(1, 4), st.just(2)),
        elements=st.one_of(st.floats(0.0, 50.0), st.just(0.0), st.just(np.inf)),
    )
)
def test_a_fitted_correction_keeps_zero_and_infinity_and_never_gives_nan(d: np.ndarray) -> None:
    P, g, who = biased_repertoire()
    out = CrossPerformerDiscriminant(strength=0.01).fit(P, g, 2, 1.5, who).apply(d)
    assert not np.isnan(out).any()
    np.testing.assert_array_equal(out == 0.0, d == 0.0)
    np.testing.assert_array_equal(np.isinf(out), np.isinf(d))
    assert (out >= 0.0).all()


def test_the_recognizer_uses_the_rule_on_paths_and_not_on_cells() -> None:
    paths = Recognizer(Repertoire("human", "paths", ("left", "right")))
    cells = Recognizer(Repertoire("hoap", "cells", ("left",), grid="g", resolution=0.05))
    assert isinstance(paths.gesture_rule, CrossPerformerDiscriminant)
    assert isinstance(cells.gesture_rule, NearestExemplar)
    assert isinstance(paths.correction, DistanceCorrection) and paths.correction.is_identity


@pytest.mark.parametrize("strength", [0.0, -1.0, float("nan"), float("inf"), "0.1"])
def test_a_bad_strength_is_refused(strength: object) -> None:
    with pytest.raises(InvalidInputError, match="strength of the cross-performer rule must be a positive"):
        CrossPerformerDiscriminant(strength=strength)  # type: ignore[arg-type]


@needs_bandai
def test_on_real_performers_an_exemplar_is_still_itself_with_confidence_one() -> None:
    rep = Repertoire("human", "paths", ("left", "right"))
    for content in ("raise-up-right-hand", "wave-right-hand", "raise-up-left-hand", "wave-left-hand"):
        for style in ("active", "elderly", "masculine"):
            rep.add(rep.behaviour(rep.free_name(content), bandai_paths(2, content, style), "bandai", content, style))
    recognizer = Recognizer(rep)
    assert not recognizer.correction.is_identity  # four gestures, three performers each: a rule is learnt
    for b in rep:
        verdict = recognizer.recognize(b)
        assert verdict.best == b.label and verdict.confidence(b.label) == 1.0
        assert not np.isnan(verdict.confidences).any()
    # a new performer: the same answers as the nearest exemplar gives on these well-separated gestures
    nearest_only = Recognizer(rep, gesture_rule=NearestExemplar())
    for content in ("raise-up-right-hand", "wave-right-hand"):
        x = bandai_paths(2, content, "youthful", 3)
        assert recognizer.recognize(x).best == nearest_only.recognize(x).best == content


def test_a_recognizer_refuses_a_gesture_rule_that_is_not_one() -> None:
    with pytest.raises(InvalidInputError, match="gesture_rule must be a rule with a fit method"):
        Recognizer(Repertoire("human", "paths", ("left", "right")), gesture_rule="cross")  # type: ignore[arg-type]
