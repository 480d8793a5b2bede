"""The file formats of the motion data, as plain fields: what :mod:`kinretarget.trajectory` saves and loads.

Demonstration files hold keypoints already in the kinretarget world (metres, z up, x forward, y left):

- ``.npz``: ``time (T,)`` [s] and one ``(T, 3)`` array [m] per keypoint, named after it; optionally
  ``source`` and ``skeleton`` (0-d unicode arrays) and ``filled (T,)`` (bool).
- ``.csv``: optional ``# key: value`` comment lines (``skeleton``, ``source``), then the header
  ``time,left_wrist_x,left_wrist_y,left_wrist_z,...`` (optionally a last ``filled`` column of 0/1),
  then one row per frame.

Joint-trajectory files (see :class:`~kinretarget.trajectory.JointTrajectory`):

- ``.npz``: ``time``, ``joint_names`` (unicode array), ``positions (T, n)`` [rad], ``robot`` (0-d
  unicode), ``arms`` (unicode array), ``status (T, n_arms)`` (int32); no pickles. Format 2 (a
  whole-body trajectory) adds ``format_version`` (2) and ``base (T, 7)``: the floating base's position
  [m] and quaternion ``(x, y, z, w)``; a file without ``format_version`` is format 1 (no base).
- ``.csv``: a first line ``# robot: talos; arms: left,right`` (format 2: ``...; format: 2``), the header
  ``time,<joint names...>,status_<arm>...`` (format 2: ``time,base_x,base_y,base_z,base_qx,base_qy,
  base_qz,base_qw,<joint names...>,status_<arm>...``), one row per frame.

Numbers are written with 17 significant digits, so a CSV file reads back exactly. Every writer writes a
temporary file in the target's folder and renames it over the target: a reader never sees a half-written
file, and a failed write leaves the old file as it was.

The functions here know the formats but not the classes: the readers return the fields a class is built
from, the writers take them. :class:`~kinretarget.trajectory.Demonstration` and
:class:`~kinretarget.trajectory.JointTrajectory` build themselves from them (``save``, ``load``), and
:mod:`kinretarget.io.arrays` adds the demonstration readers' plausibility checks.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from kinretarget.atomic import atomic_write as _atomic_write
from kinretarget.errors import InvalidInputError, MotionFileError
from kinretarget.files import load_npz, npz_writer, one_line, read_table, string_member, table_writer

__all__ = [
    "atomic_write",
    "read_demonstration_csv_fields",
    "read_demonstration_npz_fields",
    "read_joint_trajectory_fields",
    "write_demonstration_file",
    "write_joint_trajectory_file",
]

_FORMATS = (".npz", ".csv")
_ROBOT_LINE = re.compile(
    r"^#\s*robot:\s*(?P<robot>[^;]*?)\s*;\s*arms:\s*(?P<arms>[^;]*?)\s*(;\s*format:\s*(?P<format>\S+)\s*)?$"
)
#: The joint-trajectory format this version writes when a base pose is present (format 1 has none).
TRAJECTORY_FORMAT_VERSION = 2
BASE_COLUMNS = ("base_x", "base_y", "base_z", "base_qx", "base_qy", "base_qz", "base_qw")


def _suffix(path: Path, what: str) -> str:
    suffix = path.suffix.lower()
    if suffix not in _FORMATS:
        raise InvalidInputError(f"cannot write {what} to {path}: use a .npz or .csv file name")
    return suffix


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], object]) -> Path:
    """:func:`kinretarget.atomic.atomic_write` for motion files: the folder must exist.

    Raises:
        MotionFileError: the folder does not exist or the file cannot be written. Any exception of
            ``write`` propagates; either way no temporary file is left and ``path`` is unchanged.
    """
    return _atomic_write(path, write, error=MotionFileError)


# -- demonstrations --------------------------------------------------------------------------------------
def write_demonstration_file(
    path: str | Path,
    *,
    time: np.ndarray,
    keypoints: Mapping[str, np.ndarray],
    source: str,
    skeleton: str,
    filled: np.ndarray,
) -> Path:
    """Write a demonstration's fields to ``.npz`` or ``.csv`` (by suffix), atomically.

    Raises:
        InvalidInputError: another suffix.
        MotionFileError: the file cannot be written.
    """
    p = Path(path)
    if _suffix(p, "a demonstration") == ".npz":
        arrays: dict[str, np.ndarray] = {
            "time": time,
            "source": np.array(source, dtype=str),
            "skeleton": np.array(skeleton, dtype=str),
            "filled": filled,
            **keypoints,
        }
        return atomic_write(p, npz_writer(arrays))
    header = ["time", *(f"{n}_{a}" for n in keypoints for a in "xyz")]
    columns = [time[:, None], *keypoints.values()]
    with_filled = bool(filled.any())
    if with_filled:
        header.append("filled")
        columns.append(filled[:, None].astype(float))
    lines = [
        "# kinretarget demonstration: metres, z up, x forward, y left",
        f"# skeleton: {one_line(skeleton)}",
        f"# source: {one_line(source)}",
        ",".join(header),
    ]
    return atomic_write(p, table_writer(lines, np.hstack(columns), int_columns=int(with_filled)))


def read_demonstration_npz_fields(path: Path) -> dict[str, Any]:
    """The fields of a demonstration ``.npz``: ``time``, ``keypoints``, ``source``, ``skeleton``, ``filled``.

    Raises:
        MotionFileError: missing, not a regular file, unreadable or malformed (the message names the key), or
            a member declaring more data than the file holds.
    """
    arrays = load_npz(path)
    if "time" not in arrays:
        raise MotionFileError(f"{path}: no 'time' array; a demonstration .npz needs 'time' and one (T, 3) per keypoint")
    source = string_member(arrays.pop("source"), "source", path) if "source" in arrays else str(path)
    skeleton = string_member(arrays.pop("skeleton"), "skeleton", path) if "skeleton" in arrays else "custom"
    filled = arrays.pop("filled", np.zeros(0, dtype=bool))
    time = arrays.pop("time")
    for key, value in [("time", time), *arrays.items()]:
        if value.dtype.kind not in "iuf":
            raise MotionFileError(f"{path}: {key!r} must hold numbers, got dtype {value.dtype}")
    return {"time": time, "keypoints": arrays, "source": source, "skeleton": skeleton, "filled": filled}


def read_demonstration_csv_fields(path: Path) -> dict[str, Any]:
    """The fields of a demonstration ``.csv`` (header ``time,<name>_x,<name>_y,<name>_z,...[,filled]``).

    Raises:
        MotionFileError: missing, not a regular file, unreadable or malformed (the message names the column or
            row).
    """
    table = read_table(path)
    header, line, rows = table.header, table.header_line, table.rows
    if header[0] != "time":
        raise MotionFileError(f"{path}, line {line}: the first column must be 'time' [s], got {header[0]!r}")
    n = len(header)
    filled = np.zeros(0, dtype=bool)
    if header[-1] == "filled":
        column = rows[:, -1]
        if not np.isin(column, (0.0, 1.0)).all():
            raise MotionFileError(f"{path}: the 'filled' column must hold 0 or 1")
        filled = column.astype(bool)
        n -= 1
    if (n - 1) % 3:
        raise MotionFileError(
            f"{path}, line {line}: after 'time' the columns must come in threes <name>_x,<name>_y,<name>_z; "
            f"got {n - 1} columns"
        )
    keypoints: dict[str, np.ndarray] = {}
    for c in range(1, n, 3):
        names = header[c : c + 3]
        base = names[0][:-2]
        if not base or names != [f"{base}_x", f"{base}_y", f"{base}_z"]:
            raise MotionFileError(
                f"{path}, line {line}: columns {c + 1}-{c + 3} must be <name>_x,<name>_y,<name>_z, got "
                f"{','.join(names)}"
            )
        if base in keypoints:
            raise MotionFileError(f"{path}, line {line}: keypoint {base!r} appears twice")
        keypoints[base] = rows[:, c : c + 3]
    return {
        "time": rows[:, 0],
        "keypoints": keypoints,
        "source": table.meta.get("source", str(path)),
        "skeleton": table.meta.get("skeleton", "custom"),
        "filled": filled,
    }


# -- joint trajectories ----------------------------------------------------------------------------------
def write_joint_trajectory_file(
    path: str | Path,
    *,
    time: np.ndarray,
    joint_names: Sequence[str],
    positions: np.ndarray,
    robot: str,
    arms: Sequence[str],
    status: np.ndarray,
    base: np.ndarray | None = None,
) -> Path:
    """Write a joint trajectory's fields to ``.npz`` or ``.csv`` (by suffix), atomically; format 2 when
    ``base (T, 7)`` is given, else format 1.

    Raises:
        InvalidInputError: another suffix.
        MotionFileError: the file cannot be written.
    """
    p = Path(path)
    if _suffix(p, "a joint trajectory") == ".npz":
        arrays = {
            "time": time,
            "joint_names": np.array(joint_names, dtype=str).reshape(-1),
            "positions": positions,
            "robot": np.array(robot, dtype=str),
            "arms": np.array(arms, dtype=str).reshape(-1),
            "status": status,
        }
        if base is not None:
            arrays["base"] = base
            arrays["format_version"] = np.array(TRAJECTORY_FORMAT_VERSION)
        return atomic_write(p, npz_writer(arrays))
    version = f"; format: {TRAJECTORY_FORMAT_VERSION}" if base is not None else ""
    base_columns = list(BASE_COLUMNS) if base is not None else []
    lines = [
        f"# robot: {robot}; arms: {','.join(arms)}{version}",
        ",".join(["time", *base_columns, *joint_names, *(f"status_{a}" for a in arms)]),
    ]
    parts = [time[:, None]] + ([base] if base is not None else []) + [positions, status.astype(float)]
    table = np.hstack(parts)
    return atomic_write(p, table_writer(lines, table, int_columns=len(arms)))


def _trajectory_npz(path: Path) -> dict[str, Any]:
    arrays = load_npz(path)
    keys = ("time", "joint_names", "positions", "robot", "arms", "status")
    missing = [k for k in keys if k not in arrays]
    if missing:
        raise MotionFileError(f"{path}: not a joint trajectory: missing {', '.join(missing)} (has {', '.join(arrays)})")
    for key in ("joint_names", "arms"):
        if arrays[key].dtype.kind != "U" or arrays[key].ndim != 1:
            raise MotionFileError(f"{path}: {key!r} must be a 1-d unicode array, got {arrays[key].dtype}")
    for key in ("time", "positions", "status"):
        if arrays[key].dtype.kind not in "iuf":
            raise MotionFileError(f"{path}: {key!r} must hold numbers, got dtype {arrays[key].dtype}")
    version = int(arrays["format_version"]) if "format_version" in arrays else 1
    if version not in (1, TRAJECTORY_FORMAT_VERSION) or (version == 2) != ("base" in arrays):
        raise MotionFileError(
            f"{path}: joint-trajectory format {version} with{'' if 'base' in arrays else 'out'} a base is not one this "
            f"kinretarget reads (1: no base, {TRAJECTORY_FORMAT_VERSION}: a base); update kinretarget"
        )
    return {
        "time": arrays["time"],
        "joint_names": tuple(str(n) for n in arrays["joint_names"]),
        "positions": arrays["positions"],
        "robot": string_member(arrays["robot"], "robot", path),
        "arms": tuple(str(a) for a in arrays["arms"]),
        "status": arrays["status"],
        "base": arrays["base"] if version == 2 else None,
    }


def _trajectory_csv(path: Path) -> dict[str, Any]:
    table = read_table(path)
    header, comments, line = table.header, table.comments, table.header_line
    m = _ROBOT_LINE.match(comments[0]) if comments else None
    if m is None:
        raise MotionFileError(
            f"{path}, line 1: a joint-trajectory CSV starts with '# robot: <name>; arms: <side>,<side>', "
            f"got {comments[0] if comments else '(no comment line)'!r}"
        )
    arms = tuple(a.strip() for a in m["arms"].split(",") if a.strip())
    version = m["format"] or "1"
    if version not in ("1", str(TRAJECTORY_FORMAT_VERSION)):
        raise MotionFileError(f"{path}, line 1: joint-trajectory format {version!r} is not 1 or 2; update kinretarget")
    n_base = len(BASE_COLUMNS) if version == "2" else 0
    if n_base and tuple(header[1 : 1 + n_base]) != BASE_COLUMNS:
        raise MotionFileError(
            f"{path}, line {table.header_line}: a format-2 header starts with time,{','.join(BASE_COLUMNS)}; "
            f"got {','.join(header[: 1 + n_base])}"
        )
    n_status = len(arms)
    expected_status = [f"status_{a}" for a in arms]
    if header[0] != "time" or len(header) < 1 + n_status or header[len(header) - n_status :] != expected_status:
        raise MotionFileError(
            f"{path}, line {line}: the header must be time,<joint names...>,{','.join(expected_status)}; got "
            f"{','.join(header[:3])},...,{','.join(header[-max(n_status, 1) :])}"
        )
    rows = table.rows
    status = rows[:, len(header) - n_status :]
    if not (status == np.round(status)).all():
        raise MotionFileError(f"{path}: the status columns must hold whole numbers (PoseStatus flags)")
    return {
        "time": rows[:, 0],
        "joint_names": tuple(header[1 + n_base : len(header) - n_status]),
        "positions": rows[:, 1 + n_base : len(header) - n_status],
        "robot": m["robot"],
        "arms": arms,
        "status": status.astype(np.int64),
        "base": rows[:, 1 : 1 + n_base] if n_base else None,
    }


def read_joint_trajectory_fields(path: str | Path) -> dict[str, Any]:
    """The fields of a joint-trajectory file (``.npz`` or ``.csv``), as :class:`JointTrajectory` takes them.

    Raises:
        MotionFileError: missing, unreadable or malformed (the message says what is wrong), or another suffix.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".npz":
        return _trajectory_npz(p)
    if suffix == ".csv":
        return _trajectory_csv(p)
    raise MotionFileError(f"cannot read a joint trajectory from {p}: use a .npz or .csv file")
