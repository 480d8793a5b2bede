"""The human side of retargeting: a :class:`Demonstration`, body keypoints per frame.

A demonstration is a few body keypoints per frame, in metres in the kinretarget world (z up, x forward,
y left, REP 103), read from BVH, C3D or arrays files by :func:`kinretarget.io.read_demonstration`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.formats import write_demonstration_file
from kinretarget.options import Side
from kinretarget.timeseries import check_time, first_frames, frame_rate

__all__ = [
    "KEYPOINTS",
    "LEG_KEYPOINTS",
    "RESERVED",
    "SIDES",
    "Demonstration",
    "facing_rotation",
    "missing_keypoints",
    "unit_rows",
]

#: The standard keypoint names, in their canonical order.
KEYPOINTS: tuple[str, ...] = (
    "pelvis",
    "torso",
    "neck",
    "head",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
)
#: The leg keypoints a whole-body retargeting needs (hip and knee joint centres, ankle, toe), in order.
LEG_KEYPOINTS: tuple[str, ...] = tuple(
    f"{side}_{part}" for side in ("left", "right") for part in ("hip", "knee", "ankle", "toe")
)
SIDES: tuple[str, ...] = ("left", "right")
#: Names a keypoint may not take: they are the other entries of a demonstration file.
RESERVED: tuple[str, ...] = ("time", "source", "skeleton", "filled")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_MIN_SHOULDER_WIDTH = 1e-6  # [m] below this the shoulder line gives no heading


def missing_keypoints(names: Sequence[str] | Mapping[str, object]) -> list[str]:
    """The required keypoints that ``names`` lacks (``"pelvis or torso"`` for an alternative), empty if none."""
    have = set(names)
    missing = [" or ".join(alts) for alts in (("pelvis", "torso"), ("neck", "head")) if not have & set(alts)]
    limbs = [f"{side}_{part}" for side in SIDES for part in ("shoulder", "elbow", "wrist")]
    return missing + [name for name in limbs if name not in have]


def facing_rotation(p_left_shoulder: np.ndarray, p_right_shoulder: np.ndarray) -> np.ndarray:
    """The turn ``R (3, 3)`` about z that puts the shoulder line along +y: the body then faces +x.

    Raises:
        InvalidInputError: the shoulder line is vertical (no heading).
    """
    d = np.asarray(p_left_shoulder, dtype=float) - np.asarray(p_right_shoulder, dtype=float)
    if math.hypot(d[0], d[1]) < _MIN_SHOULDER_WIDTH:
        raise InvalidInputError("the shoulder line is vertical, so the facing direction is unknown")
    angle = math.pi / 2 - math.atan2(d[1], d[0])
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def unit_rows(v: np.ndarray) -> np.ndarray:
    """Each row (last axis) of ``v`` divided by its length; NaN where a row is zero (no warning): every
    comparison with it is then False."""
    with np.errstate(invalid="ignore", divide="ignore"):
        out: np.ndarray = v / np.linalg.norm(v, axis=-1, keepdims=True)
    return out


def _interpolation(time: np.ndarray, t_new: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower sample index ``i`` and weight ``w`` of ``t_new`` in ``time``: ``x(t) = (1 - w) x[i] + w x[i + 1]``."""
    if time.shape[0] == 1:
        return np.zeros(t_new.shape[0], dtype=np.intp), np.zeros(t_new.shape[0])
    i = np.clip(np.searchsorted(time, t_new, side="right") - 1, 0, time.shape[0] - 2)
    w = np.clip((t_new - time[i]) / (time[i + 1] - time[i]), 0.0, 1.0)
    return i, w


@dataclass(frozen=True, eq=False)
class Demonstration:
    """A human demonstration: body keypoints per frame in the kinretarget world.

    Positions are in metres, z up, x forward, y left (REP 103); a reader turns the file so that the
    demonstrator faces +x in the first frame. Arrays are copied and made read-only.

    Attributes:
        time: ``(T,)`` time stamps [s], strictly increasing.
        keypoints: name -> ``(T, 3)`` positions [m]. At least ``pelvis`` (or ``torso``), ``neck`` (or
            ``head``) and, per side, ``shoulder``, ``elbow`` and ``wrist`` (see :data:`KEYPOINTS`); other
            names (identifiers) are kept too.
        source: the file it was read from, or a description.
        skeleton: the skeleton preset's name, or ``"custom"``.
        filled: ``(T,)`` True where a gap of the source (a C3D marker that was not seen) was filled by
            interpolation; all False by default.
        calibration_frames: how many leading frames are a calibration pose (a T-pose before the motion,
            see :mod:`kinretarget.io.calibration`), kept by ``read_demonstration(..., calibration="keep")``;
            0 when there are none or they were dropped (the default).
    """

    time: np.ndarray
    keypoints: dict[str, np.ndarray]
    source: str = ""
    skeleton: str = "custom"
    filled: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    calibration_frames: int = 0

    def __post_init__(self) -> None:
        what = f"demonstration {self.source!r}" if self.source else "demonstration"
        time = check_time(self.time, what)
        T = time.shape[0]
        if not isinstance(self.keypoints, Mapping) or not self.keypoints:
            raise InvalidInputError(f"{what}: keypoints must be a non-empty mapping name -> (T, 3) positions [m]")
        for name in self.keypoints:
            if not isinstance(name, str) or not _NAME.match(name) or name in RESERVED:
                raise InvalidInputError(
                    f"{what}: keypoint name {name!r} must be an identifier (letters, digits, '_') other than "
                    f"{', '.join(RESERVED)}; the standard names are {', '.join(KEYPOINTS)}"
                )
        order = {n: i for i, n in enumerate(KEYPOINTS + LEG_KEYPOINTS)}
        names = sorted(self.keypoints, key=lambda n: (order.get(n, len(order)), n))
        keypoints: dict[str, np.ndarray] = {}
        for name in names:
            try:
                p = np.array(self.keypoints[name], dtype=float)
            except (TypeError, ValueError) as exc:
                raise InvalidInputError(f"{what}: keypoint {name!r} must be an array of numbers [m]: {exc}") from exc
            if p.shape != (T, 3):
                raise InvalidInputError(
                    f"{what}: keypoint {name!r} must have shape (T, 3) = ({T}, 3) like time, got {p.shape}"
                )
            bad = ~np.isfinite(p).all(axis=1)
            if bad.any():
                raise InvalidInputError(
                    f"{what}: keypoint {name!r} has NaN or infinite positions in {int(bad.sum())} frames "
                    f"(frames {first_frames(bad)}); fill the gaps first (read_demonstration(..., fill_gaps=True) for "
                    "C3D) or drop those frames"
                )
            p.setflags(write=False)
            keypoints[name] = p
        missing = missing_keypoints(keypoints)
        if missing:
            raise InvalidInputError(
                f"{what}: missing required keypoints: {', '.join(missing)} (has: {', '.join(names)}). Map them "
                "from the file's joints with skeleton={'left_wrist': 'MyHand_L', ...}"
            )
        filled = np.zeros(T, dtype=bool) if np.size(self.filled) == 0 else np.array(self.filled, dtype=bool)
        if filled.shape != (T,):
            raise InvalidInputError(f"{what}: filled must have shape (T,) = ({T},), got {filled.shape}")
        filled.setflags(write=False)
        n_calibration = self.calibration_frames
        if not isinstance(n_calibration, (int, np.integer)) or isinstance(n_calibration, bool):
            raise InvalidInputError(
                f"{what}: calibration_frames must be a whole number of frames, got {n_calibration!r}"
            )
        if not 0 <= n_calibration <= T:
            raise InvalidInputError(
                f"{what}: calibration_frames must be between 0 and the {T} frames, got {n_calibration}"
            )
        object.__setattr__(self, "calibration_frames", int(n_calibration))
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "keypoints", keypoints)
        object.__setattr__(self, "filled", filled)
        object.__setattr__(self, "source", str(self.source))
        object.__setattr__(self, "skeleton", str(self.skeleton))

    @classmethod
    def from_arrays(
        cls,
        time: Sequence[float] | np.ndarray,
        keypoints: Mapping[str, Sequence[Sequence[float]] | np.ndarray],
        *,
        source: str = "arrays",
        skeleton: str = "custom",
        filled: Sequence[bool] | np.ndarray | None = None,
        calibration_frames: int = 0,
    ) -> Demonstration:
        """A demonstration from plain arrays: ``time (T,)`` [s] and name -> ``(T, 3)`` [m], kinretarget axes.

        Raises:
            InvalidInputError: a wrong shape, a NaN, time not increasing, a required keypoint missing.
        """
        return cls(
            time=np.asarray(time),
            keypoints={k: np.asarray(v) for k, v in keypoints.items()},
            source=source,
            skeleton=skeleton,
            filled=np.zeros(0, dtype=bool) if filled is None else np.asarray(filled),
            calibration_frames=calibration_frames,
        )

    # -- access ---------------------------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        """Number of frames ``T``."""
        return int(self.time.shape[0])

    @property
    def frame_rate(self) -> float:
        """Frames per second [Hz] (from the median time step; NaN for a single frame)."""
        return frame_rate(self.time)

    @property
    def duration(self) -> float:
        """Time from the first to the last frame [s]."""
        return float(self.time[-1] - self.time[0])

    @property
    def names(self) -> tuple[str, ...]:
        """Keypoint names: the standard ones in :data:`KEYPOINTS` order, then any others sorted."""
        return tuple(self.keypoints)

    def __getitem__(self, name: str) -> np.ndarray:
        """Positions ``(T, 3)`` [m] of keypoint ``name``.

        Raises:
            UnknownNameError: no such keypoint (the message lists them).
        """
        if name not in self.keypoints:
            raise UnknownNameError("keypoint", name, self.keypoints, hint=f"demonstration {self.source!r}")
        return self.keypoints[name]

    def __contains__(self, name: object) -> bool:
        return name in self.keypoints

    def __repr__(self) -> str:
        calibration = f", calibration_frames={self.calibration_frames}" if self.calibration_frames else ""
        return (
            f"Demonstration({self.source!r}, skeleton={self.skeleton!r}, n_frames={self.n_frames}, "
            f"frame_rate={self.frame_rate:.6g}{calibration}, names={list(self.names)})"
        )

    # -- derived --------------------------------------------------------------------------------------
    def _replace(
        self, time: np.ndarray, keypoints: dict[str, np.ndarray], filled: np.ndarray, calibration_frames: int
    ) -> Demonstration:
        return Demonstration(
            time,
            keypoints,
            source=self.source,
            skeleton=self.skeleton,
            filled=filled,
            calibration_frames=calibration_frames,
        )

    def slice(self, start: int | None = None, stop: int | None = None, step: int | None = None) -> Demonstration:
        """The frames ``start:stop:step`` (Python slice semantics; time stamps are kept, not shifted).

        The calibration frames kept are counted in the result's ``calibration_frames`` (0 when the slice
        starts past them).

        Raises:
            InvalidInputError: a non-positive step, or no frame left.
        """
        if step is not None and step <= 0:
            raise InvalidInputError(f"slice step must be a positive number of frames, got {step}")
        s = slice(start, stop, step)
        time = self.time[s]
        if time.shape[0] == 0:
            raise InvalidInputError(
                f"slice({start}, {stop}, {step}) leaves no frame of the {self.n_frames} of {self.source!r}"
            )
        n_calibration = int(np.count_nonzero(np.arange(self.n_frames)[s] < self.calibration_frames))
        return self._replace(time, {k: v[s] for k, v in self.keypoints.items()}, self.filled[s], n_calibration)

    def resample(self, rate: float) -> Demonstration:
        """The demonstration at ``rate`` frames per second [Hz], by linear interpolation.

        The new frames start at the first time stamp and do not go past the last one. A new frame is
        flagged ``filled`` when either of the frames it interpolates from is, and counted in
        ``calibration_frames`` when it comes before the first frame of the motion (it draws on a
        calibration frame).

        The result may have at most 10 million frames (some 23 hours at 120 Hz, 2.8 hours at 1 kHz): a rate
        that would give more is refused before anything is allocated.

        Raises:
            InvalidInputError: ``rate`` is not a positive finite number, or it would give more than 10 million
                frames (the message gives the largest rate this demonstration allows).
        """
        max_frames = 10_000_000  # 240 MB per keypoint in float64
        if not (
            isinstance(rate, (int, float, np.floating, np.integer))
            and not isinstance(rate, bool)
            and math.isfinite(rate)
            and rate > 0
        ):
            raise InvalidInputError(f"resample rate must be a positive number of frames per second [Hz], got {rate!r}")
        # the small slack keeps the last frame when the duration is a whole number of new steps
        steps = self.duration * float(rate) + 1e-9
        if not steps < max_frames:  # also an infinite product of a huge rate
            raise InvalidInputError(
                f"resample rate {float(rate):g} Hz would turn the {self.duration:g} s of {self.source!r} "
                f"({self.n_frames} frames at {self.frame_rate:g} Hz) into {steps:.3g} frames, more than the "
                f"{max_frames:,} a demonstration may have; use at most {(max_frames - 1) / self.duration:g} Hz, or "
                "slice the demonstration first"
            )
        n = math.floor(steps) + 1
        t_new = self.time[0] + np.arange(n) / float(rate)
        i, w = _interpolation(self.time, t_new)
        j = np.minimum(i + 1, self.n_frames - 1)
        wk = w[:, None]
        keypoints = {k: (1.0 - wk) * v[i] + wk * v[j] for k, v in self.keypoints.items()}
        filled = (self.filled[i] & (w < 1.0)) | (self.filled[j] & (w > 0.0))
        # a new frame before the motion's first one draws on a calibration frame
        c = self.calibration_frames
        n_calibration = int(np.searchsorted(t_new, self.time[c])) if 0 < c < self.n_frames else (c and t_new.size)
        return self._replace(t_new, keypoints, filled, n_calibration)

    def face_forward(self, frame: int = 0) -> Demonstration:
        """The demonstration turned about the world z axis (through the origin) to face +x in ``frame``.

        The readers do this for the first frame; call it again after dropping frames. (The CMU clips
        start with a T-pose whose heading is not the motion's: :func:`kinretarget.io.read_demonstration`
        drops it and faces the motion's first frame, see :mod:`kinretarget.io.calibration`.)

        Raises:
            InvalidInputError: ``frame`` out of range, or a vertical shoulder line in it.
        """
        if not -self.n_frames <= frame < self.n_frames:
            raise InvalidInputError(f"frame {frame} is out of range for {self.n_frames} frames")
        R = facing_rotation(self["left_shoulder"][frame], self["right_shoulder"][frame])
        keypoints = {k: v @ R.T for k, v in self.keypoints.items()}
        return self._replace(self.time, keypoints, self.filled, self.calibration_frames)

    def arm_lengths(self, side: str) -> tuple[float, float]:
        """Upper-arm (shoulder-elbow) and forearm (elbow-wrist) lengths [m], medians over frames.

        Raises:
            UnknownNameError: ``side`` is not ``"left"`` or ``"right"``.
        """
        if side not in SIDES:
            raise UnknownNameError("side", side, SIDES)
        p_shoulder, p_elbow, p_wrist = (self[f"{side}_{part}"] for part in ("shoulder", "elbow", "wrist"))
        upper = float(np.median(np.linalg.norm(p_elbow - p_shoulder, axis=1)))
        fore = float(np.median(np.linalg.norm(p_wrist - p_elbow, axis=1)))
        return upper, fore

    def body_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """The demonstrator's own frame per frame: ``R_world_body (T, 3, 3)`` and ``p_world_torso (T, 3)`` [m].

        The body frame has z up (world up), y left (from the right to the left shoulder, made horizontal)
        and x = y × z forward, so it turns with the person but does not lean. Its origin is the ``torso``
        keypoint (the ``pelvis`` when there is no torso). A point in the body frame is
        ``R_world_body.T @ (p_world - p_world_torso)`` (see :meth:`in_body_frame`). In a frame whose
        shoulder line is vertical the heading of the nearest earlier frame (or the first later one) is kept.

        Raises:
            InvalidInputError: the shoulder line is vertical in every frame.
        """
        d_world = self["left_shoulder"] - self["right_shoulder"]
        y = d_world.copy()
        y[:, 2] = 0.0
        norm = np.linalg.norm(y, axis=1)
        ok = norm > _MIN_SHOULDER_WIDTH
        if not ok.any():
            raise InvalidInputError(
                f"demonstration {self.source!r}: the shoulder line is vertical in every frame: no heading"
            )
        idx = np.maximum.accumulate(np.where(ok, np.arange(self.n_frames), -1))
        idx[idx < 0] = int(np.argmax(ok))
        y = y[idx] / norm[idx, None]
        z = np.broadcast_to(np.array([0.0, 0.0, 1.0]), y.shape)
        x = np.cross(y, z)
        R_world_body = np.stack([x, y, z], axis=-1)
        p_world_torso = np.array(self["torso"] if "torso" in self.keypoints else self["pelvis"])
        return R_world_body, p_world_torso

    def in_body_frame(self, name: str) -> np.ndarray:
        """Positions ``(T, 3)`` [m] of keypoint ``name`` in the body frame of :meth:`body_frames`."""
        R_world_body, p_world_torso = self.body_frames()
        p_body: np.ndarray = np.einsum("tji,tj->ti", R_world_body, self[name] - p_world_torso)
        return p_body

    def chest_frames(self) -> np.ndarray:
        """The demonstrator's chest per frame, leaning with the spine: ``R_world_chest (T, 3, 3)``.

        z from the ``pelvis`` (or ``torso``) to the ``neck`` (or ``head``), y along the shoulder line made
        perpendicular to z, x = y × z. The frame of the arms of a robot whose torso joints follow the chest
        (004 §3.2, :mod:`kinretarget.spaces.data`: the lean is the torso's); :meth:`body_frames` is the one
        of a robot whose torso stays upright (:class:`~kinretarget.retarget.Retargeter`).
        """
        base = self["pelvis"] if "pelvis" in self.keypoints else self["torso"]
        top = self["neck"] if "neck" in self.keypoints else self["head"]
        z = unit_rows(top - base)
        y = self["left_shoulder"] - self["right_shoulder"]
        y = unit_rows(y - np.sum(y * z, axis=1, keepdims=True) * z)
        R_world_chest: np.ndarray = np.stack([np.cross(y, z), y, z], axis=-1)
        return R_world_chest

    def in_frames(self, name: str, R_world_frame: np.ndarray, *, origin: str) -> np.ndarray:
        """Positions ``(T, 3)`` [m] of keypoint ``name`` relative to keypoint ``origin`` in the axes of
        ``R_world_frame (T, 3, 3)`` (:meth:`body_frames`, :meth:`chest_frames`)."""
        p_frame: np.ndarray = np.einsum("tji,tj->ti", R_world_frame, self[name] - self[origin])
        return p_frame

    def arm_path(self, side: Side, R_world_frame: np.ndarray, *, arm_length: float) -> np.ndarray:
        """``p_shoulder_wrist (T, 3)`` [m] in the axes of ``R_world_frame (T, 3, 3)``, scaled so that the
        demonstrator's arm (:meth:`arm_lengths`, upper + fore) measures ``arm_length`` [m]: the one recipe
        of the retargeter (a model's arm) and of the gestural language (a share of the robot's reach).

        Raises:
            UnknownNameError: ``side`` is not ``"left"`` or ``"right"``.
        """
        upper, fore = self.arm_lengths(side)
        p_frame = self.in_frames(f"{side}_wrist", R_world_frame, origin=f"{side}_shoulder")
        p_shoulder_wrist: np.ndarray = p_frame * (arm_length / (upper + fore))
        return p_shoulder_wrist

    # -- files ----------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write to ``.npz`` or ``.csv`` (by suffix), atomically; the formats: :mod:`kinretarget.formats`.

        Raises:
            InvalidInputError: another suffix.
            MotionFileError: the file cannot be written.
        """
        return write_demonstration_file(
            path,
            time=self.time,
            keypoints=self.keypoints,
            source=self.source,
            skeleton=self.skeleton,
            filled=self.filled,
        )
