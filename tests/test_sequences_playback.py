"""Playing back learnt movement sequences (issue 16 §6): symbols, timing, validity, PyBullet execution."""

from __future__ import annotations

import itertools
import math
from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import kinretarget as kr
from kinretarget.collision import SelfCollision
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.executable import make_executable
from kinretarget.poses import PoseSelector
from kinretarget.sequences import (
    AEROBIC_SEQUENCES,
    HierarchyParams,
    MovementSequences,
    PrimitiveParams,
    frame_limits,
    perform,
    performance_trajectory,
)
from kinretarget.sequences.memory import PlaybackMemory
from kinretarget.sequences.playback import (
    joint_dtw_distance,
    most_likely_symbols,
    play,
    valid_motion,
)
from kinretarget.sim.execute import execute
from kinretarget.sim.world import Simulation

NOISE = math.radians(1.0)
NAMES = tuple(s.name for s in AEROBIC_SEQUENCES)
PLAYBACK_END_BOUND = 0.25  # [rad] segments aligned with the movements (docs/sequences.md, playback)


@cache
def hoap() -> kr.Robot:
    return kr.load_robot("hoap")


@cache
def _learnt() -> tuple[MovementSequences, dict[str, list[np.ndarray]]]:
    """The hierarchy after 4 labelled noisy demonstrations of each of the 8 aerobic sequences."""
    robot = hoap()
    rng = np.random.default_rng(1)
    demos = {s.name: [perform(robot, s, noise=NOISE, rng=rng) for _ in range(4)] for s in AEROBIC_SEQUENCES}
    params = HierarchyParams(primitive=PrimitiveParams(end_bound=PLAYBACK_END_BOUND))
    h = MovementSequences.for_robot(robot, rng=np.random.default_rng(0), params=params)
    h.fit([X for n in NAMES for X in demos[n]], [n for n in NAMES for _ in demos[n]])
    return h, demos


def _naive_dtw(a: np.ndarray, b: np.ndarray) -> float:
    D = np.full((len(a) + 1, len(b) + 1), np.inf)
    D[0, 0] = 0.0
    for i, j in itertools.product(range(len(a)), range(len(b))):
        D[i + 1, j + 1] = np.linalg.norm(a[i] - b[j]) + min(D[i, j], D[i, j + 1], D[i + 1, j])
    return float(D[-1, -1] / (len(a) + len(b)))


@settings(max_examples=40, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(1, 12), st.just(3)), elements=st.floats(-3, 3)),
    arrays(np.float64, st.tuples(st.integers(1, 12), st.just(3)), elements=st.floats(-3, 3)),
)
def test_the_joint_space_dtw_is_the_textbook_recursion(a: np.ndarray, b: np.ndarray) -> None:
    assert joint_dtw_distance(a, b) == pytest.approx(_naive_dtw(a, b), rel=1e-12, abs=1e-12)
    assert joint_dtw_distance(a, a) == 0.0


def test_the_beam_search_finds_the_best_sequence_of_an_exhaustive_search() -> None:
    h, _ = _learnt()
    name = "left-stretch"
    learners, hmm = h.learners, h.learner_of(name)
    playable = [
        int(o + i) for o, pool in zip(h.symbol_offsets, h.pools, strict=True) for i in np.flatnonzero(pool.assigned)
    ]
    start = h.memory.first_frame(hmm)
    assert start is not None
    for length in (1, 2, 3):
        best = most_likely_symbols(h, name, length, beam=len(playable) ** length)
        exhaustive = max(
            itertools.product(playable, repeat=length),
            key=lambda seq: _score(h, hmm, seq, start),
        )
        assert best == exhaustive
        assert most_likely_symbols(h, name, length) == best  # the default beam finds it too
    assert learners.log_likelihoods(np.array(best))[hmm] > -math.inf


def _score(h: MovementSequences, hmm: int, seq: tuple[int, ...], start: np.ndarray) -> float:
    """log P(seq) under the HMM plus the gap terms (playback's docstring), computed directly."""
    total = float(h.learners.log_likelihoods(np.array(seq))[hmm])
    where = {k: p.configurations(start) for k, p in enumerate(h.primitives)}
    sigma = h.params.specializer.d_thresh
    for symbol in seq:
        k = int(np.searchsorted(h.symbol_offsets, symbol, side="right") - 1)
        centre, n = h.pools[k].centres[symbol - h.symbol_offsets[k]], h.primitives[k].n_joints
        total -= 0.5 * (np.linalg.norm(where[k] - centre[:n]) / sigma) ** 2
        where[k] = centre[n : 2 * n]
    return total


@pytest.mark.parametrize("name", NAMES)
def test_a_played_sequence_is_its_demonstrations_movements_and_resembles_them(name: str) -> None:
    h, demos = _learnt()
    robot = hoap()
    shown = play(h, name, robot)
    X = shown.trajectory.positions
    demo_symbols = [h.recognize(D).symbols for D in demos[name]]
    assert shown.symbols == max(set(demo_symbols), key=demo_symbols.count)  # the movements, in their order
    lower, upper = frame_limits(robot)
    assert np.all((lower <= X) & (upper >= X))
    # continuous, and no faster than the demonstrations (they exceed hoap's velocity limits: retimed later)
    fastest = max(performance_trajectory(robot, D).steps(robot).ratio.max() for D in demos[name])
    assert shown.trajectory.steps(robot).ratio.max() <= fastest
    assert np.abs(np.diff(X, axis=0)).max() < 0.15  # [rad] per 10 ms frame: no jump
    np.testing.assert_allclose(X[0], h.memory.first_frame(h.learner_of(name)), atol=1e-12)  # starts where they did
    own = np.mean([joint_dtw_distance(X, D) for D in demos[name]])
    others = [np.mean([joint_dtw_distance(X, D) for D in demos[m]]) for m in NAMES if m != name]
    assert own < 0.6 * min(others), (own, min(others))  # nearer its own demonstrations than any other's
    assert own < 0.35  # [rad] mean joint-space distance along the alignment


@pytest.mark.parametrize("name", ["jumping-jack", "alternate"])
def test_movements_are_played_when_the_demonstrations_made_them(name: str) -> None:
    """Both arms at once (jumping-jack) or one after the other (alternate): each movement ends when it
    ended in the demonstrations, within 0.1 s."""
    h, demos = _learnt()
    shown = play(h, name, hoap()).movements
    ends = []
    for D in demos[name]:
        stops = sorted(s.stop for segments in h.segments(D) for s in segments if s.moving)
        if len(stops) == len(shown):
            ends.append(np.array(stops) / 100.0)  # [s] at 100 Hz
    assert ends, "no demonstration has as many movements as the playback"
    played = np.sort([m.start + m.duration for m in shown])
    np.testing.assert_allclose(played, np.mean(ends, axis=0), atol=0.1)


def test_played_frames_are_made_valid_and_executed_in_pybullet() -> None:
    h, demos = _learnt()
    robot = hoap()
    selector = PoseSelector(robot, SelfCollision.build(robot))
    exact = SelfCollision.exact(robot)
    for name in ("high-v", "front-raise"):
        shown = play(h, name, robot)
        motion = valid_motion(shown, robot, selector)
        Q = motion.configurations(robot)
        assert not selector.checker.in_collision_batch(Q).any()  # type: ignore[union-attr]
        assert not exact.in_collision_batch(Q).any()
        kept = ~selector.checker.in_collision_batch(shown.trajectory.configurations(robot))  # type: ignore[union-attr]
        np.testing.assert_array_equal(motion.positions[kept], shown.trajectory.positions[kept])  # valid: unchanged
        executable, _ = make_executable(motion, robot, selector.checker)
        assert executable.steps(robot).ratio.max() <= 1.0 + 1e-9  # retimed into the velocity limits
        with Simulation(robot, base="fixed") as sim:
            run = execute(sim, executable)
        assert run.feasible, run
        assert float(np.max(run.joint_rms)) < 0.05  # [rad] position control follows the played motion
        assert joint_dtw_distance(executable.positions, demos[name][0]) < 0.35


def test_the_memory_keeps_first_frames_and_pair_delays() -> None:
    memory = PlaybackMemory(2, 3, 4)
    memory.record(1, np.array([1.0, 2.0, 3.0]), np.array([0, 2]), np.array([0.5, 0.0]))
    memory.record(1, np.array([3.0, 2.0, 1.0]), np.array([0, 2]), np.array([0.7, 0.2]))
    np.testing.assert_allclose(memory.first_frame(1), [2.0, 2.0, 2.0])
    assert memory.first_frame(0) is None
    assert memory.delay(None, 0) == pytest.approx(0.6) and memory.delay(0, 2) == pytest.approx(0.1)
    assert memory.delay(3, 2) == pytest.approx(0.1)  # an unseen pair: the symbol's delay after any movement
    assert memory.delay(1, 3) == 0.0
    again = PlaybackMemory.from_arrays(2, 3, 4, memory.arrays())
    assert again.delay(0, 2) == memory.delay(0, 2)
    with pytest.raises(InvalidInputError, match="delay_counts must be"):
        PlaybackMemory.from_arrays(2, 3, 4, {**memory.arrays(), "delay_counts": -np.ones((5, 4))})


def test_bad_playback_requests_are_refused() -> None:
    h, _ = _learnt()
    with pytest.raises(UnknownNameError, match="jumping-jack"):
        play(h, "moonwalk", hoap())
    with pytest.raises(InvalidInputError, match="length must be a whole number >= 1"):
        most_likely_symbols(h, "cross", 0)
    with pytest.raises(InvalidInputError, match="not 'talos'"):
        play(h, "cross", kr.load_robot("talos"))
    empty = MovementSequences.for_robot(hoap(), rng=np.random.default_rng(0))
    with pytest.raises(UnknownNameError):
        play(empty, "cross", hoap())
    with pytest.raises(InvalidInputError, match=r"two motions \(n, J\) and \(m, J\)"):
        joint_dtw_distance(np.zeros((3, 2)), np.zeros((3, 3)))
