"""Continuity: joint steps against the velocity limits, and the lookahead plan that repairs jumps."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import kinretarget as kr
from kinretarget.collision import SelfCollision
from kinretarget.continuity import ContinuityPlanner, arm_jumps
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.poses import PoseSelector
from kinretarget.retarget import Retargeter
from kinretarget.robots import DEFAULT_VELOCITY_LIMIT
from kinretarget.status import PoseStatus
from kinretarget.timing import DEFAULT_EFFORT_FRACTION
from kinretarget.trajectory import JointTrajectory

BANDAI = SHARED / "data" / "mocap" / "bandai"
JUMPED, PLANNED = int(PoseStatus.JUMPED), int(PoseStatus.PLANNED)


def invalid_frames(robot: kr.Robot, checker: SelfCollision, Q: np.ndarray) -> int:
    """Frames outside an arm's joint limits (1e-7 rad slack) or in self-collision under ``checker``."""
    bad = checker.in_collision_batch(Q)
    for arm in robot.arms.values():
        qa = Q[:, arm.q_index]
        bad |= np.any((qa < arm.lower - 1e-7) | (qa > arm.upper + 1e-7), axis=1)
    return int(bad.sum())


def unflagged_jumps(robot: kr.Robot, planner: ContinuityPlanner, Q: np.ndarray, targets, time, status) -> int:
    """Jumps of the final track whose frame does not carry ``JUMPED``."""
    n = 0
    for side, P in targets.items():
        arm = robot.arms[side]
        limits = robot.velocity_limits(arm.joint_names)
        jumps = arm_jumps(
            arm, limits, Q[:, arm.q_index], P, time, planner.hand_factor, planner.min_jump, planner.max_step
        )
        n += int(np.count_nonzero(jumps & (status[side][1:] & JUMPED == 0)))
    return n


def test_velocity_limits_come_from_the_urdf_with_a_default_where_it_has_none() -> None:
    robot = kr.load_robot("hoap")  # a fresh model: its limits are changed below
    names = list(robot.arms["left"].joint_names)
    np.testing.assert_allclose(robot.velocity_limits(names), 6.0)  # hoap's URDF
    model = robot.model
    model.velocityLimit[model.joints[robot.joint_id(names[0])].idx_v] = 0.0
    model.velocityLimit[model.joints[robot.joint_id(names[1])].idx_v] = np.inf
    limits = robot.velocity_limits(names)
    assert limits[0] == DEFAULT_VELOCITY_LIMIT and limits[1] == DEFAULT_VELOCITY_LIMIT
    with pytest.raises(UnknownNameError, match="left_shoulder"):
        robot.velocity_limits(["no_such_joint"])


def test_joint_steps_find_the_one_fast_step(robots: dict[str, kr.Robot]) -> None:
    robot = robots["hoap"]
    T = 10
    time = np.arange(T) / 30.0
    Q = np.repeat(robot.q_neutral[None, :], T, axis=0)
    j = robot.arms["left"].q_index[1]
    Q[4:, j] += 0.5  # one step of 0.5 rad in 1/30 s: 15 rad/s against hoap's 6 rad/s
    traj = JointTrajectory.from_configurations(robot, time, Q, np.zeros((T, 2), dtype=np.int32), arms=("left", "right"))
    steps = traj.steps(robot)
    name = traj.joint_names[int(steps.joint[3])]
    assert steps.above().tolist() == [3]
    assert name == robot.model.names[int(np.flatnonzero([jm.idx_q == j for jm in robot.model.joints])[0])]
    assert steps.ratio[3] == pytest.approx(0.5 * 30.0 / 6.0, rel=1e-9)
    assert steps.joints_above() == {name: 1}
    summary = steps.summary()
    assert summary["frames_above_limit"] == 1 and summary["max_step_rad"] == pytest.approx(0.5, abs=1e-12)
    retimed = traj.retimed_to_limits(robot)
    assert retimed.steps(robot).above().size == 0
    # a step between two rests peaks at 1.5 times its mean speed on the played curve (kinretarget.interpolation)
    assert retimed.time[4] - retimed.time[3] == pytest.approx(1.5 * 0.5 / 6.0, rel=1e-6)


@pytest.mark.parametrize(
    "bad", [dict(tracks=1), dict(before=-1.0), dict(min_jump=float("nan")), dict(jump_weight=-1.0)]
)
def test_planner_refuses_bad_settings(bad: dict) -> None:
    with pytest.raises(InvalidInputError):
        ContinuityPlanner(**bad)


@pytest.fixture(scope="module")
def cmu_hoap(robots: dict[str, kr.Robot]):
    retargeter = Retargeter(robots["hoap"])
    demo = read_demonstration(bundled_clip()).slice(1, 1201).face_forward()  # 10 s at 120 fps
    frame_by_frame = replace(retargeter, continuity=None).retarget(demo)
    planned = retargeter.retarget(demo)
    return demo, frame_by_frame, planned


def test_plan_removes_jumps_of_the_bundled_clip_and_keeps_every_frame_valid(cmu_hoap, robots) -> None:
    _, (traj0, report0), (traj1, report1) = cmu_hoap
    robot = robots["hoap"]
    plan = report1.plan
    assert plan is not None and report0.plan is None
    before, after = sum(plan.jumps_before.values()), sum(plan.jumps_after.values())
    assert before >= 5 and after < before / 2
    big0 = int((np.abs(np.diff(traj0.positions, axis=0)) > 1.0).sum())
    big1 = int((np.abs(np.diff(traj1.positions, axis=0)) > 1.0).sum())
    assert big1 < big0
    Q = traj1.configurations(robot)
    assert invalid_frames(robot, SelfCollision.build(robot), Q) == 0
    assert report1.share("held") <= report0.share("held") + 1e-12
    # the flags say which frames were planned and which jumps are left
    status = {side: traj1.arm_status(side) for side in traj1.arms}
    assert sum(int(np.count_nonzero(s & PLANNED)) for s in status.values()) > 0
    assert sum(int(np.count_nonzero(s & JUMPED)) for s in status.values()) == after


def test_plan_keeps_following_the_demonstrators_elbow(cmu_hoap) -> None:
    _, (_, report0), (_, report1) = cmu_hoap
    for side in report1.arms:
        d0 = np.degrees(np.abs(report0.swivel_deviation()[side]))
        d1 = np.degrees(np.abs(report1.swivel_deviation()[side]))
        assert np.nanmedian(d1) <= np.nanmedian(d0) + 3.0  # within a few degrees where nothing forces it
    summary = report1.summary()
    assert summary["continuity"]["jumps_after"] == report1.plan.jumps_after
    assert summary["joint_steps"]["frames_above_limit"] == report1.steps.above().size


@pytest.mark.skipif(not BANDAI.is_dir(), reason="../shared/data (the Bandai gestures) is not beside this checkout")
def test_a_planned_frame_is_never_the_frame_by_frame_pose_under_another_name(robots) -> None:
    # a candidate equal to the frame-by-frame pose is that pose: a plan through it keeps its flags (on this
    # clip 24 of 43 planned frames were the frame-by-frame pose to 1e-9 rad before that rule)
    robot = robots["hoap"]
    retargeter = Retargeter(robot)
    demo = read_demonstration(BANDAI / "dataset-1" / "dataset-1_bow_active_001.bvh")
    traj0, _ = replace(retargeter, continuity=None).retarget(demo)
    traj1, _ = retargeter.retarget(demo)
    Q0, Q1 = traj0.configurations(robot), traj1.configurations(robot)
    n_planned = 0
    for side in traj1.arms:
        idx = robot.arms[side].q_index
        same = np.all(np.abs(Q1[:, idx] - Q0[:, idx]) <= 1e-9, axis=1)
        planned = traj1.arm_status(side) & PLANNED != 0
        assert not np.any(planned & same)
        n_planned += int(planned.sum())
    assert n_planned > 0


@pytest.mark.parametrize(("weight", "jumps"), [(1e4, 1), (0.0, 3)])
def test_the_plan_prefers_one_jump_to_a_flip_spread_over_several_fast_steps(weight: float, jumps: int) -> None:
    # joint 0 must travel 3.6 rad against a step limit of 1 rad: in three steps of 1.2 (each too fast, so
    # each a jump) or in one of 3.6; the overspeed alone is cheaper spread, the jumps' cost is not
    spread = [1.2, 2.4, 3.6, 3.6]
    at_once = [0.0, 0.0, 3.6, 3.6]
    cand = np.zeros((4, 2, 4))
    cand[:, 0, 0], cand[:, 1, 0] = spread, at_once
    planner = ContinuityPlanner(jump_weight=weight)
    path = planner._shortest_path(np.zeros((4, 2)), cand, np.zeros(4), np.ones((4, 4)), np.full(4, 0.25))
    q = np.concatenate([[0.0], cand[np.arange(4), path, 0]])
    assert int(np.count_nonzero(np.abs(np.diff(q)) > 1.0)) == jumps
    assert q[-1] == pytest.approx(3.6)


@pytest.mark.parametrize("has_before", [True, False])
def test_the_shortest_path_over_the_step_table_is_the_cheapest_of_all_paths(has_before: bool) -> None:
    # the steps' costs are tabled once per window and shared by its shortest paths: the path over the table
    # must be the cheapest by brute force, with nodes removed (inf) as collisions are found
    from itertools import product

    from kinretarget.continuity.kernels import step_cost
    from kinretarget.continuity.paths import path_over, step_costs

    rng = np.random.default_rng(3)
    L, K = 4, 3
    limits, jumps = rng.uniform(0.2, 1.0, (L, 4)), rng.uniform(0.2, 0.6, L)
    for trial in range(30):
        cand = rng.normal(0.0, 0.8, (L, K, 4))
        node = rng.uniform(0.0, 2.0, (L, K))
        node[rng.uniform(size=(L, K)) < 0.25] = np.inf
        node[:, trial % K] = rng.uniform(0.0, 2.0, L)  # one column stays: a path exists
        before = rng.normal(0.0, 0.8, 4) if has_before else None
        table = step_costs(cand, before, limits, jumps, 1e3, 1e4)
        path = path_over(node, table, has_before)

        def cost(p: tuple[int, ...], node=node, cand=cand, before=before) -> float:
            c = sum(node[t, k] for t, k in enumerate(p))
            if before is not None:
                c += step_cost(before, cand[0, p[0]], limits[0], jumps[0], 1e3, 1e4)
            for t in range(1, L):
                c += step_cost(cand[t - 1, p[t - 1]], cand[t, p[t]], limits[t], jumps[t], 1e3, 1e4)
            return c

        best = min(cost(p) for p in product(range(K), repeat=L))
        assert cost(tuple(int(k) for k in path)) == pytest.approx(best, rel=1e-12)


@pytest.mark.parametrize("name", ["g1", "talos"])  # offset shoulders
def test_the_compiled_offset_tracks_are_the_frame_by_frame_refinement(robots: dict[str, kr.Robot], name: str) -> None:
    # one compiled call per window must give, bit for bit, the tracks of refine_candidates called frame by
    # frame (the loop it replaces), also where tracks leave the limits and stay
    from kinretarget.continuity.candidates import _offset_tracks
    from kinretarget.continuity.jumps import wrap
    from kinretarget.continuity.kernels import swivels
    from kinretarget.ik.fast import refine_candidates

    robot = robots[name]
    rng = np.random.default_rng(5)
    for side, arm in robot.arms.items():
        L, M, cap = 40, 12, 0.2
        P = smooth_paths(arm, list(rng.uniform(-1.0, 1.0, 9)), L)
        ref = rng.uniform(-np.pi, np.pi, L)
        offsets = wrap(2.0 * np.pi * np.arange(M) / M)
        q_before = robot.q_neutral[arm.q_index].copy()
        _, elbow0 = arm.forward_fast(q_before[None, :])
        q, psi, valid = np.zeros((L, M + 1, 4)), np.zeros((L, M + 1)), np.zeros((L, M + 1), dtype=bool)
        _offset_tracks(arm, P, ref, offsets, cap, q_before, elbow0, q, psi, valid)
        prev, prev_elbow = np.repeat(q_before[None, :], M, axis=0), np.repeat(elbow0, M, axis=0)
        for t in range(L):
            Pm = np.ascontiguousarray(np.broadcast_to(P[t], (M, 3)))
            here = swivels(arm.shoulder, prev_elbow, Pm)
            psis = here + np.clip(wrap(ref[t] + offsets - here), -cap, cap)
            q_t, elbow, inside = refine_candidates(arm, Pm, psis, prev)
            prev = np.where(inside[:, None], q_t, prev)
            prev_elbow = np.where(inside[:, None], elbow, prev_elbow)
            np.testing.assert_array_equal(q[t, :M], q_t, err_msg=f"{side} frame {t}")
            np.testing.assert_array_equal(psi[t, :M], psis)
            np.testing.assert_array_equal(valid[t, :M], inside)
        assert valid[:, :M].any() and not valid[:, :M].all()  # both kinds of frames were compared


def test_a_frame_is_selected_with_no_configuration_checked_twice(robots: dict[str, kr.Robot]) -> None:
    # the capped swivel's pose, once found free, is not checked again as the frame's pose: no configuration
    # is checked twice in one frame, and every pose selected is still free and inside the limits
    robot = robots["hoap"]
    checker = SelfCollision.build(robot)

    class Counting:
        """The checker, with its per-arm queries counted (the selector resolves them once)."""

        def __init__(self) -> None:
            self.seen: list[bytes] = []

        def arm_query(self, side: str):
            query = checker.arm_query(side)

            def counted(q: np.ndarray) -> bool:
                self.seen.append(q.tobytes())
                return query(q)

            return counted

    counting = Counting()
    selector = PoseSelector(robot, checker=counting, lower_elbow=False, max_swivel_step=0.05)  # type: ignore[arg-type]
    arm = robot.arms["left"]
    paths = smooth_paths(arm, [1.0, 0.8, 0.6, 0.1, 0.5, 0.9, 2.0, 1.0, 0.5], 90)
    wanted = np.random.default_rng(0).uniform(-np.pi, np.pi, 90)  # far from the previous: the cap is taken
    q = robot.q_neutral.copy()
    psi = float("nan")
    capped = 0
    for t in range(paths.shape[0]):
        counting.seen.clear()
        got = selector.select_arm("left", paths[t], q, psi, float(wanted[t]))
        assert len(set(counting.seen)) == len(counting.seen)
        if not got.status & int(PoseStatus.HELD):
            assert not checker.arm_in_collision("left", q)
            assert np.all((q[arm.q_index] >= arm.lower - 1e-7) & (q[arm.q_index] <= arm.upper + 1e-7))
        capped += bool(np.isfinite(psi) and np.isfinite(got.swivel) and abs(got.swivel - psi) <= 0.05 + 1e-9)
        psi = got.swivel if np.isfinite(got.swivel) else psi
    assert capped > 10  # the capped branch was exercised


def smooth_paths(arm: kr.Arm, c: list[float], T: int) -> np.ndarray:
    """A smooth wrist path inside the arm's reach: a point in front of the shoulder moved by sinusoids
    (amplitudes ``c[0:3]``, phases ``c[3:6]``, frequencies ``1 + |c[6:9]|`` per second) [m]."""
    t = np.arange(T)[:, None] / 30.0
    reach = arm.upper_arm_length + arm.forearm_length
    amplitude, phase, frequency = np.asarray(c[0:3]), np.pi * np.asarray(c[3:6]), 1.0 + np.abs(c[6:9])
    centre = np.array([0.45, 0.0, -0.2]) * reach
    return arm.shoulder + centre + 0.35 * reach * amplitude * np.sin(2.0 * np.pi * frequency * t + phase)


@pytest.mark.parametrize("name", sorted(set(kr.list_robots()) - {"simple_humanoid"}))
@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(coefficients=st.lists(st.floats(-1.0, 1.0), min_size=9, max_size=9))
def test_planned_tracks_are_valid_and_flag_every_jump_left(robots, name: str, coefficients: list[float]) -> None:
    robot = robots[name]
    T = 45
    time = np.arange(T) / 30.0
    targets = {side: smooth_paths(arm, coefficients, T) for side, arm in robot.arms.items()}
    selector = PoseSelector(robot, max_swivel_step=0.2)
    planner = ContinuityPlanner()
    track = selector.track(targets, robot.q_neutral)
    planned, report = planner.plan(selector, targets, track, time, robot.q_neutral)
    assert invalid_frames(robot, selector.checker, planned.q) == 0
    assert sum(report.jumps_after.values()) <= sum(report.jumps_before.values())
    assert unflagged_jumps(robot, planner, planned.q, targets, time, planned.status) == 0
    for side in robot.arms:  # planned frames lie inside the planned windows
        inside = np.zeros(T, dtype=bool)
        for a, b in report.windows[side]:
            inside[a:b] = True
        assert not np.any((planned.status[side] & PLANNED != 0) & ~inside)
    # made executable, no step is faster than a velocity limit nor more forceful than half an effort limit
    from kinretarget.executable import make_executable
    from kinretarget.timing import joint_torques

    status = np.stack([planned.status[s] for s in robot.arms], axis=1).astype(np.int32)
    traj = JointTrajectory.from_configurations(robot, time, planned.q, status, arms=tuple(robot.arms))
    out, done = make_executable(traj, robot, selector.checker)
    assert out.steps(robot).ratio.max(initial=0.0) <= 1.0 + 1e-9
    assert done.retiming is not None
    static = np.zeros(out.n_frames, dtype=bool)
    static[list(done.retiming.static_frames)] = True
    assert joint_torques(out, robot)[2][~static].max(initial=0.0) <= DEFAULT_EFFORT_FRACTION * (1.0 + 2e-3)


@pytest.mark.skipif(not BANDAI.is_dir(), reason="../shared/data (the Bandai gestures) is not beside this checkout")
@pytest.mark.parametrize(
    ("name", "clip"),
    [
        ("g1", "dataset-2_wave-both-hands_youthful_002"),
        ("talos", "dataset-2_wave-both-hands_active_001"),
        ("hoap", "dataset-2_wave-both-hands_youthful_002"),
        ("icub", "dataset-2_wave-both-hands_youthful_002"),
        # romeo's both-hands wave lost no flip at its 15 mm margin (20 -> 20, its jumps 57 -> 21): its flips
        # are jumps no window avoids; the left-hand wave: 18 -> 10
        ("romeo", "dataset-2_wave-left-hand_active_001"),
        ("human", "dataset-2_wave-both-hands_youthful_002"),
    ],
)
def test_real_clips_that_flipped(robots: dict[str, kr.Robot], name: str, clip: str) -> None:
    robot = robots[name]
    demo = read_demonstration(next(BANDAI.glob(f"dataset-*/{clip}.bvh")))
    retargeter = Retargeter(robot)
    traj0, _ = replace(retargeter, continuity=None).retarget(demo)
    traj1, report1 = retargeter.retarget(demo)
    assert report1.plan is not None
    assert sum(report1.plan.jumps_after.values()) < sum(report1.plan.jumps_before.values())
    flips0 = int((np.abs(np.diff(traj0.positions, axis=0)) > 1.0).sum())  # single-frame steps over 1 rad
    flips1 = int((np.abs(np.diff(traj1.positions, axis=0)) > 1.0).sum())
    assert flips1 < flips0
    assert invalid_frames(robot, SelfCollision.build(robot), traj1.configurations(robot)) == 0
    # what is left is slowed to the limits: no step of the executable trajectory is too fast or too forceful
    from kinretarget.executable import make_executable
    from kinretarget.timing import joint_torques

    executable, done = make_executable(traj1, robot)
    assert executable.steps(robot).above().size == 0
    assert done.retiming is not None
    static = np.zeros(executable.n_frames, dtype=bool)
    static[list(done.retiming.static_frames)] = True
    assert joint_torques(executable, robot)[2][~static].max(initial=0.0) <= DEFAULT_EFFORT_FRACTION * (1.0 + 2e-3)
    assert invalid_frames(robot, SelfCollision.build(robot), executable.configurations(robot)) == 0


@pytest.mark.skipif(not BANDAI.is_dir(), reason="../shared/data (the Bandai gestures) is not beside this checkout")
def test_g1_waving_is_executed_once_timed_to_its_efforts(robots: dict[str, kr.Robot]) -> None:
    """G1 waving both hands: retimed to the velocity limits alone, its arms whirl faster than 25 N m can
    stop them and fall 0.7 rad behind the plan in PyBullet; made executable, the wave is followed."""
    from kinretarget.bridges import bridge_jumps
    from kinretarget.executable import make_executable
    from kinretarget.sim import PositionControl, Simulation, execute
    from kinretarget.transitions import repair_transitions

    robot = robots["g1"]
    demo = read_demonstration(next(BANDAI.glob("dataset-2/dataset-2_wave-both-hands_active_002.bvh")))
    traj, _ = Retargeter(robot).retarget(demo)
    velocity_only = repair_transitions(bridge_jumps(traj, robot)[0], robot)[0].retimed_to_limits(robot)
    executable, _ = make_executable(traj, robot)
    with Simulation(robot, base="fixed", self_collision=True) as sim:
        before = execute(sim, velocity_only, PositionControl())
        sim.reset()
        after = execute(sim, executable, PositionControl())
    assert float(before.joint_max.max()) > 0.5  # [rad]
    assert after.feasible, after.summary()
    assert float(after.joint_max.max()) < 0.1  # [rad]


def test_nearest_turn_unwraps_only_where_the_limits_allow_another_turn() -> None:
    from kinretarget.ik.kernel import nearest_turn

    two_pi = 2.0 * np.pi
    assert nearest_turn(-3.0, 3.2, -7.0, 7.0) == pytest.approx(-3.0 + two_pi, abs=1e-12)  # crossing +-pi
    assert nearest_turn(-3.0, 3.2, -3.1, 3.1) == -3.0  # one turn fits: unchanged
    assert nearest_turn(1.0, 1.0 + 2 * two_pi, -8.0, 8.0) == pytest.approx(1.0 + two_pi, abs=1e-12)  # stays inside
    assert nearest_turn(1.0, 1.0 + 2 * two_pi, -7.0, 7.0) == 1.0  # 1 + 2 pi is beyond the limit
    assert nearest_turn(-3.0, 3.2, -1e11, 1e11) == pytest.approx(-3.0 + two_pi, abs=1e-12)  # no limits


def test_a_joint_with_more_than_a_turn_keeps_unwrapping_when_tracked(tmp_path) -> None:
    """hoap with its left shoulder pitch widened to +-7 rad: from a previous pose one turn up, the IK stays
    on that turn instead of jumping 2 pi back."""
    from kinretarget.ik.fast import solve_single
    from kinretarget.specs import get_spec

    spec = get_spec("hoap")
    text = (Path(kr.__file__).parents[1] / "robots" / "hoap.urdf").read_text()
    joint = spec.arms["left"].joints[0]
    start = text.index(f'<joint name="{joint}"')
    limit = text.index("<limit", start)
    end = text.index("/>", limit)
    text = text[:limit] + '<limit effort="1.5" velocity="6.0" lower="-7.0" upper="7.0"' + text[end:]
    urdf = tmp_path / "hoap_wide.urdf"
    urdf.write_text(text)
    robot = kr.Robot.from_urdf(
        urdf, arms=spec.arms, base=spec.base, package_dirs=[Path(kr.__file__).parents[1] / "robots"]
    )
    arm = robot.arms["left"]
    assert arm.upper[0] == pytest.approx(7.0)
    q = arm.lower + np.array([0.0, 0.4, 0.6, 0.5]) * (arm.upper - arm.lower)
    q[0] = 0.3
    wrist, _ = arm.forward(q)
    up = q + np.array([2.0 * np.pi, 0.0, 0.0, 0.0])  # the same pose, one turn up (inside the limits)
    one = solve_single(arm, wrist, None, up)
    assert one is not None
    np.testing.assert_allclose(one.q, up, atol=1e-6)


def test_bridge_jumps_makes_a_flagged_jump_a_smooth_free_move(robots: dict[str, kr.Robot]) -> None:
    from kinretarget.bridges import bridge_jumps

    robot = robots["hoap"]
    arm = robot.arms["left"]
    T = 8
    time = np.arange(T) / 30.0
    Q = np.repeat(robot.q_neutral[None, :], T, axis=0)
    Q[4:, arm.q_index[0]] -= 1.2  # the shoulder pitch jumps by 1.2 rad into frame 4 (36 rad/s)
    status = np.zeros((T, 2), dtype=np.int32)
    status[4, 0] = JUMPED
    traj = JointTrajectory.from_configurations(robot, time, Q, status, arms=("left", "right"))
    out, bridges = bridge_jumps(traj, robot, fraction=0.5)
    assert bridges.bridged == (4,) and bridges.failed == () and bridges.inserted == out.n_frames - T > 0
    steps = out.steps(robot)
    assert steps.ratio.max() <= 0.5 * 1.0001  # peak speed at half the limit (min-jerk, at rest at both ends)
    duration = 1.875 * 1.2 / (0.5 * 6.0)
    assert bridges.added_time == pytest.approx(duration - 1.0 / 30.0, rel=1e-9)
    np.testing.assert_allclose(out.time[-1], time[-1] + bridges.added_time, rtol=0, atol=1e-12)
    Q_out = out.configurations(robot)
    np.testing.assert_array_equal(Q_out[:4], Q[:4])
    np.testing.assert_array_equal(Q_out[-4:], Q[-4:])
    inserted = out.arm_status("left") & int(PoseStatus.DETOUR) != 0
    assert int(inserted.sum()) == bridges.inserted
    assert not SelfCollision.build(robot).in_collision_batch(Q_out).any()
    # nothing flagged: nothing changes
    same, none = bridge_jumps(JointTrajectory.from_configurations(robot, time, Q, arms=("left", "right")), robot)
    assert none.inserted == 0 and same.n_frames == T
    with pytest.raises(InvalidInputError, match="fraction"):
        bridge_jumps(traj, robot, fraction=0.0)


@pytest.mark.skipif(not BANDAI.is_dir(), reason="../shared/data (the Bandai gestures) is not beside this checkout")
def test_bridged_jumps_are_tracked_in_pybullet(robots: dict[str, kr.Robot]) -> None:
    """G1 waving both hands: the jumps left after planning, retimed at the velocity limit, throw the arm
    metres off in PyBullet; bridged from rest to rest they are followed."""
    from kinretarget.bridges import bridge_jumps
    from kinretarget.sim import PositionControl, Simulation, execute
    from kinretarget.transitions import repair_transitions

    robot = robots["g1"]
    demo = read_demonstration(next(BANDAI.glob("dataset-2/dataset-2_wave-both-hands_youthful_002.bvh")))
    traj, report = Retargeter(robot).retarget(demo)
    assert report.plan is not None and sum(report.plan.jumps_after.values()) > 0
    errors = {}
    with Simulation(robot, base="fixed", self_collision=True) as sim:
        for bridged in (False, True):
            t = bridge_jumps(traj, robot)[0] if bridged else traj
            t = repair_transitions(t, robot)[0].retimed_to_limits(robot)
            sim.reset()
            errors[bridged] = float(execute(sim, t, PositionControl()).joint_max.max())
    assert errors[False] > 1.0  # [rad] the arm does not follow a jump at the velocity limit
    assert errors[True] < 0.5 * errors[False]


def test_bad_plan_inputs_are_refused_with_what_was_wrong(robots: dict[str, kr.Robot]) -> None:
    from kinretarget.bridges import bridge_jumps

    robot = robots["hoap"]
    T = 6
    time = np.arange(T) / 30.0
    selector = PoseSelector(robot)
    targets = {s: np.repeat(a.shoulder[None] + [0.1, 0.0, -0.1], T, axis=0) for s, a in robot.arms.items()}
    track = selector.track(targets, robot.q_neutral)
    plan = ContinuityPlanner().plan
    cases = [
        (lambda: plan(selector, targets, track, time[:3], robot.q_neutral), "time must be increasing"),
        (lambda: plan(selector, targets, track, time[::-1], robot.q_neutral), "time must be increasing"),
        (lambda: plan(selector, {"left": targets["left"]}, track, time, robot.q_neutral), "missing: right"),
        (lambda: plan(selector, {s: p * np.nan for s, p in targets.items()}, track, time, robot.q_neutral), "NaN"),
        (lambda: plan(selector, targets, track, time, np.zeros(3)), "q_start must have shape"),
        (lambda: plan(selector, targets, track, time, robot.q_neutral, {"left": np.zeros(2)}), "swivels must have"),
    ]
    for call, message in cases:
        with pytest.raises(InvalidInputError, match=message):
            call()
    traj = JointTrajectory.from_configurations(robot, time, track.q, arms=("left", "right"))
    with pytest.raises(InvalidInputError, match="for robot 'hoap', not 'talos'"):
        traj.steps(robots["talos"])
    with pytest.raises(InvalidInputError, match="not 'talos'"):
        bridge_jumps(traj, robots["talos"])


def test_keep_off_limits_moves_arm_joints_inside_the_margin_and_never_into_collision(robots) -> None:
    from kinretarget.off_limits import keep_off_limits

    robot = robots["talos"]
    demo = read_demonstration(bundled_clip()).slice(240, 420)
    traj, _ = Retargeter(robot).retarget(demo)
    arms = [robot.arms[s] for s in traj.arms]
    cols = [traj.joint_names.index(n) for arm in arms for n in arm.joint_names]
    lo = np.concatenate([arm.lower for arm in arms])
    hi = np.concatenate([arm.upper for arm in arms])
    near = (traj.positions[:, cols] < lo + 0.03) | (traj.positions[:, cols] > hi - 0.03)
    assert near.any()  # the clip runs along talos' limits
    out, report = keep_off_limits(traj, robot, margin=0.03)
    P = out.positions[:, cols]
    inside = (lo + 0.03 - 1e-12 <= P) & (hi - 0.03 + 1e-12 >= P)
    kept = np.zeros(traj.n_frames, dtype=bool)
    kept[list(report.kept)] = True
    assert inside[~kept].all()
    np.testing.assert_array_equal(out.positions[kept], traj.positions[kept])
    assert set(report.moved) == set(np.flatnonzero(near.any(axis=1) & ~kept).tolist())
    assert report.largest_shift <= 0.03 + 1e-12
    others = [k for k in range(len(traj.joint_names)) if k not in cols]
    np.testing.assert_array_equal(out.positions[:, others], traj.positions[:, others])
    assert not SelfCollision.build(robot).in_collision_batch(out.configurations(robot)).any()
    same, none = keep_off_limits(traj, robot, margin=0.0)
    assert same is traj and none.moved == ()
    with pytest.raises(InvalidInputError, match="margin"):
        keep_off_limits(traj, robot, margin=-0.01)
    with pytest.raises(InvalidInputError, match="talos"):
        keep_off_limits(traj, robots["hoap"])


@pytest.mark.parametrize("name", ["hoap", "talos"])  # a spherical shoulder and an offset one
def test_warm_up_loads_the_plans_kernels_before_a_clip_is_timed(robots: dict[str, kr.Robot], name: str) -> None:
    from kinretarget.continuity import kernels

    seconds = Retargeter(robots[name]).warm_up()
    assert seconds > 0.0
    assert kernels.viterbi.signatures  # loaded (or compiled) although the warm-up wave has no jump
    if robots[name].arms["left"].spherical:
        assert kernels.spherical_tracks.signatures
