"""Calibration poses at the start of a clip: detect the leading T-pose (or A-pose) frames, and drop them.

Motion-capture sessions often open with the demonstrator in a calibration pose, arms stretched out
sideways, before the motion proper: the CMU clips hold it for a single frame, then jump to the first
frame of the motion (the bundled clip 13_26 moves its wrists 0.64 m between frames 0 and 1, 52 times
its median step, a 181.8 rad/s jump once retargeted). :func:`calibration_frames` finds such frames from
the keypoints alone, so that a clip is treated the same whether it is read by name
(:func:`~kinretarget.io.bundled_clip`) or by path; :func:`drop_calibration` removes them, and
:func:`~kinretarget.io.read_demonstration` does so by default (``calibration="drop"``).

The rule, per frame then per clip (all angles from the demonstrator's body frame: z up, y along the
shoulder line made horizontal, x forward):

1. **Calibration pose.** Both arms straight (the elbow bent by at most :data:`MAX_ELBOW_BEND_DEG`), in the
   frontal plane (the shoulder -> wrist line within :data:`MAX_FORWARD_DEG` of it, pointing outward) and
   spread sideways: the shoulder -> wrist line within :data:`MAX_T_POSE_ELEVATION_DEG` of horizontal (a
   **T-pose**: wrists at shoulder height), or down to :data:`MIN_A_POSE_ELEVATION_DEG` below it (an
   **A-pose**).
2. **Leading run.** The frames from the first one while they are in that pose; none if the first frame
   is not, and none if the whole clip is (then there is no motion to tell it from).
3. **Calibration, not motion**, when either

   - **discontinuous**: the step from the run's last frame to the next one (the largest displacement of
     a keypoint [m]) is more than :data:`JUMP_RATIO` times the clip's median step and more than
     :data:`MIN_JUMP` (the pose is not where the motion starts from: it was captured apart); or
   - **held**: the run is a T-pose (not merely an A-pose) whose first :data:`MIN_HOLD` seconds keep every
     keypoint, relative to the pelvis, within :data:`HOLD_TOLERANCE` of the first frame, and the motion
     then leaves it.

An A-pose counts only when discontinuous: standing with straight arms 40-60° below horizontal is a
relaxed stance too (several of the Bandai-Namco clips start so), which stillness cannot tell from a
calibration. A clip that opens with a T-pose gesture held for half a second would be taken for a
calibration: read it with ``calibration="keep"``.

On the data at hand: the CMU clip 13_26 (bundled, and the copy in ``../shared/data``) has 1 calibration
frame, found by the jump (0.64 m, 51 median steps); none of the 193 Bandai-Namco clips has any. No
Bandai first frame even passes the pose test (the nearest, ``bow_musical_001``, has its elbows bent 14°
and 9° but a wrist 59° below shoulder height), and no Bandai first step is more than 4.9 median steps.
"""

from __future__ import annotations

import math

import numpy as np

from kinretarget.demonstration import KEYPOINTS, LEG_KEYPOINTS, SIDES, Demonstration, unit_rows
from kinretarget.errors import InvalidInputError

__all__ = [
    "HOLD_TOLERANCE",
    "JUMP_RATIO",
    "MAX_ELBOW_BEND_DEG",
    "MAX_FORWARD_DEG",
    "MAX_T_POSE_ELEVATION_DEG",
    "MIN_A_POSE_ELEVATION_DEG",
    "MIN_HOLD",
    "MIN_JUMP",
    "calibration_frames",
    "calibration_pose",
    "drop_calibration",
]

MAX_ELBOW_BEND_DEG = 25.0  # [deg] a straight arm: the forearm within this of the upper arm's direction
MAX_FORWARD_DEG = 30.0  # [deg] the shoulder -> wrist line within this of the frontal (y-z) plane
MAX_T_POSE_ELEVATION_DEG = 25.0  # [deg] T-pose: the shoulder -> wrist line within this of horizontal
MIN_A_POSE_ELEVATION_DEG = -50.0  # [deg] A-pose: the shoulder -> wrist line down to this below horizontal
JUMP_RATIO = 10.0  # [1] a discontinuity: a step larger than this many median steps of the clip
MIN_JUMP = 0.1  # [m] ... and larger than this (a still clip's median step is next to nothing)
MIN_HOLD = 0.5  # [s] a held T-pose: still for at least this long
HOLD_TOLERANCE = 0.05  # [m] still: every keypoint (relative to the pelvis) within this of the first frame


def calibration_pose(demo: Demonstration) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, whether the demonstrator stands in a T-pose, and in a T- or an A-pose: two ``(T,)`` masks.

    Both arms straight, in the frontal plane, pointing outward, the shoulder -> wrist line within
    :data:`MAX_T_POSE_ELEVATION_DEG` of horizontal (T) or between :data:`MIN_A_POSE_ELEVATION_DEG` and
    :data:`MAX_T_POSE_ELEVATION_DEG` (T or A); see the module docstring.
    """
    y_body = demo["left_shoulder"] - demo["right_shoulder"]
    y_body[:, 2] = 0.0
    y_body = unit_rows(y_body)  # horizontal, from the right to the left shoulder
    x_body = np.stack([y_body[:, 1], -y_body[:, 0], np.zeros(demo.n_frames)], axis=1)  # y × z: forward
    t_pose = np.ones(demo.n_frames, dtype=bool)
    ta_pose = np.ones(demo.n_frames, dtype=bool)
    for side, outward in zip(SIDES, (1.0, -1.0), strict=True):
        p_shoulder, p_elbow, p_wrist = (demo[f"{side}_{part}"] for part in ("shoulder", "elbow", "wrist"))
        cos_bend = np.einsum("ti,ti->t", unit_rows(p_elbow - p_shoulder), unit_rows(p_wrist - p_elbow))
        arm = unit_rows(p_wrist - p_shoulder)
        sin_elevation = arm[:, 2]
        sin_forward = np.einsum("ti,ti->t", arm, x_body)
        sideways = outward * np.einsum("ti,ti->t", arm, y_body) > 0.0
        straight = cos_bend >= math.cos(math.radians(MAX_ELBOW_BEND_DEG))
        frontal = np.abs(sin_forward) <= math.sin(math.radians(MAX_FORWARD_DEG))
        high = sin_elevation <= math.sin(math.radians(MAX_T_POSE_ELEVATION_DEG))
        level = np.abs(sin_elevation) <= math.sin(math.radians(MAX_T_POSE_ELEVATION_DEG))
        low = sin_elevation >= math.sin(math.radians(MIN_A_POSE_ELEVATION_DEG))
        spread = straight & frontal & sideways
        t_pose &= spread & level
        ta_pose &= spread & high & low
    return t_pose, ta_pose


def _leading_run(mask: np.ndarray) -> int:
    """The number of leading True values of ``mask``."""
    return int(mask.shape[0]) if mask.all() else int(np.argmin(mask))


def _body(demo: Demonstration) -> list[np.ndarray]:
    """The body's keypoints (:data:`KEYPOINTS`, :data:`LEG_KEYPOINTS`) the clip has: a hand tip or another
    extra point turns on its own (a waving hand's tip moves 6 cm a frame at 30 fps) and would hide the jump."""
    return [demo[k] for k in (*KEYPOINTS, *LEG_KEYPOINTS) if k in demo.keypoints]


def _steps(demo: Demonstration) -> np.ndarray:
    """``(T - 1,)`` the largest displacement [m] of a body keypoint from each frame to the next."""
    p = np.stack(_body(demo), axis=1)  # (T, K, 3)
    steps: np.ndarray = np.linalg.norm(np.diff(p, axis=0), axis=2).max(axis=1)
    return steps


def calibration_frames(demo: Demonstration) -> int:
    """How many leading frames of ``demo`` are a calibration pose (T-pose or A-pose), 0 if none.

    The rule is the module docstring's: a leading run of calibration-pose frames that is followed by a
    jump much larger than the clip's typical step, or a T-pose held still for :data:`MIN_HOLD` seconds.
    Never all the frames: a clip that is nothing but the pose has no motion to tell it from (0).
    """
    T = demo.n_frames
    if T < 2:
        return 0
    t_pose, ta_pose = calibration_pose(demo)
    n_pose = _leading_run(ta_pose)
    if n_pose == 0 or n_pose == T:
        return 0
    steps = _steps(demo)
    jump = float(steps[n_pose - 1])
    if jump > MIN_JUMP and jump > JUMP_RATIO * float(np.median(steps)):
        return n_pose
    n_t = _leading_run(t_pose)
    if n_t == 0 or n_t == T:
        return 0
    p_root = demo["pelvis" if "pelvis" in demo else "torso"][:n_t, None]
    p_body = np.stack([v[:n_t] for v in _body(demo)], axis=1) - p_root  # (n_t, K, 3) [m]
    still = (np.linalg.norm(p_body - p_body[0], axis=2) <= HOLD_TOLERANCE).all(axis=1)
    n_still = _leading_run(still)
    held = float(demo.time[n_still - 1] - demo.time[0]) if n_still else -math.inf
    return n_t if held >= MIN_HOLD else 0


def drop_calibration(demo: Demonstration, *, face_forward: bool = True) -> tuple[Demonstration, int]:
    """``demo`` without its leading calibration frames, and how many were dropped.

    The frames dropped are those ``demo.calibration_frames`` flags (a clip read with
    ``read_demonstration(..., calibration="keep")``), or when it flags none, those
    :func:`calibration_frames` detects. With ``face_forward`` the rest is turned about z to face +x in its
    new first frame, as the readers do for a file's first frame (a T-pose's heading is not the motion's).
    The time stamps are kept, not shifted. Nothing to drop: ``demo`` itself, not turned.

    Raises:
        InvalidInputError: ``demo.calibration_frames`` flags every frame (no motion would be left).
    """
    n = demo.calibration_frames or calibration_frames(demo)
    if n == 0:
        return demo, 0
    if n >= demo.n_frames:
        raise InvalidInputError(
            f"demonstration {demo.source!r}: all its {demo.n_frames} frames are flagged as calibration frames; "
            "dropping them would leave no motion"
        )
    rest = demo.slice(n)
    return (rest.face_forward() if face_forward else rest), n
