"""Recorded hand + object trajectories as files: what a user with motion capture of their own brings.

Two formats, both plain (another tool writes them with ``numpy.savez`` or a CSV writer):

- ``.npz``: ``time (T,)`` [s] (or ``rate ()`` [Hz]), ``object (T, 3)`` [m], optionally ``hand (T, 3)`` [m];
- ``.csv``: a header ``time,object_x,object_y,object_z`` and optionally ``hand_x,hand_y,hand_z``, one row per
  frame (``#`` comment lines before the header are allowed).

:func:`write_object_demo` writes either atomically (a :class:`~kinretarget.actions.scene.PushRecord`'s box
and hand, for instance); :func:`read_object_demo` reads either into an
:class:`~kinretarget.actions.demo.ObjectDemo`, and a C3D marker capture (001's Vicon) too: the object is
the mean of the markers named as its own (a rigid body's markers move together, so their mean moves as the
object does), the hand the mean of the hand's markers, in metres (POINT:UNITS, or ``scale``) and the
file's axes (the classes do not depend on where the axes point).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kinretarget.actions.demo import ObjectDemo
from kinretarget.errors import InvalidInputError, MotionFileError

__all__ = ["C3dObjectMarkers", "read_object_demo", "write_object_demo"]

_OBJECT = ("object_x", "object_y", "object_z")
_HAND = ("hand_x", "hand_y", "hand_z")


def write_object_demo(path: str | Path, demo: ObjectDemo) -> Path:
    """Write ``demo`` to ``path`` (``.npz`` or ``.csv``), atomically.

    Raises:
        InvalidInputError: another suffix.
        FileWriteError: the file cannot be written.
    """
    from kinretarget.atomic import atomic_savez, atomic_write_text

    p = Path(path)
    if p.suffix == ".npz":
        arrays = {"time": demo.times, "object": demo.positions}
        if demo.hand is not None:
            arrays["hand"] = demo.hand
        return atomic_savez(p, arrays)
    if p.suffix == ".csv":
        columns = ["time", *_OBJECT, *(_HAND if demo.hand is not None else ())]
        parts = [demo.times[:, None], demo.positions, *([demo.hand] if demo.hand is not None else [])]
        table = np.concatenate(parts, axis=1)
        rows = [",".join(f"{v:.9g}" for v in row) for row in table]
        return atomic_write_text(p, "\n".join([",".join(columns), *rows]) + "\n")
    raise InvalidInputError(f"an object demonstration is written as .npz or .csv, not {p.suffix!r} ({p})")


@dataclass(frozen=True)
class C3dObjectMarkers:
    """Which markers of a C3D capture are the object's and the hand's.

    Attributes:
        object: the object's marker labels (at least one).
        hand: the hand's marker labels (none: no hand).
        scale: file units -> metres; ``None``: the file's POINT:UNITS.
        fill_gaps: interpolate these markers linearly across frames where they were not seen (held at
            the ends); False: refuse a capture with gaps in them.
    """

    object: tuple[str, ...]
    hand: tuple[str, ...] = ()
    scale: float | None = None
    fill_gaps: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.object, str) or not self.object:
            raise InvalidInputError(f"C3dObjectMarkers.object must be a tuple of marker labels, got {self.object!r}")
        if isinstance(self.hand, str):
            raise InvalidInputError(f"C3dObjectMarkers.hand must be a tuple of marker labels, got {self.hand!r}")
        if self.scale is not None and not (isinstance(self.scale, (int, float)) and 0.0 < self.scale < 1e3):
            raise InvalidInputError(f"C3dObjectMarkers.scale must be a positive factor to metres, got {self.scale!r}")


def _c3d_demo(p: Path, markers: C3dObjectMarkers) -> ObjectDemo:
    """The object (and hand) of a C3D capture (:class:`C3dObjectMarkers`)."""
    from kinretarget.io.c3d import C3D_UNITS, fill_marker_gaps, read_c3d_markers

    capture = read_c3d_markers(p)
    scale = markers.scale if markers.scale is not None else capture.scale
    if scale is None:
        raise MotionFileError(
            f"{p}: POINT:UNITS is {capture.units!r}, not one of {', '.join(C3D_UNITS)}: give the scale to metres"
        )
    unknown = [m for m in (*markers.object, *markers.hand) if m not in capture.labels]
    if unknown:
        raise MotionFileError(f"{p} has no marker {', '.join(unknown)}; its markers: {', '.join(capture.labels)}")
    columns = sorted({capture.labels.index(m) for m in (*markers.object, *markers.hand)})
    points = fill_marker_gaps(
        capture, columns, source=str(p), fill=markers.fill_gaps, hint="name other markers (C3dObjectMarkers)",
        flagged="C3dObjectMarkers.fill_gaps, or --fill-gaps",
    )  # fmt: skip

    def mean_of(labels: Sequence[str]) -> np.ndarray:
        out: np.ndarray = scale * points[:, [capture.labels.index(m) for m in labels]].mean(axis=1)
        return out

    hand = mean_of(markers.hand) if markers.hand else None
    return ObjectDemo(mean_of(markers.object), capture.times, hand)


def read_object_demo(path: str | Path, markers: C3dObjectMarkers | None = None) -> ObjectDemo:
    """The object demonstration in ``path`` (the module docstring's formats).

    Args:
        path: an ``.npz``, ``.csv`` or ``.c3d`` file.
        markers: for a C3D capture, which markers are the object's and the hand's (required there).

    Raises:
        MotionFileError: unreadable, another suffix, missing members, columns or markers (the message names
            the ones expected, or the capture's markers), gaps in the markers (without ``fill_gaps``), or
            values the demonstration refuses (NaN, times that do not increase, shapes).
        InvalidInputError: a C3D capture without ``markers``.
    """
    from kinretarget.files import load_npz, read_table

    p = Path(path)
    if p.suffix.lower() == ".c3d":
        if markers is None:
            raise InvalidInputError(
                f"{p}: a C3D capture needs its object's marker labels (C3dObjectMarkers, or --object-markers)"
            )
        try:
            return _c3d_demo(p, markers)
        except InvalidInputError as exc:
            raise MotionFileError(f"{p}: {exc}") from exc
    try:
        if p.suffix == ".npz":
            arrays = load_npz(p)
            if "object" not in arrays or ("time" not in arrays and "rate" not in arrays):
                raise MotionFileError(
                    f"{p} has members {sorted(arrays)}: an object demonstration needs 'object' (T, 3) [m] and "
                    "'time' (T,) [s] or 'rate' [Hz], optionally 'hand' (T, 3) [m]"
                )
            hand = arrays.get("hand")
            if "time" in arrays:
                return ObjectDemo(arrays["object"], arrays["time"], hand)
            return ObjectDemo.at_rate(arrays["object"], float(arrays["rate"]), hand)
        if p.suffix == ".csv":
            table = read_table(p)
            missing = [c for c in ("time", *_OBJECT) if c not in table.header]
            if missing:
                raise MotionFileError(
                    f"{p} has columns {table.header}: an object demonstration needs time, {', '.join(_OBJECT)} "
                    f"(and optionally {', '.join(_HAND)}); missing {', '.join(missing)}"
                )
            column = {name: table.rows[:, i] for i, name in enumerate(table.header)}
            positions = np.stack([column[c] for c in _OBJECT], axis=1)
            hand = np.stack([column[c] for c in _HAND], axis=1) if all(c in column for c in _HAND) else None
            return ObjectDemo(positions, column["time"], hand)
    except InvalidInputError as exc:
        raise MotionFileError(f"{p}: {exc}") from exc
    raise MotionFileError(f"{p}: an object demonstration is read from .npz, .csv or .c3d, not {p.suffix!r}")
