"""MuJoCo models built from example-robot-data URDFs, checked against Pinocchio, and mink point IK on them.

No mocks: every model is built from the real URDF and meshes, every kinematic quantity is compared with
Pinocchio's forward kinematics of the same URDF, and IK results are checked by an independent forward
kinematics pass rather than by the solver's own error report.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import trimesh

from kinretarget.ik.mink_backend import MinkPointIK
from kinretarget.mujoco_model import (
    FREE_JOINT_NAME,
    REPAIRED_INERTIA,
    REPAIRED_MASS,
    BuildReport,
    MujocoModelError,
    build_mujoco_model,
    build_mujoco_model_with_report,
)
from kinretarget.urdf.inertia import CARRIED_SHARE

SHARE = Path(str(importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share")))
ROBOTS = SHARE / "example-robot-data" / "robots"
BENCH_BASELINE = Path(__file__).resolve().parents[1] / "benchmarks" / "_mink_baseline.py"


@dataclass(frozen=True)
class Case:
    """One example-robot-data humanoid and its left arm."""

    urdf: str
    free_base: bool
    arm: tuple[str, str, str, str]
    wrist: str
    elbow: str


CASES = {
    "human": Case(
        "human_description/robots/human.urdf",
        False,
        ("left_shoulder_Z", "left_shoulder_X", "left_shoulder_Y", "left_elbow_Z"),
        "left_hand",
        "left_lowerarm",
    ),
    "talos": Case(
        "talos_data/robots/talos_reduced.urdf",
        True,
        ("arm_left_1_joint", "arm_left_2_joint", "arm_left_3_joint", "arm_left_4_joint"),
        "arm_left_5_link",
        "arm_left_4_link",
    ),
    "romeo": Case(
        "romeo_description/urdf/romeo.urdf",
        True,
        ("LShoulderPitch", "LShoulderYaw", "LElbowRoll", "LElbowYaw"),
        "LWristRollLink",
        "LElbowYawLink",
    ),
    "icub": Case(
        "icub_description/robots/icub_reduced.urdf",
        True,
        ("l_shoulder_pitch", "l_shoulder_roll", "l_shoulder_yaw", "l_elbow"),
        "l_wrist_1",
        "l_elbow_1",
    ),
    "g1": Case(
        "g1_description/urdf/g1_29dof_rev_1_0.urdf",
        True,
        (
            "left_shoulder_pitch_joint",
            "left_shoulder_roll_joint",
            "left_shoulder_yaw_joint",
            "left_elbow_joint",
        ),
        "left_wrist_pitch_link",
        "left_elbow_link",
    ),
    "simple_humanoid": Case(
        "simple_humanoid_description/urdf/simple_humanoid.urdf",
        True,
        ("LARM_SHOULDER_P", "LARM_SHOULDER_R", "LARM_SHOULDER_Y", "LARM_ELBOW"),
        "LARM_LINK5",
        "LARM_LINK4",
    ),
}

# A point off the wrist body's origin, so a solver ignoring point_in_body would miss [m].
WRIST_POINT = np.array([0.02, -0.015, 0.03])

Builder = Callable[[str], tuple[mujoco.MjModel, BuildReport]]


@pytest.fixture(scope="session")
def mesh_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh mesh cache, so conversions are exercised and the user's cache is untouched."""
    return tmp_path_factory.mktemp("mujoco_meshes")


@pytest.fixture(scope="session")
def built(mesh_cache: Path) -> Builder:
    """Build each robot once per session (with its collision meshes)."""
    models: dict[str, tuple[mujoco.MjModel, BuildReport]] = {}

    def get(name: str) -> tuple[mujoco.MjModel, BuildReport]:
        if name not in models:
            case = CASES[name]
            models[name] = build_mujoco_model_with_report(
                ROBOTS / case.urdf, [SHARE], free_base=case.free_base, cache_dir=mesh_cache
            )
        return models[name]

    return get


def pinocchio_model(case: Case) -> pin.Model:
    path = str(ROBOTS / case.urdf)
    return pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer()) if case.free_base else pin.buildModelFromUrdf(path)


def random_configuration(model: pin.Model, rng: np.random.Generator) -> np.ndarray:
    """A Pinocchio configuration with every joint inside its limits and a random base pose."""
    q = pin.neutral(model)
    for joint_id in range(1, model.njoints):
        joint = model.joints[joint_id]
        i, nq = joint.idx_q, joint.nq
        if nq == 7:  # free flyer: [x y z qx qy qz qw]
            quat = rng.normal(size=4)
            q[i : i + 7] = [*rng.uniform(-1.0, 1.0, 3), *(quat / np.linalg.norm(quat))]
        elif nq == 2:  # continuous revolute stored as (cos, sin)
            angle = rng.uniform(-np.pi, np.pi)
            q[i : i + 2] = [np.cos(angle), np.sin(angle)]
        else:
            lower, upper = model.lowerPositionLimit[i], model.upperPositionLimit[i]
            if not (np.isfinite(lower) and np.isfinite(upper)):
                lower, upper = -np.pi, np.pi
            q[i] = rng.uniform(lower, upper)
    return q


def pinocchio_to_mujoco(pin_model: pin.Model, q: np.ndarray, mj_model: mujoco.MjModel) -> np.ndarray:
    """MuJoCo qpos of a Pinocchio configuration, matching joints by name (never by position)."""
    qpos = mj_model.qpos0.copy()
    for joint_id in range(1, pin_model.njoints):
        joint = pin_model.joints[joint_id]
        i, nq = joint.idx_q, joint.nq
        name = FREE_JOINT_NAME if nq == 7 else pin_model.names[joint_id]
        adr = mj_model.jnt_qposadr[mj_model.joint(name).id]
        if nq == 7:  # Pinocchio [x y z qx qy qz qw] -> MuJoCo [x y z qw qx qy qz]
            qpos[adr : adr + 7] = [*q[i : i + 3], q[i + 6], *q[i + 3 : i + 6]]
        elif nq == 2:
            qpos[adr] = np.arctan2(q[i + 1], q[i])
        else:
            qpos[adr] = q[i]
    return qpos


def body_frames(pin_model: pin.Model) -> dict[str, int]:
    """Pinocchio frame id of every URDF link."""
    return {frame.name: fid for fid, frame in enumerate(pin_model.frames) if frame.type == pin.FrameType.BODY}


def set_arm(mj_model: mujoco.MjModel, qpos: np.ndarray, joints: tuple[str, ...], values: np.ndarray) -> None:
    for name, value in zip(joints, values, strict=True):
        qpos[mj_model.jnt_qposadr[mj_model.joint(name).id]] = value


def point_in_world(mj_model: mujoco.MjModel, qpos: np.ndarray, body: str, point: np.ndarray) -> np.ndarray:
    """Forward kinematics in a fresh MjData, independent of any solver state [m]."""
    data = mujoco.MjData(mj_model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(mj_model, data)
    body_id = mj_model.body(body).id
    return data.xpos[body_id] + data.xmat[body_id].reshape(3, 3) @ point


def arm_limits(mj_model: mujoco.MjModel, joints: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    ranges = np.array([mj_model.jnt_range[mj_model.joint(name).id] for name in joints])
    assert all(mj_model.jnt_limited[mj_model.joint(name).id] for name in joints)
    return ranges[:, 0], ranges[:, 1]


# --- model structure ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name", CASES)
def test_every_pinocchio_joint_and_link_exists_by_name(built: Builder, name: str) -> None:
    case = CASES[name]
    mj_model, _ = built(name)
    pin_model = pinocchio_model(case)
    revolute = [
        pin_model.names[j]
        for j in range(1, pin_model.njoints)
        if "R" in pin_model.joints[j].shortname().removeprefix("JointModel")
    ]
    assert len(revolute) >= 4 and set(case.arm) <= set(revolute)
    hinge = int(mujoco.mjtJoint.mjJNT_HINGE)
    for joint in revolute:
        assert mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, joint) >= 0, joint
        assert int(mj_model.joint(joint).type[0]) == hinge, joint
    # fusestatic="false": links hanging on fixed joints (sensor frames, soles) survive as bodies.
    for link in body_frames(pin_model):
        assert mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, link) >= 0, link

    free = int(mujoco.mjtJoint.mjJNT_FREE)
    free_joints = [j for j in range(mj_model.njnt) if int(mj_model.jnt_type[j]) == free]
    if case.free_base:
        assert [mj_model.joint(j).name for j in free_joints] == [FREE_JOINT_NAME]
        assert mj_model.nv == pin_model.nv
    else:
        assert free_joints == []
        assert mj_model.nq == pin_model.nq


@pytest.mark.parametrize("name", CASES)
def test_forward_kinematics_matches_pinocchio(built: Builder, name: str) -> None:
    case = CASES[name]
    mj_model, _ = built(name)
    pin_model = pinocchio_model(case)
    pin_data = pin_model.createData()
    mj_data = mujoco.MjData(mj_model)
    frames = body_frames(pin_model)
    assert case.wrist in frames
    rng = np.random.default_rng(7)

    wrists = []
    for _ in range(20):
        q = random_configuration(pin_model, rng)
        pin.framesForwardKinematics(pin_model, pin_data, q)
        mj_data.qpos[:] = pinocchio_to_mujoco(pin_model, q, mj_model)
        mujoco.mj_kinematics(mj_model, mj_data)
        for link, fid in frames.items():
            body = mj_model.body(link).id
            placement = pin_data.oMf[fid]
            np.testing.assert_allclose(mj_data.xpos[body], placement.translation, atol=1e-6, err_msg=link)
            np.testing.assert_allclose(mj_data.xmat[body].reshape(3, 3), placement.rotation, atol=1e-6, err_msg=link)
        wrists.append(mj_data.xpos[mj_model.body(case.wrist).id].copy())
    # The configurations really move the wrist, so agreement is not the trivial q = 0 one.
    assert np.ptp(np.array(wrists), axis=0).max() > 0.1


def test_welding_other_joints_keeps_the_arm_kinematics(built: Builder) -> None:
    case = CASES["talos"]
    full, _ = built("talos")
    arm_only = build_mujoco_model(
        ROBOTS / case.urdf, [SHARE], free_base=False, collision_meshes=False, keep_joints=case.arm
    )
    assert arm_only.nv == 4 and arm_only.neq == 0
    assert arm_only.nbody == full.nbody
    rng = np.random.default_rng(3)
    lower, upper = arm_limits(full, case.arm)
    for _ in range(10):
        values = rng.uniform(lower, upper)
        q_full, q_arm = full.qpos0.copy(), arm_only.qpos0.copy()
        set_arm(full, q_full, case.arm, values)
        set_arm(arm_only, q_arm, case.arm, values)
        np.testing.assert_allclose(
            point_in_world(arm_only, q_arm, case.wrist, WRIST_POINT),
            point_in_world(full, q_full, case.wrist, WRIST_POINT),
            atol=1e-12,
        )
    with pytest.raises(MujocoModelError, match="no_such_joint"):
        build_mujoco_model(ROBOTS / case.urdf, [SHARE], free_base=False, keep_joints=["no_such_joint"])


def test_sites_are_placed_in_their_body(built: Builder) -> None:
    case = CASES["g1"]
    model = build_mujoco_model(
        ROBOTS / case.urdf,
        [SHARE],
        free_base=True,
        collision_meshes=False,
        sites=[("wrist_target", case.wrist, WRIST_POINT)],
    )
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    set_arm(model, data.qpos, case.arm, np.array([0.3, 0.4, -0.2, 0.9]))
    mujoco.mj_kinematics(model, data)
    expected = point_in_world(model, data.qpos, case.wrist, WRIST_POINT)
    np.testing.assert_allclose(data.site_xpos[model.site("wrist_target").id], expected, atol=1e-12)
    assert np.linalg.norm(expected - data.xpos[model.body(case.wrist).id]) > 0.03
    with pytest.raises(MujocoModelError, match="nowhere_link"):
        build_mujoco_model(ROBOTS / case.urdf, [SHARE], free_base=True, sites=[("s", "nowhere_link", [0, 0, 0])])


# --- meshes and inertias -----------------------------------------------------------------------------


def test_collada_meshes_are_converted_once(built: Builder, mesh_cache: Path) -> None:
    mj_model, report = built("romeo")
    assert report.converted_meshes and all(path.suffix == ".dae" for path in report.converted_meshes)
    assert mj_model.nmesh > 0
    converted = sorted(mesh_cache.glob("*.stl"))
    assert converted and not list(mesh_cache.glob("*.tmp"))
    stamps = {path: path.stat().st_mtime_ns for path in converted}
    build_mujoco_model(ROBOTS / CASES["romeo"].urdf, [SHARE], free_base=True, cache_dir=mesh_cache)
    # The second build reads the cache: no file was rewritten or added.
    assert {path: path.stat().st_mtime_ns for path in sorted(mesh_cache.glob("*.stl"))} == stamps


def write_urdf(path: Path, links: str, joints: str = "") -> Path:
    path.write_text(f'<robot name="t">{links}{joints}</robot>')
    return path


INERTIAL = '<inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>'


def revolute(name: str, parent: str, child: str, z: float = 0.1) -> str:
    return (
        f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0 0 {z}"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
    )


def test_ascii_stl_is_converted_with_its_mirroring_scale(tmp_path: Path) -> None:
    box = trimesh.creation.box(extents=(0.1, 0.2, 0.3))
    box.apply_translation([0.1, 0.2, 0.3])  # off-centre, so a lost reflection shows in the centroid
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "box.stl").write_text(box.export(file_type="stl_ascii"))
    urdf = write_urdf(
        tmp_path / "r.urdf",
        f'<link name="base">{INERTIAL}<collision><geometry>'
        '<mesh filename="meshes/box.stl" scale="2 -1 0.5"/></geometry></collision></link>',
    )
    model, report = build_mujoco_model_with_report(urdf, [], free_base=True, cache_dir=tmp_path / "cache")
    assert report.converted_meshes == [(tmp_path / "meshes" / "box.stl").resolve()]
    (stl,) = (tmp_path / "cache").glob("*.stl")
    assert not stl.read_bytes().startswith(b"solid")  # binary, which MuJoCo can read
    mesh = trimesh.load(str(stl), force="mesh")
    assert isinstance(mesh, trimesh.Trimesh)
    np.testing.assert_allclose(np.sort(mesh.extents), [0.15, 0.2, 0.2], atol=1e-7)
    assert mesh.volume == pytest.approx(0.006, rel=1e-6)  # positive: winding fixed after mirroring
    np.testing.assert_allclose(mesh.center_mass, [0.2, -0.2, 0.15], atol=1e-7)
    assert model.nmesh == 1 and model.ngeom == 1


def test_binary_stl_starting_with_solid_is_passed_through(tmp_path: Path) -> None:
    data = bytearray(trimesh.creation.box().export(file_type="stl"))
    data[:5] = b"solid"  # legal in a binary header, and common
    (tmp_path / "box.stl").write_bytes(bytes(data))
    urdf = write_urdf(
        tmp_path / "r.urdf",
        f'<link name="base">{INERTIAL}<collision><geometry><mesh filename="box.stl"/></geometry></collision></link>',
    )
    model, report = build_mujoco_model_with_report(urdf, [], free_base=False, cache_dir=tmp_path / "cache")
    assert report.converted_meshes == [] and model.nmesh == 1
    assert not (tmp_path / "cache").exists()


def test_degenerate_inertias_are_repaired(tmp_path: Path) -> None:
    links = (
        f'<link name="base">{INERTIAL}</link>'
        '<link name="no_inertial"/>'
        '<link name="bad_triangle"><inertial><mass value="2"/>'
        '<inertia ixx="0.01" iyy="0.01" izz="0.05" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        '<link name="negative_mass"><inertial><mass value="-1"/>'
        '<inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        '<link name="frame"><inertial><mass value="0"/>'
        '<inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        '<link name="sensor"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>'
    )
    joints = (
        revolute("j1", "base", "no_inertial")
        + revolute("j2", "no_inertial", "bad_triangle")
        + revolute("j3", "bad_triangle", "negative_mass")
        + '<joint name="fixed" type="fixed"><parent link="negative_mass"/><child link="frame"/></joint>'
        + '<joint name="fixed_sensor" type="fixed"><parent link="frame"/><child link="sensor"/></joint>'
    )
    urdf = write_urdf(tmp_path / "r.urdf", links, joints)
    model, report = build_mujoco_model_with_report(urdf, [], free_base=False)
    repaired = {entry.split(":")[0] for entry in report.repaired_inertias}
    assert repaired == {"no_inertial", "bad_triangle", "negative_mass"}  # the welded frame is fine as is
    assert model.body("no_inertial").mass[0] == pytest.approx(REPAIRED_MASS)
    np.testing.assert_allclose(model.body("no_inertial").inertia, REPAIRED_INERTIA)
    assert model.body("bad_triangle").mass[0] == pytest.approx(2.0)  # a valid mass is kept
    # the largest moment and the axes are kept, the two smaller moments raised just enough (with 1e-5 C)
    np.testing.assert_allclose(np.sort(model.body("bad_triangle").inertia), [0.02500025, 0.02500025, 0.05])
    assert model.body("negative_mass").mass[0] == pytest.approx(REPAIRED_MASS)
    np.testing.assert_allclose(model.body("negative_mass").inertia, 0.1)  # a valid tensor is kept
    # a welded link without <inertial> is massless, as in Pinocchio (not 1 kg inferred from its box)
    assert report.zero_inertials == ["sensor"] and model.body("sensor").mass[0] == 0.0


def test_human_virtual_links_get_a_hundredth_of_the_upper_arm(built: Builder) -> None:
    """Both intermediate links of the shoulder carry the upper arm (1.8 kg, smallest moment 0.00268 kg m^2
    about its long axis in example-robot-data's human.urdf): each gets 1 % of it."""
    model, report = built("human")
    repaired = {entry.split(":")[0] for entry in report.repaired_inertias}
    assert {"left_upperarm_virtual", "left_upperarm_virtual_2"} <= repaired
    upperarm = model.body("left_upperarm")
    assert upperarm.mass[0] == pytest.approx(1.8)  # real links keep their mass
    for name in ("left_upperarm_virtual", "left_upperarm_virtual_2"):
        assert model.body(name).mass[0] == pytest.approx(CARRIED_SHARE * 1.8)
        np.testing.assert_allclose(model.body(name).inertia, CARRIED_SHARE * upperarm.inertia.min(), rtol=1e-9)


# --- errors ------------------------------------------------------------------------------------------


def test_missing_urdf_raises_with_its_path(tmp_path: Path) -> None:
    missing = tmp_path / "nowhere" / "robot.urdf"
    with pytest.raises(MujocoModelError, match="not found") as info:
        build_mujoco_model(missing, [SHARE], free_base=True)
    assert str(missing) in str(info.value)


@pytest.mark.parametrize(
    "uri", ["package://example-robot-data/robots/talos_data/meshes/no_such.stl", "meshes/no_such.dae"]
)
def test_missing_mesh_raises_with_the_mesh_and_urdf(tmp_path: Path, uri: str) -> None:
    urdf = write_urdf(
        tmp_path / "r.urdf",
        f'<link name="base">{INERTIAL}<visual><geometry><mesh filename="{uri}"/></geometry></visual></link>',
    )
    for collision_meshes in (True, False):
        with pytest.raises(MujocoModelError) as info:
            build_mujoco_model(urdf, [SHARE], free_base=True, collision_meshes=collision_meshes)
        assert uri in str(info.value) and str(urdf) in str(info.value)


def test_malformed_urdf_raises_with_its_path(tmp_path: Path) -> None:
    broken = tmp_path / "broken.urdf"
    broken.write_text('<robot name="r"><link name="a"></robot>')
    with pytest.raises(MujocoModelError, match="malformed") as info:
        build_mujoco_model(broken, [], free_base=False)
    assert str(broken) in str(info.value)
    two_roots = write_urdf(tmp_path / "two.urdf", f'<link name="a">{INERTIAL}</link><link name="b">{INERTIAL}</link>')
    with pytest.raises(MujocoModelError, match="one root link"):
        build_mujoco_model(two_roots, [], free_base=False)


# --- mink point IK -----------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_mink_reaches_reachable_targets_from_zero(built: Builder, name: str) -> None:
    case = CASES[name]
    model, _ = built(name)
    # Freeze the rest of the robot in a non-trivial pose: a solver moving a non-arm DOF would place
    # the hand correctly in its own state but miss it in the independent check below.
    rng = np.random.default_rng(11)
    q_rest = model.qpos0.copy()
    base = model.jnt_qposadr[model.joint(FREE_JOINT_NAME).id]
    quat = rng.normal(size=4)
    q_rest[base : base + 7] = [0.3, -0.2, 0.9, *(quat / np.linalg.norm(quat))]
    # A frozen joint outside its range must not make the QP infeasible (only arm limits apply).
    knee = {"talos": "leg_left_4_joint", "g1": "left_knee_joint"}[name]
    q_rest[model.jnt_qposadr[model.joint(knee).id]] = model.jnt_range[model.joint(knee).id][0] - 0.3
    ik = MinkPointIK(model, case.arm, case.wrist, WRIST_POINT, q_rest=q_rest)
    lower, upper = arm_limits(model, case.arm)
    for _ in range(8):
        q_true = rng.uniform(lower, upper)
        q = q_rest.copy()
        set_arm(model, q, case.arm, q_true)
        target = point_in_world(model, q, case.wrist, WRIST_POINT)

        q_arm, iterations, error = ik.solve(target, np.zeros(4), tol=1e-6)

        assert error <= 1e-6 and 0 < iterations <= 200
        assert np.all(q_arm >= lower - 1e-9) and np.all(q_arm <= upper + 1e-9)
        set_arm(model, q, case.arm, q_arm)
        assert np.linalg.norm(point_in_world(model, q, case.wrist, WRIST_POINT) - target) <= 1e-6


def test_mink_elbow_target_keeps_the_swivel(built: Builder) -> None:
    case = CASES["talos"]
    model, _ = built("talos")
    ik = MinkPointIK(model, case.arm, case.wrist, WRIST_POINT, elbow_body_name=case.elbow)
    q_true = np.array([-0.4, 1.2, 0.8, -1.3])
    q = model.qpos0.copy()
    set_arm(model, q, case.arm, q_true)
    hand = point_in_world(model, q, case.wrist, WRIST_POINT)
    elbow = point_in_world(model, q, case.elbow, np.zeros(3))
    start = q_true + np.array([0.25, -0.2, 0.3, 0.2])

    # Without the elbow task the 1-DOF swivel is free, so the solver keeps a different elbow.
    q_free, _, error = ik.solve(hand, start)
    set_arm(model, q, case.arm, q_free)
    assert error <= 1e-6 and np.linalg.norm(point_in_world(model, q, case.elbow, np.zeros(3)) - elbow) > 0.01

    q_arm, _, error = ik.solve(hand, start, p_world_elbow=elbow)
    set_arm(model, q, case.arm, q_arm)
    assert error <= 1e-6
    assert np.linalg.norm(point_in_world(model, q, case.elbow, np.zeros(3)) - elbow) < 1e-4
    np.testing.assert_allclose(q_arm, q_true, atol=1e-3)

    # An elbow target 2 cm off the reachable circle still lets the hand converge, elbow nearby.
    q_arm, _, error = ik.solve(hand, start, p_world_elbow=elbow + np.array([0.0, 0.02, 0.0]))
    set_arm(model, q, case.arm, q_arm)
    assert error <= 1e-6
    assert np.linalg.norm(point_in_world(model, q, case.elbow, np.zeros(3)) - elbow) < 0.03


def test_mink_reports_an_unreachable_target(built: Builder) -> None:
    case = CASES["g1"]
    model, _ = built("g1")
    ik = MinkPointIK(model, case.arm, case.wrist, WRIST_POINT)
    q_arm, iterations, error = ik.solve(np.array([5.0, 5.0, 5.0]), np.zeros(4), max_iters=40)
    lower, upper = arm_limits(model, case.arm)
    assert iterations == 40 and error > 4.0
    assert np.all(q_arm >= lower - 1e-9) and np.all(q_arm <= upper + 1e-9)
    with pytest.raises(ValueError, match="no_such_joint"):
        MinkPointIK(model, ["no_such_joint"], case.wrist, WRIST_POINT)
    with pytest.raises(ValueError, match="not a hinge"):
        MinkPointIK(model, [FREE_JOINT_NAME], case.wrist, WRIST_POINT)


def test_mink_baseline_timer(built: Builder) -> None:
    spec = importlib.util.spec_from_file_location("_mink_baseline", BENCH_BASELINE)
    assert spec is not None and spec.loader is not None
    baseline = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(baseline)
    case = CASES["g1"]
    model, _ = built("g1")
    lower, upper = arm_limits(model, case.arm)
    rng = np.random.default_rng(5)
    targets = []
    for _ in range(5):
        q = model.qpos0.copy()
        set_arm(model, q, case.arm, rng.uniform(lower, upper))
        targets.append(point_in_world(model, q, case.wrist, WRIST_POINT))
    targets.append(np.array([5.0, 5.0, 5.0]))  # unreachable: one failure
    result = baseline.time_mink(model, case.arm, case.wrist, WRIST_POINT, np.array(targets), np.zeros(4))
    assert result["n"] == 6 and result["failures"] == 1
    assert result["us_per_solve"] == pytest.approx(1e6 / result["solves_per_s"])
    assert result["mean_iterations"] > 200 / 6  # the unreachable target used the whole budget
