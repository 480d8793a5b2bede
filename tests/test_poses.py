"""Pose selection never returns a pose that breaks a limit or collides (under the exact meshes)."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from conftest import SHARED, swivel_of
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import kinretarget as kr
from kinretarget.collision import SelfCollision, Shapes
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.ik.kernel import elbow_feasible
from kinretarget.io.bvh import read_bvh
from kinretarget.poses import PoseSelector, alternative_offsets
from kinretarget.status import PoseStatus

BANDAI = SHARED / "data" / "mocap" / "bandai"


@cache
def _setup(name: str) -> tuple[kr.Robot, PoseSelector, SelfCollision]:
    robot = kr.load_robot(name)
    # the guarantee is checked on the exact meshes with the same margin and pairs as the selector's checker
    return robot, PoseSelector(robot), SelfCollision.build(robot, Shapes.MESH)


def _assert_valid(robot: kr.Robot, exact: SelfCollision, q: np.ndarray) -> None:
    for side, arm in robot.arms.items():
        qa = q[arm.q_index]
        assert (qa >= arm.lower - 1e-7).all() and (qa <= arm.upper + 1e-7).all(), f"{side} arm outside its limits"
    assert not exact.in_collision(q), f"colliding pairs: {exact.colliding_pairs(q)}"


def test_alternative_offsets_follow_eq_9() -> None:
    o = alternative_offsets(20)
    assert o.shape == (20,)
    np.testing.assert_allclose(o[0::2], -o[1::2])  # symmetric pairs
    mags = o[0::2]
    assert (np.diff(mags) > 0).all()  # nearest first
    assert mags[-1] == pytest.approx(np.pi)
    assert mags[0] == pytest.approx(np.pi / 100 ** (9 / 10))
    with pytest.raises(InvalidInputError, match="even"):
        alternative_offsets(7)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    name=st.sampled_from(kr.list_robots()),
    u=st.tuples(*[st.floats(0.0, 1.0)] * 8),
    seed_scale=st.floats(0.3, 1.2),
)
def test_no_returned_pose_breaks_a_limit_or_collides(name: str, u: tuple[float, ...], seed_scale: float) -> None:
    robot, selector, exact = _setup(name)
    targets = {}
    for k, (side, arm) in enumerate(robot.arms.items()):
        q = arm.lower + np.asarray(u[4 * k : 4 * k + 4]) * (arm.upper - arm.lower)
        wrist, _ = arm.forward(q)
        # scaled about the shoulder: some targets out of reach, some inside the body
        targets[side] = arm.shoulder + seed_scale * (wrist - arm.shoulder)
    res = selector.solve(targets, robot.q_neutral)
    _assert_valid(robot, exact, res.q)
    for side, arm in robot.arms.items():
        if res.status[side] & PoseStatus.HELD:
            np.testing.assert_array_equal(res.q[arm.q_index], robot.q_neutral[arm.q_index])


@pytest.mark.parametrize("name", ["talos", "hoap", "human", "icub"])
def test_a_path_through_the_torso_never_collides(name: str) -> None:
    robot, selector, exact = _setup(name)
    left, right = robot.arms["left"], robot.arms["right"]
    # the left wrist sweeps from the left of the body, through the chest, to the right
    mid = 0.5 * (left.shoulder + right.shoulder)
    start = left.shoulder + np.array([0.1, 0.15, -0.1]) * left.reach[1] / 0.5
    end = right.shoulder + np.array([0.1, -0.15, -0.1]) * left.reach[1] / 0.5
    t = np.linspace(0.0, 1.0, 60)[:, None]
    through = mid + np.array([0.0, 0.0, -0.05]) * left.reach[1] / 0.5
    path = np.where(t < 0.5, start + 2 * t * (through - start), through + (2 * t - 1) * (end - through))
    track = selector.track({"left": path}, robot.q_neutral)
    for q in track.q:
        _assert_valid(robot, exact, q)
    changed = track.status["left"] & (PoseStatus.ALTERNATIVE | PoseStatus.HELD | PoseStatus.CLAMPED)
    assert changed.any(), "a path through the chest must need alternatives or holds"


def test_results_are_deterministic() -> None:
    robot, selector, _ = _setup("hoap")
    arm = robot.arms["left"]
    rng = np.random.default_rng(3)
    path, _ = arm.forward(rng.uniform(arm.lower, arm.upper, size=(30, 4)))
    a = selector.track({"left": path}, robot.q_neutral)
    b = PoseSelector(robot).track({"left": path}, robot.q_neutral)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.status["left"], b.status["left"])


def test_lower_elbow_moves_down_when_valid() -> None:
    robot, selector, exact = _setup("human")
    arm = robot.arms["left"]
    target = arm.shoulder + np.array([0.30, 0.15, -0.15])
    high = arm.solve(target, swivel=1.0)  # a raised elbow, as the previous pose
    res = selector.solve({"left": target}, arm.configuration(high.q))
    assert res.status["left"] & PoseStatus.LOWERED
    _, elbow = arm.forward(res.q[arm.q_index])
    assert elbow[2] < high.elbow[2]
    _assert_valid(robot, exact, res.q)


@pytest.mark.parametrize("name", ["hoap", "human", "icub"])
def test_elbow_feasibility_is_exact(name: str) -> None:
    # the closed-form elbow test agrees with solving every swivel: where it says no, nothing is inside
    # the limits; where it says yes, some swivel gives an elbow inside its limits
    robot, _, _ = _setup(name)
    arm = robot.arms["left"]
    rng = np.random.default_rng(5)
    psis = np.linspace(-np.pi, np.pi, 73)
    for d in rng.uniform(0.0, 1.1, 40) * arm.reach[1]:
        n = rng.normal(size=3)
        target = arm.shoulder + d * n / np.linalg.norm(n)
        sol = arm.solve(np.broadcast_to(target, (psis.size, 3)), swivel=psis)
        q4_inside = (sol.q[:, 3] >= arm.lower[3] - 1e-7) & (sol.q[:, 3] <= arm.upper[3] + 1e-7)
        assert elbow_feasible(arm.constants, *target.tolist()) == bool(q4_inside.any())


def test_swivel_change_is_capped_unless_it_must() -> None:
    robot, selector, exact = _setup("human")
    arm = robot.arms["left"]
    target = arm.shoulder + np.array([0.30, 0.15, -0.15])
    q_prev = arm.configuration(arm.solve(target, swivel=0.2).q)
    # the previous swivel is said to be 1.0 rad away: the new one moves towards it by one step at most
    res = selector.solve({"left": target}, q_prev, swivel_previous={"left": 1.2})
    step = abs((res.swivel["left"] - 1.2 + np.pi) % (2 * np.pi) - np.pi)
    assert step <= selector.max_swivel_step + float(alternative_offsets(2)[0]) + 1e-9
    assert not res.status["left"] & PoseStatus.JUMPED
    _assert_valid(robot, exact, res.q)


@pytest.mark.parametrize("name", ["hoap", "talos"])
def test_wanted_swivels_are_followed_where_valid(name: str) -> None:
    """A demonstrator's swivel path is followed exactly where it is valid (and reachable by the cap)."""
    robot, _, exact = _setup(name)
    selector = PoseSelector(robot, lower_elbow=False)
    arm = robot.arms["left"]
    q0 = robot.q_neutral.copy()
    q0[arm.q_index] = np.clip([-0.4, 0.3, 0.0, -0.9], arm.lower, arm.upper)
    wrist, elbow = arm.forward(q0[arm.q_index])
    T = 30
    path = np.broadcast_to(wrist, (T, 3))
    psi0 = float(swivel_of(arm, wrist, elbow))
    wanted = psi0 + 0.15 * np.sin(np.linspace(0.0, np.pi, T))  # a slow elbow motion: 0.02 rad per frame at most
    track = selector.track({"left": path}, q0, swivels={"left": wanted})
    ok = track.status["left"] == 0
    assert ok.mean() > 0.9
    np.testing.assert_allclose(track.swivel["left"][ok], wanted[ok], atol=1e-6)
    for q in track.q:
        _assert_valid(robot, exact, q)
    with pytest.raises(InvalidInputError, match=r"shape \(30,\)"):
        selector.track({"left": path}, q0, swivels={"left": wanted[:5]})


def test_bad_input() -> None:
    robot, selector, _ = _setup("hoap")
    with pytest.raises(UnknownNameError, match="'left', 'right'"):
        selector.solve({"middle": np.zeros(3)}, robot.q_neutral)
    with pytest.raises(InvalidInputError, match="q_previous"):
        selector.solve({"left": np.zeros(3)}, np.zeros(3))
    with pytest.raises(InvalidInputError, match=r"\(T, 3\)"):
        selector.track({"left": np.zeros((5, 3)), "right": np.zeros((4, 3))}, robot.q_neutral)


def _bandai_hand_paths(path: object, robot: kr.Robot) -> dict[str, np.ndarray]:
    """Hand paths of a Bandai gesture relative to its shoulders, turned z-up x-forward and scaled to the robot."""
    m = read_bvh(path)  # type: ignore[arg-type]
    P = m.positions()
    sh = {"left": P[:, m.index("UpperArm_L")], "right": P[:, m.index("UpperArm_R")]}
    hand = {"left": P[:, m.index("Hand_L")], "right": P[:, m.index("Hand_R")]}
    fore = {"left": P[:, m.index("LowerArm_L")], "right": P[:, m.index("LowerArm_R")]}
    up = np.array([0.0, 1.0, 0.0])  # the files are y-up
    left_dir = (sh["left"] - sh["right"])[0]
    left_dir -= (left_dir @ up) * up
    left_dir /= np.linalg.norm(left_dir)
    forward = np.cross(left_dir, up)
    R = np.stack([forward, left_dir, up])  # rows: the kinretarget axes in file coordinates
    out = {}
    for side, arm in robot.arms.items():
        human_arm = np.linalg.norm(fore[side][0] - sh[side][0]) + np.linalg.norm(hand[side][0] - fore[side][0])
        rel = (hand[side] - sh[side]) @ R.T
        out[side] = arm.shoulder + rel * (0.95 * arm.reach[1] / human_arm)
    return out


@pytest.mark.skipif(not BANDAI.is_dir(), reason="../shared/data (the Bandai gestures) is not beside this checkout")
@pytest.mark.parametrize("name", ["talos", "hoap"])
def test_real_gestures_stay_valid(name: str) -> None:
    robot, selector, exact = _setup(name)
    files = [
        BANDAI / "dataset-2" / "dataset-2_wave-both-hands_normal_001.bvh",
        BANDAI / "dataset-1" / "dataset-1_bye_normal_001.bvh",
        BANDAI / "dataset-2" / "dataset-2_raise-up-both-hands_active_001.bvh",
    ]
    for f in files:
        paths = _bandai_hand_paths(f, robot)
        paths = {side: p[::3] for side, p in paths.items()}  # 10 fps is enough to visit the poses
        track = selector.track(paths, robot.q_neutral)
        for q in track.q:
            _assert_valid(robot, exact, q)
        # an arm holds only where none of the N alternatives is valid (a human elbow bent beyond the
        # robot's limit, say: the elbow angle depends on the wrist distance alone)
        assert selector.checker is not None
        offsets = alternative_offsets(selector.alternatives)
        for side, arm in robot.arms.items():
            for t in np.flatnonzero(track.status[side] & PoseStatus.HELD)[:5]:
                q_prev = track.q[t - 1] if t else robot.q_neutral
                first = arm.solve(paths[side][t], previous=q_prev[arm.q_index])
                psis = float(first.swivel) + np.concatenate([[0.0], offsets])
                cands = arm.solve(np.broadcast_to(first.wrist, (psis.size, 3)), swivel=psis)
                for k in range(psis.size):
                    q_try = q_prev.copy()
                    q_try[arm.q_index] = cands.q[k]
                    ok = bool(cands.within_limits[k]) and not selector.checker.arm_in_collision(side, q_try)
                    assert not ok or cands.status[k] & kr.Status.NOT_CONVERGED, f"{f.name} frame {t}: held, yet valid"
        moving = sum(len(track.q) - track.count(side, PoseStatus.HELD) for side in robot.arms)
        assert moving > 0, f"{f.name}: every frame held"
