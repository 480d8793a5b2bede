"""Movement sequences of seed 000: base primitives, specializers, HMM sequence learners, on the real hoap model."""

from __future__ import annotations

import itertools
import json
import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import kinretarget as kr
from kinretarget.atomic import atomic_savez
from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.files import with_metadata
from kinretarget.learner import INPUT_KINDS, BehaviourLearner, Verdict, unlabelled_name
from kinretarget.sequences import (
    AEROBIC_SEQUENCES,
    FORMAT,
    AerobicSequence,
    GramTable,
    HierarchyParams,
    LearnerParams,
    MovementSequences,
    OnlineSegmenter,
    PrimitiveParams,
    Segment,
    SequenceLearners,
    SpecializerParams,
    SpecializerPool,
    frame_joints,
    perform,
    performance_trajectory,
    reconstruct,
    segment_movement,
    shoulder_primitives,
)
from kinretarget.sequences.hmm import OnlineForward, expected_counts, forward, log_likelihoods
from kinretarget.sequences.ordering import OnlineOrder, grouped
from kinretarget.sequences.plots import plot_reconstruction

RATE = 100.0
DT = 1.0 / RATE
NOISE = math.radians(1.0)


@cache
def hoap() -> kr.Robot:
    return kr.load_robot("hoap")


def _sequence(name: str) -> AerobicSequence:
    return next(s for s in AEROBIC_SEQUENCES if s.name == name)


def _minimum_jerk(q0: np.ndarray, q1: np.ndarray, n: int) -> np.ndarray:
    u = np.linspace(0.0, 1.0, n)[:, None]
    return q0 + (q1 - q0) * (10 * u**3 - 15 * u**4 + 6 * u**5)


def _arm_movement(seed: int, sigma: float) -> np.ndarray:
    """Three shoulder joints: still, two movements of half a second, still; Gaussian noise ``sigma`` [rad]."""
    rng = np.random.default_rng(seed)
    a, b, c = np.zeros(3), np.radians([0.0, 90.0, 0.0]), np.radians([-150.0, 20.0, 10.0])
    Q = np.concatenate([np.tile(a, (20, 1)), _minimum_jerk(a, b, 50), np.tile(b, (10, 1)), _minimum_jerk(b, c, 50)])
    return Q + rng.normal(0.0, sigma, Q.shape)


def _segments_online(Q: np.ndarray, params: PrimitiveParams) -> list[Segment]:
    seg = OnlineSegmenter(Q.shape[1], GramTable(DT), params)
    out = [s for q in Q if (s := seg.push(q)) is not None]
    last = seg.finish()
    assert last is not None
    return [*out, last]


# -- base primitives (§3.1) -------------------------------------------------------------------------------
@given(
    seed=st.integers(0, 10_000), sigma=st.sampled_from([0.0, 0.005, 0.02, 0.05]), bound=st.sampled_from([0.03, 0.12])
)
def test_online_and_whole_segmentation_agree_bit_for_bit(seed: int, sigma: float, bound: float) -> None:
    Q = _arm_movement(seed, sigma)
    params = PrimitiveParams(error_bound=bound)
    whole = segment_movement(Q, GramTable(DT), params)
    online = _segments_online(Q, params)
    assert len(whole) == len(online) > 0
    for a, b in zip(whole, online, strict=True):
        assert (a.start, a.stop, a.moving) == (b.start, b.stop, b.moving)
        assert np.array_equal(a.parameters, b.parameters) and a.fit_error == b.fit_error


@given(seed=st.integers(0, 10_000), sigma=st.sampled_from([0.0, 0.01, 0.03]), bound=st.sampled_from([0.02, 0.06, 0.12]))
def test_segments_cover_the_movement_and_fit_within_the_bound(seed: int, sigma: float, bound: float) -> None:
    Q = _arm_movement(seed, sigma)
    params = PrimitiveParams(error_bound=bound)
    segments = segment_movement(Q, GramTable(DT), params)
    assert segments and segments[0].start == 0 and segments[-1].stop == Q.shape[0] - 1
    for before, after in itertools.pairwise(segments):
        assert after.start == before.stop  # the boundary frame is shared: the new model starts at the last valid one
    tested = [s for s in segments if s.n_frames >= params.min_frames]
    assert tested
    for s in tested:
        rms = float(np.sqrt(np.mean(np.sum((Q[s.start : s.stop + 1] - s.path()) ** 2, axis=1))))
        assert rms == pytest.approx(s.fit_error, abs=1e-6)  # [rad]: the sums' rounding
        assert rms <= bound + 1e-6
    R = reconstruct(segments, Q.shape[0], 3)
    assert not np.isnan(R).any()


def test_a_linear_velocity_is_one_segment_with_its_velocity_and_slope() -> None:
    tau = (np.arange(60) * DT)[:, None]
    v0, slope = np.array([1.0, -0.5, 0.2]), np.array([-2.0, 3.0, 0.5])  # [rad/s], [rad/s²]
    q0 = np.array([0.1, 0.2, -0.3])
    Q = q0 + v0 * tau + 0.5 * slope * tau**2
    # the fit error comes from running sums: below about 1e-7 rad it is rounding
    (only,) = segment_movement(Q, GramTable(DT), PrimitiveParams(error_bound=1e-5))
    assert (only.start, only.stop) == (0, 59) and only.fit_error < 1e-6
    np.testing.assert_allclose(only.velocity, v0, atol=1e-8)
    np.testing.assert_allclose(only.slope, slope, atol=1e-6)
    np.testing.assert_allclose(only.q_final, Q[-1], atol=1e-9)
    w = PrimitiveParams().slope_weight
    np.testing.assert_allclose(only.parameters, np.concatenate([q0, Q[-1], w * slope]), atol=1e-6)


def test_a_change_of_velocity_model_starts_a_new_segment_there() -> None:
    t = np.arange(40) * DT
    first = np.stack([0.8 * t, 0 * t, 0 * t], axis=1)
    second = first[-1] + np.stack([-1.5 * t[1:], 1.0 * t[1:], 0 * t[1:]], axis=1)
    Q = np.concatenate([first, second])  # a corner at frame 39
    segments = segment_movement(Q, GramTable(DT), PrimitiveParams(error_bound=0.002, min_travel=0.1))
    assert len(segments) == 2
    assert abs(segments[0].stop - 39) <= 2
    assert all(s.moving for s in segments)


def test_a_still_arm_is_a_hold_that_activates_no_specializer() -> None:
    Q = np.tile(np.radians([10.0, 20.0, 0.0]), (200, 1)) + np.random.default_rng(3).normal(0, NOISE, (200, 3))
    segments = segment_movement(Q, GramTable(DT), PrimitiveParams())
    assert len(segments) == 1 and not segments[0].moving


def test_the_reconstruction_plot_is_written(tmp_path: Path) -> None:
    robot = hoap()
    left = shoulder_primitives(robot)[0]
    X = perform(robot, _sequence("jumping-jack"), noise=NOISE, rng=np.random.default_rng(0))
    Q = left.configurations(X)
    segments = segment_movement(Q, GramTable(DT), PrimitiveParams())
    png = plot_reconstruction(left, Q, segments, tmp_path / "fig4.png", title="jumping-jack")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    with pytest.raises(InvalidInputError, match=r"\(T, 3\)"):
        plot_reconstruction(left, Q[:, :2], segments, tmp_path / "bad.png")


def test_the_shoulder_primitives_own_three_shoulder_joints_per_arm() -> None:
    robot = hoap()
    prims = shoulder_primitives(robot)
    assert [p.name for p in prims] == ["left shoulder", "right shoulder"]
    frame = frame_joints(robot)
    for p, side in zip(prims, ("left", "right"), strict=True):
        assert p.joints == robot.arm(side).joint_names[:3]
        assert [frame[c] for c in p.columns] == list(p.joints)


# -- specializers (§3.2) ------------------------------------------------------------------------------------
def test_a_specializer_within_the_threshold_moves_toward_the_vector() -> None:
    pool = SpecializerPool(2, SpecializerParams(pool_size=4, d_thresh=0.5, alpha=0.25))
    rng = np.random.default_rng(7)
    first = pool.present(np.array([1.0, 0.0]), rng, duration=0.8)
    assert first.event == "assigned" and pool.n_assigned == 1 and first.distance == math.inf
    again = pool.present(np.array([1.2, 0.0]), rng, duration=0.4)
    assert again.event == "matched" and again.index == first.index
    np.testing.assert_allclose(pool.centres[first.index], [1.0 + 0.25 * 0.2, 0.0], atol=1e-15)
    assert pool.durations[first.index] == pytest.approx(0.8 + 0.25 * (0.4 - 0.8), abs=1e-15)  # the same rule [s]
    far = pool.present(np.array([3.0, 0.0]), rng)
    assert far.event == "assigned" and far.index != first.index and pool.n_assigned == 2
    np.testing.assert_array_equal(pool.centres[far.index], [3.0, 0.0])


def test_a_free_specializer_is_picked_by_the_generator_given() -> None:
    picks = set()
    for seed in range(20):
        pool = SpecializerPool(1, SpecializerParams(pool_size=15))
        a = pool.present(np.array([0.0]), np.random.default_rng(seed)).index
        b = SpecializerPool(1, SpecializerParams(pool_size=15)).present(np.array([0.0]), np.random.default_rng(seed))
        assert a == b.index  # the same seed, the same pick
        picks.add(a)
    assert len(picks) > 5  # and it is a random pick, not the first free one


def test_a_full_pool_gives_a_far_vector_to_its_nearest_specializer() -> None:
    pool = SpecializerPool(1, SpecializerParams(pool_size=2, d_thresh=0.1, alpha=0.5))
    rng = np.random.default_rng(0)
    a = pool.present(np.array([0.0]), rng).index
    b = pool.present(np.array([1.0]), rng).index
    assert pool.classify(np.array([5.0])) == b  # full: what learning would activate
    act = pool.present(np.array([5.0]), rng)
    assert act.event == "overflow" and act.index == b and pool.overflows == 1
    assert pool.centres[b, 0] == pytest.approx(3.0) and pool.centres[a, 0] == 0.0
    free = SpecializerPool(1, SpecializerParams(pool_size=3, d_thresh=0.1))
    free.present(np.array([0.0]), rng)
    assert free.classify(np.array([5.0])) == -1  # a free one would be assigned: unknown to recognition


# -- HMMs (§3.3) ---------------------------------------------------------------------------------------------
def _random_hmm(rng: np.random.Generator, N: int, M: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return rng.dirichlet(np.ones(N)), rng.dirichlet(np.ones(N), N), rng.dirichlet(np.ones(M), N)


def test_the_probabilities_of_all_sequences_of_a_length_sum_to_one() -> None:
    rng = np.random.default_rng(1)
    pi, A, B = _random_hmm(rng, 3, 4)
    total = sum(
        math.exp(log_likelihoods(pi[None], A[None], B[None], np.array(o))[0])
        for o in itertools.product(range(4), repeat=4)
    )
    assert total == pytest.approx(1.0, abs=1e-12)


@given(seed=st.integers(0, 10_000), length=st.integers(1, 30))
def test_the_online_forward_steps_to_the_batch_log_likelihoods(seed: int, length: int) -> None:
    rng = np.random.default_rng(seed)
    H, N, M = 4, 5, 7
    pis, As, Bs = zip(*(_random_hmm(rng, N, M) for _ in range(H)), strict=True)
    pi, A, B = np.stack(pis), np.stack(As), np.stack(Bs)
    obs = rng.integers(0, M, length)
    online = OnlineForward(pi, A, B)
    for o in obs:
        ll = online.step(int(o))
    batch = log_likelihoods(pi, A, B, obs)
    np.testing.assert_array_equal(ll, batch)
    one = np.array([np.log(forward(pi[h], A[h], B[h], obs)[1]).sum() for h in range(H)])
    np.testing.assert_allclose(one, batch, rtol=1e-12)


def test_the_recursions_match_hmmlearn() -> None:
    hmm = pytest.importorskip("hmmlearn.hmm", reason="hmmlearn (the dev extra) is the reference implementation")
    rng = np.random.default_rng(5)
    N, M = 4, 6
    pi, A, B = _random_hmm(rng, N, M)
    obs = rng.integers(0, M, 25)
    ref = hmm.CategoricalHMM(n_components=N, n_features=M, n_iter=1, init_params="", params="ste", tol=-np.inf)
    ref.startprob_, ref.transmat_, ref.emissionprob_ = pi.copy(), A.copy(), B.copy()
    assert log_likelihoods(pi[None], A[None], B[None], obs)[0] == pytest.approx(ref.score(obs[:, None]), abs=1e-10)
    counts = expected_counts(pi, A, B, obs)
    ref.fit(obs[:, None])  # one Baum-Welch step, maximum likelihood (hmmlearn's default priors are flat)
    np.testing.assert_allclose(counts.start / counts.start.sum(), ref.startprob_, atol=1e-10)
    np.testing.assert_allclose(counts.transitions / counts.transitions.sum(1, keepdims=True), ref.transmat_, atol=1e-10)
    np.testing.assert_allclose(counts.emissions / counts.emissions.sum(1, keepdims=True), ref.emissionprob_, atol=1e-10)
    assert counts.emissions.sum() == pytest.approx(len(obs), abs=1e-9)


def test_the_winner_learns_and_the_others_stay() -> None:
    learners = SequenceLearners(8, LearnerParams(n_learners=3, n_states=4, prior=0.1), np.random.default_rng(2))
    seq = np.array([1, 2, 3, 4, 1, 2, 3, 4])
    h, before = learners.winner(seq)
    assert h == int(np.argmax(before))
    other = learners.log_likelihoods(np.array([5, 6, 7, 5]))
    learners.update(h, seq)
    after = learners.log_likelihoods(seq)
    assert after[h] > before[h] + 3.0  # nats: it now explains the sequence far better
    np.testing.assert_array_equal(np.delete(after, h), np.delete(before, h))
    assert learners.log_likelihoods(np.array([5, 6, 7, 5]))[h] < other[h]  # and other sequences less
    assert learners.wins.tolist() == [int(k == h) for k in range(3)]


# -- the order of the symbols -------------------------------------------------------------------------------
def _ending_at(stop: int) -> Segment:
    z = np.zeros(3)
    z.setflags(write=False)
    return Segment(max(stop - 5, 0), stop, DT, z, z, z, z, 0.0, True, np.zeros(9))


def test_movements_made_together_are_ordered_by_primitive() -> None:
    events = [(1, _ending_at(10)), (0, _ending_at(12)), (1, _ending_at(40)), (0, _ending_at(80)), (0, _ending_at(41))]
    order = [(k, e.stop) for k, e in grouped(events, window=5)]
    assert order == [(0, 12), (1, 10), (0, 41), (1, 40), (0, 80)]
    assert [(k, e.stop) for k, e in grouped(events, window=0)] == [(1, 10), (0, 12), (1, 40), (0, 41), (0, 80)]


@given(
    stops=st.lists(st.tuples(st.integers(0, 2), st.integers(1, 199)), min_size=0, max_size=25, unique=True),
    window=st.integers(0, 30),
)
def test_the_online_order_releases_the_whole_order(stops: list[tuple[int, int]], window: int) -> None:
    T = 200
    events = sorted(((k, _ending_at(stop)) for k, stop in stops), key=lambda e: (e[1].stop, e[0]))
    online = OnlineOrder(window)
    released: list[tuple[int, int]] = []
    for t in range(T):
        for k, e in events:
            if e.stop == t - 1:  # a segment closed at frame t ends at t - 1
                online.push((k, e))
        released += [(k, e.stop) for k, e in online.ready(t)]
        assert all(stop <= t - 1 for _, stop in released)
    last = [(k, e) for k, e in events if e.stop == T - 1]
    released += [(k, e.stop) for k, e in online.finish(last)]
    assert released == [(k, e.stop) for k, e in grouped(events, window)]


# -- the hierarchy ---------------------------------------------------------------------------------------------
def _hierarchy(seed: int = 0, n_learners: int = 10) -> MovementSequences:
    params = HierarchyParams(learner=LearnerParams(n_learners=n_learners))
    return MovementSequences.for_robot(hoap(), rng=np.random.default_rng(seed), params=params)


def _takes(names: tuple[str, ...], n: int, seed: int, noise: float = NOISE) -> list[tuple[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(name, perform(hoap(), _sequence(name), noise=noise, rng=rng)) for _ in range(n) for name in names]


THREE = ("jumping-jack", "front-raise", "cross")


@cache
def _fitted() -> tuple[MovementSequences, dict[str, str]]:
    """The hierarchy after 6 unlabelled presentations of three sequences; which behaviour each became."""
    h = _hierarchy(0)
    wins: dict[str, list[str]] = {name: [] for name in THREE}
    for name, X in _takes(THREE, 6, seed=1):
        wins[name].append(h.present(X).name)
    return h, {name: max(set(w), key=w.count) for name, w in wins.items()}


def test_the_hierarchy_is_a_behaviour_learner() -> None:
    h = _hierarchy()
    assert isinstance(h, BehaviourLearner)
    assert h.input_kind == "joints" and h.input_kind in INPUT_KINDS
    assert h.names == () and h.n_symbols == 31  # 30 specializers (000 §4.3) and the unknown movement


def test_unlabelled_demonstrations_are_learnt_and_recognised() -> None:
    h, learnt = _fitted()
    assert len(set(learnt.values())) == 3 and set(learnt.values()) <= set(h.names)
    for name, X in _takes(THREE, 2, seed=99):
        verdict = h.recognize(X)
        assert isinstance(verdict, Verdict) and verdict.complete
        assert verdict.recognised == learnt[name]
        assert verdict.confidences.shape == (len(h.names),)
        assert np.all((verdict.confidences >= 0) & (verdict.confidences <= 1))
        assert verdict.confidences.sum() == pytest.approx(1.0, abs=1e-12)


def test_online_recognition_frame_by_frame_is_the_whole_verdict() -> None:
    h, learnt = _fitted()
    ((name, X),) = _takes(("front-raise",), 1, seed=5)
    h.reset()
    trace = np.array([h.update(frame) for frame in X])
    assert trace.shape == (X.shape[0], len(h.names)) and np.all((trace >= 0) & (trace <= 1))
    online, whole = h.result(complete=True), h.recognize(X)
    assert online.symbols == whole.symbols and len(whole.symbols) >= 4
    np.testing.assert_array_equal(online.log_likelihoods, whole.log_likelihoods)
    assert online.recognised == whole.recognised == learnt[name]
    partial = h.result(complete=False)
    assert not partial.complete and len(partial.symbols) <= len(online.symbols)
    # the performance's own behaviour leads well before its end
    assert trace[3 * X.shape[0] // 4, h.names.index(learnt[name])] > 0.9


def test_a_new_sequence_is_novel_and_learnt_online() -> None:
    h = _hierarchy(3)
    h.fit([X for _, X in _takes(("jumping-jack", "front-raise"), 3, seed=2)])
    ((_, X),) = _takes(("high-v",), 1, seed=8)
    h.reset()
    for frame in X:
        h.update(frame)
    assert h.result().novel
    shown = h.learn("high-v")
    assert shown.new and "high-v" in h.names
    assert h.recognize(_takes(("high-v",), 1, seed=9)[0][1]).recognised == "high-v"
    with pytest.raises(InvalidInputError, match="not novel"):
        for frame in _takes(("high-v",), 1, seed=10)[0][1]:
            h.update(frame)
        h.learn("high-v again")


def test_labelled_demonstrations_get_a_learner_each() -> None:
    h = _hierarchy(4)
    takes = _takes(THREE, 2, seed=4)
    assert h.fit([X for _, X in takes], [n for n, _ in takes]) == tuple(n for n, _ in takes)
    assert h.names == THREE and len({h.learner_of(n) for n in THREE}) == 3
    for name, X in _takes(THREE, 1, seed=40):
        assert h.recognize(X).recognised == name


def test_a_still_labelled_demonstration_is_passed_over_when_its_behaviour_moved(
    caplog: pytest.LogCaptureFixture,
) -> None:
    h = _hierarchy(4)
    takes = _takes(THREE, 2, seed=4)
    still = np.tile(hoap().q_neutral[7:], (50, 1))
    names = [n for n, _ in takes]
    with caplog.at_level("WARNING", logger="kinretarget.sequences.hierarchy"):
        assert h.fit([X for _, X in takes] + [still], [*names, "cross"]) == (*names, "cross")
    assert "performance 6 ('cross'): nothing moved" in caplog.text
    reference = _hierarchy(4)
    reference.fit([X for _, X in takes], names)
    for a, b in zip(h.learners.arrays().values(), reference.learners.arrays().values(), strict=True):
        np.testing.assert_array_equal(a, b)  # the still one taught nothing
    with pytest.raises(InvalidInputError, match=r"performance 1 \('stand'\): no primitive moved"):
        _hierarchy(4).fit([takes[0][1], still], [names[0], "stand"])  # nothing of "stand" moved


def test_too_many_names_are_refused_before_anything_is_learnt() -> None:
    h = _hierarchy(5, n_learners=2)
    takes = _takes(THREE, 1, seed=4)
    with pytest.raises(InvalidInputError, match="3 new behaviours but 2 free"):
        h.fit([X for _, X in takes], [n for n, _ in takes])
    assert h.names == () and all(p.n_assigned == 0 for p in h.pools)


def test_joint_trajectories_are_read_by_joint_name() -> None:
    h, _ = _fitted()
    ((_, X),) = _takes(("cross",), 1, seed=11)
    traj = performance_trajectory(hoap(), X, RATE)
    assert h.recognize(traj).symbols == h.recognize(X).symbols
    slow = performance_trajectory(hoap(), X, 50.0)
    with pytest.raises(InvalidInputError, match="resample the trajectory to 100 Hz"):
        h.recognize(slow)


# -- model files ------------------------------------------------------------------------------------------------
def test_a_saved_model_recognises_and_learns_on_as_the_original(tmp_path: Path) -> None:
    a = _hierarchy(6)
    a.fit([X for _, X in _takes(THREE, 2, seed=6)])
    path = a.save(tmp_path / "sequences.npz")
    b = MovementSequences.load(path, robot=hoap())
    assert b.names == a.names and b.sources == a.sources
    more = _takes(("side-front", "jumping-jack"), 2, seed=7)
    for _, X in more:  # the random generator goes on from its saved state
        assert a.present(X).symbols == b.present(X).symbols
    ((_, X),) = _takes(("cross",), 1, seed=12)
    np.testing.assert_array_equal(a.recognize(X).log_likelihoods, b.recognize(X).log_likelihoods)
    with np.load(path, allow_pickle=False) as f:
        assert json.loads(str(f["metadata"]))["format"] == FORMAT


def test_a_model_of_another_robot_or_version_is_refused(tmp_path: Path) -> None:
    h = _hierarchy(7)
    h.fit([X for _, X in _takes(("cross",), 1, seed=6)])
    path = h.save(tmp_path / "m.npz")
    with pytest.raises(InvalidInputError, match="of robot 'hoap', not 'talos'"):
        MovementSequences.load(path, robot="talos")
    with np.load(path, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files if k != "metadata"}
        meta = json.loads(str(f["metadata"]))
    newer = tmp_path / "newer.npz"
    atomic_savez(
        newer, with_metadata(FORMAT, 3, {k: v for k, v in meta.items() if k not in ("format", "version")}, arrays)
    )
    with pytest.raises(MotionFileError, match=r"version 3; this kinretarget reads 1\.\.2"):
        MovementSequences.load(newer)
    older = tmp_path / "older.npz"
    atomic_savez(
        older, with_metadata(FORMAT, 1, {k: v for k, v in meta.items() if k not in ("format", "version")}, arrays)
    )
    with pytest.raises(MotionFileError, match=r"version 1, without the specializers. timing.*learn it again"):
        MovementSequences.load(older)
    broken = tmp_path / "broken.npz"
    arrays["centres_00"] = arrays["centres_00"][:, :4]
    atomic_savez(
        broken, with_metadata(FORMAT, 2, {k: v for k, v in meta.items() if k not in ("format", "version")}, arrays)
    )
    with pytest.raises(MotionFileError, match="centres_00"):
        MovementSequences.load(broken)


# -- the experiment (§4.3, Table 1), small -----------------------------------------------------------------
def test_eight_aerobic_sequences_are_told_apart() -> None:
    """8 sequences, 8 presentations each, 1 deg of noise: each sequence's most frequent learner wins >= 90 %."""
    h = _hierarchy(8)
    rng = np.random.default_rng(8)
    wins = np.zeros((8, h.learners.n_learners), dtype=int)
    for _ in range(8):
        for s in rng.permutation(8):
            wins[s, h.present(perform(hoap(), AEROBIC_SEQUENCES[s], noise=NOISE, rng=rng)).learner] += 1
    recognition = wins.max(axis=1) / wins.sum(axis=1)
    assert recognition.min() >= 0.9, recognition
    assert len(set(wins.argmax(axis=1).tolist())) >= 6  # most sequences have a learner of their own


# -- bad input ---------------------------------------------------------------------------------------------------
def test_bad_input_is_refused_with_a_clear_message() -> None:
    h, _ = _fitted()
    robot = hoap()
    n = len(frame_joints(robot))
    X = perform(robot, _sequence("cross"))
    with pytest.raises(InvalidInputError, match=r"has 3 frame\(s\): a performance needs at least 5"):
        h.recognize(X[:3])
    bad = X.copy()
    bad[10, frame_joints(robot).index("left_shoulder_roll")] = np.nan
    with pytest.raises(InvalidInputError, match=r"NaN or infinite values in frames 10 \(joints left_shoulder_roll\)"):
        h.recognize(bad)
    with pytest.raises(InvalidInputError, match=rf"shape \({n},\); got shape \(3,\)"):
        h.update(np.zeros(3))
    with pytest.raises(InvalidInputError, match="NaN or infinite values for joints"):
        h.update(np.full(n, np.inf))
    with pytest.raises(InvalidInputError, match=rf"frames of shape \(T, {n}\)"):
        h.recognize(X[:, :-1])
    with pytest.raises(UnknownNameError, match=r"valid joints: .*'left_shoulder_pitch'"):
        MovementSequences.for_robot(robot, rng=np.random.default_rng(0), primitives={"wrist": ["left_wrist_yaw"]})
    with pytest.raises(InvalidInputError, match=r"numpy\.random\.Generator"):
        MovementSequences.for_robot(robot, rng=0)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="no primitive moved"):
        _hierarchy().fit([np.tile(robot.q_neutral[7:], (50, 1))])
    with pytest.raises(InvalidInputError, match=r"error_bound must be a number in \(0, inf\]"):
        PrimitiveParams(error_bound=-1.0)
    with pytest.raises(InvalidInputError, match="no frame observed since reset"):
        _hierarchy().result()
    other = MovementSequences.for_robot(robot, rng=np.random.default_rng(0))
    with pytest.raises(InvalidInputError, match="knows no movement sequence yet"):
        other.recognize(X)
    assert unlabelled_name(0) not in other.names
