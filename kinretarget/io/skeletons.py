"""Skeleton presets (CMU, Bandai, Mixamo, Plug-in Gait), their registry and their detection from a file's names.

A :class:`~kinretarget.io.skeleton.Skeleton` (re-exported here) says which joints or markers of a file make
each keypoint, in which units and axes; :func:`resolve_skeleton` turns what a reader was given (a preset
name, a mapping, a skeleton, or nothing: detected) into one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from types import MappingProxyType

import numpy as np

from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.io.skeleton import MAPPING_HINT, NameTables, Skeleton, find_name, name_tables, shown_names

__all__ = [
    "HAND_KEYPOINTS",
    "HAND_SHARE",
    "SKELETONS",
    "Skeleton",
    "detect_skeleton",
    "get_skeleton",
    "list_skeletons",
    "resolve_skeleton",
    "with_hands",
]


def _legs(hip: str, knee: str, ankle: str, toe: str, left: str, right: str) -> dict[str, tuple[str, ...]]:
    """The leg keypoints of a rig whose left leg's joints are named ``hip``, ..., and whose right leg's names
    are those with ``left`` replaced by ``right``."""
    out: dict[str, tuple[str, ...]] = {}
    for side, tag in (("left", left), ("right", right)):
        for part, name in (("hip", hip), ("knee", knee), ("ankle", ankle), ("toe", toe)):
            out[f"{side}_{part}"] = (name.replace(left, tag),)
    return out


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
            **_legs("LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "Left", "Right"),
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
            **_legs("UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L", "_L", "_R"),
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
            **_legs(
                "mixamorig:LeftUpLeg",
                "mixamorig:LeftLeg",
                "mixamorig:LeftFoot",
                "mixamorig:LeftToeBase",
                "Left",
                "Right",
            ),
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


#: Per preset, the hand keypoints a file adds where it has their joints (optional: a file without finger
#: joints is read as before, and detection does not need them): ``*_hand_tip`` the hand's end, ``*_thumb``
#: the thumb's end. CMU: the index finger's end site (6.3 cm from the wrist on the bundled clip) and the
#: thumb's end site; Bandai: the hand's end site (zero length in most files: see :data:`HAND_SHARE`);
#: Mixamo: the middle finger's root and the thumb's second joint.
HAND_KEYPOINTS: Mapping[str, Mapping[str, tuple[str, ...]]] = MappingProxyType(
    {
        "cmu": {
            "left_hand_tip": ("LeftHandIndex1_end",),
            "right_hand_tip": ("RightHandIndex1_end",),
            "left_thumb": ("LThumb_end",),
            "right_thumb": ("RThumb_end",),
        },
        "bandai": {"left_hand_tip": ("Hand_L_end",), "right_hand_tip": ("Hand_R_end",)},
        "mixamo": {
            "left_hand_tip": ("mixamorig:LeftHandMiddle1",),
            "right_hand_tip": ("mixamorig:RightHandMiddle1",),
            "left_thumb": ("mixamorig:LeftHandThumb2",),
            "right_thumb": ("mixamorig:RightHandThumb2",),
        },
    }
)
#: A hand tip read from an end site of zero length (most Bandai files) is put this share of the forearm
#: (the hand joint's own offset) along the hand's bone: the BVH rest pose has the hand along the forearm,
#: so the hand joint's rotation turns it as it turns the hand; 0.74 is the hand's length over the forearm's
#: (0.108 and 0.146 of the stature, Drillis and Contini). Only its direction is used.
HAND_SHARE = 0.74


def with_hands(
    skeleton: Skeleton, names: Sequence[str], parents: Sequence[int], offsets: np.ndarray
) -> tuple[Skeleton, np.ndarray]:
    """``skeleton`` with the hand keypoints of its preset (:data:`HAND_KEYPOINTS`) that a BVH file of joints
    ``names`` (their ``parents`` and ``offsets (J, 3)``) has all the joints of, and the offsets with those of
    their end sites that have zero length put :data:`HAND_SHARE` of their joint's offset along it. A mapping,
    or a preset without hands: both unchanged."""
    preset = SKELETONS.get(skeleton.name)
    extra = HAND_KEYPOINTS.get(skeleton.name, {}) if preset and preset.keypoints == skeleton.keypoints else {}
    tables = name_tables(names)
    found = {k: v for k, v in extra.items() if all(find_name(n, tables) is not None for n in v)}
    if not found:
        return skeleton, offsets
    out = np.array(offsets, dtype=float)
    for sources in found.values():
        for n in sources:
            j = find_name(n, tables)
            parent = parents[j] if j is not None else -1
            if n.endswith("_end") and parent >= 0 and not np.any(out[j]):
                out[j] = HAND_SHARE * out[parent]  # the parent's frame turns it (a rest pose along the bone)
    return replace(skeleton, keypoints={**skeleton.keypoints, **found}), out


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
    both = name_tables(names)
    for tables in (NameTables(both.exact, {}), both):
        for skeleton in SKELETONS.values():
            if all(find_name(n, tables) is not None for n in skeleton.source_names):
                return skeleton
    lacks = {s.name: [n for n in s.source_names if find_name(n, both) is None] for s in SKELETONS.values()}
    best = min(lacks, key=lambda k: len(lacks[k]) / len(SKELETONS[k].source_names))
    raise MotionFileError(
        f"{source or 'the file'}: unknown skeleton: no preset ({', '.join(SKELETONS)}) has all its names in the "
        f"file. The closest, {best!r}, lacks {shown_names(lacks[best], 12)}. The file has {len(names)} names: "
        f"{shown_names(list(names))}. {MAPPING_HINT}"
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
