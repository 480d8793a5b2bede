"""Plain array files: demonstrations and joint trajectories as ``.npz`` or ``.csv``, written atomically.

The formats are described in :mod:`kinretarget.formats`; the classes save and load themselves
(``Demonstration.save``, ``JointTrajectory.save`` / ``load``). This module is the reading side the
readers of :mod:`kinretarget.io` share: the functions by name, and the demonstration readers' checks.

The readers refuse what is not a regular file (a named pipe, a device), a ``.npz`` member whose ``.npy``
header declares more data than the file can hold (checked before anything is allocated, see
:data:`kinretarget.files.MAX_ARRAY_BYTES`), and demonstration positions beyond :data:`MAX_COORDINATE`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from kinretarget.demonstration import Demonstration
from kinretarget.errors import InvalidInputError, MotionFileError
from kinretarget.formats import atomic_write, read_demonstration_csv_fields, read_demonstration_npz_fields
from kinretarget.trajectory import JointTrajectory

__all__ = [
    "MAX_COORDINATE",
    "atomic_write",
    "read_demonstration_csv",
    "read_demonstration_npz",
    "read_joint_trajectory",
    "write_demonstration",
    "write_joint_trajectory",
]

#: The largest |coordinate| a demonstration file may hold [m]: 1000 km, far beyond any capture volume; a
#: larger value is corrupt data, not a position in metres.
MAX_COORDINATE = 1e6


def write_demonstration(demo: Demonstration, path: str | Path) -> Path:
    """Write a demonstration to ``.npz`` or ``.csv`` (by suffix), atomically (:meth:`Demonstration.save`).

    Raises:
        InvalidInputError: another suffix.
        MotionFileError: the file cannot be written.
    """
    return demo.save(path)


def _plausible(demo: Demonstration, path: Path) -> Demonstration:
    """``demo``, unless a keypoint has a coordinate beyond :data:`MAX_COORDINATE` [m].

    Raises:
        MotionFileError: names the keypoint, the first frame and the value.
    """
    for name, p in demo.keypoints.items():
        far = np.abs(p) > MAX_COORDINATE
        if far.any():
            frame, axis = (int(i) for i in np.argwhere(far)[0])
            n = int(far.any(axis=1).sum())
            raise MotionFileError(
                f"{path}: keypoint {name!r} is beyond {MAX_COORDINATE:g} m in {n} of {demo.n_frames} frames (first: "
                f"frame {frame}, t = {float(demo.time[frame]):g} s, {'xyz'[axis]} = {float(p[frame, axis])!r} m); "
                "a demonstration file holds positions in metres: convert the file's units or drop the corrupt "
                "frames"
            )
    return demo


def _demonstration(fields: dict[str, Any], path: Path) -> Demonstration:
    try:
        demo = Demonstration(**fields)
    except InvalidInputError as exc:
        raise MotionFileError(f"{path}: {exc}") from exc
    return _plausible(demo, path)


def read_demonstration_npz(path: str | Path) -> Demonstration:
    """Read a demonstration ``.npz`` (``time`` and one ``(T, 3)`` array [m] per keypoint, kinretarget axes).

    Raises:
        MotionFileError: missing, not a regular file, unreadable or malformed (the message names the key), a
            member declaring more data than the file holds, or a position beyond :data:`MAX_COORDINATE` [m].
    """
    p = Path(path)
    return _demonstration(read_demonstration_npz_fields(p), p)


def read_demonstration_csv(path: str | Path) -> Demonstration:
    """Read a demonstration ``.csv`` (header ``time,<name>_x,<name>_y,<name>_z,...[,filled]``; [s], [m]).

    Raises:
        MotionFileError: missing, not a regular file, unreadable or malformed (the message names the column or
            row), or a position beyond :data:`MAX_COORDINATE` [m].
    """
    p = Path(path)
    return _demonstration(read_demonstration_csv_fields(p), p)


def write_joint_trajectory(traj: JointTrajectory, path: str | Path) -> Path:
    """Write a joint trajectory to ``.npz`` or ``.csv`` (by suffix), atomically (:meth:`JointTrajectory.save`).

    Raises:
        InvalidInputError: another suffix.
        MotionFileError: the file cannot be written.
    """
    return traj.save(path)


def read_joint_trajectory(path: str | Path) -> JointTrajectory:
    """Read a joint trajectory (``.npz`` or ``.csv``; :meth:`JointTrajectory.load`).

    Raises:
        MotionFileError: missing, unreadable or malformed (the message says what is wrong).
    """
    return JointTrajectory.load(path)
