"""The robot's head from the demonstrator's neck and head keypoints (issue 19 §1)."""

from __future__ import annotations

from functools import cache

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import kinretarget as kr
from kinretarget.body.head import LIMIT_MARGIN, demonstrator_head, head_angles, head_joints
from kinretarget.body.retarget import WholeBodyRetargeter
from kinretarget.demonstration import Demonstration
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter


@cache
def _clip() -> Demonstration:
    return read_demonstration(bundled_clip()).slice(0, 240)


def _tilted(pitch: float, roll: float) -> Demonstration:
    """The clip with its head put on the neck, ``pitch`` forward and ``roll`` to the left in the body frame."""
    demo = _clip()
    R, _ = demo.body_frames()
    d_body = np.array([np.sin(pitch) * np.cos(roll), np.sin(roll), np.cos(pitch) * np.cos(roll)])
    keypoints = dict(demo.keypoints)
    keypoints["head"] = demo["neck"] + 0.1 * np.einsum("tij,j->ti", R, d_body)
    return Demonstration(demo.time, keypoints, source="tilted")


@settings(max_examples=25, deadline=None)
@given(pitch=st.floats(-1.2, 1.2), roll=st.floats(-1.2, 1.2))
def test_the_demonstrator_s_nod_and_tilt_are_read_in_its_body_frame(pitch: float, roll: float) -> None:
    p, r = demonstrator_head(_tilted(pitch, roll))
    np.testing.assert_allclose(p, pitch, atol=1e-9)
    np.testing.assert_allclose(r, roll, atol=1e-9)


HEADS = [("talos", "head_1_joint", None), ("romeo", "NeckPitch", "HeadRoll")]


@pytest.mark.parametrize(("name", "pitch", "roll"), HEADS)
def test_the_head_joints_nod_forward_and_tilt_left_with_the_demonstrator(
    name: str, pitch: str, roll: str | None
) -> None:
    robot = kr.load_robot(name)
    joints = head_joints(robot)
    assert joints["pitch"][0] == pitch and (joints.get("roll", (None,))[0] == roll)
    model, data = robot.model, robot.model.createData()
    head_frame = model.getFrameId(model.names[robot.joint_id(robot.spec.head[-1])])

    def head_z(angles: dict[str, float]) -> np.ndarray:
        q = robot.q_neutral.copy()
        for joint, angle in angles.items():
            q[model.joints[robot.joint_id(joint)].idx_q] = angle
        pin.framesForwardKinematics(model, data, q)
        z: np.ndarray = data.oMf[head_frame].rotation[:, 2].copy()
        return z

    z0 = head_z({})
    # the demonstrator nods forward by 0.3 rad: the robot's head turns forward (+x), not back
    name_p, sign_p = joints["pitch"]
    assert head_z({name_p: sign_p * 0.3})[0] - z0[0] > 0.2
    if "roll" in joints:
        name_r, sign_r = joints["roll"]
        assert head_z({name_r: sign_r * 0.3})[1] - z0[1] > 0.2  # tilted to the left: towards +y


def test_head_angles_are_the_demonstrator_s_clipped_inside_the_limits() -> None:
    robot = kr.load_robot("talos")
    angles = head_angles(_tilted(2.0, 0.0), robot)  # a nod beyond the joint's range
    (name,) = angles
    i = robot.model.joints[robot.joint_id(name)].idx_q
    hi = robot.model.upperPositionLimit[i] - LIMIT_MARGIN
    lo = robot.model.lowerPositionLimit[i] + LIMIT_MARGIN
    sign = head_joints(robot)["pitch"][1]
    np.testing.assert_allclose(angles[name], hi if sign > 0 else lo)
    small = head_angles(_tilted(0.1, 0.0), robot)[name]
    np.testing.assert_allclose(small, sign * 0.1, atol=1e-9)
    assert head_angles(_clip(), kr.load_robot("g1")) == {}  # g1 has no head joints


def test_the_retargeted_head_follows_the_demonstrator_and_every_frame_stays_valid() -> None:
    robot = kr.load_robot("talos")
    whole = WholeBodyRetargeter(Retargeter(robot, progress=False))
    trajectory, report = whole.retarget(_clip())
    (name,) = report.targets.head
    column = trajectory.joint_names.index(name)
    np.testing.assert_allclose(trajectory.positions[:, column], report.targets.head[name], atol=1e-12)
    assert np.ptp(trajectory.positions[:, column]) > 0.05  # it moves on this clip
    Q = trajectory.configurations(robot)
    assert not whole.in_collision(Q).any() and not report.held.any()
