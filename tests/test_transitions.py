"""Collision-free moves between frames (kinretarget.transitions), on real models and the real CMU clip."""

from __future__ import annotations

import json

import numpy as np
import pytest

import kinretarget as kr
from kinretarget.collision import SelfCollision
from kinretarget.errors import InvalidInputError
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter
from kinretarget.status import PoseStatus
from kinretarget.trajectory import JointTrajectory
from kinretarget.transitions import _interior, colliding_segments, free_path, repair_transitions


@pytest.fixture(scope="module")
def hoap() -> kr.Robot:
    return kr.load_robot("hoap")


@pytest.fixture(scope="module")
def checker(hoap: kr.Robot) -> SelfCollision:
    return SelfCollision.build(hoap)


def _blocked_pairs(robot: kr.Robot, checker: SelfCollision, n: int, seed: int = 0) -> list[tuple[np.ndarray, ...]]:
    """Pairs of free configurations (the right arm moved) whose straight move collides."""
    rng = np.random.default_rng(seed)
    arm = robot.arms["right"]
    out: list[tuple[np.ndarray, ...]] = []
    while len(out) < n:
        Q = np.tile(robot.q_neutral, (400, 1))
        Q[:, arm.q_index] = rng.uniform(arm.lower, arm.upper, (400, 4))
        free = Q[~checker.in_collision_batch(Q)]
        pairs = np.stack([free[:-1:2], free[1::2]], axis=1)
        hit = colliding_segments(checker, pairs.reshape(-1, robot.model.nq), 0.02)[::2]
        out += [tuple(p) for p in pairs[hit]]
    return out[:n]


def test_interior_samples_are_at_most_a_step_apart() -> None:
    rng = np.random.default_rng(1)
    Q = np.cumsum(rng.uniform(-0.3, 0.3, (30, 5)), axis=0)
    Q[10] = Q[9]  # a move that does not move
    samples, move = _interior(Q, 0.02)
    for k in range(Q.shape[0] - 1):
        path = np.vstack([Q[k], samples[move == k], Q[k + 1]])
        assert np.abs(np.diff(path, axis=0)).max() <= 0.02 + 1e-12
        # on the segment, in order
        d = path - Q[k]
        span = Q[k + 1] - Q[k]
        if np.abs(span).max() > 0:
            s = d @ span / (span @ span)
            np.testing.assert_allclose(d, np.outer(s, span), atol=1e-12)
            assert np.all(np.diff(s) > 0)


def test_a_free_path_goes_around_the_body(hoap: kr.Robot, checker: SelfCollision) -> None:
    arm = hoap.arms["right"]
    for qa, qb in _blocked_pairs(hoap, checker, 4):
        path = free_path(checker, qa, qb, seed=3)
        assert path is not None
        np.testing.assert_array_equal(path[0], qa)
        np.testing.assert_array_equal(path[-1], qb)
        assert not colliding_segments(checker, path).any() and not checker.in_collision_batch(path).any()
        qa_arm = path[:, arm.q_index]
        assert np.all(qa_arm >= arm.lower - 1e-12) and np.all(qa_arm <= arm.upper + 1e-12)
        others = np.setdiff1d(np.arange(hoap.model.nq), arm.q_index)
        np.testing.assert_array_equal(path[:, others], np.broadcast_to(qa[others], (path.shape[0], others.size)))
        again = free_path(checker, qa, qb, seed=3)
        assert again is not None
        np.testing.assert_array_equal(again, path)  # deterministic for a seed


def test_free_path_refuses_bad_ends(hoap: kr.Robot, checker: SelfCollision) -> None:
    q = hoap.q_neutral
    inside = q.copy()
    arm = hoap.arms["right"]
    rng = np.random.default_rng(2)
    while not checker.in_collision(inside):
        inside[arm.q_index] = rng.uniform(arm.lower, arm.upper)
    with pytest.raises(InvalidInputError, match="q_b is in collision"):
        free_path(checker, q, inside)
    with pytest.raises(InvalidInputError, match="step"):
        free_path(checker, q, q, step=0.0)
    with pytest.raises(InvalidInputError, match="configurations"):
        free_path(checker, q[:3], q)
    straight = free_path(checker, q, q)
    assert straight is not None and straight.shape == (2, hoap.model.nq)
    qa, qb = _blocked_pairs(hoap, checker, 1)[0]
    with pytest.raises(InvalidInputError, match="also"):
        free_path(checker, qa, qb, also=np.array([hoap.model.nq]))


def test_repair_replaces_only_the_colliding_moves(hoap: kr.Robot, checker: SelfCollision) -> None:
    (qa, qb), (qc, qd) = _blocked_pairs(hoap, checker, 2, seed=4)
    Q = np.stack([qa, qb, qb, qc, qd])  # moves 0 and 3 collide; 1 stands still; 2 is whatever it is
    time = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    traj = JointTrajectory.from_configurations(hoap, time, Q)
    before = colliding_segments(checker, Q)
    fixed, report = repair_transitions(traj, hoap, checker)
    assert report.colliding == tuple(np.flatnonzero(before).tolist()) and {0, 3} <= set(report.colliding)
    assert report.repaired == report.colliding and report.failed == () and report.ok
    assert report.moves == 4 and report.inserted == fixed.n_frames - traj.n_frames > 0
    Qf = fixed.configurations(hoap)
    assert not colliding_segments(checker, Qf).any()
    # the frames are kept, at their times; the inserted ones lie between, flagged DETOUR
    kept = np.isin(fixed.time, time)
    np.testing.assert_array_equal(fixed.time[kept], time)
    np.testing.assert_allclose(Qf[kept], Q, atol=1e-12)
    assert np.all(np.diff(fixed.time) > 0)
    assert np.all(fixed.status[~kept] & int(PoseStatus.DETOUR)) and not np.any(
        fixed.status[kept] & int(PoseStatus.DETOUR)
    )
    assert json.loads(report.to_json())["repaired"] == list(report.repaired)


def test_a_move_from_a_colliding_frame_is_reported_not_hidden(hoap: kr.Robot, checker: SelfCollision) -> None:
    arm = hoap.arms["right"]
    rng = np.random.default_rng(6)
    bad = hoap.q_neutral.copy()
    while not checker.in_collision(bad):
        bad[arm.q_index] = rng.uniform(arm.lower, arm.upper)
    Q = np.stack([hoap.q_neutral, bad])
    traj = JointTrajectory.from_configurations(hoap, [0.0, 0.1], Q)
    if not colliding_segments(checker, Q).any():
        pytest.skip("this seed's colliding frame is reached by a free move")
    fixed, report = repair_transitions(traj, hoap, checker)
    assert report.failed == (0,) and not report.ok and fixed.n_frames == 2


def test_the_retargeted_cmu_clip_moves_freely_between_frames() -> None:
    """On talos, 2 of the clip's 3,027 moves between valid frames graze the body; both are repaired."""
    talos = kr.load_robot("talos")
    checker = SelfCollision.build(talos)
    demo = read_demonstration(bundled_clip())  # without its T-pose frame 0
    plan, _ = Retargeter(talos, progress=False).retarget(demo)
    fixed, report = repair_transitions(plan, talos, checker)
    assert report.moves == 3027 and len(report.colliding) >= 1
    assert report.repaired == report.colliding and report.ok
    assert not colliding_segments(checker, fixed.configurations(talos)).any()
    assert fixed.n_frames == plan.n_frames + report.inserted


def test_bad_inputs(hoap: kr.Robot, checker: SelfCollision) -> None:
    traj = JointTrajectory.from_configurations(hoap, [0.0, 0.1], np.tile(hoap.q_neutral, (2, 1)))
    with pytest.raises(InvalidInputError, match="robot 'hoap', not 'talos'"):
        repair_transitions(traj, kr.load_robot("talos"))
    with pytest.raises(InvalidInputError, match="step"):
        repair_transitions(traj, hoap, checker, step=-1.0)
    with pytest.raises(InvalidInputError, match="configurations"):
        colliding_segments(checker, np.zeros((3, 2)))
    assert colliding_segments(checker, hoap.q_neutral[None]).shape == (0,)
