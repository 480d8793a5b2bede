"""Pushes that start at the neutral posture (issue 17 §1): the hand is planned to the box around the table."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import kinretarget as kr
from kinretarget.actions.approach import (
    APPROACH_MARGIN,
    LEAD_IN_FRAMES,
    SceneBox,
    SceneCollision,
    plan_approach,
    plan_reach_and_push,
    scene_boxes,
)
from kinretarget.actions.push import PushRecord, run_push
from kinretarget.actions.scene import PushSetup, plan_push, push_setup, push_simulation
from kinretarget.collision import SelfCollision
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.poses import PoseSelector
from kinretarget.status import PoseStatus
from kinretarget.transitions import colliding_segments


@cache
def _hoap() -> tuple[kr.Robot, PushSetup, PoseSelector]:
    robot = kr.load_robot("hoap")
    return robot, push_setup(robot), PoseSelector(robot)


def _approach(direction: str, share: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    robot, setup, selector = _hoap()
    q_ready = plan_push(setup, robot, direction, share * setup.max_distance, selector).configurations(robot)[0]
    Q, flags = plan_approach(setup, robot, direction, share * setup.max_distance, q_ready, selector, seed=seed)
    return Q, flags, q_ready


def test_the_scene_check_sees_a_box_around_the_hand_and_not_one_far_away() -> None:
    robot, _, selector = _hoap()
    arm = robot.arms["right"]
    W, _ = arm.forward_fast(robot.q_neutral[arm.q_index][None])
    around = SceneBox("box", W[0], np.full(3, 0.01))
    far = SceneBox("box", W[0] + np.array([1.0, 0.0, 0.0]), np.full(3, 0.01))
    assert SceneCollision(selector.checker, "right", (around,), 0.0).clearance(robot.q_neutral) < 0.0
    check = SceneCollision(selector.checker, "right", (far,), 0.05)
    # the arm is nowhere near 1 m ahead of its own wrist: about 1 m away (the hand's extent aside)
    assert 0.9 < check.clearance(robot.q_neutral) < 1.0
    assert not check.in_collision(robot.q_neutral)
    with pytest.raises(InvalidInputError, match="margin"):
        SceneCollision(selector.checker, "right", (far,), -0.01)


@pytest.mark.parametrize("direction", ["forward", "back", "left", "right"])
def test_the_approach_goes_from_neutral_to_the_ready_pose_clear_of_the_table_and_the_box(direction: str) -> None:
    robot, setup, selector = _hoap()
    share = 0.6
    Q, flags, q_ready = _approach(direction, share)
    np.testing.assert_array_equal(Q[0], robot.q_neutral)
    np.testing.assert_array_equal(Q[-1], q_ready)
    assert (flags[:-1] & int(PoseStatus.DETOUR)).all() and flags[-1] & int(PoseStatus.DETOUR) == 0
    # every frame free of self-collision under the exact meshes, every move under the selector's checker
    assert not SelfCollision.exact(robot).in_collision_batch(Q).any()
    assert not colliding_segments(selector.checker, Q, step=0.02).any()
    # the planned path (up to the lead-in) keeps the margin from the table and the box, at and between frames
    margin = APPROACH_MARGIN * setup.reach
    scene = SceneCollision(selector.checker, "right", scene_boxes(setup, direction, share * setup.max_distance), 0.0)
    planned = len(Q) - (LEAD_IN_FRAMES - 1)  # the lead-in's frames after the pre-ready pose
    clear = np.array([scene.clearance(q) for q in Q[:planned]])
    assert clear.min() >= margin - 1e-9
    steps = np.abs(np.diff(Q[:planned], axis=0)).max(axis=1)
    assert steps.max() <= 0.02 + 1e-9  # densified: the margin holds between frames to within the arm's sweep
    # the lead-in comes no closer to the scene than the ready pose does, by at most 1 % of the reach
    ready = scene.clearance(q_ready)
    lead = np.array([scene.clearance(q) for q in Q[planned:]])
    assert lead.min() >= min(margin, ready) - 0.01 * setup.reach - 1e-9


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000))
def test_any_seed_plans_a_free_approach(seed: int) -> None:
    robot, setup, selector = _hoap()
    Q, _, q_ready = _approach("right", 0.5, seed)
    scene = SceneCollision(selector.checker, "right", scene_boxes(setup, "right", 0.5 * setup.max_distance), 0.0)
    assert np.array_equal(Q[0], robot.q_neutral) and np.array_equal(Q[-1], q_ready)
    assert not colliding_segments(selector.checker, Q, step=0.02).any()
    assert min(scene.clearance(q) for q in Q[: len(Q) - LEAD_IN_FRAMES]) > 0.0


def test_a_push_from_neutral_is_within_the_joint_limits_and_ends_like_the_push_itself() -> None:
    robot, setup, selector = _hoap()
    D = 0.5 * setup.max_distance
    whole = plan_reach_and_push(setup, robot, "forward", D, selector)
    push = plan_push(setup, robot, "forward", D, selector)
    Q = whole.configurations(robot)
    np.testing.assert_array_equal(Q[0], robot.q_neutral)
    np.testing.assert_allclose(Q[-len(push.time) :], push.configurations(robot), atol=1e-12)
    # the push's steps keep their retimed durations (the retiming may stretch the few next to the approach)
    own, joined = np.diff(push.time), np.diff(whole.time[-len(push.time) :])
    assert (joined >= own * (1 - 1e-9)).all() and np.count_nonzero(joined > own * (1 + 1e-9)) <= 6
    v = np.abs(np.diff(whole.positions, axis=0)) / np.diff(whole.time)[:, None]
    assert (v <= robot.velocity_limits(whole.joint_names)[None] * (1 + 1e-6)).all()


@pytest.mark.parametrize("direction", ["forward", "left"])
def test_pushed_from_neutral_the_box_stays_put_until_the_push_and_then_moves_as_from_the_ready_pose(
    direction: str,
) -> None:
    robot, setup, selector = _hoap()
    D = 0.6 * setup.max_distance
    with push_simulation(robot) as sim:
        ready = run_push(setup, robot, direction, D, selector, sim)
        whole = plan_reach_and_push(setup, robot, direction, D, selector)
        record = run_push(setup, robot, direction, D, selector, sim, plan=plan_reach_and_push)
    assert record.feasible
    # the approach moves the box little more than putting the robot at the ready pose does (where the ready
    # pose grazes the box's edge both nudge it a few millimetres: on hoap's left push the lead-in 4.3 mm, the
    # reset at the ready pose 3.3 mm)
    t_ready = whole.time[int(np.flatnonzero(whole.status[:, 0] & int(PoseStatus.DETOUR))[-1]) + 1]

    def nudge(r: PushRecord, t: float) -> float:
        return float(np.linalg.norm(r.p_world_box[r.time <= t] - r.p_world_box[0], axis=1).max())

    assert nudge(record, t_ready) <= nudge(ready, 0.0) + 1.5e-3  # [m] (both on the trajectory's clock)
    # the same push after the approach: the box ends within a tenth of the push of where the ready-pose push
    # left it (measured: forward 0.1 mm, left 2.9 mm of 30, the lead-in's larger nudge) and as far as asked
    assert np.linalg.norm(record.moved - ready.moved) < 0.1 * D
    assert abs(record.moved @ setup.direction(direction) - D) < 0.1 * D


def test_a_back_push_whose_table_reaches_the_hanging_arm_is_refused() -> None:
    robot, setup, selector = _hoap()
    with pytest.raises(InvalidInputError, match="neutral arm"):
        plan_reach_and_push(setup, robot, "back", setup.max_distance, selector)
    q_ready = plan_push(setup, robot, "forward", 0.02, selector).configurations(robot)[0]
    for distance in (math.nan, -0.01, 2 * setup.max_distance):
        with pytest.raises(InvalidInputError, match="push distance"):
            plan_approach(setup, robot, "forward", distance, q_ready, selector)
    with pytest.raises(InvalidInputError, match="q_ready"):
        plan_approach(setup, robot, "forward", 0.02, np.full_like(q_ready, np.nan), selector)
    with pytest.raises(InvalidInputError, match="q_ready"):
        plan_approach(setup, robot, "forward", 0.02, q_ready[:-1], selector)
    with pytest.raises(UnknownNameError, match="forward"):
        plan_approach(setup, robot, "up", 0.02, q_ready, selector)
