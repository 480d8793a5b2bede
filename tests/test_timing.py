"""Timing: the torques a trajectory needs, and retiming to the velocity and effort limits."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import kinretarget as kr
from kinretarget.errors import InvalidInputError
from kinretarget.interpolation import rates
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter
from kinretarget.timing import DEFAULT_EFFORT_FRACTION, STATIC_SHARE, Retimer, joint_torques, retime
from kinretarget.trajectory import JointTrajectory


@pytest.fixture(scope="module")
def g1_wave(robots: dict[str, kr.Robot]) -> JointTrajectory:
    """Two seconds of the bundled clip on G1: a motion G1's URDF velocity limits allow but its efforts do not."""
    demo = read_demonstration(bundled_clip()).slice(0, 240)
    return Retargeter(robots["g1"]).retarget(demo)[0]


def _smooth(robot: kr.Robot, coefficients: list[float], T: int = 40) -> JointTrajectory:
    """Arm joints moving by a smooth bump of each coefficient's size [rad] from the neutral posture."""
    time = np.arange(T) / 60.0
    names = [n for arm in robot.arms.values() for n in arm.joint_names]
    Q = np.tile(robot.q_neutral, (T, 1))
    bump = np.sin(np.pi * np.arange(T) / (T - 1)) ** 2
    for k, name in enumerate(names):
        i = robot.model.joints[robot.model.getJointId(name)].idx_q
        lo, hi = robot.model.lowerPositionLimit[i], robot.model.upperPositionLimit[i]
        Q[:, i] = np.clip(Q[:, i] + coefficients[k % len(coefficients)] * bump, lo, hi)
    return JointTrajectory.from_configurations(robot, time, Q, np.zeros((T, 2), dtype=np.int32))


def test_a_pose_held_still_needs_exactly_its_gravity_torque(robots: dict[str, kr.Robot]) -> None:
    robot = robots["talos"]
    traj = _smooth(robot, [0.0])
    names, tau, share = joint_torques(traj, robot)
    g = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), robot.q_neutral)
    rows = [robot.model.joints[robot.model.getJointId(n)].idx_v for n in names]
    np.testing.assert_allclose(tau, np.tile(g[rows], (traj.n_frames, 1)), atol=1e-9)
    effort = robot.model.effortLimit[rows]
    np.testing.assert_allclose(share, np.abs(tau) / effort, rtol=1e-12)


@pytest.mark.parametrize("name", ["hoap", "g1", "talos"])
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(coefficients=st.lists(st.floats(-1.5, 1.5), min_size=4, max_size=4), scale=st.floats(1.5, 6.0))
def test_slowing_a_motion_by_s_divides_its_dynamic_torque_by_s_squared(robots, name, coefficients, scale) -> None:
    robot = robots[name]
    traj = _smooth(robot, coefficients)
    slow = JointTrajectory(traj.time * scale, traj.joint_names, traj.positions, traj.robot, traj.arms, traj.status)
    names, tau, _ = joint_torques(traj, robot)
    _, tau_slow, _ = joint_torques(slow, robot)
    data = robot.model.createData()
    Q = traj.configurations(robot)
    rows = [robot.model.joints[robot.model.getJointId(n)].idx_v for n in names]
    g = np.array([pin.computeGeneralizedGravity(robot.model, data, q)[rows] for q in Q])
    np.testing.assert_allclose(tau_slow - g, (tau - g) / scale**2, atol=1e-7 * (1.0 + np.abs(tau - g).max()))


def test_retimed_motion_stays_inside_its_share_of_the_efforts_and_the_velocity_limits(g1_wave, robots) -> None:
    robot = robots["g1"]
    _, _, share = joint_torques(g1_wave, robot)
    assert share.max() > 1.0  # at the demonstration's pace G1's joints cannot produce it
    out, report = retime(g1_wave, robot)
    _, _, after = joint_torques(out, robot)
    assert after.max() <= DEFAULT_EFFORT_FRACTION * (1.0 + 2e-3)
    # on the curve the executor plays, not only from frame to frame, no joint is faster than its limit
    peak = rates(out.time, out.positions).peak_speed / robot.velocity_limits(out.joint_names)
    assert peak.max() <= 1.0 + 2e-3
    assert report.effort_ratio[0] == pytest.approx(share.max()) and report.effort_ratio[1] == pytest.approx(after.max())
    assert out.steps(robot).ratio.max() <= 1.0 + 1e-9
    np.testing.assert_array_equal(out.positions, g1_wave.positions)  # the same poses
    np.testing.assert_array_equal(out.status, g1_wave.status)
    assert np.all(np.diff(out.time) >= np.diff(g1_wave.time) * (1.0 - 1e-12))  # no step is made shorter
    assert report.duration_after == pytest.approx(out.time[-1] - out.time[0])
    assert report.steps_slowed == int((np.diff(out.time) > np.diff(g1_wave.time) * (1 + 1e-9)).sum()) > 0
    assert report.static_frames == ()


def test_a_motion_inside_the_limits_keeps_its_timing(robots: dict[str, kr.Robot]) -> None:
    robot = robots["talos"]
    traj = _smooth(robot, [0.05, -0.05, 0.05, 0.02], T=400)  # 6.7 s for a few hundredths of a radian
    _, _, share = joint_torques(traj, robot)
    assert share.max() < 0.5
    out, report = retime(traj, robot)
    np.testing.assert_array_equal(out.time, traj.time)
    assert report.steps_slowed == 0


def test_a_smaller_effort_share_takes_longer(g1_wave, robots) -> None:
    """While no pose is static: below a share of about 0.35 gravity alone takes 90 % of some bounds, and
    those frames may use the rest of the full limit instead (STATIC_SHARE)."""
    robot = robots["g1"]
    reports = [retime(g1_wave, robot, effort_fraction=f)[1] for f in (1.0, 0.75, 0.5)]
    assert all(report.static_frames == () for report in reports)
    assert reports[0].duration_after < reports[1].duration_after < reports[2].duration_after


def test_two_retimings_in_a_row_report_as_one_from_the_first_input_to_the_last_output(g1_wave, robots) -> None:
    robot = robots["g1"]
    once, first = retime(g1_wave, robot, effort_fraction=1.0)
    twice, last = retime(once, robot, effort_fraction=0.5)
    both = first.then(last)
    assert both.duration_before == first.duration_before and both.duration_after == last.duration_after
    assert both.duration_after == pytest.approx(float(np.ptp(twice.time)))
    assert both.velocity_ratio == (first.velocity_ratio[0], last.velocity_ratio[1])
    assert both.effort_ratio == (first.effort_ratio[0], last.effort_ratio[1])
    assert both.effort_joint == first.effort_joint
    assert both.iterations == first.iterations + last.iterations and first.then(first) is first
    # the same as one step that runs twice
    timed = Retimer(robot, 1.0)
    assert timed.report is None
    np.testing.assert_array_equal(timed(g1_wave).time, once.time)
    assert timed.report == first
    timed.effort_fraction = 0.5
    np.testing.assert_array_equal(timed(once).time, twice.time)
    assert timed.report == both


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"effort_fraction": 0.0}, "effort_fraction must be in"),
        ({"effort_fraction": 1.5}, "effort_fraction must be in"),
        ({"velocity_fraction": float("nan")}, "velocity_fraction must be in"),
        ({"spread": -1}, "spread must be"),
        ({"max_iterations": 0}, "max_iterations must be"),
    ],
)
def test_bad_retiming_settings_are_refused(g1_wave, robots, kwargs, match) -> None:
    with pytest.raises(InvalidInputError, match=match):
        retime(g1_wave, robots["g1"], **kwargs)


def test_retiming_for_another_robot_is_refused(g1_wave, robots) -> None:
    with pytest.raises(InvalidInputError, match="g1"):
        retime(g1_wave, robots["hoap"])


def test_where_gravity_alone_takes_the_bound_the_motion_may_use_the_rest_of_the_effort(robots) -> None:
    """talos' shoulders need more than half their effort to hold the arms up at the demonstrator's heights:
    those frames are reported, and timing bounds their motion by what is left of the full effort."""
    robot = robots["talos"]
    demo = read_demonstration(bundled_clip()).slice(0, 240)
    traj = Retargeter(robot).retarget(demo)[0]
    out, report = retime(traj, robot)
    names, tau, share = joint_torques(out, robot)
    rows = [robot.model.joints[robot.model.getJointId(n)].idx_v for n in names]
    effort = robot.model.effortLimit[rows]
    data = robot.model.createData()
    gravity = np.array([pin.computeGeneralizedGravity(robot.model, data, q)[rows] for q in out.configurations(robot)])
    g = np.abs(gravity)
    heavy = g > STATIC_SHARE * DEFAULT_EFFORT_FRACTION * effort
    static = heavy.any(axis=1)
    assert static.any() and report.static_frames == tuple(np.flatnonzero(static).tolist())
    assert share[~static].max(initial=0.0) <= DEFAULT_EFFORT_FRACTION * (1.0 + 2e-3)
    bound = DEFAULT_EFFORT_FRACTION * effort
    room = np.where(heavy, np.maximum(effort - g, 0.1 * bound), bound - g)
    assert np.all(np.abs(tau - gravity) <= room * (1.0 + 2e-3) + 1e-9)


def test_make_executable_runs_the_steps_in_order_and_each_one_holds(g1_wave, robots) -> None:
    from kinretarget.collision import SelfCollision
    from kinretarget.executable import make_executable

    robot = robots["g1"]
    out, done = make_executable(g1_wave, robot)
    assert done.retiming is not None and done.retiming.static_frames == ()
    assert out.steps(robot).ratio.max() <= 1.0 + 1e-9
    assert joint_torques(out, robot)[2].max() <= DEFAULT_EFFORT_FRACTION * (1.0 + 2e-3)
    Q = out.configurations(robot)
    assert not SelfCollision.build(robot).in_collision_batch(Q).any()
    for arm in robot.arms.values():
        qa = Q[:, arm.q_index]
        assert np.all((qa >= arm.lower + 0.03 - 1e-12) & (qa <= arm.upper - 0.03 + 1e-12))
    kept, same = make_executable(g1_wave, robot, keep_time=True)
    assert same.retiming is None
    np.testing.assert_allclose(
        kept.time[-1] - kept.time[0], g1_wave.time[-1] - g1_wave.time[0] + same.bridges.added_time
    )
    with pytest.raises(InvalidInputError, match="effort_fraction"):
        make_executable(g1_wave, robot, effort_fraction=0.0)
