"""Safe array files: the checks and writers every file format of kinretarget shares.

- :func:`check_regular_file`: refuse a named pipe or a device before anything opens it.
- :func:`load_npz`: a ``.npz`` file's arrays, no pickles, every member's ``.npy`` header checked against
  the file's size before anything is allocated (:data:`MAX_ARRAY_BYTES`).
- :func:`npz_writer`, :func:`table_writer`: writers for :func:`kinretarget.atomic.atomic_write`; a
  reader never sees a half-written file.
- :func:`read_table`: a comma-separated table after ``# key: value`` comment lines.
- :func:`with_metadata`, :func:`read_versioned_npz`: a ``.npz`` with a JSON ``metadata`` member naming its
  format and version (repertoires, gestural languages).

Errors are :class:`~kinretarget.errors.MotionFileError` with the file's path in the message.
"""

from __future__ import annotations

import io
import json
import math
import os
import stat
import zipfile
import zlib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any, NamedTuple

import numpy as np

from kinretarget.errors import MotionFileError

__all__ = [
    "MAX_ARRAY_BYTES",
    "Table",
    "VersionedNpz",
    "check_regular_file",
    "load_npz",
    "npz_writer",
    "one_line",
    "read_table",
    "read_versioned_npz",
    "string_member",
    "table_writer",
    "with_metadata",
]

#: The largest array one ``.npz`` member may hold [bytes]: 2 GiB, 89 million frames of one keypoint (T, 3)
#: in float64, some 200 hours at 120 fps. A header declaring more is refused before anything is allocated.
MAX_ARRAY_BYTES = 2**31
# how much a zip member's data may grow when it is uncompressed: not at all when stored, at most 1032:1 by
# deflate (numpy.savez and numpy.savez_compressed use these two); other methods have no such bound
_MAX_EXPANSION = {zipfile.ZIP_STORED: 1, zipfile.ZIP_DEFLATED: 1032}


def check_regular_file(path: Path, what: str, *, missing_ok: bool = False) -> None:
    """Refuse ``path`` unless it is a regular file (symbolic links are followed), before anything opens it.

    A named pipe blocks its reader until something writes to it, and a character device such as
    ``/dev/zero`` never ends: reading either would hang or fill the memory. The motion readers of
    :mod:`kinretarget.io` share this check.

    Args:
        path: the file.
        what: what the file should be, for the message (``"BVH file"``).
        missing_ok: return quietly when nothing is at ``path`` (the caller reports it its own way).

    Raises:
        MotionFileError: nothing at ``path`` (unless ``missing_ok``), or something other than a regular file
            there (the message says what: a directory, a named pipe, a device, a socket).
    """
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        if missing_ok:
            return
        raise MotionFileError(f"cannot read {what} {path}: no such file") from None
    except OSError as exc:
        raise MotionFileError(f"cannot read {what} {path}: {exc}") from exc
    if stat.S_ISREG(mode):
        return
    kinds = [
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a named pipe (FIFO)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ]
    kind = next((name for test, name in kinds if test(mode)), "a special file")
    raise MotionFileError(
        f"cannot read {what} {path}: it is {kind}, not a regular file; save the motion to a file first and pass "
        "that file's path"
    )


def npz_writer(arrays: Mapping[str, np.ndarray]) -> Callable[[IO[bytes]], None]:
    """A writer of ``arrays`` as a ``.npz`` file (deflated members, no pickles).

    ``np.savez`` takes the arrays as keyword arguments, so a keypoint called ``"file"`` would clash with
    its own; this one takes a mapping.
    """

    def write(f: IO[bytes]) -> None:
        with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_DEFLATED) as z:
            for key, value in arrays.items():
                with z.open(f"{key}.npy", "w", force_zip64=True) as g:
                    np.lib.format.write_array(g, np.asarray(value), allow_pickle=False)

    return write


def table_writer(lines: list[str], table: np.ndarray, int_columns: int = 0) -> Callable[[IO[bytes]], None]:
    """A writer of ``lines`` then ``table`` as CSV rows, 17 significant digits (last ``int_columns``: integers)."""

    def write(f: IO[bytes]) -> None:
        buf = io.StringIO()
        buf.write("\n".join(lines) + "\n")
        n_float = table.shape[1] - int_columns
        fmt = ["%.17g"] * n_float + ["%d"] * int_columns
        if table.shape[0]:
            np.savetxt(buf, table, fmt=fmt, delimiter=",")
        f.write(buf.getvalue().encode("utf-8"))

    return write


def one_line(text: str) -> str:
    """``text`` with every run of white space (newlines too) made one space: safe in a one-line header."""
    return " ".join(text.split())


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


def load_npz(path: Path) -> dict[str, np.ndarray]:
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


def string_member(value: np.ndarray, key: str, path: Path) -> str:
    """The string a 0-d unicode member holds.

    Raises:
        MotionFileError: the member is anything else.
    """
    if value.dtype.kind != "U" or value.ndim != 0:
        raise MotionFileError(
            f"{path}: {key!r} must be a 0-d unicode array (a string), got {value.dtype} {value.shape}"
        )
    return str(value)


class Table(NamedTuple):
    """A CSV file read by :func:`read_table`."""

    meta: dict[str, str]  #: the comment lines ``# key: value`` as a mapping (the first of each key)
    header: list[str]  #: the column names
    comments: list[str]  #: the comment lines as they are
    rows: np.ndarray  #: the numbers ``(n_rows, n_columns)``
    header_line: int  #: the header's line number (1-based)


def read_table(path: Path) -> Table:
    """Comment lines, a header and comma-separated numbers.

    Raises:
        MotionFileError: not a regular file, unreadable, no header, no rows, or rows that are not numbers
            or do not match the header.
    """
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
    return Table(meta, header, comments, table, i + 1)


# -- versioned files ---------------------------------------------------------------------------------------
def with_metadata(
    fmt: str, version: int, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
) -> dict[str, np.ndarray]:
    """``arrays`` and a ``metadata`` member: the JSON of ``{"format": fmt, "version": version, **meta}``.

    The layout of every versioned kinretarget ``.npz`` (repertoires, gestural languages); read back with
    :func:`read_versioned_npz`.
    """
    head = {"format": fmt, "version": version, **meta}
    return {"metadata": np.array(json.dumps(head, ensure_ascii=False)), **arrays}


class VersionedNpz(NamedTuple):
    """A file written with :func:`with_metadata`, as read by :func:`read_versioned_npz`."""

    meta: dict[str, Any]
    """The parsed metadata (``format``, ``version`` and the writer's fields)."""
    arrays: dict[str, np.ndarray]
    """The other members."""


def read_versioned_npz(path: Path, fmt: str, max_version: int, what: str) -> VersionedNpz:
    """The metadata (parsed JSON) and the other arrays of a file written with :func:`with_metadata`.

    Every member is checked as by :func:`load_npz`; the metadata must name ``fmt`` and a version from 1
    to ``max_version``.

    Args:
        path: the file.
        fmt: the format name its metadata must hold (``"kinretarget-repertoire"``).
        max_version: the newest version this code reads.
        what: the kind of file, for messages (``"repertoire"``).

    Raises:
        MotionFileError: no such file, not a readable ``.npz``, no metadata, another format, or a version
            this code does not read.
    """
    if not path.is_file():
        raise MotionFileError(f"{what} file {path} does not exist")
    try:
        arrays = load_npz(path)
    except MotionFileError as exc:
        raise MotionFileError(f"cannot read {what} file {path}: {exc}") from exc
    if "metadata" not in arrays:
        raise MotionFileError(f"{path} is not a kinretarget {what} (no 'metadata' entry)")
    try:
        meta = json.loads(string_member(arrays.pop("metadata"), "metadata", path))
    except json.JSONDecodeError as exc:
        raise MotionFileError(f"cannot read {what} file {path}: its metadata is not JSON: {exc}") from exc
    found = meta.get("format") if isinstance(meta, dict) else None
    if found != fmt:
        raise MotionFileError(f"{path} is not a kinretarget {what} (format {found!r}, not {fmt!r})")
    version = meta.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= max_version:
        raise MotionFileError(f"{path} has {what} format version {version!r}; this kinretarget reads 1..{max_version}")
    return VersionedNpz(meta, arrays)
