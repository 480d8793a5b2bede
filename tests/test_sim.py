"""Physical execution in PyBullet (DIRECT), on the real models: frames, joint matching, control, reports.

No mocks: every simulation loads the robot's real URDF into its own PyBullet client, trajectories come from
``PoseSelector.track`` on real Bandai gestures (when ``../shared/data`` is there) and on a mocap-free wrist
circle, and hand errors are checked against Pinocchio's forward kinematics.

Tracking bounds for the default control (``PositionControl()``: PyBullet's position servo with the URDF's
effort and velocity limits), fixed base, self-collision on, plans slowed to the robot's velocity limits.
Measured on this machine (largest RMS error over the arm joints, and over the two hands):

| clip                    | talos joint / hand  | hoap joint / hand   |
|-------------------------|---------------------|---------------------|
| wrist circle (3 s)      | 0.0013 rad / 0.5 mm | 0.0020 rad / 0.2 mm |
| Bandai wave (first 4 s) | 0.0142 rad / 5.3 mm | 0.0076 rad / 1.5 mm |
| Bandai bye              | 0.0036 rad / 0.9 mm | 0.0052 rad / 0.8 mm |

The bounds below are about three times the worst of these: ``JOINT_RMS`` on every joint, ``HAND_RMS`` per
arm. (At the gestures' own speed talos' arms exceed their velocity limits 1.7 to 5 times and lag by up to
1 rad RMS; a free-base talos waving both arms at its velocity limits falls over.)
"""

from __future__ import annotations

import json
import re
from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest
import trimesh
from conftest import SHARED

import kinretarget as kr
from kinretarget.errors import InvalidInputError, RobotModelError, UnknownNameError
from kinretarget.poses import PoseSelector
from kinretarget.sim import (
    CONTROL_MODES,
    BaseComPose,
    Execution,
    JointState,
    PositionControl,
    RobotState,
    SelfContact,
    Simulation,
    SpringDamperControl,
    controller_for,
    execute,
    min_jerk,
    plot_execution,
    prepare_urdf,
)
from kinretarget.sim.control import PD_FREQUENCY
from kinretarget.timing import DEFAULT_EFFORT_FRACTION, retime
from kinretarget.trajectory import JointTrajectory

BANDAI = SHARED / "data" / "mocap" / "bandai"
ROOT = Path(__file__).resolve().parents[1]
JOINT_RMS = 0.045  # [rad] about three times the worst measured (0.0142 rad, talos waving)
HAND_RMS = 0.016  # [m] three times the worst measured (5.3 mm, talos waving)
SAG_FREQUENCY = 3.0  # [Hz] a soft arm: realised hands well below the plan under gravity
STIFF_FREQUENCY = 12.0  # [Hz] a stiff one (near the stability limit of the explicit law at 240 Hz)


@cache
def _robot(name: str) -> kr.Robot:
    return kr.load_robot(name)


@cache
def _selector(name: str) -> PoseSelector:
    return PoseSelector(_robot(name))


def _velocity_limits(robot: kr.Robot, names: tuple[str, ...]) -> np.ndarray:
    return np.array([robot.model.velocityLimit[robot.model.joints[robot.joint_id(n)].idx_v] for n in names])


def _within_velocity_limits(robot: kr.Robot, traj: JointTrajectory) -> JointTrajectory:
    """The same poses, slowed uniformly so that no joint moves faster than its URDF velocity limit."""
    return traj.slowed_to_limits(robot)


@cache
def _circle(name: str, frames: int = 90) -> JointTrajectory:
    """Both wrists drawing a circle in front of the chest (30 fps), through PoseSelector.track."""
    robot = _robot(name)
    t = np.arange(frames) / 30.0
    angle = 2.0 * np.pi * t / t[-1]
    paths = {}
    for side, arm in robot.arms.items():
        reach, sign = arm.reach[1], (1.0 if side == "left" else -1.0)
        centre = arm.shoulder + reach * np.array([0.5, -0.1 * sign, -0.35])
        circle = np.stack([np.zeros_like(angle), sign * np.cos(angle), np.sin(angle)], axis=1)
        paths[side] = centre + 0.1 * reach * circle
    track = _selector(name).track(paths, robot.q_neutral)
    traj = JointTrajectory.from_configurations(robot, t, track.q, track.status)
    return _within_velocity_limits(robot, traj)


@cache
def _bandai(name: str, file: str, frames: int | None) -> JointTrajectory:
    from test_poses import _bandai_hand_paths  # the real gestures, scaled into the robot's reach

    robot = _robot(name)
    paths = {side: p[:frames:2] for side, p in _bandai_hand_paths(BANDAI / file, robot).items()}
    t = np.arange(len(paths["left"])) * 2.0 / 30.0  # the files are at 30 fps
    track = _selector(name).track(paths, robot.q_neutral)
    return _within_velocity_limits(robot, JointTrajectory.from_configurations(robot, t, track.q, track.status))


def _arm_columns(robot: kr.Robot, traj: JointTrajectory) -> list[int]:
    return [traj.joint_names.index(j) for arm in robot.arms.values() for j in arm.joint_names]


def _check_tracking(robot: kr.Robot, report: Execution) -> None:
    assert report.feasible, report.summary()
    assert not report.contacts and not report.limit_violations
    worst = int(np.argmax(report.joint_rms))
    assert report.joint_rms[worst] < JOINT_RMS, f"{report.planned.joint_names[worst]}: {report.summary()}"
    for side in robot.arms:
        assert report.hand_rms[side] < HAND_RMS, report.summary()


# ------------------------------------------------------------------------------------------------ world frame
@pytest.mark.parametrize(("name", "base"), [("talos", "free"), ("talos", "fixed"), ("hoap", "free"), ("g1", "free")])
def test_pybullet_world_is_the_kinretarget_world(name: str, base: str) -> None:
    robot = _robot(name)
    rng = np.random.default_rng(7)
    with Simulation(robot, base=base) as sim:
        for _ in range(4):
            q = pin.randomConfiguration(robot.model)
            if base == "free":
                q[:7] = pin.SE3ToXYZQUAT(pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3)))
            else:
                q[:7] = robot.q_neutral[:7]
            sim.reset(q)
            data = robot.model.createData()
            pin.framesForwardKinematics(robot.model, data, q)
            for side, p_world_wrist in sim.state.wrist_positions().items():
                expected = data.oMf[robot.arms[side].wrist_frame_id].translation
                np.testing.assert_allclose(p_world_wrist, expected, atol=1e-6)
            np.testing.assert_allclose(sim.state.configuration()[7:], q[7:], atol=1e-9)
            if base == "free":
                T = pin.XYZQUATToSE3(sim.state.configuration()[:7])
                assert np.allclose(T.homogeneous, pin.XYZQUATToSE3(q[:7]).homogeneous, atol=1e-9)


def test_each_simulation_owns_its_client() -> None:
    robot = _robot("hoap")
    a = Simulation(robot, base="fixed")
    b = Simulation(robot, base="fixed")
    try:
        assert a.client != b.client
        a.step(10)
        b.close()
        assert not b.connected and a.connected
        a.step(1)  # closing one client leaves the other running
    finally:
        a.close()
        b.close()
    assert not a.connected


def test_the_state_is_its_own_object_and_returns_named_records() -> None:
    robot = _robot("hoap")
    with Simulation(robot, self_collision=True) as sim:  # a free base: the base pose is state too
        state = sim.state
        assert isinstance(state, RobotState) and state.body is sim.body
        assert not hasattr(sim, "joint_state") and not hasattr(sim, "wrist_positions")  # the state's, not the world's
        joints = state.joint_state()
        assert isinstance(joints, JointState) and joints.positions.shape == joints.velocities.shape == (
            len(sim.body.joints),
        )
        np.testing.assert_allclose(joints.positions, sim.body.joints.q_neutral, atol=1e-12)
        com = state.base_com_state()
        assert isinstance(com, BaseComPose) and len(com) == 7
        T_world_base = state.base_pose()
        T_from_com = pin.XYZQUATToSE3(state.base_poses_from_com(np.array([com]))[0])
        np.testing.assert_allclose(T_from_com.homogeneous, T_world_base.homogeneous, atol=1e-9)
        raised = pin.SE3(T_world_base.rotation, T_world_base.translation + np.array([0.0, 0.0, 0.1]))
        state.set_base_pose(raised)
        np.testing.assert_allclose(state.base_pose().homogeneous, raised.homogeneous, atol=1e-9)
        left = robot.arms["left"]
        np.testing.assert_allclose(state.frame_position(left.wrist_frame), state.wrist_positions()["left"], atol=1e-12)
        with pytest.raises(UnknownNameError):
            state.frame_position("no_such_frame")
        with pytest.raises(InvalidInputError, match="configuration"):
            state.reset(np.zeros(3))
    with Simulation(robot, base="fixed", self_collision=True) as sim:
        q = robot.q_neutral.copy()
        q[left.q_index] = [-1.4, -0.45, 0.0, -2.0]  # the left hand inside the torso
        sim.state.reset(q)
        sim.step()
        contacts = sim.state.self_contacts()
        assert contacts and all(isinstance(c, SelfContact) for c in contacts)
        assert all(c.link_a < c.link_b and c.penetration > 0.0 for c in contacts)
        assert not sim.state.self_contacts(tolerance=1.0)


def test_a_control_mode_by_name_is_checked_once() -> None:
    assert CONTROL_MODES == ("position", "pd")
    with Simulation(_robot("hoap"), base="fixed") as sim:
        assert controller_for("position", sim) == PositionControl()
        assert controller_for("pd", sim) == SpringDamperControl.from_frequency(sim, PD_FREQUENCY)
        with pytest.raises(UnknownNameError, match=r"unknown control mode 'torque'.*'pd', 'position'"):
            controller_for("torque", sim)  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------------------ models
def test_pybullet_makes_a_link_without_inertial_a_1_kg_body() -> None:
    # the reason the human model is refused: PyBullet itself does not complain
    urdf = _robot("human").urdf_path
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(urdf), useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        links = [pb.getJointInfo(body, j, physicsClientId=client)[12].decode() for j in range(19)]
        j = links.index("left_upperleg_virtual")
        assert pb.getDynamicsInfo(body, j, physicsClientId=client)[0] == pytest.approx(1.0)
    finally:
        pb.disconnect(client)


def test_the_human_model_is_refused_with_the_links_and_the_fix(tmp_path: Path) -> None:
    robot = _robot("human")
    with pytest.raises(RobotModelError, match=r"left_upperleg_virtual \(no <inertial>\)") as info:
        Simulation(robot, cache_dir=tmp_path)
    assert "repair_inertia=True" in str(info.value) and "1 kg" in str(info.value)
    with Simulation(robot, repair_inertia=True, cache_dir=tmp_path) as sim:
        assert len(sim.model.repaired_inertias) == 19
        assert any("repair_inertia=True" in note for note in sim.notes)
        virtual, upperleg = (sim.body.link_index(n) for n in ("left_upperleg_virtual", "left_upperleg"))
        mass = pb.getDynamicsInfo(sim.body.id, virtual, physicsClientId=sim.client)[0]
        # a hundredth of the upper leg it carries (CARRIED_SHARE), far from PyBullet's 1 kg
        assert mass == pytest.approx(0.01 * pb.getDynamicsInfo(sim.body.id, upperleg, physicsClientId=sim.client)[0])


def test_a_light_wrist_holds_while_the_shoulder_steps_from_rest_to_rest() -> None:
    """iCub's wrists have 0.45-0.65 N m. A shoulder step of 0.6 rad in one frame between two rests, retimed
    to its efforts, used to be played linearly: the velocity changed in no time at both frames, and
    the wrist pitch (held at 0) and the shoulder were 0.05 rad off. Played on the C1 curve the retiming
    bounds (kinretarget.interpolation), every joint follows within 0.02 rad."""
    robot = _robot("icub")
    T = 121
    Q = np.tile(robot.q_neutral, (T, 1))
    Q[60:, robot.model.joints[robot.model.getJointId("r_shoulder_yaw")].idx_q] += 0.6
    traj = JointTrajectory.from_configurations(robot, np.arange(T) / 120.0, Q, np.zeros((T, 2), dtype=np.int32))
    slow, report = retime(traj, robot)
    assert report.effort_joint == "r_wrist_pitch" and report.effort_ratio[1] <= DEFAULT_EFFORT_FRACTION * (1 + 2e-3)
    with Simulation(robot, base="fixed", self_collision=True, repair_inertia=True) as sim:
        ex = execute(sim, slow, PositionControl())
        worst = {sim.body.joints.names[k]: round(float(ex.joint_max[k]), 3) for k in np.argsort(-ex.joint_max)[:3]}
    assert ex.feasible, (ex.contacts, ex.limit_violations)
    assert ex.joint_max.max() < 0.02, worst


def test_the_human_shoulder_follows_a_swing_near_gimbal_lock() -> None:
    """At ``right_shoulder_X`` = 1.5 rad the shoulder's Z and Y axes nearly align. With its two virtual links
    at 1e-5 kg and 1e-8 kg m^2 (the former repair) PyBullet threw ``right_shoulder_Y`` 1.5 rad off this
    swing; with a hundredth of the upper arm each, it follows within 0.1 rad."""
    robot = _robot("human")
    names = ("right_shoulder_Z", "right_shoulder_X", "right_shoulder_Y", "right_elbow_Z")
    t = np.linspace(0.0, 4.0, 241)
    swing = 0.8 * np.sin(2 * np.pi * np.clip((t - 1.0) / 3.0, 0.0, 1.0))
    q = np.stack([swing, 1.5 * np.clip(t, 0.0, 1.0), -swing, np.full_like(t, 0.5)], axis=1)
    traj = JointTrajectory(time=t, joint_names=names, positions=q, robot="human", arms=("right",))
    with Simulation(robot, base="fixed", self_collision=True, repair_inertia=True) as sim:
        ex = execute(sim, traj, PositionControl())
    assert ex.feasible, (ex.contacts, ex.limit_violations)
    assert ex.joint_max.max() < 0.1, dict(zip(names, ex.joint_max.round(3), strict=True))


def test_package_uris_and_ascii_stl_are_rewritten_for_pybullet(tmp_path: Path) -> None:
    package = tmp_path / "share" / "toy_description"
    (package / "meshes").mkdir(parents=True)
    box = trimesh.creation.box(extents=(0.1, 0.2, 0.3))
    (package / "meshes" / "box.stl").write_text(str(box.export(file_type="stl_ascii")), encoding="ascii")
    urdf = tmp_path / "toy.urdf"
    urdf.write_text(
        """<robot name="toy">
  <link name="base">
    <inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="arm">
    <inertial><mass value="0.5"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision>
      <geometry><mesh filename="package://toy_description/meshes/box.stl" scale="2 2 2"/></geometry>
    </collision>
  </link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="fixed_tool" type="fixed"><parent link="arm"/><child link="tool"/></joint>
</robot>""",
        encoding="utf-8",
    )
    prepared = prepare_urdf(urdf, [tmp_path / "share"], robot_name="toy", free_base=False, cache_dir=tmp_path / "c")
    assert prepared.converted_meshes == ((package / "meshes" / "box.stl").resolve(),)
    assert prepared.zero_inertials == ("tool",)
    text = prepared.path.read_text(encoding="utf-8")
    assert "package://" not in text and str(tmp_path / "c" / "meshes") in text
    assert not list((tmp_path / "c").rglob("*.tmp"))
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(prepared.path), useFixedBase=True, physicsClientId=client)
        lo, hi = pb.getAABB(body, 0, physicsClientId=client)
        # the scaled box (0.2 x 0.4 x 0.6 m), give or take PyBullet's AABB margin
        np.testing.assert_allclose(np.subtract(hi, lo), [0.2, 0.4, 0.6], atol=0.05)
        assert pb.getDynamicsInfo(body, 1, physicsClientId=client)[0] == 0.0  # not the 1 kg default
    finally:
        pb.disconnect(client)
    # the same source and options reuse the cached files
    again = prepare_urdf(urdf, [tmp_path / "share"], robot_name="toy", free_base=False, cache_dir=tmp_path / "c")
    assert again.path == prepared.path


def test_a_tensor_pybullet_would_zero_is_refused_or_made_physical(tmp_path: Path) -> None:
    urdf = tmp_path / "rod.urdf"
    urdf.write_text(
        """<robot name="rod">
  <link name="base">
    <inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="rod">
    <inertial><mass value="0.5"/><inertia ixx="0.01" iyy="0.004" izz="0.004" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="rod"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>""",
        encoding="utf-8",
    )
    # 0.01 > 0.004 + 0.004: PyBullet would zero this tensor, with only a printed warning
    with pytest.raises(RobotModelError, match=r"rod \(inertia .* triangle inequality"):
        prepare_urdf(urdf, [], robot_name="rod", free_base=False, cache_dir=tmp_path)
    prepared = prepare_urdf(urdf, [], robot_name="rod", free_base=False, repair_inertia=True, cache_dir=tmp_path)
    assert [r.split(":")[0] for r in prepared.repaired_inertias] == ["rod"]
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(
            str(prepared.path), useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client
        )
        mass, _, inertia = pb.getDynamicsInfo(body, 0, physicsClientId=client)[:3]
        assert mass == pytest.approx(0.5)
        # the largest moment is kept, the two others raised just enough
        np.testing.assert_allclose(sorted(inertia), [0.005, 0.005, 0.01], rtol=1e-4)
    finally:
        pb.disconnect(client)


def test_a_free_base_needs_a_free_flyer_model() -> None:
    with pytest.raises(InvalidInputError, match="fixed base"):
        Simulation(_robot("human"), base="free", repair_inertia=True)
    with pytest.raises(InvalidInputError, match="'fixed' or 'free'"):
        Simulation(_robot("hoap"), base="floating")


# ------------------------------------------------------------------------------------------------ execution
@pytest.mark.parametrize("name", ["talos", "hoap"])
def test_a_wrist_circle_is_tracked_without_contact_and_the_fixed_base_stays(name: str) -> None:
    robot = _robot(name)
    traj = _circle(name)
    with Simulation(robot, base="fixed", self_collision=True) as sim:
        T_before = sim.state.base_pose()
        report = execute(sim, traj)
        T_after = sim.state.base_pose()
    _check_tracking(robot, report)
    assert report.base_drift == 0.0
    np.testing.assert_allclose(T_after.homogeneous, T_before.homogeneous, atol=1e-12)
    np.testing.assert_allclose(T_before.rotation, robot.T_world_model.rotation, atol=1e-9)
    # the realised hands come from Pinocchio on the realised joints: they follow the planned circle
    assert report.realised.joint_names == traj.joint_names
    for side in robot.arms:
        radius = np.linalg.norm(report.hand_realised[side] - report.hand_realised[side].mean(axis=0), axis=1)
        assert np.ptp(radius) < 0.2 * radius.mean()


@pytest.mark.parametrize("name", ["talos", "hoap"])
def test_a_free_base_robot_stands_through_the_circle(name: str) -> None:
    robot = _robot(name)
    with Simulation(robot, self_collision=True) as sim:
        assert sim.base == "free" and sim.ground_height is not None and sim.ground_height < 0.0
        report = execute(sim, _circle(name))
    _check_tracking(robot, report)
    assert report.fall is None and report.base_drift < 0.02


@pytest.mark.skipif(not BANDAI.is_dir(), reason="../shared/data (the Bandai gestures) is not beside this checkout")
@pytest.mark.parametrize("name", ["talos", "hoap"])
@pytest.mark.parametrize(
    ("file", "frames"),
    [("dataset-2/dataset-2_wave-both-hands_normal_001.bvh", 120), ("dataset-1/dataset-1_bye_normal_001.bvh", None)],
    ids=["wave", "bye"],
)
def test_real_gestures_are_tracked_without_contact(name: str, file: str, frames: int | None) -> None:
    robot = _robot(name)
    traj = _bandai(name, file, frames)
    with Simulation(robot, base="fixed", self_collision=True) as sim:
        report = execute(sim, traj, approach=1.5)
    _check_tracking(robot, report)
    assert report.base_drift == 0.0


def test_position_control_keeps_the_urdf_velocity_limit() -> None:
    robot = _robot("talos")
    # the elbow asked to jump 1.2 rad in 10 ms: the servo moves it at its 4.58 rad/s limit, no faster
    t = np.arange(0.0, 0.8, 0.01)
    elbow = np.where(t < 0.2, -0.3, -1.5)
    traj = JointTrajectory(t, ("arm_left_4_joint",), elbow[:, None], "talos", ())
    limit = _velocity_limits(robot, traj.joint_names)[0]
    with Simulation(robot, base="fixed") as sim:
        report = execute(sim, traj, approach=0.2, hold=0.0, return_to_neutral=False)
    speed = np.abs(np.diff(report.realised.positions[:, 0])) / np.diff(t)
    assert limit == pytest.approx(4.58)
    assert speed.max() <= limit * 1.01 and speed.max() > 0.9 * limit
    assert report.realised.positions[-1, 0] == pytest.approx(-1.5, abs=0.01)


def test_pybullet_shapes_are_coal_hulls_grown_by_its_collision_margin() -> None:
    # the reason a robot's [collision] margin must exceed 2 mm (docs/simulation.md): on random arm postures
    # of G1, PyBullet finds every arm pair apart by more than that 0.4-2.1 mm closer than coal's hulls do
    # (most by 2 x its 1 mm collision margin)
    from kinretarget.collision import SelfCollision, Shapes

    robot = _robot("g1")
    hulls = SelfCollision.build(robot, Shapes.CONVEX, margin=0.0)
    rng = np.random.default_rng(3)
    arm = robot.arms["left"]
    lower = robot.model.lowerPositionLimit[arm.q_index]
    upper = robot.model.upperPositionLimit[arm.q_index]
    gaps = []
    with Simulation(robot, base="fixed") as sim:
        link = {name: i for i, name in enumerate(sim.body.link_names)}
        for _ in range(80):
            q = robot.q_neutral.copy()
            q[arm.q_index] = rng.uniform(lower, upper)
            sim.reset(q)
            for pair, d in hulls.pair_distances(q, "left"):
                if 0.003 < d < 0.02 and pair.link_a in link and pair.link_b in link:  # apart in both
                    points = pb.getClosestPoints(
                        sim.body.id, sim.body.id, 0.1, link[pair.link_a], link[pair.link_b], physicsClientId=sim.client
                    )
                    gaps.append(min(p[8] for p in points) - d)
    assert len(gaps) > 50
    assert min(gaps) > -0.0021 and max(gaps) < -0.0004, (min(gaps), max(gaps))
    assert np.median(gaps) == pytest.approx(-0.002, abs=1e-4)


def test_joints_without_urdf_limits_take_their_ancestors_effort_and_track() -> None:
    # romeo's fingers have no effort or velocity <limit>: each takes the effort limit of the nearest joint
    # that carries it and has one (a wrist's), and DEFAULT_VELOCITY_LIMIT; refused when asked to
    from kinretarget.robots import DEFAULT_VELOCITY_LIMIT
    from kinretarget.sim.control import _servo_limits

    robot = _robot("romeo")
    model = robot.model
    with Simulation(robot, base="fixed", repair_inertia=True) as sim:
        with pytest.raises(InvalidInputError, match="LFinger12") as info:
            PositionControl(assume_missing=False).bind(sim)
        assert "assume_missing=True" in str(info.value)
        bound = PositionControl().bind(sim)
        assumed = bound.describe()["assumed_limits"]
        assert isinstance(assumed, list) and "LFinger12" in assumed and "RThumb3" in assumed
        assert "LElbowRoll" not in assumed  # the arm's own limits stay the URDF's
        effort, velocity, _ = _servo_limits(sim)
        for name in ("LFinger12", "RThumb1"):
            k = sim.body.joints.position(name)
            jid = model.parents[model.getJointId(name)]
            while not model.effortLimit[model.joints[jid].idx_v] > 0.0:
                jid = model.parents[jid]
            assert effort[k] == pytest.approx(model.effortLimit[model.joints[jid].idx_v]) and effort[k] > 0.0
            assert velocity[k] == DEFAULT_VELOCITY_LIMIT
        elbow = sim.body.joints.position("LElbowRoll")
        assert effort[elbow] == pytest.approx(model.effortLimit[model.joints[model.getJointId("LElbowRoll")].idx_v])
        report = execute(sim, _circle("romeo", frames=60), PositionControl(), return_to_neutral=False)
    _check_tracking(robot, report)


def test_joints_are_matched_by_name_not_by_position() -> None:
    robot = _robot("hoap")
    traj = _circle("hoap", frames=30)
    order = np.random.default_rng(0).permutation(len(traj.joint_names))
    shuffled = JointTrajectory(
        traj.time,
        tuple(traj.joint_names[i] for i in order),
        traj.positions[:, order],
        traj.robot,
        traj.arms,
        traj.status,
    )
    reports = []
    for t in (traj, shuffled):
        with Simulation(robot, base="fixed") as sim:
            reports.append(execute(sim, t, approach=0.3, hold=0.0, return_to_neutral=False))
    a, b = reports
    assert b.realised.joint_names == shuffled.joint_names
    np.testing.assert_allclose(b.realised.positions, a.realised.positions[:, order], atol=1e-9)
    np.testing.assert_allclose(b.joint_rms, a.joint_rms[order], atol=1e-9)
    for side in robot.arms:
        np.testing.assert_allclose(b.hand_realised[side], a.hand_realised[side], atol=1e-9)


def test_joints_not_in_the_trajectory_hold_their_neutral_values() -> None:
    robot = _robot("hoap")
    full = _circle("hoap", frames=30)
    arm = robot.arms["left"]
    cols = [full.joint_names.index(j) for j in arm.joint_names]
    left_only = JointTrajectory(full.time, arm.joint_names, full.positions[:, cols], robot.name, ("left",))
    with Simulation(robot, base="fixed") as sim:
        report = execute(sim, left_only, return_to_neutral=False)
        q, _ = sim.state.joint_state()
    others = [i for i, n in enumerate(sim.body.joints.names) if n not in arm.joint_names]
    np.testing.assert_allclose(q[others], sim.body.joints.q_neutral[others], atol=0.01)
    assert report.joint_rms.shape == (4,)


def test_a_trajectory_for_another_robot_or_an_unknown_joint_is_refused() -> None:
    talos_traj = _circle("talos", frames=10)
    with Simulation(_robot("hoap"), base="fixed") as sim:
        with pytest.raises(InvalidInputError, match=r"for robot 'talos'.*runs 'hoap'"):
            execute(sim, talos_traj)
        hoap = _circle("hoap", frames=10)
        for bad in ("no_such_joint", "root_joint"):
            names = (*hoap.joint_names[:-1], bad)
            traj = JointTrajectory(hoap.time, names, hoap.positions, "hoap")
            with pytest.raises(UnknownNameError, match=bad) as info:
                execute(sim, traj)
            assert "left_elbow_pitch" in str(info.value)  # the message lists the valid joints


def test_min_jerk_starts_and_ends_at_rest() -> None:
    s, ds = min_jerk(np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(s, [0.0, 0.5, 1.0])
    np.testing.assert_allclose(ds[[0, 2]], 0.0)
    assert ds[1] == pytest.approx(1.875)


def test_the_robot_returns_to_neutral_after_the_trajectory() -> None:
    robot = _robot("hoap")
    with Simulation(robot, base="fixed") as sim:
        execute(sim, _circle("hoap", frames=30), return_to_neutral=True, return_duration=1.0)
        q, _ = sim.state.joint_state()
        np.testing.assert_allclose(q, sim.body.joints.q_neutral, atol=0.01)
        execute(sim, _circle("hoap", frames=30), return_to_neutral=False)
        q, _ = sim.state.joint_state()
        assert np.abs(q - sim.body.joints.q_neutral).max() > 0.05


def test_an_observer_sees_every_physics_step_on_the_trajectory_clock() -> None:
    robot = _robot("hoap")
    seen: list[tuple[int, float]] = []
    joints: list[np.ndarray] = []
    traj = _circle("hoap", frames=30)
    with Simulation(robot, base="fixed") as sim:

        def record(step: int, t: float, q: np.ndarray) -> None:
            seen.append((step, t))
            joints.append(q.copy())

        execution = execute(sim, traj, approach=0.5, hold=0.1, return_duration=0.5, on_step=record)
        q_last, _ = sim.state.joint_state()
    steps = np.array([s for s, _ in seen])
    times = np.array([t for _, t in seen])
    np.testing.assert_array_equal(joints[-1], q_last)  # the joints as read after that step
    assert np.abs(joints[len(joints) // 2] - joints[0]).max() > 0.05  # they move
    np.testing.assert_array_equal(steps, np.arange(1, steps.size + 1))  # every step, once, in order
    np.testing.assert_allclose(np.diff(times), sim.time_step, rtol=1e-9)
    assert times[0] < 0.0 < traj.time[-1] < times[-1]  # the approach before the trajectory, the return after
    back = execution.settings["return_duration"]  # 0.5 s or longer: paced by the velocity limits
    assert back >= 0.5 - sim.time_step
    assert times[-1] == pytest.approx(traj.time[-1] + back, abs=2 * sim.time_step)


# ------------------------------------------------------------------------------------------------ spring-damper
@pytest.mark.parametrize("name", ["talos", "hoap"])
def test_soft_joints_sag_under_gravity_and_stiff_ones_do_not(name: str) -> None:
    robot = _robot(name)
    traj = _circle(name, frames=45)

    def sag(gravity: bool, frequency: float) -> float:
        with Simulation(robot, base="fixed", gravity=gravity) as sim:
            report = execute(sim, traj, SpringDamperControl.from_frequency(sim, frequency), return_to_neutral=False)
        assert report.settings["control"]["mode"] == "spring_damper"
        return float(np.mean([report.hand_offset(side)[2] for side in robot.arms]))

    soft = sag(True, SAG_FREQUENCY)
    weightless = sag(False, SAG_FREQUENCY)
    stiff = sag(True, STIFF_FREQUENCY)
    # measured: talos -150 / -1.5 / -9 mm, hoap -104 / -0.5 / -11 mm
    assert soft < -0.02, f"soft arms hang {1000 * soft:.1f} mm below the plan"
    assert abs(weightless) < 0.1 * abs(soft)
    assert abs(stiff) < 0.25 * abs(soft) and stiff < 0.0


def test_spring_damper_gains_are_by_joint_name_and_checked() -> None:
    robot = _robot("hoap")
    with Simulation(robot, base="fixed") as sim:
        names = sim.body.joints.names
        with pytest.raises(UnknownNameError, match="not_a_joint"):
            SpringDamperControl({"not_a_joint": 1.0}, 0.01).bind(sim)
        with pytest.raises(InvalidInputError, match="missing"):
            SpringDamperControl({names[0]: 1.0}, 0.01).bind(sim)
        with pytest.raises(InvalidInputError, match=">= 0"):
            SpringDamperControl(-1.0, 0.01).bind(sim)
        with pytest.raises(InvalidInputError, match="diverge"):
            SpringDamperControl(1e4, 10.0).bind(sim)  # far too stiff for hoap's light links at 240 Hz
        report = execute(sim, _circle("hoap", frames=30), SpringDamperControl(2.0, 0.02), return_to_neutral=False)
        assert report.settings["control"] == {"mode": "spring_damper", "stiffness": 2.0, "damping": 0.02}
        assert np.isfinite(report.joint_rms).all()


def test_a_limp_free_base_robot_falls_and_the_fall_is_timed() -> None:
    robot = _robot("hoap")
    hold = JointTrajectory.from_configurations(robot, np.array([0.0, 1.0]), np.tile(robot.q_neutral, (2, 1)))
    with Simulation(robot) as sim:
        report = execute(sim, hold, SpringDamperControl.from_frequency(sim, 0.5), approach=0.5, hold=0.0)
    assert report.fall is not None and not report.feasible
    assert report.fall.height_drop > 0.1 or report.fall.tilt > 0.5
    assert -0.5 <= report.fall.time <= 2.0 and report.fall.phase in ("approach", "trajectory", "return")
    # a fall during the trajectory names the frame playing then; one in the approach or return, none
    assert (report.fall.frame is None) == (report.fall.phase != "trajectory"), report.fall
    assert "FELL: fall " in report.summary()
    with Simulation(robot) as sim:
        assert execute(sim, hold, approach=0.5, hold=0.0).fall is None  # the position servo holds it up


# ------------------------------------------------------------------------------------------------ reports
def test_self_collision_is_reported_with_time_links_and_depth() -> None:
    robot = _robot("hoap")
    arm = robot.arms["left"]
    # the left hand swept through the torso: a plan no selector would make
    q_arm = np.array([[0.0, 0.1, 0.0, -0.3], [-1.4, -0.45, 0.0, -2.0], [-1.4, -0.45, 0.0, -2.0]])
    traj = JointTrajectory(np.array([0.0, 1.0, 1.5]), arm.joint_names, q_arm, robot.name, ("left",))
    with Simulation(robot, base="fixed", self_collision=True) as sim:
        assert sim.self_collision and any("self-collision" in n for n in sim.notes)
        report = execute(sim, traj, approach=0.2, hold=0.0)
    assert report.contacts and not report.feasible, report.summary()
    c = report.contacts[0]
    assert c.penetration > 0.0 and c.duration > 0.0 and c.phase in ("trajectory", "return")
    assert any(link.startswith("left_") for link in (c.link_a, c.link_b)), c
    # each episode names the frames that were playing: frame i from its stamp to the next one
    h = report.settings["time_step"]
    for contact in report.contacts:
        if contact.phase != "trajectory":
            continue
        first, last = contact.first_frame, contact.last_frame
        assert first is not None and last is not None and 0 <= first <= last <= 2, contact
        assert traj.time[first] - 1e-9 <= contact.time < (traj.time[first + 1] if first < 2 else np.inf)
        assert last == int(np.searchsorted(traj.time, min(contact.time + contact.duration - h, 1.5) + 1e-9) - 1)
    culprits = [k for k in report.culprits() if k.kind == "contact"]
    assert len(culprits) == len(report.contacts) and culprits[0].subject == f"{c.link_a}/{c.link_b}"
    assert f"contact {c.link_a}/{c.link_b} frame" in report.summary()
    with Simulation(robot, base="fixed") as sim:  # without self-collision, nothing is checked
        assert not execute(sim, traj, approach=0.2, hold=0.0).contacts


def test_joint_limit_violations_are_reported() -> None:
    robot = _robot("hoap")
    # the elbow commanded 0.3 rad past its upper limit (0): PyBullet's limit constraint, a soft one, holds it
    # a few milliradians past the limit, which the default tolerance (0.01 rad) does not report
    traj = JointTrajectory(np.array([0.0, 1.0]), ("left_elbow_pitch",), np.array([[-0.3], [0.3]]), "hoap", ())
    with Simulation(robot, base="fixed") as sim:
        exact = execute(sim, traj, approach=0.2, hold=0.0, limit_tolerance=0.0)
    with Simulation(robot, base="fixed") as sim:
        tolerant = execute(sim, traj, approach=0.2, hold=0.0)
    assert exact.limit_violations and not exact.feasible
    v = exact.limit_violations[0]
    assert (v.joint, v.limit, v.phase) == ("left_elbow_pitch", 0.0, "trajectory")
    assert 0.0 < v.value < 0.01 and 0.4 < v.time < 1.0 and v.duration > 0.0
    assert v.frame == 0 and v.first_frame == 0 and v.last_frame in (0, 1)  # during the move to frame 1
    assert "limit left_elbow_pitch = " in exact.summary()
    assert not tolerant.limit_violations
    assert tolerant.realised["left_elbow_pitch"].max() < 0.01  # the plan beyond the limit is not followed


def test_the_report_saves_as_json_and_plots(tmp_path: Path) -> None:
    robot = _robot("hoap")
    with Simulation(robot, base="fixed", self_collision=True) as sim:
        report = execute(sim, _circle("hoap", frames=30))
    text = report.summary()
    assert "feasible" in text and "left hand" in text
    saved = report.save_json(tmp_path / "out" / "report.json")
    data = json.loads(saved.read_text(encoding="utf-8"))
    assert data["robot"] == "hoap" and data["feasible"] is True
    assert set(data["joint_rms"]) == set(report.planned.joint_names)
    assert data["settings"]["control"]["mode"] == "position"
    # the keys of before, and the frames added beside them
    assert {"joint_max", "hand_max", "contacts", "limit_violations", "fall"} <= set(data)
    assert set(data["joint_max_frame"]) == set(report.planned.joint_names)
    assert set(data["hand_max_frame"]) == {"left", "right"}
    assert [c["kind"] for c in data["culprits"]] == ["joint_error", "hand_error", "hand_error"]
    assert all(0 <= c["frame"] < 30 for c in data["culprits"])
    png = plot_execution(report, tmp_path / "out" / "tracking.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["report.json", "tracking.png"]
    with pytest.raises(UnknownNameError, match="nope"):
        plot_execution(report, tmp_path / "x.png", joints=["nope"])


def test_invalid_arguments_are_refused() -> None:
    with Simulation(_robot("hoap"), base="fixed") as sim:
        traj = _circle("hoap", frames=10)
        with pytest.raises(InvalidInputError, match="approach"):
            execute(sim, traj, approach=-1.0)
        with pytest.raises(InvalidInputError, match="position_gain"):
            PositionControl(position_gain=0.0)
    with pytest.raises(InvalidInputError, match="closed"):
        execute(sim, traj)
    with pytest.raises(InvalidInputError, match="time_step"):
        Simulation(_robot("hoap"), time_step=0.0)


# ------------------------------------------------------------------------------------------------ frames
def test_physics_steps_map_to_the_frame_playing_and_the_other_phases_to_none() -> None:
    from kinretarget.sim.plan import build_plan

    t = np.array([0.0, 0.1, 0.2, 0.3])  # frame i plays from t[i] to t[i + 1]
    Qd = np.zeros((4, 1))
    h = 0.01
    plan = build_plan(np.zeros((2, 1)), np.zeros((2, 1)), t, Qd, h, approach=0.05, hold=0.02, return_duration=0.05)
    assert plan.edges == (5, 7, 37) and plan.q.shape[0] == 42
    frames = plan.frames(np.arange(43))
    assert (frames[:8] == -1).all()  # the approach, the hold and its last state (at t[0]) play no frame
    np.testing.assert_array_equal(frames[8:18], [0] * 9 + [1])  # t = 0.01 .. 0.09 s: frame 0; 0.1 s: frame 1
    assert frames[27] == 2 and frames[36] == 2 and frames[37] == 3  # the last state of the trajectory, at t[-1]
    assert (frames[38:] == -1).all()  # the return
    assert plan.frame(3) is None and plan.frame(20) == 1
    assert plan.frame_range(0, 7) == (None, None) and plan.frame_range(5, 20) == (0, 1)


def test_a_jump_gets_the_worst_tracking_error_attributed_to_its_frame() -> None:
    """A joint that flips at a known frame (issue 12): the report names that frame, not just the joint."""
    robot = _robot("hoap")
    arm = robot.arms["left"]
    jump = 35  # frame
    t = np.arange(60) / 30.0
    Q = np.tile(robot.q_neutral, (t.size, 1))
    Q[:, arm.q_index[0]] = -0.3 + 0.1 * np.sin(np.pi * t)  # slow: 0.3 rad/s at most
    Q[jump:, arm.q_index[0]] += 1.0  # 1 rad in 1/30 s: 30 rad/s against hoap's 6 rad/s
    Q[:, arm.q_index[3]] = -0.5
    traj = JointTrajectory.from_configurations(robot, t, Q)
    with Simulation(robot, base="fixed", self_collision=True) as sim:
        report = execute(sim, traj, approach=0.5, hold=0.0, return_to_neutral=False)
    # measured: the shoulder lags 0.86 rad at frame 35, 0.65 at 36, 0.05 at 39, 0.001 before the jump
    tolerance = 3  # frames after the jump: the servo catches up at its velocity limit (1 rad / 6 rad/s)
    worst = report.culprits()[0]
    assert (worst.kind, worst.subject) == ("joint_error", "left_shoulder_pitch"), report.summary()
    assert worst.frame is not None and jump <= worst.frame <= jump + tolerance, worst
    assert worst.value == pytest.approx(float(report.joint_max.max())) and worst.value > 0.5
    assert worst.time == pytest.approx(t[worst.frame])
    j = report.planned.joint_names.index("left_shoulder_pitch")
    assert jump <= int(report.joint_max_frame[j]) <= jump + tolerance
    assert jump <= report.hand_max_frame["left"] <= jump + tolerance
    text = report.summary()
    assert f"max joint error {worst.value:.4f} rad at frame {worst.frame} (t = {t[worst.frame]:.2f} s" in text
    assert f"max left hand error {1000 * report.hand_max['left']:.1f} mm at frame" in text
    hand = next(c for c in report.culprits() if c.kind == "hand_error" and c.subject == "left")
    assert hand.frame == report.hand_max_frame["left"]
    with pytest.raises(InvalidInputError, match="joints"):
        report.culprits(joints=-1)
    assert [c.subject for c in report.culprits(joints=2)][:2] == [
        "left_shoulder_pitch",
        report.planned.joint_names[int(np.argsort(-report.joint_max)[1])],
    ]


# ------------------------------------------------------------------------------------------------ docs
def test_the_simulation_guide_runs() -> None:
    text = (ROOT / "docs" / "simulation.md").read_text(encoding="utf-8")
    blocks = re.findall(r"^```python[ \t]*\n(.*?)^```[ \t]*$", text, re.MULTILINE | re.DOTALL)
    assert blocks, "docs/simulation.md has no ```python block"
    namespace: dict[str, object] = {"__name__": "docs_simulation"}
    for i, code in enumerate(blocks):  # the blocks build on each other, like a session
        exec(compile(code, f"simulation.md[python block {i}]", "exec"), namespace)


@cache
def _retargeted(name: str, source: str) -> JointTrajectory:
    """A real clip through the whole pipeline (Retargeter), retimed to the robot's velocity limits."""
    from kinretarget.io import bundled_clip, read_demonstration
    from kinretarget.retarget import Retargeter

    robot = _robot(name)
    if source == "cmu":
        demo = read_demonstration(bundled_clip()).slice(0, 600, 4)  # 5 s at 30 fps
    else:
        demo = read_demonstration(BANDAI / source).slice(0, 150)  # 5 s
    plan, _ = Retargeter(robot).retarget(demo)
    return plan.retimed_to_limits(robot)


# bow is left out here: its hands hang beside the thighs, where frames are held or jump to a far swivel,
# and the straight joint-space move between two valid frames can graze the thigh (found here; repaired by
# kinretarget.transitions, see test_repaired_moves_between_frames_take_the_hand_around_the_thigh)
RETARGETED = [
    ("hoap", "cmu"),
    ("hoap", "dataset-1/dataset-1_guide_normal_001.bvh"),
    ("hoap", "dataset-1/dataset-1_bye_normal_001.bvh"),
    ("talos", "dataset-1/dataset-1_guide_normal_001.bvh"),
    ("talos", "dataset-1/dataset-1_bye_normal_001.bvh"),
]  # a talos wave raises the arm above the shoulder: effort-limited, see the next test


@pytest.mark.parametrize(("name", "source"), RETARGETED)
def test_retargeted_clips_execute_without_contact_and_within_the_bounds(name: str, source: str) -> None:
    if source != "cmu" and not BANDAI.is_dir():
        pytest.skip("../shared/data (the Bandai gestures) is not beside this checkout")
    robot = _robot(name)
    plan = _retargeted(name, source)
    with Simulation(robot, base="fixed", self_collision=True) as sim:
        report = execute(sim, plan, PositionControl())
    _check_tracking(robot, report)
    assert report.base_drift == 0.0  # a fixed base does not move


def test_talos_cannot_hold_the_cmu_clip_arms_up_and_the_report_says_so() -> None:
    """The CMU demonstrator raises its arms sideways: talos' shoulder abduction joint (22.3 N m effort limit)
    cannot carry the stretched arm against gravity (about 23 N m at 1 rad, 27 N m at 1.5 rad). The plan is
    valid; the execution falls short, and would not if the effort limits were ignored."""
    robot = _robot("talos")
    plan = _retargeted("talos", "cmu")
    with Simulation(robot, base="fixed") as sim:
        report = execute(sim, plan, PositionControl())
    worst = int(np.argmax(report.joint_rms))
    assert report.planned.joint_names[worst] in {"arm_left_2_joint", "arm_right_2_joint"}
    assert report.joint_rms[worst] > 0.1
    assert min(report.hand_offset(side)[2] for side in robot.arms) < -0.05  # the hands hang below the plan
    with Simulation(robot, base="fixed") as sim:
        strong = execute(sim, plan, PositionControl(effort_scale=10.0))
    assert strong.joint_rms[worst] < 0.1 * report.joint_rms[worst]


def test_repaired_moves_between_frames_take_the_hand_around_the_thigh() -> None:
    """Bandai bow on hoap: frames are valid, but straight moves between some of them pass the hand through
    the thigh; with the moves repaired (kinretarget.transitions) PyBullet sees (almost) no contact: what
    is left is the position controller's lag (hand RMS about 2 mm), not the plan."""
    if not BANDAI.is_dir():
        pytest.skip("../shared/data (the Bandai gestures) is not beside this checkout")
    from kinretarget.collision import SelfCollision
    from kinretarget.io import read_demonstration
    from kinretarget.retarget import Retargeter
    from kinretarget.transitions import colliding_segments, repair_transitions

    robot = _robot("hoap")
    demo = read_demonstration(BANDAI / "dataset-1/dataset-1_bow_happy_001.bvh").slice(0, 150)
    plan, _ = Retargeter(robot).retarget(demo)
    fixed, repair = repair_transitions(plan, robot)
    assert repair.repaired and repair.ok
    counts = []
    for p in (plan, fixed):
        with Simulation(robot, base="fixed", self_collision=True) as sim:
            counts.append(len(execute(sim, p.retimed_to_limits(robot), PositionControl()).contacts))
    assert counts[0] >= 20 and counts[1] <= max(2, counts[0] // 20), counts
    checker = SelfCollision.build(robot)
    assert colliding_segments(checker, plan.configurations(robot)).any()
    assert not colliding_segments(checker, fixed.configurations(robot)).any()


def test_the_approach_and_the_return_go_around_the_body() -> None:
    """A pose whose straight move from the neutral posture crosses the body: execution reaches it and comes
    back along a collision-free path, with no contact."""
    from kinretarget.collision import SelfCollision, sample_configurations
    from kinretarget.transitions import colliding_segments

    robot = kr.load_robot("hoap")
    checker = SelfCollision.build(robot)
    Q = sample_configurations(robot, 400, seed=3)
    Q = Q[~checker.in_collision_batch(Q)]
    crossing = [q for q in Q if colliding_segments(checker, np.stack([robot.q_neutral, q]))[0]]
    assert crossing
    q = crossing[0]
    traj = JointTrajectory.from_configurations(robot, [0.0, 0.5], np.stack([q, q]))
    with Simulation(robot, base="fixed", self_collision=True) as sim:
        execution = execute(sim, traj, PositionControl(), approach=2.0, return_duration=2.0)
    assert execution.contacts == ()
    assert float(execution.joint_max.max()) < 0.05  # [rad] it arrived
