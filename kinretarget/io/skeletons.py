"""Skeleton presets: which joints (BVH) or markers (C3D) of a file make each keypoint, in which units and axes.

A :class:`Skeleton` maps each keypoint of :data:`kinretarget.trajectory.KEYPOINTS` to one or more source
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
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType

import numpy as np

from kinretarget.demonstration import KEYPOINTS, RESERVED, SIDES, Demonstration, facing_rotation, missing_keypoints
from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError

__all__ = [
    "SKELETONS",
    "Skeleton",
    "detect_skeleton",
    "get_skeleton",
    "list_skeletons",
    "resolve_skeleton",
]

_UP = ("y", "z")
#: An arm (upper arm + forearm) whose length [m] is outside this range means a wrong scale.
_ARM_RANGE = (0.1, 2.0)


def _strip(name: str) -> str:
    """A name without its namespace (``Subject1:LASI`` -> ``LASI``), as Vicon and Mixamo exports add one."""
    return name.rsplit(":", 1)[-1].strip()


def _lookup(names: Sequence[str]) -> tuple[dict[str, int], dict[str, int]]:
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
    return exact, stripped


def _find(wanted: str, tables: tuple[dict[str, int], dict[str, int]]) -> int | None:
    exact, stripped = tables
    if wanted in exact:
        return exact[wanted]
    return stripped.get(_strip(wanted))


def _shown(names: Sequence[str], n: int = 80) -> str:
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
        tables = _lookup(names)
        found = {n: _find(n, tables) for n in self.source_names}
        missing = [n for n, i in found.items() if i is None]
        if missing:
            raise MotionFileError(
                f"{source or 'the file'}: skeleton {self.name!r} needs {_shown(missing)}, which the file lacks. "
                f"The file has {len(names)} names: {_shown(list(names))}. {_MAPPING_HINT}"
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


_MAPPING_HINT = (
    "Pass a mapping from keypoints to the file's names, e.g. read_demonstration(path, skeleton={'pelvis': "
    "'Hips', 'neck': 'Neck', 'left_shoulder': 'MyUpperArm_L', 'left_elbow': 'MyForeArm_L', 'left_wrist': "
    "'MyHand_L', 'right_shoulder': ..., 'right_elbow': ..., 'right_wrist': ...}, scale=0.01, up='y') (a tuple "
    "of names means their mean: 'left_wrist': ('LWRA', 'LWRB')), or skeleton=Skeleton(...)"
)


def _cmu() -> Skeleton:
    return Skeleton(
        name="cmu",
        keypoints={
            "pelvis": ("Hips",),
            "torso": ("Spine1",),
            "neck": ("Neck1",),
            "head": ("Head",),
            "left_shoulder": ("LeftArm",),
            "left_elbow": ("LeftForeArm",),
            "left_wrist": ("LeftHand",),
            "right_shoulder": ("RightArm",),
            "right_elbow": ("RightForeArm",),
            "right_wrist": ("RightHand",),
        },
        # the CMU BVH conversions are in units of 1/0.45 inch
        scale=(1.0 / 0.45) * 2.54 / 100.0,
        up="y",
        front=("LeftToeBase", "RightToeBase"),
        back=("LeftFoot", "RightFoot"),
        description="CMU Graphics Lab 31-joint BVH rig (Hips, LowerBack, Spine, Spine1, Neck, Neck1, Head, "
        "LeftShoulder, LeftArm, LeftForeArm, LeftHand, ...); units of 1/0.45 inch, y up",
    )


def _bandai() -> Skeleton:
    return Skeleton(
        name="bandai",
        keypoints={
            "pelvis": ("Hips",),
            "torso": ("Chest",),
            "neck": ("Neck",),
            "head": ("Head",),
            # UpperArm_* is the shoulder joint centre; Shoulder_* is the clavicle's root
            "left_shoulder": ("UpperArm_L",),
            "left_elbow": ("LowerArm_L",),
            "left_wrist": ("Hand_L",),
            "right_shoulder": ("UpperArm_R",),
            "right_elbow": ("LowerArm_R",),
            "right_wrist": ("Hand_R",),
        },
        scale=0.01,
        up="y",
        front=("Toes_L", "Toes_R"),
        back=("Foot_L", "Foot_R"),
        description="Bandai-Namco-Research-Motiondataset BVH rig (joint_Root, Hips, Spine, Chest, Neck, Head, "
        "Shoulder_L/R, UpperArm_L/R, LowerArm_L/R, Hand_L/R, ...); centimetres, y up",
    )


def _mixamo() -> Skeleton:
    def m(name: str) -> tuple[str, ...]:
        return (f"mixamorig:{name}",)

    return Skeleton(
        name="mixamo",
        keypoints={
            "pelvis": m("Hips"),
            "torso": m("Spine2"),
            "neck": m("Neck"),
            "head": m("Head"),
            "left_shoulder": m("LeftArm"),
            "left_elbow": m("LeftForeArm"),
            "left_wrist": m("LeftHand"),
            "right_shoulder": m("RightArm"),
            "right_elbow": m("RightForeArm"),
            "right_wrist": m("RightHand"),
        },
        scale=0.01,
        up="y",
        front=m("LeftToeBase") + m("RightToeBase"),
        back=m("LeftFoot") + m("RightFoot"),
        description="Adobe Mixamo rig exported to BVH (mixamorig:Hips, mixamorig:Spine, Spine1, Spine2, Neck, "
        "Head, LeftShoulder, LeftArm, LeftForeArm, LeftHand, ...); centimetres, y up",
    )


def _plug_in_gait() -> Skeleton:
    return Skeleton(
        name="plug-in-gait",
        keypoints={
            "pelvis": ("LASI", "RASI", "LPSI", "RPSI"),
            "torso": ("C7", "T10", "CLAV", "STRN"),
            "neck": ("C7", "CLAV"),
            "head": ("LFHD", "RFHD", "LBHD", "RBHD"),
            "left_shoulder": ("LSHO",),
            "left_elbow": ("LELB",),
            "left_wrist": ("LWRA", "LWRB"),
            "right_shoulder": ("RSHO",),
            "right_elbow": ("RELB",),
            "right_wrist": ("RWRA", "RWRB"),
        },
        scale=0.001,
        up="z",
        front=("CLAV", "STRN"),
        back=("C7", "T10"),
        description="Vicon Plug-in Gait markers (upper body and pelvis) in C3D; marker positions, not joint "
        "centres; millimetres, z up",
    )


#: The skeleton presets by name, sorted.
SKELETONS: Mapping[str, Skeleton] = MappingProxyType(
    {s.name: s for s in sorted((_bandai(), _cmu(), _mixamo(), _plug_in_gait()), key=lambda s: s.name)}
)


def list_skeletons() -> list[str]:
    """Names of the skeleton presets, sorted."""
    return list(SKELETONS)


def get_skeleton(name: str) -> Skeleton:
    """The preset called ``name``.

    Raises:
        UnknownNameError: no such preset (the message lists them).
    """
    if name not in SKELETONS:
        raise UnknownNameError("skeleton", name, SKELETONS, hint="or pass a mapping skeleton={...}")
    return SKELETONS[name]


def detect_skeleton(names: Sequence[str], source: str = "") -> Skeleton:
    """The preset whose joint or marker names are all among ``names``.

    Exact names are tried first, then names without a ``namespace:`` prefix (``Subject1:LASI``).

    Raises:
        MotionFileError: no preset fits; the message lists the file's names, the closest preset's missing
            ones, and how to pass a mapping.
    """
    exact, stripped = _lookup(names)
    for tables in ((exact, {}), (exact, stripped)):
        for skeleton in SKELETONS.values():
            if all(_find(n, tables) is not None for n in skeleton.source_names):
                return skeleton
    lacks = {s.name: [n for n in s.source_names if _find(n, (exact, stripped)) is None] for s in SKELETONS.values()}
    best = min(lacks, key=lambda k: len(lacks[k]) / len(SKELETONS[k].source_names))
    raise MotionFileError(
        f"{source or 'the file'}: unknown skeleton: no preset ({', '.join(SKELETONS)}) has all its names in the "
        f"file. The closest, {best!r}, lacks {_shown(lacks[best], 12)}. The file has {len(names)} names: "
        f"{_shown(list(names))}. {_MAPPING_HINT}"
    )


def resolve_skeleton(
    skeleton: Skeleton | str | Mapping[str, str | Sequence[str]] | None,
    names: Sequence[str],
    *,
    scale: float | None = None,
    up: str | None = None,
    source: str = "",
    file_scale: float | None = None,
    default_up: str | None = None,
) -> Skeleton:
    """The skeleton a reader uses: detected (None), a preset (name), a given one, or a mapping.

    The scale is ``scale`` if given, else ``file_scale`` (the units a C3D file declares), else the
    skeleton's; the up axis is ``up`` if given, else the skeleton's. A mapping has neither, so it needs
    ``scale`` (or ``file_scale``) and ``up`` (or the reader's ``default_up``).

    Raises:
        InvalidInputError: a mapping without scale or up, or an argument of the wrong type.
        UnknownNameError: an unknown preset name.
        MotionFileError: no preset fits the file (for None).
    """
    if skeleton is None:
        chosen = detect_skeleton(names, source)
    elif isinstance(skeleton, str):
        chosen = get_skeleton(skeleton)
    elif isinstance(skeleton, Skeleton):
        chosen = skeleton
    elif isinstance(skeleton, Mapping):
        s = scale if scale is not None else file_scale
        u = up if up is not None else default_up
        if s is None or u is None:
            raise InvalidInputError(
                "a skeleton mapping needs the file's units and up axis: pass scale= (file units -> metres: 0.01 "
                "for centimetres, 0.001 for millimetres) and up= ('y' or 'z')"
            )
        return Skeleton.from_mapping(skeleton, scale=s, up=u)
    else:
        raise InvalidInputError(
            f"skeleton must be None, a preset name ({', '.join(SKELETONS)}), a Skeleton or a mapping, got {skeleton!r}"
        )
    changes: dict[str, object] = {}
    if scale is not None or file_scale is not None:
        changes["scale"] = scale if scale is not None else file_scale
    if up is not None:
        changes["up"] = up
    return replace(chosen, **changes) if changes else chosen  # type: ignore[arg-type]
