"""Demonstration readers on real motion: BVH (CMU, Bandai), C3D written from the CMU clip, arrays; presets; fuzz."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import ezc3d
import numpy as np
import pytest
from conftest import SHARED
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kinretarget.demonstration import KEYPOINTS
from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.io import (
    SKELETONS,
    Demonstration,
    Skeleton,
    bundled_clip,
    detect_skeleton,
    get_skeleton,
    list_skeletons,
    read_bvh,
    read_c3d_markers,
    read_demonstration,
)
from kinretarget.io.skeletons import HAND_KEYPOINTS

BUNDLED = bundled_clip()
BANDAI = SHARED / "data" / "mocap" / "bandai"
WAVE_LEFT = BANDAI / "dataset-2" / "dataset-2_wave-left-hand_normal_001.bvh"
needs_bandai = pytest.mark.skipif(
    not WAVE_LEFT.is_file(), reason=f"the Bandai gestures are not in {BANDAI} (../shared/data beside this checkout)"
)


@pytest.fixture(scope="module")
def cmu() -> Demonstration:
    return read_demonstration(BUNDLED)


def _above(demo: Demonstration, keypoint: str) -> float:
    """Share of frames with the keypoint above the head."""
    return float(np.mean(demo[keypoint][:, 2] > demo["head"][:, 2]))


def _with_feet(preset: str, toes: tuple[str, str], ankles: tuple[str, str]) -> Skeleton:
    """A preset plus the feet as extra keypoints: the toes are ahead of the ankles in a body facing +x."""
    s = get_skeleton(preset)
    extra = {"left_toes": (toes[0],), "right_toes": (toes[1],), "left_ankle": (ankles[0],), "right_ankle": (ankles[1],)}
    return Skeleton(name=f"{preset}+feet", keypoints={**s.keypoints, **extra}, scale=s.scale, up=s.up)


# -- BVH: the bundled CMU clip -----------------------------------------------------------------------------
def test_cmu_clip_known_values(cmu: Demonstration) -> None:
    assert cmu.skeleton == "cmu" and cmu.source == str(BUNDLED)
    assert cmu.n_frames == 3028 and cmu.calibration_frames == 0  # 3029 in the file; frame 0 is a T-pose
    assert cmu.time[0] == pytest.approx(0.0083333, rel=1e-12)  # dropped, not shifted
    assert cmu.frame_rate == pytest.approx(120.0, rel=1e-4)
    np.testing.assert_allclose(np.diff(cmu.time), 0.0083333, rtol=1e-12)
    assert set(cmu.names) == {
        "pelvis",
        "torso",
        "neck",
        "head",
        "left_shoulder",
        "left_elbow",
        "left_wrist",
        "right_shoulder",
        "right_elbow",
        "right_wrist",
        *(f"{side}_{part}" for side in ("left", "right") for part in ("hip", "knee", "ankle", "toe")),
        *(f"{side}_{part}" for side in ("left", "right") for part in ("hand_tip", "thumb")),  # HAND_KEYPOINTS
    }


def test_cmu_scale_gives_human_arms(cmu: Demonstration) -> None:
    assert SKELETONS["cmu"].scale == pytest.approx((1 / 0.45) * 2.54 / 100, rel=1e-12)
    for side in ("left", "right"):
        upper, fore = cmu.arm_lengths(side)
        assert 0.25 < upper < 0.35, (side, upper)
        assert 0.20 < fore < 0.30, (side, fore)
    # rigid bones: the shoulder-elbow distance is the same in every frame
    d = np.linalg.norm(cmu["left_elbow"] - cmu["left_shoulder"], axis=1)
    assert np.ptp(d) < 1e-9


def test_cmu_axes_up_left_and_forward(cmu: Demonstration) -> None:
    # up: the head is above the pelvis in every frame, by about a torso
    rise = cmu["head"][:, 2] - cmu["pelvis"][:, 2]
    assert (rise > 0.2).all()
    # left is +y and the shoulder line runs along y in the first frame: the person faces +x
    d0 = cmu["left_shoulder"][0] - cmu["right_shoulder"][0]
    assert d0[1] > 0.3 and abs(d0[0]) < 1e-9
    R_world_body, _ = cmu.body_frames()
    np.testing.assert_allclose(R_world_body[0], np.eye(3), atol=1e-12)


def test_cmu_toes_point_forward() -> None:
    # the feet are a facing cue the arms do not give: read them as extra keypoints
    demo = read_demonstration(BUNDLED, _with_feet("cmu", ("LeftToeBase", "RightToeBase"), ("LeftFoot", "RightFoot")))
    for side in ("left", "right"):
        ahead = demo[f"{side}_toes"][0, 0] - demo[f"{side}_ankle"][0, 0]
        assert ahead > 0.05, side
        ahead_body = demo.in_body_frame(f"{side}_toes")[:, 0] - demo.in_body_frame(f"{side}_ankle")[:, 0]
        assert np.mean(ahead_body > 0) > 0.95, side


def test_cmu_hands_above_the_head(cmu: Demonstration) -> None:
    # the data's README: right hand above the head in about 39 % of frames, left hand in about 18 %
    assert _above(cmu, "right_wrist") == pytest.approx(0.39, abs=0.02)
    assert _above(cmu, "left_wrist") == pytest.approx(0.18, abs=0.02)


def test_face_forward_false_keeps_the_file_heading(cmu: Demonstration) -> None:
    raw = read_demonstration(BUNDLED, face_forward=False)
    motion = read_bvh(BUNDLED)
    P = motion.positions()[1:] * SKELETONS["cmu"].scale  # without the T-pose frame 0, and not turned either
    # y-up (x, y, z) becomes z-up (z, x, y): a rotation, not a mirror
    np.testing.assert_allclose(raw["left_wrist"], P[:, motion.index("LeftHand")][:, [2, 0, 1]], atol=1e-12)
    # the two differ by one turn about z: the same shape, the same heights
    np.testing.assert_allclose(raw["head"][:, 2], cmu["head"][:, 2], atol=1e-12)
    np.testing.assert_allclose(raw.in_body_frame("left_wrist"), cmu.in_body_frame("left_wrist"), atol=1e-9)


def test_mapping_equals_the_preset(cmu: Demonstration) -> None:
    mapping = {k: v[0] for k, v in SKELETONS["cmu"].keypoints.items()}
    custom = read_demonstration(BUNDLED, mapping, scale=SKELETONS["cmu"].scale, up="y")
    assert custom.skeleton == "custom"
    for name in custom.names:
        np.testing.assert_array_equal(custom[name], cmu[name])
    # a mapping names what it reads: the preset's hand keypoints come with the preset alone
    assert set(cmu.names) - set(custom.names) == set(HAND_KEYPOINTS["cmu"])


def test_mapping_needs_units_and_required_keypoints() -> None:
    mapping = {k: v[0] for k, v in SKELETONS["cmu"].keypoints.items()}
    with pytest.raises(InvalidInputError, match=r"scale=.*up="):
        read_demonstration(BUNDLED, mapping)
    del mapping["left_elbow"]
    with pytest.raises(InvalidInputError, match="left_elbow"):
        read_demonstration(BUNDLED, mapping, scale=0.05, up="y")


def test_wrong_scale_or_up_is_refused() -> None:
    with pytest.raises(MotionFileError, match=r"not a human arm.*scale="):
        read_demonstration(BUNDLED, "cmu", scale=1.0)
    with pytest.raises(MotionFileError, match=r"trunk \(pelvis to neck\) is upright in only \d+ %.*up="):
        read_demonstration(BUNDLED, "cmu", up="z")


def test_mirrored_labels_are_refused() -> None:
    # left_* read from the right-side joints: the shoulder line turns the person round, the toes point back
    s = get_skeleton("cmu")
    swapped = {k.replace("left", "L").replace("right", "left").replace("L", "right"): v for k, v in s.keypoints.items()}
    mirrored = Skeleton("swapped", swapped, s.scale, s.up, front=s.front, back=s.back)
    with pytest.raises(MotionFileError, match="faces backward"):
        read_demonstration(BUNDLED, mirrored)


# -- BVH: Bandai ---------------------------------------------------------------------------------------
@needs_bandai
def test_bandai_wave_left_hand() -> None:
    demo = read_demonstration(WAVE_LEFT)
    assert demo.skeleton == "bandai"
    assert demo.frame_rate == pytest.approx(30.0, rel=1e-4)
    # centimetres: a standing adult, human arms
    head_height = float(np.median(demo["head"][:, 2]))
    assert head_height > 1.3 and head_height < 1.9
    for side in ("left", "right"):
        upper, fore = demo.arm_lengths(side)
        assert 0.2 < upper < 0.35 and 0.18 < fore < 0.3, (side, upper, fore)
    # the LEFT wrist goes above the head, the right one never
    assert _above(demo, "left_wrist") > 0.5
    assert _above(demo, "right_wrist") == 0.0
    d0 = demo["left_shoulder"][0] - demo["right_shoulder"][0]
    assert d0[1] > 0.1 and abs(d0[0]) < 1e-9


@needs_bandai
def test_bandai_toes_point_forward() -> None:
    demo = read_demonstration(WAVE_LEFT, _with_feet("bandai", ("Toes_L", "Toes_R"), ("Foot_L", "Foot_R")))
    for side in ("left", "right"):
        assert demo[f"{side}_toes"][0, 0] - demo[f"{side}_ankle"][0, 0] > 0.05, side


@needs_bandai
def test_bandai_one_hand_gestures_use_the_named_hand() -> None:
    files = sorted((BANDAI / "dataset-2").glob("dataset-2_*-hand_*_00[12].bvh"))
    files = [f for f in files if "both" not in f.name]
    assert len(files) >= 40
    for f in files:
        demo = read_demonstration(f)
        side, other = ("left", "right") if "left-hand" in f.name else ("right", "left")
        # the gesturing wrist rises far higher than the other in every style, even the tired ones
        lift = demo[f"{side}_wrist"][:, 2].max() - demo[f"{other}_wrist"][:, 2].max()
        assert lift > 0.35, (f.name, lift)
        assert (demo["head"][:, 2] > demo["pelvis"][:, 2]).all(), f.name


# -- skeleton presets ----------------------------------------------------------------------------------
def test_registry_is_sorted_and_complete() -> None:
    assert list_skeletons() == sorted(list_skeletons())
    assert {"bandai", "cmu", "mixamo", "plug-in-gait"} <= set(list_skeletons())
    assert SKELETONS["bandai"].keypoints["left_shoulder"] == ("UpperArm_L",)  # the joint centre, not the clavicle
    assert SKELETONS["plug-in-gait"].keypoints["left_wrist"] == ("LWRA", "LWRB")
    assert SKELETONS["plug-in-gait"].scale == 0.001 and SKELETONS["plug-in-gait"].up == "z"
    assert SKELETONS["mixamo"].scale == 0.01 and SKELETONS["bandai"].scale == 0.01
    with pytest.raises(UnknownNameError, match="'plug-in-gait'"):
        get_skeleton("vicon")


@pytest.mark.parametrize("name", sorted(SKELETONS))
def test_each_preset_is_detected_from_its_own_names(name: str) -> None:
    names = ["Distractor", *SKELETONS[name].source_names, "Other"]
    assert detect_skeleton(names).name == name
    # exporters put a namespace in front (Vicon "Subject:LASI", Mixamo "mixamorig1:Hips")
    prefixed = [f"Sub01:{n.split(':')[-1]}" for n in names]
    assert detect_skeleton(prefixed).name == name


def test_unknown_skeleton_lists_names_and_the_mapping() -> None:
    names = ["Pelvis", "Chest", "Skull", "UpArm_L", "LoArm_L", "Wrist_L"]
    with pytest.raises(MotionFileError) as info:
        detect_skeleton(names, source="x.bvh")
    message = str(info.value)
    assert "x.bvh" in message and "'UpArm_L'" in message and "'Skull'" in message
    assert "skeleton={" in message and "scale=" in message and "up=" in message and "Skeleton(" in message


def test_skeleton_validation() -> None:
    good = dict(SKELETONS["cmu"].keypoints)
    with pytest.raises(InvalidInputError, match="up must be"):
        Skeleton("s", good, 0.01, "x")
    with pytest.raises(InvalidInputError, match="scale"):
        Skeleton("s", good, -1.0, "y")
    with pytest.raises(InvalidInputError, match="pelvis or torso"):
        Skeleton("s", {k: v for k, v in good.items() if k not in ("pelvis", "torso")}, 0.01, "y")
    with pytest.raises(InvalidInputError, match="both front and back"):
        Skeleton("s", good, 0.01, "y", front=("LeftToeBase",))


# -- C3D written from the CMU clip -----------------------------------------------------------------------
_YAW = 2.0  # [rad] the lab's heading of the demonstrator, undone by the reader


def _pig_markers(demo: Demonstration) -> dict[str, np.ndarray]:
    """Plug-in Gait markers [m] placed around the CMU joints so that each preset keypoint is that joint."""
    R_world_body, _ = demo.body_frames()
    f, left = R_world_body[:, :, 0], R_world_body[:, :, 1]
    pelvis, torso, neck, head = (demo[k] for k in ("pelvis", "torso", "neck", "head"))
    m = {
        "LASI": pelvis + 0.10 * f + 0.12 * left,
        "RASI": pelvis + 0.10 * f - 0.12 * left,
        "LPSI": pelvis - 0.10 * f + 0.05 * left,
        "RPSI": pelvis - 0.10 * f - 0.05 * left,
        "C7": neck - 0.06 * f,
        "CLAV": neck + 0.06 * f,
        "STRN": 2 * torso - neck + 0.08 * f,
        "T10": 2 * torso - neck - 0.08 * f,
        "LFHD": head + 0.08 * f + 0.07 * left,
        "RFHD": head + 0.08 * f - 0.07 * left,
        "LBHD": head - 0.08 * f + 0.07 * left,
        "RBHD": head - 0.08 * f - 0.07 * left,
        "LKNE": pelvis - 0.45 * R_world_body[:, :, 2],  # a marker the preset does not read
    }
    for s, side in (("L", "left"), ("R", "right")):
        m[f"{s}SHO"] = demo[f"{side}_shoulder"]
        m[f"{s}ELB"] = demo[f"{side}_elbow"]
        m[f"{s}WRA"] = demo[f"{side}_wrist"] + 0.025 * f
        m[f"{s}WRB"] = demo[f"{side}_wrist"] - 0.025 * f
    return m


def _write_c3d(
    path: Path,
    markers: dict[str, np.ndarray],
    *,
    units: str = "mm",
    unit_m: float = 1e-3,
    mirror: bool = False,
    residual_gaps: dict[str, list[int]] | None = None,
    labels: Callable[[str], str] = str,
) -> Path:
    """A C3D file of ``markers`` [m], turned by ``_YAW`` about z (a lab heading), in ``units``."""
    c, s = math.cos(_YAW), math.sin(_YAW)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    if mirror:
        R = R @ np.diag([1.0, -1.0, 1.0])
    names = list(markers)
    P = np.stack([markers[n] @ R.T / unit_m for n in names], axis=1)  # (F, M, 3)
    F, M = P.shape[0], P.shape[1]
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [120.0]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels(n) for n in names)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = [units]
    points = np.ones((4, M, F))
    points[:3] = np.transpose(P, (2, 1, 0))
    c3d["data"]["points"] = points
    residuals = np.zeros((1, M, F))
    for name, frames in (residual_gaps or {}).items():
        residuals[0, names.index(name), frames] = -1.0
    c3d["data"]["meta_points"] = {"residuals": residuals, "camera_masks": np.zeros((7, M, F), dtype=bool)}
    c3d.write(str(path))
    return path


@pytest.fixture(scope="module")
def cmu_short(cmu: Demonstration) -> Demonstration:
    return cmu.slice(0, 1200)


def test_c3d_from_real_motion_matches_the_bvh(tmp_path: Path, cmu_short: Demonstration) -> None:
    path = _write_c3d(tmp_path / "pig.c3d", _pig_markers(cmu_short))
    markers = read_c3d_markers(path)
    assert markers.units == "mm" and markers.rate == 120.0 and markers.n_frames == cmu_short.n_frames
    demo = read_demonstration(path)
    assert demo.skeleton == "plug-in-gait" and demo.frame_rate == pytest.approx(120.0)
    assert not demo.filled.any()
    # float32 millimetres: well under a millimetre; the reader undid the lab heading; Plug-in Gait's upper
    # body markers give the standard keypoints, not the legs
    assert set(demo.names) == set(KEYPOINTS)
    for name in demo.names:
        np.testing.assert_allclose(demo[name], cmu_short[name], atol=1e-5, err_msg=name)


def test_c3d_units_and_namespaces(tmp_path: Path, cmu_short: Demonstration) -> None:
    markers = _pig_markers(cmu_short)
    metres = read_demonstration(_write_c3d(tmp_path / "m.c3d", markers, units="m", unit_m=1.0))
    np.testing.assert_allclose(metres["left_wrist"], cmu_short["left_wrist"], atol=1e-5)
    prefixed = read_demonstration(_write_c3d(tmp_path / "p.c3d", markers, labels=lambda n: f"Subject1:{n}"))
    np.testing.assert_allclose(prefixed["right_elbow"], cmu_short["right_elbow"], atol=1e-5)
    with pytest.raises(MotionFileError, match=r"furlong.*scale="):
        read_demonstration(_write_c3d(tmp_path / "f.c3d", markers, units="furlong"))


def test_c3d_missing_marker_lists_the_labels(tmp_path: Path, cmu_short: Demonstration) -> None:
    markers = _pig_markers(cmu_short)
    del markers["LELB"]
    path = _write_c3d(tmp_path / "no_lelb.c3d", markers)
    with pytest.raises(MotionFileError, match=r"unknown skeleton.*'plug-in-gait', lacks 'LELB'") as detected:
        read_demonstration(path)
    with pytest.raises(MotionFileError, match=r"skeleton 'plug-in-gait' needs 'LELB'") as named:
        read_demonstration(path, "plug-in-gait")
    for info in (detected, named):
        # the file's own labels, so that the user can write a mapping
        assert all(f"'{label}'" in str(info.value) for label in markers), str(info.value)


def test_c3d_gaps_are_refused_or_filled_and_flagged(tmp_path: Path, cmu_short: Demonstration) -> None:
    markers = _pig_markers(cmu_short)
    gap = np.arange(100, 110)
    markers["LWRA"] = markers["LWRA"].copy()
    markers["LWRA"][gap] = np.nan
    markers["LKNE"] = markers["LKNE"].copy()
    markers["LKNE"][:50] = np.nan  # not read by the preset: no effect
    path = _write_c3d(tmp_path / "gaps.c3d", markers, residual_gaps={"RELB": [7]})
    with pytest.raises(MotionFileError, match=r"LWRA: 10 frames \(first 100\).*RELB: 1 frames \(first 7\).*fill_gaps"):
        read_demonstration(path)
    demo = read_demonstration(path, fill_gaps=True)
    assert np.flatnonzero(demo.filled).tolist() == [7, *gap.tolist()]
    # linear in time across the gap, between the frames either side of it
    original = _pig_markers(cmu_short)
    w = (gap - 99) / 11.0
    lwra = (1 - w)[:, None] * original["LWRA"][99] + w[:, None] * original["LWRA"][110]
    np.testing.assert_allclose(demo["left_wrist"][gap], (lwra + original["LWRB"][gap]) / 2, atol=1e-5)
    np.testing.assert_allclose(demo["left_wrist"][111:], cmu_short["left_wrist"][111:], atol=1e-5)


def test_c3d_mirrored_lab_is_refused(tmp_path: Path, cmu_short: Demonstration) -> None:
    path = _write_c3d(tmp_path / "mirror.c3d", _pig_markers(cmu_short), mirror=True)
    with pytest.raises(MotionFileError, match=r"faces backward.*left-handed"):
        read_demonstration(path)


def test_c3d_custom_mapping_takes_the_file_units(tmp_path: Path, cmu_short: Demonstration) -> None:
    path = _write_c3d(tmp_path / "pig.c3d", _pig_markers(cmu_short))
    mapping = {k: v for k, v in SKELETONS["plug-in-gait"].keypoints.items() if k not in ("pelvis", "head")}
    demo = read_demonstration(path, mapping)  # up defaults to z, scale to the file's millimetres
    assert demo.skeleton == "custom" and "pelvis" not in demo
    np.testing.assert_allclose(demo["torso"], cmu_short["torso"], atol=1e-5)


def test_not_a_c3d_file(tmp_path: Path) -> None:
    bad = tmp_path / "text.c3d"
    bad.write_text("HIERARCHY\nROOT Hips\n")
    with pytest.raises(MotionFileError, match="cannot read C3D"):
        read_demonstration(bad)
    with pytest.raises(MotionFileError, match="no such file"):
        read_demonstration(tmp_path / "missing.c3d")


# -- arrays and the dispatcher ----------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_arrays_round_trip_the_real_clip(tmp_path: Path, cmu: Demonstration, suffix: str) -> None:
    path = cmu.save(tmp_path / f"cmu{suffix}")
    back = read_demonstration(path)
    assert back.names == cmu.names and back.source == cmu.source and back.skeleton == "cmu"
    np.testing.assert_array_equal(back.time, cmu.time)
    for name in cmu.names:
        np.testing.assert_array_equal(back[name], cmu[name])
    assert [p.name for p in tmp_path.iterdir()] == [f"cmu{suffix}"]  # no temporary file left


def test_csv_is_the_documented_layout(tmp_path: Path, cmu: Demonstration) -> None:
    path = cmu.slice(0, 3).save(tmp_path / "d.csv")
    lines = path.read_text().splitlines()
    header = next(line for line in lines if not line.startswith("#"))
    assert header.startswith("time,pelvis_x,pelvis_y,pelvis_z,torso_x,")
    # the standard keypoints first, then the legs (LEG_KEYPOINTS), then the others by name (the hands)
    assert ",right_wrist_x,right_wrist_y,right_wrist_z,left_hip_x," in header
    assert ",right_toe_x,right_toe_y,right_toe_z,left_hand_tip_x," in header
    assert header.endswith(",right_thumb_x,right_thumb_y,right_thumb_z")
    assert len(lines) == 4 + 3


def test_user_arrays_with_only_time_and_keypoints(tmp_path: Path, cmu: Demonstration) -> None:
    short = cmu.slice(0, 50)
    arrays: dict[str, Any] = {"time": short.time, **short.keypoints}
    np.savez(tmp_path / "mine.npz", **arrays)
    demo = read_demonstration(tmp_path / "mine.npz")
    assert demo.skeleton == "custom" and demo.source == str(tmp_path / "mine.npz")
    np.testing.assert_array_equal(demo["left_wrist"], short["left_wrist"])


def test_malformed_array_files(tmp_path: Path, cmu: Demonstration) -> None:
    short = cmu.slice(0, 5)
    no_time: dict[str, Any] = dict(short.keypoints)
    np.savez(tmp_path / "notime.npz", **no_time)
    with pytest.raises(MotionFileError, match="no 'time'"):
        read_demonstration(tmp_path / "notime.npz")
    flat: dict[str, Any] = {"time": short.time, **short.keypoints, "left_wrist": np.zeros((5, 2))}
    np.savez(tmp_path / "shape.npz", **flat)
    with pytest.raises(MotionFileError, match=r"'left_wrist' must have shape \(T, 3\) = \(5, 3\)"):
        read_demonstration(tmp_path / "shape.npz")
    (tmp_path / "junk.npz").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(MotionFileError, match=r"not a readable \.npz"):
        read_demonstration(tmp_path / "junk.npz")
    text = short.save(tmp_path / "d.csv").read_text()
    (tmp_path / "bad.csv").write_text(text.replace("left_wrist_y", "left_wrist_q"))
    with pytest.raises(MotionFileError, match=r"<name>_x,<name>_y,<name>_z, got left_wrist_x,left_wrist_q"):
        read_demonstration(tmp_path / "bad.csv")
    rows = text.splitlines()
    rows[-1] = rows[-1].replace(",", ",abc,", 1)
    (tmp_path / "nan.csv").write_text("\n".join(rows))
    with pytest.raises(MotionFileError, match="comma-separated numbers"):
        read_demonstration(tmp_path / "nan.csv")


def test_dispatcher_refuses_what_does_not_apply(tmp_path: Path, cmu: Demonstration) -> None:
    with pytest.raises(MotionFileError, match=r"unknown suffix '.fbx'; supported: .bvh, .c3d, .npz, .csv"):
        read_demonstration(tmp_path / "x.fbx")
    path = cmu.slice(0, 5).save(tmp_path / "d.npz")
    with pytest.raises(InvalidInputError, match=r"apply to \.bvh and \.c3d"):
        read_demonstration(path, "cmu")
    with pytest.raises(InvalidInputError, match="cannot write"):
        cmu.save(tmp_path / "d.txt")


# -- BVH: broken files and fuzz ---------------------------------------------------------------------------
_TEXT = BUNDLED.read_text()
_HEAD, _MOTION = _TEXT.split("MOTION\n", 1)
_FRAMES = _MOTION.splitlines()[2:12]
#: the bundled clip cut to its hierarchy and first 10 frames: fast to parse, still the real rig
SHORT = _HEAD + "MOTION\nFrames: 10\nFrame Time: .0083333\n" + "\n".join(_FRAMES) + "\n"


def _bvh(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "m.bvh"
    p.write_text(text)
    return p


def test_short_clip_parses_like_the_full_one() -> None:
    full = read_bvh(BUNDLED)
    assert full.n_frames == 3029 and full.frame_time == 0.0083333


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda t: t[: t.index("JOINT LeftArm") + 20],
            r"end of file \(line 100\): .*'}' closing joint 'LeftArm'.*truncated",
        ),
        (lambda t: t[: len(_HEAD)], r"end of file \(line 184\): .*no MOTION section \(truncated\?\)"),
        (lambda t: t[:-30], r"declares 10 frames of 96 channels .* line 197 has \d+ values.*truncated"),
        (
            lambda t: t.replace("CHANNELS 3 Zrotation Yrotation Xrotation", "CHANNELS 2 Zrotation Yrotation", 1),
            r"10 frames of 95 channels .* line 188 has 96 values, expected one frame of 95",
        ),
        (lambda t: t.replace("CHANNELS 3", "CHANNELS three", 1), r"line 9: .*number of CHANNELS \(a whole number\)"),
        (lambda t: t.replace("Frame Time: .0083333", "Frame Time: -0.01"), r"line 187: .*positive frame time"),
        (lambda t: t.replace("Frame Time: .0083333", "Frame Time: 0"), r"line 187: .*positive frame time"),
        (lambda t: t.replace("Frames: 10", "Frames: 11"), r"declares 11 frames of 96 channels"),
        (lambda t: t.replace("Frames: 10", "Frames: ten"), r"line 186: .*frame count"),
        (
            lambda t: t.rstrip().rsplit(" ", 1)[0] + " x.y\n",
            r"line 197: malformed BVH motion values: frame 9, channel 95 is 'x.y'",
        ),
        (lambda t: "HIERARCHY\nMOTION\nFrames: 1\nFrame Time: 0.1\n0\n", r"line 2: .*the hierarchy is empty"),
        (lambda t: t.replace("HIERARCHY", "HIERARCHIE"), r"line 1: .*start with HIERARCHY"),
    ],
)
def test_broken_bvh_names_the_line(tmp_path: Path, edit: Callable[[str], str], message: str) -> None:
    path = _bvh(tmp_path, edit(SHORT))
    with pytest.raises(MotionFileError, match=message) as info:
        read_bvh(path)
    assert str(path) in str(info.value)


def test_unchanged_short_clip_parses(tmp_path: Path) -> None:
    m = read_bvh(_bvh(tmp_path, SHORT))
    full = read_bvh(BUNDLED)
    np.testing.assert_array_equal(m.positions(), full.positions()[:10])


_POOL = [
    "{",
    "}",
    "ROOT",
    "JOINT",
    "End",
    "Site",
    "OFFSET",
    "CHANNELS",
    "MOTION",
    "Frames:",
    "Frame",
    "Time:",
    "0",
    "-1",
    "3",
    "6",
    "7",
    "2.5",
    "1e308",
    "-1e12",
    "nan",
    "inf",
    "Xrotation",
    "Zposition",
    "Hips",
    "",
]


@st.composite
def _mutated(draw: st.DrawFn) -> str:
    lines = SHORT.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["replace", "delete", "insert", "drop_line", "dup_line", "truncate"]))
        i = draw(st.integers(0, len(lines) - 1))
        tokens = lines[i].split()
        j = draw(st.integers(0, max(len(tokens) - 1, 0)))
        token = draw(st.one_of(st.sampled_from(_POOL), st.text(max_size=6)))
        if kind == "replace" and tokens:
            tokens[j] = token
        elif kind == "delete" and tokens:
            del tokens[j]
        elif kind == "insert":
            tokens.insert(j, token)
        elif kind == "drop_line":
            del lines[i]
            continue
        elif kind == "dup_line":
            lines.insert(i, lines[i])
            continue
        elif kind == "truncate":
            text = "\n".join(lines)
            return text[: draw(st.integers(0, len(text)))]
        lines[i] = " ".join(tokens)
    return "\n".join(lines) + "\n"


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=_mutated())
def test_mutated_real_clip_parses_or_raises_motion_file_error(tmp_path: Path, text: str) -> None:
    path = _bvh(tmp_path, text)
    try:
        m = read_bvh(path)
    except MotionFileError as exc:
        assert str(path) in str(exc)
        return
    P = m.positions()
    assert P.shape == (m.n_frames, len(m.names), 3) and np.isfinite(P).all()
