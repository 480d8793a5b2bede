"""A skeleton: which joints (BVH) or markers (C3D) of a file make each keypoint, in which units and axes.

A :class:`Skeleton` maps each keypoint of :data:`kinretarget.demonstration.KEYPOINTS` to one or more source
names (a keypoint is the mean of its sources), and says how to reach the kinretarget world: ``scale``
(file units -> metres) and ``up`` (the file's up axis). :meth:`Skeleton.convert` then

1. scales the positions to metres and turns the up axis into +z (a y-up file's (x, y, z) becomes
   (z, x, y): a proper rotation, so left stays left);
2. turns about z (through the file's origin; positions are not re-centred) so that the shoulder line
   of the first frame runs along +y: the demonstrator faces +x;
3. checks physical facts a wrong preset or option breaks: arms of human length (``scale``), an upright
   trunk in most frames (``up``), and, when the preset names a front and a back cue (toes and ankles,
   sternum and spine markers), the front ahead of the back: a mirrored file (left-handed axes or
   swapped left/right labels) is refused rather than retargeted onto the wrong arms.

The presets and their detection are in :mod:`kinretarget.io.skeletons`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import NamedTuple

import numpy as np

from kinretarget.demonstration import KEYPOINTS, RESERVED, SIDES, Demonstration, facing_rotation, missing_keypoints
from kinretarget.errors import InvalidInputError, MotionFileError

__all__ = ["MAPPING_HINT", "NameTables", "Skeleton", "find_name", "name_tables", "shown_names"]

#: How to map a file the presets do not fit (the end of every "names not found" message).
MAPPING_HINT = (
    "Pass a mapping from keypoints to the file's names, e.g. read_demonstration(path, skeleton={'pelvis': "
    "'Hips', 'neck': 'Neck', 'left_shoulder': 'MyUpperArm_L', 'left_elbow': 'MyForeArm_L', 'left_wrist': "
    "'MyHand_L', 'right_shoulder': ..., 'right_elbow': ..., 'right_wrist': ...}, scale=0.01, up='y') (a tuple "
    "of names means their mean: 'left_wrist': ('LWRA', 'LWRB')), or skeleton=Skeleton(...)"
)

_UP = ("y", "z")
#: An arm (upper arm + forearm) whose length [m] is outside this range means a wrong scale.
_ARM_RANGE = (0.1, 2.0)


def _strip(name: str) -> str:
    """A name without its namespace (``Subject1:LASI`` -> ``LASI``), as Vicon and Mixamo exports add one."""
    return name.rsplit(":", 1)[-1].strip()


class NameTables(NamedTuple):
    """A file's joint or marker names, for :func:`find_name`."""

    exact: dict[str, int]
    """Each name's index."""
    stripped: dict[str, int]
    """Each name without its namespace, where that is unambiguous."""


def name_tables(names: Sequence[str]) -> NameTables:
    """The index of each of a file's names, as written and without a namespace prefix."""
    exact = {n: i for i, n in enumerate(names)}
    stripped: dict[str, int] = {}
    clash: set[str] = set()
    for i, n in enumerate(names):
        s = _strip(n)
        if s in stripped:
            clash.add(s)
        stripped[s] = i
    for s in clash:
        del stripped[s]  # ambiguous without its namespace: only an exact match will do
    return NameTables(exact, stripped)


def find_name(wanted: str, tables: NameTables) -> int | None:
    """The index of ``wanted`` among a file's names: as written, else without its namespace; None if absent."""
    exact, stripped = tables
    if wanted in exact:
        return exact[wanted]
    return stripped.get(_strip(wanted))


def shown_names(names: Sequence[str], n: int = 80) -> str:
    """The first ``n`` names, quoted, for a message."""
    more = f" ... ({len(names)} in all)" if len(names) > n else ""
    return ", ".join(repr(x) for x in names[:n]) + more


@dataclass(frozen=True)
class Skeleton:
    """How a file's joints or markers become keypoints.

    Attributes:
        name: preset name, or ``"custom"``.
        keypoints: keypoint -> source names (joints or markers) whose mean it is.
        scale: file units -> metres (0.01 for centimetres).
        up: the file's up axis, ``"y"`` or ``"z"``.
        front: source names of a point in front of the body (e.g. the toes), or empty.
        back: source names of a point behind ``front`` (e.g. the ankles), or empty; with ``front`` it
            checks that the converted demonstrator faces +x.
        description: what the preset is.
    """

    name: str
    keypoints: Mapping[str, tuple[str, ...]]
    scale: float
    up: str
    front: tuple[str, ...] = ()
    back: tuple[str, ...] = ()
    description: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise InvalidInputError(f"a skeleton needs a non-empty name, got {self.name!r}")
        what = f"skeleton {self.name!r}"
        if not isinstance(self.keypoints, Mapping):
            raise InvalidInputError(f"{what}: keypoints must map keypoint -> source name(s), got {self.keypoints!r}")
        kp: dict[str, tuple[str, ...]] = {}
        for key, value in self.keypoints.items():
            if not isinstance(key, str) or not (key.isascii() and key.isidentifier()) or key in RESERVED:
                raise InvalidInputError(
                    f"{what}: keypoint name {key!r} must be an identifier other than {', '.join(RESERVED)}; "
                    f"the standard ones are {', '.join(KEYPOINTS)}"
                )
            kp[key] = self._names(value, f"{what}: keypoint {key!r}")
        missing = missing_keypoints(kp)
        if missing:
            raise InvalidInputError(
                f"{what}: the mapping lacks required keypoints: {', '.join(missing)}. Give each a joint or marker "
                "name, e.g. {'left_wrist': 'LeftHand'} or {'left_wrist': ('LWRA', 'LWRB')} (the mean)"
            )
        try:
            scale = float(self.scale)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"{what}: scale must be a number (file units -> metres): {exc}") from exc
        if not (math.isfinite(scale) and scale > 0):
            raise InvalidInputError(
                f"{what}: scale (file units -> metres) must be positive and finite, got {self.scale!r}; "
                "0.01 for centimetres, 0.001 for millimetres"
            )
        if self.up not in _UP:
            raise InvalidInputError(f"{what}: up must be 'y' or 'z' (the file's up axis), got {self.up!r}")
        front = self._names(self.front, f"{what}: front", allow_empty=True)
        back = self._names(self.back, f"{what}: back", allow_empty=True)
        if bool(front) != bool(back):
            raise InvalidInputError(f"{what}: give both front and back (a facing cue) or neither")
        object.__setattr__(self, "keypoints", MappingProxyType(kp))
        object.__setattr__(self, "scale", scale)
        object.__setattr__(self, "front", front)
        object.__setattr__(self, "back", back)

    @staticmethod
    def _names(value: object, what: str, allow_empty: bool = False) -> tuple[str, ...]:
        names = (value,) if isinstance(value, str) else value
        if not isinstance(names, (Sequence, np.ndarray)) or not all(isinstance(n, str) and n for n in names):
            raise InvalidInputError(f"{what}: give a name or a sequence of names, got {value!r}")
        out = tuple(names)
        if not out and not allow_empty:
            raise InvalidInputError(f"{what}: give at least one source name")
        return out

    @classmethod
    def from_mapping(
        cls,
        mapping: Mapping[str, str | Sequence[str]],
        *,
        scale: float,
        up: str,
        name: str = "custom",
        front: str | Sequence[str] = (),
        back: str | Sequence[str] = (),
    ) -> Skeleton:
        """A skeleton from ``{"left_wrist": "MyHand_L", "pelvis": ("LASI", "RASI"), ...}``.

        Raises:
            InvalidInputError: a required keypoint missing, a bad scale or up axis.
        """
        return cls(
            name=name,
            keypoints={k: (v,) if isinstance(v, str) else tuple(v) for k, v in mapping.items()},
            scale=scale,
            up=up,
            front=(front,) if isinstance(front, str) else tuple(front),
            back=(back,) if isinstance(back, str) else tuple(back),
        )

    @property
    def source_names(self) -> tuple[str, ...]:
        """Every joint or marker name the skeleton reads, sorted."""
        names = {n for sources in self.keypoints.values() for n in sources} | set(self.front) | set(self.back)
        return tuple(sorted(names))

    def locate(self, names: Sequence[str], source: str = "") -> dict[str, int]:
        """Index in ``names`` of each source name (exact, else ignoring a ``namespace:`` prefix).

        Raises:
            MotionFileError: the file lacks some source names (the message lists the file's names).
        """
        tables = name_tables(names)
        found = {n: find_name(n, tables) for n in self.source_names}
        missing = [n for n, i in found.items() if i is None]
        if missing:
            raise MotionFileError(
                f"{source or 'the file'}: skeleton {self.name!r} needs {shown_names(missing)}, which the file lacks. "
                f"The file has {len(names)} names: {shown_names(list(names))}. {MAPPING_HINT}"
            )
        return {n: int(i) for n, i in found.items() if i is not None}

    def convert(
        self,
        names: Sequence[str],
        p_file: np.ndarray,
        time: np.ndarray,
        source: str,
        *,
        face_forward: bool = True,
        filled: np.ndarray | None = None,
    ) -> Demonstration:
        """Keypoints in the kinretarget world from positions ``p_file (T, J, 3)`` of the joints ``names``.

        Args:
            names: the file's ``J`` joint or marker names.
            p_file: their positions in the file's units and axes, finite.
            time: ``(T,)`` time stamps [s].
            source: the file, for messages and the demonstration's ``source``.
            face_forward: turn about z so that the demonstrator faces +x in the first frame.
            filled: ``(T,)`` frames where a source was gap-filled, or None.

        Raises:
            MotionFileError: missing names, or a result that breaks a physical fact (arm length, head
                above the pelvis, facing); the message says which option to fix.
        """
        index = self.locate(names, source)
        p_world_file = np.asarray(p_file, dtype=float) * self.scale
        if self.up == "y":
            p_world_file = p_world_file[..., [2, 0, 1]]

        def mean_of(sources: tuple[str, ...]) -> np.ndarray:
            out: np.ndarray = p_world_file[:, [index[n] for n in sources]].mean(axis=1)
            return out

        keypoints = {k: mean_of(v) for k, v in self.keypoints.items()}
        cue = (mean_of(self.front), mean_of(self.back)) if self.front else None
        if face_forward:
            try:
                R_world_file = facing_rotation(keypoints["left_shoulder"][0], keypoints["right_shoulder"][0])
            except InvalidInputError as exc:
                raise MotionFileError(f"{source}: in the first frame {exc}; pass face_forward=False") from exc
            keypoints = {k: v @ R_world_file.T for k, v in keypoints.items()}
            if cue is not None:
                cue = (cue[0] @ R_world_file.T, cue[1] @ R_world_file.T)
        try:
            demo = Demonstration(time, keypoints, source=source, skeleton=self.name, filled=_flags(filled, time))
        except InvalidInputError as exc:
            raise MotionFileError(f"{source}: {exc}") from exc
        self._check(demo, cue, source)
        return demo

    def _check(self, demo: Demonstration, cue: tuple[np.ndarray, np.ndarray] | None, source: str) -> None:
        for side in SIDES:
            arm = sum(demo.arm_lengths(side))
            if not _ARM_RANGE[0] <= arm <= _ARM_RANGE[1]:
                raise MotionFileError(
                    f"{source}: the {side} arm (shoulder-elbow-wrist) is {arm:.4g} m long with skeleton "
                    f"{self.name!r} and scale {self.scale:g}, not a human arm ({_ARM_RANGE[0]}-{_ARM_RANGE[1]} m): "
                    "pass the file's units as scale= (file units -> metres: 0.01 for centimetres, 0.001 for "
                    "millimetres)"
                )
        top = demo["neck"] if "neck" in demo else demo["head"]
        bottom = demo["pelvis"] if "pelvis" in demo else demo["torso"]
        trunk = top - bottom
        # upright: the pelvis-to-neck line within 60 degrees of +z in most frames (a deep bow is brief)
        upright = trunk[:, 2] > 0.5 * np.linalg.norm(trunk, axis=1)
        if np.mean(upright) <= 0.5:
            raise MotionFileError(
                f"{source}: with up={self.up!r} the trunk (pelvis to neck) is upright in only "
                f"{100 * np.mean(upright):.0f} % of the frames: pass the file's up axis as up='y' or up='z'"
            )
        if cue is not None:
            R_world_body, _ = demo.body_frames()
            ahead = np.einsum("ti,ti->t", R_world_body[:, :, 0], cue[0] - cue[1])
            if np.median(ahead) <= 0:
                raise MotionFileError(
                    f"{source}: the demonstrator faces backward once the shoulder line is set from right to left "
                    f"({'/'.join(self.front)} behind {'/'.join(self.back)}): the file's axes are left-handed or "
                    "its left and right labels are swapped. Mirror the file, or map left_* to the right-side "
                    "names and right_* to the left-side ones with skeleton={...}"
                )


def _flags(filled: np.ndarray | None, time: np.ndarray) -> np.ndarray:
    return np.zeros(len(time), dtype=bool) if filled is None else np.asarray(filled, dtype=bool)
