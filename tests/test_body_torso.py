"""The torso's pitch and roll from the demonstrator's spine, and the arms read in the chest that leans
(issue 19, :mod:`kinretarget.body.torso`).

A synthetic standing demonstrator whose upper body (spine, shoulders, arms, head) is turned about its
pelvis by a known angle gives that angle on the robot's torso joints, and the same arm joints and head
joints as the upright one: relative to the chest, nothing else changed. On the bundled CMU clip every
frame stays free of self-collision and every torso joint inside its limits and its velocity limits. The
arms-only retargeting does not see any of it."""

from __future__ import annotations

from functools import cache

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import kinretarget as kr
from kinretarget.body.retarget import WholeBodyRetargeter
from kinretarget.body.torso import LIMIT_MARGIN, lean_angles, lean_joints, lean_rotations, torso_lean
from kinretarget.demonstration import Demonstration
from kinretarget.errors import InvalidInputError
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter

#: the robots with lean joints, and what they are (chain order)
LEANING = {"g1": [("waist_roll_joint", "roll"), ("waist_pitch_joint", "pitch")], "talos": [("torso_2_joint", "pitch")]}
UPRIGHT = ("romeo", "hoap")  # a yaw joint only (romeo) or no torso joint (hoap)
PITCH_TOL = 1e-9  # [rad] a constant lean: the smoothing and the rate limit leave it as it is
ARM_TOL = 1e-6  # [rad] the same arm paths up to rounding: the same poses


@cache
def cmu() -> Demonstration:
    return read_demonstration(bundled_clip())


@cache
def retargeter(name: str) -> WholeBodyRetargeter:
    return WholeBodyRetargeter(Retargeter(kr.load_robot(name), progress=False))


def _ry(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def standing(lean: float | np.ndarray, T: int = 90, fps: float = 30.0) -> Demonstration:
    """A person standing still, its arms in front of it moving slowly, its upper body turned forward by
    ``lean`` [rad] (a number, or one per frame) about its pelvis; its chest frame is then the body frame
    turned by ``lean`` about y, exactly (level shoulders, the neck straight above the pelvis)."""
    t = np.arange(T) / fps
    wave = np.sin(2.0 * np.pi * 0.5 * t)[:, None]
    pelvis = np.array([0.0, 0.0, 0.95])
    keypoints: dict[str, np.ndarray] = {"pelvis": np.tile(pelvis, (T, 1))}
    upper: dict[str, np.ndarray] = {  # relative to the pelvis, upright
        "torso": np.tile([0.0, 0.0, 0.2], (T, 1)),
        "neck": np.tile([0.0, 0.0, 0.5], (T, 1)),
        "head": np.tile([0.03, 0.0, 0.65], (T, 1)),
    }
    for side, y in (("left", 1.0), ("right", -1.0)):
        hip = np.array([0.0, 0.1 * y, 0.92])
        keypoints[f"{side}_hip"] = np.tile(hip, (T, 1))
        keypoints[f"{side}_knee"] = np.tile([0.03, 0.1 * y, 0.5], (T, 1))
        keypoints[f"{side}_ankle"] = np.tile([0.0, 0.1 * y, 0.08], (T, 1))
        keypoints[f"{side}_toe"] = np.tile([0.15, 0.1 * y, 0.02], (T, 1))
        upper[f"{side}_shoulder"] = np.tile([0.0, 0.19 * y, 0.45], (T, 1))
        upper[f"{side}_elbow"] = np.array([0.12, 0.25 * y, 0.25]) + 0.03 * wave * np.array([1.0, 0.0, 1.0])
        upper[f"{side}_wrist"] = np.array([0.32, 0.2 * y, 0.28]) + 0.06 * wave * np.array([0.0, 0.5 * y, 1.0])
    angles = np.broadcast_to(np.asarray(lean, dtype=float), (T,))
    R = np.stack([_ry(float(a)) for a in angles])
    for name, p in upper.items():
        keypoints[name] = pelvis + np.einsum("tij,tj->ti", R, p)
    return Demonstration(t, keypoints, source=f"standing, leaning {np.max(angles):.2f} rad")


def test_the_lean_joints_are_read_from_the_specs(robots: dict[str, kr.Robot]) -> None:
    for name, expected in LEANING.items():
        assert [(j.name, j.kind) for j in lean_joints(robots[name])] == expected
    for name in UPRIGHT:
        assert lean_joints(robots[name]) == ()
        assert torso_lean(standing(0.3), robots[name]) is None


@pytest.mark.parametrize("name", sorted(LEANING))
def test_a_known_forward_lean_is_the_torso_s_pitch_and_leaves_the_arms_as_they_were(name: str) -> None:
    lean = 0.3  # [rad] inside both robots' pitch limits
    whole = retargeter(name)
    robot = whole.robot
    upright, _ = whole.retarget(standing(0.0))
    leaning, report = whole.retarget(standing(lean))
    pitch = next(j for j in lean_joints(robot) if j.kind == "pitch")
    columns = {n: leaning.joint_names.index(n) for n in leaning.joint_names}
    np.testing.assert_allclose(leaning.positions[:, columns[pitch.name]], lean, atol=PITCH_TOL)
    np.testing.assert_allclose(upright.positions[:, columns[pitch.name]], 0.0, atol=PITCH_TOL)
    for joint in lean_joints(robot):
        if joint.kind == "roll":
            np.testing.assert_allclose(leaning.positions[:, columns[joint.name]], 0.0, atol=PITCH_TOL)
    # relative to the chest the arms did not move: the same arm joints
    arms = [columns[n] for arm in robot.arms.values() for n in arm.joint_names]
    assert np.ptp(upright.positions[:, arms], axis=0).max() > 0.05  # they do move
    np.testing.assert_allclose(leaning.positions[:, arms], upright.positions[:, arms], atol=ARM_TOL)
    # nor did the head relative to it (talos: its nod is read in the leaning chest, not a second bow)
    for head in report.targets.head:
        np.testing.assert_allclose(
            leaning.positions[:, columns[head]], upright.positions[:, columns[head]], atol=ARM_TOL
        )
    # the chest turned forward: its z axis towards the base's +x
    Q = leaning.configurations(robot)
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, Q[0])
    z_chest = data.oMi[robot.joint_id(pitch.name)].rotation[:, 2]
    z_base = pin.XYZQUATToSE3(Q[0, :7]).rotation.T @ z_chest
    np.testing.assert_allclose(z_base, [np.sin(lean), 0.0, np.cos(lean)], atol=1e-9)
    assert not whole.in_collision(Q).any() and not report.held.any()


def test_a_lean_beyond_the_limit_is_clipped_and_a_fast_one_follows_the_velocity_limit() -> None:
    robot = kr.load_robot("talos")
    (joint,) = lean_joints(robot)
    deep = torso_lean(standing(1.2), robot)  # a deep bow: beyond torso_2's upper limit
    assert deep is not None
    np.testing.assert_allclose(deep.angles[joint.name], robot.model.upperPositionLimit[joint.idx_q] - LIMIT_MARGIN)
    assert deep.limited[joint.name].all()
    np.testing.assert_allclose(deep.pitch, 1.2, atol=1e-9)  # the demonstrator's, unclipped
    T, fps = 120, 120.0
    step = np.where(np.arange(T) < T // 2, -0.2, 0.6)  # a jump of 0.8 rad in one frame
    fast = torso_lean(standing(step, T=T, fps=fps), robot)
    assert fast is not None
    q = fast.angles[joint.name]
    assert np.abs(np.diff(q)).max() <= joint.velocity / fps * (1.0 + 1e-9)
    assert fast.limited[joint.name].any()
    np.testing.assert_allclose(q[[0, -1]], [-0.2, 0.6], atol=1e-6)  # it gets there


@settings(max_examples=60, deadline=None)
@given(roll=st.floats(-0.45, 0.45), pitch=st.floats(-0.45, 0.45))
def test_g1_s_roll_then_pitch_is_the_spine_s_exact_decomposition(roll: float, pitch: float) -> None:
    joints = lean_joints(kr.load_robot("g1"))
    c, s = np.cos(roll), np.sin(roll)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    spine = (Rx @ _ry(pitch))[:, 2][None]
    angles = lean_angles(spine, joints)
    np.testing.assert_allclose(angles["waist_roll_joint"], roll, atol=1e-9)
    np.testing.assert_allclose(angles["waist_pitch_joint"], pitch, atol=1e-9)
    np.testing.assert_allclose(lean_rotations(joints, angles)[0][:, 2], spine[0], atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-0.7, 0.7), y=st.floats(-0.7, 0.7))
def test_a_pitch_only_torso_brings_its_chest_nearest_the_spine(x: float, y: float) -> None:
    robot = kr.load_robot("talos")
    (joint,) = lean_joints(robot)
    spine = np.array([[x, y, 1.0]]) / np.linalg.norm([x, y, 1.0])
    angle = lean_angles(spine, (joint,))[joint.name]
    candidates = np.linspace(joint.lower, joint.upper, 301)
    best = max(float(lean_rotations((joint,), {joint.name: np.array([a])})[0][:, 2] @ spine[0]) for a in candidates)
    got = float(lean_rotations((joint,), {joint.name: angle})[0][:, 2] @ spine[0])
    assert got >= best - 1e-12


@pytest.mark.parametrize("name", sorted(LEANING))
def test_the_cmu_clip_stays_valid_with_every_torso_joint_inside_its_limits_and_speeds(name: str) -> None:
    whole = retargeter(name)
    robot = whole.robot
    demo = cmu()
    trajectory, report = whole.retarget(demo)
    Q = trajectory.configurations(robot)
    assert not whole.in_collision(Q).any()
    assert not report.held.any() and not report.invalid.any()
    lean = report.targets.lean
    assert lean is not None and set(lean.angles) == {j for j, _ in LEANING[name]}
    dt = np.diff(demo.time)
    model = robot.model
    for joint in robot.spec.torso:
        j = robot.joint_id(joint)
        i, v = model.joints[j].idx_q, model.joints[j].idx_v
        q = Q[:, i]
        assert model.lowerPositionLimit[i] <= q.min() and q.max() <= model.upperPositionLimit[i], joint
        assert (np.abs(np.diff(q)) / dt).max() <= model.velocityLimit[v] * (1.0 + 1e-9), joint
    for joint, angle in lean.angles.items():
        np.testing.assert_array_equal(trajectory.positions[:, trajectory.joint_names.index(joint)], angle)
        assert np.ptp(angle) > np.radians(10.0)  # the clip leans: the torso moves with it
    summary = report.summary()["torso_lean"]
    assert summary["demonstrator_pitch_deg"]["max"] > 15.0


@pytest.mark.parametrize("name", UPRIGHT)
def test_robots_without_lean_joints_keep_their_torso_upright(name: str) -> None:
    whole = retargeter(name)
    _, report = whole.retarget(cmu().slice(0, 240))
    assert report.targets.lean is None and report.summary()["torso_lean"] is None
    assert set(report.targets.torso) == ({"TrunkYaw"} if name == "romeo" else set())  # the yaw only


def test_the_arms_only_retargeting_reads_the_upright_body_frame_bit_for_bit() -> None:
    retargeter_ = Retargeter(kr.load_robot("g1"), progress=False)
    demo = cmu().slice(0, 600)
    default, report = retargeter_.retarget(demo)
    explicit, report_explicit = retargeter_.retarget(demo, arm_frames=demo.body_frames()[0])
    np.testing.assert_array_equal(default.positions, explicit.positions)
    for side in report.arms:
        np.testing.assert_array_equal(report.p_demonstrator[side], report_explicit.p_demonstrator[side])
    leaning = torso_lean(demo, retargeter_.imitator)
    assert leaning is not None
    other, _ = retargeter_.retarget(demo, arm_frames=leaning.R_world_arms)
    assert not np.array_equal(other.positions, default.positions)  # the option is read
    with pytest.raises(InvalidInputError, match="arm_frames"):
        retargeter_.retarget(demo, arm_frames=np.eye(3))
