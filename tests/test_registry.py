"""The robot registry and specs stay honest: every path exists, names resolve, facts match the models."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import kinretarget as kr
from kinretarget.errors import ArmStructureError, RobotModelError, RobotSpecError, UnknownNameError
from kinretarget.specs import bundled_specs, shipped_dir

BUNDLED = ["cog", "g1", "hoap", "human", "icub", "romeo", "simple_humanoid", "talos"]

# upper-arm / forearm lengths [m] measured independently on the models (shared/DESIGN.md, 1 mm)
LENGTHS = {
    "human": (0.276, 0.287),
    "talos": (0.274, 0.265),
    "romeo": (0.205, 0.182),
    "icub": (0.153, 0.138),
    "simple_humanoid": (0.263, 0.247),
    "hoap": (0.100, 0.100),
    "cog": (0.300, 0.280),
}
SPHERICAL = {"human", "romeo", "icub", "simple_humanoid", "hoap", "cog"}


def test_registry_is_sorted_and_complete() -> None:
    assert kr.list_robots() == BUNDLED
    assert list(bundled_specs()) == sorted(bundled_specs())


@pytest.mark.parametrize("name", BUNDLED)
def test_spec_paths_exist(name: str) -> None:
    spec = bundled_specs()[name]
    assert spec.resolve(spec.urdf).is_file()
    if spec.collision.srdf:
        assert spec.resolve(spec.collision.srdf).is_file()
    assert (shipped_dir("robots") / f"{name}.toml").is_file()


@pytest.mark.parametrize("name", BUNDLED)
def test_arms_match_measured_facts(robots: dict[str, kr.Robot], name: str) -> None:
    robot = robots[name]
    assert set(robot.arms) == {"left", "right"}
    left, right = robot.arms["left"], robot.arms["right"]
    assert left.shoulder[1] > 0.0 > right.shoulder[1], "left arm must be at +y (REP 103)"
    assert left.spherical == right.spherical == (name in SPHERICAL)
    if name in LENGTHS:
        l1, l2 = LENGTHS[name]
        for arm in (left, right):
            assert arm.upper_arm_length == pytest.approx(l1, abs=1e-3)
            assert arm.forearm_length == pytest.approx(l2, abs=1e-3)
    # left and right are mirror images in y (g1's URDF differs by 10 um between sides)
    np.testing.assert_allclose(left.shoulder * [1, -1, 1], right.shoulder, atol=5e-5)
    assert left.upper_arm_length == pytest.approx(right.upper_arm_length, abs=5e-5)
    for arm in (left, right):
        assert np.all(arm.lower < arm.upper)
        assert arm.q_index.shape == (4,) and len(set(arm.q_index.tolist())) == 4


def test_known_offsets(robots: dict[str, kr.Robot]) -> None:
    assert robots["talos"].arms["left"].shoulder_offset == pytest.approx(0.1366, abs=1e-3)
    assert robots["talos"].arms["left"].elbow_offset == pytest.approx(0.020, abs=1e-3)
    assert robots["icub"].arms["left"].elbow_offset == pytest.approx(0.015, abs=1e-3)
    assert 0.005 < robots["g1"].arms["left"].shoulder_offset < 0.015


def test_human_is_reoriented_z_up(robots: dict[str, kr.Robot]) -> None:
    human = robots["human"]
    # y-up model rolled into z-up: the shoulders are above the hips, the left one at +y
    assert human.arms["left"].shoulder[2] > 0.3
    assert human.arms["left"].shoulder[1] == pytest.approx(0.21, abs=0.01)


def test_human_has_capsules(robots: dict[str, kr.Robot]) -> None:
    human = robots["human"]
    geoms = {g.name: g for g in human.collision_model.geometryObjects}
    upper = geoms["left_upperarm_capsule"].geometry
    # sized from the link: a capsule from the shoulder to the elbow, 0.276 m long
    assert 2.0 * upper.halfLength == pytest.approx(human.arms["left"].upper_arm_length, abs=1e-3)
    assert len(geoms) == len(human.spec.collision.capsules)


def test_unknown_robot_lists_names() -> None:
    with pytest.raises(UnknownNameError, match="talos") as err:
        kr.load_robot("talso")
    assert "'talos'" in str(err.value) and "'hoap'" in str(err.value)


def test_unknown_arm_lists_sides(robots: dict[str, kr.Robot]) -> None:
    with pytest.raises(UnknownNameError, match="'left', 'right'"):
        robots["talos"].arm("middle")


def test_spec_with_unknown_joint_lists_real_names() -> None:
    spec = bundled_specs()["talos"]
    bad_arm = dataclasses.replace(spec.arms["left"], joints=("arm_left_1_joint", "nope", "arm_left_3_joint", "x"))
    bad = dataclasses.replace(spec, arms={"left": bad_arm})
    with pytest.raises(UnknownNameError, match=r"unknown joint 'nope'.*'arm_left_2_joint'"):
        kr.Robot.from_spec(bad)


def test_spec_with_unknown_wrist_frame() -> None:
    spec = bundled_specs()["icub"]
    bad = dataclasses.replace(spec, arms={"left": dataclasses.replace(spec.arms["left"], wrist_frame="l_hnd")})
    with pytest.raises(UnknownNameError, match=r"unknown frame 'l_hnd'.*'l_hand'"):
        kr.Robot.from_spec(bad)


def test_spec_neutral_outside_limits() -> None:
    spec = bundled_specs()["icub"]
    with pytest.raises(RobotSpecError, match="outside its limits"):
        kr.Robot.from_spec(dataclasses.replace(spec, neutral={"l_elbow": 3.0}))


def test_joints_that_cannot_form_a_shoulder() -> None:
    spec = bundled_specs()["talos"]
    # a wrist (arm 5, 6, 7) followed by nothing that bends the reach
    wrong_order = ("arm_left_2_joint", "arm_left_1_joint", "arm_left_3_joint", "arm_left_4_joint")
    with pytest.raises(ArmStructureError, match="does not come after"):
        kr.Robot.from_spec(
            dataclasses.replace(spec, arms={"left": dataclasses.replace(spec.arms["left"], joints=wrong_order)})
        )
    no_elbow = ("arm_left_2_joint", "arm_left_3_joint", "arm_left_4_joint", "arm_left_5_joint")
    with pytest.raises(ArmStructureError):
        kr.Robot.from_spec(
            dataclasses.replace(spec, arms={"left": dataclasses.replace(spec.arms["left"], joints=no_elbow)})
        )


def test_missing_and_malformed_urdf(tmp_path) -> None:  # type: ignore[no-untyped-def]
    arms = {"left": {"joints": ["a", "b", "c", "d"], "wrist_frame": "w"}}
    with pytest.raises(RobotModelError, match="does not exist"):
        kr.Robot.from_urdf(tmp_path / "missing.urdf", arms=arms)
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(RobotModelError, match="not well-formed"):
        kr.Robot.from_urdf(broken, arms=arms)
    not_urdf = tmp_path / "other.urdf"
    not_urdf.write_text("<sdf/>")
    with pytest.raises(RobotModelError, match="expected <robot>"):
        kr.Robot.from_urdf(not_urdf, arms=arms)


def test_from_urdf_builds_the_same_arm(robots: dict[str, kr.Robot]) -> None:
    talos = robots["talos"]
    mine = kr.Robot.from_urdf(
        talos.urdf_path,
        arms={side: arm_spec for side, arm_spec in talos.spec.arms.items()},
        neutral=talos.spec.neutral,
        name="my_talos",
    )
    for side in ("left", "right"):
        np.testing.assert_allclose(mine.arms[side].shoulder, talos.arms[side].shoulder, atol=1e-12)
        assert mine.arms[side].upper_arm_length == talos.arms[side].upper_arm_length
    with pytest.raises(RobotSpecError, match="joints"):
        kr.Robot.from_urdf(talos.urdf_path, arms={"left": {"wrist_frame": "arm_left_5_link"}})


@pytest.mark.parametrize("name", BUNDLED)
def test_propose_arms_finds_the_spec(robots: dict[str, kr.Robot], name: str) -> None:
    robot = robots[name]
    proposal = kr.propose_arms(robot.urdf_path)
    for side in ("left", "right"):
        assert proposal[side].joints == robot.spec.arms[side].joints
        assert proposal[side].spherical == (name in SPHERICAL)
        # the proposed spec builds a working arm
        arm = kr.Arm.build(robot.model, proposal[side].spec, robot.q_neutral, name)
        assert arm.upper_arm_length > 0.05


def test_propose_arms_errors(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(RobotModelError):
        kr.propose_arms(tmp_path / "none.urdf")
    one_link = tmp_path / "one.urdf"
    one_link.write_text("<robot name='one'><link name='base'/></robot>")
    with pytest.raises(ArmStructureError, match="hand-like"):
        kr.propose_arms(one_link)


@pytest.mark.parametrize("value", [0.0, 1.0, -0.5, 1.5, "half", True])
def test_a_near_share_outside_zero_to_one_is_refused(value: object) -> None:
    from kinretarget.specs import parse_spec

    table = {
        "name": "x",
        "urdf": "x.urdf",
        "base": "fixed",
        "arms": {"left": {"joints": ["a", "b", "c", "d"], "wrist_frame": "w"}},
        "collision": {"near_share": value},
    }
    with pytest.raises(RobotSpecError, match="near_share must be a share of the neutral distance between 0 and 1"):
        parse_spec(table, "x.toml")
    table["collision"] = {"near_share": 0.8}
    assert parse_spec(table, "x.toml").collision.near_share == 0.8
    table["collision"] = {}
    assert parse_spec(table, "x.toml").collision.near_share == 0.5
