"""BVH motion files: the skeleton hierarchy, the channels, and joint positions by forward kinematics.

A small reader of our own: the format is a hierarchy of ``JOINT`` blocks with an ``OFFSET`` and a
``CHANNELS`` list each, then ``Frames``, ``Frame Time`` and one line of channel values per frame.
Rotations are Euler angles in degrees applied in the order the channels list them (``Zrotation
Xrotation Yrotation`` means ``R = Rz Rx Ry``); a joint with position channels uses them instead of its
offset (the Bandai files have position channels on every joint).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from kinretarget.errors import MotionFileError
from kinretarget.files import check_regular_file

if TYPE_CHECKING:
    from kinretarget.demonstration import Demonstration
    from kinretarget.io.skeletons import Skeleton

__all__ = ["MAX_FRAME_TIME", "MIN_FRAME_TIME", "BvhMotion", "read_bvh", "read_bvh_demonstration"]

#: The shortest ``Frame Time:`` a BVH file may give [s]: 10 kHz, beyond the fastest motion capture.
MIN_FRAME_TIME = 1e-4
#: The longest ``Frame Time:`` a BVH file may give [s]: 0.1 fps, slower than any capture of motion.
MAX_FRAME_TIME = 10.0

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


_KEYWORDS = frozenset({"HIERARCHY", "ROOT", "JOINT", "End", "Site", "OFFSET", "CHANNELS", "MOTION", "{", "}"})
_LIMIT = 1e9  # no motion value (degrees, file units) is this large; it keeps forward kinematics finite


class _Tokens:
    """The hierarchy's tokens with their line numbers, and error messages that name the file and line."""

    def __init__(self, path: Path, lines: list[str]) -> None:
        self.path = path
        self.tokens: list[str] = []
        self.lines: list[int] = []
        self.motion_line = -1  # index into ``lines`` of the line that holds MOTION
        for n, line in enumerate(lines):
            parts = line.split()
            if parts and parts[0] == "MOTION":
                self.motion_line = n
                break
            self.tokens.extend(parts)
            self.lines.extend([n + 1] * len(parts))
        self.n_lines = len(lines)
        self.k = 0

    def fail(self, what: str, k: int | None = None) -> MotionFileError:
        k = self.k if k is None else k
        if k < len(self.tokens):
            where = f"line {self.lines[k]}"
            found = f", found {self.tokens[k]!r}"
        else:
            where = f"line {self.motion_line + 1}" if self.motion_line >= 0 else f"end of file (line {self.n_lines})"
            found = ", found MOTION" if self.motion_line >= 0 else ", found the end of the file (truncated?)"
        return MotionFileError(f"{self.path}, {where}: malformed BVH: expected {what}{found}")

    def peek(self) -> str | None:
        return self.tokens[self.k] if self.k < len(self.tokens) else None

    def take(self, what: str) -> str:
        tok = self.peek()
        if tok is None:
            raise self.fail(what)
        self.k += 1
        return tok

    def expect(self, word: str) -> None:
        if self.peek() != word:
            raise self.fail(repr(word))
        self.k += 1

    def number(self, what: str) -> float:
        tok = self.take(what)
        try:
            value = float(tok)
        except ValueError:
            raise self.fail(f"{what} (a number)", self.k - 1) from None
        if not (math.isfinite(value) and abs(value) <= _LIMIT):
            raise self.fail(f"{what} (a finite number of magnitude <= {_LIMIT:g})", self.k - 1)
        return value

    def count(self, what: str) -> int:
        tok = self.take(what)
        if not (tok.isascii() and tok.isdigit()):
            raise self.fail(f"{what} (a whole number)", self.k - 1)
        return int(tok)


@dataclass
class _Hierarchy:
    """The joints of a BVH ``HIERARCHY`` as they are parsed, one keyword at a time."""

    t: _Tokens
    names: list[str] = field(default_factory=list)
    parents: list[int] = field(default_factory=list)
    offsets: list[list[float]] = field(default_factory=list)
    channels: list[tuple[str, ...]] = field(default_factory=list)
    is_end: list[bool] = field(default_factory=list)
    stack: list[int] = field(default_factory=list)

    def parse(self) -> None:
        t = self.t
        if t.peek() != "HIERARCHY":
            raise t.fail("the file to start with HIERARCHY")
        t.k = 1
        while (tok := t.peek()) is not None:
            if tok in ("ROOT", "JOINT"):
                self._joint(tok)
            elif tok == "End":
                self._end_site()
            elif tok == "}":
                self._close()
            elif tok == "OFFSET":
                self._offset()
            elif tok == "CHANNELS":
                self._channels()
            else:
                raise t.fail("ROOT" if not self.names else "JOINT, End Site, OFFSET, CHANNELS, '}' or MOTION")
        if not self.names:
            raise t.fail("a ROOT joint (the hierarchy is empty)")
        if self.stack:
            raise t.fail(f"'}}' closing joint {self.names[self.stack[-1]]!r} (the braces do not close)")

    def _open(self, name: str, end: bool) -> None:
        self.names.append(name)
        self.parents.append(self.stack[-1] if self.stack else -1)
        self.offsets.append([0.0, 0.0, 0.0])
        self.channels.append(())
        self.is_end.append(end)
        self.t.expect("{")
        self.stack.append(len(self.names) - 1)

    def _joint(self, tok: str) -> None:
        t, names, stack = self.t, self.names, self.stack
        if tok == "ROOT" and names:
            raise t.fail("a single ROOT: a second hierarchy is not supported" if not stack else "JOINT, not ROOT")
        if tok == "JOINT" and not stack:
            raise t.fail("ROOT before any JOINT" if not names else "MOTION after the root's closing brace")
        if stack and self.is_end[stack[-1]]:
            raise t.fail("'}' (an End Site cannot contain joints)")
        t.k += 1
        name = t.take(f"the name of the {tok}")
        if name in _KEYWORDS:
            raise t.fail(f"a name after {tok}", t.k - 1)
        if name in names:
            raise t.fail(f"a new joint name ({name!r} is used twice)", t.k - 1)
        self._open(name, False)

    def _end_site(self) -> None:
        t = self.t
        if not self.stack or self.is_end[self.stack[-1]]:
            raise t.fail("End Site inside a joint")
        t.k += 1
        t.expect("Site")
        self._open(f"{self.names[self.stack[-1]]}_end", True)

    def _close(self) -> None:
        if not self.stack:
            raise self.t.fail("ROOT" if not self.names else "MOTION after the root's closing brace")
        self.stack.pop()
        self.t.k += 1

    def _offset(self) -> None:
        t = self.t
        if not self.stack:
            raise t.fail("ROOT" if not self.names else "OFFSET inside a joint")
        t.k += 1
        self.offsets[self.stack[-1]] = [t.number("an OFFSET coordinate") for _ in range(3)]

    def _channels(self) -> None:
        t = self.t
        if not self.stack or self.is_end[self.stack[-1]]:
            raise t.fail("CHANNELS inside a joint (an End Site has none)")
        t.k += 1
        n = t.count("the number of CHANNELS")
        if n > 6:
            raise t.fail("at most 6 channels (3 positions, 3 rotations)", t.k - 1)
        chans = tuple(t.take(f"{n} channel names") for _ in range(n))
        for c, chan in enumerate(chans):
            if chan not in _ROT and chan not in _POS:
                raise t.fail(f"channel names among {', '.join([*_POS, *_ROT])} (unknown channels)", t.k - n + c)
        if len(set(chans)) != n:
            raise t.fail("distinct channel names (a repeated channel)", t.k - n)
        self.channels[self.stack[-1]] = chans


class _MotionHeader(NamedTuple):
    n_frames: int
    frame_time: float  # [s]
    frames_line: int  # line of 'Frames:' (1-based)
    data_start: int  # index into the file's lines of the first frame


def _motion_header(p: Path, lines: list[str], motion_line: int) -> _MotionHeader:
    """``Frames:`` and ``Frame Time:`` after ``MOTION`` (``lines[motion_line]``), checked."""
    motion = lines[motion_line:]
    m = _Tokens(p, [])
    for n, line in enumerate(motion):
        parts = line.split()
        m.tokens.extend(parts)
        m.lines.extend([motion_line + n + 1] * len(parts))
        if len(m.tokens) >= 6:
            data_start = motion_line + n + 1
            break
    else:
        data_start = len(lines)
    m.n_lines = len(lines)
    m.k = 1
    m.expect("Frames:")
    n_frames = m.count("the frame count after 'Frames:'")
    frames_line = m.lines[m.k - 1]
    m.expect("Frame")
    m.expect("Time:")
    frame_time = m.number("the frame time [s] after 'Frame Time:'")
    if frame_time <= 0:
        raise m.fail("a positive frame time [s]", m.k - 1)
    if not MIN_FRAME_TIME <= frame_time <= MAX_FRAME_TIME:
        raise MotionFileError(
            f"{p}, line {m.lines[m.k - 1]}: implausible BVH frame time 'Frame Time: {m.tokens[m.k - 1]}' "
            f"({frame_time:g} s per frame, {1.0 / frame_time:g} fps); expected seconds per frame between "
            f"{MIN_FRAME_TIME:g} s ({1.0 / MIN_FRAME_TIME:g} fps) and {MAX_FRAME_TIME:g} s "
            f"({1.0 / MAX_FRAME_TIME:g} fps), e.g. 0.0083333 for 120 fps: fix the 'Frame Time:' line (seconds "
            "per frame, not frames per second)"
        )
    if n_frames < 1:
        raise m.fail("at least one frame", 2)
    if len(m.tokens) > 6:
        raise m.fail("the first frame on the line after 'Frame Time:'", 6)
    return _MotionHeader(n_frames, frame_time, frames_line, data_start)


def _motion_values(p: Path, rows: list[str], header: _MotionHeader, n_channels: int) -> np.ndarray:
    """The frames ``(n_frames, n_channels)`` of ``rows`` (the lines after the header), checked."""
    n_frames, data_start = header.n_frames, header.data_start
    data = " ".join(rows).split()
    if len(data) != n_frames * n_channels:
        counts = [(data_start + i + 1, len(r.split())) for i, r in enumerate(rows) if r.strip()]
        wrong = next(((ln, c) for ln, c in counts if c != n_channels), None)
        detail = (
            f"line {wrong[0]} has {wrong[1]} values, expected one frame of {n_channels} channels"
            + (" (truncated?)" if wrong[0] == counts[-1][0] else "")
            if wrong
            else f"{len(counts)} frame lines of {n_channels} values follow"
        )
        whole, part = divmod(len(data), n_channels)
        found = f"{whole} frame{'' if whole == 1 else 's'}" + (f" and {part} values of one more" if part else "")
        raise MotionFileError(
            f"{p}: malformed BVH: 'Frames: {n_frames}' (line {header.frames_line}) declares {n_frames} frames of "
            f"{n_channels} channels ({n_frames * n_channels} values), found {found} ({len(data)} values): "
            f"{detail}. Export the file again if it was cut short, or make 'Frames:' the number of frame lines"
        )
    try:
        values = np.array(data, dtype=float)
    except ValueError:
        values = np.array([float(v) if _is_float(v) else math.nan for v in data])
    values = values.reshape(n_frames, n_channels)
    ok = np.isfinite(values) & (np.abs(values) <= _LIMIT)
    if not ok.all():
        frame, c = (int(i) for i in np.argwhere(~ok)[0])
        bad_line = data_start + 1 + _row_of_frame(rows, frame, n_channels)
        bad = data[frame * n_channels + c]
        if not _is_float(bad):
            kind = "not a number"
        else:
            kind = "NaN or infinite" if not math.isfinite(float(bad)) else "implausibly large"
        raise MotionFileError(
            f"{p}, line {bad_line}: malformed BVH motion values: frame {frame}, channel {c} is {bad!r} ({kind}); "
            f"expected a finite number of magnitude <= {_LIMIT:g}"
        )
    return values


def read_bvh(path: str | Path) -> BvhMotion:
    """Read a BVH file.

    Raises:
        MotionFileError: the file is missing, not a regular file (a named pipe, a device) or malformed (the
            message names the file, the line and what was expected there), or its ``Frame Time:`` is outside
            [:data:`MIN_FRAME_TIME`, :data:`MAX_FRAME_TIME`] s.
    """
    p = Path(path)
    check_regular_file(p, "BVH file")
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise MotionFileError(f"cannot read BVH file {p}: {exc}") from exc
    lines = text.lstrip("\ufeff").splitlines()
    tokens = _Tokens(p, lines)
    hierarchy = _Hierarchy(tokens)
    hierarchy.parse()
    if tokens.motion_line < 0:
        raise MotionFileError(f"{p}, end of file (line {len(lines)}): malformed BVH: no MOTION section (truncated?)")
    header = _motion_header(p, lines, tokens.motion_line)
    n_channels = sum(len(c) for c in hierarchy.channels)
    if n_channels == 0:
        raise MotionFileError(f"{p}: malformed BVH: the hierarchy has no CHANNELS, so the file holds no motion")
    return BvhMotion(
        path=p,
        names=tuple(hierarchy.names),
        parents=tuple(hierarchy.parents),
        offsets=np.array(hierarchy.offsets),
        channels=tuple(hierarchy.channels),
        frame_time=header.frame_time,
        values=_motion_values(p, lines[header.data_start :], header, n_channels),
    )


def _is_float(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _row_of_frame(rows: list[str], frame: int, n_channels: int) -> int:
    """Index in ``rows`` of the line holding frame ``frame``'s values (lines may be blank)."""
    seen = 0
    target = frame * n_channels
    for i, r in enumerate(rows):
        seen += len(r.split())
        if seen > target:
            return i
    return len(rows) - 1


def read_bvh_demonstration(
    path: str | Path,
    skeleton: Skeleton | str | Mapping[str, str | Sequence[str]] | None = None,
    *,
    scale: float | None = None,
    up: str | None = None,
    face_forward: bool = True,
) -> Demonstration:
    """Read a BVH file as a :class:`~kinretarget.trajectory.Demonstration` (metres, z up, facing +x).

    Args:
        path: the BVH file.
        skeleton: a :class:`~kinretarget.io.skeletons.Skeleton`, a preset name, a mapping keypoint ->
            joint name(s), or None to detect the preset from the joint names.
        scale: file units -> metres (required with a mapping; overrides a preset's).
        up: the file's up axis, ``"y"`` or ``"z"`` (required with a mapping; overrides a preset's).
        face_forward: turn about z so that the demonstrator faces +x in the first frame.

    Raises:
        MotionFileError: a malformed file, or a skeleton whose joints the file lacks.
    """
    from kinretarget.io.skeletons import resolve_skeleton, with_hands

    motion = read_bvh(path)
    skel = resolve_skeleton(skeleton, motion.names, scale=scale, up=up, source=str(motion.path))
    skel, offsets = with_hands(skel, motion.names, motion.parents, motion.offsets)  # the preset's hand keypoints
    motion = replace(motion, offsets=offsets)
    return skel.convert(motion.names, motion.positions(), motion.times, str(motion.path), face_forward=face_forward)
