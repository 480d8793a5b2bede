"""What whole-body retargeting reads and writes: the legs in the robot specs, the leg keypoints of the skeleton
presets (the bundled CMU clip, a Mixamo rig, Bandai files), joint-trajectory files of format 2 (with a base)
and format 1 (without), and the bad files and values they refuse."""

from __future__ import annotations

import dataclasses
import itertools
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import SHARED

import kinretarget as kr
from kinretarget.demonstration import KEYPOINTS, LEG_KEYPOINTS, Demonstration
from kinretarget.errors import InvalidInputError, MotionFileError, RobotSpecError, UnknownNameError
from kinretarget.formats import BASE_COLUMNS, TRAJECTORY_FORMAT_VERSION
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.io.skeletons import SKELETONS
from kinretarget.specs import LegSpec, RobotSpec, get_spec, load_spec_file, parse_spec
from kinretarget.trajectory import JointTrajectory

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

LEGGED = ("g1", "talos", "romeo", "hoap")
SIDES = ("left", "right")
BANDAI = SHARED / "data" / "mocap" / "bandai"
ROBOTS = Path(__file__).resolve().parents[1] / "robots"


@cache
def robot(name: str) -> kr.Robot:
    return kr.load_robot(name)


# -- specs ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", LEGGED)
def test_bundled_legs_are_hip_knee_chains_with_their_feet_below(name: str) -> None:
    """Each leg: three hip rotations then the knee (a chain), the ankle frame after the knee, the two ankle
    joints after it, and the foot frame carried by the last ankle joint; the hips on their sides, below the
    shoulders; the torso and head joints are 1-dof joints of the model."""
    r = robot(name)
    model = r.model
    assert set(r.spec.legs) == set(SIDES) and set(r.legs) == set(SIDES)
    for side, spec in r.spec.legs.items():
        assert spec.side == side and len(spec.ankle_joints) == 2
        ids = [r.joint_id(j) for j in (*spec.joints, *spec.ankle_joints)]
        for parent, child in itertools.pairwise(ids):
            assert parent in list(model.supports[child]), (side, model.names[parent], model.names[child])
        assert all(model.joints[j].nq == 1 and model.joints[j].nv == 1 for j in ids)
        knee, last_ankle = ids[3], ids[-1]
        assert knee in list(model.supports[model.frames[r.frame_id(spec.ankle_frame)].parentJoint])
        assert model.frames[r.frame_id(spec.foot_frame)].parentJoint in range(last_ankle, model.njoints)
        assert last_ankle in list(model.supports[model.frames[r.frame_id(spec.foot_frame)].parentJoint])
        leg = r.legs[side]
        assert leg.joint_names == spec.joints and leg.wrist_frame == spec.ankle_frame
        assert 0.05 < leg.upper_arm_length < 0.6 and 0.05 < leg.forearm_length < 0.6
        assert np.sign(leg.shoulder[1]) == (1.0 if side == "left" else -1.0)
        assert leg.shoulder[2] < r.arms[side].shoulder[2] - 0.1
        assert spec.chain.wrist_frame == spec.ankle_frame and spec.chain.joints == spec.joints
    for joint in (*r.spec.torso, *r.spec.head):
        assert model.joints[r.joint_id(joint)].nq == 1
    # the legs are the same measured on either robot instance
    assert r.legs["left"].upper_arm_length == pytest.approx(kr.load_robot(name).legs["left"].upper_arm_length)


@pytest.mark.parametrize("name", ["cog", "icub", "human"])
def test_robots_whose_spec_names_no_legs_have_none(name: str) -> None:
    r = robot(name)
    assert dict(r.spec.legs) == {} and r.legs == {}
    with pytest.raises(UnknownNameError, match="unknown leg 'left'"):
        r.legs["left"]


def test_a_user_robot_from_a_urdf_gets_the_legs_it_is_given() -> None:
    spec = get_spec("talos")
    user = kr.Robot.from_urdf(
        spec.resolve(spec.urdf), spec.arms, legs=spec.legs, torso=spec.torso, neutral=spec.neutral, name="my_talos"
    )
    assert user.spec.legs == spec.legs and user.spec.torso == spec.torso
    for side in SIDES:
        mine, bundled = user.legs[side], robot("talos").legs[side]
        assert mine.joint_names == bundled.joint_names
        np.testing.assert_allclose(mine.shoulder, bundled.shoulder, atol=1e-12)
        assert mine.upper_arm_length == pytest.approx(bundled.upper_arm_length, abs=1e-12)
    assert kr.Robot.from_urdf(spec.resolve(spec.urdf), spec.arms, neutral=spec.neutral).legs == {}


def test_leg_specs_refuse_malformed_legs() -> None:
    hips = ("a", "b", "c", "knee")
    ok = LegSpec("left", hips, "ankle", ("ap", "ar"), "foot")
    assert ok.chain.side == "left" and ok.chain.joints == hips
    cases = [
        (dict(side="middle"), "leg side 'middle'"),
        (dict(joints=("a", "b", "knee")), "four distinct joints"),
        (dict(joints=("a", "a", "c", "knee")), "four distinct joints"),
        (dict(ankle_joints=("ap", "knee")), "must be distinct and not among"),
        (dict(ankle_joints=("ap", "ap")), "must be distinct"),
    ]
    for change, message in cases:
        with pytest.raises(RobotSpecError, match=message):
            dataclasses.replace(ok, **change)
    spec = get_spec("hoap")
    with pytest.raises(RobotSpecError, match="leg keyed 'right' says it is 'left'"):
        dataclasses.replace(spec, legs={"right": spec.legs["left"]})


def _hoap_table() -> dict:
    return tomllib.loads((ROBOTS / "hoap.toml").read_text())


def test_parse_spec_reads_and_checks_the_legs_tables(tmp_path: Path) -> None:
    table = _hoap_table()
    assert parse_spec(table).legs == get_spec("hoap").legs
    no_ankles = _hoap_table()
    del no_ankles["legs"]["left"]["ankle_joints"]
    assert parse_spec(no_ankles).legs["left"].ankle_joints == ()  # optional
    no_legs = _hoap_table()
    del no_legs["legs"]
    assert dict(parse_spec(no_legs).legs) == {}
    for key in ("joints", "ankle_frame", "foot_frame"):
        broken = _hoap_table()
        del broken["legs"]["right"][key]
        with pytest.raises(RobotSpecError, match=rf"\[legs.right\]: missing required key '{key}'"):
            parse_spec(broken, source="hoap.toml")
    odd = _hoap_table()
    odd["legs"]["middle"] = odd["legs"].pop("left")
    with pytest.raises(RobotSpecError, match="leg side 'middle'"):
        parse_spec(odd)
    # a spec file with a leg whose joint the URDF lacks: the robot says which
    text = (ROBOTS / "hoap.toml").read_text().replace('"left_knee_pitch"]', '"left_knee_typo"]', 1)
    assert text != (ROBOTS / "hoap.toml").read_text()
    path = tmp_path / "hoap.toml"
    path.write_text(text.replace('urdf = "hoap.urdf"', f'urdf = "{ROBOTS / "hoap.urdf"}"'))
    spec = load_spec_file(path)
    assert spec.legs["left"].joints[3] == "left_knee_typo"
    with pytest.raises(UnknownNameError, match="left_knee_typo"):
        kr.Robot.from_spec(spec)


def test_robot_spec_keeps_legs_torso_and_head() -> None:
    spec = get_spec("talos")
    assert spec.torso == ("torso_1_joint", "torso_2_joint") and spec.head == ("head_1_joint", "head_2_joint")
    assert get_spec("hoap").torso == () and get_spec("hoap").head == ()
    bare = RobotSpec(name="x", description="", urdf="x.urdf", base="free", arms=spec.arms)
    assert dict(bare.legs) == {} and bare.torso == () and bare.head == ()


# -- skeleton presets and leg keypoints -------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("preset", "expected"),
    [
        (
            "cmu",
            ("LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase"),
        ),
        ("bandai", ("UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L", "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R")),
        (
            "mixamo",
            tuple(
                f"mixamorig:{side}{part}" for side in ("Left", "Right") for part in ("UpLeg", "Leg", "Foot", "ToeBase")
            ),
        ),
    ],
)
def test_presets_name_the_leg_keypoints(preset: str, expected: tuple[str, ...]) -> None:
    keypoints = SKELETONS[preset].keypoints
    assert tuple(keypoints[k] for k in LEG_KEYPOINTS) == tuple((name,) for name in expected)
    assert set(KEYPOINTS) <= set(keypoints)


def test_plug_in_gait_has_no_legs() -> None:
    assert not set(LEG_KEYPOINTS) & set(SKELETONS["plug-in-gait"].keypoints)


def _assert_plausible_legs(demo: Demonstration) -> None:
    """A standing person's legs: hips above knees above ankles, left on the left, toes ahead, human lengths."""
    assert set(LEG_KEYPOINTS) <= set(demo.names)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        hip, knee, ankle, toe = (demo.in_body_frame(f"{side}_{p}") for p in ("hip", "knee", "ankle", "toe"))
        assert np.median(hip[:, 2]) > np.median(knee[:, 2]) > np.median(ankle[:, 2]) > np.median(toe[:, 2]) - 0.05
        assert np.median(hip[:, 1]) * sign > 0.03  # the left hip on the left
        assert np.median(toe[:, 0] - ankle[:, 0]) > 0.05  # the toes ahead of the ankle
        thigh = np.median(np.linalg.norm(knee - hip, axis=1))
        shin = np.median(np.linalg.norm(ankle - knee, axis=1))
        assert 0.25 < thigh < 0.6 and 0.25 < shin < 0.6, (thigh, shin)
    width = np.median(np.linalg.norm(demo["left_hip"] - demo["right_hip"], axis=1))
    assert 0.1 < width < 0.4


def test_bundled_clip_has_plausible_legs_in_the_canonical_order() -> None:
    demo = read_demonstration(bundled_clip())
    assert demo.skeleton == "cmu"
    assert demo.names[: len(KEYPOINTS) + len(LEG_KEYPOINTS)] == KEYPOINTS + LEG_KEYPOINTS
    _assert_plausible_legs(demo)


_Rig = tuple[str, tuple[float, float, float], list]  # a joint: its name, offset and children


def _emit(joint: _Rig, depth: int) -> str:
    name, offset, children = joint
    pad = "  " * depth
    inner = (
        "".join(_emit(c, depth + 1) for c in children)
        or f"{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 0 5\n{pad}  }}\n"
    )
    return (
        f"{pad}JOINT mixamorig:{name}\n{pad}{{\n{pad}  OFFSET {offset[0]} {offset[1]} {offset[2]}\n"
        f"{pad}  CHANNELS 3 Zrotation Xrotation Yrotation\n{inner}{pad}}}\n"
    )


def _chain(parts: list[tuple[str, tuple[float, float, float]]], tail: list | None = None) -> _Rig:
    """Joints each the child of the one before; ``tail`` the last one's children."""
    joint: _Rig = (parts[-1][0], parts[-1][1], tail or [])
    for name, offset in reversed(parts[:-1]):
        joint = (name, offset, [joint])
    return joint


def _mixamo_bvh(frames: int = 3) -> str:
    """A Mixamo-named rig in centimetres, y up, facing +z (its left at +x), standing with its arms down; the
    root walks 1 cm per frame along z."""
    upper: list = [_chain([("Neck", (0, 20, 0)), ("Head", (0, 10, 0))])]
    legs: list = []
    for side, x in (("Left", 1), ("Right", -1)):
        upper.append(
            _chain(
                [
                    (f"{side}Shoulder", (6 * x, 15, 0)),
                    (f"{side}Arm", (12 * x, 0, 0)),
                    (f"{side}ForeArm", (0, -28, 0)),
                    (f"{side}Hand", (0, -26, 0)),
                ]
            )
        )
        legs.append(
            _chain(
                [
                    (f"{side}UpLeg", (9 * x, -5, 0)),
                    (f"{side}Leg", (0, -40, 0)),
                    (f"{side}Foot", (0, -40, 0)),
                    (f"{side}ToeBase", (0, -6, 12)),
                ]
            )
        )
    spine = _chain([("Spine", (0, 10, 0)), ("Spine1", (0, 10, 0)), ("Spine2", (0, 10, 0))], upper)
    children = [spine, *legs]
    body = "".join(_emit(c, 1) for c in children)
    n_joints = 1 + body.count("JOINT ")
    hierarchy = (
        "HIERARCHY\nROOT mixamorig:Hips\n{\n  OFFSET 0 0 0\n"
        "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n" + body + "}\n"
    )
    rows = "\n".join(" ".join(["0", "95", str(f)] + ["0"] * (3 * n_joints)) for f in range(frames))
    return hierarchy + f"MOTION\nFrames: {frames}\nFrame Time: 0.0333333\n{rows}\n"


def test_a_mixamo_rig_is_read_with_its_legs(tmp_path: Path) -> None:
    path = tmp_path / "mixamo.bvh"
    path.write_text(_mixamo_bvh())
    demo = read_demonstration(path)
    assert demo.skeleton == "mixamo"
    expected = {  # metres, z up, x forward, y left (the rig faces +x already)
        "left_hip": (0.0, 0.09, 0.90),
        "left_knee": (0.0, 0.09, 0.50),
        "left_ankle": (0.0, 0.09, 0.10),
        "left_toe": (0.12, 0.09, 0.04),
        "right_hip": (0.0, -0.09, 0.90),
        "right_toe": (0.12, -0.09, 0.04),
    }
    for name, p in expected.items():
        got = demo[name] - demo["pelvis"] + np.array([0.0, 0.0, 0.95])
        np.testing.assert_allclose(got, np.tile(p, (demo.n_frames, 1)), atol=1e-9, err_msg=name)
    _assert_plausible_legs(demo)


@pytest.mark.skipif(not BANDAI.is_dir(), reason=f"the Bandai mocap files are not in {BANDAI} (shared data)")
def test_bandai_files_are_read_with_their_legs() -> None:
    files = sorted(BANDAI.glob("dataset-2/*.bvh"))[:2] + sorted(BANDAI.glob("dataset-1/*.bvh"))[:1]
    assert files
    for path in files:
        demo = read_demonstration(path)
        assert demo.skeleton == "bandai"
        _assert_plausible_legs(demo)


# -- joint trajectories: format 2 and format 1 -------------------------------------------------------------------
def _moving_base(name: str, T: int = 25, seed: int = 2) -> tuple[kr.Robot, np.ndarray]:
    """Configurations with a base that moves and turns at random (unit quaternions from numpy) and joints
    at random within their limits."""
    r = robot(name)
    rng = np.random.default_rng(seed)
    Q = np.tile(r.q_neutral, (T, 1))
    Q[:, :3] = rng.normal(size=(T, 3))
    quat = rng.normal(size=(T, 4))
    Q[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    lower = np.clip(r.model.lowerPositionLimit[7:], -3.0, 3.0)
    upper = np.clip(r.model.upperPositionLimit[7:], -3.0, 3.0)
    Q[:, 7:] = rng.uniform(lower, upper, (T, r.model.nq - 7))
    return r, Q


def test_format_2_files_hold_the_base(tmp_path: Path) -> None:
    r, Q = _moving_base("hoap")
    T = Q.shape[0]
    trajectory = JointTrajectory.from_configurations(r, np.arange(T) / 30.0, Q, with_base=True)
    assert trajectory.base is not None and trajectory.base.shape == (T, 7)
    np.testing.assert_allclose(trajectory.base, Q[:, :7], atol=1e-15)
    np.testing.assert_allclose(trajectory.configurations(r), Q, atol=1e-15)
    with np.load(trajectory.save(tmp_path / "t.npz")) as z:
        assert int(z["format_version"]) == TRAJECTORY_FORMAT_VERSION == 2
        assert np.array_equal(z["base"], trajectory.base)
    lines = trajectory.save(tmp_path / "t.csv").read_text().splitlines()
    assert lines[0] == "# robot: hoap; arms: left,right; format: 2"
    assert lines[1].split(",")[: 1 + len(BASE_COLUMNS)] == ["time", *BASE_COLUMNS]
    for suffix in ("npz", "csv"):
        back = JointTrajectory.load(tmp_path / f"t.{suffix}")
        assert back.base is not None
        np.testing.assert_allclose(back.base, trajectory.base, atol=1e-15)
        assert np.array_equal(back.positions, trajectory.positions)
        np.testing.assert_allclose(back.configurations(r), Q, atol=1e-15)
        # the base places the robot: its FK is the configurations'
        data = r.model.createData()
        pin.framesForwardKinematics(r.model, data, back.configurations(r)[7])
        assert data.oMf[r.frame_id("left_foot")].isApprox(_foot_placement(r, Q[7]), 1e-12)


def _foot_placement(r: kr.Robot, q: np.ndarray) -> pin.SE3:
    data = r.model.createData()
    pin.framesForwardKinematics(r.model, data, q)
    return data.oMf[r.frame_id("left_foot")].copy()


@pytest.mark.parametrize("suffix", ["npz", "csv"])
def test_format_2_round_trip_keeps_a_turning_base_bit_identical(suffix: str, tmp_path: Path) -> None:
    r, Q = _moving_base("hoap", T=200)
    trajectory = JointTrajectory.from_configurations(r, np.arange(200) / 30.0, Q, with_base=True)
    back = JointTrajectory.load(trajectory.save(tmp_path / f"t.{suffix}"))
    assert back.base is not None and trajectory.base is not None
    assert np.array_equal(back.base, trajectory.base)


def test_format_1_is_written_without_a_base_and_still_read(tmp_path: Path) -> None:
    r, Q = _moving_base("hoap", T=6)
    arms_only = JointTrajectory.from_configurations(r, np.arange(6) / 30.0, Q)
    assert arms_only.base is None
    with np.load(arms_only.save(tmp_path / "a.npz")) as z:
        assert "format_version" not in z and "base" not in z
    lines = arms_only.save(tmp_path / "a.csv").read_text().splitlines()
    assert lines[0] == "# robot: hoap; arms: left,right" and not lines[1].startswith("time,base_x")
    for suffix in ("npz", "csv"):
        back = JointTrajectory.load(tmp_path / f"a.{suffix}")
        assert back.base is None and np.array_equal(back.positions, arms_only.positions)
        Q_back = back.configurations(r)
        assert np.array_equal(Q_back[:, :7], np.tile(r.q_neutral[:7], (6, 1)))  # the neutral base
        assert np.array_equal(Q_back[:, 7:], Q[:, 7:])
    # a format-1 CSV as an earlier kinretarget wrote it (no format field, no base columns)
    names = [n for n, *_ in kr.trajectory.robot_joints(r)]
    rows = [
        ",".join(["0"] + ["0.125"] * len(names) + ["0", "1"]),
        ",".join(["0.5"] + ["-0.25"] * len(names) + ["2", "0"]),
    ]
    old = tmp_path / "old.csv"
    old.write_text(
        "\n".join(["# robot: hoap; arms: left,right", ",".join(["time", *names, "status_left", "status_right"]), *rows])
        + "\n"
    )
    back = JointTrajectory.load(old)
    assert back.base is None and back.robot == "hoap" and back.status.tolist() == [[0, 1], [2, 0]]
    assert np.array_equal(back.positions[1], np.full(len(names), -0.25))
    # and a format-1 .npz (no format_version, no base)
    np.savez(tmp_path / "old.npz", **_npz_fields(arms_only))
    assert JointTrajectory.load(tmp_path / "old.npz").base is None


def _npz_fields(t: JointTrajectory) -> dict[str, np.ndarray]:
    return {
        "time": t.time,
        "joint_names": np.array(t.joint_names, dtype=str),
        "positions": t.positions,
        "robot": np.array(t.robot, dtype=str),
        "arms": np.array(t.arms, dtype=str),
        "status": t.status,
    }


def test_slowing_a_whole_body_trajectory_keeps_its_base() -> None:
    r, Q = _moving_base("hoap", T=12)
    trajectory = JointTrajectory.from_configurations(r, np.arange(12) / 30.0, Q, with_base=True)
    assert trajectory.speed_ratio(r) > 1.0  # random joints: it must be slowed
    for slowed in (trajectory.slowed_to_limits(r), trajectory.retimed_to_limits(r)):
        assert slowed.time[-1] > trajectory.time[-1]
        assert slowed.base is not None and np.array_equal(slowed.base, trajectory.base)


# -- bad bases and bad files ---------------------------------------------------------------------------------
def _fields(T: int = 4) -> dict:
    r = robot("hoap")
    names = tuple(n for n, *_ in kr.trajectory.robot_joints(r))
    base = np.tile([0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0], (T, 1))
    return {
        "time": np.arange(T) / 30.0,
        "joint_names": names,
        "positions": np.zeros((T, len(names))),
        "robot": "hoap",
        "base": base,
    }


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda b: b[:, :6], r"base must be \(T, 7\) = \(4, 7\)"),
        (lambda b: b[:3], r"base must be \(T, 7\) = \(4, 7\)"),
        (lambda b: b[0], r"base must be \(T, 7\)"),
        (lambda b: np.where(np.arange(7) == 1, np.nan, b), "finite values"),
        (lambda b: np.where(np.arange(7) == 6, 2.0, b), "unit length; frames"),
        (lambda b: np.where(np.arange(7) >= 3, 0.0, b), "unit length"),
        (lambda b: "level", "base must be an array of numbers"),
    ],
)
def test_a_bad_base_is_refused(change: object, message: str) -> None:
    fields = _fields()
    fields["base"] = change(fields["base"])  # type: ignore[operator]
    with pytest.raises(InvalidInputError, match=message):
        JointTrajectory(**fields)


def test_a_nearly_unit_quaternion_is_normalised_and_a_fixed_base_has_no_base() -> None:
    fields = _fields()
    fields["base"][:, 6] = 1.0 + 5e-4
    t = JointTrajectory(**fields)
    assert t.base is not None and np.allclose(np.linalg.norm(t.base[:, 3:], axis=1), 1.0, atol=1e-15)
    assert not t.base.flags.writeable
    cog = robot("cog")
    Q = np.tile(cog.q_neutral, (3, 1))
    with pytest.raises(InvalidInputError, match="'cog' has a fixed base"):
        JointTrajectory.from_configurations(cog, np.arange(3) / 30.0, Q, with_base=True)


def _saved(tmp_path: Path, suffix: str) -> Path:
    return JointTrajectory(**_fields()).save(tmp_path / f"t.{suffix}")


def test_a_format_2_csv_with_a_wrong_base_header_is_refused(tmp_path: Path) -> None:
    lines = _saved(tmp_path, "csv").read_text().splitlines()
    header = lines[1].split(",")
    for wrong in (
        ["time", "base_x", "base_y", "base_z", "base_qw", "base_qx", "base_qy", "base_qz", *header[8:]],  # w first
        ["time", "base_x", "base_y", "base_h", "base_qx", "base_qy", "base_qz", "base_qw", *header[8:]],  # no z
        ["time", *(f"q{k}" for k in range(7)), *header[8:]],  # no base columns
    ):
        path = tmp_path / "wrong.csv"
        path.write_text("\n".join([lines[0], ",".join(wrong), *lines[2:]]) + "\n")
        with pytest.raises(MotionFileError, match="format-2 header starts with time,base_x"):
            JointTrajectory.load(path)
    # a format this version does not know, and a base that is no unit quaternion
    path = tmp_path / "future.csv"
    path.write_text("\n".join([lines[0].replace("format: 2", "format: 3"), *lines[1:]]) + "\n")
    with pytest.raises(MotionFileError, match="format '3' is not 1 or 2"):
        JointTrajectory.load(path)
    path = tmp_path / "long.csv"
    rows = [row.split(",") for row in lines[2:]]
    rows[2][7] = "3"  # base_qw of frame 2
    path.write_text("\n".join([lines[0], lines[1], *(",".join(r) for r in rows)]) + "\n")
    with pytest.raises(MotionFileError, match=r"long.csv: .*unit length; frames \[?2"):
        JointTrajectory.load(path)


def test_a_format_2_npz_that_does_not_fit_is_refused(tmp_path: Path) -> None:
    saved = _saved(tmp_path, "npz")
    with np.load(saved) as z:
        members = {k: z[k] for k in z.files}
    cases = [
        ({k: v for k, v in members.items() if k != "base"}, "format 2 without a base"),
        ({k: v for k, v in members.items() if k != "format_version"}, "format 1 with a base"),
        ({**members, "format_version": np.array(3)}, "format 3 with a base"),
        ({**members, "base": members["base"][:, :6]}, r"base must be \(T, 7\)"),
    ]
    for k, (arrays, message) in enumerate(cases):
        path = tmp_path / f"bad{k}.npz"
        np.savez(path, **arrays)
        with pytest.raises(MotionFileError, match=message):
            JointTrajectory.load(path)
    assert JointTrajectory.load(saved).base is not None
