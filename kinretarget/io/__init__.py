"""Readers of human demonstrations: BVH, C3D and array files, one entry point by suffix.

``read_demonstration(path)`` returns a :class:`~kinretarget.trajectory.Demonstration` in the kinretarget
world (metres, z up, x forward, y left, facing +x in the first frame) whatever the file: BVH and C3D
go through a skeleton preset (:mod:`kinretarget.io.skeletons`) or a mapping; ``.npz`` and ``.csv`` hold
keypoints already (:mod:`kinretarget.io.arrays`). Leading calibration frames (the T-pose a CMU clip opens
with) are detected and dropped by default, whatever the file or however it is named
(:mod:`kinretarget.io.calibration`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path

from kinretarget.demonstration import KEYPOINTS, Demonstration
from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.files import check_regular_file
from kinretarget.io.arrays import atomic_write, read_demonstration_csv, read_demonstration_npz, read_joint_trajectory
from kinretarget.io.bvh import BvhMotion, read_bvh, read_bvh_demonstration
from kinretarget.io.c3d import C3dMarkers, read_c3d, read_c3d_markers
from kinretarget.io.calibration import calibration_frames, drop_calibration
from kinretarget.io.skeletons import SKELETONS, Skeleton, detect_skeleton, get_skeleton, list_skeletons
from kinretarget.trajectory import JointTrajectory

__all__ = [
    "CALIBRATION",
    "KEYPOINTS",
    "SKELETONS",
    "SUFFIXES",
    "BvhMotion",
    "C3dMarkers",
    "Demonstration",
    "JointTrajectory",
    "Skeleton",
    "atomic_write",
    "bundled_clip",
    "calibration_frames",
    "detect_skeleton",
    "drop_calibration",
    "get_skeleton",
    "list_skeletons",
    "read_bvh",
    "read_bvh_demonstration",
    "read_c3d",
    "read_c3d_markers",
    "read_demonstration",
    "read_demonstration_csv",
    "read_demonstration_npz",
    "read_joint_trajectory",
]

#: The file suffixes :func:`read_demonstration` reads.
SUFFIXES: tuple[str, ...] = (".bvh", ".c3d", ".npz", ".csv")
#: What :func:`read_demonstration` may do with leading calibration frames.
CALIBRATION: tuple[str, ...] = ("drop", "keep")


def bundled_clip() -> Path:
    """The demonstration bundled with kinretarget: CMU subject 13, trial 26 (BVH, 120 fps, 3029 frames).

    Its frame 0 is a T-pose, which :func:`read_demonstration` drops by default (3028 frames are left).
    """
    return Path(__file__).resolve().parents[1] / "data" / "cmu_13_26.bvh"


def read_demonstration(
    path: str | Path,
    skeleton: Skeleton | str | Mapping[str, str | Sequence[str]] | None = None,
    *,
    scale: float | None = None,
    up: str | None = None,
    fill_gaps: bool = False,
    face_forward: bool = True,
    calibration: str = "drop",
) -> Demonstration:
    """Read a demonstration from a ``.bvh``, ``.c3d``, ``.npz`` or ``.csv`` file.

    Args:
        path: the file; its suffix picks the reader.
        skeleton: BVH and C3D only: a :class:`Skeleton`, a preset name (:func:`list_skeletons`), a
            mapping keypoint -> source name(s) such as ``{"left_wrist": "MyHand_L", ...}``, or None to
            detect the preset from the file's names.
        scale: BVH and C3D: file units -> metres (required with a mapping for BVH; a C3D file's declared
            units are used otherwise).
        up: BVH and C3D: the file's up axis, ``"y"`` or ``"z"`` (required with a mapping for BVH).
        fill_gaps: C3D: interpolate missing markers and flag the frames (see :func:`read_c3d`).
        face_forward: BVH and C3D: turn about z so that the demonstrator faces +x in the first frame (the
            first frame of the motion when calibration frames are dropped).
        calibration: what to do with leading calibration frames (a T-pose before the motion, detected by
            :func:`~kinretarget.io.calibration.calibration_frames`): ``"drop"`` them (the default; the time
            stamps are kept, so the clip then starts after 0 s), or ``"keep"`` them and count them in the
            demonstration's ``calibration_frames``. Any file: ``.npz`` and ``.csv`` too (they are not
            turned to face forward, though).

    Raises:
        MotionFileError: an unknown suffix, a missing or malformed file, something other than a regular file
            (a named pipe or a device such as ``/dev/zero``: refused before it is opened), an unknown skeleton.
        InvalidInputError: options that do not apply to the file (a skeleton for ``.npz``), or a mapping
            without ``scale``/``up``.
        UnknownNameError: ``calibration`` is not one of :data:`CALIBRATION`.
    """
    if calibration not in CALIBRATION:
        raise UnknownNameError("calibration option", calibration, CALIBRATION, hint="read_demonstration(calibration=)")
    p = Path(path)
    check_regular_file(p, "demonstration file", missing_ok=True)  # a missing file: each reader says so
    suffix = p.suffix.lower()
    turn = face_forward
    if suffix == ".bvh":
        demo = read_bvh_demonstration(p, skeleton, scale=scale, up=up, face_forward=face_forward)
    elif suffix == ".c3d":
        demo = read_c3d(p, skeleton, scale=scale, up=up, fill_gaps=fill_gaps, face_forward=face_forward)
    elif suffix in (".npz", ".csv"):
        if skeleton is not None or scale is not None or up is not None:
            raise InvalidInputError(
                f"{p}: {suffix} files hold keypoints already in metres and kinretarget axes; skeleton=, scale= "
                "and up= apply to .bvh and .c3d files only"
            )
        demo = read_demonstration_npz(p) if suffix == ".npz" else read_demonstration_csv(p)
        turn = False  # kept as saved
    else:
        raise MotionFileError(
            f"cannot read a demonstration from {p}: unknown suffix {p.suffix!r}; supported: {', '.join(SUFFIXES)}"
        )
    n = calibration_frames(demo)
    if n == 0:
        return demo
    if calibration == "keep":
        return dataclasses.replace(demo, calibration_frames=n)
    rest = demo.slice(n)  # as drop_calibration does
    return rest.face_forward() if turn else rest
