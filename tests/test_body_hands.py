"""The wrists follow the demonstrator's hands (issue 19): the hand keypoints of the BVH presets, the wrist
angles that give the robot's hand the demonstrator's bend relative to its forearm (Pinocchio forward
kinematics), a straight hand at the neutral wrist, and the whole CMU clip valid, inside the limits and the
velocity limits on the four legged robots."""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import kinretarget as kr
from kinretarget.body.hands import forearm_frames, retarget_wrists
from kinretarget.body.retarget import WholeBodyRetargeter
from kinretarget.body.wrists import wrist_chain
from kinretarget.demonstration import Demonstration, unit_rows
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter

LEGGED = ("g1", "talos", "romeo", "hoap")
SIDES = ("left", "right")
BEND_TOLERANCE = np.radians(0.5)  # [rad] the robot's bend against the demonstrator's, where reachable


@cache
def clip() -> Demonstration:
    return read_demonstration(bundled_clip())


def test_the_bundled_clip_has_hand_tips_and_thumbs_a_hand_length_from_the_wrist() -> None:
    demo = clip()
    for side in SIDES:
        tip = np.linalg.norm(demo[f"{side}_hand_tip"] - demo[f"{side}_wrist"], axis=1)
        thumb = np.linalg.norm(demo[f"{side}_thumb"] - demo[f"{side}_wrist"], axis=1)
        # the CMU rig's index finger ends 6.3 cm (left) and 5.9 cm (right) from the wrist: a short hand, as
        # its bones are (the fingers are two short segments), but a hand and not an arm or a point
        assert np.all((tip > 0.04) & (tip < 0.12)), (side, tip.min(), tip.max())
        assert np.all((thumb > 0.02) & (thumb < 0.08)), (side, thumb.min(), thumb.max())
    # the existing keypoints are unchanged: the arms' wrists are still the hand joints
    assert demo.names[:10] == ("pelvis", "torso", "neck", "head", "left_shoulder", "left_elbow", "left_wrist",
                               "right_shoulder", "right_elbow", "right_wrist")  # fmt: skip


def test_the_wrist_chains_are_found_from_the_model(robots: dict[str, kr.Robot]) -> None:
    assert wrist_chain(robots["g1"], "left").names == (  # type: ignore[union-attr]
        "left_wrist_roll_joint",
        "left_wrist_pitch_joint",
        "left_wrist_yaw_joint",
    )
    assert wrist_chain(robots["talos"], "right").names == (
        "arm_right_5_joint",
        "arm_right_6_joint",
        "arm_right_7_joint",
    )  # type: ignore[union-attr]
    assert wrist_chain(robots["romeo"], "left").names == ("LWristRoll", "LWristYaw", "LWristPitch")  # type: ignore[union-attr]
    assert wrist_chain(robots["hoap"], "left") is None  # its hand is on the elbow's link
    for name in ("g1", "talos", "romeo"):
        assert wrist_chain(robots[name], "left").roll == 0  # type: ignore[union-attr]


def _synthetic(bends: np.ndarray, side: str, out_of_plane: float = 0.0) -> Demonstration:
    """A still demonstrator whose ``side`` elbow is bent 90 degrees (upper arm down, forearm forward) and
    whose hand bends by ``bends (T,)`` [rad] from the forearm, towards the upper arm's side turned by
    ``out_of_plane`` [rad] about the forearm."""
    T = bends.size
    y = 0.2 if side == "left" else -0.2
    s, e, w = np.array([0.0, y, 1.4]), np.array([0.0, y, 1.1]), np.array([0.25, y, 1.1])
    toward = np.array([0.0, 0.0, 1.0]) * np.cos(out_of_plane) + np.array([0.0, 1.0, 0.0]) * np.sin(out_of_plane)
    tip = w + 0.1 * (np.cos(bends)[:, None] * np.array([1.0, 0.0, 0.0]) + np.sin(bends)[:, None] * toward)
    other = "right" if side == "left" else "left"
    kp = {
        "pelvis": np.array([0.0, 0.0, 1.0]),
        "torso": np.array([0.0, 0.0, 1.2]),
        "neck": np.array([0.0, 0.0, 1.45]),
        "head": np.array([0.0, 0.0, 1.6]),
        f"{side}_shoulder": s,
        f"{side}_elbow": e,
        f"{side}_wrist": w,
        f"{other}_shoulder": np.array([0.0, -y, 1.4]),
        f"{other}_elbow": np.array([0.0, -y, 1.1]),
        f"{other}_wrist": np.array([0.0, -y, 0.85]),
    }
    keypoints = {k: np.tile(v, (T, 1)) for k, v in kp.items()}
    keypoints[f"{side}_hand_tip"] = tip
    return Demonstration(np.arange(T) * 10.0, keypoints)  # 10 s steps: no velocity cap between frames


def _robot_hand(robot: kr.Robot, side: str, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The wrist → hand point directions ``(T, 3)`` and the robot's forearm frames, by Pinocchio."""
    chain = wrist_chain(robot, side)
    assert chain is not None
    model, data = robot.model, robot.model.createData()
    h, pts = [], []
    for q in Q:
        pin.framesForwardKinematics(model, data, q)
        wrist = data.oMf[chain.wrist_frame].translation
        h.append(data.oMi[robot.joint_id(chain.names[-1])].act(chain.p_hand) - wrist)
        pts.append((data.oMi[chain.shoulder].translation, data.oMi[chain.elbow].translation, wrist))
    P = np.array(pts)
    d = np.array(h)
    return d / np.linalg.norm(d, axis=1, keepdims=True), forearm_frames(P[:, 0], P[:, 1], P[:, 2])


def _arms_bent(robot: kr.Robot, side: str, n: int) -> np.ndarray:
    """``n`` configurations with the arm at its neutral posture (g1's and talos' elbows are bent there)."""
    return np.tile(robot.q_neutral, (n, 1))


@pytest.mark.parametrize("name", ["g1", "talos"])
@pytest.mark.parametrize("side", SIDES)
@pytest.mark.parametrize("out_of_plane", [0.0, np.pi / 2])
def test_a_known_hand_bend_gives_that_bend_on_the_robot(
    robots: dict[str, kr.Robot], name: str, side: str, out_of_plane: float
) -> None:
    robot = robots[name]
    bends = np.radians([0.0, 10.0, 20.0, 30.0])  # inside every wrist's reach (talos' arm_7: +-0.65 rad)
    demo = _synthetic(bends, side, out_of_plane)
    Q = _arms_bent(robot, side, bends.size)
    report = retarget_wrists(demo, robot, Q, None)
    assert report is not None
    np.testing.assert_allclose(report.bend[side], bends, atol=1e-9)
    straight, _ = _robot_hand(robot, side, _arms_bent(robot, side, 1))
    h, _ = _robot_hand(robot, side, Q)
    got = np.arccos(np.clip(h @ straight[0], -1.0, 1.0))  # the bend from the robot's straight hand
    np.testing.assert_allclose(got, bends, atol=BEND_TOLERANCE)
    assert np.all(report.error[side] < BEND_TOLERANCE)


@pytest.mark.parametrize("name", ["g1", "talos", "romeo"])
def test_a_straight_hand_gives_the_neutral_wrist(robots: dict[str, kr.Robot], name: str) -> None:
    robot = robots[name]
    for side in SIDES:
        chain = wrist_chain(robot, side)
        assert chain is not None
        Q = _arms_bent(robot, side, 3)
        retarget_wrists(_synthetic(np.zeros(3), side), robot, Q, None)
        np.testing.assert_allclose(Q[:, chain.idx_q], np.tile(chain.neutral, (3, 1)), atol=1e-6)


def test_random_reachable_hand_directions_are_reproduced(robots: dict[str, kr.Robot]) -> None:
    robot = robots["g1"]
    rng = np.random.default_rng(7)
    for side in SIDES:
        chain = wrist_chain(robot, side)
        assert chain is not None
        # random bends up to 40 degrees in any direction about the forearm: inside g1's pitch and yaw
        bends = rng.uniform(0.0, np.radians(40.0), 20)
        for turn in rng.uniform(-np.pi, np.pi, 3):
            Q = _arms_bent(robot, side, bends.size)
            report = retarget_wrists(_synthetic(bends, side, turn), robot, Q, None)
            assert report is not None
            assert np.all(report.error[side] < BEND_TOLERANCE), np.degrees(report.error[side]).max()
            assert np.all(Q[:, chain.idx_q] >= chain.lower - 1e-12) and np.all(Q[:, chain.idx_q] <= chain.upper + 1e-12)


@settings(max_examples=25, deadline=None)
@given(name=st.sampled_from(["g1", "talos", "romeo"]), side=st.sampled_from(SIDES), seed=st.integers(0, 2**31 - 1))
def test_the_batched_hand_direction_is_pinocchios(robots: dict[str, kr.Robot], name: str, side: str, seed: int) -> None:
    """WristChain.hand_direction (Rodrigues, batched) against Pinocchio's forward kinematics, in the elbow
    joint's frame, at random wrist angles inside the limits."""
    robot = robots[name]
    chain = wrist_chain(robot, side)
    assert chain is not None
    rng = np.random.default_rng(seed)
    q_wrist = rng.uniform(chain.lower, chain.upper, (6, len(chain.names)))
    Q = np.tile(robot.q_neutral, (6, 1))
    Q[:, chain.idx_q] = q_wrist
    model, data = robot.model, robot.model.createData()
    want = []
    for q in Q:
        pin.framesForwardKinematics(model, data, q)
        v_world = data.oMi[robot.joint_id(chain.names[-1])].act(chain.p_hand) - data.oMf[chain.wrist_frame].translation
        want.append(data.oMi[chain.elbow].rotation.T @ v_world)
    np.testing.assert_allclose(chain.hand_direction(q_wrist), np.array(want), atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(name=st.sampled_from(["g1", "talos", "romeo"]), side=st.sampled_from(SIDES), seed=st.integers(0, 2**31 - 1))
def test_the_hand_directions_jacobian_is_their_derivative(
    robots: dict[str, kr.Robot], name: str, side: str, seed: int
) -> None:
    """WristChain.unit_direction_jacobian against central differences of the unit hand direction; also with
    the wrist frame moved 3 cm off the joints' axes (on these robots it is on them, where a joint turning
    the wrist point with the hand or not makes no difference)."""
    found = wrist_chain(robots[name], side)
    assert found is not None
    rng = np.random.default_rng(seed)
    q = rng.uniform(found.lower, found.upper, (6, len(found.names)))
    for chain in (found, replace(found, p_wrist=found.p_wrist + 0.03 * unit_rows(rng.normal(size=(1, 3)))[0])):
        u, J = chain.unit_direction_jacobian(q)
        np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0, atol=1e-12)
        h = 1e-6
        for i in range(len(chain.names)):
            dq = np.zeros_like(q)
            dq[:, i] = h
            plus, minus = (unit_rows(chain.hand_direction(q + s * dq)) for s in (1.0, -1.0))
            np.testing.assert_allclose(J[:, :, i], (plus - minus) / (2 * h), atol=1e-7)


@cache
def _whole_clip(name: str) -> tuple[WholeBodyRetargeter, np.ndarray, object]:
    w = WholeBodyRetargeter(Retargeter(kr.load_robot(name), progress=False))
    trajectory, report = w.retarget(clip())
    return w, trajectory.configurations(w.robot), report


@pytest.mark.parametrize("name", LEGGED)
def test_the_whole_cmu_clip_stays_valid_with_the_wrists(name: str) -> None:
    w, Q, report = _whole_clip(name)
    robot = w.robot
    model = robot.model
    assert not w.in_collision(Q).any()
    assert report.summary()["invalid_frames"] == 0  # type: ignore[attr-defined]
    hands = report.hands  # type: ignore[attr-defined]
    if name == "hoap":
        assert hands is None
        return
    assert hands is not None and set(hands.joints) == set(SIDES)
    dt = np.diff(clip().time)
    for side in SIDES:
        chain = wrist_chain(robot, side)
        assert chain is not None
        q = Q[:, chain.idx_q]
        assert np.all(q >= model.lowerPositionLimit[chain.idx_q]) and np.all(q <= model.upperPositionLimit[chain.idx_q])
        speed = np.abs(np.diff(q, axis=0)) / dt[:, None]
        assert np.all(speed <= chain.velocity * (1 + 1e-9)), (side, float((speed / chain.velocity).max()))
        assert q.std(axis=0).max() > 0.01  # the wrists move
        summary = report.summary()["wrists"][side]  # type: ignore[attr-defined]
        assert summary["fell_back_frames"] == int(hands.fell_back[side].sum())
