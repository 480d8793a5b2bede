"""Joint-angle plots (kinretarget.viz.plot_joints) and the too-fast steps they mark (over_limit_steps).

The plot is drawn from a real clip retargeted onto hoap (the bundled CMU clip through the Retargeter);
the step selection is checked against hand-built trajectories whose fast steps are known, and against
the trajectory's own speed ratios.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import kinretarget as kr
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.status import PoseStatus
from kinretarget.trajectory import JointTrajectory
from kinretarget.viz import over_limit_steps, plot_joints

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def hoap() -> kr.Robot:
    return kr.load_robot("hoap")


@pytest.fixture(scope="module")
def clip(hoap: kr.Robot) -> JointTrajectory:
    """120 frames (1 s at 120 fps) of the bundled CMU clip, retargeted onto hoap."""
    from kinretarget.io import bundled_clip, read_demonstration
    from kinretarget.retarget import Retargeter

    demo = read_demonstration(bundled_clip()).slice(1, 121).face_forward()
    plan, _ = Retargeter(hoap).retarget(demo)
    return plan


def _arm_trajectory(robot: kr.Robot, frames: int = 20, rate: float = 30.0) -> JointTrajectory:
    """The left arm moving slowly (0.3 rad/s on every joint, far below hoap's 6 rad/s), the rest still."""
    t = np.arange(frames) / rate
    Q = np.tile(robot.q_neutral, (frames, 1))
    for i in robot.arms["left"].q_index:
        Q[:, i] = np.clip(robot.q_neutral[i] - 0.01 * np.arange(frames), robot.model.lowerPositionLimit[i], None)
    return JointTrajectory.from_configurations(robot, t, Q)


def _with(traj: JointTrajectory, positions: np.ndarray, status: np.ndarray | None = None) -> JointTrajectory:
    return JointTrajectory(
        traj.time, traj.joint_names, positions, traj.robot, traj.arms, traj.status if status is None else status
    )


def _check_png(path: Path, min_bytes: int = 20_000) -> np.ndarray:
    import matplotlib.image

    data = path.read_bytes()
    assert data[:8] == PNG and len(data) > min_bytes, len(data)
    image = matplotlib.image.imread(path)
    assert image.ndim == 3 and image.shape[0] > 300 and image.shape[1] > 600, image.shape
    assert float(image[..., :3].std()) > 0.05  # not a blank canvas
    return image


# ------------------------------------------------------------------------------------------------ over_limit_steps
def test_over_limit_steps_finds_exactly_the_one_fast_step(hoap: kr.Robot) -> None:
    traj = _arm_trajectory(hoap)
    assert over_limit_steps(traj, hoap)[0].size == 0
    c = traj.joint_names.index("left_shoulder_roll")
    P = traj.positions.copy()
    P[7:, c] += 0.5  # 0.5 rad in 1/30 s = 15 rad/s, against hoap's 6 rad/s: the step arriving at frame 7
    frames, columns = over_limit_steps(_with(traj, P), hoap)
    assert frames.dtype == np.intp and columns.dtype == np.intp
    np.testing.assert_array_equal(frames, [7])
    np.testing.assert_array_equal(columns, [c])


def test_over_limit_steps_lists_every_fast_joint_and_step_sorted(hoap: kr.Robot) -> None:
    traj = _arm_trajectory(hoap)
    names = traj.joint_names
    a, b = names.index("left_elbow_pitch"), names.index("left_shoulder_pitch")
    P = traj.positions.copy()
    P[12, a] -= 0.5  # a spike: too fast into frame 12 and out of it (frame 13)
    P[12:, b] -= 0.25  # 7.5 rad/s, once
    P[3:, b] -= 0.19  # 5.7 rad/s plus the slow drift: 6.0 rad/s, but not above the limit
    frames, columns = over_limit_steps(_with(traj, P), hoap)
    assert list(zip(frames.tolist(), columns.tolist(), strict=True)) == sorted([(12, a), (12, b), (13, a)])
    # restricted to some joints, the columns still index the trajectory's joints
    frames, columns = over_limit_steps(_with(traj, P), hoap, joints=["left_elbow_pitch"])
    np.testing.assert_array_equal(frames, [12, 13])
    np.testing.assert_array_equal(columns, [a, a])


def test_over_limit_steps_agree_with_the_trajectorys_speed_ratios(hoap: kr.Robot, clip: JointTrajectory) -> None:
    fast = JointTrajectory(clip.time / 3.0, clip.joint_names, clip.positions, clip.robot, clip.arms, clip.status)
    frames, _ = over_limit_steps(fast, hoap)
    assert frames.size > 0 and fast.speed_ratio(hoap) > 1.0
    expected = np.flatnonzero(fast._step_ratios(hoap) > 1.0 + 1e-9) + 1
    np.testing.assert_array_equal(np.unique(frames), expected)
    # slowed to the limits, nothing is too fast (a step slowed to exactly the limit is not flagged)
    assert over_limit_steps(fast.retimed_to_limits(hoap), hoap)[0].size == 0


def test_over_limit_steps_refuses_unknown_joints_and_other_robots(hoap: kr.Robot) -> None:
    traj = _arm_trajectory(hoap, frames=5)
    with pytest.raises(UnknownNameError, match="no_such_joint") as info:
        over_limit_steps(traj, hoap, joints=["no_such_joint"])
    assert "left_elbow_pitch" in str(info.value)  # the valid names are listed
    other = JointTrajectory(traj.time, traj.joint_names, traj.positions, "talos")
    with pytest.raises(InvalidInputError, match="'talos'"):
        over_limit_steps(other, hoap)
    one = JointTrajectory(traj.time[:1], traj.joint_names, traj.positions[:1], "hoap")
    assert over_limit_steps(one, hoap)[0].size == 0


# ------------------------------------------------------------------------------------------------ plot_joints
def test_plot_joints_of_a_retargeted_clip_writes_a_png(hoap: kr.Robot, clip: JointTrajectory, tmp_path: Path) -> None:
    out = plot_joints(clip, hoap, tmp_path / "figures" / "joints.png")
    assert out == tmp_path / "figures" / "joints.png" and out.is_file()
    image = _check_png(out)
    assert image.shape[0] > image.shape[1] * 0.4  # two panels (left and right arm) stacked
    assert [p.name for p in out.parent.iterdir()] == ["joints.png"]  # written atomically: no temporary left


def test_plot_joints_marks_fast_steps_and_flagged_frames(hoap: kr.Robot, clip: JointTrajectory, tmp_path: Path) -> None:
    P = clip.positions.copy()
    P[60:, clip.joint_names.index("left_shoulder_roll")] += 0.3  # 36 rad/s at 120 fps
    status = clip.status.copy()
    status[30:40, 0] |= int(PoseStatus.HELD)
    status[45, 0] |= int(PoseStatus.JUMPED)
    status[70:72, 1] |= int(PoseStatus.ALTERNATIVE)
    status[90:95, 1] |= int(PoseStatus.DETOUR)
    flagged = _with(clip, P, status)
    assert over_limit_steps(flagged, hoap)[0].tolist() == [60]
    plain = _check_png(plot_joints(clip, hoap, tmp_path / "plain.png"))
    marked = _check_png(plot_joints(flagged, hoap, tmp_path / "marked.png"))
    if plain.shape == marked.shape:
        assert not np.array_equal(plain, marked)
    # joint groups: a list grouped by arm (the rest apart), or explicit titled groups
    _check_png(plot_joints(flagged, hoap, tmp_path / "list.png", joints=["left_elbow_pitch", "left_hip_yaw"]))
    groups = {"elbows": ["left_elbow_pitch", "right_elbow_pitch"], "roll": ["left_shoulder_roll"]}
    _check_png(plot_joints(flagged, hoap, tmp_path / "groups.png", joints=groups))
    # a trajectory that names no arm still plots the robot's arm joints
    bare = JointTrajectory(clip.time, clip.joint_names, clip.positions, clip.robot, ())
    _check_png(plot_joints(bare, hoap, tmp_path / "bare.png"))


def test_plot_joints_refuses_bad_names(hoap: kr.Robot, tmp_path: Path) -> None:
    traj = _arm_trajectory(hoap, frames=5)
    with pytest.raises(UnknownNameError, match="left_elbow") as info:
        plot_joints(traj, hoap, tmp_path / "x.png", joints=["left_elbow"])
    assert "left_elbow_pitch" in str(info.value) and "right_shoulder_roll" in str(info.value)
    with pytest.raises(UnknownNameError, match="nope"):
        plot_joints(traj, hoap, tmp_path / "x.png", joints={"arm": ["left_elbow_pitch", "nope"]})
    with pytest.raises(InvalidInputError, match="empty"):
        plot_joints(traj, hoap, tmp_path / "x.png", joints=[])
    with pytest.raises(InvalidInputError, match="empty"):
        plot_joints(traj, hoap, tmp_path / "x.png", joints={"nothing": []})
    legs = JointTrajectory(traj.time, ("left_hip_yaw",), traj.positions[:, :1], "hoap", ())
    with pytest.raises(InvalidInputError, match="arm joints"):
        plot_joints(legs, hoap, tmp_path / "x.png")
    assert not list(tmp_path.iterdir())
