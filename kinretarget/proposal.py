"""Propose arm specs for an unknown URDF: which joints form each shoulder and elbow, and the wrist frame.

The proposal follows the chains from the torso to each hand-like frame, then slides a window of three
joints along each chain until the three axes meet in one point (the shoulder) and the next joint's axis
misses that point (the elbow). It reports how close the axes come, so the user can judge.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from kinretarget.arms import shoulder_centre
from kinretarget.errors import ArmStructureError, RobotModelError
from kinretarget.specs import ArmSpec

__all__ = ["ArmProposal", "propose_arms"]

_HAND = re.compile(r"hand|wrist|gripper|palm", re.IGNORECASE)
_LEFT = re.compile(r"(^|_)(l|left)(_|$)|^L[A-Z]|left", re.IGNORECASE)
_RIGHT = re.compile(r"(^|_)(r|right)(_|$)|^R[A-Z]|right", re.IGNORECASE)
_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
ELBOW_SPLIT = 0.25  # the elbow must lie between a quarter and three quarters of shoulder-to-hand
MEET_TOL = 1e-6  # [m] shoulder axes closer than this to one point are proposed as a spherical shoulder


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
    """

    side: str
    joints: tuple[str, str, str, str]
    wrist_frame: str
    hand_frame: str
    shoulder_offset: float
    spherical: bool
    chain: tuple[str, ...]

    @property
    def spec(self) -> ArmSpec:
        """The proposal as an :class:`ArmSpec` for :meth:`kinretarget.Robot.from_urdf`."""
        return ArmSpec(side=self.side, joints=self.joints, wrist_frame=self.wrist_frame)


def _side(name: str, y: float) -> str:
    if _LEFT.search(name) and not _RIGHT.search(name):
        return "left"
    if _RIGHT.search(name) and not _LEFT.search(name):
        return "right"
    return "left" if y > 0 else "right"


def _offset(model: pin.Model, data: pin.Data, ids: Sequence[int]) -> tuple[np.ndarray, float]:
    """Shoulder centre and axis offset of three joints (as :class:`kinretarget.Arm` measures them)."""
    lines = []
    for j in ids:
        J = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        a = J[3:, model.joints[j].idx_v]
        lines.append((data.oMi[j].translation.copy(), a / np.linalg.norm(a)))
    points = np.array([p for p, _ in lines])
    axes = np.array([a for _, a in lines])
    if any(np.linalg.norm(np.cross(axes[i], axes[i + 1])) < 1e-3 for i in range(2)):
        return np.zeros(3), np.inf  # consecutive parallel axes cannot form a three-axis shoulder
    try:
        return shoulder_centre(points, axes)
    except ArmStructureError:
        return np.zeros(3), np.inf


def propose_arms(urdf_path: str | Path) -> dict[str, ArmProposal]:
    """Propose a left and a right arm for the URDF at ``urdf_path``.

    Raises:
        RobotModelError: the URDF is missing or unreadable.
        ArmStructureError: no hand-like frame, or no chain holds a three-axis shoulder and an elbow.
    """
    path = Path(urdf_path)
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

    hands: dict[str, list[int]] = {"left": [], "right": []}
    for fid, f in enumerate(model.frames):
        if f.type == pin.FrameType.BODY and _HAND.search(f.name) and f.parentJoint > 0:
            hands[_side(f.name, float(data.oMf[fid].translation[1]))].append(fid)
    if not hands["left"] or not hands["right"]:
        raise ArmStructureError(
            f"{path.name}: found no hand-like frames (names with hand/wrist/gripper/palm) on both sides; "
            "write the arm spec by hand: ArmSpec(side, joints=(3 shoulder joints, elbow), wrist_frame)"
        )

    def chain(fid: int) -> list[int]:
        return [j for j in model.supports[model.frames[fid].parentJoint] if j > 0]

    # the hand frame reached through the most joints on each side; the torso ends where the sides split
    best = {
        s: max(fids, key=lambda f: (len(chain(f)), "hand" in model.frames[f].name.lower())) for s, fids in hands.items()
    }
    left, right = chain(best["left"]), chain(best["right"])
    common = 0
    while common < min(len(left), len(right)) and left[common] == right[common]:
        common += 1

    proposals = {}
    for side, joints in (("left", left[common:]), ("right", right[common:])):
        revolute = [j for j in joints if model.joints[j].shortname() in _REVOLUTE]
        found: tuple[int, float] | None = None
        for i in range(len(revolute) - 3):
            S, off = _offset(model, data, revolute[i : i + 3])
            e = revolute[i + 3]
            J = pin.getJointJacobian(model, data, e, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            a = J[3:, model.joints[e].idx_v]
            a = a / np.linalg.norm(a)
            r = S - data.oMi[e].translation
            miss = float(np.linalg.norm(r - np.dot(r, a) * a))
            if miss < 1e-3:
                continue  # that joint's axis passes through the shoulder: not an elbow
            # an elbow splits the arm: a spherical wrist followed by a finger joint is not a shoulder
            la = float(np.linalg.norm(data.oMi[e].translation - S))
            lb = float(np.linalg.norm(data.oMf[best[side]].translation - data.oMi[e].translation))
            if min(la, lb) < ELBOW_SPLIT * (la + lb):
                continue
            if not np.isfinite(off):
                continue
            if off < MEET_TOL:
                found = (i, off)  # an exactly spherical shoulder wins
                break
            if found is None and off < 0.3 * (la + lb):
                found = (i, off)  # else the first plausible one from the torso (talos: arm_1 offset)
        if found is None:
            raise ArmStructureError(
                f"{path.name} {side} arm: the chain {[model.names[j] for j in revolute]} has no three joints "
                "followed by an elbow; write the arm spec by hand"
            )
        i, off = found
        arm = revolute[i : i + 4]
        wrist = best[side]
        p_elbow = data.oMi[arm[3]].translation
        p_hand = data.oMf[best[side]].translation
        # the wrist is the first later joint down the forearm (a forearm twist at the elbow is not it)
        for j in revolute[i + 4 :]:
            if np.linalg.norm(data.oMi[j].translation - p_elbow) > 0.5 * np.linalg.norm(p_hand - p_elbow):
                body = [
                    fid for fid, f in enumerate(model.frames) if f.parentJoint == j and f.type == pin.FrameType.BODY
                ]
                if body:
                    wrist = body[0]
                break
        proposals[side] = ArmProposal(
            side=side,
            joints=tuple(str(model.names[j]) for j in arm),  # type: ignore[arg-type]
            wrist_frame=str(model.frames[wrist].name),
            hand_frame=str(model.frames[best[side]].name),
            shoulder_offset=off,
            spherical=off < MEET_TOL,
            chain=tuple(str(model.names[j]) for j in revolute),
        )
    return proposals
