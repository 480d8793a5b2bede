"""User robots (issue 13, part 4): arm proposals that refuse nonsense, one-arm robots, y-up Collada meshes.

Everything runs on real models: example-robot-data's TIAGo (dual and single arm), Panda and UR5, and the
bundled iCub.
"""

from __future__ import annotations

import dataclasses
import re
from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import kinretarget as kr
from kinretarget.collision import SelfCollision
from kinretarget.errors import ArmStructureError, InvalidInputError, RobotSpecError, UnknownNameError
from kinretarget.executable import make_executable
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter
from kinretarget.specs import example_robot_data_share, parse_spec
from kinretarget.status import PoseStatus

ROBOTS = example_robot_data_share() / "example-robot-data" / "robots"
TIAGO_DUAL = ROBOTS / "tiago_description" / "robots" / "tiago_dual.urdf"
TIAGO = ROBOTS / "tiago_description" / "robots" / "tiago.urdf"
PANDA = ROBOTS / "panda_description" / "urdf" / "panda.urdf"
UR5 = ROBOTS / "ur_description" / "urdf" / "ur5_robot.urdf"
BUNDLED = ["cog", "g1", "hoap", "human", "icub", "romeo", "simple_humanoid", "talos"]
SIDES = ("left", "right")


@cache
def _tiago_dual(turn_y_up: bool | None = None) -> kr.Robot:
    proposals = kr.propose_arms(TIAGO_DUAL)
    return kr.Robot.from_urdf(
        TIAGO_DUAL,
        arms={side: p.spec for side, p in proposals.items()},
        base="fixed",
        name="tiago_dual",
        turn_y_up=turn_y_up,
    )


def _box(obj: pin.GeometryObject) -> tuple[np.ndarray, np.ndarray]:
    """The axis-aligned box of ``obj`` in its parent joint's frame [m]."""
    geometry = obj.geometry
    geometry.computeLocalAABB()
    lo, hi = np.asarray(geometry.aabb_local.min_), np.asarray(geometry.aabb_local.max_)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    corners = corners @ obj.placement.rotation.T + obj.placement.translation
    return corners.min(axis=0), corners.max(axis=0)


def _iou(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> float:
    inter = float(np.prod(np.clip(np.minimum(a[1], b[1]) - np.maximum(a[0], b[0]), 0.0, None)))
    return inter / (float(np.prod(a[1] - a[0]) + np.prod(b[1] - b[0])) - inter)


def _object(geom: pin.GeometryModel, name: str) -> pin.GeometryObject:
    return geom.geometryObjects[geom.getGeometryId(name)]


def _visual(robot: kr.Robot) -> pin.GeometryModel:
    return pin.buildGeomFromUrdf(
        robot.model, str(robot.urdf_path), pin.GeometryType.VISUAL, package_dirs=[str(example_robot_data_share())]
    )


# -- propose_arms: plausible arms or a refusal -------------------------------------------------------------


def test_tiago_dual_proposes_its_shoulders_and_elbows_not_its_wrists() -> None:
    proposals = kr.propose_arms(TIAGO_DUAL)
    robot = _tiago_dual()
    for side, sign in (("left", 1.0), ("right", -1.0)):
        p = proposals[side]
        assert p.joints == tuple(f"arm_{side}_{i}_joint" for i in range(1, 5))
        assert p.wrist_frame == f"arm_{side}_6_link"  # the wrist centre, where arm_6 and arm_7 meet
        assert not p.spherical and p.shoulder_offset == pytest.approx(0.126, abs=2e-3)  # arm_1 is off
        # TIAGo's arm: 0.312 m upper arm and 0.313 m forearm; the shoulder 0.374 m from the torso lift
        assert p.upper_arm_length == pytest.approx(0.312, abs=1e-3)
        assert p.forearm_length == pytest.approx(0.313, abs=1e-3)
        assert p.torso_distance == pytest.approx(0.374, abs=2e-3)
        arm = robot.arm(side)
        assert arm.upper_arm_length == pytest.approx(p.upper_arm_length, abs=1e-6)
        assert arm.forearm_length == pytest.approx(p.forearm_length, abs=1e-6)
        assert sign * arm.shoulder[1] == pytest.approx(0.315, abs=1e-3)


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_proposals_measure_like_their_arms(robots: dict[str, kr.Robot], name: str) -> None:
    robot = robots[name]
    for p in kr.propose_arms(robot.urdf_path).values():
        arm = kr.Arm.build(robot.model, p.spec, robot.q_neutral, name)
        assert p.upper_arm_length == pytest.approx(arm.upper_arm_length, abs=1e-3)
        assert p.forearm_length == pytest.approx(arm.forearm_length, abs=1e-3)
        # every bundled shoulder is well within an arm's length of its torso joint
        assert p.torso_distance < 0.9 * (p.upper_arm_length + p.forearm_length)


def _locked(tmp_path: Path, source: Path, joints: list[str]) -> Path:
    """``source`` with ``joints`` made fixed (their package:// meshes still resolve)."""
    text = source.read_text()
    for j in joints:
        text, n = re.subn(rf'<joint name="{j}" type="revolute">', f'<joint name="{j}" type="fixed">', text)
        assert n == 1, j
    out = tmp_path / source.name
    out.write_text(text)
    return out


def test_a_wrist_is_not_proposed_as_a_shoulder(tmp_path: Path) -> None:
    # TIAGo dual with its left shoulder and elbow locked: what is left of the left chain is the wrist and
    # the fingers, which the proposal used to take for a shoulder (a 0.044 m forearm 0.96 m off the torso)
    urdf = _locked(tmp_path, TIAGO_DUAL, [f"arm_left_{i}_joint" for i in range(1, 5)])
    with pytest.raises(ArmStructureError) as info:
        kr.propose_arms(urdf)
    message = str(info.value)
    assert "left arm" in message and "by hand" in message and "kr.ArmSpec" in message
    wrist = re.search(r"\(arm_left_5_joint, arm_left_6_joint, arm_left_7_joint\) \+ elbow \w+: ([^\n]*)", message)
    assert wrist is not None, message
    assert "forearm 0.044 m" in wrist.group(1) and "from the torso" in wrist.group(1)
    # the other arm is untouched
    assert kr.propose_arms(urdf, sides=("right",))["right"].joints[0] == "arm_right_1_joint"


def test_an_elbow_is_not_proposed_as_a_shoulder(tmp_path: Path) -> None:
    # with arm_left_1 locked TIAGo's left shoulder has two rotations; the upper-arm roll, elbow and forearm
    # roll (arm_3, arm_4, arm_5: roll-pitch-roll like a shoulder) must not be taken for one
    urdf = _locked(tmp_path, TIAGO_DUAL, ["arm_left_1_joint"])
    with pytest.raises(ArmStructureError) as info:
        kr.propose_arms(urdf, sides=("left",))
    elbow = re.search(
        r"\(arm_left_3_joint, arm_left_4_joint, arm_left_5_joint\) \+ elbow \w+: ([^\n]*)", str(info.value)
    )
    assert elbow is not None, info.value
    assert "the axis of arm_left_2_joint, the joint before, passes 0.31" in elbow.group(1)
    assert "an elbow or a wrist" in elbow.group(1)


def test_an_arm_without_a_three_axis_shoulder_is_refused_with_its_parallel_joints() -> None:
    with pytest.raises(ArmStructureError, match="shoulder_lift_joint and elbow_joint have parallel axes"):
        kr.propose_arms(UR5, sides=("right",))


# -- one-arm robots --------------------------------------------------------------------------------------


def test_one_arm_robots_are_proposed_for_the_side_asked() -> None:
    with pytest.raises(ArmStructureError, match=r"hand-like.*sides=\('right',\)"):
        kr.propose_arms(PANDA)
    for side in SIDES:
        proposals = kr.propose_arms(PANDA, sides=(side,))
        assert list(proposals) == [side]
        p = proposals[side]
        assert p.side == side and p.spec.side == side
        assert p.joints == ("panda_joint1", "panda_joint2", "panda_joint3", "panda_joint4")
        assert p.wrist_frame == "panda_link5" and p.spherical
        assert p.upper_arm_length == pytest.approx(0.3266, abs=1e-3)  # hypot(0.316, 0.0825)
        assert p.forearm_length == pytest.approx(0.3928, abs=1e-3)  # hypot(0.384, 0.0825)
    assert kr.propose_arms(PANDA, sides="right") == kr.propose_arms(PANDA, sides=("right",))
    tiago = kr.propose_arms(TIAGO, sides=("right",))["right"]
    assert tiago.joints == ("arm_1_joint", "arm_2_joint", "arm_3_joint", "arm_4_joint")
    assert tiago.wrist_frame == "arm_6_link"
    # a two-armed robot gives the side asked for, traced from where its arms split as before
    assert kr.propose_arms(TIAGO_DUAL, sides=("left",)) == {"left": kr.propose_arms(TIAGO_DUAL)["left"]}


@pytest.mark.parametrize("sides", [("middle",), (), ("left", "left")])
def test_bad_sides(sides: tuple[str, ...]) -> None:
    with pytest.raises(UnknownNameError if sides == ("middle",) else InvalidInputError):
        kr.propose_arms(PANDA, sides=sides)


def test_a_one_arm_panda_retargets_end_to_end() -> None:
    proposals = kr.propose_arms(PANDA, sides=("right",))
    robot = kr.Robot.from_urdf(
        PANDA,
        arms={side: p.spec for side, p in proposals.items()},
        base="fixed",
        name="panda",
        neutral={"panda_joint4": -1.5, "panda_joint6": 1.5},  # q = 0 is outside joint 4's limits
    )
    assert list(robot.arms) == ["right"]
    rt = Retargeter(robot, progress=False)
    assert rt.arms == ("right",)
    demo = read_demonstration(bundled_clip()).slice(0, 240, 4)  # 2 s at 30 fps
    traj, report = rt.retarget(demo)
    assert traj.arms == report.arms == ("right",) and traj.status.shape == (demo.n_frames, 1)
    arm = robot.arm("right")
    exact = SelfCollision.exact(robot)
    for q in traj.configurations(robot):
        qa = q[arm.q_index]
        assert np.all((qa >= arm.lower - 1e-7) & (qa <= arm.upper + 1e-7))
        assert not exact.in_collision(q), exact.colliding_pairs(q)
    reached = report.status["right"] & (PoseStatus.HELD | PoseStatus.CLAMPED) == 0
    assert reached.mean() > 0.95
    err = np.linalg.norm(report.p_robot["right"] - report.p_target["right"], axis=1)
    assert np.all(err[reached] < 1e-6), err[reached].max()  # a spherical shoulder: the analytic IK is exact
    # and the executable stage takes the one arm too: within the velocity limits afterwards
    executable, _ = make_executable(traj, robot)
    assert executable.steps(robot).ratio.max() <= 1.0 + 1e-6


# -- y-up Collada meshes ---------------------------------------------------------------------------------

# iCub's limbs and the child joint each collision mesh must span (in its parent joint's frame)
_ICUB_LIMB_CHILDREN = (
    ("upper_arm", "elbow"),
    ("forearm", "wrist_pitch"),
    ("upper_leg", "knee"),
    ("lower_leg", "ankle_pitch"),
)
ICUB_LIMBS = {f"{s}_{link}_0": f"{s}_{child}" for s in ("l", "r") for link, child in _ICUB_LIMB_CHILDREN}


def _gap(robot: kr.Robot, obj_name: str, joint: str) -> float:
    """Distance of ``joint``'s origin from the box of collision object ``obj_name`` [m]."""
    obj = _object(robot.collision_model, obj_name)
    jid = robot.joint_id(joint)
    assert robot.model.parents[jid] == obj.parentJoint
    p = robot.model.jointPlacements[jid].translation
    lo, hi = _box(obj)
    return float(np.linalg.norm(np.clip(p, lo, hi) - p))


def test_icub_collision_meshes_are_turned_z_up(robots: dict[str, kr.Robot]) -> None:
    icub = robots["icub"]
    assert icub.turns_y_up
    votes = [v.vote for v in icub.y_up_votes]
    assert votes.count("turn") >= 10 and votes.count("keep") <= 1
    kept = kr.Robot.from_spec(
        dataclasses.replace(icub.spec, collision=dataclasses.replace(icub.spec.collision, turn_y_up=False))
    )
    assert not kept.turns_y_up
    for obj, joint in ICUB_LIMBS.items():
        # turned, each limb's mesh reaches the next joint (to 5 mm); as the loader reads it, it misses by 0.1 m
        assert _gap(icub, obj, joint) < 0.005, obj
        assert _gap(kept, obj, joint) > 0.08, obj


def test_tiago_collision_meshes_are_kept_as_they_agree_with_the_visual_meshes() -> None:
    tiago, turned = _tiago_dual(), _tiago_dual(turn_y_up=True)
    assert not tiago.turns_y_up and turned.turns_y_up
    votes = [v.vote for v in tiago.y_up_votes]
    assert all(v.reference == "visual" for v in tiago.y_up_votes)
    assert votes.count("keep") >= 12 and votes.count("turn") == 0
    visual = _visual(tiago)
    misses = 0
    for side in SIDES:
        for i in range(1, 7):
            link = f"arm_{side}_{i}_link_0"
            ref = _box(_object(visual, link))
            # the collision hull hugs the STL visual (IoU >= 0.95); turned, most links stick out of it
            assert _iou(_box(_object(tiago.collision_model, link)), ref) > 0.95, link
            misses += _iou(_box(_object(turned.collision_model, link)), ref) < 0.5
    assert misses >= 8


def test_tiago_self_collisions_match_its_visual_meshes() -> None:
    """Left forearm against torso, head and right arm over 300 random left-arm postures: the collision
    model as decided says what the visual meshes say; the turned one misses penetrations and adds false
    ones."""
    tiago, turned = _tiago_dual(), _tiago_dual(turn_y_up=True)
    moving = ("arm_left_3", "arm_left_4", "arm_left_5", "arm_left_6")
    still = ("torso_lift", "base_link", "head_", "arm_right_2", "arm_right_3", "arm_right_4")

    def with_pairs(geom: pin.GeometryModel) -> tuple[pin.GeometryModel, pin.GeometryData]:
        names = [g.name for g in geom.geometryObjects]
        for a, na in enumerate(names):
            for b, nb in enumerate(names):
                if na.startswith(moving) and nb.startswith(still):
                    geom.addCollisionPair(pin.CollisionPair(a, b))
        return geom, pin.GeometryData(geom)

    models = {
        "visual": with_pairs(_visual(tiago)),
        "decided": with_pairs(tiago.collision_model.copy()),
        "turned": with_pairs(turned.collision_model.copy()),
    }
    arm = tiago.arm("left")
    wrist = [tiago.model.joints[tiago.joint_id(f"arm_left_{i}_joint")].idx_q for i in (5, 6)]
    rng = np.random.default_rng(13)
    hits: dict[str, list[bool]] = {k: [] for k in models}
    data = tiago.model.createData()
    for _ in range(300):
        q = tiago.q_neutral.copy()
        q[arm.q_index] = rng.uniform(arm.lower, arm.upper)
        q[wrist] = rng.uniform([-2.0, -1.4], [2.0, 1.4])
        for k, (geom, gdata) in models.items():
            hits[k].append(bool(pin.computeCollisions(tiago.model, data, geom, gdata, q, True)))
    truth = np.array(hits["visual"])
    assert 0.03 < truth.mean() < 0.3  # the sample holds real penetrations
    decided = np.mean(np.array(hits["decided"]) != truth)
    wrong = np.mean(np.array(hits["turned"]) != truth)
    assert decided <= 0.02, decided
    assert wrong >= 0.15, wrong


def test_turn_y_up_spec_flag() -> None:
    table = {
        "name": "x",
        "urdf": "x.urdf",
        "base": "fixed",
        "arms": {"left": {"joints": ["a", "b", "c", "d"], "wrist_frame": "w"}},
    }
    assert parse_spec(table).collision.turn_y_up is None
    assert parse_spec({**table, "collision": {"turn_y_up": True}}).collision.turn_y_up is True
    assert parse_spec({**table, "collision": {"turn_y_up": False}}).collision.turn_y_up is False
    with pytest.raises(RobotSpecError, match=r"turn_y_up must be true or false.*'yes'"):
        parse_spec({**table, "collision": {"turn_y_up": "yes"}})
    # a robot without y-up meshes turns nothing, whatever it is asked
    panda = kr.Robot.from_urdf(
        PANDA, arms={"right": kr.propose_arms(PANDA, sides="right")["right"].spec}, base="fixed", turn_y_up=True
    )
    assert panda.turns_y_up is False and panda.y_up_votes == []
