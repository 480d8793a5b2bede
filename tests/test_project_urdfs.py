"""Checks on the two URDFs the project ships, ``robots/hoap.urdf`` and ``robots/cog.urdf``.

Both files are loaded with yourdfpy and with Pinocchio (no mocks). The tests pin down what the rest
of kinretarget relies on: joint and link names, primitive collision shapes, physical mass
properties, the arm geometry the analytic elbow-circle IK assumes (three shoulder axes meeting in
one point, elbow axis l1 from it, wrist point l2 further), left/right mirror symmetry, limits, and
that ``robots/make_urdfs.py`` regenerates the committed files byte for byte.
"""

from __future__ import annotations

import itertools
import subprocess
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

ROBOTS_DIR = Path(__file__).resolve().parents[1] / "robots"
SCRIPT = ROBOTS_DIR / "make_urdfs.py"
MIRROR = np.diag([1.0, -1.0, 1.0])  # the reflection y -> -y
SIDES = ("left", "right")
AXES = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}


@dataclass(frozen=True)
class Expected:
    """What a shipped robot must look like.

    Attributes:
        name: file stem.
        free_base: True if kinretarget adds a free-flyer root joint.
        joints: every revolute joint, name -> axis in its own frame.
        arm_joints: per side, the three shoulder rotations and the elbow (the IK's four joints).
        wrist_frame: per-side name pattern of the wrist frame (``{side}`` replaced).
        l1: shoulder centre -> elbow centre [m].
        l2: elbow centre -> wrist point [m].
        shoulder_y: |y| of the shoulder centres at the neutral posture [m].
        links: link names that must exist (``{side}`` is expanded to both sides).
    """

    name: str
    free_base: bool
    joints: dict[str, str]
    arm_joints: tuple[str, str, str, str]
    wrist_frame: str
    l1: float
    l2: float
    shoulder_y: float
    links: tuple[str, ...]


def _sided(per_side: dict[str, str]) -> dict[str, str]:
    return {f"{side}_{name}": axis for side in SIDES for name, axis in per_side.items()}


HOAP = Expected(
    name="hoap",
    free_base=True,
    joints=_sided(
        {
            "hip_yaw": "z",
            "hip_roll": "x",
            "hip_pitch": "y",
            "knee_pitch": "y",
            "ankle_pitch": "y",
            "ankle_roll": "x",
            "shoulder_pitch": "y",
            "shoulder_roll": "x",
            "upper_arm_roll": "z",
            "elbow_pitch": "y",
        }
    ),
    arm_joints=(
        "{side}_shoulder_pitch",
        "{side}_shoulder_roll",
        "{side}_upper_arm_roll",
        "{side}_elbow_pitch",
    ),
    wrist_frame="{side}_wrist",
    l1=0.10,
    l2=0.10,
    shoulder_y=0.09,
    links=(
        "base_link",
        "torso",
        "head",
        "{side}_shoulder_link",
        "{side}_upper_arm_link",
        "{side}_upper_arm_roll_link",
        "{side}_forearm_link",
        "{side}_wrist",
        "{side}_hand",
        "{side}_foot",
    ),
)

COG = Expected(
    name="cog",
    free_base=False,
    joints={
        "torso_yaw": "z",
        "torso_pitch": "y",
        "torso_roll": "x",
        "neck_pan": "z",
        "neck_tilt": "y",
        **_sided(
            {
                "shoulder_pitch": "y",
                "shoulder_roll": "x",
                "shoulder_yaw": "z",
                "elbow": "y",
                "wrist_pitch": "y",
                "wrist_roll": "z",
            }
        ),
    },
    arm_joints=("{side}_shoulder_pitch", "{side}_shoulder_roll", "{side}_shoulder_yaw", "{side}_elbow"),
    wrist_frame="{side}_wrist",
    l1=0.30,
    l2=0.28,
    shoulder_y=0.20,
    links=(
        "base_link",
        "chest",
        "head",
        "{side}_shoulder_link",
        "{side}_upper_arm_link",
        "{side}_forearm_link",
        "{side}_wrist_link",
        "{side}_wrist",
        "{side}_hand",
    ),
)

ROBOTS = {r.name: r for r in (HOAP, COG)}
ROBOT_NAMES = sorted(ROBOTS)


# --------------------------------------------------------------------------------------------------
# loading and geometry helpers
# --------------------------------------------------------------------------------------------------


def urdf_path(name: str) -> Path:
    return ROBOTS_DIR / f"{name}.urdf"


@cache
def load_yourdfpy(name: str) -> yourdfpy.URDF:
    return yourdfpy.URDF.load(str(urdf_path(name)), build_scene_graph=True, load_meshes=False)


@cache
def load_pinocchio(name: str) -> tuple[pin.Model, pin.GeometryModel]:
    path = str(urdf_path(name))
    if ROBOTS[name].free_base:
        model = pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer())
    else:
        model = pin.buildModelFromUrdf(path)
    geom = pin.buildGeomFromUrdf(model, path, pin.GeometryType.COLLISION)
    return model, geom


def arm(robot: Expected, side: str) -> list[str]:
    return [j.format(side=side) for j in robot.arm_joints]


def kinematics(model: pin.Model, q: np.ndarray) -> pin.Data:
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    pin.computeJointJacobians(model, data, q)
    return data


def axis_line(model: pin.Model, data: pin.Data, joint: str) -> tuple[np.ndarray, np.ndarray]:
    """A revolute joint's axis in the world: (a point on it, unit direction).

    The point is the joint placement (``oMi``); the direction is the joint frame's rotation times
    the joint's own axis, read from Pinocchio's world-aligned Jacobian column of that joint.
    """
    jid = model.getJointId(joint)
    assert jid < model.njoints, f"no joint {joint!r}"
    J = pin.getJointJacobian(model, data, jid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    direction = J[3:, model.joints[jid].idx_v]
    local = data.oMi[jid].rotation.T @ direction
    # cross-check with the definition asked for: rotation @ (axis in the joint frame)
    np.testing.assert_allclose(data.oMi[jid].rotation @ local, direction, atol=1e-12)
    return data.oMi[jid].translation.copy(), direction / np.linalg.norm(direction)


def closest_points(p1: np.ndarray, d1: np.ndarray, p2: np.ndarray, d2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The closest points of two lines (p + t d); raises if they are parallel."""
    w = p1 - p2
    a, b, c = d1 @ d1, d1 @ d2, d2 @ d2
    d, e = d1 @ w, d2 @ w
    den = a * c - b * b
    assert den > 1e-12, "the two axis lines are parallel"
    t1 = (b * e - c * d) / den
    t2 = (a * e - b * d) / den
    return p1 + t1 * d1, p2 + t2 * d2


def point_line_distance(x: np.ndarray, p: np.ndarray, d: np.ndarray) -> float:
    return float(np.linalg.norm(np.cross(x - p, d)) / np.linalg.norm(d))


def shoulder_centre(model: pin.Model, data: pin.Data, joints: list[str]) -> np.ndarray:
    """The common point of the first three arm axes; asserts that the three lines meet in it.

    The point is where the first two (perpendicular) axes cross; the third axis must pass through
    it. This also holds at the gimbal singularity, where the third axis lies along the first.
    """
    (p1, d1), (p2, d2), (p3, d3) = (axis_line(model, data, j) for j in joints[:3])
    c1, c2 = closest_points(p1, d1, p2, d2)
    assert np.linalg.norm(c1 - c2) < 1e-9, f"the axes of {joints[:2]} do not intersect"
    centre = (c1 + c2) / 2.0
    assert point_line_distance(centre, p3, d3) < 1e-9, f"the axes of {joints[:3]} do not meet in one point"
    return centre


def random_configurations(model: pin.Model, count: int, seed: int) -> list[np.ndarray]:
    """Configurations with every revolute joint uniform within its limits; the base at neutral."""
    rng = np.random.default_rng(seed)
    configs = []
    for _ in range(count):
        q = pin.neutral(model)
        for jid in range(1, model.njoints):
            jm = model.joints[jid]
            if jm.nq == 1:
                i = jm.idx_q
                q[i] = rng.uniform(model.lowerPositionLimit[i], model.upperPositionLimit[i])
        configs.append(q)
    return configs


def z_range(geometry: coal.CollisionGeometry, placement: pin.SE3) -> tuple[float, float]:
    """Lowest and highest world z of a primitive collision shape."""
    R, c = placement.rotation, placement.translation
    if isinstance(geometry, coal.Box):
        half = float(np.abs(R[2, :]) @ np.asarray(geometry.halfSide))
    elif isinstance(geometry, coal.Cylinder):
        cz = abs(R[2, 2])
        half = cz * geometry.halfLength + geometry.radius * np.sqrt(max(0.0, 1.0 - cz * cz))
    elif isinstance(geometry, coal.Capsule):
        half = abs(R[2, 2]) * geometry.halfLength + geometry.radius
    elif isinstance(geometry, coal.Sphere):
        half = geometry.radius
    else:  # pragma: no cover - test_collision_geometry_is_primitive fails first
        raise AssertionError(f"not a primitive: {type(geometry).__name__}")
    return float(c[2] - half), float(c[2] + half)


def shape_inertia(geometry: yourdfpy.Geometry, mass: float) -> np.ndarray:
    """Inertia of a solid primitive about its centre (cylinder axis along local z)."""
    if geometry.box is not None:
        x, y, z = geometry.box.size
        return mass / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])
    if geometry.cylinder is not None:
        r, h = geometry.cylinder.radius, geometry.cylinder.length
        side = mass * (3.0 * r * r + h * h) / 12.0
        return np.diag([side, side, mass * r * r / 2.0])
    if geometry.sphere is not None:
        return np.eye(3) * 0.4 * mass * geometry.sphere.radius**2
    raise AssertionError("not a primitive")


def mirrored_name(name: str) -> str:
    if name.startswith("left_"):
        return "right_" + name[len("left_") :]
    if name.startswith("right_"):
        return "left_" + name[len("right_") :]
    return name


# --------------------------------------------------------------------------------------------------
# names, structure
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_revolute_joints_are_exactly_the_specified_ones(name: str) -> None:
    robot = ROBOTS[name]
    urdf = load_yourdfpy(name)
    revolute = {j.name: j for j in urdf.robot.joints if j.type == "revolute"}
    assert set(revolute) == set(robot.joints)
    assert len(revolute) == {"hoap": 20, "cog": 17}[name]
    others = {j.type for j in urdf.robot.joints if j.type != "revolute"}
    assert others <= {"fixed"}, f"only revolute and fixed joints allowed (the library adds the base), got {others}"
    for joint_name, axis in robot.joints.items():
        np.testing.assert_array_equal(revolute[joint_name].axis, AXES[axis], err_msg=joint_name)

    model, _ = load_pinocchio(name)
    names = list(model.names)[1:]
    if robot.free_base:
        assert names[0] == "root_joint" and model.joints[1].shortname() == "JointModelFreeFlyer"
        names = names[1:]
    assert set(names) == set(robot.joints) and len(names) == len(robot.joints)
    assert model.nq == len(robot.joints) + (7 if robot.free_base else 0)
    assert model.nv == len(robot.joints) + (6 if robot.free_base else 0)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_links_tree_and_wrist_frames(name: str) -> None:
    robot = ROBOTS[name]
    urdf = load_yourdfpy(name)
    links = {link.name for link in urdf.robot.links}
    for pattern in robot.links:
        for side in SIDES:
            assert pattern.format(side=side) in links
    assert urdf.base_link == "base_link"
    by_child = {j.child: j for j in urdf.robot.joints}
    for side in SIDES:
        wrist = robot.wrist_frame.format(side=side)
        hand = f"{side}_hand"
        assert by_child[wrist].type == "fixed" and by_child[hand].type == "fixed"
        assert by_child[hand].parent == wrist
        # the wrist frame hangs below the elbow: its support chain contains the arm joints
        model, _ = load_pinocchio(name)
        frame = model.frames[model.getFrameId(wrist)]
        support = [model.names[j] for j in model.supports[frame.parentJoint]]
        assert all(j in support for j in arm(robot, side))


def test_cog_8dof_chain_of_seed_004() -> None:
    """Seed 004 section 3.2: an 8-DOF chain from the hips to the wrist (torso, shoulder, elbow, wrist)."""
    model, _ = load_pinocchio("cog")
    for side in SIDES:
        jid = model.getJointId(f"{side}_wrist_pitch")
        chain = [model.names[j] for j in model.supports[jid]][1:]
        assert chain == [
            "torso_yaw",
            "torso_pitch",
            "torso_roll",
            f"{side}_shoulder_pitch",
            f"{side}_shoulder_roll",
            f"{side}_shoulder_yaw",
            f"{side}_elbow",
            f"{side}_wrist_pitch",
        ]
        roll = model.getJointId(f"{side}_wrist_roll")
        assert model.parents[roll] == jid
    neck = model.getJointId("neck_tilt")
    assert [model.names[j] for j in model.supports[neck]][1:] == [
        "torso_yaw",
        "torso_pitch",
        "torso_roll",
        "neck_pan",
        "neck_tilt",
    ]


def test_hoap_arm_chain_is_2_plus_2() -> None:
    model, _ = load_pinocchio("hoap")
    for side in SIDES:
        jid = model.getJointId(f"{side}_elbow_pitch")
        assert [model.names[j] for j in model.supports[jid]][1:] == ["root_joint", *arm(HOAP, side)]
        # the upper-arm roll joint sits partway down the upper arm, not at the shoulder centre
        data = kinematics(model, pin.neutral(model))
        centre = shoulder_centre(model, data, arm(HOAP, side))
        roll_at = data.oMi[model.getJointId(f"{side}_upper_arm_roll")].translation
        assert 0.01 < np.linalg.norm(roll_at - centre) < HOAP.l1 - 0.01


# --------------------------------------------------------------------------------------------------
# mass properties and collision shapes
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_every_link_has_physical_mass_and_inertia(name: str) -> None:
    urdf = load_yourdfpy(name)
    for link in urdf.robot.links:
        assert link.inertial is not None, link.name
        assert link.inertial.mass > 0.0, link.name
        inertia = np.asarray(link.inertial.inertia)
        np.testing.assert_array_equal(inertia, inertia.T, err_msg=link.name)
        eig = np.linalg.eigvalsh(inertia)
        assert eig.min() > 0.0, f"{link.name}: inertia is not positive definite ({eig})"
        for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
            assert eig[i] + eig[j] >= eig[k] * (1.0 - 1e-9), f"{link.name}: triangle inequality fails ({eig})"

    model, _ = load_pinocchio(name)
    for jid in range(1, model.njoints):
        inertia = model.inertias[jid]
        assert inertia.mass > 0.0, model.names[jid]
        assert np.linalg.eigvalsh(inertia.inertia).min() > 0.0, model.names[jid]


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_inertias_are_those_of_the_solid_visual_primitives(name: str) -> None:
    urdf = load_yourdfpy(name)
    for link in urdf.robot.links:
        assert len(link.visuals) == 1, link.name
        visual = link.visuals[0]
        np.testing.assert_allclose(link.inertial.origin, visual.origin, atol=1e-12, err_msg=link.name)
        expected = shape_inertia(visual.geometry, link.inertial.mass)
        np.testing.assert_allclose(link.inertial.inertia, expected, rtol=1e-6, atol=1e-12, err_msg=link.name)
        for collision in link.collisions:  # collision shape = visual shape
            assert collision.geometry == visual.geometry, link.name
            np.testing.assert_allclose(collision.origin, visual.origin, atol=1e-12, err_msg=link.name)


@pytest.mark.parametrize(("name", "low", "high"), [("hoap", 5.5, 6.5), ("cog", 30.0, 150.0)])
def test_total_mass_is_plausible(name: str, low: float, high: float) -> None:
    total = sum(link.inertial.mass for link in load_yourdfpy(name).robot.links)
    assert low <= total <= high
    model, _ = load_pinocchio(name)
    if ROBOTS[name].free_base:  # every link moves with the free-flyer
        assert pin.computeTotalMass(model) == pytest.approx(total)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_collision_geometry_is_primitive(name: str) -> None:
    urdf = load_yourdfpy(name)
    count = 0
    for link in urdf.robot.links:
        for collision in link.collisions:
            g = collision.geometry
            assert g.mesh is None, link.name
            assert sum(x is not None for x in (g.box, g.cylinder, g.sphere)) == 1, link.name
            count += 1
    model, geom = load_pinocchio(name)
    assert geom.ngeoms == count > 0
    for obj in geom.geometryObjects:
        assert isinstance(obj.geometry, coal.Box | coal.Cylinder | coal.Sphere | coal.Capsule), obj.name
    # the parts that touch the world or other parts have collision shapes
    framed = {model.frames[obj.parentFrame].name for obj in geom.geometryObjects}
    needed = {"base_link", "head", *(f"{s}_hand" for s in SIDES), *(f"{s}_forearm_link" for s in SIDES)}
    if name == "hoap":
        needed |= {f"{s}_foot" for s in SIDES}
        for side in SIDES:
            foot = next(o for o in geom.geometryObjects if model.frames[o.parentFrame].name == f"{side}_foot")
            assert isinstance(foot.geometry, coal.Box)
    assert needed <= framed


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_neutral_posture_is_collision_free(name: str) -> None:
    """At q = 0 no two collision shapes on different joints touch (not even neighbours)."""
    model, geom = load_pinocchio(name)
    geom = geom.copy()
    for i, j in itertools.combinations(range(geom.ngeoms), 2):
        if geom.geometryObjects[i].parentJoint != geom.geometryObjects[j].parentJoint:
            geom.addCollisionPair(pin.CollisionPair(i, j))
    data, gdata = model.createData(), geom.createData()
    pin.computeDistances(model, data, geom, gdata, pin.neutral(model))
    for k, pair in enumerate(geom.collisionPairs):
        distance = gdata.distanceResults[k].min_distance
        a, b = geom.geometryObjects[pair.first].name, geom.geometryObjects[pair.second].name
        assert distance > 5e-4, f"{a} and {b} are {distance:.4f} m apart at the neutral posture"


# --------------------------------------------------------------------------------------------------
# sizes and arm geometry
# --------------------------------------------------------------------------------------------------


def test_hoap_height_from_sole_to_head() -> None:
    model, geom = load_pinocchio("hoap")
    data, gdata = model.createData(), geom.createData()
    pin.updateGeometryPlacements(model, data, geom, gdata, pin.neutral(model))
    extents: dict[str, list[tuple[float, float]]] = {}
    for k, obj in enumerate(geom.geometryObjects):
        link = model.frames[obj.parentFrame].name
        extents.setdefault(link, []).append(z_range(obj.geometry, gdata.oMg[k]))
    soles = [min(lo for lo, _ in extents[f"{side}_foot"]) for side in SIDES]
    top = max(hi for _, hi in extents["head"])
    assert soles[0] == pytest.approx(soles[1], abs=1e-12), "both feet flat on the same floor"
    assert 0.45 <= top - soles[0] <= 0.55
    all_low = min(lo for ranges in extents.values() for lo, _ in ranges)
    all_high = max(hi for ranges in extents.values() for _, hi in ranges)
    assert all_low == pytest.approx(soles[0]) and all_high == pytest.approx(top), "feet lowest, head highest"


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_arm_dimensions_at_neutral(name: str) -> None:
    """At q = 0 the arms hang straight down: elbow l1 and wrist l1 + l2 below the shoulder centre."""
    robot = ROBOTS[name]
    model, _ = load_pinocchio(name)
    data = kinematics(model, pin.neutral(model))
    down = np.array([0.0, 0.0, -1.0])
    for side, sign in zip(SIDES, (1.0, -1.0), strict=True):
        joints = arm(robot, side)
        centre = shoulder_centre(model, data, joints)
        assert centre[0] == pytest.approx(0.0, abs=1e-12)
        assert centre[1] == pytest.approx(sign * robot.shoulder_y, abs=1e-12)
        elbow = data.oMi[model.getJointId(joints[3])].translation
        np.testing.assert_allclose(elbow, centre + robot.l1 * down, atol=1e-12)
        wrist = data.oMf[model.getFrameId(robot.wrist_frame.format(side=side))]
        np.testing.assert_allclose(wrist.translation, centre + (robot.l1 + robot.l2) * down, atol=1e-12)
        shoulder_pitch = data.oMi[model.getJointId(joints[0])]
        assert centre[2] > 0.0 and np.allclose(shoulder_pitch.translation, centre, atol=1e-12)
        for joint in joints:  # every joint frame parallel to the world at q = 0
            np.testing.assert_allclose(data.oMi[model.getJointId(joint)].rotation, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_shoulder_axes_meet_and_elbow_is_l1_away(name: str) -> None:
    """In every configuration: the three shoulder axes meet in one point c; the elbow axis passes
    through c + l1 * u (u along the upper arm, i.e. minus the third axis) and is perpendicular to u
    (no elbow offset); the wrist point is l2 from the elbow centre, on the forearm axis."""
    robot = ROBOTS[name]
    model, _ = load_pinocchio(name)
    configs = [pin.neutral(model), *random_configurations(model, 20, seed=4)]
    for q in configs:
        data = kinematics(model, q)
        for side in SIDES:
            joints = arm(robot, side)
            centre = shoulder_centre(model, data, joints)
            np.testing.assert_allclose(centre, data.oMi[model.getJointId(joints[0])].translation, atol=1e-9)
            _, a3 = axis_line(model, data, joints[2])
            p_elbow, a_elbow = axis_line(model, data, joints[3])
            elbow_point = centre - robot.l1 * a3
            assert point_line_distance(elbow_point, p_elbow, a_elbow) < 1e-9
            assert abs(a_elbow @ a3) < 1e-9
            wrist = data.oMf[model.getFrameId(robot.wrist_frame.format(side=side))]
            forearm = wrist.translation - p_elbow
            assert np.linalg.norm(forearm) == pytest.approx(robot.l2, abs=1e-9)
            assert abs(forearm @ a_elbow) < 1e-9
            # the wrist point is on the forearm axis (the elbow frame's -z, along the forearm at q = 0)
            forearm_axis = data.oMi[model.getJointId(joints[3])].rotation @ [0.0, 0.0, -1.0]
            np.testing.assert_allclose(forearm / robot.l2, forearm_axis, atol=1e-9)


def test_cog_wrist_axes_meet_at_the_wrist_frame() -> None:
    model, _ = load_pinocchio("cog")
    for q in [pin.neutral(model), *random_configurations(model, 20, seed=5)]:
        data = kinematics(model, q)
        for side in SIDES:
            wrist = data.oMf[model.getFrameId(f"{side}_wrist")].translation
            for joint in (f"{side}_wrist_pitch", f"{side}_wrist_roll"):
                assert point_line_distance(wrist, *axis_line(model, data, joint)) < 1e-9


def test_cog_torso_and_shoulder_layout() -> None:
    model, _ = load_pinocchio("cog")
    data = kinematics(model, pin.neutral(model))
    pitch = data.oMi[model.getJointId("torso_pitch")].translation
    roll = data.oMi[model.getJointId("torso_roll")].translation
    yaw = data.oMi[model.getJointId("torso_yaw")].translation
    np.testing.assert_allclose(pitch, roll, atol=1e-12)  # one waist centre
    assert yaw[2] <= pitch[2] and yaw[:2] == pytest.approx([0.0, 0.0])
    for side in SIDES:
        shoulder = data.oMi[model.getJointId(f"{side}_shoulder_pitch")].translation
        assert 0.35 <= shoulder[2] - pitch[2] <= 0.6, "waist to shoulder like an adult's"
    head = data.oMi[model.getJointId("neck_tilt")].translation
    assert head[2] > shoulder[2]


# --------------------------------------------------------------------------------------------------
# symmetry and limits
# --------------------------------------------------------------------------------------------------


def _mirror_signs(model: pin.Model) -> dict[str, float]:
    """For each sided joint, +1 if q_right = q_left mirrors the motion, -1 if q_right = -q_left.

    Under y -> -y an axis (an axial vector) a becomes -M a; a rotation about -M a by q is a rotation
    about M a by -q.
    """
    data = kinematics(model, pin.neutral(model))
    signs = {}
    for name in model.names:
        if not name.startswith("left_"):
            continue
        p_l, a_l = axis_line(model, data, name)
        p_r, a_r = axis_line(model, data, mirrored_name(name))
        np.testing.assert_allclose(p_r, MIRROR @ p_l, atol=1e-12, err_msg=name)
        if np.allclose(a_r, -MIRROR @ a_l, atol=1e-12):
            signs[name] = signs[mirrored_name(name)] = 1.0
        else:
            np.testing.assert_allclose(a_r, MIRROR @ a_l, atol=1e-12, err_msg=name)
            signs[name] = signs[mirrored_name(name)] = -1.0
    return signs


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_left_and_right_are_mirror_images(name: str) -> None:
    model, _ = load_pinocchio(name)
    signs = _mirror_signs(model)
    sided = [n for n in model.names if n.startswith(("left_", "right_"))]
    assert set(signs) == set(sided) and sided
    for joint in sided:  # mirrored limits
        jm = model.joints[model.getJointId(joint)]
        other = model.joints[model.getJointId(mirrored_name(joint))]
        lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
        olo, ohi = model.lowerPositionLimit[other.idx_q], model.upperPositionLimit[other.idx_q]
        expected = (lo, hi) if signs[joint] > 0 else (-hi, -lo)
        assert (olo, ohi) == pytest.approx(expected), joint
        assert model.effortLimit[jm.idx_v] == model.effortLimit[other.idx_v]
        assert model.velocityLimit[jm.idx_v] == model.velocityLimit[other.idx_v]
    frames = [f.name for f in model.frames if f.name.startswith("left_")]
    assert any(f.endswith("wrist") for f in frames) and any(f.endswith("hand") for f in frames)
    for q_left in random_configurations(model, 20, seed=6):
        q = q_left.copy()
        for joint in sided:  # right side copies the left side through the mirror rule
            if joint.startswith("right_"):
                q[model.joints[model.getJointId(joint)].idx_q] = (
                    signs[joint] * q_left[model.joints[model.getJointId(mirrored_name(joint))].idx_q]
                )
            elif not joint.startswith("left_"):  # pragma: no cover
                raise AssertionError(joint)
        for jid in range(1, model.njoints):  # the middle (torso, neck) straight
            if not model.names[jid].startswith(("left_", "right_")) and model.joints[jid].nq == 1:
                q[model.joints[jid].idx_q] = 0.0
        data = kinematics(model, q)
        for frame in frames:
            left = data.oMf[model.getFrameId(frame)]
            right = data.oMf[model.getFrameId(mirrored_name(frame))]
            np.testing.assert_allclose(right.translation, MIRROR @ left.translation, atol=1e-12, err_msg=frame)
            np.testing.assert_allclose(right.rotation, MIRROR @ left.rotation @ MIRROR, atol=1e-12, err_msg=frame)
    urdf = load_yourdfpy(name)
    links = {link.name: link for link in urdf.robot.links}
    for link_name, link in links.items():
        if link_name.startswith("left_"):
            other = links[mirrored_name(link_name)]
            assert other.inertial.mass == link.inertial.mass
            np.testing.assert_allclose(other.inertial.inertia, MIRROR @ link.inertial.inertia @ MIRROR)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_joint_limits_are_valid(name: str) -> None:
    urdf = load_yourdfpy(name)
    model, _ = load_pinocchio(name)
    for joint in urdf.robot.joints:
        if joint.type != "revolute":
            continue
        limit = joint.limit
        assert limit is not None, joint.name
        assert limit.lower < limit.upper, joint.name
        assert limit.velocity > 0.0 and limit.effort > 0.0, joint.name
        assert -np.pi <= limit.lower and limit.upper <= np.pi, joint.name
        jm = model.joints[model.getJointId(joint.name)]
        assert model.lowerPositionLimit[jm.idx_q] == pytest.approx(limit.lower)
        assert model.upperPositionLimit[jm.idx_q] == pytest.approx(limit.upper)
        assert model.velocityLimit[jm.idx_v] == pytest.approx(limit.velocity)
        assert model.effortLimit[jm.idx_v] == pytest.approx(limit.effort)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_arm_ranges_flex_forward_and_raise_sideways(name: str) -> None:
    """The elbow range bends the forearm forward (never backward) and includes the straight arm;
    the shoulder roll range lifts each arm out to its own side, up to horizontal."""
    robot = ROBOTS[name]
    model, _ = load_pinocchio(name)
    for side, sign in zip(SIDES, (1.0, -1.0), strict=True):
        joints = arm(robot, side)
        elbow = model.joints[model.getJointId(joints[3])].idx_q
        lo, hi = model.lowerPositionLimit[elbow], model.upperPositionLimit[elbow]
        assert lo <= 0.0 <= hi and hi - lo >= 1.9
        wrist_id = model.getFrameId(robot.wrist_frame.format(side=side))
        for value in np.linspace(lo, hi, 9):
            q = pin.neutral(model)
            q[elbow] = value
            data = kinematics(model, q)
            centre = shoulder_centre(model, data, joints)
            forward = data.oMf[wrist_id].translation[0] - centre[0]
            assert forward >= -1e-12, f"{joints[3]} = {value:.2f} bends the forearm backward"
        q = pin.neutral(model)
        q[elbow] = (lo + hi) / 2.0
        assert kinematics(model, q).oMf[wrist_id].translation[0] > 0.05

        roll = model.joints[model.getJointId(joints[1])].idx_q
        lo, hi = model.lowerPositionLimit[roll], model.upperPositionLimit[roll]
        outward = hi if sign > 0 else lo
        assert abs(outward) >= np.pi / 2
        q = pin.neutral(model)
        q[roll] = sign * np.pi / 2
        data = kinematics(model, q)
        centre = shoulder_centre(model, data, joints)
        lateral = data.oMf[wrist_id].translation - centre
        np.testing.assert_allclose(lateral, [0.0, sign * (robot.l1 + robot.l2), 0.0], atol=1e-9)

        pitch = model.joints[model.getJointId(joints[0])].idx_q
        assert model.lowerPositionLimit[pitch] <= -np.pi / 2, "the arm can be raised forward to horizontal"


def test_hoap_knees_bend_backward() -> None:
    model, _ = load_pinocchio("hoap")
    for side in SIDES:
        knee = model.joints[model.getJointId(f"{side}_knee_pitch")].idx_q
        lo, hi = model.lowerPositionLimit[knee], model.upperPositionLimit[knee]
        assert lo == pytest.approx(0.0) and hi > 1.5
        q = pin.neutral(model)
        q[knee] = hi / 2
        data = kinematics(model, q)
        ankle = data.oMi[model.getJointId(f"{side}_ankle_pitch")].translation
        knee_at = data.oMi[model.getJointId(f"{side}_knee_pitch")].translation
        assert ankle[0] < knee_at[0] - 0.02


# --------------------------------------------------------------------------------------------------
# the generator
# --------------------------------------------------------------------------------------------------


def test_generator_reproduces_the_committed_files(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--out", str(tmp_path)], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cog.urdf", "hoap.urdf"], "no temp files left"
    for name in ROBOT_NAMES:
        fresh = (tmp_path / f"{name}.urdf").read_bytes()
        assert fresh == urdf_path(name).read_bytes(), f"robots/{name}.urdf is stale: rerun robots/make_urdfs.py"
