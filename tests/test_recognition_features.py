"""The cross-style features, the weighted and length-normalised DTW, and the novelty rules."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.recognition import (
    ConfidenceRule,
    OnlineDtw,
    RawFeatures,
    Recognizer,
    Repertoire,
    SpreadRule,
    StyleFeatures,
    default_features,
    dtw_distance,
)

paths = hnp.arrays(
    np.float64,
    st.tuples(st.integers(2, 25), st.just(2), st.just(3)),
    elements=st.floats(-0.5, 0.5, allow_nan=False, width=32),
)


def _reference_dtw(x: np.ndarray, y: np.ndarray, wx: np.ndarray, wy: np.ndarray, by_lengths: bool) -> tuple:
    """Textbook DTW by full matrix: (full normalised, open-end normalised per row)."""
    n, m = len(x), len(y)
    c = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            c[i, j] = sum(max(wx[i, g], wy[g]) * np.linalg.norm(x[i, g] - y[j, g]) for g in range(x.shape[1]))
    D = np.full((n + 1, m + 1), np.inf)
    K = np.zeros((n + 1, m + 1))
    D[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            options = [(D[i - 1, j - 1], K[i - 1, j - 1]), (D[i - 1, j], K[i - 1, j]), (D[i, j - 1], K[i, j - 1])]
            d, k = min(options, key=lambda o: o[0])
            D[i, j], K[i, j] = d + c[i - 1, j - 1], k + 1
    if by_lengths:
        full = D[n, m] / (n + m)
        open_end = [min(D[i, j] / (i + j) for j in range(1, m + 1)) for i in range(1, n + 1)]
    else:
        full = D[n, m] / K[n, m]
        open_end = [min(D[i, j] / K[i, j] for j in range(1, m + 1)) for i in range(1, n + 1)]
    return full, np.array(open_end)


@settings(max_examples=40, deadline=None)
@given(x=paths, y=paths, seed=st.integers(0, 2**16), by_lengths=st.booleans())
def test_weighted_online_dtw_equals_the_textbook_recurrence(
    x: np.ndarray, y: np.ndarray, seed: int, by_lengths: bool
) -> None:
    rng = np.random.default_rng(seed)
    wy = rng.uniform(0.1, 2.0, 2)
    wx = rng.uniform(0.0, 2.0, (len(x), 2))
    dtw = OnlineDtw([y], weights=wy[None, :], normalisation="lengths" if by_lengths else "path")
    trace = dtw.evaluate(x, weights=wx)
    full, open_end = _reference_dtw(x, y, wx, wy, by_lengths)
    assert trace.normalised[0] == pytest.approx(full, rel=1e-9, abs=1e-12)
    np.testing.assert_allclose(trace.open_trace[:, 0], open_end, rtol=1e-9, atol=1e-12)
    # frame by frame: the same open ends and the same full distance
    dtw.reset()
    online = [dtw.update(x[i], wx[i])[0] for i in range(len(x))]
    np.testing.assert_allclose(online, open_end, rtol=1e-9, atol=1e-12)
    assert dtw.normalised[0] == pytest.approx(full, rel=1e-9, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(p=paths, shift=hnp.arrays(np.float64, (1, 2, 3), elements=st.floats(-1, 1, width=32)))
def test_features_stream_equals_the_batch_and_ignore_where_the_performer_stands(
    p: np.ndarray, shift: np.ndarray
) -> None:
    f = StyleFeatures(reach=0.5)
    batch = f.transform(p)
    assert batch.sequence.shape == (len(p), 4, 3) and batch.weights.shape == (len(p), 4)
    stream = f.stream(2)
    for t in range(len(p)):
        x, w = stream.update(p[t])
        np.testing.assert_allclose(x, batch.sequence[t], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(w, batch.weights[t], rtol=1e-12, atol=1e-12)
    # positions centred on their running mean and velocities: a shifted performance has the same features
    np.testing.assert_allclose(f.transform(p + shift).sequence, batch.sequence, atol=1e-6)
    # each block's weights share the arms (they sum to 2 for 2 arms), split 0.5 / 0.5 between the blocks
    np.testing.assert_allclose(batch.weights.sum(axis=1), np.full(len(p), 2.0), rtol=1e-12)


def test_features_of_a_larger_gesture_keep_its_centred_positions_and_weigh_the_moving_arm() -> None:
    t = np.linspace(0, 2 * np.pi, 60)
    left = np.stack([0.1 * np.cos(t), 0.1 * np.sin(t), 0.0 * t], axis=1)
    right = np.tile(np.array([0.0, -0.2, -0.3]), (len(t), 1))  # still
    p = np.stack([left, right], axis=1)
    f = StyleFeatures(reach=0.5)
    small, big = f.transform(p), f.transform(2 * p)
    # the spread scales with the gesture: the centred positions are the same once it exceeds the floor
    np.testing.assert_allclose(big.sequence[20:, 0], small.sequence[20:, 0], rtol=1e-9, atol=1e-9)
    # the still arm weighs almost nothing, the moving one almost all: shares 2 (L + e) / (L + 2e), e = 0.025 L
    w = small.final_weights
    assert w[0] == pytest.approx(0.5 * 2 * 1.025 / 1.05) and w[1] == pytest.approx(0.5 * 2 * 0.025 / 1.05)
    assert w[0] == pytest.approx(w[2]) and w[1] == pytest.approx(w[3])


def test_bad_feature_parameters_and_weights_are_refused() -> None:
    with pytest.raises(InvalidInputError, match="reach"):
        StyleFeatures(reach=0.0)
    with pytest.raises(InvalidInputError, match="lag"):
        StyleFeatures(reach=0.5, lag=0)
    with pytest.raises(InvalidInputError, match="position_weight"):
        StyleFeatures(reach=0.5, position_weight=1.5)
    with pytest.raises(InvalidInputError, match="non-negative"):
        OnlineDtw([np.zeros((3, 1, 3))], weights=[[-1.0]])
    with pytest.raises(InvalidInputError, match="shape"):
        OnlineDtw([np.zeros((3, 1, 3))]).update(np.zeros((1, 3)), weights=[1.0, 2.0])
    with pytest.raises(UnknownNameError, match="lengths"):
        dtw_distance(np.zeros((3, 1, 3)), np.zeros((3, 1, 3)), normalisation="max")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="alpha_multi"):
        SpreadRule(alpha_multi=0.0)
    with pytest.raises(InvalidInputError, match="quantile"):
        SpreadRule(quantile=2.0)


def test_dtw_by_lengths_divides_the_full_distance_by_n_plus_m() -> None:
    x = np.zeros((4, 1, 3))
    y = np.ones((6, 1, 3))
    path = dtw_distance(x, y)
    lengths = dtw_distance(x, y, normalisation="lengths")
    # every cell costs sqrt(3); the optimal path has max(n, m) = 6 pairs
    assert path.normalised == pytest.approx(math.sqrt(3)) and path.path_length == 6
    assert lengths.distance == pytest.approx(6 * math.sqrt(3)) and lengths.normalised == pytest.approx(
        6 * math.sqrt(3) / 10
    )


def _rep(exemplars: dict[str, list[np.ndarray]], reach: float | None = 0.5) -> Repertoire:
    rep = Repertoire("human", "paths", reach=reach)
    for label, seqs in exemplars.items():
        for seq in seqs:
            rep.add(rep.behaviour(rep.free_name(label), seq, "", label))
    return rep


def _wave(freq: float, amp: float = 0.1, n: int = 60) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n)
    arm = np.stack([0.2 + 0 * t, amp * np.sin(freq * t), amp * np.cos(freq * t)], axis=1)
    return np.stack([arm, arm * 0.2], axis=1)


def test_the_spread_rule_scales_each_gesture_threshold_by_its_exemplars_spread() -> None:
    rep = _rep({"slow": [_wave(1.0), _wave(1.1), _wave(0.9)], "fast": [_wave(3.0), _wave(3.3)]})
    rec = Recognizer(rep)
    assert isinstance(rec.novelty, SpreadRule) and rec.normalisation == "lengths"
    pair = rec.pairwise
    rule = SpreadRule()
    gesture_of = np.array([rec.names.index(rep[n].label) for n in rec.exemplars])
    performer_of = np.arange(len(gesture_of))  # untagged: each exemplar its own performer
    q = rule.spreads(pair, gesture_of, 2, performer_of)
    # the spread of a gesture is the 0.9 quantile of its exemplars' nearest same-gesture distances
    S = np.fmin(pair, pair.T)
    for c, name in enumerate(rec.names):
        own = np.flatnonzero(gesture_of == c)
        assert own.size >= 2
        nearest = [min(S[a, b] for b in own if b != a) for a in own]
        assert q[c] == pytest.approx(np.quantile(nearest, 0.9)), name
    judge = rule.calibrate(pair, gesture_of, 2, rec.tau, performer_of)
    np.testing.assert_allclose(judge.thresholds, 1.2 * q)
    assert rec.recognize(_wave(1.05)).recognised == "slow" and rec.recognize(_wave(3.1)).recognised == "fast"
    # a gesture far from both (another plane, another speed) is beyond every threshold
    odd = _wave(6.0, amp=0.2)[:, :, [2, 0, 1]]
    verdict = rec.recognize(odd)
    assert verdict.novel and "beyond" in rec.why(verdict), rec.why(verdict)


def test_defaults_follow_the_encoding_and_the_reach() -> None:
    assert isinstance(default_features(Repertoire("h", "cells", grid="g", resolution=0.02)), RawFeatures)
    assert default_features(_rep({"a": [_wave(1.0)]}, reach=0.3)) == StyleFeatures(reach=0.3)
    # no reach recorded: the largest wrist distance of the exemplars
    seq = _wave(1.0)
    estimated = default_features(_rep({"a": [seq]}, reach=None))
    assert isinstance(estimated, StyleFeatures)
    assert estimated.reach == pytest.approx(float(np.linalg.norm(seq, axis=2).max()))
    cells = Recognizer(Repertoire("h", "cells", grid="g", resolution=0.02))
    assert isinstance(cells.novelty, ConfidenceRule) and cells.normalisation == "path"


def test_a_repertoire_keeps_reach_and_labels_in_its_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    rep = _rep({"slow": [_wave(1.0), _wave(1.1)], "fast": [_wave(3.0)]}, reach=0.42)
    back = Repertoire.load(rep.save(tmp_path / "r.npz"))
    assert back.reach == pytest.approx(0.42) and back.labels == ("fast", "slow")
    assert back.names == ("fast", "slow", "slow#2") and [b.label for b in back] == ["fast", "slow", "slow"]
    remapped = back.remapped("other", arm_lengths=(0.5, 1.0))
    assert remapped.reach == pytest.approx(0.84) and remapped.labels == back.labels


def test_removing_a_gesture_and_adding_it_back_reuses_the_cached_pairs() -> None:
    rep = _rep({"slow": [_wave(1.0), _wave(1.1)], "fast": [_wave(3.0), _wave(3.3)], "mid": [_wave(2.0)]})
    rec = Recognizer(rep)
    before = rec.pairwise
    gone = rep.exemplars("mid")
    for b in gone:
        rep.remove(b.name)
    rec.reset()
    assert rec.names == ("fast", "slow") and rec.pairwise.shape == (4, 4)
    for b in gone:
        rep.add(b)
    rec.reset()
    np.testing.assert_array_equal(rec.pairwise, before)
    # the cache holds every pair seen: the same matrix as a fresh recognizer's
    np.testing.assert_allclose(Recognizer(rep).pairwise, before, rtol=1e-12)


def test_the_spread_counts_only_exemplars_by_other_performers() -> None:
    # "slow" by anna twice (two close takes) and by ben once (further): the spread is anna -> ben's
    takes = {"anna": [_wave(1.0), _wave(1.02)], "ben": [_wave(1.3)]}
    rep = Repertoire("human", "paths", reach=0.5)
    for performer, seqs in takes.items():
        for seq in seqs:
            rep.add(rep.behaviour(rep.free_name("slow"), seq, "", "slow", performer))
    rep.add(rep.behaviour("fast", _wave(3.0), "", "fast", "anna"))
    rec = Recognizer(rep)
    S = np.fmin(rec.pairwise, rec.pairwise.T)
    by = {name: rep[name].performer for name in rec.exemplars}
    slow = [k for k, n in enumerate(rec.exemplars) if rep[n].label == "slow"]
    assert len(slow) == 3
    nearest_other = [min(S[a, b] for b in slow if by[rec.exemplars[b]] != by[rec.exemplars[a]]) for a in slow]
    tagged = SpreadRule().spreads(
        rec.pairwise,
        np.array([rec.names.index(rep[n].label) for n in rec.exemplars]),
        2,
        np.array([0 if by[n] == "anna" else 1 for n in rec.exemplars]),
    )
    assert tagged[rec.names.index("slow")] == pytest.approx(np.quantile(nearest_other, 0.9))
    # the two takes by anna are nearer each other than to ben's: untagged, the spread would be smaller
    untagged = SpreadRule().spreads(
        rec.pairwise, np.array([rec.names.index(rep[n].label) for n in rec.exemplars]), 2, np.arange(len(rec.exemplars))
    )
    assert untagged[rec.names.index("slow")] < tagged[rec.names.index("slow")]
    # a gesture by one performer only takes the others' spread
    assert math.isnan(tagged[rec.names.index("fast")])
