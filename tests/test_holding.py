"""Poses the arms can hold against gravity: kinretarget.holding on talos, whose shoulders are weak."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import kinretarget as kr
from kinretarget.collision import SelfCollision
from kinretarget.errors import InvalidInputError
from kinretarget.executable import make_executable
from kinretarget.holding import _wrist_points, gravity_shares, hold_against_gravity
from kinretarget.status import PoseStatus
from kinretarget.trajectory import JointTrajectory

GRAVITY = int(PoseStatus.GRAVITY)


def chain_shares(robot: kr.Robot, side: str, Q: np.ndarray) -> np.ndarray:
    """Gravity's largest share of an effort limit over the arm's own URDF joints (``arm_<side>_*``), per
    frame: computed here from the joint names, not from the module's chain."""
    model, data = robot.model, robot.model.createData()
    rows = [
        model.joints[j].idx_v
        for j in range(1, model.njoints)
        if model.names[j].startswith(f"arm_{side}_") and model.effortLimit[model.joints[j].idx_v] > 0.0
    ]
    assert len(rows) >= 4
    effort = model.effortLimit[rows]
    return np.array([np.max(np.abs(pin.computeGeneralizedGravity(model, data, q)[rows]) / effort) for q in Q])


@pytest.fixture(scope="module")
def stretched(robots: dict[str, kr.Robot]) -> tuple[kr.Robot, JointTrajectory]:
    """talos holding both arms out nearly stretched at shoulder height, sweeping from half sideways to
    sideways: 1 s at 30 fps."""
    robot = robots["talos"]
    T = 30
    time = np.arange(T) / 30.0
    Q = np.repeat(robot.q_neutral[None, :], T, axis=0)
    for side, arm in robot.arms.items():
        sign = 1.0 if side == "left" else -1.0
        yaw = sign * np.linspace(0.8, 1.5, T)
        reach = 0.93 * arm.reach[1]
        p = np.stack([np.cos(yaw), np.sin(yaw), np.zeros(T)], axis=1)
        p *= reach / np.linalg.norm(p, axis=1, keepdims=True)
        sol = arm.solve(arm.shoulder + p, np.full(T, 0.5))
        assert sol.ok.all()
        Q[:, arm.q_index] = sol.q
    status = np.zeros((T, 2), dtype=np.int32)
    return robot, JointTrajectory.from_configurations(robot, time, Q, status, arms=("left", "right"))


def test_held_poses_need_at_most_the_share_and_stay_valid(stretched) -> None:
    robot, traj = stretched
    Q0 = traj.configurations(robot)
    before = {side: chain_shares(robot, side, Q0) for side in traj.arms}
    assert all(b.max() > 1.0 for b in before.values())  # gravity alone needs more than the effort limits
    checker = SelfCollision.build(robot)
    out, done = hold_against_gravity(traj, robot, checker, fraction=0.8)
    Q1 = out.configurations(robot)
    assert done.unresolved == () and done.worst_before > 1.0 and done.worst_after <= 0.8 + 1e-12
    for side in traj.arms:
        arm = robot.arms[side]
        assert chain_shares(robot, side, Q1).max() <= 0.8 + 1e-9
        q_arm = Q1[:, arm.q_index]
        assert np.all((q_arm >= arm.lower - 1e-9) & (q_arm <= arm.upper + 1e-9))
        changed = np.any(Q1[:, arm.q_index] != Q0[:, arm.q_index], axis=1)
        flagged = out.arm_status(side) & GRAVITY != 0
        assert np.array_equal(changed, flagged) and changed.any()
        assert np.array_equal(changed, before[side] > 0.8)  # only the poses that needed it
        w0, _ = arm.forward_fast(np.ascontiguousarray(Q0[:, arm.q_index]))
        w1, _ = arm.forward_fast(np.ascontiguousarray(q_arm))
        assert np.linalg.norm(w1 - w0, axis=1).max() <= done.largest_shift + 1e-6
        # a motion still: no step larger than the original's largest plus the 0.1 rad slack
        assert np.abs(np.diff(q_arm, axis=0)).max() <= np.abs(np.diff(Q0[:, arm.q_index], axis=0)).max() + 0.1
    assert not checker.in_collision_batch(Q1).any()
    # the other joints are untouched
    others = np.setdiff1d(np.arange(robot.model.nq), np.concatenate([a.q_index for a in robot.arms.values()]))
    assert np.array_equal(Q1[:, others], Q0[:, others])
    assert done.swivelled + done.moved == sum(int((s > 0.8).sum()) for s in before.values())


def test_a_stricter_share_moves_the_wrists_farther(stretched) -> None:
    robot, traj = stretched
    checker = SelfCollision.build(robot)
    _, loose = hold_against_gravity(traj, robot, checker, fraction=0.9)
    _, strict = hold_against_gravity(traj, robot, checker, fraction=0.6)
    assert strict.largest_shift > loose.largest_shift
    assert strict.swivelled + strict.moved >= loose.swivelled + loose.moved


def test_a_holdable_trajectory_comes_back_as_it_was(robots: dict[str, kr.Robot]) -> None:
    robot = robots["hoap"]  # its arms need at most ~30 % of their effort limits for gravity
    T = 10
    Q = np.repeat(robot.q_neutral[None, :], T, axis=0)
    traj = JointTrajectory.from_configurations(robot, np.arange(T) / 30.0, Q, np.zeros((T, 2), np.int32))
    out, done = hold_against_gravity(traj, robot)
    assert out is traj and done.swivelled == done.moved == 0 and done.worst_after == done.worst_before < 0.8
    assert set(gravity_shares(robot, Q)) == set(robot.arms)


def test_talos_executes_what_it_holds_in_pybullet(stretched) -> None:
    from kinretarget.sim import PositionControl, Simulation, execute

    robot, traj = stretched
    with Simulation(robot, base="fixed", self_collision=True) as sim:
        checker = sim.collision_checker()
        results = {}
        for hold in (None, 0.8):
            motion, done = make_executable(traj, robot, checker, hold_fraction=hold)
            assert (done.holding is None) == (hold is None)
            sim.reset()
            results[hold] = execute(sim, motion, PositionControl())
    # unheld, the arms sag far below the plan; held, they follow it
    assert results[None].joint_max.max() > 0.3
    assert results[0.8].feasible and results[0.8].joint_max.max() < 0.1


@pytest.mark.parametrize(
    "bad",
    [
        dict(fraction=0.0),
        dict(fraction=1.5),
        dict(fraction=float("nan")),
        dict(step=0.0),
        dict(step=1.0),
        dict(max_turn=-0.1),
        dict(min_scale=0.0),
        dict(swivels=1),
    ],
)
def test_bad_settings_are_refused(stretched, bad: dict) -> None:
    robot, traj = stretched
    with pytest.raises(InvalidInputError, match=next(iter(bad))):
        hold_against_gravity(traj, robot, **bad)


@pytest.mark.parametrize("hold", [0.0, 2.0, float("nan"), "0.8"])
def test_make_executable_names_a_bad_hold_fraction(stretched, hold) -> None:
    robot, traj = stretched
    with pytest.raises(InvalidInputError, match="hold_fraction"):
        make_executable(traj, robot, hold_fraction=hold)


def test_a_trajectory_of_another_robot_is_refused(stretched, robots: dict[str, kr.Robot]) -> None:
    _, traj = stretched
    with pytest.raises(InvalidInputError, match="talos"):
        hold_against_gravity(traj, robots["hoap"])


@settings(max_examples=60, deadline=None)
@given(
    p=st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda v: math.hypot(*v) > 0.05),
    step=st.floats(0.02, 0.3),
)
def test_wrist_points_turn_in_the_vertical_plane_and_keep_their_distance_shares(p, step: float) -> None:
    p = np.asarray(p)
    down = np.array([0.0, 0.0, -1.0])
    turns = np.arange(step, math.radians(60.0) + 1e-9, step)
    angles = np.concatenate([[0.0], np.stack([turns, -turns], axis=1).reshape(-1)])
    scales = np.arange(1.0, 0.6 - 1e-9, -0.05)
    points = _wrist_points(p, down, angles, scales)
    np.testing.assert_allclose(points[0], p, atol=1e-12)
    d = np.linalg.norm(points - p, axis=1)
    assert np.all(np.diff(d) >= -1e-12)  # nearest first
    # every point lies in the plane of p and gravity, at one of the distance shares
    normal = np.cross(p, down)
    if np.linalg.norm(normal) > 1e-6:
        assert np.abs(points @ (normal / np.linalg.norm(normal))).max() < 1e-9
    shares = np.linalg.norm(points, axis=1) / np.linalg.norm(p)
    assert np.abs(shares[:, None] - scales[None, :]).min(axis=1).max() < 1e-9
    # and no point is turned farther than the largest turn
    cos = (points @ p) / (np.linalg.norm(points, axis=1) * np.linalg.norm(p))
    assert np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).max() <= 60.0 + 1e-6


def test_a_bridge_over_the_horizontal_passes_only_holdable_poses(robots: dict[str, kr.Robot]) -> None:
    """talos' right arm jumping from its side to overhead: the straight bridge lifts it through the
    horizontal, which its shoulder roll (22 N m) cannot hold (27 N m); with ``hold_fraction`` the bridge
    goes through poses that need at most that share (the elbow bends on the way), and ends where it did."""
    from kinretarget.bridges import bridge_jumps
    from kinretarget.holding import Holdable

    robot = robots["talos"]
    checker = SelfCollision.build(robot)
    up = robot.q_neutral.copy()
    up[robot.model.joints[robot.joint_id("arm_right_2_joint")].idx_q] = -2.85
    status = np.array([[0, 0], [0, int(PoseStatus.JUMPED)]], dtype=np.int32)
    traj = JointTrajectory.from_configurations(robot, [0.0, 0.1], np.stack([robot.q_neutral, up]), status)
    straight, _ = bridge_jumps(traj, robot, checker)
    held, report = bridge_jumps(traj, robot, checker, hold_fraction=0.8)
    assert chain_shares(robot, "right", straight.configurations(robot)).max() > 1.0
    Q = held.configurations(robot)
    assert report.bridged == (1,) and report.planned == (1,)
    np.testing.assert_allclose(Q[-1], up, atol=1e-12)
    dense = np.concatenate([a + np.linspace(0.0, 1.0, 20)[:, None] * (b - a) for a, b in itertools.pairwise(Q)])
    assert chain_shares(robot, "right", dense).max() <= 0.8 + 0.02
    assert not Holdable(checker).in_collision_batch(Q).any()
    with pytest.raises(InvalidInputError, match="hold_fraction"):
        bridge_jumps(traj, robot, checker, hold_fraction=1.5)
