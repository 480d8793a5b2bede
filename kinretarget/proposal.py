"""Propose arm specs for an unknown URDF: which joints form each shoulder and elbow, and the wrist frame.

The proposal follows the chains from the torso to each hand-like frame, then slides a window of three
joints along each chain until the three axes meet in one point (the shoulder) and the next joint's axis
misses that point (the elbow). It reports how close the axes come, so the user can judge.

Every window is checked for a plausible arm before it is proposed: an upper arm and a forearm of at least
:data:`MIN_SEGMENT` whose lengths differ by at most :data:`MAX_SEGMENT_RATIO`, shoulder axes that miss
their centre by at most :data:`MAX_SHOULDER_OFFSET` arm lengths, a shoulder centre at most
:data:`MAX_TORSO_DISTANCE` arm lengths from the torso, and, where a joint comes before the shoulder in the
chain, that joint's axis within :data:`MAX_PRECEDING_DISTANCE` arm lengths of the shoulder centre. The
first plausible window from the torso is the shoulder (an exactly spherical one that shares joints with it
is preferred); a window further down the chain, past joints that already form a shoulder and an elbow, is
a wrist and is never proposed. Where no window passes, :func:`propose_arms` refuses with the reasons
instead of guessing.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple, Protocol

import numpy as np
import pinocchio as pin

from kinretarget.arms import shoulder_centre
from kinretarget.errors import ArmStructureError, InvalidInputError, RobotModelError
from kinretarget.options import SIDES, Side, choice
from kinretarget.specs import ArmSpec

__all__ = [
    "HAND_NAMES",
    "MAX_PRECEDING_DISTANCE",
    "MAX_SEGMENT_RATIO",
    "MAX_SHOULDER_OFFSET",
    "MAX_TORSO_DISTANCE",
    "MIN_SEGMENT",
    "REVOLUTE_JOINTS",
    "TOOL_NAMES",
    "ArmProposal",
    "ChainStart",
    "TriedWindow",
    "axis_line",
    "chain_start",
    "checked_sides",
    "describe_windows",
    "model_at_neutral",
    "named_side",
    "propose_arms",
    "side_of",
]

HAND_NAMES = re.compile(r"hand|wrist|gripper|palm", re.IGNORECASE)
# looked for only where no frame is hand-like (industrial arms: kinova's end_effector, a tool flange)
TOOL_NAMES = re.compile(r"end_?effector|eef|(^|_)ee(_|$)|tool|tcp|flange", re.IGNORECASE)
# "LShoulder", "RARM": a capital L or R before a capital, case-sensitively ("link_eef" names no side)
_LEFT = re.compile(r"(^|_)(l|left)(_|$)|(?-i:^L[A-Z])|left", re.IGNORECASE)
_RIGHT = re.compile(r"(^|_)(r|right)(_|$)|(?-i:^R[A-Z])|right", re.IGNORECASE)
REVOLUTE_JOINTS = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_UNBOUNDED = ("JointModelRUB", "JointModelRevoluteUnbounded")  # continuous joints: q is (cos, sin)
ELBOW_SPLIT = 0.25  # the elbow must lie between a quarter and three quarters of shoulder-to-hand
MEET_TOL = 1e-6  # [m] shoulder axes closer than this to one point are proposed as a spherical shoulder
MIN_SEGMENT = 0.03  # [m] the shortest plausible upper arm or forearm
MAX_SEGMENT_RATIO = 3.0  # the longer of upper arm and forearm is at most this many times the shorter
MAX_SHOULDER_OFFSET = 0.3  # [arm lengths] the farthest a shoulder axis may pass from the shoulder centre
MAX_TORSO_DISTANCE = 1.5  # [arm lengths] the farthest the shoulder centre may lie from the torso joint
MAX_PRECEDING_DISTANCE = 0.5  # [arm lengths] the farthest the axis of the joint before a shoulder may pass
_HINT = (
    "write the arm spec by hand: kr.ArmSpec(side, joints=(3 shoulder joints from the torso outwards, then the "
    "elbow), wrist_frame=...) and pass it to kr.Robot.from_urdf(path, arms={side: spec})"
)


@dataclass(frozen=True)
class ArmProposal:
    """A proposed arm.

    Attributes:
        side: ``"left"`` or ``"right"``.
        joints: three shoulder joints, then the elbow.
        wrist_frame: proposed wrist frame (the frame of the first joint after the elbow, else the hand).
        hand_frame: the hand-like frame the chain was traced to.
        shoulder_offset: largest distance of a shoulder axis from their meeting point [m].
        spherical: whether the axes meet to 1e-6 m.
        chain: every revolute joint from the torso branch to the hand.
        upper_arm_length: shoulder centre to the elbow axis [m] (as :class:`kinretarget.Arm` measures it at
            the neutral posture).
        forearm_length: elbow axis to the wrist frame's origin [m].
        torso_distance: shoulder centre to the origin of the joint the arm hangs from (the torso) [m].
    """

    side: Side
    joints: tuple[str, str, str, str]
    wrist_frame: str
    hand_frame: str
    shoulder_offset: float
    spherical: bool
    chain: tuple[str, ...]
    upper_arm_length: float = float("nan")
    forearm_length: float = float("nan")
    torso_distance: float = float("nan")

    @property
    def spec(self) -> ArmSpec:
        """The proposal as an :class:`ArmSpec` for :meth:`kinretarget.Robot.from_urdf`."""
        return ArmSpec(side=self.side, joints=self.joints, wrist_frame=self.wrist_frame)


@dataclass(frozen=True)
class _Window:
    """Three chain joints tried as a shoulder and the next one as the elbow.

    ``structural`` is empty where the joints can form a shoulder and an elbow at all (no parallel
    shoulder axes, an elbow axis that misses the shoulder centre); ``problems`` is empty where the arm is
    also plausible.
    """

    start: int
    joints: tuple[int, int, int, int]
    structural: str = ""
    problems: tuple[str, ...] = ()
    offset: float = float("inf")
    wrist: int = -1
    upper: float = float("nan")
    forearm: float = float("nan")
    torso: float = float("nan")

    @property
    def plausible(self) -> bool:
        return not self.structural and not self.problems


def named_side(name: str) -> str | None:
    if _LEFT.search(name) and not _RIGHT.search(name):
        return "left"
    if _RIGHT.search(name) and not _LEFT.search(name):
        return "right"
    return None


def side_of(name: str, y: float) -> str:
    return named_side(name) or ("left" if y > 0 else "right")


def checked_sides(sides: str | Sequence[str]) -> tuple[Side, ...]:
    """``sides`` as a tuple of distinct sides; a bare string is one side.

    Raises:
        UnknownNameError: a side that is not ``"left"`` or ``"right"``.
        InvalidInputError: no side, or one named twice.
    """
    given = (sides,) if isinstance(sides, str) else tuple(sides)
    wanted = [choice("side", s, SIDES, hint="e.g. sides=('right',) for a one-arm robot") for s in given]
    if not wanted or len(set(wanted)) != len(wanted):
        raise InvalidInputError(f"sides must name 'left' and/or 'right' once each, got {sides!r}")
    return tuple(s for s in SIDES if s in wanted)


def axis_line(model: pin.Model, data: pin.Data, j: int) -> tuple[np.ndarray, np.ndarray]:
    """Origin and unit axis of revolute joint ``j`` in the world (``computeJointJacobians`` done)."""
    J = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    a = J[3:, model.joints[j].idx_v]
    return data.oMi[j].translation.copy(), a / np.linalg.norm(a)


def _wrist_frame(model: pin.Model, data: pin.Data, later: Sequence[int], elbow: np.ndarray, hand: int) -> int:
    """The wrist: the body frame of the first joint after the elbow that lies more than half-way from the
    elbow to the hand (a forearm twist at the elbow is not it); the hand frame where there is none."""
    p_hand = data.oMf[hand].translation
    for j in later:
        if np.linalg.norm(data.oMi[j].translation - elbow) > 0.5 * np.linalg.norm(p_hand - elbow):
            body = [fid for fid, f in enumerate(model.frames) if f.parentJoint == j and f.type == pin.FrameType.BODY]
            return body[0] if body else hand
    return hand


class ChainStart(NamedTuple):
    """The first four joints of a limb, measured: three that meet and the one that bends the limb."""

    names: list[str]
    """The four joints' names."""
    lines: list[tuple[np.ndarray, np.ndarray]]
    """Each joint's axis as (a point, a unit direction) at the neutral posture [m]."""
    centre: np.ndarray
    """Where the first three axes (nearly) meet (a shoulder's or a hip's centre) [m]."""
    offset: float
    """The largest distance of those axes from the centre [m]."""
    bend: np.ndarray
    """The point of the fourth axis nearest the centre (an elbow, a knee), as ``Arm.build`` finds it [m]."""
    upper: float
    """Its distance from the centre: the upper arm's or the thigh's length [m]."""


def chain_start(
    model: pin.Model, data: pin.Data, ids: Sequence[int], centre_name: str, bend_name: str
) -> ChainStart | str:
    """Measure joints ``ids`` (four) as a limb's start, or say why they are none (the names word it)."""
    names = [str(model.names[j]) for j in ids]
    lines = [axis_line(model, data, j) for j in ids]
    for k in range(2):
        if np.linalg.norm(np.cross(lines[k][1], lines[k + 1][1])) < 1e-3:
            return f"{names[k]} and {names[k + 1]} have parallel axes"
    try:
        C, off = shoulder_centre(np.array([p for p, _ in lines[:3]]), np.array([a for _, a in lines[:3]]))
    except ArmStructureError:
        return "the three axes have no centre"
    p_b, a_b = lines[3]
    B = p_b + a_b * float(np.dot(C - p_b, a_b))
    upper = float(np.linalg.norm(B - C))
    if upper < 1e-3:
        return f"the axis of {names[3]} passes through the {centre_name} centre: not {bend_name}"
    return ChainStart(names, lines, C, float(off), B, upper)


def _window(model: pin.Model, data: pin.Data, revolute: Sequence[int], i: int, hand: int, torso: np.ndarray) -> _Window:
    """Measure and judge the window ``revolute[i : i + 4]`` (three shoulder joints, the elbow)."""
    ids = (revolute[i], revolute[i + 1], revolute[i + 2], revolute[i + 3])
    start = chain_start(model, data, ids, "shoulder", "an elbow")
    if isinstance(start, str):
        return _Window(i, ids, structural=start)
    S, off, E, upper = start.centre, start.offset, start.bend, start.upper
    p_e = start.lines[3][0]
    wrist = _wrist_frame(model, data, revolute[i + 4 :], p_e, hand)
    forearm = float(np.linalg.norm(data.oMf[wrist].translation - E))
    la = float(np.linalg.norm(p_e - S))
    lb = float(np.linalg.norm(data.oMf[hand].translation - p_e))
    length = upper + forearm
    d_torso = float(np.linalg.norm(S - torso))
    problems = []
    if min(la, lb) < ELBOW_SPLIT * (la + lb):
        problems.append(
            f"the elbow does not split the arm ({la:.3f} m from the shoulder, {lb:.3f} m on to the hand "
            f"{model.frames[hand].name})"
        )
    for what, value in (("upper arm", upper), ("forearm", forearm)):
        if value < MIN_SEGMENT:
            problems.append(f"{what} {value:.3f} m is shorter than {MIN_SEGMENT} m")
    if min(upper, forearm) >= MIN_SEGMENT and max(upper, forearm) > MAX_SEGMENT_RATIO * min(upper, forearm):
        problems.append(
            f"upper arm {upper:.3f} m and forearm {forearm:.3f} m differ by more than {MAX_SEGMENT_RATIO:g} times"
        )
    if off > MAX_SHOULDER_OFFSET * (la + lb):
        problems.append(
            f"a shoulder axis passes {off:.3f} m from the shoulder centre (more than {MAX_SHOULDER_OFFSET:g} "
            "arm lengths)"
        )
    if d_torso > MAX_TORSO_DISTANCE * length:
        problems.append(
            f"the shoulder centre is {d_torso:.3f} m from the torso, {d_torso / length:.1f} arm lengths "
            f"(at most {MAX_TORSO_DISTANCE:g})"
        )
    if i > 0:
        # a joint before a shoulder sits at it (a clavicle); one an upper arm away makes this an elbow or a wrist
        p, a = axis_line(model, data, revolute[i - 1])
        r = S - p
        before = float(np.linalg.norm(r - np.dot(r, a) * a))
        if before > MAX_PRECEDING_DISTANCE * length:
            problems.append(
                f"the axis of {model.names[revolute[i - 1]]}, the joint before, passes {before:.3f} m from the "
                f"shoulder centre, {before / length:.1f} arm lengths (at most {MAX_PRECEDING_DISTANCE:g}): this is "
                "further down an arm (an elbow or a wrist)"
            )
    return _Window(i, ids, "", tuple(problems), off, wrist, upper, forearm, d_torso)


def _choose(model: pin.Model, windows: Sequence[_Window]) -> _Window | str:
    """The shoulder window, or why there is none.

    The first plausible window from the torso; an exactly spherical plausible window that shares joints
    with it wins over it. A window past an earlier one that forms a shoulder and an elbow (plausible or
    not) is the wrist and is not chosen.
    """
    plausible = [w for w in windows if w.plausible]
    if not plausible:
        return "no three joints followed by an elbow form a plausible arm"
    first = plausible[0]
    spherical = [w for w in plausible if w.offset < MEET_TOL and w.start <= first.start + 2]
    chosen = spherical[0] if spherical else first
    earlier = [w for w in windows if not w.structural and w.start + 3 < chosen.start]
    if earlier:
        names = ", ".join(str(model.names[j]) for j in earlier[0].joints)
        return (
            f"the first plausible window comes after joints that already form a shoulder and an elbow "
            f"({names}), so it is a wrist"
        )
    return chosen


class TriedWindow(Protocol):
    """What :func:`describe_windows` reads of a window tried as a limb's start (read-only)."""

    @property
    def joints(self) -> tuple[int, int, int, int]: ...
    @property
    def structural(self) -> str: ...
    @property
    def problems(self) -> tuple[str, ...]: ...


def describe_windows(model: pin.Model, windows: Sequence[TriedWindow], bend: str) -> str:
    """One line per window tried: its first three joints, its ``bend`` joint and why it was refused."""
    lines = []
    for w in windows:
        names = ", ".join(str(model.names[j]) for j in w.joints[:3])
        why = w.structural or "; ".join(w.problems) or "plausible"
        lines.append(f"  ({names}) + {bend} {model.names[w.joints[3]]}: {why}")
    return "\n".join(lines)


def _hand_frames(model: pin.Model, data: pin.Data) -> tuple[dict[str, list[int]], bool]:
    """Hand-like body frames by side (named for a side, else by the sign of y), and whether any frame
    names a side."""
    hands: dict[str, list[int]] = {"left": [], "right": []}
    named = False
    for pattern in (HAND_NAMES, TOOL_NAMES):
        for fid, f in enumerate(model.frames):
            if f.type == pin.FrameType.BODY and pattern.search(f.name) and f.parentJoint > 0:
                named = named or named_side(f.name) is not None
                hands[side_of(f.name, float(data.oMf[fid].translation[1]))].append(fid)
        if hands["left"] or hands["right"]:
            break
    return hands, named


def propose_arms(urdf_path: str | Path, *, sides: str | Sequence[str] = SIDES) -> dict[str, ArmProposal]:
    """Propose arms for the URDF at ``urdf_path``: by default a left and a right one.

    Args:
        urdf_path: the URDF file.
        sides: the arms to propose, ``("left", "right")`` by default. A one-arm robot asks for one side,
            e.g. ``sides=("right",)``: its arm is traced from the base, and where no hand-like frame is
            named for or lies on that side, the robot's only (unnamed) hand is used for it.

    Returns:
        The proposals by side, in the order left, right.

    Raises:
        RobotModelError: the URDF is missing or unreadable.
        UnknownNameError, InvalidInputError: ``sides`` names something other than ``"left"`` and ``"right"``,
            none, or one twice.
        ArmStructureError: no hand-like frame on a side asked for, or no window of a chain passes the
            checks of a plausible arm (the message lists every window tried and why it failed).
    """
    wanted = checked_sides(sides)
    path = Path(urdf_path)
    model, data = model_at_neutral(path)
    hands = _hands_for(model, data, wanted, path)

    def chain(fid: int) -> list[int]:
        return [j for j in model.supports[model.frames[fid].parentJoint] if j > 0]

    # the hand frame reached through the most joints on each side; the torso ends where the sides split
    best = {
        s: max(fids, key=lambda f: (len(chain(f)), "hand" in model.frames[f].name.lower()))
        for s, fids in hands.items()
        if fids
    }
    common = 0
    if len(best) == 2:
        left, right = chain(best["left"]), chain(best["right"])
        while common < min(len(left), len(right)) and left[common] == right[common]:
            common += 1
    return {side: _propose_side(model, data, side, chain(best[side])[common:], best[side], path) for side in wanted}


def model_at_neutral(path: Path) -> tuple[pin.Model, pin.Data]:
    """The URDF's Pinocchio model and its data with joint Jacobians and frames at the neutral posture."""
    if not path.is_file():
        raise RobotModelError(f"URDF file {path} does not exist")
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        raise RobotModelError(f"Pinocchio cannot read URDF {path}: {exc}") from exc
    data = model.createData()
    q = pin.neutral(model)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    return model, data


def _hands_for(model: pin.Model, data: pin.Data, wanted: tuple[Side, ...], path: Path) -> dict[str, list[int]]:
    """The hand-like frames by side, for the sides ``wanted`` (a one-arm robot's unnamed hand for its side).

    Raises:
        ArmStructureError: no hand-like frame on a side asked for.
    """
    hands, named = _hand_frames(model, data)
    if not hands["left"] and not hands["right"]:
        raise ArmStructureError(
            f"{path.name}: found no hand-like frames (names with hand/wrist/gripper/palm, or end_effector/tool/"
            f"tcp/flange) on either side; {_HINT}"
        )
    missing = [s for s in wanted if not hands[s]]
    if missing and len(wanted) == 1 and not named:
        # a one-arm robot whose hand is named for no side: it is the arm of whichever side is asked for
        other = "right" if wanted[0] == "left" else "left"
        return {wanted[0]: hands[other], other: []}
    if missing:
        found = [s for s in SIDES if hands[s]]
        shown = ", ".join(str(model.frames[f].name) for f in hands[found[0]][:4])
        raise ArmStructureError(
            f"{path.name}: found no hand-like frames (names with hand/wrist/gripper/palm) on both sides: none on "
            f"the {missing[0]}, some on the {found[0]} ({shown}); for a one-arm robot ask for that side, "
            f"propose_arms(path, sides=({found[0]!r},)), or {_HINT}"
        )
    return hands


def _propose_side(
    model: pin.Model, data: pin.Data, side: Side, joints: list[int], hand: int, path: Path
) -> ArmProposal:
    """The arm of one side: the best window of four revolute joints of ``joints`` (the chain below the
    torso to the ``hand`` frame).

    Raises:
        ArmStructureError: fewer than four revolute joints, or no window passes the checks of an arm.
    """
    revolute = [j for j in joints if model.joints[j].shortname() in REVOLUTE_JOINTS]
    names = [str(model.names[j]) for j in revolute]
    if len(revolute) < 4:
        unbounded = [str(model.names[j]) for j in joints if model.joints[j].shortname().startswith(_UNBOUNDED)]
        note = f" (continuous joints, which the IK cannot use, are not counted: {unbounded})" if unbounded else ""
        raise ArmStructureError(
            f"{path.name} {side} arm: the chain {names} to {model.frames[hand].name} has fewer than four "
            f"revolute joints (three shoulder rotations and an elbow){note}; {_HINT}"
        )
    torso_joint = int(model.parents[revolute[0]])
    torso = data.oMi[torso_joint].translation.copy()
    windows = [_window(model, data, revolute, i, hand, torso) for i in range(len(revolute) - 3)]
    chosen = _choose(model, windows)
    if isinstance(chosen, str):
        raise ArmStructureError(
            f"{path.name} {side} arm: {chosen} in the chain {names} (torso: {model.names[torso_joint]}):\n"
            f"{describe_windows(model, windows, 'elbow')}\n{_HINT}"
        )
    return ArmProposal(
        side=side,
        joints=tuple(str(model.names[j]) for j in chosen.joints),  # type: ignore[arg-type]
        wrist_frame=str(model.frames[chosen.wrist].name),
        hand_frame=str(model.frames[hand].name),
        shoulder_offset=chosen.offset,
        spherical=chosen.offset < MEET_TOL,
        chain=tuple(names),
        upper_arm_length=chosen.upper,
        forearm_length=chosen.forearm,
        torso_distance=chosen.torso,
    )
