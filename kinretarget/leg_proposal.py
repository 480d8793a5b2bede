"""Propose leg specs for an unknown URDF: which joints form each hip and knee, the ankle and the foot.

A leg has an arm's structure (a three-axis hip is a shoulder, the knee an elbow, the ankle the wrist), so
the proposal works like :func:`kinretarget.propose_arms`, with the feet in the place of the hands:

1. Foot-like links: the links whose names have foot/feet/ankle/sole/toe; where no link is so named, the
   leaf links (links nothing hangs from) within :data:`LOW_SHARE` of the model's height of its lowest link
   at the neutral posture (the model's z up; hand-like leaves are left out). Each is on the side its name
   says (``left_...``, ``l_...``, ``L...``), else on the side of the sign of its y. On each side the
   chain from the root to the foot-like link reached through the most joints (then the lowest) is the
   leg; where the two sides' chains share joints (a waist), the leg starts where they part.
2. The hip and knee: a window of three revolute joints slides from the top of the chain down until their
   axes (nearly) meet in one point (:func:`kinretarget.arms.shoulder_centre`) and the next revolute joint's
   axis misses that point: the hip and the knee. The revolute joints after the knee, at most two, are the
   ankle joints (a third, a toe, is not); the ankle frame is the child link of the first ankle joint (the
   frame the IK places), the foot frame the child link of the last one (the link that carries the sole).

Every window is checked for a plausible leg before it is proposed: a thigh (hip centre to the knee axis)
and a shank (knee axis to the ankle frame) of at least :data:`~kinretarget.proposal.MIN_SEGMENT` whose
lengths differ by at most :data:`~kinretarget.proposal.MAX_SEGMENT_RATIO`, hip axes that miss their centre
by at most :data:`MAX_HIP_OFFSET` leg lengths, a hip centre at most :data:`MAX_PELVIS_DISTANCE` leg lengths
from the link the leg hangs from (the pelvis) and not above it by more than :data:`MAX_HIP_RISE` leg
lengths, an ankle at least :data:`MIN_DROP` leg lengths below the hip, a second ankle axis within
:data:`MAX_ANKLE_OFFSET` shank lengths of the ankle, and, where a joint comes before the hip in the
chain, that joint's axis within :data:`~kinretarget.proposal.MAX_PRECEDING_DISTANCE` leg lengths of the hip
centre. The first plausible window from the top is the hip; one past joints that already form a hip and a
knee is in the foot and is never proposed. Where no window passes, :func:`propose_legs` refuses with the
reasons instead of guessing.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from kinretarget.errors import ArmStructureError
from kinretarget.options import SIDES, Side

# the name rules and geometry helpers of propose_arms, shared rather than copied
from kinretarget.proposal import (
    HAND_NAMES,
    MAX_PRECEDING_DISTANCE,
    MAX_SEGMENT_RATIO,
    MIN_SEGMENT,
    REVOLUTE_JOINTS,
    TOOL_NAMES,
    axis_line,
    chain_start,
    checked_sides,
    describe_windows,
    model_at_neutral,
    named_side,
    side_of,
)
from kinretarget.specs import LegSpec

__all__ = [
    "LOW_SHARE",
    "MAX_ANKLE_OFFSET",
    "MAX_HIP_OFFSET",
    "MAX_HIP_RISE",
    "MAX_PELVIS_DISTANCE",
    "MIN_DROP",
    "LegProposal",
    "propose_legs",
]

_FOOT = re.compile(r"foot|feet|ankle|sole|toe", re.IGNORECASE)
LOW_SHARE = 0.1  # unnamed feet: leaf links within this share of the model's height of its lowest link
MAX_HIP_OFFSET = 0.15  # [leg lengths] the farthest a hip axis may pass from the hip centre
MAX_PELVIS_DISTANCE = 0.5  # [leg lengths] the farthest the hip centre may lie from the link the leg hangs from
MAX_HIP_RISE = 0.1  # [leg lengths] the highest the hip centre may lie above the link the leg hangs from
MIN_DROP = 0.5  # [leg lengths] the least the ankle hangs below the hip centre at the neutral posture
MAX_ANKLE_OFFSET = 0.25  # [shank lengths] the farthest the second ankle axis may pass from the ankle frame
_HINT = (
    "write the leg spec by hand in the robot's TOML: [legs.<side>] with joints = [3 hip rotations from the "
    "pelvis down, then the knee], ankle_frame, ankle_joints and foot_frame (kinretarget.specs.LegSpec)"
)


@dataclass(frozen=True)
class LegProposal:
    """A proposed leg.

    Attributes:
        spec: the leg as a :class:`~kinretarget.specs.LegSpec` (hip and knee joints, ankle frame, ankle
            joints, foot frame).
        hip_offset: largest distance of a hip axis from their meeting point [m] (0 for a spherical hip).
        reason: one line on what was found and how.
        foot_link: the foot-like link the chain was traced to.
        chain: every revolute joint from where the legs part to the foot-like link.
        thigh_length: hip centre to the knee axis [m] (as :class:`kinretarget.Arm` measures it at the neutral
            posture).
        shank_length: knee axis to the ankle frame's origin [m].
        pelvis_distance: hip centre to the origin of the link the leg hangs from [m].
    """

    spec: LegSpec
    hip_offset: float
    reason: str
    foot_link: str
    chain: tuple[str, ...]
    thigh_length: float
    shank_length: float
    pelvis_distance: float

    @property
    def side(self) -> Side:
        """``"left"`` or ``"right"``."""
        return self.spec.side


@dataclass(frozen=True)
class _Window:
    """Three chain joints tried as a hip, the next one as the knee and at most two more as the ankle.

    ``structural`` is empty where the joints can form a hip and a knee at all; ``problems`` is empty where
    the leg is also plausible.
    """

    start: int
    joints: tuple[int, int, int, int]
    ankle: tuple[int, ...] = ()
    structural: str = ""
    problems: tuple[str, ...] = ()
    offset: float = float("inf")
    thigh: float = float("nan")
    shank: float = float("nan")
    pelvis: float = float("nan")

    @property
    def plausible(self) -> bool:
        return not self.structural and not self.problems


def _child_link(model: pin.Model, j: int) -> int:
    """The body frame of joint ``j``'s child link (-1 where the model has none)."""
    for fid, f in enumerate(model.frames):
        if (
            f.type == pin.FrameType.BODY
            and f.parentJoint == j
            and model.frames[f.parentFrame].type == pin.FrameType.JOINT
        ):
            return fid
    return -1


def _foot_frames(model: pin.Model, data: pin.Data) -> tuple[dict[str, list[int]], str]:
    """Foot-like body frames by side, and how they were found (by name, else the lowest leaf links)."""
    feet: dict[str, list[int]] = {"left": [], "right": []}
    bodies = [fid for fid, f in enumerate(model.frames) if f.type == pin.FrameType.BODY and f.parentJoint > 0]
    for fid in bodies:
        if _FOOT.search(model.frames[fid].name):
            feet[side_of(model.frames[fid].name, float(data.oMf[fid].translation[1]))].append(fid)
    if feet["left"] or feet["right"]:
        return feet, "named like a foot"
    z = np.array([data.oMf[fid].translation[2] for fid in range(len(model.frames))])
    low = z.min() + LOW_SHARE * (z.max() - z.min())
    parents = {f.parentFrame for f in model.frames}
    for fid in bodies:
        name, p = model.frames[fid].name, data.oMf[fid].translation
        hand_like = any(
            pat.search(n)
            for pat in (HAND_NAMES, TOOL_NAMES)
            for n in (name, model.names[model.frames[fid].parentJoint])
        )
        if fid in parents or hand_like or p[2] > low or (named_side(name) is None and abs(p[1]) < 1e-3):
            continue
        feet[side_of(name, float(p[1]))].append(fid)
    return feet, "a lowest leaf link"


def _feet_for(
    model: pin.Model, data: pin.Data, wanted: tuple[Side, ...], path: Path
) -> tuple[dict[str, list[int]], str]:
    """The foot-like frames by side and how they were found.

    Raises:
        ArmStructureError: no foot-like frame on a side asked for.
    """
    feet, how = _foot_frames(model, data)
    looked = (
        "links named with foot/feet/ankle/sole/toe, or else leaf links that are not hand-like within "
        f"{LOW_SHARE:g} of the model's height of its lowest link at the neutral posture"
    )
    if not feet["left"] and not feet["right"]:
        raise ArmStructureError(f"{path.name}: found no foot-like links ({looked}) on either side; {_HINT}")
    missing = [s for s in wanted if not feet[s]]
    if missing:
        found = [s for s in SIDES if feet[s]]
        shown = ", ".join(str(model.frames[f].name) for f in feet[found[0]][:4])
        raise ArmStructureError(
            f"{path.name}: found no foot-like links ({looked}) on the {missing[0]}, only on the {found[0]} "
            f"({shown}); for a one-legged robot ask for that side, propose_legs(path, sides=({found[0]!r},)), "
            f"or {_HINT}"
        )
    return feet, how


def _line_distance(point: np.ndarray, line: tuple[np.ndarray, np.ndarray]) -> float:
    """Distance of ``point`` from the line through ``line[0]`` along the unit axis ``line[1]`` [m]."""
    r = point - line[0]
    return float(np.linalg.norm(r - np.dot(r, line[1]) * line[1]))


def _window(model: pin.Model, data: pin.Data, revolute: Sequence[int], i: int, pelvis: np.ndarray) -> _Window:
    """Measure and judge the window ``revolute[i : i + 4]`` (three hip joints, the knee) and its ankle."""
    ids = (revolute[i], revolute[i + 1], revolute[i + 2], revolute[i + 3])
    start = chain_start(model, data, ids, "hip", "a knee")
    if isinstance(start, str):
        return _Window(i, ids, structural=start)
    names, H, off, K, thigh = start.names, start.centre, start.offset, start.bend, start.upper
    ankle = tuple(revolute[i + 4 : i + 6])
    if not ankle:
        return _Window(i, ids, structural=f"no revolute joint after the knee {names[3]}: no ankle")
    p_ankle = data.oMf[_child_link(model, ankle[0])].translation
    shank = float(np.linalg.norm(p_ankle - K))
    length = thigh + shank
    d_pelvis = float(np.linalg.norm(H - pelvis))
    problems = [
        f"{what} {value:.3f} m is shorter than {MIN_SEGMENT} m"
        for what, value in (("thigh", thigh), ("shank", shank))
        if value < MIN_SEGMENT
    ]
    if not problems and max(thigh, shank) > MAX_SEGMENT_RATIO * min(thigh, shank):
        problems.append(f"thigh {thigh:.3f} m and shank {shank:.3f} m differ by more than {MAX_SEGMENT_RATIO:g} times")
    checks = (
        (off, MAX_HIP_OFFSET, length, "a hip axis passes {:.3f} m from the hip centre"),
        (d_pelvis, MAX_PELVIS_DISTANCE, length, "the hip centre is {:.3f} m from the link the leg hangs from"),
        (H[2] - pelvis[2], MAX_HIP_RISE, length, "the hip centre is {:.3f} m above the link the leg hangs from"),
    )
    for value, limit, unit, text in checks:
        if value > limit * unit:
            problems.append(f"{text.format(value)}, {value / unit:.2f} leg lengths (at most {limit:g})")
    drop = float(H[2] - p_ankle[2])
    if drop < MIN_DROP * length:
        problems.append(
            f"the ankle hangs {drop:.3f} m below the hip centre, {drop / length:.2f} leg lengths (at least "
            f"{MIN_DROP:g}): not a leg standing at the neutral posture (or a model that is not z up)"
        )
    if (
        len(ankle) == 2
        and (miss := _line_distance(p_ankle, axis_line(model, data, ankle[1]))) > MAX_ANKLE_OFFSET * shank
    ):
        problems.append(
            f"the axis of {model.names[ankle[1]]} passes {miss:.3f} m from the ankle, {miss / shank:.2f} shank "
            f"lengths (at most {MAX_ANKLE_OFFSET:g}): not a second ankle joint"
        )
    if (
        i > 0
        and (before := _line_distance(H, axis_line(model, data, revolute[i - 1]))) > MAX_PRECEDING_DISTANCE * length
    ):
        problems.append(
            f"the axis of {model.names[revolute[i - 1]]}, the joint before, passes {before:.3f} m from the hip "
            f"centre, {before / length:.2f} leg lengths (at most {MAX_PRECEDING_DISTANCE:g}): this is further down "
            "a leg (a knee or an ankle)"
        )
    return _Window(i, ids, ankle, "", tuple(problems), off, thigh, shank, d_pelvis)


def _choose(model: pin.Model, windows: Sequence[_Window]) -> _Window | str:
    """The hip window (the first plausible one from the top of the chain), or why there is none."""
    plausible = [w for w in windows if w.plausible]
    if not plausible:
        return "no three joints followed by a knee and an ankle form a plausible leg"
    chosen = plausible[0]
    earlier = [w for w in windows if not w.structural and w.start + 3 < chosen.start]
    if earlier:
        names = ", ".join(str(model.names[j]) for j in earlier[0].joints)
        return (
            f"the first plausible window comes after joints that already form a hip and a knee ({names}), so it "
            "is in the foot"
        )
    return chosen


def propose_legs(urdf_path: str | Path, *, sides: str | Sequence[str] = SIDES) -> dict[str, LegProposal]:
    """Propose legs for the URDF at ``urdf_path``: by default a left and a right one.

    Args:
        urdf_path: the URDF file (its z axis up).
        sides: the legs to propose, ``("left", "right")`` by default; a bare string is one side.

    Returns:
        The proposals by side, in the order left, right; ``proposal.spec`` is the
        :class:`~kinretarget.specs.LegSpec` for the robot's ``[legs.<side>]``.

    Raises:
        RobotModelError: the URDF is missing or unreadable.
        UnknownNameError, InvalidInputError: ``sides`` names something other than ``"left"`` and ``"right"``,
            none, or one twice.
        ArmStructureError: no foot-like link on a side asked for, or no window of a chain passes the checks
            of a plausible leg (the message lists every window tried and why it failed).
    """
    wanted = checked_sides(sides)
    path = Path(urdf_path)
    model, data = model_at_neutral(path)
    feet, how = _feet_for(model, data, wanted, path)

    def chain(fid: int) -> list[int]:
        return [j for j in model.supports[model.frames[fid].parentJoint] if j > 0]

    # the foot-like frame reached through the most joints on each side (then the lowest); the legs start
    # where the two sides' chains part
    best = {
        s: max(fids, key=lambda f: (len(chain(f)), -data.oMf[f].translation[2])) for s, fids in feet.items() if fids
    }
    common = 0
    if len(best) == 2:
        left, right = chain(best["left"]), chain(best["right"])
        while common < min(len(left), len(right)) and left[common] == right[common]:
            common += 1
    return {
        side: _propose_side(model, data, side, chain(best[side])[common:], best[side], path, how) for side in wanted
    }


def _propose_side(
    model: pin.Model, data: pin.Data, side: Side, joints: list[int], foot: int, path: Path, how: str
) -> LegProposal:
    """The leg of one side: the first plausible window of ``joints`` (the chain from where the legs part
    to the ``foot`` frame).

    Raises:
        ArmStructureError: fewer than five revolute joints, or no window passes the checks of a leg.
    """
    revolute = [j for j in joints if model.joints[j].shortname() in REVOLUTE_JOINTS]
    names = [str(model.names[j]) for j in revolute]
    foot_name = str(model.frames[foot].name)
    if len(revolute) < 5:
        raise ArmStructureError(
            f"{path.name} {side} leg: the chain {names} to {foot_name} has fewer than five revolute joints "
            f"(three hip rotations, a knee and an ankle joint); {_HINT}"
        )
    top = model.frames[model.getFrameId(str(model.names[joints[0]]), pin.FrameType.JOINT)].parentFrame
    pelvis = data.oMf[top].translation.copy()
    windows = [_window(model, data, revolute, i, pelvis) for i in range(len(revolute) - 3)]
    chosen = _choose(model, windows)
    if isinstance(chosen, str):
        raise ArmStructureError(
            f"{path.name} {side} leg: {chosen} in the chain {names} to {foot_name} (hanging from "
            f"{model.frames[top].name}):\n{describe_windows(model, windows, 'knee')}\n{_HINT}"
        )
    ankle_frame, foot_frame = (
        str(model.frames[_child_link(model, j)].name) for j in (chosen.ankle[0], chosen.ankle[-1])
    )
    hip_knee = [str(model.names[j]) for j in chosen.joints]
    ankle = [str(model.names[j]) for j in chosen.ankle]
    toes = names[chosen.start + 4 + len(ankle) :]
    reason = (
        f"hip ({', '.join(hip_knee[:3])}) axes meet to {chosen.offset * 1e3:.1f} mm, knee {hip_knee[3]}, ankle "
        f"({', '.join(ankle)}); thigh {chosen.thigh:.3f} m, shank {chosen.shank:.3f} m; traced to {foot_name} "
        f"({how})" + (f"; later joints {toes} are not ankle joints" if toes else "")
    )
    spec = LegSpec(side, tuple(hip_knee), ankle_frame, tuple(ankle), foot_frame)  # type: ignore[arg-type]
    return LegProposal(spec, chosen.offset, reason, foot_name, tuple(names), chosen.thigh, chosen.shank, chosen.pelvis)
