"""Leg proposals for unknown URDFs: the bundled robots' legs found as their specs say, refusals with reasons.

Everything runs on the real URDFs of the bundled robots (G1, TALOS and Romeo from example-robot-data, the
project's HOAP and Cog), and on HOAP's URDF edited (feet renamed, a toe added, a hip joint locked).
"""

from __future__ import annotations

from pathlib import Path

import pinocchio as pin
import pytest

import kinretarget as kr
from kinretarget.errors import ArmStructureError, InvalidInputError, RobotModelError, UnknownNameError
from kinretarget.leg_proposal import MAX_HIP_OFFSET, LegProposal, propose_legs
from kinretarget.specs import get_spec

LEGGED = ["g1", "talos", "romeo", "hoap"]
SIDES = ("left", "right")


def _urdf(name: str) -> Path:
    spec = get_spec(name)
    return Path(spec.resolve(spec.urdf))


HOAP = _urdf("hoap")


def _edited(tmp_path: Path, *replacements: tuple[str, str]) -> Path:
    """HOAP's URDF with each ``(old, new)`` text replaced (each must occur)."""
    text = HOAP.read_text()
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new)
    out = tmp_path / "hoap_edited.urdf"
    out.write_text(text)
    return out


# -- the bundled legged robots ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", LEGGED)
def test_bundled_legs_are_proposed_as_their_specs(name: str) -> None:
    spec = get_spec(name)
    proposals = propose_legs(_urdf(name))
    assert list(proposals) == list(SIDES)
    assert {side: p.spec for side, p in proposals.items()} == dict(spec.legs)
    for side, p in proposals.items():
        assert isinstance(p, LegProposal) and p.side == side
        assert p.spec.joints[0] in p.reason and p.spec.joints[3] in p.reason and p.foot_link in p.reason
        assert p.chain[:4] == p.spec.joints and p.chain[4:6] == p.spec.ankle_joints


@pytest.mark.parametrize("name", LEGGED)
def test_bundled_proposals_measure_like_their_legs(name: str) -> None:
    model = pin.buildModelFromUrdf(str(_urdf(name)))
    for p in propose_legs(_urdf(name)).values():
        leg = kr.Arm.build(model, p.spec.chain, pin.neutral(model), name)
        assert p.thigh_length == pytest.approx(leg.upper_arm_length, abs=1e-6)
        assert p.shank_length == pytest.approx(leg.forearm_length, abs=1e-6)
        assert p.hip_offset == pytest.approx(leg.shoulder_offset, abs=1e-6)
        assert p.pelvis_distance < 0.5 * (p.thigh_length + p.shank_length)


def test_hip_offsets() -> None:
    # TALOS, Romeo and HOAP have spherical hips; G1's hip pitch axis passes 36 mm from the hip centre
    for name in ("talos", "romeo", "hoap"):
        assert all(p.hip_offset < 1e-9 for p in propose_legs(_urdf(name)).values())
    for p in propose_legs(_urdf("g1")).values():
        assert p.hip_offset == pytest.approx(0.0359, abs=1e-3)
        assert p.hip_offset < MAX_HIP_OFFSET * (p.thigh_length + p.shank_length)
        assert "35.9 mm" in p.reason


def test_facade_and_one_side() -> None:
    assert kr.propose_legs is propose_legs and kr.LegProposal is LegProposal
    both = propose_legs(HOAP)
    assert propose_legs(HOAP, sides="right") == {"right": both["right"]}
    assert propose_legs(HOAP, sides=("left",)) == {"left": both["left"]}
    assert propose_legs(HOAP, sides=("right", "left")) == both


@pytest.mark.parametrize("sides", [("middle",), (), ("left", "left")])
def test_bad_sides(sides: tuple[str, ...]) -> None:
    with pytest.raises(UnknownNameError if sides == ("middle",) else InvalidInputError):
        propose_legs(HOAP, sides=sides)


# -- how the feet are found ------------------------------------------------------------------------------


def test_unnamed_feet_are_the_lowest_leaf_links(tmp_path: Path) -> None:
    # no link is named foot, ankle, sole or toe: the feet are the lowest leaves (the hands are higher)
    urdf = _edited(tmp_path, ("_foot", "_pad"), ("_ankle_link", "_heel_link"))
    for side, p in propose_legs(urdf).items():
        leg = get_spec("hoap").legs[side]
        assert p.spec.joints == leg.joints and p.spec.ankle_joints == leg.ankle_joints
        assert (p.spec.ankle_frame, p.spec.foot_frame) == (f"{side}_heel_link", f"{side}_pad")
        assert p.foot_link == f"{side}_pad" and "lowest leaf link" in p.reason


def test_a_toe_joint_is_not_an_ankle_joint(tmp_path: Path) -> None:
    toe = """  <link name="left_toe"/>
  <joint name="left_toe_pitch" type="revolute">
    <parent link="left_foot"/>
    <child link="left_toe"/>
    <origin xyz="0.05 0.0 -0.02" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit effort="1.0" velocity="5.0" lower="-0.5" upper="0.5"/>
  </joint>
</robot>"""
    urdf = _edited(tmp_path, ("</robot>", toe))
    p = propose_legs(urdf)["left"]
    assert p.spec == get_spec("hoap").legs["left"]
    assert p.foot_link == "left_toe" and p.chain[-1] == "left_toe_pitch"
    assert "['left_toe_pitch'] are not ankle joints" in p.reason


def test_feet_on_one_side_only(tmp_path: Path) -> None:
    urdf = _edited(tmp_path, ("right_foot", "right_pad"), ("right_ankle_link", "right_heel_link"))
    with pytest.raises(ArmStructureError, match=r"no foot-like links .* on the right.*sides=\('left',\)"):
        propose_legs(urdf)
    assert propose_legs(urdf, sides=("left",))["left"].spec == get_spec("hoap").legs["left"]


# -- refusals --------------------------------------------------------------------------------------------


def test_an_upper_body_robot_has_no_legs() -> None:
    with pytest.raises(ArmStructureError) as info:
        propose_legs(_urdf("cog"))
    message = str(info.value)
    assert "cog.urdf: found no foot-like links" in message
    assert "foot/feet/ankle/sole/toe" in message and "lowest link" in message  # what was looked for
    assert "[legs.<side>]" in message  # and how to write the spec instead


def test_a_bad_path_raises_what_propose_arms_raises(tmp_path: Path) -> None:
    missing = tmp_path / "missing.urdf"
    garbage = tmp_path / "garbage.urdf"
    garbage.write_text("<robot name='x'><link name='a'></robot")
    for path in (missing, garbage):
        with pytest.raises(RobotModelError) as arms:
            kr.propose_arms(path)
        with pytest.raises(RobotModelError) as legs:
            propose_legs(path)
        assert type(legs.value) is type(arms.value)
        assert str(path.name) in str(legs.value)


def test_a_two_axis_hip_is_refused_with_its_windows(tmp_path: Path) -> None:
    urdf = _edited(
        tmp_path, ('<joint name="left_hip_yaw" type="revolute">', '<joint name="left_hip_yaw" type="fixed">')
    )
    with pytest.raises(ArmStructureError) as info:
        propose_legs(urdf)
    message = str(info.value)
    assert "hoap_edited.urdf left leg: no three joints followed by a knee and an ankle form a plausible leg" in message
    assert "(left_hip_roll, left_hip_pitch, left_knee_pitch) + knee left_ankle_pitch" in message
    assert "left_hip_pitch and left_knee_pitch have parallel axes" in message
    assert "[legs.<side>]" in message
    # the other leg is untouched
    assert propose_legs(urdf, sides=("right",))["right"].spec == get_spec("hoap").legs["right"]


def test_a_leg_without_an_ankle_is_refused(tmp_path: Path) -> None:
    urdf = _edited(
        tmp_path,
        ('<joint name="left_ankle_pitch" type="revolute">', '<joint name="left_ankle_pitch" type="fixed">'),
        ('<joint name="left_ankle_roll" type="revolute">', '<joint name="left_ankle_roll" type="fixed">'),
    )
    with pytest.raises(ArmStructureError, match="fewer than five revolute joints"):
        propose_legs(urdf, sides="left")


def test_a_model_lying_down_is_refused() -> None:
    # the human demonstrator is y up: its legs run along -y at the neutral posture, not down
    with pytest.raises(
        ArmStructureError, match=r"not a leg standing at the neutral posture \(or a model that is not z up\)"
    ):
        propose_legs(_urdf("human"))
