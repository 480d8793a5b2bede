"""The one URDF preparation path (kinretarget.urdf): what PyBullet and MuJoCo are given is the robot Pinocchio reads.

Every bundled robot is prepared for both simulators and compared with Pinocchio's model of its own URDF:
names, joint placements, limits, masses and inertias agree to 1e-9, except on the links the inertia rule
repairs (and there only by the size of the repair). No mocks: real URDFs, real meshes, real simulators.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest
from lxml import etree

import kinretarget as kr
from kinretarget.errors import RobotModelError
from kinretarget.mujoco_model import MujocoModelError, build_mujoco_model, build_mujoco_model_with_report
from kinretarget.robots import Robot, list_robots
from kinretarget.sim import model as sim_model
from kinretarget.sim.model import PreparedUrdf, prepare_urdf
from kinretarget.urdf.document import UrdfDocument
from kinretarget.urdf.inertia import (
    REPAIRED_INERTIA,
    REPAIRED_MASS,
    TRIANGLE_MARGIN,
    carried_inertials,
    inertial_defect,
    repair_inertial,
)
from kinretarget.urdf.meshes import is_binary_stl

ROBOTS = list_robots()
ATOL = 1e-9


def _repair_bound(repaired: list[tuple[float, float]], reach: float = 1.0) -> float:
    """The most the repair of links within ``reach`` [m] of their joint changes an entry of its 6x6 spatial
    inertia, given each repaired link's ``(mass [kg], largest principal moment [kg m^2])`` as simulated."""
    return sum(mass * (1.0 + reach) ** 2 + 3 * moment for mass, moment in repaired) + ATOL


def _urdf_mass_properties(path: Path) -> dict[str, tuple[float, float]]:
    """``{link: (mass, largest principal moment)}`` of every link with an ``<inertial>`` in a URDF file."""
    out = {}
    for link in etree.parse(str(path)).getroot().iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        i = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
        tensor = np.array(
            [[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]], [i["ixz"], i["iyz"], i["izz"]]]
        )
        out[link.get("name")] = (float(inertial.find("mass").get("value")), float(np.linalg.eigvalsh(tensor)[-1]))
    return out


@pytest.fixture(scope="module")
def prepared(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], tuple[Robot, PreparedUrdf]]:
    """Each robot's PyBullet URDF, with visuals (so every mesh is rewritten), prepared once in a fresh cache."""
    cache = tmp_path_factory.mktemp("pybullet")
    done: dict[str, tuple[Robot, PreparedUrdf]] = {}

    def get(name: str) -> tuple[Robot, PreparedUrdf]:
        if name not in done:
            robot = kr.load_robot(name)
            done[name] = (
                robot,
                prepare_urdf(
                    robot.urdf_path,
                    list(robot.package_dirs),
                    robot_name=name,
                    free_base=robot.spec.base == "free",
                    repair_inertia=True,
                    visuals=True,
                    cache_dir=cache,
                    turn_y_up=robot.turns_y_up,
                ),
            )
        return done[name]

    return get


def _pinocchio(path: Path, free_base: bool) -> pin.Model:
    return (
        pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer()) if free_base else pin.buildModelFromUrdf(str(path))
    )


def _repaired_per_joint(
    model: pin.Model, repaired: tuple[str, ...] | list[str], simulated: Callable[[str], tuple[float, float]]
) -> dict[int, list[tuple[float, float]]]:
    """The repaired links each joint of ``model`` carries: their ``simulated(link)`` mass and largest moment."""
    names = [entry.split(":")[0] for entry in repaired]
    per_joint: dict[int, list[tuple[float, float]]] = {}
    for name in names:
        joint = model.frames[model.getFrameId(name, pin.FrameType.BODY)].parentJoint
        per_joint.setdefault(joint, []).append(simulated(name))
    return per_joint


@pytest.mark.parametrize("name", ROBOTS)
def test_the_pybullet_urdf_is_the_robot_pinocchio_reads(prepared: Callable, name: str) -> None:
    robot, prep = prepared(name)
    free = robot.spec.base == "free"
    ours, theirs = _pinocchio(prep.path, free), _pinocchio(robot.urdf_path, free)
    assert list(ours.names) == list(theirs.names)
    assert [(f.name, f.type, f.parentJoint) for f in ours.frames] == [
        (f.name, f.type, f.parentJoint) for f in theirs.frames
    ]
    for j in range(ours.njoints):
        assert ours.joints[j].shortname() == theirs.joints[j].shortname(), ours.names[j]
        np.testing.assert_allclose(
            ours.jointPlacements[j].homogeneous, theirs.jointPlacements[j].homogeneous, atol=ATOL
        )
    for a, b in zip(ours.frames, theirs.frames, strict=True):
        np.testing.assert_allclose(a.placement.homogeneous, b.placement.homogeneous, atol=ATOL, err_msg=a.name)
    for limit in ("lowerPositionLimit", "upperPositionLimit", "velocityLimit", "effortLimit"):
        np.testing.assert_allclose(getattr(ours, limit), getattr(theirs, limit), atol=ATOL, err_msg=limit)
    repaired = _repaired_per_joint(theirs, prep.repaired_inertias, _urdf_mass_properties(prep.path).__getitem__)
    for j in range(ours.njoints):
        atol = _repair_bound(repaired[j]) if j in repaired else ATOL
        np.testing.assert_allclose(
            ours.inertias[j].matrix(), theirs.inertias[j].matrix(), atol=atol, err_msg=ours.names[j]
        )


@pytest.mark.parametrize("name", ROBOTS)
def test_every_mesh_of_the_pybullet_urdf_is_a_binary_stl_or_obj(prepared: Callable, name: str) -> None:
    source, prep = prepared(name)
    robot = etree.parse(str(prep.path)).getroot()
    meshes = list(robot.iter("mesh"))
    # with visuals kept, every mesh of the robot's own URDF is there, rewritten (none dropped)
    assert len(meshes) == len(list(etree.parse(str(source.urdf_path)).getroot().iter("mesh")))
    for mesh in meshes:
        path = Path(mesh.get("filename", ""))
        assert path.is_absolute() and path.is_file(), path
        assert path.suffix.lower() == ".obj" or is_binary_stl(path), path
    assert "package://" not in prep.path.read_text(encoding="utf-8")


@pytest.mark.parametrize("name", ROBOTS)
def test_the_mujoco_model_is_the_robot_pinocchio_reads(name: str) -> None:
    robot = kr.load_robot(name)
    free = robot.spec.base == "free"
    mj, report = build_mujoco_model_with_report(
        robot.urdf_path, robot.package_dirs, free_base=free, collision_meshes=False
    )
    model = _pinocchio(robot.urdf_path, free)
    data = model.createData()
    q = pin.neutral(model)
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    mj_data = mujoco.MjData(mj)
    mujoco.mj_kinematics(mj, mj_data)
    mujoco.mj_comPos(mj, mj_data)

    bodies: dict[int, list[int]] = {}  # Pinocchio joint -> the MuJoCo bodies of the links it carries
    for fid, frame in enumerate(model.frames):
        if frame.type != pin.FrameType.BODY:
            continue
        body = mj.body(frame.name).id
        bodies.setdefault(frame.parentJoint, []).append(body)
        np.testing.assert_allclose(mj_data.xpos[body], data.oMf[fid].translation, atol=ATOL, err_msg=frame.name)
        np.testing.assert_allclose(mj_data.xmat[body].reshape(3, 3), data.oMf[fid].rotation, atol=ATOL)
    repaired = _repaired_per_joint(
        model, report.repaired_inertias, lambda name: (float(mj.body(name).mass[0]), float(mj.body(name).inertia.max()))
    )
    for j in range(1, model.njoints):
        if model.names[j] != "root_joint":
            joint = mj.joint(model.names[j])
            if model.joints[j].nq == 1 and mj.jnt_limited[joint.id]:
                i = model.joints[j].idx_q
                limits = [model.lowerPositionLimit[i], model.upperPositionLimit[i]]
                np.testing.assert_allclose(mj.jnt_range[joint.id], limits, atol=ATOL, err_msg=model.names[j])
        # the spatial inertia of the links joint j carries, in the world frame at the neutral posture
        total = np.zeros((6, 6))
        for b in bodies[j]:
            R = mj_data.ximat[b].reshape(3, 3)
            inertia = pin.Inertia(mj.body_mass[b], mj_data.xipos[b], R @ np.diag(mj.body_inertia[b]) @ R.T)
            total += inertia.matrix()
        expected = data.oMi[j].act(model.inertias[j]).matrix()
        atol = _repair_bound(repaired[j]) if j in repaired else ATOL
        np.testing.assert_allclose(total, expected, atol=atol, rtol=1e-9, err_msg=model.names[j])


# --- what yourdfpy does not write is carried over ---------------------------------------------------

TOY = """<?xml version="1.0"?>
<robot name="toy">
  <material name="blue"><color rgba="0 0 0.8 1"/></material>
  <link name="base">
    <inertial><origin xyz="0 0 0.1" rpy="3.14159 1.5707963 0.2"/><mass value="1"/>
      <inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.1 0.2 0.3"/></geometry>
      <material name="blue"/></visual>
    <collision name="hull" concave="yes"><geometry><box size="0.1 0.2 0.3"/></geometry></collision>
    <contact><lateral_friction value="0.8"/></contact>
  </link>
  <link name="a">
    <inertial><mass value="0.5"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="b">
    <inertial><mass value="0.5"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="ja" type="revolute" dont_collapse="true"><parent link="base"/><child link="a"/>
    <origin xyz="0.1 0 0" rpy="0 1.5707963267948966 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="2" velocity="3"/><dynamics damping="0.1" friction="0.2"/>
    <safety_controller soft_lower_limit="-0.9" soft_upper_limit="0.9" k_position="10" k_velocity="1"/></joint>
  <joint name="jb" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="2" velocity="3"/><mimic joint="ja" multiplier="-1" offset="0.1"/></joint>
  <transmission name="t"><type>transmission_interface/SimpleTransmission</type>
    <joint name="ja"><hardwareInterface>EffortJointInterface</hardwareInterface></joint></transmission>
  <gazebo reference="a"><mu1>0.9</mu1></gazebo>
  <mujoco><compiler meshdir="meshes"/></mujoco>
</robot>
"""


def test_what_yourdfpy_does_not_write_is_carried_over(tmp_path: Path) -> None:
    urdf = tmp_path / "toy.urdf"
    urdf.write_text(TOY, encoding="utf-8")
    written = UrdfDocument.load(urdf).write_xml()
    for path in (
        "gazebo/mu1",
        "transmission/joint/hardwareInterface",
        "mujoco/compiler",
        "link/contact/lateral_friction",
    ):
        assert written.find(path) is not None, path
    mimic = written.find("joint[@name='jb']/mimic")
    assert mimic is not None and dict(mimic.attrib) == {"joint": "ja", "multiplier": "-1", "offset": "0.1"}
    assert written.find("joint[@name='ja']/safety_controller") is not None
    assert written.find("joint[@name='ja']").get("dont_collapse") == "true"
    assert written.find("link[@name='base']/collision").attrib == {"name": "hull", "concave": "yes"}
    assert written.find("material[@name='blue']/color").get("rgba") == "0.0 0.0 0.8 1.0"
    assert written.find("link/visual/material").get("name") == "blue"
    # origins keep the file's numbers (yourdfpy's Euler decomposition would rewrite this one)
    assert written.find("link/inertial/origin").attrib == {"xyz": "0 0 0.1", "rpy": "3.14159 1.5707963 0.2"}
    assert written.find("joint[@name='ja']/origin").get("rpy") == "0 1.5707963267948966 0"
    # MuJoCo reads the carried <mimic> (an equality constraint); the file's <mujoco> block is replaced
    model = build_mujoco_model(urdf, [], free_base=False)
    assert model.neq == 1 and model.eq_type[0] == mujoco.mjtEq.mjEQ_JOINT


def test_a_file_yourdfpy_cannot_read_is_refused_with_its_path(tmp_path: Path) -> None:
    urdf = tmp_path / "no_parent.urdf"
    urdf.write_text(
        '<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="fixed"><child link="b"/></joint></robot>'
    )
    with pytest.raises(MujocoModelError, match="malformed URDF") as info:
        build_mujoco_model(urdf, [], free_base=False)
    assert str(urdf) in str(info.value)
    with pytest.raises(RobotModelError, match="malformed URDF"):
        prepare_urdf(urdf, [], robot_name="r", free_base=False, cache_dir=tmp_path / "c")


# --- the one inertia rule ---------------------------------------------------------------------------


def _link(mass: float | None, tensor: np.ndarray | None) -> object:
    import yourdfpy

    inertial = None if mass is None and tensor is None else yourdfpy.Inertial(mass=mass, inertia=tensor)
    return yourdfpy.Link(name="l", inertial=inertial)


def _rotated(moments: tuple[float, float, float], seed: int = 0) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q @ np.diag(moments) @ q.T


@pytest.mark.parametrize(
    ("mass", "tensor", "moving", "defect"),
    [
        (1.0, np.diag([0.1, 0.1, 0.1]), True, None),
        (None, None, True, "no <inertial>"),
        (None, None, False, None),
        (1e-10, np.diag([0.1, 0.1, 0.1]), True, "mass"),
        (0.0, np.zeros((3, 3)), False, None),  # a sensor frame
        (2.0, np.zeros((3, 3)), False, None),
        (0.0, np.zeros((3, 3)), True, "not positive definite"),
        (1.0, np.diag([0.0, 1e-3, 1e-3]), False, "not positive definite"),  # MuJoCo refuses it, even welded
        (-1.0, np.diag([0.1, 0.1, 0.1]), False, "mass"),
        (1.0, np.diag([0.01, 0.004, 0.004]), True, "triangle"),
        (1.0, _rotated((1.0, 2.0, 3.0)), True, "triangle"),  # a flat plate, A + B = C: rounding would decide
        (1.0, _rotated((1.0, 2.0, 3.0 * (1 - 1e-10))), True, None),  # romeo's arms have a slack of 2e-10
        (1.0, np.diag([0.1, np.nan, 0.1]), True, "not finite"),
    ],
)
def test_the_inertia_rule(mass: float | None, tensor: np.ndarray | None, moving: bool, defect: str | None) -> None:
    link = _link(mass, tensor)
    found = inertial_defect(link, moving=moving)
    assert (found is None) if defect is None else (found is not None and defect in found), found
    repair_inertial(link, moving=moving)
    assert inertial_defect(link, moving=moving) is None
    if defect is None:
        return
    inertial = link.inertial
    if defect in ("no <inertial>", "not positive definite", "not finite"):
        np.testing.assert_allclose(inertial.inertia, np.eye(3) * REPAIRED_INERTIA)
    if defect == "triangle":  # the largest moment kept, the two others raised by as much, just enough
        (a, b, c), (a0, b0, c0) = np.linalg.eigvalsh(inertial.inertia), np.linalg.eigvalsh(tensor)
        np.testing.assert_allclose([c, b - b0, a + b], [c0, a - a0, c0 * (1 + 1e-5)], rtol=1e-9)
    if defect == "mass":
        assert inertial.mass == (REPAIRED_MASS if moving else 0.0)
        np.testing.assert_allclose(inertial.inertia, tensor)


def test_a_massless_link_gets_a_hundredth_of_the_nearest_sound_link_it_carries() -> None:
    """A three-axis joint's two virtual links (no <inertial>) carry an arm through each other; a massless
    finger tip carries nothing, so it gets the floor values."""
    import yourdfpy

    def joint(name: str, parent: str, child: str) -> yourdfpy.Joint:
        return yourdfpy.Joint(name=name, type="revolute", parent=parent, child=child, axis=np.array([0, 0, 1.0]))

    arm = yourdfpy.Inertial(mass=2.0, inertia=np.diag([0.004, 0.02, 0.021]))
    light = yourdfpy.Inertial(mass=0.5, inertia=np.diag([0.001, 0.001, 0.001]))
    links = [yourdfpy.Link(name=n) for n in ("base", "v1", "v2", "tip")]
    links += [yourdfpy.Link(name="arm", inertial=arm), yourdfpy.Link(name="side", inertial=light)]
    joints = [joint("j1", "base", "v1"), joint("j2", "v1", "v2"), joint("j3", "v2", "arm"), joint("j4", "v1", "side")]
    joints.append(joint("j5", "arm", "tip"))
    robot = yourdfpy.Robot(name="r", links=links, joints=joints)
    moving = {"v1", "v2", "arm", "side", "tip"}
    carried = carried_inertials(robot, {"v1", "v2", "tip"}, moving)
    assert carried["v2"] is arm  # the nearest sound link
    assert carried["v1"] is light  # nearer than the arm (one joint against two)
    assert "tip" not in carried
    by_name = {link.name: link for link in robot.links}
    for name in ("v1", "v2", "tip"):
        repair_inertial(by_name[name], moving=True, carried=carried.get(name))
        assert inertial_defect(by_name[name], moving=True) is None
    expected = {"v1": (0.005, 1e-5), "v2": (0.02, 4e-5), "tip": (REPAIRED_MASS, REPAIRED_INERTIA)}
    for name, (mass, moment) in expected.items():
        assert by_name[name].inertial.mass == pytest.approx(mass, rel=1e-12)
        np.testing.assert_allclose(by_name[name].inertial.inertia, np.eye(3) * moment, rtol=1e-12)


def test_the_flat_plate_is_on_the_boundary_of_both_simulators(tmp_path: Path) -> None:
    """The margin of the rule is needed: exactly on the boundary, each simulator's rounding decides."""
    assert TRIANGLE_MARGIN < 1e-10  # romeo's two arm links (slack 2e-10) pass
    plate = _rotated((1e-3, 2e-3, 3e-3), seed=3)
    a, b, c = np.linalg.eigvalsh(plate)
    flagged = inertial_defect(_link(1.0, plate)) is not None
    assert flagged == (a + b < (1 + TRIANGLE_MARGIN) * c)
    link = _link(1.0, _rotated((1e-3, 2e-3, 3e-3 * (1 + 1e-6)), seed=3))
    assert "triangle" in (inertial_defect(link) or "")
    repair_inertial(link, moving=True)
    values = dict(
        zip(("ixx", "ixy", "ixz", "iyy", "iyz", "izz"), link.inertial.inertia[np.triu_indices(3)], strict=True)
    )
    inertia = " ".join(f'{k}="{float(v)!r}"' for k, v in values.items())
    urdf = tmp_path / "plate.urdf"
    urdf.write_text(
        '<robot name="p"><link name="base"><inertial><mass value="1"/>'
        '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        f'<link name="plate"><inertial><mass value="1"/><inertia {inertia}/></inertial></link>'
        '<joint name="j" type="revolute"><parent link="base"/><child link="plate"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    assert build_mujoco_model(urdf, [], free_base=False).body("plate").mass[0] == 1.0  # compiles
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(urdf), flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        assert min(pb.getDynamicsInfo(body, 0, physicsClientId=client)[2]) > 1e-4  # not zeroed
    finally:
        pb.disconnect(client)


# --- the cache of rewritten URDFs -------------------------------------------------------------------


def test_a_changed_rewrite_does_not_reuse_the_cached_urdf(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    urdf = tmp_path / "toy.urdf"
    urdf.write_text(TOY, encoding="utf-8")
    first = prepare_urdf(urdf, [], robot_name="toy", free_base=False, cache_dir=tmp_path / "c")
    assert prepare_urdf(urdf, [], robot_name="toy", free_base=False, cache_dir=tmp_path / "c").path == first.path
    # a new format version: a new file, the old one is not read
    monkeypatch.setattr(sim_model, "_FORMAT_VERSION", "test")
    versioned = prepare_urdf(urdf, [], robot_name="toy", free_base=False, cache_dir=tmp_path / "c")
    assert versioned.path != first.path
    monkeypatch.undo()
    # a rewriter whose output changed without a version bump: the name hashes the XML, so a new file too
    to_bytes = UrdfDocument.to_bytes
    monkeypatch.setattr(UrdfDocument, "to_bytes", lambda self: to_bytes(self) + b"<!-- changed -->\n")
    changed = prepare_urdf(urdf, [], robot_name="toy", free_base=False, cache_dir=tmp_path / "c")
    assert changed.path not in (first.path, versioned.path)
    assert changed.path.read_bytes().endswith(b"<!-- changed -->\n")
    assert not first.path.read_bytes().endswith(b"<!-- changed -->\n")
