"""Behaviours (003 §5.2): what the imitator memorises of a demonstration, in one representation.

A behaviour is a sequence ``(T, A, 3)`` [m] of one point per arm and frame, in each arm's shoulder frame
(x forward, y left, z up), with metadata. Two encodings share it:

- :attr:`Encoding.CELLS`: the imitator grid cells the wrists visit, as cell centres, after outlier removal
  and with self-transitions discarded (:func:`encode_cells`, 003 §5.2);
- :attr:`Encoding.PATHS`: the wrist paths themselves, frame by frame (:func:`encode_paths`).

Either way the local cost between two frames is the sum over arms of the Euclidean distances of their
points [m] (:mod:`kinretarget.recognition.dtw`): for cells, the distance between cell indices times the cell
size.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np

from kinretarget.errors import InvalidInputError

__all__ = [
    "Behaviour",
    "Encoding",
    "clean_cells",
    "clean_cells_frames",
    "encode_cells",
    "encode_paths",
    "outlier_frames",
    "paths_frames",
    "shoulder_frame_paths",
]

DEFAULT_WINDOW = 5  # frames of the outlier window (003 §5.2): a cluster of <= 2 frames cannot move its median
# cells (Chebyshev) a frame may be from its window's median before it is an outlier. Measured on the Bandai
# normal-style wrist paths binned at 2 cm: 2 removes nothing from bow/bye/guide/wave/raise-up and 3 of 224
# frames of punch (the extremes of its fast reversals); 1 would remove 6.
DEFAULT_TOLERANCE = 2


class Encoding(str, Enum):
    """How a behaviour's sequence was made."""

    CELLS = "cells"
    PATHS = "paths"

    @classmethod
    def of(cls, value: Encoding | str) -> Encoding:
        """``value`` as an :class:`Encoding`.

        Raises:
            InvalidInputError: not one of ``"cells"``, ``"paths"``.
        """
        try:
            return cls(value)
        except ValueError:
            raise InvalidInputError(
                f"unknown behaviour encoding {value!r}; valid encodings: {[e.value for e in cls]}"
            ) from None


def as_sequence(sequence: Any, name: str = "sequence", arms: int | None = None) -> np.ndarray:
    """``sequence`` as a C-contiguous float ``(T, A, 3)`` array [m], ``T >= 1``.

    A ``(T, 3)`` array is taken as one arm.

    Raises:
        InvalidInputError: not numbers, another shape, no frame, NaN / infinite entries, or not ``arms`` arms.
    """
    try:
        a = np.array(sequence, dtype=np.float64, order="C")
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be numbers of shape (T, A, 3) [m]: {exc}") from exc
    if a.ndim == 2 and a.shape[-1] == 3:
        a = a[:, None, :]
    if a.ndim != 3 or a.shape[-1] != 3 or a.shape[1] < 1:
        raise InvalidInputError(f"{name} must have shape (T, A, 3) (frames, arms, xyz) [m], got {a.shape}")
    if a.shape[0] < 1:
        raise InvalidInputError(f"{name} has no frame: a behaviour needs at least one")
    if arms is not None and a.shape[1] != arms:
        raise InvalidInputError(f"{name} has {a.shape[1]} arm(s), expected {arms}: shape {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = int(np.argmax(~np.all(np.isfinite(a), axis=(1, 2))))
        raise InvalidInputError(f"{name} has NaN or infinite values (first at frame {bad})")
    return a


@dataclass(frozen=True, eq=False)
class Behaviour:
    """One memorised behaviour.

    Attributes:
        name: its name (the label recognition reports).
        sequence: ``(T, A, 3)`` points [m] in the shoulder frame of each arm (read-only).
        encoding: :class:`Encoding` (a string ``"cells"`` / ``"paths"`` is accepted).
        robot: the imitator it was recorded on.
        grid: a short identifier of the imitator grid (e.g. its spec hash); may be ``""`` for paths.
        arms: the arm names, one per column of ``sequence`` (e.g. ``("left", "right")``).
        source: where it came from (a file, a description).
        resolution: the cell edge [m] for cells; ``None`` for paths.
        label: what the behaviour is an exemplar of, the name recognition reports (``""``: its own
            name). Several behaviours with one label are several exemplars of one gesture.
        performer: who performed it (a person, or a style), ``""`` when unknown. The novelty rule
            measures how far apart a gesture's exemplars by *different* performers are; untagged
            exemplars each count as their own performer.
    """

    name: str
    sequence: np.ndarray
    encoding: Encoding
    robot: str
    grid: str = ""
    arms: tuple[str, ...] = ("left", "right")
    source: str = ""
    resolution: float | None = None
    label: str = ""
    performer: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise InvalidInputError(f"a behaviour needs a non-empty name, got {self.name!r}")
        if not isinstance(self.robot, str) or not self.robot.strip():
            raise InvalidInputError(f"behaviour {self.name!r} needs the imitator's name (robot), got {self.robot!r}")
        for field_name in ("grid", "source", "label", "performer"):
            if not isinstance(getattr(self, field_name), str):
                raise InvalidInputError(f"behaviour {self.name!r}: {field_name} must be a string")
        encoding = Encoding.of(self.encoding)
        arms = tuple(self.arms) if not isinstance(self.arms, str) else (self.arms,)
        if not arms or not all(isinstance(a, str) and a for a in arms) or len(set(arms)) != len(arms):
            raise InvalidInputError(f"behaviour {self.name!r}: arms must be distinct non-empty names, got {arms!r}")
        seq = as_sequence(self.sequence, f"behaviour {self.name!r} sequence", arms=len(arms))
        seq.setflags(write=False)
        resolution = self.resolution
        if encoding is Encoding.CELLS:
            if not (isinstance(resolution, (int, float)) and math.isfinite(resolution) and resolution > 0):
                raise InvalidInputError(
                    f"behaviour {self.name!r} is encoded as cells: it needs the cell edge resolution [m] > 0, "
                    f"got {resolution!r}"
                )
            resolution = float(resolution)
        elif resolution is not None:
            raise InvalidInputError(f"behaviour {self.name!r} is encoded as paths: resolution must be None")
        object.__setattr__(self, "encoding", encoding)
        object.__setattr__(self, "arms", arms)
        object.__setattr__(self, "sequence", seq)
        object.__setattr__(self, "resolution", resolution)
        object.__setattr__(self, "label", self.label.strip() or self.name)

    @property
    def n_frames(self) -> int:
        """Number of elements ``T`` of the sequence."""
        return int(self.sequence.shape[0])

    @property
    def n_arms(self) -> int:
        """Number of arms ``A``."""
        return len(self.arms)

    def renamed(self, name: str) -> Behaviour:
        """The same behaviour under another name (and label, when it was its own)."""
        label = name if self.label == self.name else self.label
        return dataclasses.replace(self, name=name, label=label)

    def _key(self) -> tuple[object, ...]:
        return (
            self.name,
            self.label,
            self.performer,
            self.encoding,
            self.robot,
            self.grid,
            self.arms,
            self.source,
            self.resolution,
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Behaviour):
            return NotImplemented
        return (
            self._key() == other._key()
            and self.sequence.shape == other.sequence.shape
            and bool(np.array_equal(self.sequence, other.sequence))
        )

    __hash__ = None  # type: ignore[assignment]  # equal behaviours may hold different array objects

    def __repr__(self) -> str:
        res = f", resolution={self.resolution}" if self.resolution is not None else ""
        label = f", label={self.label!r}" if self.label != self.name else ""
        return (
            f"Behaviour({self.name!r}{label}, {self.n_frames} frames x {self.arms}, {self.encoding.value}, "
            f"robot={self.robot!r}, grid={self.grid!r}{res})"
        )


def _as_cells(cells: Any) -> np.ndarray:
    try:
        a = np.asarray(cells)
    except (TypeError, ValueError) as exc:  # pragma: no cover - numpy accepts nearly anything
        raise InvalidInputError(f"cells must be integers of shape (T, A, 3): {exc}") from exc
    if a.dtype.kind not in "iu":
        if a.dtype.kind == "f" and np.all(np.isfinite(a)) and np.all(a == np.round(a)):
            a = a.astype(np.int64)
        else:
            raise InvalidInputError(f"cells must be integer cell indices of shape (T, A, 3), got dtype {a.dtype}")
    if a.ndim == 2 and a.shape[-1] == 3:
        a = a[:, None, :]
    if a.ndim != 3 or a.shape[-1] != 3 or a.shape[1] < 1 or a.shape[0] < 1:
        raise InvalidInputError(f"cells must have shape (T, A, 3) (frames, arms, ijk) with T >= 1, got {a.shape}")
    return a.astype(np.int64)


def _check_window(window: int, tolerance: int) -> None:
    if not (isinstance(window, (int, np.integer)) and window >= 1 and window % 2 == 1):
        raise InvalidInputError(f"window must be an odd number of frames >= 1, got {window!r}")
    if not (isinstance(tolerance, (int, np.integer)) and tolerance >= 0):
        raise InvalidInputError(f"tolerance must be a number of cells >= 0, got {tolerance!r}")


def outlier_frames(cells: Any, window: int = DEFAULT_WINDOW, tolerance: int = DEFAULT_TOLERANCE) -> np.ndarray:
    """Which frames of a cell sequence are outliers (003 §5.2), as ``(T,)`` booleans.

    Rule: frame ``t`` of arm ``a`` is an outlier when its cell lies more than ``tolerance`` cells (Chebyshev
    distance, per axis) from the per-axis median cell of the window of ``window`` frames centred on ``t``
    (shrunk symmetrically at the ends of the sequence). A frame is an outlier when any arm's cell is.

    Why a median: a small cluster, fewer than ``(window + 1) / 2`` frames, cannot move the median, so a group
    of up to ``(window - 1) / 2`` frames away from the rest of its window is what gets removed -- 003's
    "small size clusters in local windows". Unlike counting visits of the same cell, it keeps fast smooth
    motion (a wrist crossing several cells per frame is, where it moves monotonically, exactly at its
    window's median). It does trim the extreme frame of a fast reversal (a wrist going 3 cells out and back
    in one frame each); ``tolerance`` sets how much is allowed.

    Args:
        cells: ``(T, A, 3)`` integer cell indices (``(T, 3)`` for one arm).
        window: odd window length [frames]; 1 removes nothing.
        tolerance: allowed distance from the median [cells].

    Raises:
        InvalidInputError: bad cells, an even or non-positive window, a negative tolerance.
    """
    c = _as_cells(cells)
    _check_window(window, tolerance)
    T = c.shape[0]
    h = window // 2
    t = np.arange(T)
    half = np.minimum(np.minimum(t, T - 1 - t), h)  # symmetric shrink keeps the window centred
    outlier = np.zeros(T, dtype=bool)
    for r in range(1, h + 1):
        # the frames whose window has half-width r: one vectorised median for all of them
        sel = np.flatnonzero(half == r)
        if sel.size == 0:
            continue
        idx = sel[:, None] + np.arange(-r, r + 1)[None, :]
        med = np.median(c[idx], axis=1)  # (n, A, 3)
        far = np.max(np.abs(c[sel] - med), axis=-1) > tolerance  # (n, A)
        outlier[sel] = np.any(far, axis=-1)
    return outlier


def clean_cells(cells: Any, window: int = DEFAULT_WINDOW, tolerance: int = DEFAULT_TOLERANCE) -> np.ndarray:
    """003 §5.2's cell sequence: outlier frames removed (:func:`outlier_frames`), then self-transitions discarded.

    Consecutive frames with the same cells (every arm) collapse into one element.

    Args:
        cells: ``(T, A, 3)`` integer cell indices (``(T, 3)`` for one arm).
        window: odd outlier window [frames].
        tolerance: allowed distance from the window's median [cells].

    Returns:
        ``(K, A, 3)`` integer cells, ``1 <= K <= T``. If every frame is an outlier (only an erratic sequence
        can do that), the raw sequence is kept rather than nothing.
    """
    c = _as_cells(cells)
    out: np.ndarray = c[clean_cells_frames(c, window, tolerance)]
    return out


def clean_cells_frames(cells: Any, window: int = DEFAULT_WINDOW, tolerance: int = DEFAULT_TOLERANCE) -> np.ndarray:
    """The frames :func:`clean_cells` keeps, as increasing indices ``(K,)`` into ``cells``.

    Of each run of equal consecutive kept frames the first is kept, so ``cells[index]`` is
    :func:`clean_cells` and the time stamps of the elements are ``time[index]``.

    Raises:
        InvalidInputError: bad cells, an even or non-positive window, a negative tolerance.
    """
    c = _as_cells(cells)
    keep = np.flatnonzero(~outlier_frames(c, window, tolerance))
    if keep.size == 0:  # a guard: the end frames are their own window, so never outliers
        keep = np.arange(c.shape[0])
    kept = c[keep]
    change = np.ones(kept.shape[0], dtype=bool)
    change[1:] = np.any(kept[1:] != kept[:-1], axis=(1, 2))
    out: np.ndarray = keep[change]
    return out


def encode_cells(
    cells: Any,
    resolution: float,
    origin: Any = None,
    window: int = DEFAULT_WINDOW,
    tolerance: int = DEFAULT_TOLERANCE,
) -> np.ndarray:
    """The cells encoding of a behaviour: :func:`clean_cells`, then cell centres [m].

    Args:
        cells: ``(T, A, 3)`` integer cell indices in each arm's shoulder-frame grid.
        resolution: cell edge [m].
        origin: corner of cell ``(0, 0, 0)`` in the shoulder frame, ``(3,)`` or ``(A, 3)`` [m]; default zero.
            Distances do not depend on it; it only places the centres where the grid has them.
        window: odd outlier window [frames].
        tolerance: allowed distance from the window's median [cells].

    Returns:
        ``(K, A, 3)`` cell centres ``origin + (cell + 0.5) * resolution`` [m].

    Raises:
        InvalidInputError: bad cells, resolution, origin or window.
    """
    if not (isinstance(resolution, (int, float)) and math.isfinite(resolution) and resolution > 0):
        raise InvalidInputError(f"resolution must be a cell edge [m] > 0, got {resolution!r}")
    kept = clean_cells(cells, window, tolerance)
    o = np.zeros(3) if origin is None else np.asarray(origin, dtype=float)
    if o.shape not in ((3,), (kept.shape[1], 3)) or not np.all(np.isfinite(o)):
        raise InvalidInputError(f"origin must be finite of shape (3,) or ({kept.shape[1]}, 3) [m], got {o.shape}")
    out: np.ndarray = o + (kept + 0.5) * float(resolution)
    return out


def encode_paths(p_shoulder_wrist: Any, min_step: float = 0.0) -> np.ndarray:
    """The paths encoding of a behaviour: the wrist paths, optionally thinned.

    Args:
        p_shoulder_wrist: ``(T, A, 3)`` wrist positions in each arm's shoulder frame [m].
        min_step: drop a frame when no wrist moved more than this from the last kept frame [m] -- the
            continuous counterpart of discarding self-transitions; 0 keeps every frame.

    Returns:
        ``(K, A, 3)`` [m], the first frame always kept.

    Raises:
        InvalidInputError: bad paths or a negative ``min_step``.
    """
    p = as_sequence(p_shoulder_wrist, "p_shoulder_wrist")
    if min_step == 0:
        return p
    out: np.ndarray = p[paths_frames(p, min_step)]
    return out


def paths_frames(p_shoulder_wrist: Any, min_step: float = 0.0) -> np.ndarray:
    """The frames :func:`encode_paths` keeps, as increasing indices ``(K,)``, the first always kept.

    Raises:
        InvalidInputError: bad paths or a negative ``min_step``.
    """
    p = as_sequence(p_shoulder_wrist, "p_shoulder_wrist")
    if not (isinstance(min_step, (int, float)) and math.isfinite(min_step) and min_step >= 0):
        raise InvalidInputError(f"min_step must be a distance [m] >= 0, got {min_step!r}")
    if min_step == 0:
        return np.arange(p.shape[0])
    keep = [0]
    for t in range(1, p.shape[0]):
        if np.max(np.linalg.norm(p[t] - p[keep[-1]], axis=-1)) > min_step:
            keep.append(t)
    return np.asarray(keep, dtype=np.int64)


def shoulder_frame_paths(
    p_world_shoulder: Any,
    p_world_wrist: Any,
    up: Sequence[float] = (0.0, 0.0, 1.0),
    scale: float = 1.0,
) -> np.ndarray:
    """Demonstrator wrist paths in a heading-aligned shoulder frame, from tracked points.

    For human data before it goes through the retargeting front end (tests, benchmarks, examples). Per
    frame the axes are: y along the horizontal part of right shoulder -> left shoulder (left), z = ``up``,
    x = y × z (forward); the origin is each arm's own shoulder. The body's heading therefore drops out,
    its lean and bend stay in.

    Args:
        p_world_shoulder: ``(T, 2, 3)`` shoulder centres, left then right, in the file's axes and units.
        p_world_wrist: ``(T, 2, 3)`` wrists, left then right.
        up: the file's up axis (``(0, 1, 0)`` for y-up BVH).
        scale: metres per file unit (0.01 for cm).

    Returns:
        ``(T, 2, 3)`` ``p_shoulder_wrist`` [m], x forward, y left, z up.

    Raises:
        InvalidInputError: shapes other than ``(T, 2, 3)``, non-finite values, or shoulders stacked along ``up``.
    """
    S = as_sequence(p_world_shoulder, "p_world_shoulder", arms=2)
    W = as_sequence(p_world_wrist, "p_world_wrist", arms=2)
    if S.shape != W.shape:
        raise InvalidInputError(f"shoulders {S.shape} and wrists {W.shape} must have the same shape (T, 2, 3)")
    z = np.asarray(up, dtype=float)
    if z.shape != (3,) or not np.all(np.isfinite(z)) or np.linalg.norm(z) == 0:
        raise InvalidInputError(f"up must be a non-zero 3-vector, got {up!r}")
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
        raise InvalidInputError(f"scale must be metres per unit > 0, got {scale!r}")
    z = z / np.linalg.norm(z)
    y = S[:, 0] - S[:, 1]
    y = y - (y @ z)[:, None] * z
    norm = np.linalg.norm(y, axis=-1)
    if np.any(norm < 1e-9 * max(1.0, float(np.max(np.abs(S))))):
        raise InvalidInputError("the shoulder line is parallel to up in some frame: no heading to align to")
    y = y / norm[:, None]
    x = np.cross(y, z)
    R_world_body = np.stack([x, y, np.broadcast_to(z, x.shape)], axis=-1)  # (T, 3, 3), columns are body axes
    out: np.ndarray = scale * np.einsum("tji,taj->tai", R_world_body, W - S)
    return out
