"""Recorded hand + object trajectories as files: what a user with motion capture of their own brings.

Two formats, both plain (another tool writes them with ``numpy.savez`` or a CSV writer):

- ``.npz``: ``time (T,)`` [s] (or ``rate ()`` [Hz]), ``object (T, 3)`` [m], optionally ``hand (T, 3)`` [m];
- ``.csv``: a header ``time,object_x,object_y,object_z`` and optionally ``hand_x,hand_y,hand_z``, one row per
  frame (``#`` comment lines before the header are allowed).

:func:`write_object_demo` writes either atomically (a :class:`~kinretarget.actions.scene.PushRecord`'s box
and hand, for instance); :func:`read_object_demo` reads either into an
:class:`~kinretarget.actions.demo.ObjectDemo`. C3D marker captures (001's Vicon) are not read yet.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kinretarget.actions.demo import ObjectDemo
from kinretarget.errors import InvalidInputError, MotionFileError

__all__ = ["read_object_demo", "write_object_demo"]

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


def read_object_demo(path: str | Path) -> ObjectDemo:
    """The object demonstration in ``path`` (the module docstring's formats).

    Raises:
        MotionFileError: unreadable, another suffix, missing members or columns (the message names the ones
            expected), or values the demonstration refuses (NaN, times that do not increase, shapes).
    """
    from kinretarget.files import load_npz, read_table

    p = Path(path)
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
    raise MotionFileError(f"{p}: an object demonstration is read from .npz or .csv, not {p.suffix!r}")
