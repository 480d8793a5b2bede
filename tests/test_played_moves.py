"""Moves as the executor plays them (kinretarget.played_moves) and the paced approach (kinretarget.sim.plan):
split moves keep the curve on their straight segment whatever the timing, grazing moves of a real clip are
found and straightened, and no approach or return is faster than its share of the velocity limits."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import kinretarget as kr
from kinretarget.collision import SelfCollision
from kinretarget.errors import InvalidInputError
from kinretarget.interpolation import play
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.played_moves import FRACTIONS, colliding_played_moves, free_played_moves, split_moves
from kinretarget.retarget import Retargeter
from kinretarget.status import PoseStatus
from kinretarget.trajectory import JointTrajectory
from kinretarget.transitions import colliding_segments

INSIDE = 64  # samples between the two frames a split inserts


def _trajectory(time: np.ndarray, P: np.ndarray) -> JointTrajectory:
    names = tuple(f"j{i}" for i in range(P.shape[1]))
    status = np.zeros((time.size, 1), dtype=np.int32)
    return JointTrajectory(time, names, P, "test", ("right",), status, None)


@st.composite
def split_motions(draw: st.DrawFn) -> tuple[JointTrajectory, int, np.ndarray]:
    """A motion, one of its moves, and new step durations for the motion once that move is split."""
    T = draw(st.integers(2, 6))
    n = draw(st.integers(1, 4))
    P = draw(arrays(float, (T, n), elements=st.floats(-3.0, 3.0)))
    steps = draw(arrays(float, T - 1, elements=st.floats(0.01, 0.5)))
    k = draw(st.integers(0, T - 2))
    retimed = draw(arrays(float, T - 1 + len(FRACTIONS), elements=st.floats(0.005, 1.0)))
    return _trajectory(np.concatenate([[0.0], np.cumsum(steps)]), P), k, retimed


@settings(max_examples=80, deadline=None)
@given(split_motions())
def test_a_split_move_is_played_on_its_segment_whatever_the_timing(
    case: tuple[JointTrajectory, int, np.ndarray],
) -> None:
    traj, k, durations = case
    split = split_moves(traj, np.array([k]))
    assert split.n_frames == traj.n_frames + len(FRACTIONS)
    a, b = traj.positions[k], traj.positions[k + 1]
    inserted = split.positions[k + 1 : k + 1 + len(FRACTIONS)]
    np.testing.assert_allclose(inserted, a + np.asarray(FRACTIONS)[:, None] * (b - a), atol=1e-12)
    np.testing.assert_allclose(np.delete(split.positions, np.s_[k + 1 : k + 1 + len(FRACTIONS)], 0), traj.positions)
    assert np.all(split.status[k + 1 : k + 1 + len(FRACTIONS)] & PoseStatus.DETOUR)
    # any timing the retiming may give it: between the two inserted frames the curve stays on a -> b
    time = np.concatenate([[0.0], np.cumsum(durations)])
    t = np.linspace(time[k + 1], time[k + 1 + len(FRACTIONS) - 1], INSIDE)
    q, _ = play(time, split.positions, t)
    delta = b - a
    scale = float(np.abs(delta).max())
    if scale < 1e-9:
        np.testing.assert_allclose(q, np.tile(a, (INSIDE, 1)), atol=1e-9)
        return
    share = (q - a) @ delta / float(delta @ delta)
    np.testing.assert_allclose(q, a + share[:, None] * delta, atol=1e-9 * max(scale, 1.0))
    assert share.min() >= FRACTIONS[0] - 1e-9 and share.max() <= FRACTIONS[-1] + 1e-9


def test_a_split_move_carries_the_base_at_its_share() -> None:
    base = np.array([[0.0, 0.0, 0.7, 0.0, 0.0, 0.0, 1.0], [0.4, 0.0, 0.7, 0.0, 0.0, np.sin(0.5), np.cos(0.5)]])
    no_arms = np.zeros((2, 0), np.int32)
    traj = JointTrajectory(np.array([0.0, 0.2]), ("j0",), np.array([[0.0], [1.0]]), "test", (), no_arms, base)
    split = split_moves(traj, np.array([0]))
    assert split.base is not None and split.n_frames == 4
    np.testing.assert_allclose(split.base[[0, -1]], base)
    np.testing.assert_allclose(split.base[1:3, 0], 0.4 * np.asarray(FRACTIONS), atol=1e-12)
    yaw = 2.0 * np.arctan2(split.base[1:3, 5], split.base[1:3, 6])  # the turn about z, 1 rad in all
    np.testing.assert_allclose(yaw, np.asarray(FRACTIONS), atol=1e-12)


def test_split_moves_refuses_moves_outside_the_trajectory() -> None:
    traj = _trajectory(np.array([0.0, 0.1, 0.2]), np.zeros((3, 2)))
    with pytest.raises(InvalidInputError, match=r"\[0, 1\]"):
        split_moves(traj, np.array([2]))
    with pytest.raises(InvalidInputError, match="non-negative"):
        free_played_moves(traj, kr.load_robot("hoap"), rounds=-1)


@pytest.fixture(scope="module")
def g1_clip() -> tuple[kr.Robot, SelfCollision, JointTrajectory, JointTrajectory]:
    """G1 on the bundled clip: the retargeted trajectory and the one made executable."""
    from kinretarget.executable import make_executable

    robot = kr.load_robot("g1")
    checker = SelfCollision.build(robot)
    traj, _ = Retargeter(robot).retarget(read_demonstration(bundled_clip()))
    return robot, checker, traj, make_executable(traj, robot, checker)[0]


def test_the_executable_clip_is_free_along_the_played_curve(
    g1_clip: tuple[kr.Robot, SelfCollision, JointTrajectory, JointTrajectory],
) -> None:
    """On G1 the bundled clip has moves whose straight segment is free and whose played curve grazes
    (found with the retiming of make_executable); every move of the executable trajectory is free as played."""
    from kinretarget.bridges import bridge_jumps
    from kinretarget.holding import hold_against_gravity
    from kinretarget.off_limits import keep_off_limits
    from kinretarget.timing import retime
    from kinretarget.transitions import repair_transitions

    robot, checker, traj, executable = g1_clip
    before = hold_against_gravity(traj, robot, checker, fraction=0.8)[0]
    before = keep_off_limits(bridge_jumps(before, robot, checker, fraction=0.5)[0], robot, checker, margin=0.03)[0]
    before = retime(repair_transitions(before, robot, checker)[0], robot)[0]
    grazing = colliding_played_moves(checker, before)
    Q = before.configurations(robot)
    assert grazing.any()
    assert not colliding_segments(checker, Q)[grazing].any()  # their straight moves are free
    assert not colliding_played_moves(checker, executable).any()
    assert not checker.in_collision_batch(executable.configurations(robot)).any()
    assert executable.steps(robot).ratio.max(initial=0.0) <= 1.0 + 1e-9


def test_an_unsplittable_move_is_reported_not_hidden(
    g1_clip: tuple[kr.Robot, SelfCollision, JointTrajectory, JointTrajectory],
) -> None:
    """A move whose straight segment collides cannot be straightened: it is left, and reported."""
    robot, checker, _, _ = g1_clip
    arm = robot.arms["right"]
    rng = np.random.default_rng(0)
    Q = np.tile(robot.q_neutral, (600, 1))
    Q[:, arm.q_index] = rng.uniform(arm.lower, arm.upper, (600, arm.q_index.size))
    Q = Q[~checker.in_collision_batch(Q)]
    pairs = Q[: (Q.shape[0] // 2) * 2].reshape(-1, 2, robot.model.nq)
    hit = colliding_segments(checker, pairs.reshape(-1, robot.model.nq))[::2]
    a, b = pairs[np.flatnonzero(hit)[0]]
    traj = JointTrajectory.from_configurations(robot, [0.0, 1.0], np.stack([a, b]))
    out, report = free_played_moves(traj, robot, checker)
    assert report.grazing == (0,) and report.left == (0,) and not report.ok
    assert out.n_frames == 2  # nothing inserted that would not help


def test_the_approach_and_the_return_are_paced_by_the_velocity_limits() -> None:
    """A 1 s approach over a large move would pass half of the velocity limits: it takes longer, and its
    fastest joint reaches that share exactly; a short move keeps the requested second."""
    from kinretarget.sim import Simulation
    from kinretarget.sim.plan import MOVE_SPEED_SHARE, paced_duration, plan_execution

    robot = kr.load_robot("hoap")
    arm = robot.arms["right"]
    far = robot.q_neutral.copy()
    far[arm.q_index] = 0.9 * arm.upper + 0.1 * arm.lower
    near = robot.q_neutral.copy()
    near[arm.q_index] += 0.01
    with Simulation(robot, base="fixed") as sim:
        speed = MOVE_SPEED_SHARE * robot.velocity_limits(sim.body.joints.names)
        for q, longer in ((far, True), (near, False)):
            Qd = np.stack([sim.body.joints.joints_from_configuration(q)] * 2)
            plan = plan_execution(sim, None, np.array([0.0, 0.5]), Qd, approach=1.0, hold=0.0, return_duration=1.0)
            approach = plan.edges[0] * sim.time_step
            assert (approach > 1.05) is longer
            fastest = np.abs(plan.v[: plan.edges[0]]).max(axis=0) / speed
            assert fastest.max() <= 1.0 + 1e-3
            if longer:
                assert fastest.max() == pytest.approx(1.0, abs=0.02)
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    # along 3 rad of path the second joint moves at the path's speed on its own segment: 1.875 * 3 / 1.0
    assert paced_duration(path, np.array([10.0, 1.0]), 0.5) == pytest.approx(1.875 * 3.0)


def test_the_approach_passes_only_poses_the_arms_can_hold() -> None:
    """talos raising its right arm overhead: the straight approach passes the horizontal, where its
    shoulder roll (22 N m) cannot hold the arm (27 N m); a slow approach along it sagged 2.4 rad behind.
    The approach goes through holdable poses instead, and the arm arrives."""
    from kinretarget.holding import Holdable, gravity_shares
    from kinretarget.sim import PositionControl, Simulation, execute
    from kinretarget.sim.plan import MOVE_HOLD_SHARE, waypoints

    robot = kr.load_robot("talos")
    up = robot.q_neutral.copy()
    up[robot.model.joints[robot.joint_id("arm_right_2_joint")].idx_q] = -2.85
    with Simulation(robot, base="fixed", self_collision=True) as sim:
        checker = sim.collision_checker()
        joints = sim.body.joints
        a, b = joints.joints_from_configuration(robot.q_neutral), joints.joints_from_configuration(up)
        path = waypoints(sim, checker, a, b)
        dense = [p + s * (q - p) for p, q in itertools.pairwise(path) for s in np.linspace(0, 1, 40)]
        Q = np.tile(robot.q_neutral, (len(dense), 1))
        joints.set_in_configuration(Q, np.array(dense))
        Q_straight = robot.q_neutral + np.linspace(0.0, 1.0, 40)[:, None] * (up - robot.q_neutral)
        assert gravity_shares(robot, Q_straight)["right"].max() > 1.0
        assert gravity_shares(robot, Q)["right"].max() <= MOVE_HOLD_SHARE + 0.02
        assert not Holdable(checker).in_collision(up)
        traj = JointTrajectory.from_configurations(robot, [0.0, 0.5], np.stack([up, up]))
        sim.reset()
        execution = execute(sim, traj, PositionControl(), return_to_neutral=False)
    assert execution.feasible, execution.summary()
    assert float(execution.joint_max.max()) < 0.05  # [rad] it arrived
