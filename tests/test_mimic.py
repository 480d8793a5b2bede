"""Feature search and motor mimicry (issue 7 §3): kinretarget.spaces.search, on the real CMU clip."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import kinretarget as kr
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.io import bundled_clip
from kinretarget.spaces import GesturalLanguage, LanguageParams, ZeroAcceleration, cog_chain
from kinretarget.spaces._kernels import sincos
from kinretarget.spaces.activation import SearchParams, activate
from kinretarget.spaces.chains import ChainKinematics, gaze_plane, mirror_signs
from kinretarget.spaces.curves import metric, normalise, project_path
from kinretarget.spaces.data import file_trajectories
from kinretarget.spaces.encode import decode, spline_range
from kinretarget.spaces.search import FeatureSearch, mimic, search
from kinretarget.spaces.sequence import mimic_sequence, split_path


@pytest.fixture(scope="module")
def cog() -> kr.Robot:
    return kr.load_robot("cog")


@pytest.fixture(scope="module")
def language(cog: kr.Robot) -> GesturalLanguage:
    trajectories = file_trajectories([bundled_clip()], cog)
    chain, grouping = cog_chain("right")
    params = LanguageParams(epsilon=0.02, zeta=0.02, segmenter=ZeroAcceleration(epsilon=1.0))
    return GesturalLanguage.build(trajectories, chain, grouping=grouping, params=params, limits=cog)


def _projection(language: GesturalLanguage, cog: kr.Robot, node: int, side: str = "right") -> np.ndarray:
    """The raw 2-D path of a root-space node on the right arm at the neutral state (32 samples)."""
    chain, _ = cog_chain(side)
    q = cog.q_neutral
    kin = ChainKinematics(cog, chain, cog.arms[side].wrist_frame)
    angles = decode(language.primitive(-1, node), language.params.n_via, 32)
    return project_path(kin.positions(q, angles), gaze_plane(cog, q, side))


def test_batch_kinematics_equals_pinocchio(cog: kr.Robot) -> None:
    rng = np.random.default_rng(3)
    for side in ("left", "right"):
        chain, _ = cog_chain(side)
        kin = ChainKinematics(cog, chain, cog.arms[side].wrist_frame)
        idx = [cog.model.joints[cog.model.getJointId(n)].idx_q for n in chain]
        state = cog.q_neutral + rng.uniform(-0.3, 0.3, cog.model.nq)  # held joints (wrist roll) away from 0
        A = rng.uniform(-0.8, 0.8, (7, 8))
        P = kin.positions(state, A)
        for b in range(7):
            q = state.copy()
            q[idx] = A[b]
            pin.framesForwardKinematics(cog.model, cog.data, q)
            np.testing.assert_allclose(P[b], cog.data.oMf[cog.arms[side].wrist_frame_id].translation, atol=1e-12)
        # only some joints moving (the others at the state), as for a primitive of a sub-space
        for first, last in ((0, 2), (3, 7), (4, 5), (1, 1)):
            B = np.tile(state[idx], (4, 1))
            B[:, first : last + 1] = rng.uniform(-0.8, 0.8, (4, last - first + 1))
            P = kin.positions(state, B)
            for b in range(4):
                q = state.copy()
                q[idx] = B[b]
                pin.framesForwardKinematics(cog.model, cog.data, q)
                np.testing.assert_allclose(P[b], cog.data.oMf[cog.arms[side].wrist_frame_id].translation, atol=1e-12)
        pin.framesForwardKinematics(cog.model, cog.data, state)  # nothing moves: the state's position
        np.testing.assert_allclose(
            kin.positions(state, np.tile(state[idx], (2, 1))),
            np.tile(cog.data.oMf[cog.arms[side].wrist_frame_id].translation, (2, 1)),
            atol=1e-12,
        )


@settings(max_examples=3000, deadline=None)
@given(st.floats(-1e5, 1e5, allow_nan=False))
def test_sincos_matches_libm(theta: float) -> None:
    s, c = sincos(theta)
    assert abs(s - np.sin(theta)) <= 2.3e-16 and abs(c - np.cos(theta)) <= 2.3e-16


def test_sincos_at_quadrant_boundaries() -> None:
    # where the reduction switches quarter turns (odd multiples of π/4) and on the axes
    for k in range(-40, 41):
        for theta in (k * np.pi / 4, np.nextafter(k * np.pi / 4, np.inf), np.nextafter(k * np.pi / 4, -np.inf)):
            s, c = sincos(theta)
            assert abs(s - np.sin(theta)) <= 2.3e-16 and abs(c - np.cos(theta)) <= 2.3e-16


def test_activation_is_the_plain_rule(language: GesturalLanguage, cog: kr.Robot) -> None:
    """Strokes starting within the RMS radius activate their primitive and every ancestor (a transcription)."""
    rng = np.random.default_rng(5)
    n = language.params.n_via
    theta0 = cog.q_neutral[[cog.model.joints[cog.model.getJointId(j)].idx_q for j in language.hierarchy.chain]]
    for s in language.hierarchy:
        f = language.forests[s.index]
        for theta in (theta0, theta0 + rng.uniform(-0.4, 0.4, theta0.size)):
            for radius in (0.1, 0.6):
                starts = f.values[: f.n_leaves, ::n]
                near = np.sqrt(np.mean((starts - theta[s.first : s.last + 1]) ** 2, axis=1)) <= radius
                want: set[int] = set()
                for node in language.assignment[near, s.index]:
                    node = int(node)
                    while node >= 0 and node not in want:
                        want.add(node)
                        node = int(f.parent[node])
                got = activate(language, s.name, theta, radius)
                assert got.tolist() == sorted(want)


def test_projected_candidates_are_pinocchio_paths(language: GesturalLanguage, cog: kr.Robot) -> None:
    """The compiled decode-FK-project-normalise pass equals Pinocchio, sample by sample, on both arms."""
    rng = np.random.default_rng(8)
    state = cog.q_neutral + rng.uniform(-0.2, 0.2, cog.model.nq)
    n = language.params.n_via
    u = np.linspace(0.0, 1.0, SearchParams().n_samples)
    checked = 0
    for side, name, cand, curves, alpha in FeatureSearch(language, cog).candidates(state, SearchParams(activation=2.0)):
        s = language.space(name)
        chain, signs = (
            (language.hierarchy.chain, np.ones(8)) if side == "right" else mirror_signs(cog, language.hierarchy.chain)
        )
        idx = [cog.model.joints[cog.model.getJointId(j)].idx_q for j in chain][s.first : s.last + 1]
        plane = gaze_plane(cog, state, side)
        frame = cog.arms[side].wrist_frame_id
        assert curves.shape == (cand.vectors.shape[0], u.size, 2) and cand.vectors.shape[0] > 0
        for k in rng.choice(cand.vectors.shape[0], 4, replace=False):
            motion = decode(cand.vectors[k], n, u) * signs[s.first : s.last + 1]
            P = np.empty((u.size, 3))
            for t in range(u.size):
                q = state.copy()
                q[idx] = motion[t]
                pin.framesForwardKinematics(cog.model, cog.data, q)
                P[t] = cog.data.oMf[frame].translation
            want, a = normalise(project_path(P, plane))
            np.testing.assert_allclose(curves[k], want, atol=1e-9)
            np.testing.assert_allclose(alpha[k], a, rtol=1e-9)
            checked += 1
    assert checked == 4 * 2 * 3


def test_mirrored_arm_keeps_its_own_limits(language: GesturalLanguage) -> None:
    """Where the other arm's limits are narrower, its candidates are the ones whose motion keeps inside them."""
    lopsided = kr.load_robot("cog")  # a fresh model: its left shoulder's range narrowed
    chain, signs = mirror_signs(lopsided, language.hierarchy.chain)
    j = lopsided.model.joints[lopsided.model.getJointId(chain[4])].idx_q
    upper = lopsided.model.upperPositionLimit.copy()
    upper[j] = 0.5 * (lopsided.model.lowerPositionLimit[j] + upper[j])
    lopsided.model.upperPositionLimit = upper
    params = SearchParams(activation=2.0, max_candidates=10**6)
    got = {
        (side, name): c
        for side, name, c, _, _ in FeatureSearch(language, lopsided).candidates(lopsided.q_neutral, params)
    }
    ref = {
        (side, name): c
        for side, name, c, _, _ in FeatureSearch(language, kr.load_robot("cog")).candidates(lopsided.q_neutral, params)
    }
    lo_j = signs[4] * lopsided.model.lowerPositionLimit[j]
    hi_j = signs[4] * upper[j]
    lower, upper_c = min(lo_j, hi_j), max(lo_j, hi_j)  # the narrowed range in the language's coordinates
    dropped = 0
    for (side, name), c in got.items():
        r = ref[(side, name)]
        s = language.space(name)
        if side == "right" or not s.first <= 4 <= s.last:
            assert c.vectors.shape == r.vectors.shape  # untouched
            continue
        lo, hi = spline_range(r.vectors, language.params.n_via)
        inside = (lo[:, 4 - s.first] >= lower - 1e-9) & (hi[:, 4 - s.first] <= upper_c + 1e-9)
        np.testing.assert_array_equal(c.vectors, r.vectors[inside])
        dropped += int((~inside).sum())
    assert dropped > 0


def test_mirror_signs_follow_the_axes(cog: kr.Robot) -> None:
    mirror, signs = mirror_signs(cog, cog_chain("right")[0])
    assert mirror == cog_chain("left")[0]
    # yaw and roll (about z and x) flip through y -> -y, pitch (about y) does not
    assert signs.tolist() == [-1, 1, -1, 1, -1, -1, 1, 1]


def test_normalise_and_metric() -> None:
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    c = np.c_[np.cos(t), 0.5 * np.sin(t)]
    n, alpha = normalise(3.0 * c + [2.0, -1.0])
    assert np.isclose(alpha, 1 / 3.0)
    assert np.isclose(np.linalg.norm(n, axis=1).max(), 1.0) and np.allclose(n.mean(axis=0), 0.0, atol=1e-12)
    assert metric(n, normalise(c)[0]) < 1e-12
    assert np.isclose(metric(n, -n), 2 * np.sqrt(np.mean(np.sum(n**2, axis=1))))


def test_projection_of_a_primitive_finds_it(language: GesturalLanguage, cog: kr.Robot) -> None:
    theta = cog.q_neutral[[cog.model.joints[cog.model.getJointId(n)].idx_q for n in language.hierarchy.chain]]
    node = int(activate(language, -1, theta, 0.6)[0])
    path = _projection(language, cog, node)
    params = SearchParams(sides=("right",), links=False, spaces=("J(1:8)",))
    best = search(path, language, cog, cog.q_neutral, params)[0][0]
    assert best.F < 1e-9 and best.side == "right"
    assert best.index == node or np.allclose(best.vector, language.primitive(-1, node))


def test_mirrored_input_is_answered_by_the_other_arm(language: GesturalLanguage, cog: kr.Robot) -> None:
    theta = cog.q_neutral[[cog.model.joints[cog.model.getJointId(n)].idx_q for n in language.hierarchy.chain]]
    nodes = activate(language, -1, theta, 0.6)
    path = _projection(language, cog, int(nodes[len(nodes) // 2]))
    right = search(path, language, cog, cog.q_neutral)[0][0]
    left = search(path * [-1.0, 1.0], language, cog, cog.q_neutral)[0][0]
    assert right.side == "right" and right.F < 1e-9
    assert left.side == "left" and left.F < 1e-9 and left.index == right.index and left.space == right.space


def test_F_is_invariant_to_scale_and_translation(language: GesturalLanguage, cog: kr.Robot) -> None:
    u = np.linspace(0, 1, 60)
    path = np.c_[0.2 * np.sin(2 * np.pi * u), 0.1 * u]  # a wave drawn while rising
    a = search(path, language, cog, cog.q_neutral)[0]
    b = search(40.0 * path + [300.0, -120.0], language, cog, cog.q_neutral)[0]
    assert [(m.space, m.index, m.side) for m in a] == [(m.space, m.index, m.side) for m in b]
    np.testing.assert_allclose([m.F for m in a], [m.F for m in b], atol=1e-9)


def test_heuristics(language: GesturalLanguage, cog: kr.Robot) -> None:
    u = np.linspace(0, 1, 30)
    path = np.c_[u, u**2]
    matches = search(path, language, cog, cog.q_neutral, SearchParams(bias=0.5), top=50)[0]
    J = len(language.hierarchy.chain)
    for m in matches:
        assert np.isclose(m.score, m.F * (1 + 0.5 * (1 - language.space(m.space).n_joints / J)))
        assert m.alpha <= 1 / SearchParams().min_extent
    assert [m.score for m in matches] == sorted(m.score for m in matches)
    assert {m.space for m in matches} <= {"J(1:8)", "J(1:3)", "J(4:8)"}  # the default spaces searched
    only = search(path, language, cog, cog.q_neutral, SearchParams(spaces=("J(4:6)",)))[0]
    assert {m.space for m in only} == {"J(4:6)"}
    with pytest.raises(InvalidInputError, match="α filter"):
        search(path, language, cog, cog.q_neutral, SearchParams(min_extent=5.0))


def test_transition_activation_is_graph_successors(language: GesturalLanguage, cog: kr.Robot) -> None:
    theta = cog.q_neutral[[cog.model.joints[cog.model.getJointId(n)].idx_q for n in language.hierarchy.chain]]
    state_nodes = activate(language, -1, theta, 0.6)
    after = activate(language, -1, theta, 0.6, source="transitions")
    g = language.graphs[-1]
    assert set(after.tolist()) == set(g.target[np.isin(g.source, state_nodes)].tolist())


def test_response_trajectory(language: GesturalLanguage, cog: kr.Robot) -> None:
    state = cog.q_neutral.copy()
    state[cog.arms["right"].q_index[0]] = -0.4  # not at neutral: the response must start here
    u = np.linspace(0, 1, 40)
    r = mimic(np.c_[np.cos(3 * u), np.sin(3 * u)], language, cog, state)
    Q = r.trajectory.configurations(cog)
    np.testing.assert_allclose(Q[0], state, atol=1e-12)
    np.testing.assert_allclose(Q[-1], cog.q_neutral, atol=1e-12)
    assert r.matches[0] is r.best
    assert r.trajectory.speed_ratio(cog) <= 1.0 + 1e-9  # primitives slowed to the joints' velocity limits
    # the primitive's part plays the primitive: its start configuration at t0
    k0 = int(np.argmin(np.abs(r.trajectory.time - r.interval[0])))
    s = language.space(r.best.space)
    chain = cog_chain(r.best.side)[0][s.first : s.last + 1]
    _, signs = mirror_signs(cog, language.hierarchy.chain)
    start = r.best.vector[:: language.params.n_via] * (signs[s.first : s.last + 1] if r.best.side == "left" else 1)
    np.testing.assert_allclose([r.trajectory[n][k0] for n in chain], start, atol=1e-9)
    assert np.all(np.abs(np.diff(Q, axis=0)).max(axis=0) < 0.2)  # no jumps at 50 Hz


def test_response_executes_in_pybullet(language: GesturalLanguage, cog: kr.Robot) -> None:
    from kinretarget.sim import PositionControl, Simulation, execute

    u = np.linspace(0, 1, 40)
    r = mimic(np.c_[np.sin(2 * np.pi * u), 0.3 * np.cos(2 * np.pi * u)], language, cog, cog.q_neutral)
    with Simulation(cog, base="fixed") as sim:
        report = execute(sim, r.trajectory, PositionControl(), return_to_neutral=False)
    assert report.feasible
    planned = r.evaluate(report.planned.time, report.hand_planned[r.best.side])
    realised = r.evaluate(report.planned.time, report.hand_realised[r.best.side])
    assert abs(planned - r.best.F) < 0.05  # the plan's hand path is the one searched
    assert realised < planned + 0.2


def test_bad_inputs(language: GesturalLanguage, cog: kr.Robot) -> None:
    q = cog.q_neutral
    good = np.c_[np.linspace(0, 1, 10), np.linspace(0, 1, 10) ** 2]
    for bad in (np.zeros((10, 3)), np.zeros((3, 2)), np.full((10, 2), np.nan), np.ones((10, 2)), "abc"):
        with pytest.raises(InvalidInputError):
            search(bad, language, cog, q)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError):
        search(good, language, cog, q[:5])
    with pytest.raises(InvalidInputError):
        mimic(good, language, cog, q, rate=0.0)
    with pytest.raises(InvalidInputError):
        SearchParams(activation=-1.0)
    with pytest.raises(UnknownNameError):
        SearchParams(source="graph")
    with pytest.raises(UnknownNameError):
        search(good, language, cog, q, SearchParams(spaces=("J(9:9)",)))
    with pytest.raises(InvalidInputError, match="activated"):
        state = q.copy()
        state[cog.arms["right"].q_index[0]] = -2.7
        state[cog.arms["left"].q_index[0]] = -2.7
        search(good, language, cog, state, SearchParams(activation=0.01))


def test_cli_language_build_and_mimic(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from kinretarget.cli import main

    out = tmp_path / "lang.npz"
    assert main(["language", "build", str(bundled_clip()), "--robot", "cog", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "J(1:8)" in text and out.is_file()
    u = np.linspace(0, 1, 30)
    csv = tmp_path / "path.csv"
    np.savetxt(csv, np.c_[np.cos(3 * u), np.sin(3 * u)], delimiter=",", header="y,z", comments="")
    assert main(["mimic", str(csv), "--language", str(out), "--out", str(tmp_path), "--simulate"]) == 0
    text = capsys.readouterr().out
    assert "best primitive: J(" in text and "executed in PyBullet: F = " in text
    saved = kr.trajectory.JointTrajectory.load(tmp_path / "path-mimic.npz")
    assert saved.robot == "cog"
    # a path of two movements, answered by a sequence, executed
    two = tmp_path / "two.npy"
    np.save(two, 0.2 * _two_strokes())
    assert main(["mimic", str(two), "--language", str(out), "--out", str(tmp_path), "--sequence", "--simulate"]) == 0
    text = capsys.readouterr().out
    assert "piece 1 (samples" in text and "sequence of 2 primitives: F over the whole path = " in text
    assert "executed in PyBullet: F = " in text and (tmp_path / "two-mimic.npz").is_file()
    # a motion file: its right wrist's frontal-plane path
    assert main(["mimic", str(bundled_clip()), "--language", str(out), "--out", str(tmp_path)]) == 0
    # errors are one line, exit code 2
    bad = tmp_path / "bad.npy"
    np.save(bad, np.zeros((5, 4)))
    assert main(["mimic", str(bad), "--language", str(out)]) == 2
    assert main(["mimic", str(csv), "--language", str(tmp_path / "missing.npz")]) == 2
    assert main(["mimic", str(csv), "--language", str(out), "--margin", "-0.01"]) == 2
    assert "kinretarget: error:" in capsys.readouterr().err


# -- sequences of primitives (kinretarget.spaces.sequence) --------------------------------------------
def _two_strokes(n: int = 40) -> np.ndarray:
    """Two arcs with a full stop between them: speed ∝ sin² within each, zero at the junction."""
    s = np.linspace(0.0, 1.0, n)
    g = s - np.sin(2 * np.pi * s) / (2 * np.pi)  # 0 -> 1 with zero speed at both ends
    first = np.c_[np.cos(np.pi * g), np.sin(np.pi * g)]  # the upper half circle, right to left
    second = np.c_[-1.0 + 0.5 * g, -0.8 * np.sin(np.pi * g)][1:]  # then a dip
    return np.concatenate([first, second])


def test_split_path_cuts_where_the_hand_stops() -> None:
    P = _two_strokes()
    pieces = split_path(P)
    assert len(pieces) == 2 and pieces[0][0] == 0 and pieces[-1][1] == P.shape[0] - 1
    assert abs(pieces[0][1] - 39) <= 2 and pieces[1][0] == pieces[0][1]
    u = np.linspace(0, 2 * np.pi, 60)
    assert split_path(np.c_[np.cos(u), np.sin(u)]) == [(0, 59)]  # constant speed: one piece
    assert split_path(P, max_pieces=1) == [(0, P.shape[0] - 1)]
    for a, b in split_path(np.concatenate([P, P[::-1][1:], P[1:]]), min_samples=20):
        assert b - a + 1 >= 20
    # time stamps count: even steps in space, but the hand lingers around sample 30 (dt 10 times longer)
    circle = np.c_[np.cos(u), np.sin(u)]
    dt = np.where(np.abs(np.arange(59) - 29.5) < 3, 10.0, 1.0) / 30.0
    cut = split_path(circle, np.r_[0.0, np.cumsum(dt)])
    assert len(cut) == 2 and abs(cut[0][1] - 30) <= 2
    for bad in ({"slow": 0.0}, {"slow": 2.0}, {"min_samples": 3}, {"max_pieces": 0}):
        with pytest.raises(InvalidInputError):
            split_path(P, **bad)  # type: ignore[arg-type]


def test_one_piece_sequence_is_the_search(language: GesturalLanguage, cog: kr.Robot) -> None:
    """The whole-path F of a one-piece sequence is the search's F of its best primitive."""
    u = np.linspace(0, 1, 40)
    path = np.c_[np.sin(2 * np.pi * u), 0.3 * np.cos(2 * np.pi * u)]
    params = SearchParams(sides=("right",))
    searcher = FeatureSearch(language, cog)
    best = searcher.search(path, cog.q_neutral, params)[0][0]
    r = mimic_sequence(searcher, path, cog.q_neutral, params, pieces=[(0, 39)], beam=1)
    assert len(r.steps) == 1 and (r.steps[0].space, r.steps[0].index) == (best.space, best.index)
    assert abs(r.F - best.F) < 1e-9


def test_sequence_plays_each_piece_from_where_the_last_ended(language: GesturalLanguage, cog: kr.Robot) -> None:
    from kinretarget.sim import PositionControl, Simulation, execute

    P = 0.2 * _two_strokes()
    searcher = FeatureSearch(language, cog)
    r = mimic_sequence(searcher, P, cog.q_neutral)
    assert len(r.steps) == len(r.pieces) == 2 and len({m.side for m in r.steps}) == 1  # one hand, one arm
    Q = r.trajectory.configurations(cog)
    time = r.trajectory.time
    np.testing.assert_allclose(Q[0], cog.q_neutral, atol=1e-12)
    np.testing.assert_allclose(Q[-1], cog.q_neutral, atol=1e-12)
    playing = np.zeros(Q.shape[0] - 1, dtype=bool)
    for t0, t1 in r.intervals:
        playing |= (time[:-1] >= t0 - 1e-9) & (time[1:] <= t1 + 1e-9)
    # the moves between primitives: minimum jerk at 1 rad/s on average, so no step above 1.875 * 0.02 rad
    assert np.abs(np.diff(Q, axis=0))[~playing].max() < 0.04
    start = cog.q_neutral
    for m, (t0, t1) in zip(r.steps, r.intervals, strict=True):
        # each primitive is played, from the configuration where the previous one ended
        k0, k1 = int(np.argmin(np.abs(time - t0))), int(np.argmin(np.abs(time - t1)))
        want = searcher.motion(m, start, 50.0)
        np.testing.assert_allclose(Q[k0 : k1 + 1], want, atol=1e-9)
        start = want[-1]
    assert r.intervals[0][1] < r.intervals[1][0]
    assert r.trajectory.speed_ratio(cog) <= 1.0 + 1e-9
    with Simulation(cog, base="fixed") as sim:
        report = execute(sim, r.trajectory, PositionControl(), return_to_neutral=False)
    assert report.feasible
    assert abs(r.evaluate(report.planned.time, report.hand_planned) - r.F) < 0.05  # the plan is what was scored
    assert r.evaluate(report.planned.time, report.hand_realised) < r.F + 0.2


def test_sequence_bad_inputs(language: GesturalLanguage, cog: kr.Robot) -> None:
    searcher = FeatureSearch(language, cog)
    P = _two_strokes()
    for pieces in ([(0, 50)], [(0, 39), (40, 78)], [(0, 2), (2, 78)], [], [(0, 39, 78)], [(0, "x")]):
        with pytest.raises(InvalidInputError, match="pieces"):
            mimic_sequence(searcher, P, cog.q_neutral, pieces=pieces)
    with pytest.raises(InvalidInputError, match="beam"):
        mimic_sequence(searcher, P, cog.q_neutral, beam=0)
    with pytest.raises(InvalidInputError, match="time"):
        mimic_sequence(searcher, P, cog.q_neutral, time=np.zeros(P.shape[0]))
    with pytest.raises(InvalidInputError, match="activation"):
        state = cog.q_neutral.copy()
        for side in ("left", "right"):
            state[cog.arms[side].q_index[0]] = -2.7
        mimic_sequence(searcher, P, state, SearchParams(activation=0.01))


def test_responses_avoid_self_collision(language: GesturalLanguage, cog: kr.Robot) -> None:
    """With a checker, a primitive whose motion collides is passed over; every response sample is free."""
    from kinretarget.collision import SelfCollision

    checker = SelfCollision.build(cog)
    searcher = FeatureSearch(language, cog, collision=checker)
    params = SearchParams(sides=("right",), spaces=("J(1:8)",), links=False)
    _, _, cand, curves, alpha = searcher.candidates(cog.q_neutral, params)[0]
    colliding = []
    for k in np.flatnonzero(alpha <= 1 / params.min_extent):
        m = search(curves[k], language, cog, cog.q_neutral, params)[0][0]  # its own path: found with F = 0
        if int(m.index) == int(cand.index[k]) and not searcher.is_free(searcher.motion(m, cog.q_neutral)):
            colliding.append(k)
    assert colliding, "the CMU language has root primitives whose motion collides at neutral"
    for k in colliding[:3]:
        plain = mimic(curves[k], language, cog, cog.q_neutral, params)
        assert plain.best.index == cand.index[k] and plain.best.F < 1e-9 and plain.skipped == 0
        assert checker.in_collision_batch(plain.trajectory.configurations(cog)).any()
        checked = mimic(curves[k], language, cog, cog.q_neutral, params, collision=checker)
        assert checked.skipped >= 1 and checked.best.index != cand.index[k]
        assert checked.best.F >= plain.best.F
        assert not checker.in_collision_batch(checked.trajectory.configurations(cog)).any()
    # sequences too: every sample of the whole motion is free
    answer = mimic_sequence(searcher, 0.2 * _two_strokes(), cog.q_neutral)
    assert not checker.in_collision_batch(answer.trajectory.configurations(cog)).any()
    with pytest.raises(InvalidInputError, match="collision checks robot"):
        FeatureSearch(language, cog, collision=SelfCollision.build(kr.load_robot("hoap")))


@pytest.mark.parametrize("name", ["cog", "g1", "hoap", "human", "icub", "romeo", "talos"])
def test_mirror_chain_is_the_other_arm_on_every_robot(name: str) -> None:
    """Side words anywhere (arm_right_1_joint), prefixes (r_, R...): the mirror of one arm is the other."""
    robot = kr.load_robot(name)
    mirror, signs = mirror_signs(robot, robot.arms["right"].joint_names)
    assert mirror == robot.arms["left"].joint_names and set(np.abs(signs)) == {1.0}


def test_mirror_refuses_an_asymmetric_robot() -> None:
    robot = kr.load_robot("simple_humanoid")  # its shoulder yaw axes are not mirror images (0.98)
    with pytest.raises(InvalidInputError, match="not mirror images"):
        mirror_signs(robot, robot.arms["right"].joint_names)


@pytest.mark.parametrize("name", ["hoap", "talos"])
def test_language_on_other_robots(name: str) -> None:
    """The same pipeline on an arm-only chain: a primitive's own path is found, on either arm."""
    robot = kr.load_robot(name)
    chain = robot.arms["right"].joint_names
    params = LanguageParams(epsilon=0.02, zeta=0.02, segmenter=ZeroAcceleration(epsilon=1.0))
    language = GesturalLanguage.build(
        file_trajectories([bundled_clip()], robot), chain, grouping=(3, 1), params=params, limits=robot
    )
    searcher = FeatureSearch(language, robot)
    one_space = SearchParams(spaces=("J(1:4)",), links=False)
    *_, curves, alpha = searcher.candidates(robot.q_neutral, replace(one_space, sides=("right",)))[0]
    k = int(np.flatnonzero(alpha <= 1 / one_space.min_extent)[0])
    right = searcher.search(curves[k], robot.q_neutral, one_space)[0][0]
    left = searcher.search(curves[k] * [-1.0, 1.0], robot.q_neutral, one_space)[0][0]
    assert right.side == "right" and right.F < 1e-9
    assert left.side == "left" and left.F < 1e-9 and left.index == right.index
    r = searcher.mimic(curves[k], robot.q_neutral, one_space)
    np.testing.assert_allclose(r.trajectory.configurations(robot)[-1], robot.q_neutral, atol=1e-12)


def test_motion_and_hand_path_refuse_bad_input(language: GesturalLanguage, cog: kr.Robot) -> None:
    searcher = FeatureSearch(language, cog)
    u = np.linspace(0, 1, 30)
    m = searcher.search(np.c_[np.cos(3 * u), np.sin(3 * u)], cog.q_neutral)[0][0]
    with pytest.raises(InvalidInputError, match="n_samples"):
        searcher.hand_path(m, cog.q_neutral, 1)
    with pytest.raises(InvalidInputError, match="rate"):
        searcher.motion(m, cog.q_neutral, rate=float("nan"))
    with pytest.raises(InvalidInputError, match="not of this language"):
        searcher.motion(replace(m, vector=m.vector[:-1]), cog.q_neutral)
    with pytest.raises(InvalidInputError, match="state"):
        searcher.hand_path(m, cog.q_neutral[:3], 8)
    hand = searcher.hand_path(m, cog.q_neutral, 8)
    assert hand.shape == (8, 3) and np.isfinite(hand).all()


def test_cli_without_a_language_uses_the_bundled_clip_and_builds_for_any_robot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from kinretarget.cli import main
    from kinretarget.spaces.data import bundled_language, robot_chain

    u = np.linspace(0, 1, 30)
    path = tmp_path / "arch.npy"
    np.save(path, np.c_[np.cos(np.pi * u), 0.5 * np.sin(np.pi * u)])
    assert main(["mimic", str(path), "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "the language of the bundled CMU clip on cog" in text and "best primitive: J(" in text
    cog = kr.load_robot("cog")
    first = bundled_language(cog)  # cached: the same language again
    again = bundled_language(cog)
    assert first.n_strokes == again.n_strokes and np.array_equal(first.data, again.data)
    assert first.hierarchy.chain == cog_chain("right")[0]
    # another robot: its torso joints if it has cog's, then the arm (talos: the arm only)
    talos = kr.load_robot("talos")
    assert robot_chain(talos, "left") == (talos.arms["left"].joint_names, (3, 1))
    out = tmp_path / "talos.npz"
    assert main(["language", "build", str(bundled_clip()), "--robot", "talos", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "J(1:4)" in text and "J(1:8)" not in text  # talos' four arm joints make the whole chain
    assert main(["mimic", str(path), "--language", str(out), "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "best primitive: J(" in text and " arm, F = " in text
