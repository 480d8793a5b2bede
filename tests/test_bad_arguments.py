"""Bad arguments get a kinretarget error that names the wrong value and how to fix it.

Never a bare Python, numpy or Pinocchio exception, a NaN, or a silently wrong answer.
"""

from __future__ import annotations

import os
import re
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import kinretarget as kr
from kinretarget.errors import InvalidInputError, KinRetargetError, MotionFileError, RobotModelError, UnknownNameError
from kinretarget.ik.intervals import swivel_intervals
from kinretarget.io import bundled_clip
from kinretarget.poses import PoseSelector
from kinretarget.retarget import Retargeter

ROOT = Path(__file__).resolve().parents[1]
MAX_COORDINATE = 1e3  # [m] the documented plausibility bound of wrist targets
HOAP_URDF = ROOT / "robots" / "hoap.urdf"


@cache
def _robot(name: str) -> kr.Robot:
    return kr.load_robot(name)


@cache
def _hoap_selector() -> PoseSelector:
    return PoseSelector(_robot("hoap"))


def _reachable(arm: kr.Arm) -> np.ndarray:
    wrist, _ = arm.forward_fast(0.5 * (arm.lower + arm.upper))
    return wrist


# ------------------------------------------------------------------------------------------------ 1. swivel

NOT_NUMBERS: list[Any] = ["abc", "1.5", b"x", object(), 1 + 2j, np.complex128(1 + 2j), {"a": 1}, [0.1, "a"]]


def _id(value: Any) -> str:
    # a stable id (an object's repr holds its address, which differs between pytest-xdist workers)
    return type(value).__name__ if type(value) is object else repr(value)


@pytest.mark.parametrize("swivel", NOT_NUMBERS, ids=_id)
@pytest.mark.parametrize("batch", [False, True], ids=["one", "batch"])
@pytest.mark.parametrize("robot", ["hoap", "talos"])  # spherical shoulder, offset shoulder
def test_a_swivel_that_is_not_a_number_is_refused(robot: str, batch: bool, swivel: Any) -> None:
    arm = _robot(robot).arms["left"]
    p = _reachable(arm)
    targets = np.stack([p, p]) if batch else p
    previous = 0.5 * (arm.lower + arm.upper)
    if isinstance(swivel, list) and batch is False:
        swivel = swivel[1]  # one target: one bad swivel
    for prev in (None, previous if not batch else np.stack([previous, previous])):
        with pytest.raises(InvalidInputError, match=r"swivel must be (a number|numbers) \[rad\]"):
            arm.solve(targets, swivel=swivel, previous=prev)


def test_a_numeric_swivel_still_works() -> None:
    arm = _robot("hoap").arms["left"]
    p = _reachable(arm)
    for swivel in (0.3, np.float32(0.3), np.array(0.3), 0, np.int64(0), [0.3, 0.3]):
        batch = np.ndim(swivel) == 1
        sol = arm.solve(np.stack([p, p]) if batch else p, swivel=swivel)
        assert np.all(np.isfinite(sol.q))


# ------------------------------------------------------------------------------------------------ 2. demonstrator


def test_an_unknown_demonstrator_name_lists_the_valid_ones() -> None:
    with pytest.raises(UnknownNameError, match=r"unknown demonstrator 'nosuch'.*'human'") as info:
        Retargeter(_robot("hoap"), demonstrator="nosuch")
    assert "human" in info.value.valid


def test_a_demonstrator_or_imitator_of_the_wrong_type_is_refused() -> None:
    with pytest.raises(InvalidInputError, match="demonstrator must be a Robot"):
        Retargeter(_robot("hoap"), demonstrator=3)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match=re.escape("kr.load_robot('hoap')")):
        Retargeter("hoap")  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------------------ 3. huge targets


@pytest.mark.parametrize("big", [1e200, 1e155, -1e10, 1.1 * MAX_COORDINATE])
@pytest.mark.parametrize("robot", ["hoap", "talos"])
def test_implausibly_far_targets_are_refused(robot: str, big: float) -> None:
    arm = _robot(robot).arms["left"]
    p = np.array([big, 0.3, 0.1])
    for targets in (p, [big, 0.3, 0.1], np.stack([_reachable(arm), p])):
        with pytest.raises(InvalidInputError, match=r"wrist targets: a coordinate of .* m.*beyond 1000 m"):
            arm.solve(targets)


def test_far_targets_are_refused_by_the_pose_selector_and_the_swivel_intervals() -> None:
    robot = _robot("hoap")
    far = np.array([1e200, 0.3, 0.1])
    with pytest.raises(InvalidInputError, match="beyond 1000 m"):
        _hoap_selector().solve({"left": far}, robot.q_neutral)
    with pytest.raises(InvalidInputError, match="beyond 1000 m"):
        _hoap_selector().track({"left": np.stack([far, far])}, robot.q_neutral)
    with pytest.raises(InvalidInputError, match="beyond 1000 m"):
        swivel_intervals(robot.arms["left"], far)


@pytest.mark.parametrize("robot", ["hoap", "talos"])
def test_far_but_plausible_targets_are_clamped_onto_the_reported_wrist(robot: str) -> None:
    arm = _robot(robot).arms["left"]
    for targets in (np.array([0.999 * MAX_COORDINATE, 0.3, 0.1]), np.array([[0.999 * MAX_COORDINATE, -5.0, 3.0]] * 2)):
        sol = arm.solve(targets)
        assert not np.any(sol.reached)
        wrist, _ = arm.forward(sol.q)
        np.testing.assert_allclose(wrist, sol.wrist, atol=1e-9)


# ------------------------------------------------------------------------------------------------ 4, 5. URDFs

ARMS = {
    "left": {
        "joints": ["left_shoulder_pitch", "left_shoulder_roll", "left_upper_arm_roll", "left_elbow_pitch"],
        "wrist_frame": "left_wrist",
    },
    "right": {
        "joints": ["right_shoulder_pitch", "right_shoulder_roll", "right_upper_arm_roll", "right_elbow_pitch"],
        "wrist_frame": "right_wrist",
    },
}


def _edit_joint(text: str, joint: str, element: str, new: str) -> str:
    """``text`` with the first ``<element .../>`` of ``joint`` replaced by ``new``."""
    start = text.index(f'<joint name="{joint}"')
    i = text.index(f"<{element}", start)
    j = text.index("/>", i) + 2
    assert i < text.index("</joint>", start)
    return text[:i] + new + text[j:]


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    return path


@pytest.mark.parametrize("joint", ["left_shoulder_roll", "right_hip_pitch"])
def test_a_joint_whose_lower_limit_is_above_its_upper_limit_is_named(tmp_path: Path, joint: str) -> None:
    text = _edit_joint(
        HOAP_URDF.read_text(), joint, "limit", '<limit effort="1.5" velocity="6.0" lower="0.75" upper="-0.25"/>'
    )
    with pytest.raises(RobotModelError, match=rf"{joint}.*lower limit 0\.75.*upper limit -0\.25"):
        kr.Robot.from_urdf(_write(tmp_path, text), arms=ARMS)


@pytest.mark.parametrize(
    "rpy", [(float("nan"), 0.0, 0.0), (0.0, float("inf"), 0.0), (0.0, 0.0), ("a", 0.0, 0.0), None], ids=repr
)
def test_a_bad_world_rotation_is_refused(rpy: Any) -> None:
    with pytest.raises(InvalidInputError, match="rpy_world_model"):
        kr.Robot.from_urdf(HOAP_URDF, arms=ARMS, rpy_world_model=rpy)


@pytest.mark.parametrize("joint", ["left_upper_arm_roll", "left_elbow_pitch", "left_hip_yaw"])
def test_a_joint_with_a_zero_axis_is_named(tmp_path: Path, joint: str) -> None:
    text = _edit_joint(HOAP_URDF.read_text(), joint, "axis", '<axis xyz="0 0 0"/>')
    with pytest.raises(RobotModelError, match=f"joint '{joint}'.*zero axis"):
        kr.Robot.from_urdf(_write(tmp_path, text), arms=ARMS)


def test_the_unedited_urdf_still_builds() -> None:
    robot = kr.Robot.from_urdf(HOAP_URDF, arms=ARMS, rpy_world_model=(0, 0, 0))
    np.testing.assert_allclose(robot.arms["left"].shoulder, _robot("hoap").arms["left"].shoulder, atol=1e-12)
    assert robot.arms["left"].upper_arm_length == _robot("hoap").arms["left"].upper_arm_length


# ------------------------------------------------------------------------------------------------ 6. caches


def _short_clip(path: Path, first: int, frames: int) -> None:
    """``frames`` frames of the bundled clip from ``first`` on (past its calibration T-pose), as a BVH."""
    lines = bundled_clip().read_text().splitlines(keepends=True)
    motion = lines.index("MOTION\n")
    header = lines[: motion + 1]
    body = lines[motion + 3 + first : motion + 3 + first + frames]
    path.write_text("".join([*header, f"Frames: {frames}\n", lines[motion + 2], *body]))


def test_a_clip_edited_in_place_is_retargeted_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from kinretarget.spaces.data import file_trajectories

    monkeypatch.setenv("KINRETARGET_CACHE", str(tmp_path / "cache"))
    cog = _robot("cog")
    clip = tmp_path / "clip.bvh"
    _short_clip(clip, 1200, 60)
    first = file_trajectories([clip], cog)
    assert len(list((tmp_path / "cache" / "language-data").glob("*.npz"))) == 2
    again = file_trajectories([clip], cog)  # from the cache
    assert np.array_equal(first[0].positions, again[0].positions)
    # the same size and the same modification time, other motion: the frames played backwards
    stat = clip.stat()
    text = clip.read_text()
    head, frames = text.split("Frame Time:", 1)
    time_line, *body = frames.splitlines(keepends=True)
    clip.write_text(head + "Frame Time:" + time_line + "".join(reversed(body)))
    os.utime(clip, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    assert clip.stat().st_size == stat.st_size and clip.stat().st_mtime_ns == stat.st_mtime_ns
    edited = file_trajectories([clip], cog)
    fresh = file_trajectories([clip], cog, cache=False)
    assert not np.array_equal(edited[0].positions, first[0].positions)
    for a, b in zip(edited, fresh, strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)


def test_a_damaged_bundled_language_cache_is_rebuilt(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from kinretarget.spaces.data import bundled_language
    from kinretarget.spaces.language import GesturalLanguage
    from kinretarget.trajectory import JointTrajectory

    monkeypatch.setenv("KINRETARGET_CACHE", str(tmp_path))
    cog = _robot("cog")
    built = bundled_language(cog)
    folder = tmp_path / "language-data"
    (cached,) = folder.glob("bundled-language-*.npz")
    trajectories = sorted(folder.glob("cmu_13_26-*.npz"))
    assert len(trajectories) == 2
    # a damaged language file: built again, and the cache file repaired
    cached.write_bytes(b"not a zip file at all")
    with pytest.raises(MotionFileError):
        GesturalLanguage.load(cached)
    again = bundled_language(cog)
    assert again.n_strokes == built.n_strokes and np.array_equal(again.data, built.data)
    assert GesturalLanguage.load(cached).n_strokes == built.n_strokes
    # a damaged trajectory it is built from (and the language gone): the clip is retargeted again
    trajectories[0].write_bytes(b"garbage")
    cached.unlink()
    with pytest.raises(MotionFileError):
        JointTrajectory.load(trajectories[0])
    again = bundled_language(cog)
    assert again.n_strokes == built.n_strokes and np.array_equal(again.data, built.data)
    assert JointTrajectory.load(trajectories[0]).time.size > 0


def test_every_error_here_is_a_kinretarget_error() -> None:
    for cls in (InvalidInputError, UnknownNameError, RobotModelError, MotionFileError):
        assert issubclass(cls, KinRetargetError)
