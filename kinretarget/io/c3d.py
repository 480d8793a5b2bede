"""C3D marker files (read with ezc3d): labelled 3D points per frame, with gaps where a marker was not seen.

A marker is missing in a frame when its coordinates are NaN or its residual is negative (the C3D
convention ezc3d passes on). Gaps are refused by default, naming the markers and frames; with
``fill_gaps=True`` each needed marker is interpolated linearly in time across its gaps (held at the
ends) and the frames are flagged in :attr:`Demonstration.filled <kinretarget.trajectory.Demonstration.filled>`.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kinretarget.demonstration import Demonstration
from kinretarget.errors import MotionFileError
from kinretarget.files import check_regular_file
from kinretarget.io.skeletons import Skeleton, resolve_skeleton

__all__ = ["C3D_UNITS", "C3dMarkers", "fill_marker_gaps", "read_c3d", "read_c3d_markers"]

#: POINT:UNITS values and their size [m].
C3D_UNITS: Mapping[str, float] = {"mm": 1e-3, "cm": 1e-2, "dm": 0.1, "m": 1.0, "in": 0.0254}


@dataclass(frozen=True)
class C3dMarkers:
    """The markers of a C3D file.

    Attributes:
        path: the file.
        labels: marker labels (POINT:LABELS, then LABELS2, ...; surrounding spaces removed).
        rate: frames per second [Hz] (POINT:RATE).
        units: POINT:UNITS as written (``"mm"`` usually; empty if the file does not say).
        points: ``(F, M, 3)`` positions in the file's units and axes, NaN where a marker is missing.
    """

    path: Path
    labels: tuple[str, ...]
    rate: float
    units: str
    points: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.points.shape[0])

    @property
    def times(self) -> np.ndarray:
        """Time stamps ``(F,)`` [s] from the first frame."""
        t: np.ndarray = np.arange(self.n_frames) / self.rate
        return t

    @property
    def valid(self) -> np.ndarray:
        """``(F, M)`` True where the marker was seen."""
        ok: np.ndarray = np.isfinite(self.points).all(axis=2)
        return ok

    @property
    def scale(self) -> float | None:
        """The declared units in metres, or None if the file does not declare known units."""
        return C3D_UNITS.get(self.units.strip().lower())


def _parameter(c3d: object, group: str, name: str) -> list[object] | None:
    try:
        value = c3d["parameters"][group][name]["value"]  # type: ignore[index]
    except (KeyError, TypeError):
        return None
    return list(np.ravel(value)) if not isinstance(value, list) else value


_C3D_BLOCK = 512  # [bytes] the header and the parameter section come in blocks of this size
_BIG_ENDIAN = 86  # the parameter section's processor type for MIPS (SGI) files; 84 Intel and 85 DEC are little-endian


def _declared_frames(path: Path) -> tuple[int, int] | None:
    """The first and last frame numbers the C3D header declares (words 4 and 5), or None if it does not say.

    ezc3d reads a truncated file without complaint, up to its last whole frame, and makes its own header and
    POINT:FRAMES agree with what it found: the declared count is only in the file's first bytes.
    """
    with path.open("rb") as f:
        header = f.read(_C3D_BLOCK)
        if len(header) < 10 or header[1] != 0x50 or header[0] < 1:
            return None
        f.seek((header[0] - 1) * _C3D_BLOCK)
        parameters = f.read(4)
    order = ">" if len(parameters) == 4 and parameters[3] == _BIG_ENDIAN else "<"
    first, last = struct.unpack(f"{order}HH", header[6:10])
    return (first, last) if first >= 1 and last >= first else None


def read_c3d_markers(path: str | Path) -> C3dMarkers:
    """Read the labelled markers of a C3D file.

    Raises:
        MotionFileError: the file is missing, not a regular file (a named pipe, a device), not a C3D file,
            truncated (fewer frames than its header declares), or has no frames, no labels or no rate.
    """
    import ezc3d

    p = Path(path)
    check_regular_file(p, "C3D file")
    try:
        c3d = ezc3d.c3d(str(p))
    except Exception as exc:  # the C++ binding raises assorted types (OSError, RuntimeError, ...)
        raise MotionFileError(f"cannot read C3D file {p}: {exc}") from exc
    labels: list[str] = []
    for key in ["LABELS", *(f"LABELS{i}" for i in range(2, 100))]:
        more = _parameter(c3d, "POINT", key)
        if more is None:
            break
        labels.extend(str(x).strip() for x in more)
    points = np.asarray(c3d["data"]["points"], dtype=float)
    if points.ndim != 3 or points.shape[0] < 3:
        raise MotionFileError(f"{p}: C3D point data of shape {points.shape}, expected (4, markers, frames)")
    n_markers, n_frames = points.shape[1], points.shape[2]
    if n_frames == 0 or n_markers == 0:
        raise MotionFileError(f"{p}: the C3D file has no point data ({n_markers} markers, {n_frames} frames)")
    try:
        declared = _declared_frames(p)
    except OSError as exc:
        raise MotionFileError(f"cannot read C3D file {p}: {exc}") from exc
    if declared is not None and n_frames < declared[1] - declared[0] + 1:
        first, last = declared
        raise MotionFileError(
            f"{p}: truncated C3D file: its header declares {last - first + 1} frames ({first} to {last}), the "
            f"file holds {n_frames} whole frames; copy or export the complete file again"
        )
    if len(labels) < n_markers:
        raise MotionFileError(
            f"{p}: POINT:LABELS names {len(labels)} markers but the file has {n_markers}; label every marker"
        )
    labels = labels[:n_markers]
    rate_value = _parameter(c3d, "POINT", "RATE")
    rate = float(rate_value[0]) if rate_value else math.nan  # type: ignore[arg-type]
    if not (math.isfinite(rate) and rate > 0):
        rate = float(c3d["header"]["points"].get("frame_rate", math.nan))
    if not (math.isfinite(rate) and rate > 0):
        raise MotionFileError(f"{p}: the C3D file gives no positive frame rate (POINT:RATE)")
    units_value = _parameter(c3d, "POINT", "UNITS")
    units = str(units_value[0]).strip() if units_value else ""
    p_file = np.transpose(points[:3], (2, 1, 0)).copy()
    try:
        residuals = np.asarray(c3d["data"]["meta_points"]["residuals"], dtype=float)
    except (KeyError, TypeError):
        residuals = np.zeros((1, n_markers, n_frames))
    if residuals.shape == (1, n_markers, n_frames):
        p_file[residuals[0].T < 0] = np.nan
    return C3dMarkers(path=p, labels=tuple(labels), rate=rate, units=units, points=p_file)


def fill_marker_gaps(
    markers: C3dMarkers,
    columns: Sequence[int],
    *,
    source: str,
    fill: bool,
    hint: str = "name other markers",
    flagged: str = "the frames are flagged in Demonstration.filled",
) -> np.ndarray:
    """The markers' points ``(F, M, 3)`` (file units) with the gaps of ``columns`` interpolated linearly in
    time (held at the ends); the other markers keep their NaNs.

    Raises:
        MotionFileError: one of ``columns`` is missing in every frame (``hint`` says what to do), or has gaps
            and ``fill`` is False.
    """
    p_file = markers.points.copy()
    valid = markers.valid[:, list(columns)]
    missing = ~valid.all(axis=1)
    if not missing.any():
        return p_file
    gaps = [(markers.labels[c], ~valid[:, k]) for k, c in enumerate(columns) if not valid[:, k].all()]
    listing = "; ".join(f"{label}: {int(m.sum())} frames (first {int(np.argmax(m))})" for label, m in gaps[:20])
    never = [label for label, m in gaps if m.all()]
    if never:
        raise MotionFileError(f"{source}: markers {', '.join(never)} are missing in every frame; {hint}")
    if not fill:
        raise MotionFileError(
            f"{source}: needed markers are missing in {int(missing.sum())} of {markers.n_frames} frames "
            f"({listing}). Pass fill_gaps=True to interpolate across the gaps ({flagged}), or fill them in your "
            "capture software"
        )
    frames = np.arange(markers.n_frames)
    for k, c in enumerate(columns):
        ok = valid[:, k]
        if not ok.all():
            for axis in range(3):
                p_file[~ok, c, axis] = np.interp(frames[~ok], frames[ok], p_file[ok, c, axis])
    return p_file


def read_c3d(
    path: str | Path,
    skeleton: Skeleton | str | Mapping[str, str | Sequence[str]] | None = None,
    *,
    scale: float | None = None,
    up: str | None = None,
    fill_gaps: bool = False,
    face_forward: bool = True,
) -> Demonstration:
    """Read a C3D file as a :class:`~kinretarget.trajectory.Demonstration` (metres, z up, facing +x).

    Args:
        path: the C3D file.
        skeleton: a :class:`~kinretarget.io.skeletons.Skeleton`, a preset name, a mapping keypoint ->
            marker label(s), or None to detect the preset (``plug-in-gait``) from the labels.
        scale: file units -> metres; default: the file's POINT:UNITS, else the skeleton's.
        up: the file's up axis, ``"y"`` or ``"z"``; default: the skeleton's (``"z"`` for a mapping).
        fill_gaps: interpolate the needed markers across frames where they are missing, and flag those
            frames in ``filled``; False: refuse a file with gaps in the needed markers.
        face_forward: turn about z so that the demonstrator faces +x in the first frame.

    Raises:
        MotionFileError: a malformed file, missing markers, gaps (without ``fill_gaps``), or a result
            that breaks a physical fact (the message says which option to fix).
    """
    markers = read_c3d_markers(path)
    source = str(markers.path)
    if markers.units and markers.scale is None and scale is None:
        raise MotionFileError(
            f"{source}: unknown POINT:UNITS {markers.units!r} (known: {', '.join(C3D_UNITS)}); pass scale= "
            "(file units -> metres)"
        )
    skel = resolve_skeleton(
        skeleton, markers.labels, scale=scale, up=up, source=source, file_scale=markers.scale, default_up="z"
    )
    index = skel.locate(markers.labels, source)
    cols = sorted(set(index.values()))
    filled = np.asarray(~markers.valid[:, cols].all(axis=1))
    p_file = fill_marker_gaps(
        markers, cols, source=source, fill=fill_gaps, hint="map the keypoints to other markers with skeleton={...}"
    )
    # markers the skeleton does not read may keep their NaNs: the conversion only touches the needed ones
    p_needed = np.zeros_like(p_file)
    p_needed[:, cols] = p_file[:, cols]
    return skel.convert(markers.labels, p_needed, markers.times, source, face_forward=face_forward, filled=filled)
