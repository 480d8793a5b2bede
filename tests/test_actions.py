"""Parametric actions with object context (seed 001 §II) on synthetic pushes of a box."""

from __future__ import annotations

from collections import Counter
from functools import cache

import numpy as np
import pytest
from hmmlearn.hmm import GaussianHMM
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq
from scipy.signal import savgol_filter
from scipy.stats import multivariate_normal

from kinretarget.actions import (
    DIRECTIONS,
    ActionLearner,
    ActionModel,
    ActionParams,
    CoverParams,
    MergeParams,
    ObjectDemo,
    SegmentParams,
    SyntheticPush,
    VectorisedGaussianHMM,
    cover_path,
    kl_divergence,
    longest_common_substring,
    min_jerk,
    primitive_graph,
    push_duration,
    push_set,
    segment_motion,
    state_changes,
    synthetic_push,
)
from kinretarget.actions.decode import Decoder, OnlineViterbi
from kinretarget.actions.smoothing import savgol
from kinretarget.errors import InvalidInputError, UnknownNameError

DISTANCES = (0.06, 0.12, 0.2, 0.3)  # [m]
RATE = 100.0  # [Hz]


def _crossing(push: SyntheticPush, threshold: float) -> tuple[float, float]:
    """When the noise-free minimum-jerk speed of ``push`` rises above and falls below ``threshold`` [s]."""
    duration = push_duration(push.distance)
    scale = 30.0 * push.distance / duration  # speed = scale * s² (1 - s)²
    s = brentq(lambda x: scale * x * x * (1 - x) ** 2 - threshold, 1e-9, 0.5)
    return push.t_start + s * duration, push.t_stop - s * duration


# -- segmentation --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("noise", "frames"), [(0.0, 2), (0.001, 3)])
@pytest.mark.parametrize("distance", [0.05, 0.15, 0.4])
def test_segmentation_finds_when_the_object_moves(noise: float, frames: int, distance: float) -> None:
    push = synthetic_push("left", distance, np.random.default_rng(3), noise=noise)
    segment = segment_motion(push.demo)
    t1, t2 = _crossing(push, segment.threshold)
    assert abs(segment.times[0] - t1) <= frames / RATE and abs(segment.times[-1] - t2) <= frames / RATE
    assert not segment.still_moving
    # translated to start at the origin: the box's travel between the crossings, from 0, along +y
    assert np.allclose(segment.smoothed[0], 0.0)
    s = (t1 - push.t_start) / push_duration(distance)
    travel = distance * (1.0 - 2.0 * float(min_jerk(np.array(s))))
    assert np.allclose(segment.positions[-1], [0.0, travel, 0.0], atol=0.01 * distance + 4 * noise)
    assert segment.arc_length == pytest.approx(distance, rel=0.05)
    assert segment.hand is not None and segment.hand.shape == segment.positions.shape


def test_spurious_motion_is_discarded() -> None:
    push = synthetic_push("forward", 0.2, np.random.default_rng(1), noise=0.0)
    P = push.demo.positions.copy()
    P[10:14] += [0.0, 0.0, 0.01]  # a 40 ms marker glitch while the box rests
    segment = segment_motion(ObjectDemo(P, push.demo.times))
    assert segment.times[0] > push.t_start  # the push, not the glitch
    t1, _ = _crossing(push, segment.threshold)
    assert abs(segment.times[0] - t1) <= 2 / RATE


def test_bad_demonstrations_are_refused() -> None:
    rng = np.random.default_rng(0)
    still = np.full((200, 3), 0.5) + rng.normal(0.0, 0.0005, (200, 3))
    with pytest.raises(InvalidInputError, match="never moves"):
        segment_motion(ObjectDemo.at_rate(still, RATE))
    push = synthetic_push("back", 0.2, rng, noise=0.0)
    times = push.demo.times.copy()
    times[50] = times[49]
    with pytest.raises(InvalidInputError, match="strictly increasing"):
        ObjectDemo(push.demo.positions, times)
    P = push.demo.positions.copy()
    P[7, 1] = np.nan
    with pytest.raises(InvalidInputError, match="NaN"):
        ObjectDemo(P, push.demo.times)
    with pytest.raises(InvalidInputError, match="min_frames"):
        segment_motion(ObjectDemo.at_rate(push.demo.positions[:6], RATE))
    with pytest.raises(InvalidInputError, match=r"shape \(T, 3\)"):
        ObjectDemo.at_rate(np.zeros((50, 2)), RATE)
    with pytest.raises(InvalidInputError, match="frames, the times"):
        ObjectDemo(push.demo.positions[:-1], push.demo.times)


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: SegmentParams(relative_speed=1.5), "SegmentParams.relative_speed"),
        (lambda: SegmentParams(min_speed=-0.1), "SegmentParams.min_speed"),
        (lambda: SegmentParams(min_frames=True), "SegmentParams.min_frames"),
        (lambda: CoverParams(arc_step=0.0), "CoverParams.arc_step"),
        (lambda: CoverParams(covariance_floor=float("nan")), "CoverParams.covariance_floor"),
        (lambda: MergeParams(kl_threshold="2"), "MergeParams.kl_threshold"),  # type: ignore[arg-type]
        (lambda: ActionParams(cover=MergeParams()), "ActionParams.cover"),  # type: ignore[arg-type]
    ],
)
def test_bad_parameters_name_their_field(make: object, field: str) -> None:
    with pytest.raises(InvalidInputError, match=field.replace(".", r"\.")):
        make()  # type: ignore[operator]


# -- Algorithm 1 --------------------------------------------------------------------------------------------------
def test_the_gaussians_lie_on_the_path_and_cover_it() -> None:
    # a quarter circle of radius 0.3 m: 0.47 m of arc, 24 Gaussians of 2 cm
    a = np.linspace(0.0, np.pi / 2, 400)
    P = 0.3 * np.column_stack([np.sin(a), 1.0 - np.cos(a), np.zeros_like(a)])
    arc = 0.3 * a
    c = cover_path(P, arc, CoverParams(arc_step=0.02))
    assert c.n_gaussians == 24
    # each mean is within the sagitta of its 2 cm piece of the circle (0.17 mm)
    radius = np.linalg.norm(c.means - [0.0, 0.3, 0.0], axis=1)
    assert np.all(np.abs(radius - 0.3) < 2e-4)
    assert np.all(np.diff(np.arctan2(c.means[:, 0], 0.3 - c.means[:, 1])) > 0)  # in path order
    assert np.sum(c.arc_ends - c.arc_starts) == pytest.approx(arc[-1])
    # the floor makes every covariance positive definite, though the path lies in the plane z = 0
    assert np.all(np.linalg.eigvalsh(c.covariances)[:, 0] >= 0.002**2 * (1 - 1e-9))


@settings(max_examples=60, deadline=None)
@given(
    steps=st.lists(st.floats(0.0, 0.03), min_size=2, max_size=120),
    theta=st.floats(0.005, 0.2),
    seed=st.integers(0, 2**16),
)
def test_the_pieces_tile_the_arc_length(steps: list[float], theta: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(len(steps), 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    P = np.concatenate([[[0.0, 0.0, 0.0]], np.cumsum(np.array(steps)[:, None] * directions, axis=0)])
    arc = np.concatenate([[0.0], np.cumsum(steps)])
    if arc[-1] <= 0.0:
        return
    c = cover_path(P, arc, CoverParams(arc_step=theta))
    assert np.sum(c.arc_ends - c.arc_starts) == pytest.approx(arc[-1], rel=1e-9, abs=1e-12)
    assert np.all(c.arc_ends > c.arc_starts) and c.arc_starts[0] == 0.0
    assert c.counts.sum() == P.shape[0] and np.all(c.counts >= 1)
    assert np.all(np.diff(c.labels) >= 0)  # each piece is one stretch of the path
    # a piece is at most 1.5 θ long unless the path stepped over one (a step longer than θ)
    assert np.all(c.arc_ends - c.arc_starts <= 1.5 * theta + max(steps) + 1e-12)


# -- Kullback-Leibler and the merge -----------------------------------------------------------------------------------
def _spd(rng: np.random.Generator, scale: float) -> np.ndarray:
    A = rng.normal(size=(3, 3)) * scale
    return A @ A.T + scale**2 * np.eye(3)


def test_the_divergence_matches_monte_carlo() -> None:
    rng = np.random.default_rng(7)
    mp, mq = rng.normal(size=3) * 0.02, rng.normal(size=3) * 0.02
    Sp, Sq = _spd(rng, 0.01), _spd(rng, 0.015)
    x = rng.multivariate_normal(mp, Sp, size=200_000)
    estimate = np.mean(multivariate_normal(mp, Sp).logpdf(x) - multivariate_normal(mq, Sq).logpdf(x))
    exact = kl_divergence(mp, Sp, mq, Sq)
    assert exact == pytest.approx(estimate, rel=0.02)
    assert kl_divergence(mp, Sp, mp, Sp) == pytest.approx(0.0, abs=1e-9)
    assert kl_divergence(mq, Sq, mp, Sp) != pytest.approx(exact, rel=0.05)  # not symmetrised
    with pytest.raises(InvalidInputError, match="positive definite"):
        kl_divergence(mp, -Sp, mq, Sq)


def test_merging_an_identical_sequence_adds_no_state() -> None:
    push = synthetic_push("right", 0.25, np.random.default_rng(2), noise=0.002)
    segment = segment_motion(push.demo)
    covering = cover_path(segment.positions, segment.arc_lengths)
    model = ActionModel(CoverParams().covariance_floor)
    first = model.merge(covering, 2.0)
    assert first.added == covering.n_gaussians == model.n_states and first.states == tuple(range(model.n_states))
    means = model.means.copy()
    again = model.merge(covering, 2.0)
    assert again.added == 0 and all(again.merged) and again.states == first.states
    assert np.allclose(again.divergences, 0.0, atol=1e-9)
    assert np.allclose(model.means, means)  # pooling a copy of the frames keeps the Gaussians
    T = model.transition_matrix()
    assert np.allclose(T.sum(axis=1), 1.0) and np.allclose(np.tril(T, -1), 0.0)  # left-right


def test_the_vectorised_emissions_are_hmmlearns() -> None:
    rng = np.random.default_rng(4)
    means = rng.normal(size=(5, 3)) * 0.05
    covs = np.array([_spd(rng, 0.01) for _ in range(5)])
    ours = VectorisedGaussianHMM(n_components=5, covariance_type="full", init_params="", params="")
    theirs = GaussianHMM(n_components=5, covariance_type="full", init_params="", params="")
    for hmm in (ours, theirs):
        hmm.n_features = 3
        hmm.startprob_ = np.full(5, 0.2)
        hmm.transmat_ = np.full((5, 5), 0.2)
    ours.set_gaussians(means, covs)
    theirs.means_, theirs.covars_ = means, covs
    X = rng.normal(size=(40, 3)) * 0.05
    assert np.allclose(ours._compute_log_likelihood(X), theirs._compute_log_likelihood(X))
    assert np.array_equal(ours.decode(X)[1], theirs.decode(X)[1])


@settings(max_examples=60, deadline=None)
@given(
    st.integers(5, 80),
    st.integers(2, 15),
    st.integers(0, 3),
    st.integers(0, 1),
    st.floats(1e-3, 1.0),
    st.integers(0, 99),
)
def test_the_smoothing_operators_are_scipys(
    frames: int, half: int, order: int, deriv: int, step: float, seed: int
) -> None:
    window = min(2 * half + 1, frames if frames % 2 else frames - 1)
    order = min(order, window - 1)
    X = np.random.default_rng(seed).normal(size=(frames, 3)).cumsum(axis=0)
    theirs = savgol_filter(X, window, order, deriv=deriv, delta=step, axis=0, mode="interp")
    assert np.allclose(savgol(X, window, order, deriv, step), theirs, rtol=1e-9, atol=1e-9 * np.abs(theirs).max())


def test_the_smoothing_refuses_a_window_it_cannot_fit() -> None:
    with pytest.raises(InvalidInputError, match="odd window"):
        savgol(np.zeros((4, 3)), 5, 2)
    with pytest.raises(InvalidInputError, match="odd window"):
        savgol(np.zeros((10, 3)), 4, 2)


def test_the_online_viterbi_finds_hmmlearns_paths_as_the_sequence_grows() -> None:
    learner, pushes = _learnt()
    decoder = Decoder(learner.model)
    online = OnlineViterbi(decoder)
    rng = np.random.default_rng(5)
    for i, push in enumerate(pushes[:4]):
        X = segment_motion(push.demo).positions
        # grow, shrink and grow again under one key, as an online segment's end does
        for n in [*sorted(rng.choice(np.arange(1, X.shape[0] + 1), size=6, replace=False).tolist()), 3, X.shape[0]]:
            assert np.array_equal(online.decode(X[:n], key=i), decoder.decode(X[:n])[1])
    with pytest.raises(InvalidInputError, match="no frames"):
        online.decode(np.zeros((0, 3)), key=0)


# -- strings, primitives, classes -------------------------------------------------------------------------------------
def test_strings_and_their_longest_common_substring() -> None:
    assert state_changes([3, 3, 1, 1, 1, 4, 3, 3]) == (3, 1, 4, 3)
    assert longest_common_substring((1, 2, 3, 4, 9), (0, 2, 3, 4, 5)) == (2, 3, 4)
    assert longest_common_substring((1, 2), (3, 4)) == ()


def test_a_start_shared_by_every_class_does_not_join_them() -> None:
    # 001 Fig. 3: every action starts with primitive 1 (state 0 here); forward, left and a single back push
    strings = [(0, 1, 2, 3), (0, 1, 2, 3, 4, 5), (0, 10, 11), (0, 10, 11, 12, 13), (0, 20, 21)]
    graph = primitive_graph(strings, origin_states=frozenset({0}))
    assert graph.primitives.index((0,)) in graph.common_starts
    assert graph.classes[0] == graph.classes[1] and graph.classes[2] == graph.classes[3]
    assert len(set(graph.classes)) == 3
    # overlapping primitives of one direction (20, 30 and 40 cm pushes) are one class
    one = [(1, 2, 3), (1, 2, 3, 4, 5), (1, 2, 3, 4, 5, 6, 7), (1, 2, 9)]
    assert len(set(primitive_graph(one, origin_states=frozenset({1})).classes)) == 1
    assert len(set(primitive_graph(one).classes)) == 2  # any state may start: (1, 2) splits the last off


# -- the learner: 001 §III --------------------------------------------------------------------------------------------
@cache
def _learnt() -> tuple[ActionLearner, tuple[SyntheticPush, ...]]:
    pushes = tuple(push_set(np.random.default_rng(11), DISTANCES, noise=0.002))
    learner = ActionLearner()
    learner.fit([p.demo for p in pushes])
    return learner, pushes


def test_four_directions_make_four_classes_whatever_the_distance() -> None:
    learner, pushes = _learnt()
    assert len(learner.classes) == 4
    for label in learner.classes:
        directions = Counter(pushes[i].direction for i in learner.members(label))
        assert len(directions) == 1 and sum(directions.values()) == len(DISTANCES)


def test_the_parameter_is_the_distance() -> None:
    learner, pushes = _learnt()
    truth = np.array([p.distance for p in pushes])
    parameter = np.array([s.arc_length for s in learner.segments])
    assert np.all(np.abs(parameter / truth - 1.0) < 0.08)
    final = np.array([learner.model.reaches[s[-1]] for s in learner.strings])
    assert np.corrcoef(final, truth)[0, 1] > 0.98  # 001's reading: the final state's arc length
    assert learner.parameter_of(pushes[0].demo) == pytest.approx(parameter[0])


def test_a_new_push_is_classified_online() -> None:
    learner, pushes = _learnt()
    label_of = {pushes[learner.members(k)[0]].direction: k for k in learner.classes}
    rng = np.random.default_rng(99)
    for direction in DIRECTIONS:
        push = synthetic_push(direction, 0.17, rng, noise=0.002)
        assert learner.classify(push.demo).label == label_of[direction]
        learner.reset()
        verdicts = [learner.update(p, t) for p, t in zip(push.demo.positions, push.demo.times, strict=True)]
        assert verdicts[5] is None  # the box rests
        # each frame's verdict is what classifying the frames so far from scratch says
        seen = [n for n, v in enumerate(verdicts, start=1) if v is not None]
        for n in [*seen[:: max(1, len(seen) // 6)], len(verdicts)]:
            v, fresh = verdicts[n - 1], learner.classify(ObjectDemo(push.demo.positions[:n], push.demo.times[:n]))
            assert v is not None and (v.label, v.states, v.parameter) == (fresh.label, fresh.states, fresh.parameter)
        final = verdicts[-1]
        assert final is not None and final.label == label_of[direction]
        assert final.parameter == pytest.approx(0.17, rel=0.08)
    assert len(learner.segments) == 4 * len(DISTANCES)  # classifying learnt nothing


def test_presenting_a_push_classifies_it_as_it_comes() -> None:
    learner = ActionLearner()
    rng = np.random.default_rng(5)
    first = learner.present(synthetic_push("forward", 0.2, rng).demo)
    assert first.label == 0 and first.merge is not None and first.merge.added == learner.model.n_states
    shorter = learner.present(synthetic_push("forward", 0.1, rng).demo)
    assert shorter.label == 0 and shorter.merge is not None and shorter.merge.added == 0
    assert learner.present(synthetic_push("left", 0.15, rng).demo).label == 1
    assert learner.present(synthetic_push("forward", 0.3, rng).demo).label == 0


def test_a_class_gives_an_object_path_of_any_distance() -> None:
    learner, pushes = _learnt()
    for label in learner.classes:
        unit = np.array(DIRECTIONS[pushes[learner.members(label)[0]].direction])
        gaussians = learner.class_gaussians(label)
        assert np.all(np.diff(gaussians.arcs) >= 0) and gaussians.means @ unit == pytest.approx(
            gaussians.arcs, abs=0.01
        )
        for distance in (0.1, 0.5):  # within what was seen, and beyond it
            path = learner.object_path(label, distance, n_points=30)
            assert path.shape == (30, 3) and np.allclose(path[0], 0.0)
            assert np.linalg.norm(np.diff(path, axis=0), axis=1).sum() == pytest.approx(distance, rel=1e-3)
            assert np.allclose(path[-1], distance * unit, atol=0.01)
    with pytest.raises(UnknownNameError, match="action class"):
        learner.object_path(99, 0.2)
    with pytest.raises(InvalidInputError, match="distance"):
        learner.object_path(learner.classes[0], -0.1)


def test_the_learner_refuses_bad_input() -> None:
    learner = ActionLearner()
    push = synthetic_push("left", 0.2, np.random.default_rng(0))
    with pytest.raises(InvalidInputError, match="nothing learnt"):
        learner.classify(push.demo)
    assert learner.update(push.demo.positions[0], 0.0) is None
    with pytest.raises(InvalidInputError, match="not after"):
        learner.update(push.demo.positions[1], 0.0)
    with pytest.raises(InvalidInputError, match="NaN"):
        learner.update([np.nan, 0.0, 0.0], 1.0)
    with pytest.raises(InvalidInputError, match="ActionParams"):
        ActionLearner(params=SegmentParams())  # type: ignore[arg-type]
    with pytest.raises(UnknownNameError, match="push direction"):
        synthetic_push("up", 0.2, np.random.default_rng(0))  # type: ignore[arg-type]


# -- the common learner interface -----------------------------------------------------------------------------------
def test_the_actions_are_a_behaviour_learner_of_object_motion() -> None:
    from kinretarget.actions import ActionBehaviours
    from kinretarget.learner import INPUT_KINDS, BehaviourLearner, Verdict

    _, pushes = _learnt()
    rate = 1.0 / float(np.median(np.diff(pushes[0].demo.times)))
    unlabelled = ActionBehaviours(rate)
    assert isinstance(unlabelled, BehaviourLearner) and unlabelled.input_kind in INPUT_KINDS
    assert unlabelled.fit([p.demo for p in pushes]) == ("behaviour-0", "behaviour-1", "behaviour-2", "behaviour-3")
    named = ActionBehaviours(rate)
    names = named.fit([p.demo for p in pushes], [p.direction for p in pushes])
    assert sorted(names) == sorted(DIRECTIONS)
    rng = np.random.default_rng(21)
    for direction in DIRECTIONS:
        push = synthetic_push(direction, 0.15, rng, noise=0.002)
        whole = named.recognize(push.demo)
        assert isinstance(whole, Verdict) and whole.recognised == direction and not whole.novel
        assert np.all((whole.confidences >= 0.0) & (whole.confidences <= 1.0))
        assert whole.parameter == pytest.approx(0.15, rel=0.08)
        named.reset()
        for x in push.demo.positions:
            confidences = named.update(x)
        online = named.result()
        np.testing.assert_array_equal(confidences, online.confidences)
        assert online.recognised == direction and online.parameter == pytest.approx(0.15, rel=0.08)
    with pytest.raises(InvalidInputError, match="known action"):
        named.learn("again")  # the last push was a known action
    with pytest.raises(InvalidInputError, match="2 names"):
        named.fit([p.demo for p in pushes[:3]], ["a", "b"])


def test_an_unknown_action_is_novel_until_it_is_learnt_by_name() -> None:
    from kinretarget.actions import ActionBehaviours

    rng = np.random.default_rng(8)
    known = push_set(rng, DISTANCES, directions=("forward", "left", "back"), noise=0.002)
    rate = 1.0 / float(np.median(np.diff(known[0].demo.times)))
    behaviours = ActionBehaviours(rate)
    behaviours.fit([p.demo for p in known], [p.direction for p in known])
    with pytest.raises(InvalidInputError, match="nothing seen"):
        behaviours.learn("right")
    new = synthetic_push("right", 0.2, rng, noise=0.002)
    for x in new.demo.positions:
        behaviours.update(x)
    assert behaviours.result().novel and behaviours.result().recognised is None
    behaviours.learn("right")
    assert sorted(behaviours.names) == ["back", "forward", "left", "right"]
    assert behaviours.recognize(synthetic_push("right", 0.1, rng, noise=0.002).demo).recognised == "right"
