"""BVH motion files: the skeleton hierarchy, the channels, and joint positions by forward kinematics.

A small reader of our own: the format is a hierarchy of ``JOINT`` blocks with an ``OFFSET`` and a
``CHANNELS`` list each, then ``Frames``, ``Frame Time`` and one line of channel values per frame.
Rotations are Euler angles in degrees applied in the order the channels list them (``Zrotation
Xrotation Yrotation`` means ``R = Rz Rx Ry``); a joint with position channels uses them instead of its
offset (the Bandai files have position channels on every joint).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kinretarget.errors import MotionFileError

__all__ = ["BvhMotion", "read_bvh"]

_ROT = {"Xrotation": 0, "Yrotation": 1, "Zrotation": 2}
_POS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}


@dataclass(frozen=True)
class BvhMotion:
    """A parsed BVH file.

    Attributes:
        path: the file.
        names: joint names in file order (end sites are ``<parent>_end``).
        parents: index of each joint's parent (-1 for the root).
        offsets: ``(J, 3)`` joint offsets in the file's units.
        channels: per joint, its channel names.
        frame_time: seconds per frame [s].
        values: ``(F, C)`` channel values (degrees for rotations, file units for positions).
    """

    path: Path
    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    frame_time: float
    values: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.values.shape[0])

    @property
    def times(self) -> np.ndarray:
        """Time stamps ``(F,)`` [s]."""
        result: np.ndarray = np.arange(self.n_frames) * self.frame_time
        return result

    def index(self, name: str) -> int:
        """Index of joint ``name``."""
        if name not in self.names:
            from kinretarget.errors import UnknownNameError

            raise UnknownNameError("BVH joint", name, self.names, hint=str(self.path))
        return self.names.index(name)

    def positions(self) -> np.ndarray:
        """World positions ``(F, J, 3)`` of every joint, in the file's units and axes."""
        F = self.n_frames
        J = len(self.names)
        R_world = np.empty((J, F, 3, 3))
        p_world = np.empty((J, F, 3))
        col = 0
        for j in range(J):
            chans = self.channels[j]
            local_p = np.broadcast_to(self.offsets[j], (F, 3)).copy()
            R = np.broadcast_to(np.eye(3), (F, 3, 3)).copy()
            for c, name in enumerate(chans):
                v = self.values[:, col + c]
                if name in _POS:
                    local_p[:, _POS[name]] = v
                else:
                    R = R @ _axis_rotation(_ROT[name], np.radians(v))
            col += len(chans)
            parent = self.parents[j]
            if parent < 0:
                R_world[j], p_world[j] = R, local_p
            else:
                R_world[j] = R_world[parent] @ R
                p_world[j] = p_world[parent] + np.einsum("fij,fj->fi", R_world[parent], local_p)
        result: np.ndarray = np.transpose(p_world, (1, 0, 2))
        return result


def _axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros((angle.shape[0], 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[:, axis, axis] = 1.0
    R[:, i, i] = c
    R[:, j, j] = c
    R[:, i, j] = -s
    R[:, j, i] = s
    return R


def read_bvh(path: str | Path) -> BvhMotion:
    """Read a BVH file.

    Raises:
        MotionFileError: the file is missing or malformed (the message names the line).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise MotionFileError(f"cannot read BVH file {p}: {exc}") from exc
    tokens = text.split()
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    stack: list[int] = []
    k = 0

    def need(cond: bool, what: str) -> None:
        if not cond:
            raise MotionFileError(f"{p}: malformed BVH ({what}, near token {k}: {' '.join(tokens[k : k + 4])!r})")

    def number(tok: str) -> float:
        try:
            value = float(tok)
        except ValueError:
            need(False, f"expected a number, got {tok!r}")
        need(np.isfinite(value), f"non-finite number {tok!r}")
        return value

    need(len(tokens) > 0 and tokens[0] == "HIERARCHY", "it must start with HIERARCHY")
    k = 1
    pending_end = False
    while k < len(tokens) and tokens[k] != "MOTION":
        tok = tokens[k]
        if tok in ("ROOT", "JOINT"):
            need(k + 1 < len(tokens), "a joint without a name")
            need((tok == "ROOT") == (not stack), "ROOT must be the outermost joint and the only one")
            names.append(tokens[k + 1])
            parents.append(stack[-1] if stack else -1)
            offsets.append([0.0, 0.0, 0.0])
            channels.append(())
            k += 2
            pending_end = False
        elif tok == "End":
            need(k + 1 < len(tokens) and tokens[k + 1] == "Site" and bool(stack), "End Site outside a joint")
            names.append(f"{names[stack[-1]]}_end")
            parents.append(stack[-1])
            offsets.append([0.0, 0.0, 0.0])
            channels.append(())
            k += 2
            pending_end = True
        elif tok == "{":
            need(bool(names), "a brace before any joint")
            stack.append(len(names) - 1)
            k += 1
        elif tok == "}":
            need(bool(stack), "an unmatched closing brace")
            stack.pop()
            k += 1
        elif tok == "OFFSET":
            need(k + 3 < len(tokens) and bool(stack), "OFFSET needs three numbers inside a joint")
            offsets[stack[-1]] = [number(t) for t in tokens[k + 1 : k + 4]]
            k += 4
        elif tok == "CHANNELS":
            need(k + 1 < len(tokens) and bool(stack) and not pending_end, "CHANNELS outside a joint")
            n = int(number(tokens[k + 1]))
            chans = tuple(tokens[k + 2 : k + 2 + n])
            need(n >= 0 and len(chans) == n and all(c in _ROT or c in _POS for c in chans), "unknown channels")
            channels[stack[-1]] = chans
            k += 2 + n
        else:
            need(False, f"unexpected token {tok!r}")
    need(bool(names) and not stack, "the hierarchy is empty or its braces do not close")
    need(k + 5 < len(tokens) and tokens[k + 1] == "Frames:", "MOTION must be followed by 'Frames: N'")
    n_frames = int(number(tokens[k + 2]))
    need(tokens[k + 3] == "Frame" and tokens[k + 4] == "Time:", "'Frame Time: dt' must follow the frame count")
    frame_time = number(tokens[k + 5])
    need(frame_time > 0 and n_frames > 0, "frame count and frame time must be positive")
    n_channels = sum(len(c) for c in channels)
    data = tokens[k + 6 :]
    need(
        len(data) == n_frames * n_channels,
        f"{n_frames} frames of {n_channels} channels expected, found {len(data)} values",
    )
    try:
        values = np.array(data, dtype=float).reshape(n_frames, n_channels)
    except ValueError as exc:
        raise MotionFileError(f"{p}: malformed BVH motion values: {exc}") from exc
    if not np.isfinite(values).all():
        raise MotionFileError(f"{p}: BVH motion values contain NaN or infinite numbers")
    return BvhMotion(
        path=p,
        names=tuple(names),
        parents=tuple(parents),
        offsets=np.array(offsets),
        channels=tuple(channels),
        frame_time=frame_time,
        values=values,
    )
