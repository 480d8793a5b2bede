"""What a whole-body retargeting did: :class:`WholeBodyReport`, and the feet's paths it measures."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from kinretarget.atomic import atomic_write_text
from kinretarget.body.targets import BodyTargets
from kinretarget.retarget_report import RetargetReport
from kinretarget.robots import Robot
from kinretarget.status import PoseStatus

if TYPE_CHECKING:
    from kinretarget.body.balance import Balance
    from kinretarget.body.feet import Foot
    from kinretarget.body.hands import HandReport
    from kinretarget.continuity import PlanReport

__all__ = ["DRAG_HEIGHT", "FLOAT_HEIGHT", "FootPaths", "WholeBodyReport", "floor_travel", "foot_paths", "sole_paths"]

_HELD, _ALTERNATIVE = int(PoseStatus.HELD), int(PoseStatus.ALTERNATIVE)
#: A stance foot whose lowest point is higher than this is counted as floating [m].
FLOAT_HEIGHT = 0.005
#: A foot outside stance whose lowest point is this low touches the floor: its moves count as dragged [m].
DRAG_HEIGHT = 0.002


@dataclass(frozen=True)
class FootPaths:
    """The robot's soles per frame.

    Attributes:
        p_world_sole: per side ``(T, 3)`` the sole's centre [m].
        lowest: per side ``(T,)`` the height of the foot's lowest point [m], its whole collision geometry
            (:meth:`~kinretarget.body.feet.Foot.lowest`; below 0: in the ground).
    """

    p_world_sole: dict[str, np.ndarray]
    lowest: dict[str, np.ndarray]


def foot_paths(robot: Robot, feet: Mapping[str, Foot], Q: np.ndarray) -> FootPaths:
    """The soles of ``feet`` along full configurations ``Q (T, nq)`` (with the base)."""
    model, data = robot.model, robot.model.createData()
    T = Q.shape[0]
    R = {side: np.empty((T, 3, 3)) for side in feet}
    p = {side: np.empty((T, 3)) for side in feet}
    for t in range(T):
        pin.forwardKinematics(model, data, Q[t])
        for side, foot in feet.items():
            M = pin.updateFramePlacement(model, data, foot.frame_id)
            R[side][t], p[side][t] = M.rotation, M.translation
    return sole_paths(feet, R, p)


def sole_paths(feet: Mapping[str, Foot], R: Mapping[str, np.ndarray], p: Mapping[str, np.ndarray]) -> FootPaths:
    """The soles of ``feet`` given per side the foot frame's placements ``R (T, 3, 3)``, ``p (T, 3)`` [m]."""
    centre, lowest = {}, {}
    for side, foot in feet.items():
        lowest[side] = foot.lowest(R[side], p[side])
        centre[side] = R[side] @ foot.p_foot_sole_centre + p[side]
    return FootPaths(centre, lowest)


def floor_travel(
    p_world: np.ndarray, z_lowest: np.ndarray, stance: np.ndarray, below: float = DRAG_HEIGHT
) -> np.ndarray:
    """The horizontal travel [m] of feet over the moves ``(t - 1, t)`` in which a foot's lowest point is at most
    ``below`` [m] high at both ends and the foot is not in stance at both: a sole dragged over the floor.

    Args:
        p_world: a point of each foot ``(T, ..., 3)`` [m] (its sole centre, its frame).
        z_lowest: ``(T, ...)`` the heights of the feet's lowest points [m].
        stance: ``(T, ...)`` the feet's stance flags.

    Returns:
        ``(...)`` the travel of each foot [m].
    """
    low = np.asarray(z_lowest) <= below
    S = np.asarray(stance, dtype=bool)
    moves = low[1:] & low[:-1] & ~(S[1:] & S[:-1])
    step = np.linalg.norm(np.diff(np.asarray(p_world)[..., :2], axis=0), axis=-1)
    out: np.ndarray = (step * moves).sum(axis=0)
    return out


@dataclass(frozen=True)
class WholeBodyReport:
    """What happened to each frame of one whole-body retargeting.

    Attributes:
        arms: the arms' report (grids, shares, swivels, continuity).
        targets: the base and ankle targets (scale, stance, lowering).
        leg_status: per leg ``(T,)`` :class:`~kinretarget.status.PoseStatus` flags.
        leg_plan: what the legs' continuity plan did (``None`` without one).
        ankle_error: per foot ``(T,)`` the angle between the sole's normal and the wanted one [rad]
            (non-zero where an ankle limit stopped it).
        ankles_reverted: ``(T,)`` frames whose ankles were taken from a neighbour to stay free of collision.
        lifted: ``(T,)`` frames whose ankle was raised because an ankle limit left the sole tilted into the
            floor (a heel or toe lifts).
        raised: ``(T,)`` how far the base was raised so that no foot is in the floor [m]
            (:mod:`kinretarget.body.floor`; ``targets`` and ``feet`` include it).
        held: ``(T,)`` frames whose whole body held the previous valid frame's joints (the arms' and the
            legs' poses, valid each, collided with each other).
        invalid: ``(T,)`` frames found in self-collision (should be none): every frame under the legs'
            checker, and under the arms' checker the frames whose arm was held (every other arm pose was
            checked against the legs' final poses when it was chosen); held frames are not counted.
        feet: the soles' paths.
        seconds: the retargeting's time [s].
        balance: the static balance margin per frame (``None`` if not computed).
        hands: what the wrists did (``None``: no hand keypoints or no wrist joints).
    """

    arms: RetargetReport
    targets: BodyTargets
    leg_status: dict[str, np.ndarray]
    leg_plan: PlanReport | None
    ankle_error: dict[str, np.ndarray]
    ankles_reverted: np.ndarray
    lifted: np.ndarray
    raised: np.ndarray
    held: np.ndarray
    invalid: np.ndarray
    feet: FootPaths
    seconds: float
    balance: Balance | None = None
    hands: HandReport | None = None

    @property
    def n_frames(self) -> int:
        """Number of frames ``T``."""
        return int(self.targets.time.shape[0])

    @property
    def frames_per_second(self) -> float:
        """Frames retargeted per second of computation (the whole body)."""
        return self.n_frames / self.seconds if self.seconds > 0 else float("inf")

    def skating(self) -> dict[str, float]:
        """Per foot, the mean horizontal slide of the sole between consecutive stance frames [m]."""
        out = {}
        for side, stance in self.targets.stance.items():
            both = stance[1:] & stance[:-1]
            step = np.linalg.norm(np.diff(self.feet.p_world_sole[side][:, :2], axis=0), axis=1)
            out[side] = float(step[both].mean()) if both.any() else 0.0
        return out

    def dragged(self, below: float = DRAG_HEIGHT) -> dict[str, float]:
        """Per foot, the horizontal travel of the sole over the moves ``(t - 1, t)`` it makes on the floor
        (lowest point at most ``below`` [m] high at both ends) outside stance [m]: a sole slid over the floor
        between two stances (a shuffle the swing clearance did not lift)."""
        f = self.feet
        return {
            side: float(floor_travel(f.p_world_sole[side], f.lowest[side], s, below))
            for side, s in self.targets.stance.items()
        }

    def penetration(self) -> float:
        """The deepest a foot (its collision geometry) goes below the ground over the clip [m] (0 if never)."""
        return float(max(0.0, -min(float(v.min()) for v in self.feet.lowest.values())))

    def floating(self, above: float = FLOAT_HEIGHT) -> dict[str, int]:
        """Per foot, the stance frames whose lowest point is more than ``above`` [m] over the floor
        (a stance foot the base raise lifted with it, or one its leg could not bring down)."""
        return {side: int((s & (self.feet.lowest[side] > above)).sum()) for side, s in self.targets.stance.items()}

    def summary(self) -> dict[str, Any]:
        """The report's figures as plain numbers."""
        T = self.n_frames
        legs = np.concatenate(list(self.leg_status.values()))
        out: dict[str, Any] = {
            "robot": self.arms.robot,
            "source": self.arms.source,
            "frames": T,
            "scale": self.targets.scale,
            "frames_per_second": self.frames_per_second,
            "invalid_frames": int(self.invalid.sum()),
            "stance_share": {side: float(s.mean()) for side, s in self.targets.stance.items()},
            "skating_mm_per_stance_frame": {side: 1000.0 * v for side, v in self.skating().items()},
            "dragged_mm": {side: 1000.0 * v for side, v in self.dragged().items()},
            "penetration_mm": 1000.0 * self.penetration(),
            "base_raised_mm": {
                "max": 1000.0 * float(self.raised.max(initial=0.0)),
                "frames_over_1_mm": int((self.raised > 1e-3).sum()),  # below: the soles' own tolerance
            },
            "stance_floating": {"above_mm": 1000.0 * FLOAT_HEIGHT, "frames": self.floating()},
            "pelvis_lowered_mm": {
                "max": 1000.0 * float(self.targets.lowered.max()),
                "share": float((self.targets.lowered > 1e-6).mean()),
            },
            "out_of_reach_frames": {side: int(v.sum()) for side, v in self.targets.out_of_reach.items()},
            "leg_share_alternative": float(np.mean(legs & _ALTERNATIVE != 0)),
            "leg_share_held": float(np.mean(legs & _HELD != 0)),
            "ankle_error_deg_p95": {
                side: float(np.degrees(np.percentile(e, 95))) for side, e in self.ankle_error.items()
            },
            "ankles_reverted_frames": int(self.ankles_reverted.sum()),
            "held_frames": int(self.held.sum()),
            "lifted_frames": int(self.lifted.sum()),
            "leg_continuity": self.leg_plan.summary() if self.leg_plan is not None else None,
            "torso_lean": self.targets.lean.summary() if self.targets.lean is not None else None,
            "arms": self.arms.summary(),
        }
        if self.balance is not None:
            out["balance"] = self.balance.summary()
        if self.hands is not None:
            out["wrists"] = self.hands.summary()
        return out

    def save_json(self, path: str | Path) -> Path:
        """Write the summary and the per-frame flags as JSON, atomically."""
        data = self.summary()
        data["per_frame"] = {
            "stance": {side: s.astype(int).tolist() for side, s in self.targets.stance.items()},
            "leg_status": {side: [int(v) for v in s] for side, s in self.leg_status.items()},
            "invalid": self.invalid.astype(int).tolist(),
        }
        return atomic_write_text(path, json.dumps(data, indent=1))
