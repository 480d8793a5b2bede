"""The whole-body retargeter end to end on the four legged robots and the first 4 s of the bundled CMU clip:
feet locked in stance, soles above the floor, an upright base, knees that bend forward, every frame free of
self-collision (its own checkers and the exact meshes), the files, the report's figures, and bad input.

Each robot's retargeter is built once and retargets the clip once (:func:`run`); the tests measure the
result with Pinocchio forward kinematics of the trajectory's configurations (base included)."""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin
import pytest

import kinretarget as kr
from kinretarget.body.feet import SOLE_TOLERANCE, Foot, robot_feet
from kinretarget.body.limbs import whole_body_collision
from kinretarget.body.report import DRAG_HEIGHT, FLOAT_HEIGHT, WholeBodyReport
from kinretarget.body.retarget import WholeBodyRetargeter
from kinretarget.body.stance import SWING_CLEARANCE, phases
from kinretarget.demonstration import KEYPOINTS, LEG_KEYPOINTS, Demonstration
from kinretarget.errors import InvalidInputError
from kinretarget.grids import GridSpec, PairSpec
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter
from kinretarget.shapes import Shapes
from kinretarget.specs import get_spec
from kinretarget.status import PoseStatus
from kinretarget.trajectory import JointTrajectory

LEGGED = ("g1", "talos", "romeo", "hoap")
SIDES = ("left", "right")
N_FRAMES = 480  # 4 s at 120 fps: both feet stand, step and turn (5 and 3 stance phases)


@cache
def clip() -> Demonstration:
    return read_demonstration(bundled_clip()).slice(0, N_FRAMES)


@cache
def retargeter(name: str) -> WholeBodyRetargeter:
    return WholeBodyRetargeter(Retargeter(kr.load_robot(name), progress=False))


class Run(NamedTuple):
    """One retargeting and what forward kinematics of its trajectory says."""

    trajectory: JointTrajectory
    report: WholeBodyReport
    Q: np.ndarray  # (T, nq) the trajectory's configurations, base included
    feet: dict[str, Foot]
    ankle: dict[str, np.ndarray]  # (T, 3) ankle frame origins
    knee: dict[str, np.ndarray]  # (T, 3) the legs' knee points
    hip: dict[str, np.ndarray]  # (T, 3) the legs' hip centres
    corners: dict[str, np.ndarray]  # (T, k, 3) sole corners
    centre: dict[str, np.ndarray]  # (T, 3) sole centres
    lowest: dict[str, np.ndarray]  # (T,) the lowest point of each foot's collision geometry
    R_base: np.ndarray  # (T, 3, 3)


@cache
def run(name: str) -> Run:
    w = retargeter(name)
    trajectory, report = w.retarget(clip())
    robot = w.robot
    Q = trajectory.configurations(robot)
    feet = robot_feet(robot)
    model, data = robot.model, robot.model.createData()
    T = Q.shape[0]
    ankle = {s: np.empty((T, 3)) for s in SIDES}
    knee = {s: np.empty((T, 3)) for s in SIDES}
    hip = {s: np.empty((T, 3)) for s in SIDES}
    corners = {s: np.empty((T, len(feet[s].p_foot_sole), 3)) for s in SIDES}
    centre = {s: np.empty((T, 3)) for s in SIDES}
    lowest = {s: np.empty(T) for s in SIDES}
    R_base = np.empty((T, 3, 3))
    for t in range(T):
        pin.framesForwardKinematics(model, data, Q[t])
        M_base = pin.XYZQUATToSE3(Q[t, :7])
        R_base[t] = M_base.rotation
        for s in SIDES:
            leg, foot = robot.legs[s], feet[s]
            M_foot = data.oMf[foot.frame_id]
            ankle[s][t] = data.oMf[foot.ankle_frame_id].translation
            knee[s][t] = data.oMi[leg.elbow_parent].act(leg.p_parent_elbow)
            hip[s][t] = M_base.act(leg.shoulder)
            corners[s][t] = foot.p_world_sole(M_foot)
            centre[s][t] = M_foot.act(foot.p_foot_sole_centre)
            points = foot.p_foot_points @ M_foot.rotation.T + M_foot.translation
            lowest[s][t] = float((points[:, 2] - foot.pads).min())
    return Run(trajectory, report, Q, feet, ankle, knee, hip, corners, centre, lowest, R_base)


def _stance_phases(r: Run, side: str) -> list[tuple[int, int]]:
    return [(a, b) for a, b, on in phases(r.report.targets.stance[side]) if on]


# -- the feet ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", LEGGED)
def test_stance_ankles_stay_where_the_stance_began(name: str) -> None:
    """In each stance phase of the demonstrator the robot's ankle (FK) does not move: under 1 mm per frame
    and from where the phase began, at the ankle height above the floor (and where the targets put it);
    a frame whose ankle was lifted (a sole an ankle limit left tilted) is higher, never lower, and keeps
    its place on the floor."""
    r = run(name)
    lifted = r.report.lifted
    for side in SIDES:
        found = _stance_phases(r, side)
        assert len(found) >= 3, found
        p = r.ankle[side]
        h = r.feet[side].ankle_height
        for a, b in found:
            slip = np.linalg.norm(np.diff(p[a:b, :2], axis=0), axis=1)
            assert slip.max(initial=0.0) < 1e-3, (side, a, b)
            assert np.linalg.norm(p[a:b, :2] - p[a, :2], axis=1).max() < 1e-3, (side, a, b)
            flat = ~lifted[a:b]
            assert np.abs(p[a:b][flat, 2] - h).max(initial=0.0) < 1e-3, (side, a, b)
            assert (p[a:b][~flat, 2] > h - 1e-3).all(), (side, a, b)
        targets = r.report.targets.p_world_ankle[side]
        np.testing.assert_allclose(p[~lifted], targets[~lifted], atol=1e-3)
        np.testing.assert_allclose(p[lifted, :2], targets[lifted, :2], atol=1e-3)


# no point of a foot goes under (floor_raise lifts the base where one would); in stance the sole is on the floor within
# the sole tolerance: the soles themselves are read to within SOLE_TOLERANCE (3 mm) of flat from the collision
# meshes (feet.py), and a tilted swing foot is lifted for the demonstrator's foot heading while the robot's foot
# turns with its own hip, which moves its lowest corner by a few tenths of a mm
# (romeo's ankle pitch stops on its limit in some stance frames: those frames are lifted, heel up)
@pytest.mark.parametrize("name", ["romeo", "g1", "talos", "hoap"])
def test_no_sole_corner_goes_below_the_floor(name: str) -> None:
    r = run(name)
    for side in SIDES:
        assert r.lowest[side].min() > -1e-9, side  # no point of the foot's geometry: the base raise's bound
        lowest = r.corners[side][:, :, 2].min(axis=1)
        # in stance the sole is on the floor, not above it
        stance = r.report.targets.stance[side]
        assert np.abs(lowest[stance]).max() < SOLE_TOLERANCE, side


@pytest.mark.parametrize("name", LEGGED)
def test_a_swinging_foot_clears_the_floor_mid_swing(name: str) -> None:
    """In every swing phase between two stances the foot (its whole collision geometry) is at least most of
    the scaled clearance above the floor mid-swing (the clip's feet slide on the ground between stances:
    without the clearance some mid-swing frames are under 1 mm), and the ankle targets keep it above."""
    r = run(name)
    clearance = r.report.targets.scale * SWING_CLEARANCE
    for side in SIDES:
        runs = phases(r.report.targets.stance[side])
        inner = [(a, b) for i, (a, b, on) in enumerate(runs) if not on and 0 < i < len(runs) - 1]
        assert len(inner) >= 2, runs
        for a, b in inner:
            assert r.lowest[side][(a + b - 1) // 2] > 0.8 * clearance, (side, a, b)
        h = r.feet[side].ankle_height
        mid = [(a + b - 1) // 2 for a, b in inner]
        assert (r.report.targets.p_world_ankle[side][mid, 2] >= h + 0.99 * clearance).all(), side


def test_a_negative_swing_clearance_is_refused() -> None:
    with pytest.raises(InvalidInputError, match="swing clearance must be a height >= 0"):
        WholeBodyRetargeter(Retargeter(kr.load_robot("hoap"), progress=False), swing_clearance=-0.01)


@pytest.mark.parametrize("name", LEGGED)
def test_base_is_upright_and_where_the_targets_put_it(name: str) -> None:
    r = run(name)
    base = r.trajectory.base
    assert base is not None and base.shape == (N_FRAMES, 7)
    np.testing.assert_allclose(np.linalg.norm(base[:, 3:], axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(base[:, 3:5], 0.0, atol=1e-12)  # qx = qy = 0: a turn about z only
    targets = r.report.targets
    np.testing.assert_allclose(r.R_base, targets.R_world_base, atol=1e-12)
    np.testing.assert_allclose(base[:, :3], targets.p_world_base, atol=1e-12)
    yaw = 2.0 * np.arctan2(base[:, 5], base[:, 6])
    assert np.ptp(np.unwrap(yaw)) > 0.5  # the clip turns: the base turns with it
    # the quaternions are sign-continuous (no flip between frames)
    assert (np.sum(base[1:, 3:] * base[:-1, 3:], axis=1) > 0.0).all()


@pytest.mark.parametrize("name", LEGGED)
def test_knees_bend_forward_within_their_limits(name: str) -> None:
    r = run(name)
    robot = retargeter(name).robot
    model = robot.model
    lower, upper = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    assert ((r.Q[:, 7:] >= lower - 1e-9) & (r.Q[:, 7:] <= upper + 1e-9)).all()
    forward = r.R_base[:, :, 0]
    for side in SIDES:
        leg = robot.legs[side]
        knee_angle = r.Q[:, leg.q_index[3]]
        assert (knee_angle >= leg.lower[3]).all() and (knee_angle <= leg.upper[3]).all()
        d = r.ankle[side] - r.hip[side]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        k = r.knee[side] - r.hip[side]
        off_line = k - np.sum(k * d, axis=1, keepdims=True) * d
        ahead = np.sum(off_line * forward, axis=1)
        assert ahead.min() > 0.0, (side, int(ahead.argmin()), ahead.min())  # the knee is ahead of the hip-ankle line


# -- validity ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", LEGGED)
def test_every_frame_is_free_of_self_collision(name: str) -> None:
    r = run(name)
    w = retargeter(name)
    assert not w.in_collision(r.Q).any()
    assert not r.report.invalid.any()
    # the exact check: every pair a limb moves, collision meshes, no margin (coal), every other frame
    exact = whole_body_collision(w.robot, Shapes.MESH, margin=0.0)
    hits = exact.in_collision_batch(r.Q[::2])
    assert not hits.any(), [exact.colliding_pairs(q) for q in r.Q[::2][hits][:3]]


@pytest.mark.parametrize("name", LEGGED)
def test_trajectory_round_trips_through_files_with_its_base(name: str, tmp_path: Path) -> None:
    r = run(name)
    robot = retargeter(name).robot
    trajectory = r.trajectory
    assert trajectory.robot == name and trajectory.arms == ("left", "right")
    for suffix in ("npz", "csv"):
        back = JointTrajectory.load(trajectory.save(tmp_path / f"wb.{suffix}"))
        assert back.base is not None and trajectory.base is not None
        assert np.array_equal(back.base, trajectory.base), suffix
        assert np.array_equal(back.positions, trajectory.positions) and np.array_equal(back.time, trajectory.time)
        assert back.joint_names == trajectory.joint_names and np.array_equal(back.status, trajectory.status)
        assert np.array_equal(back.configurations(robot), r.Q), suffix


@pytest.mark.parametrize("name", LEGGED)
def test_report_figures_agree_with_forward_kinematics(name: str, tmp_path: Path) -> None:
    r = run(name)
    report = r.report
    summary = report.summary()
    assert summary["robot"] == name and summary["frames"] == N_FRAMES
    targets = report.targets
    for side in SIDES:
        stance = targets.stance[side]
        both = stance[1:] & stance[:-1]
        step = np.linalg.norm(np.diff(r.centre[side][:, :2], axis=0), axis=1)
        assert summary["skating_mm_per_stance_frame"][side] == pytest.approx(1000.0 * step[both].mean(), abs=1e-6)
        assert summary["stance_share"][side] == pytest.approx(stance.mean())
        slid = sum(
            float(step[t - 1])
            for t in range(1, N_FRAMES)
            if max(r.lowest[side][t - 1], r.lowest[side][t]) <= DRAG_HEIGHT and not (stance[t - 1] and stance[t])
        )
        assert summary["dragged_mm"][side] == pytest.approx(1000.0 * slid, abs=1e-6)
        np.testing.assert_allclose(report.feet.p_world_sole[side], r.centre[side], atol=1e-9)
        np.testing.assert_allclose(report.feet.lowest[side], r.lowest[side], atol=1e-9)
    deepest = min(float(r.lowest[s].min()) for s in SIDES)
    assert summary["penetration_mm"] == pytest.approx(1000.0 * max(0.0, -deepest), abs=1e-6)
    assert summary["invalid_frames"] == 0 and summary["held_frames"] == int(report.held.sum())
    legs = np.concatenate([report.leg_status[s] for s in SIDES])
    assert summary["leg_share_held"] == pytest.approx(np.mean(legs & int(PoseStatus.HELD) != 0))
    assert summary["pelvis_lowered_mm"]["max"] == pytest.approx(1000.0 * targets.lowered.max())
    assert summary["base_raised_mm"]["max"] == pytest.approx(1000.0 * report.raised.max(initial=0.0))
    assert (report.raised >= 0).all() and report.raised.shape == (N_FRAMES,)
    for side in SIDES:
        up = targets.stance[side] & (r.lowest[side] > FLOAT_HEIGHT)
        assert summary["stance_floating"]["frames"][side] == int(up.sum())
    assert summary["scale"] == targets.scale and 0.1 < targets.scale < 1.2
    assert summary["arms"]["frames"] == N_FRAMES
    assert 0.0 <= summary["balance"]["supported"] <= 1.0
    # the JSON holds the summary and the per-frame flags
    data = json.loads(report.save_json(tmp_path / "report.json").read_text())
    assert data["penetration_mm"] == pytest.approx(summary["penetration_mm"])
    assert data["per_frame"]["stance"]["left"] == targets.stance["left"].astype(int).tolist()
    assert data["per_frame"]["invalid"] == [0] * N_FRAMES


def test_an_arm_the_first_frame_s_legs_put_in_collision_starts_clear_of_them() -> None:
    from kinretarget.body.holds import arms_clear as _arms_clear

    # romeo's left thigh rolled into its hanging hand (as some Bandai clips' first frames do)
    w = retargeter("romeo")
    robot, checker = w.robot, w.arms.selector.checker
    assert checker is not None
    q = robot.q_neutral.copy()
    q[robot.model.joints[robot.joint_id("LHipRoll")].idx_q] = 0.2
    assert checker.arm_in_collision("left", q) and not checker.arm_in_collision("right", q)
    clear = _arms_clear(checker, q)
    assert not checker.arm_in_collision("left", clear) and not checker.in_collision(clear)
    moved = np.flatnonzero(clear != q)
    # one joint of the left arm, by the smallest step that clears it (0.05 rad steps), inside its limits
    assert len(moved) == 1 and moved[0] in robot.arms["left"].q_index
    step = abs(clear[moved[0]] - q[moved[0]])
    for smaller in np.arange(1, round(step / 0.05)) * 0.05:
        for i in robot.arms["left"].q_index:
            for sign in (1.0, -1.0):
                candidate = q.copy()
                candidate[i] += sign * smaller
                inside = robot.model.lowerPositionLimit[i] <= candidate[i] <= robot.model.upperPositionLimit[i]
                assert not inside or checker.arm_in_collision("left", candidate)
    np.testing.assert_array_equal(_arms_clear(checker, robot.q_neutral), robot.q_neutral)  # nothing to clear


def test_a_held_leg_holds_the_base_and_both_legs_at_the_last_frame_both_were_valid() -> None:
    from kinretarget.body.holds import MIN_FREE_RUN, hold_lower_body
    from kinretarget.poses import TrackResult

    w = retargeter("g1")
    robot = w.robot
    targets = w.targets(clip())
    T = targets.time.size
    rng = np.random.default_rng(0)
    q = np.tile(robot.q_neutral, (T, 1)) + rng.normal(0.0, 0.01, (T, robot.model.nq))
    status = {side: np.zeros(T, dtype=np.int32) for side in SIDES}
    status["left"][[0, 1]] = int(PoseStatus.HELD)  # at the start: the first free frame after it is held
    status["right"][10:13] = int(PoseStatus.HELD | PoseStatus.ALTERNATIVE)
    status["right"][14:17] = int(PoseStatus.HELD)  # frame 13 alone between holds: too short to hold
    assert MIN_FREE_RUN > 1
    legs = TrackResult(q, status, {s: np.zeros(T) for s in SIDES}, {s: np.zeros(T) for s in SIDES})
    held_targets, Q, held = hold_lower_body(targets, legs, robot)
    assert held.tolist() == [t in (0, 1, *range(10, 17)) for t in range(T)]
    legs_q = np.concatenate([leg.q_index for leg in robot.legs.values()])
    for frames, anchor in (((0, 1), 2), (range(10, 17), 9)):
        for t in frames:
            np.testing.assert_array_equal(Q[t, legs_q], q[anchor, legs_q])  # both legs, not only the held one
            np.testing.assert_array_equal(held_targets.p_world_base[t], targets.p_world_base[anchor])
            np.testing.assert_array_equal(held_targets.R_world_base[t], targets.R_world_base[anchor])
    others = np.setdiff1d(np.arange(T), [0, 1, *range(10, 17)])
    np.testing.assert_array_equal(Q[others], q[others])
    np.testing.assert_array_equal(held_targets.p_world_base[others], targets.p_world_base[others])
    arms_q = np.concatenate([arm.q_index for arm in robot.arms.values()])
    np.testing.assert_array_equal(Q[:, arms_q], q[:, arms_q])  # the arms are not the legs' to hold


def test_the_arms_retargeter_carries_the_rest_it_is_given() -> None:
    """``Retargeter.retarget(rest=...)``: the arms' trajectory holds each frame's other joints (the legs) as
    given, and its arms are checked against them (none of its frames collides with those legs)."""
    r = run("hoap")
    w = retargeter("hoap")
    robot = w.robot
    arms = np.concatenate([a.q_index for a in robot.arms.values()])
    others = np.setdiff1d(np.arange(7, robot.model.nq), arms)
    rest = r.Q.copy()
    rest[:, :7] = robot.q_neutral[:7]  # the arms' trajectory has no base
    trajectory, report = w.arms.retarget(clip(), rest[0], rest=rest)
    Q = trajectory.configurations(robot)
    assert np.array_equal(Q[:, others], rest[:, others])
    assert trajectory.base is None and report.n_frames == N_FRAMES
    assert not w.arms.selector.checker.in_collision_batch(Q).any()
    assert w.arms.selector.robot is robot and set(w.arms.selector.checker.sides) == set(SIDES)
    with pytest.raises(InvalidInputError, match="rest must be"):
        w.arms.retarget(clip(), rest[0], rest=rest[:10])


# -- bad input -----------------------------------------------------------------------------------------------
def test_a_demonstration_without_legs_is_refused() -> None:
    demo = clip()
    arms_only = Demonstration.from_arrays(
        demo.time, {k: v for k, v in demo.keypoints.items() if k in KEYPOINTS}, source="arms only"
    )
    with pytest.raises(InvalidInputError, match="'arms only' has no " + ", ".join(LEG_KEYPOINTS)):
        retargeter("hoap").retarget(arms_only)
    one_toe_less = Demonstration.from_arrays(
        demo.time, {k: v for k, v in demo.keypoints.items() if k != "right_toe"}, source="no toe"
    )
    with pytest.raises(InvalidInputError, match="has no right_toe"):
        retargeter("hoap").retarget(one_toe_less)


def _coarse(name: str) -> PairSpec:
    """Coarse grids: these retargeters are built only to be refused (a fresh cache builds them in seconds)."""
    return PairSpec("human", name, demonstrator_grid=GridSpec(resolution=0.15), imitator_grid=GridSpec(resolution=0.05))


def test_robots_without_legs_or_with_a_fixed_base_are_refused() -> None:
    icub = kr.load_robot("icub")  # a floating base, no legs
    assert icub.spec.base == "free" and not icub.legs
    with pytest.raises(InvalidInputError, match="'icub' has no legs"):
        WholeBodyRetargeter(Retargeter(icub, progress=False, pair=_coarse("icub")))
    cog = kr.load_robot("cog")  # an upper body on a fixed base
    with pytest.raises(InvalidInputError, match="'cog' has a fixed base"):
        WholeBodyRetargeter(Retargeter(cog, progress=False, pair=_coarse("cog")))
    # legs, but a fixed base: there is no base to move
    spec = get_spec("hoap")
    fixed = kr.Robot.from_urdf(spec.resolve(spec.urdf), spec.arms, legs=spec.legs, base="fixed", neutral=spec.neutral)
    assert fixed.name == "hoap" and set(fixed.legs) == set(SIDES)
    assert fixed.model.nq == kr.load_robot("hoap").model.nq - 7
    with pytest.raises(InvalidInputError, match="'hoap' has a fixed base"):
        WholeBodyRetargeter(Retargeter(fixed, progress=False, pair=_coarse("hoap")))
    with pytest.raises(InvalidInputError, match="takes the arms' Retargeter"):
        WholeBodyRetargeter(kr.load_robot("hoap"))  # type: ignore[arg-type]
