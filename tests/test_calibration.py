"""Leading calibration frames (T-pose / A-pose): detected and dropped the same way by name or by path.

Real data: the bundled CMU clip 13_26 (a T-pose at frame 0), its copy and the Bandai-Namco clips in
``../shared/data`` (read-only; skipped when absent). The synthetic clips are real motion with a
calibration pose built from the demonstrator's own first frame (its own bone lengths) put before it.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED

from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.io import (
    SKELETONS,
    Demonstration,
    bundled_clip,
    calibration_frames,
    drop_calibration,
    read_bvh,
    read_demonstration,
)
from kinretarget.io.calibration import MIN_HOLD, calibration_pose

CMU_COPY = SHARED / "data" / "mocap" / "cmu" / "13_26.bvh"
BANDAI = SHARED / "data" / "mocap" / "bandai"
BANDAI_CLIPS = sorted(BANDAI.glob("dataset-*/*.bvh"))
needs_bandai = pytest.mark.skipif(
    not BANDAI_CLIPS, reason=f"the Bandai-Namco clips are not in {BANDAI} (../shared/data beside this checkout)"
)


@pytest.fixture(scope="module")
def kept() -> Demonstration:
    """The bundled clip as it is, T-pose frame 0 included."""
    return read_demonstration(bundled_clip(), calibration="keep")


@pytest.fixture(scope="module")
def dropped() -> Demonstration:
    return read_demonstration(bundled_clip())


def _same(a: Demonstration, b: Demonstration, atol: float = 0.0) -> None:
    assert a.names == b.names and a.n_frames == b.n_frames
    np.testing.assert_allclose(a.time, b.time, rtol=0, atol=atol)
    for name in a.names:
        np.testing.assert_allclose(a[name], b[name], rtol=0, atol=atol, err_msg=name)


# -- the bundled clip, by name and by path -----------------------------------------------------------------
def test_bundled_clip_drops_exactly_its_t_pose_frame(kept: Demonstration, dropped: Demonstration) -> None:
    assert kept.n_frames == 3029 and kept.calibration_frames == 1 and calibration_frames(kept) == 1
    assert dropped.n_frames == 3028 and dropped.calibration_frames == 0 and calibration_frames(dropped) == 0
    # the first kept frame is the file's frame 1, faced forward (what callers did by hand before)
    _same(dropped, kept.slice(1).face_forward(), atol=1e-9)
    assert dropped.time[0] == kept.time[1]  # time stamps kept, not shifted
    d = dropped["left_shoulder"][0] - dropped["right_shoulder"][0]
    assert d[1] > 0.3 and abs(d[0]) < 1e-9  # frame 1 faces +x, not the T-pose's heading
    # ... and it is the raw file's frame 1, with no turn when face_forward=False
    raw = read_demonstration(bundled_clip(), face_forward=False)
    motion = read_bvh(bundled_clip())
    p_file = motion.positions()[1:, motion.index("LeftHand")] * SKELETONS["cmu"].scale
    np.testing.assert_allclose(raw["left_wrist"], p_file[:, [2, 0, 1]], atol=1e-9)  # y up -> z up
    # the dropped frame really is the T-pose: arms out level, then a jump into the motion
    t_pose, _ = calibration_pose(kept)
    assert t_pose[0] and not t_pose[1]
    assert np.linalg.norm(kept["left_wrist"][1] - kept["left_wrist"][0]) > 0.4


def test_the_same_clip_by_another_path_is_read_the_same(tmp_path: Path, dropped: Demonstration) -> None:
    path = tmp_path / "subject13_take26.bvh"
    shutil.copyfile(bundled_clip(), path)
    by_path = read_demonstration(path)
    assert by_path.source == str(path)
    _same(by_path, dropped)
    kept = read_demonstration(str(path), calibration="keep")
    assert kept.n_frames == 3029 and kept.calibration_frames == 1


@pytest.mark.skipif(not CMU_COPY.is_file(), reason=f"no CMU copy at {CMU_COPY} (../shared/data beside this checkout)")
def test_the_shared_cmu_copy_drops_one_frame_too(dropped: Demonstration) -> None:
    kept = read_demonstration(CMU_COPY, calibration="keep")
    assert kept.calibration_frames == 1 and calibration_frames(kept) == 1
    _same(read_demonstration(CMU_COPY), dropped)


def test_keep_flags_and_drop_calibration_removes_later(kept: Demonstration, dropped: Demonstration) -> None:
    again, n = drop_calibration(kept)
    assert n == 1 and again.calibration_frames == 0
    _same(again, dropped)
    same, n = drop_calibration(dropped)
    assert n == 0 and same is dropped  # nothing to drop: not turned either
    unturned, n = drop_calibration(kept, face_forward=False)
    assert n == 1
    _same(unturned, kept.slice(1))


def test_an_unknown_calibration_option_is_refused_first() -> None:
    with pytest.raises(UnknownNameError, match="'drop', 'keep'") as info:
        read_demonstration(Path("no/such/file.bvh"), calibration="skip")  # refused before the file is read
    assert info.value.valid == ["drop", "keep"]
    with pytest.raises(UnknownNameError):
        read_demonstration(bundled_clip(), calibration="Drop")


def test_arrays_files_drop_it_too_without_a_turn(tmp_path: Path, kept: Demonstration) -> None:
    part = kept.slice(0, 600)
    for suffix in (".npz", ".csv"):
        path = part.save(tmp_path / f"with_t_pose{suffix}")
        tol = 0.0 if suffix == ".npz" else 1e-9
        _same(read_demonstration(path), part.slice(1), atol=tol)  # dropped, kept as saved (no turn)
        assert read_demonstration(path, calibration="keep").calibration_frames == 1


# -- calibration_frames follows the frames ---------------------------------------------------------------
def test_slice_and_resample_carry_the_count(kept: Demonstration) -> None:
    assert kept.slice(0, 10).calibration_frames == 1
    assert kept.slice(1).calibration_frames == 0 and kept.slice(1, 10).calibration_frames == 0
    assert kept.slice(None, None, 3).calibration_frames == 1
    assert kept.face_forward(5).calibration_frames == 1
    assert kept.resample(30.0).calibration_frames == 1  # the frame at t = 0 only
    assert kept.slice(1).resample(30.0).calibration_frames == 0
    assert "calibration_frames=1" in repr(kept)
    five = Demonstration(kept.time[:20], {k: v[:20] for k, v in kept.keypoints.items()}, calibration_frames=5)
    slow = five.resample(30.0)  # 120 -> 30 fps: frames at t = 0, 4, 8, ... of the old ones
    assert slow.calibration_frames == 2  # t = 0 and 4/120 s come before the old frame 5
    assert five.slice(2, None, 2).calibration_frames == 2  # old frames 2 and 4
    assert Demonstration.from_arrays(five.time, five.keypoints, calibration_frames=3).calibration_frames == 3


@pytest.mark.parametrize("bad", [-1, 21, 1.0, True, "1"])
def test_a_bad_count_is_refused(kept: Demonstration, bad: object) -> None:
    with pytest.raises(InvalidInputError, match="calibration_frames"):
        Demonstration(kept.time[:20], {k: v[:20] for k, v in kept.keypoints.items()}, calibration_frames=bad)  # type: ignore[arg-type]


def test_drop_calibration_takes_the_flag_and_refuses_to_drop_everything(dropped: Demonstration) -> None:
    part = dropped.slice(600, 700)
    assert calibration_frames(part) == 0
    flagged = Demonstration(part.time, part.keypoints, calibration_frames=2)
    rest, n = drop_calibration(flagged, face_forward=False)
    assert n == 2
    _same(rest, part.slice(2))
    with pytest.raises(InvalidInputError, match="no motion"):
        drop_calibration(Demonstration(part.time, part.keypoints, calibration_frames=part.n_frames))


# -- synthetic calibration poses before real motion ------------------------------------------------------
def _pose(demo: Demonstration, elevation_deg: float) -> dict[str, np.ndarray]:
    """The first frame of ``demo`` with both arms stretched sideways, ``elevation_deg`` above horizontal."""
    R_world_body, _ = demo.body_frames()
    y_body = R_world_body[0, :, 1]
    z = np.array([0.0, 0.0, 1.0])
    frame = {k: v[0].copy() for k, v in demo.keypoints.items()}
    e = math.radians(elevation_deg)
    for side, outward in (("left", 1.0), ("right", -1.0)):
        upper, fore = demo.arm_lengths(side)
        direction = math.cos(e) * outward * y_body + math.sin(e) * z
        frame[f"{side}_elbow"] = frame[f"{side}_shoulder"] + upper * direction
        frame[f"{side}_wrist"] = frame[f"{side}_elbow"] + fore * direction
    return frame


def _before(
    motion: Demonstration, pose: dict[str, np.ndarray], n_held: int, n_blend: int, sway: float = 0.0
) -> Demonstration:
    """``n_held`` frames of ``pose`` (swaying by ``sway`` [m]), a linear blend of ``n_blend`` frames into the
    motion's first frame, then the motion; time steps of the motion's frame rate before it."""
    n = n_held + n_blend
    dt = float(np.median(np.diff(motion.time)))
    time = np.concatenate([motion.time[0] - dt * np.arange(n, 0, -1), motion.time])
    s = (np.arange(1, n_blend + 1) / (n_blend + 1))[:, None]
    wobble = sway * np.sin(np.linspace(0.0, 2 * math.pi, n_held))[:, None] * np.array([1.0, 1.0, 0.0])
    keypoints = {
        k: np.concatenate([pose[k] + wobble, (1 - s) * pose[k] + s * v[0], v]) for k, v in motion.keypoints.items()
    }
    return Demonstration(time, keypoints, source=f"{motion.source} + a calibration pose", skeleton=motion.skeleton)


@pytest.fixture(scope="module")
def motion(dropped: Demonstration) -> Demonstration:
    """Real motion that does not start in a calibration pose (4 s of the CMU clip)."""
    part = dropped.slice(600, 1080).face_forward()
    assert calibration_frames(part) == 0 and not calibration_pose(part)[1][0]
    return part


@pytest.mark.parametrize("copies", [1, 4])
def test_a_t_pose_jumping_into_the_motion_is_found(motion: Demonstration, copies: int) -> None:
    clip = _before(motion, _pose(motion, 0.0), copies, 0)
    assert calibration_frames(clip) == copies
    rest, n = drop_calibration(clip)
    assert n == copies
    _same(rest, motion, atol=1e-9)  # the motion back, facing forward as it did


def test_the_real_cmu_t_pose_before_other_motion_is_found(kept: Demonstration, motion: Demonstration) -> None:
    # the captured frame 0 moved to where the motion starts (same heading: both are read facing +x)
    shift = motion["pelvis"][0] - kept["pelvis"][0]
    pose = {k: kept[k][0] + shift for k in motion.names}
    assert calibration_frames(_before(motion, pose, 1, 0)) == 1


def test_an_a_pose_counts_only_when_discontinuous(motion: Demonstration) -> None:
    a_pose = _pose(motion, -40.0)
    assert calibration_frames(_before(motion, a_pose, 1, 0)) == 1
    held = round(2 * MIN_HOLD * motion.frame_rate)
    # held and then eased into the motion: a relaxed stance as far as the rule can tell
    assert calibration_frames(_before(motion, a_pose, held, 60)) == 0


def test_a_held_t_pose_eased_into_the_motion_is_found(motion: Demonstration) -> None:
    held, blend = round(2 * MIN_HOLD * motion.frame_rate), 60
    clip = _before(motion, _pose(motion, 0.0), held, blend, sway=0.01)
    n = calibration_frames(clip)
    assert held <= n < held + blend
    rest, _ = drop_calibration(clip)
    assert not calibration_pose(rest)[0][0]
    # too short a hold, and no jump: a gesture that starts with the arms out, not a calibration
    short = round(0.5 * MIN_HOLD * motion.frame_rate)
    assert calibration_frames(_before(motion, _pose(motion, 0.0), short, blend)) == 0
    assert calibration_frames(_before(motion, _pose(motion, 0.0), 1, blend)) == 0


def test_a_clip_that_is_only_the_pose_is_left_whole(motion: Demonstration) -> None:
    clip = _before(motion.slice(0, 2), _pose(motion, 0.0), 200, 0)
    assert calibration_frames(clip.slice(0, 200)) == 0  # nothing but the T-pose
    assert calibration_frames(clip.slice(0, 1)) == 0


# -- every Bandai clip ------------------------------------------------------------------------------------
@needs_bandai
def test_no_bandai_clip_starts_with_a_calibration_pose() -> None:
    assert len(BANDAI_CLIPS) == 193
    found = {}
    in_pose = []
    for path in BANDAI_CLIPS:
        demo = read_demonstration(path, calibration="keep")
        if demo.calibration_frames:
            found[path.name] = demo.calibration_frames
        if calibration_pose(demo)[1][0]:
            in_pose.append(path.name)
    assert found == {}
    assert in_pose == []  # not even the first frame's pose: the jump test is never consulted


@needs_bandai
def test_a_t_pose_before_a_bandai_clip_is_found() -> None:
    wave = read_demonstration(BANDAI / "dataset-2" / "dataset-2_wave-left-hand_normal_001.bvh")
    assert calibration_frames(wave) == 0
    clip = _before(wave, _pose(wave, 0.0), 1, 0)
    assert calibration_frames(clip) == 1
    rest, _ = drop_calibration(clip)
    _same(rest, wave, atol=1e-9)
