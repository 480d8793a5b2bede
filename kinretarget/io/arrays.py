"""Plain array files: demonstrations and joint trajectories as ``.npz`` or ``.csv``, written atomically.

Demonstration files hold keypoints already in the kinretarget world (metres, z up, x forward, y left):

- ``.npz``: ``time (T,)`` [s] and one ``(T, 3)`` array [m] per keypoint, named after it; optionally
  ``source`` and ``skeleton`` (0-d unicode arrays) and ``filled (T,)`` (bool).
- ``.csv``: optional ``# key: value`` comment lines (``skeleton``, ``source``), then the header
  ``time,left_wrist_x,left_wrist_y,left_wrist_z,...`` (optionally a last ``filled`` column of 0/1),
  then one row per frame.

Joint-trajectory files (see :class:`~kinretarget.trajectory.JointTrajectory`):

- ``.npz``: ``time``, ``joint_names`` (unicode array), ``positions (T, n)`` [rad], ``robot`` (0-d
  unicode), ``arms`` (unicode array), ``status (T, n_arms)`` (int32); no pickles.
- ``.csv``: a first line ``# robot: talos; arms: left,right``, the header
  ``time,<joint names...>,status_<arm>...``, one row per frame.

Numbers are written with 17 significant digits, so a CSV file reads back exactly. Every writer writes a
temporary file in the target's folder and renames it over the target (``os.replace``): a reader never
sees a half-written file, and a failed write leaves the old file as it was.

The readers refuse what is not a regular file (a named pipe, a device), a ``.npz`` member whose ``.npy``
header declares more data than the file can hold (checked before anything is allocated, see
:data:`MAX_ARRAY_BYTES`), and demonstration positions beyond :data:`MAX_COORDINATE`.
"""

from __future__ import annotations

import io
import math
import os
import re
import zipfile
import zlib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO

import numpy as np

from kinretarget.atomic import atomic_write as _atomic_write
from kinretarget.errors import InvalidInputError, MotionFileError
from kinretarget.io.files import check_regular_file
from kinretarget.trajectory import Demonstration, JointTrajectory

__all__ = [
    "MAX_ARRAY_BYTES",
    "MAX_COORDINATE",
    "atomic_write",
    "read_demonstration_csv",
    "read_demonstration_npz",
    "read_joint_trajectory",
    "write_demonstration",
    "write_joint_trajectory",
]

_FORMATS = (".npz", ".csv")
#: The largest array one ``.npz`` member may hold [bytes]: 2 GiB, 89 million frames of one keypoint (T, 3)
#: in float64, some 200 hours at 120 fps. A header declaring more is refused before anything is allocated.
MAX_ARRAY_BYTES = 2**31
#: The largest |coordinate| a demonstration file may hold [m]: 1000 km, far beyond any capture volume; a
#: larger value is corrupt data, not a position in metres.
MAX_COORDINATE = 1e6
# how much a zip member's data may grow when it is uncompressed: not at all when stored, at most 1032:1 by
# deflate (numpy.savez and numpy.savez_compressed use these two); other methods have no such bound
_MAX_EXPANSION = {zipfile.ZIP_STORED: 1, zipfile.ZIP_DEFLATED: 1032}
_ROBOT_LINE = re.compile(r"^#\s*robot:\s*(?P<robot>[^;]*?)\s*;\s*arms:\s*(?P<arms>.*?)\s*$")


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


def _write_npz(arrays: Mapping[str, np.ndarray]) -> Callable[[IO[bytes]], None]:
    # np.savez takes the arrays as keyword arguments, so a keypoint called "file" would clash with its own
    def write(f: IO[bytes]) -> None:
        with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_DEFLATED) as z:
            for key, value in arrays.items():
                with z.open(f"{key}.npy", "w", force_zip64=True) as g:
                    np.lib.format.write_array(g, np.asarray(value), allow_pickle=False)

    return write


def _text(lines: list[str], table: np.ndarray, int_columns: int = 0) -> Callable[[IO[bytes]], None]:
    def write(f: IO[bytes]) -> None:
        buf = io.StringIO()
        buf.write("\n".join(lines) + "\n")
        n_float = table.shape[1] - int_columns
        fmt = ["%.17g"] * n_float + ["%d"] * int_columns
        if table.shape[0]:
            np.savetxt(buf, table, fmt=fmt, delimiter=",")
        f.write(buf.getvalue().encode("utf-8"))

    return write


def _one_line(text: str) -> str:
    return " ".join(text.split())


# -- demonstrations --------------------------------------------------------------------------------------
def write_demonstration(demo: Demonstration, path: str | Path) -> Path:
    """Write a demonstration to ``.npz`` or ``.csv`` (by suffix), atomically.

    Raises:
        InvalidInputError: another suffix.
        MotionFileError: the file cannot be written.
    """
    p = Path(path)
    if _suffix(p, "a demonstration") == ".npz":
        arrays: dict[str, np.ndarray] = {
            "time": demo.time,
            "source": np.array(demo.source, dtype=str),
            "skeleton": np.array(demo.skeleton, dtype=str),
            "filled": demo.filled,
            **demo.keypoints,
        }
        return atomic_write(p, _write_npz(arrays))
    header = ["time", *(f"{n}_{a}" for n in demo.names for a in "xyz")]
    columns = [demo.time[:, None], *demo.keypoints.values()]
    with_filled = bool(demo.filled.any())
    if with_filled:
        header.append("filled")
        columns.append(demo.filled[:, None].astype(float))
    lines = [
        "# kinretarget demonstration: metres, z up, x forward, y left",
        f"# skeleton: {_one_line(demo.skeleton)}",
        f"# source: {_one_line(demo.source)}",
        ",".join(header),
    ]
    return atomic_write(p, _text(lines, np.hstack(columns), int_columns=int(with_filled)))


def _check_npz_member(path: Path, z: zipfile.ZipFile, info: zipfile.ZipInfo, file_size: int) -> None:
    """Refuse a member whose ``.npy`` header declares more data than the file holds, before it is read.

    ``file_size`` is the ``.npz`` file's size on disk [bytes]. The zip directory's sizes are checked against
    it (and the member's compression method), then the array's shape and dtype against the member's size.
    """
    name = info.filename
    if info.compress_size > file_size:
        raise MotionFileError(
            f"{path}: corrupt .npz file: the zip directory gives member {name!r} {info.compress_size} compressed "
            f"bytes in a file of {file_size} bytes; write the file again"
        )
    expansion = _MAX_EXPANSION.get(info.compress_type)
    if expansion is not None and info.file_size > expansion * info.compress_size + 1024:
        raise MotionFileError(
            f"{path}: corrupt .npz file: the zip directory gives member {name!r} {info.file_size} bytes "
            f"uncompressed from {info.compress_size} compressed bytes, more than its compression can expand "
            f"({expansion}:1); write the file again"
        )
    with z.open(info) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, _, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise MotionFileError(
                f"{path}: member {name!r} is a .npy file of format version {version[0]}.{version[1]}; arrays of "
                "numbers and strings are version 1.0 or 2.0: save them with numpy.savez"
            )
        header = f.tell()
    n_bytes = math.prod(shape) * dtype.itemsize
    held = info.file_size - header
    if n_bytes > held:
        raise MotionFileError(
            f"{path}: member {name!r} declares a {dtype} array of shape {shape} ({n_bytes} bytes) but holds "
            f"{held} bytes of data: the file is truncated or corrupt; write it again"
        )
    if n_bytes > MAX_ARRAY_BYTES:
        raise MotionFileError(
            f"{path}: member {name!r} declares a {dtype} array of shape {shape} ({n_bytes / 2**30:.3g} GiB), more "
            f"than the {MAX_ARRAY_BYTES / 2**30:g} GiB a motion array may take; split the recording into shorter "
            "files"
        )


def _load_npz(path: Path) -> dict[str, np.ndarray]:
    """The arrays of a ``.npz`` file by name (member name without ``.npy``), no pickles.

    Every member's header is checked (:func:`_check_npz_member`) before its array is allocated.
    """
    check_regular_file(path, ".npz file")
    try:
        with path.open("rb") as f:
            file_size = os.fstat(f.fileno()).st_size
            with zipfile.ZipFile(f) as z:
                arrays: dict[str, np.ndarray] = {}
                for info in z.infolist():
                    if info.is_dir() or not info.filename.endswith(".npy"):
                        raise MotionFileError(
                            f"{path}: member {info.filename!r} is not a .npy array; a .npz file holds .npy arrays "
                            "only (numpy.savez)"
                        )
                    _check_npz_member(path, z, info, file_size)
                    with z.open(info) as g:
                        arrays[info.filename[:-4]] = np.lib.format.read_array(g, allow_pickle=False)
                return arrays
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError, NotImplementedError, zlib.error) as exc:
        raise MotionFileError(f"{path}: not a readable .npz file without pickled objects: {exc}") from exc


def _string(value: np.ndarray, key: str, path: Path) -> str:
    if value.dtype.kind != "U" or value.ndim != 0:
        raise MotionFileError(
            f"{path}: {key!r} must be a 0-d unicode array (a string), got {value.dtype} {value.shape}"
        )
    return str(value)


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


def read_demonstration_npz(path: str | Path) -> Demonstration:
    """Read a demonstration ``.npz`` (``time`` and one ``(T, 3)`` array [m] per keypoint, kinretarget axes).

    Raises:
        MotionFileError: missing, not a regular file, unreadable or malformed (the message names the key), a
            member declaring more data than the file holds, or a position beyond :data:`MAX_COORDINATE` [m].
    """
    p = Path(path)
    arrays = _load_npz(p)
    if "time" not in arrays:
        raise MotionFileError(f"{p}: no 'time' array; a demonstration .npz needs 'time' and one (T, 3) per keypoint")
    source = _string(arrays.pop("source"), "source", p) if "source" in arrays else str(p)
    skeleton = _string(arrays.pop("skeleton"), "skeleton", p) if "skeleton" in arrays else "custom"
    filled = arrays.pop("filled", np.zeros(0, dtype=bool))
    time = arrays.pop("time")
    for key, value in [("time", time), *arrays.items()]:
        if value.dtype.kind not in "iuf":
            raise MotionFileError(f"{p}: {key!r} must hold numbers, got dtype {value.dtype}")
    try:
        demo = Demonstration(time, arrays, source=source, skeleton=skeleton, filled=filled)
    except InvalidInputError as exc:
        raise MotionFileError(f"{p}: {exc}") from exc
    return _plausible(demo, p)


def _read_table(path: Path) -> tuple[dict[str, str], list[str], list[str], np.ndarray, int]:
    """Comment lines (as ``key: value``, plus ``_first``), the header, the raw comment lines, the table, header line."""
    check_regular_file(path, ".csv file")
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise MotionFileError(f"cannot read {path}: {exc}") from exc
    meta: dict[str, str] = {}
    comments: list[str] = []
    i = 0
    while i < len(lines) and (lines[i].startswith("#") or not lines[i].strip()):
        if lines[i].startswith("#"):
            comments.append(lines[i])
            key, sep, value = lines[i][1:].partition(":")
            if sep:
                meta.setdefault(key.strip(), value.strip())
        i += 1
    if i == len(lines):
        raise MotionFileError(f"{path}: no header line (the file is empty or all comments)")
    header = [h.strip() for h in lines[i].split(",")]
    rows = [r for r in lines[i + 1 :] if r.strip() and not r.startswith("#")]
    if not rows:
        raise MotionFileError(f"{path}: no data rows after the header (line {i + 1})")
    try:
        table = np.loadtxt(io.StringIO("\n".join(rows)), delimiter=",", ndmin=2, dtype=float)
    except ValueError as exc:
        raise MotionFileError(
            f"{path}: the rows after the header (line {i + 1}) must be {len(header)} comma-separated numbers: {exc}"
        ) from exc
    if table.shape[1] != len(header):
        raise MotionFileError(f"{path}: the header (line {i + 1}) has {len(header)} columns, the rows {table.shape[1]}")
    return meta, header, comments, table, i + 1


def read_demonstration_csv(path: str | Path) -> Demonstration:
    """Read a demonstration ``.csv`` (header ``time,<name>_x,<name>_y,<name>_z,...[,filled]``; [s], [m]).

    Raises:
        MotionFileError: missing, not a regular file, unreadable or malformed (the message names the column or
            row), or a position beyond :data:`MAX_COORDINATE` [m].
    """
    p = Path(path)
    meta, header, _, table, line = _read_table(p)
    if header[0] != "time":
        raise MotionFileError(f"{p}, line {line}: the first column must be 'time' [s], got {header[0]!r}")
    n = len(header)
    filled = np.zeros(0, dtype=bool)
    if header[-1] == "filled":
        column = table[:, -1]
        if not np.isin(column, (0.0, 1.0)).all():
            raise MotionFileError(f"{p}: the 'filled' column must hold 0 or 1")
        filled = column.astype(bool)
        n -= 1
    if (n - 1) % 3:
        raise MotionFileError(
            f"{p}, line {line}: after 'time' the columns must come in threes <name>_x,<name>_y,<name>_z; "
            f"got {n - 1} columns"
        )
    keypoints: dict[str, np.ndarray] = {}
    for c in range(1, n, 3):
        names = header[c : c + 3]
        base = names[0][:-2]
        if not base or names != [f"{base}_x", f"{base}_y", f"{base}_z"]:
            raise MotionFileError(
                f"{p}, line {line}: columns {c + 1}-{c + 3} must be <name>_x,<name>_y,<name>_z, got {','.join(names)}"
            )
        if base in keypoints:
            raise MotionFileError(f"{p}, line {line}: keypoint {base!r} appears twice")
        keypoints[base] = table[:, c : c + 3]
    try:
        demo = Demonstration(
            table[:, 0],
            keypoints,
            source=meta.get("source", str(p)),
            skeleton=meta.get("skeleton", "custom"),
            filled=filled,
        )
    except InvalidInputError as exc:
        raise MotionFileError(f"{p}: {exc}") from exc
    return _plausible(demo, p)


# -- joint trajectories ----------------------------------------------------------------------------------
def write_joint_trajectory(traj: JointTrajectory, path: str | Path) -> Path:
    """Write a joint trajectory to ``.npz`` or ``.csv`` (by suffix), atomically.

    Raises:
        InvalidInputError: another suffix.
        MotionFileError: the file cannot be written.
    """
    p = Path(path)
    if _suffix(p, "a joint trajectory") == ".npz":
        arrays = {
            "time": traj.time,
            "joint_names": np.array(traj.joint_names, dtype=str).reshape(-1),
            "positions": traj.positions,
            "robot": np.array(traj.robot, dtype=str),
            "arms": np.array(traj.arms, dtype=str).reshape(-1),
            "status": traj.status,
        }
        return atomic_write(p, _write_npz(arrays))
    lines = [
        f"# robot: {traj.robot}; arms: {','.join(traj.arms)}",
        ",".join(["time", *traj.joint_names, *(f"status_{a}" for a in traj.arms)]),
    ]
    table = np.hstack([traj.time[:, None], traj.positions, traj.status.astype(float)])
    return atomic_write(p, _text(lines, table, int_columns=len(traj.arms)))


def read_joint_trajectory(path: str | Path) -> JointTrajectory:
    """Read a joint trajectory written by :func:`write_joint_trajectory` (``.npz`` or ``.csv``).

    Raises:
        MotionFileError: missing, unreadable or malformed (the message says what is wrong).
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".npz":
        arrays = _load_npz(p)
        keys = ("time", "joint_names", "positions", "robot", "arms", "status")
        missing = [k for k in keys if k not in arrays]
        if missing:
            raise MotionFileError(
                f"{p}: not a joint trajectory: missing {', '.join(missing)} (has {', '.join(arrays)})"
            )
        for key in ("joint_names", "arms"):
            if arrays[key].dtype.kind != "U" or arrays[key].ndim != 1:
                raise MotionFileError(f"{p}: {key!r} must be a 1-d unicode array, got {arrays[key].dtype}")
        for key in ("time", "positions", "status"):
            if arrays[key].dtype.kind not in "iuf":
                raise MotionFileError(f"{p}: {key!r} must hold numbers, got dtype {arrays[key].dtype}")
        robot = _string(arrays["robot"], "robot", p)
        fields = {
            "time": arrays["time"],
            "joint_names": tuple(str(n) for n in arrays["joint_names"]),
            "positions": arrays["positions"],
            "robot": robot,
            "arms": tuple(str(a) for a in arrays["arms"]),
            "status": arrays["status"],
        }
    elif suffix == ".csv":
        _, header, comments, table, line = _read_table(p)
        m = _ROBOT_LINE.match(comments[0]) if comments else None
        if m is None:
            raise MotionFileError(
                f"{p}, line 1: a joint-trajectory CSV starts with '# robot: <name>; arms: <side>,<side>', "
                f"got {comments[0] if comments else '(no comment line)'!r}"
            )
        arms = tuple(a.strip() for a in m["arms"].split(",") if a.strip())
        n_status = len(arms)
        expected_status = [f"status_{a}" for a in arms]
        if header[0] != "time" or len(header) < 1 + n_status or header[len(header) - n_status :] != expected_status:
            raise MotionFileError(
                f"{p}, line {line}: the header must be time,<joint names...>,{','.join(expected_status)}; got "
                f"{','.join(header[:3])},...,{','.join(header[-max(n_status, 1) :])}"
            )
        status = table[:, len(header) - n_status :]
        if not (status == np.round(status)).all():
            raise MotionFileError(f"{p}: the status columns must hold whole numbers (PoseStatus flags)")
        fields = {
            "time": table[:, 0],
            "joint_names": tuple(header[1 : len(header) - n_status]),
            "positions": table[:, 1 : len(header) - n_status],
            "robot": m["robot"],
            "arms": arms,
            "status": status.astype(np.int64),
        }
    else:
        raise MotionFileError(f"cannot read a joint trajectory from {p}: use a .npz or .csv file")
    try:
        return JointTrajectory(**fields)  # type: ignore[arg-type]
    except InvalidInputError as exc:
        raise MotionFileError(f"{p}: {exc}") from exc
