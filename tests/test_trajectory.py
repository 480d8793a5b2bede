"""Demonstration and JointTrajectory: validation, derived quantities, robots by joint name, file round trips."""

from __future__ import annotations

import contextlib
import math
from pathlib import Path
from typing import IO

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import kinretarget as kr
from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.interpolation import rates
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.io.arrays import atomic_write
from kinretarget.status import PoseStatus
from kinretarget.trajectory import KEYPOINTS, Demonstration, JointTrajectory, robot_joints

LIMBS = ("left_shoulder", "left_elbow", "left_wrist", "right_shoulder", "right_elbow", "right_wrist")


@pytest.fixture(scope="module")
def cmu() -> Demonstration:
    return read_demonstration(bundled_clip(), calibration="keep")  # with its T-pose frame 0


def _points(T: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {name: rng.normal(size=(T, 3)) for name in KEYPOINTS}


def _rz(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# -- Demonstration: validation ---------------------------------------------------------------------------
def test_minimal_keypoints_and_alternatives() -> None:
    T = 4
    pts = _points(T)
    demo = Demonstration.from_arrays(np.arange(T) * 0.1, {k: pts[k] for k in ("torso", "head", *LIMBS)})
    assert demo.names == ("torso", "head", *LIMBS)  # the standard order, whatever the input order
    assert demo.n_frames == 4 and demo.frame_rate == pytest.approx(10.0)
    with pytest.raises(InvalidInputError, match=r"missing required keypoints: pelvis or torso"):
        Demonstration.from_arrays(np.arange(T), {k: pts[k] for k in ("neck", *LIMBS)})
    with pytest.raises(InvalidInputError, match=r"missing required keypoints: left_elbow"):
        Demonstration.from_arrays(np.arange(T), {k: pts[k] for k in KEYPOINTS if k != "left_elbow"})


@pytest.mark.parametrize(
    ("time", "change", "message"),
    [
        ([0.0, 0.1, 0.1, 0.3], {}, r"strictly increasing; frame 2 \(t = 0.1 s\)"),
        ([[0.0, 0.1, 0.2, 0.3]], {}, r"time must have shape \(T,\)"),
        ([0.0, 0.1, math.nan, 0.3], {}, "NaN or infinite values at frames 2"),
        ([0.0, 0.1, 0.2, 0.3], {"left_wrist": np.zeros((4, 2))}, r"'left_wrist' must have shape \(T, 3\) = \(4, 3\)"),
        ([0.0, 0.1, 0.2, 0.3], {"left_wrist": np.zeros((3, 3))}, r"\(4, 3\) like time, got \(3, 3\)"),
        ([0.0, 0.1, 0.2, 0.3], {"time": np.zeros((4, 3))}, "must be an identifier"),
        ([0.0, 0.1, 0.2, 0.3], {"left wrist": np.zeros((4, 3))}, "must be an identifier"),
    ],
)
def test_bad_demonstrations_are_refused(time: list[float], change: dict[str, np.ndarray], message: str) -> None:
    with pytest.raises(InvalidInputError, match=message):
        Demonstration.from_arrays(time, {**_points(4), **change})


def test_nan_keypoint_names_the_frames_and_the_fix() -> None:
    pts = _points(6)
    pts["right_elbow"][[2, 4], 1] = np.nan
    with pytest.raises(InvalidInputError, match=r"'right_elbow' has NaN .* in 2 frames \(frames 2, 4\); fill the gaps"):
        Demonstration.from_arrays(np.arange(6.0), pts)


def test_arrays_are_copied_and_read_only() -> None:
    pts = _points(3)
    demo = Demonstration.from_arrays([0.0, 1.0, 2.0], pts)
    pts["left_wrist"][:] = 99.0
    assert (demo["left_wrist"] != 99.0).all()
    with pytest.raises(ValueError, match="read-only"):
        demo["left_wrist"][0, 0] = 1.0
    with pytest.raises(UnknownNameError, match=r"unknown keypoint 'nose'.*'left_wrist'"):
        demo["nose"]


# -- Demonstration: derived ------------------------------------------------------------------------------
def test_slice(cmu: Demonstration) -> None:
    part = cmu.slice(10, 100, 3)
    assert part.n_frames == 30
    np.testing.assert_array_equal(part.time, cmu.time[10:100:3])
    np.testing.assert_array_equal(part["left_wrist"], cmu["left_wrist"][10:100:3])
    with pytest.raises(InvalidInputError, match="leaves no frame"):
        cmu.slice(5000)
    with pytest.raises(InvalidInputError, match="positive"):
        cmu.slice(0, 10, 0)


def test_resample_the_real_clip(cmu: Demonstration) -> None:
    slow = cmu.resample(30.0)
    assert slow.n_frames == math.floor(cmu.duration * 30.0 + 1e-9) + 1
    assert slow.frame_rate == pytest.approx(30.0, rel=1e-9)
    # every 4th frame of 120 fps; the file's 0.0083333 s step drifts from 1/120 by 0.1 ms over the clip
    n = slow.n_frames
    np.testing.assert_allclose(slow["right_wrist"], cmu["right_wrist"][: 4 * n : 4], atol=1e-3)
    same = cmu.resample(cmu.frame_rate)
    assert same.n_frames == cmu.n_frames
    np.testing.assert_allclose(same["head"], cmu["head"], atol=1e-9)
    with pytest.raises(InvalidInputError, match="positive"):
        cmu.resample(0.0)


@settings(max_examples=60, deadline=None)
@given(
    steps=st.lists(st.floats(1e-3, 1.0), min_size=1, max_size=30),
    rate=st.floats(0.5, 200.0),
    slope=st.floats(-5.0, 5.0),
)
def test_resample_is_exact_on_straight_lines(steps: list[float], rate: float, slope: float) -> None:
    time = np.concatenate([[0.0], np.cumsum(steps)])
    pts = {k: np.outer(time, [slope, 1.0, -2.0]) + i for i, k in enumerate(KEYPOINTS)}
    filled = np.zeros(time.size, dtype=bool)
    filled[-1] = True
    demo = Demonstration.from_arrays(time, pts, filled=filled)
    out = demo.resample(rate)
    assert out.time[0] == 0.0 and out.time[-1] <= time[-1] + 1e-9
    np.testing.assert_allclose(out["left_wrist"], np.outer(out.time, [slope, 1.0, -2.0]) + 6, atol=1e-9)
    # only frames that take from the last (filled) frame are flagged
    assert np.array_equal(out.filled, out.time > time[-2])


def test_arm_lengths_are_medians() -> None:
    T = 5
    pts = _points(T)
    shoulder = np.zeros((T, 3))
    elbow = shoulder + np.array([0.3, 0.0, 0.0])
    wrist = elbow + np.array([0.0, 0.0, -0.25])
    wrist[2] += 5.0  # one bad frame does not move the median
    demo = Demonstration.from_arrays(
        np.arange(T), {**pts, "left_shoulder": shoulder, "left_elbow": elbow, "left_wrist": wrist}
    )
    assert demo.arm_lengths("left") == pytest.approx((0.3, 0.25), abs=1e-12)
    with pytest.raises(UnknownNameError, match="'right'"):
        demo.arm_lengths("middle")


def test_body_frames_of_the_real_clip(cmu: Demonstration) -> None:
    R, p = cmu.body_frames()
    assert R.shape == (cmu.n_frames, 3, 3) and p.shape == (cmu.n_frames, 3)
    np.testing.assert_allclose(np.einsum("tji,tjk->tik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(R[:, :, 2], np.broadcast_to([0.0, 0.0, 1.0], p.shape), atol=1e-15)
    line = cmu["left_shoulder"] - cmu["right_shoulder"]
    # y is the horizontal shoulder line; x is perpendicular to it
    assert (np.einsum("ti,ti->t", R[:, :, 1], line) > 0).all()
    np.testing.assert_allclose(np.einsum("ti,ti->t", R[:, :, 0], line), 0.0, atol=1e-12)
    np.testing.assert_array_equal(p, cmu["torso"])
    # the person turns during the clip: the frame turns with it
    heading = np.degrees(np.arctan2(R[:, 1, 0], R[:, 0, 0]))
    assert np.ptp(heading) > 20.0


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(theta=st.floats(-math.pi, math.pi), shift=st.tuples(*[st.floats(-5.0, 5.0)] * 3))
def test_body_frame_coordinates_ignore_where_the_person_stands(
    cmu: Demonstration, theta: float, shift: tuple[float, float, float]
) -> None:
    part = cmu.slice(0, None, 25)
    R = _rz(theta)
    moved = Demonstration.from_arrays(part.time, {k: v @ R.T + np.array(shift) for k, v in part.keypoints.items()})
    R0, _ = part.body_frames()
    R1, _ = moved.body_frames()
    np.testing.assert_allclose(R1, R @ R0, atol=1e-9)
    for name in ("left_wrist", "right_elbow", "head"):
        np.testing.assert_allclose(moved.in_body_frame(name), part.in_body_frame(name), atol=1e-9)


def test_cmu_starts_with_a_t_pose_and_face_forward_refaces(cmu: Demonstration) -> None:
    # frame 0 of the CMU BVH is the rest pose: arms out sideways, then the wrists jump into the motion
    jump = np.linalg.norm(cmu["left_wrist"][1] - cmu["left_wrist"][0])
    assert jump > 0.4 and np.linalg.norm(cmu["left_wrist"][2] - cmu["left_wrist"][1]) < 0.05
    np.testing.assert_allclose(cmu.face_forward()["head"], cmu["head"], atol=1e-12)  # already faced
    motion = cmu.slice(1).face_forward()
    d = motion["left_shoulder"][0] - motion["right_shoulder"][0]
    assert d[1] > 0.3 and abs(d[0]) < 1e-12
    R0, _ = cmu.body_frames()
    turn = math.degrees(math.atan2(R0[1, 1, 0], R0[1, 0, 0]))
    assert abs(turn) > 10.0  # the T-pose does not face where the motion starts
    np.testing.assert_allclose(motion.in_body_frame("left_wrist"), cmu.slice(1).in_body_frame("left_wrist"), atol=1e-9)
    with pytest.raises(InvalidInputError, match="out of range"):
        cmu.face_forward(cmu.n_frames)


def test_vertical_shoulder_line_keeps_the_last_heading() -> None:
    pts = _points(3, seed=4)
    pts["right_shoulder"][1] = pts["left_shoulder"][1] + [0.0, 0.0, 0.3]
    demo = Demonstration.from_arrays([0.0, 1.0, 2.0], pts)
    R, _ = demo.body_frames()
    np.testing.assert_array_equal(R[1], R[0])
    pts["right_shoulder"] = pts["left_shoulder"] - [0.0, 0.0, 0.3]
    with pytest.raises(InvalidInputError, match="vertical in every frame"):
        Demonstration.from_arrays([0.0, 1.0, 2.0], pts).body_frames()


# -- Demonstration: files --------------------------------------------------------------------------------
_finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False, allow_subnormal=False)


@st.composite
def _demonstrations(draw: st.DrawFn) -> Demonstration:
    T = draw(st.integers(1, 12))
    start = draw(st.floats(-100.0, 100.0))
    steps = draw(st.lists(st.floats(1e-3, 10.0), min_size=T - 1, max_size=T - 1))
    time = start + np.concatenate([[0.0], np.cumsum(steps)])
    names = draw(st.sets(st.sampled_from(("pelvis", "torso", "neck", "head", "nose", "left_toes")), min_size=1))
    names |= {"pelvis", "neck"}
    keypoints = {n: draw(hnp.arrays(np.float64, (T, 3), elements=_finite)) for n in (*names, *LIMBS)}
    filled = draw(hnp.arrays(np.bool_, (T,)))
    return Demonstration.from_arrays(time, keypoints, source=draw(st.text(max_size=10)), filled=filled)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(demo=_demonstrations(), suffix=st.sampled_from([".npz", ".csv"]))
def test_demonstration_files_round_trip(tmp_path: Path, demo: Demonstration, suffix: str) -> None:
    back = read_demonstration(demo.save(tmp_path / f"d{suffix}"))
    assert back.names == demo.names and back.skeleton == demo.skeleton
    assert back.source == (demo.source if suffix == ".npz" else " ".join(demo.source.split()))
    np.testing.assert_array_equal(back.filled, demo.filled)
    tol = 0.0 if suffix == ".npz" else 1e-9
    np.testing.assert_allclose(back.time, demo.time, rtol=tol, atol=0)
    for name in demo.names:
        np.testing.assert_allclose(back[name], demo[name], rtol=tol, atol=0)


def test_atomic_write_never_leaves_half_a_file(tmp_path: Path) -> None:
    target = tmp_path / "out.npz"
    target.write_bytes(b"the old content")

    def fails_halfway(f: IO[bytes]) -> None:
        f.write(b"half of the new")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(target, fails_halfway)
    assert target.read_bytes() == b"the old content"
    assert [p.name for p in tmp_path.iterdir()] == ["out.npz"]
    atomic_write(target, lambda f: f.write(b"new"))
    assert target.read_bytes() == b"new" and [p.name for p in tmp_path.iterdir()] == ["out.npz"]
    with pytest.raises(MotionFileError, match="does not exist"):
        atomic_write(tmp_path / "no" / "x.npz", lambda f: None)


# -- JointTrajectory: robots by joint name ---------------------------------------------------------------
def _random_q(robot: kr.Robot, T: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    Q = np.tile(robot.q_neutral, (T, 1))
    for _, i, _ in robot_joints(robot):
        Q[:, i] = rng.uniform(max(lo[i], -3.0), min(hi[i], 3.0), size=T)
    return Q


def test_from_configurations_and_back_free_base(robots: dict[str, kr.Robot]) -> None:
    talos = robots["talos"]
    Q = _random_q(talos, 6, seed=1)
    Q[:, :3] = [0.3, -0.2, 1.0]  # a base pose, dropped by the trajectory
    status = {"left": np.array([0, 1, 2, 4, 8, 16]), "right": np.array([5, 0, 0, 0, 0, 3])}
    traj = JointTrajectory.from_configurations(talos, np.arange(6) / 50.0, Q, status)
    one_dof = [n for n in talos.joint_names if n != "root_joint"]
    assert traj.joint_names == tuple(one_dof) and traj.robot == "talos" and traj.arms == ("left", "right")
    assert traj.positions.shape == (6, talos.model.nq - 7)
    np.testing.assert_array_equal(traj.positions, Q[:, 7:])
    np.testing.assert_array_equal(traj.status, np.stack([status["left"], status["right"]], axis=1))
    assert traj.status.dtype == np.int32
    back = traj.configurations(talos)
    np.testing.assert_array_equal(back[:, 7:], Q[:, 7:])
    np.testing.assert_array_equal(back[:, :7], np.tile(talos.q_neutral[:7], (6, 1)))
    assert traj.status_names(0, "right") == ["ALTERNATIVE", "CLAMPED"] and traj.status_names(1, "right") == ["OK"]
    assert int(PoseStatus.HELD) in traj.arm_status("left")


def test_joints_are_matched_by_name_not_order(robots: dict[str, kr.Robot]) -> None:
    cog = robots["cog"]  # a fixed base: every q entry is a named joint
    Q = _random_q(cog, 4, seed=2)
    traj = JointTrajectory.from_configurations(cog, np.arange(4.0), Q)
    assert cog.model.nq == len(traj.joint_names)
    order = np.random.default_rng(3).permutation(len(traj.joint_names))
    shuffled = JointTrajectory(
        traj.time, tuple(traj.joint_names[i] for i in order), traj.positions[:, order], "cog", traj.arms, traj.status
    )
    np.testing.assert_array_equal(shuffled.configurations(cog), Q)
    np.testing.assert_array_equal(shuffled[traj.joint_names[0]], Q[:, 0])


def test_trajectory_that_does_not_fit_the_robot(robots: dict[str, kr.Robot]) -> None:
    talos, g1 = robots["talos"], robots["g1"]
    traj = JointTrajectory.from_configurations(talos, [0.0, 0.1], np.tile(talos.q_neutral, (2, 1)))
    with pytest.raises(InvalidInputError, match=r"for robot 'talos', not 'g1'.*load_robot\('talos'\)"):
        traj.configurations(g1)
    names = list(traj.joint_names)
    names[3] = "no_such_joint"
    renamed = JointTrajectory(traj.time, tuple(names), traj.positions, "talos", traj.arms, traj.status)
    with pytest.raises(
        InvalidInputError,
        match=rf"not fit robot 'talos': the robot has no joints no_such_joint; .*no values for {traj.joint_names[3]}",
    ):
        renamed.configurations(talos)
    with pytest.raises(InvalidInputError, match=r"Q must have shape \(T, nq\) = \(T, 39\)"):
        JointTrajectory.from_configurations(talos, [0.0], np.zeros((1, 38)))
    with pytest.raises(UnknownNameError, match="unknown arm 'third'"):
        JointTrajectory.from_configurations(talos, [0.0], talos.q_neutral[None], arms=("third",))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"positions": np.full((3, 2), np.nan)}, "NaN or infinite values in frames 0, 1, 2"),
        ({"positions": np.zeros((3, 3))}, r"positions must have shape \(T, n joints\) = \(3, 2\)"),
        ({"joint_names": ("a", "a")}, "unique; repeated: a"),
        ({"joint_names": ("a", "b,c")}, "must be non-empty"),
        ({"status": np.zeros((3, 1))}, r"status must have shape \(T, n arms\) = \(3, 2\)"),
        ({"status": np.full((3, 2), 256)}, r"sums of PoseStatus values \(bits of 255\), got 256 in frames 0, 1, 2"),
        ({"status": np.full((3, 2), -1)}, r"got -1"),
        ({"status": np.full((3, 2), 0.5)}, "integer PoseStatus flags"),
        ({"time": [0.0, 0.2, 0.1]}, "strictly increasing"),
        ({"robot": ""}, "non-empty name"),
        ({"arms": "left"}, "sequence of names"),
    ],
)
def test_bad_trajectories_are_refused(change: dict[str, object], message: str) -> None:
    fields: dict[str, object] = {
        "time": [0.0, 0.1, 0.2],
        "joint_names": ("a", "b"),
        "positions": np.zeros((3, 2)),
        "robot": "talos",
        "arms": ("left", "right"),
        "status": np.zeros((3, 2), dtype=np.int32),
    }
    with pytest.raises(InvalidInputError, match=message):
        JointTrajectory(**{**fields, **change})  # type: ignore[arg-type]


def test_velocities_by_finite_differences() -> None:
    time = np.array([0.0, 0.1, 0.25, 0.3, 0.7])
    b = np.array([1.5, -2.0])
    traj = JointTrajectory(time, ("a", "b"), 0.3 + np.outer(time, b), "x", (), np.zeros((5, 0)))
    np.testing.assert_allclose(traj.velocities(), np.broadcast_to(b, (5, 2)), atol=1e-12)
    assert traj.max_speed() == pytest.approx(2.0, abs=1e-12)
    t = np.arange(240) / 120.0
    wave = JointTrajectory(t, ("a",), np.sin(2 * np.pi * t)[:, None], "x", ())
    v = wave.velocities()[1:-1, 0]
    np.testing.assert_allclose(v, 2 * np.pi * np.cos(2 * np.pi * t[1:-1]), atol=2e-2)
    single = JointTrajectory(np.zeros(1), ("a",), np.ones((1, 1)), "x", ())
    assert single.max_speed() == 0.0 and single.velocities().shape == (1, 1)


def _tiny() -> JointTrajectory:
    positions = np.array([[0.1, 0.2], [0.3, 0.4]])
    return JointTrajectory(np.array([0.0, 0.5]), ("j1", "j2"), positions, "talos", ("left",), np.array([[0], [1]]))


# -- JointTrajectory: files -----------------------------------------------------------------------------
def test_trajectory_npz_is_plain_arrays(tmp_path: Path, robots: dict[str, kr.Robot]) -> None:
    talos = robots["talos"]
    traj = JointTrajectory.from_configurations(talos, np.arange(5) / 30, _random_q(talos, 5, 4), np.ones((5, 2)))
    path = traj.save(tmp_path / "t.npz")
    with np.load(path, allow_pickle=False) as z:
        assert set(z.files) == {"time", "joint_names", "positions", "robot", "arms", "status"}
        assert z["joint_names"].dtype.kind == "U" and str(z["robot"]) == "talos"
        assert z["status"].dtype == np.int32 and z["arms"].tolist() == ["left", "right"]
    back = JointTrajectory.load(path)
    assert back.joint_names == traj.joint_names and back.robot == "talos" and back.arms == traj.arms
    np.testing.assert_array_equal(back.positions, traj.positions)
    np.testing.assert_array_equal(back.time, traj.time)
    np.testing.assert_array_equal(back.status, traj.status)
    np.testing.assert_array_equal(back.configurations(talos), traj.configurations(talos))


def test_trajectory_csv_layout(tmp_path: Path, robots: dict[str, kr.Robot]) -> None:
    talos = robots["talos"]
    traj = JointTrajectory.from_configurations(talos, np.arange(3) / 30, _random_q(talos, 3, 5), np.full((3, 2), 9))
    path = traj.save(tmp_path / "t.csv")
    lines = path.read_text().splitlines()
    assert lines[0] == "# robot: talos; arms: left,right"
    assert lines[1] == ",".join(["time", *traj.joint_names, "status_left", "status_right"])
    assert lines[2].endswith(",9,9") and len(lines) == 5
    back = JointTrajectory.load(path)
    np.testing.assert_allclose(back.positions, traj.positions, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(back.status, traj.status)


_names = st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True)


@st.composite
def _trajectories(draw: st.DrawFn) -> JointTrajectory:
    T = draw(st.integers(1, 10))
    joints = tuple(draw(st.lists(_names, min_size=0, max_size=6, unique=True)))
    arms = tuple(draw(st.lists(st.sampled_from(["left", "right", "third"]), unique=True, max_size=3)))
    steps = draw(st.lists(st.floats(1e-4, 5.0), min_size=T - 1, max_size=T - 1))
    return JointTrajectory(
        time=draw(st.floats(-10.0, 10.0)) + np.concatenate([[0.0], np.cumsum(steps)]),
        joint_names=joints,
        positions=draw(hnp.arrays(np.float64, (T, len(joints)), elements=_finite)),
        robot=draw(_names),
        arms=arms,
        status=draw(hnp.arrays(np.int32, (T, len(arms)), elements=st.integers(0, 31))),
    )


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(traj=_trajectories(), suffix=st.sampled_from([".npz", ".csv"]))
def test_trajectory_files_round_trip(tmp_path: Path, traj: JointTrajectory, suffix: str) -> None:
    back = JointTrajectory.load(traj.save(tmp_path / f"t{suffix}"))
    assert (back.joint_names, back.robot, back.arms) == (traj.joint_names, traj.robot, traj.arms)
    tol = 0.0 if suffix == ".npz" else 1e-12
    np.testing.assert_allclose(back.time, traj.time, rtol=tol, atol=0)
    np.testing.assert_allclose(back.positions, traj.positions, rtol=tol, atol=0)
    np.testing.assert_array_equal(back.status, traj.status)


def test_malformed_trajectory_files(tmp_path: Path) -> None:
    traj = _tiny()
    np.savez(tmp_path / "partial.npz", time=traj.time, positions=traj.positions)
    with pytest.raises(MotionFileError, match="missing joint_names, robot, arms, status"):
        JointTrajectory.load(tmp_path / "partial.npz")
    text = traj.save(tmp_path / "t.csv").read_text()
    (tmp_path / "nohead.csv").write_text(text.split("\n", 1)[1])
    with pytest.raises(MotionFileError, match=r"line 1: a joint-trajectory CSV starts with '# robot: <name>; arms"):
        JointTrajectory.load(tmp_path / "nohead.csv")
    (tmp_path / "status.csv").write_text(text.replace("status_left", "status_right"))
    with pytest.raises(MotionFileError, match=r"line 2: the header must be time,<joint names...>,status_left"):
        JointTrajectory.load(tmp_path / "status.csv")
    (tmp_path / "flag.csv").write_text(text.replace(",1\n", ",1.5\n"))
    with pytest.raises(MotionFileError, match="whole numbers"):
        JointTrajectory.load(tmp_path / "flag.csv")
    (tmp_path / "time.csv").write_text(text.replace("0.5,", "0,", 1))
    with pytest.raises(MotionFileError, match="strictly increasing"):
        JointTrajectory.load(tmp_path / "time.csv")
    with pytest.raises(MotionFileError, match="no such file"):
        JointTrajectory.load(tmp_path / "none.npz")
    with pytest.raises(MotionFileError, match=r"use a \.npz or \.csv"):
        JointTrajectory.load(tmp_path / "t.json")


@pytest.fixture(scope="module")
def csv_texts(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    folder = tmp_path_factory.mktemp("csv")
    traj = _tiny()
    demo = Demonstration.from_arrays([0.0, 1.0], _points(2))
    return {"t.csv": traj.save(folder / "t.csv").read_text(), "d.csv": demo.save(folder / "d.csv").read_text()}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.integers(0, 400), junk=st.text(max_size=12))
def test_corrupted_csv_files_parse_or_raise_motion_file_error(
    tmp_path: Path, csv_texts: dict[str, str], cut: int, junk: str
) -> None:
    for name, text in csv_texts.items():
        path = tmp_path / name
        path.write_text(text[:cut] + junk + text[cut + len(junk) :])
        with contextlib.suppress(MotionFileError):
            JointTrajectory.load(path) if name == "t.csv" else read_demonstration(path)


def test_slowed_to_limits_keeps_the_poses_and_respects_the_limits() -> None:
    robot = kr.load_robot("hoap")
    arm = robot.arms["left"]
    t = np.linspace(0.0, 0.2, 26)
    Q = np.broadcast_to(robot.q_neutral, (t.size, robot.model.nq)).copy()
    Q[:, arm.q_index[3]] = np.linspace(arm.lower[3], arm.upper[3], t.size)  # the elbow, fast
    traj = JointTrajectory.from_configurations(robot, t, Q)
    assert traj.speed_ratio(robot) > 1.0
    slow = traj.slowed_to_limits(robot, fraction=0.5)
    np.testing.assert_array_equal(slow.positions, traj.positions)
    assert slow.speed_ratio(robot) == pytest.approx(0.5)
    assert slow.time[0] == traj.time[0]
    assert slow.slowed_to_limits(robot, fraction=0.5).time[-1] == pytest.approx(slow.time[-1])
    with pytest.raises(InvalidInputError, match="fraction"):
        traj.slowed_to_limits(robot, fraction=0.0)


def test_retimed_to_limits_slows_only_the_fast_steps() -> None:
    robot = kr.load_robot("hoap")
    arm = robot.arms["left"]
    t = np.arange(40) / 30.0
    Q = np.broadcast_to(robot.q_neutral, (t.size, robot.model.nq)).copy()
    elbow = np.full(t.size, -0.5)
    elbow[20:] = -1.0  # one jump of 0.5 rad between frames 19 and 20
    Q[:, arm.q_index[3]] = elbow
    traj = JointTrajectory.from_configurations(robot, t, Q)
    fast = traj.retimed_to_limits(robot, fraction=0.5)
    np.testing.assert_array_equal(fast.positions, traj.positions)
    dt_old, dt_new = np.diff(traj.time), np.diff(fast.time)
    np.testing.assert_allclose(np.delete(dt_new, 19), np.delete(dt_old, 19), rtol=1e-12)  # untouched
    # on the played curve the step between two rests peaks at 1.5 times its mean speed: that peak is at half
    # the limit, the mean at a third of it
    peak = rates(fast.time, fast.positions).peak_speed / robot.velocity_limits(fast.joint_names)
    assert peak.max() == pytest.approx(0.5, rel=1e-6)
    assert fast.speed_ratio(robot) == pytest.approx(0.5 / 1.5, rel=1e-6)
    assert dt_new[19] > dt_old[19]
