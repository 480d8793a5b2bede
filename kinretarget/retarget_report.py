"""What a retargeting did to each frame: :class:`RetargetReport` (made by
:meth:`kinretarget.retarget.Retargeter.retarget`, which re-exports it) and the :data:`Share` it counts."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from kinretarget.atomic import atomic_write_text
from kinretarget.errors import UnknownNameError
from kinretarget.status import PoseStatus

if TYPE_CHECKING:
    from kinretarget.continuity import PlanReport
    from kinretarget.options import MappingName, Side
    from kinretarget.trajectory import JointSteps

__all__ = ["RetargetReport", "Share"]

#: What :meth:`RetargetReport.share` counts.
Share = Literal["inside", "alternative", "held", "clamped"]

_ALTERNATIVE, _HELD, _CLAMPED = int(PoseStatus.ALTERNATIVE), int(PoseStatus.HELD), int(PoseStatus.CLAMPED)


def _percentiles(x: np.ndarray) -> dict[str, float] | None:
    """Median and p95 of the finite values (None if there are none)."""
    x = x[np.isfinite(x)]
    return None if x.size == 0 else {"median": float(np.median(x)), "p95": float(np.percentile(x, 95))}


@dataclass(frozen=True)
class RetargetReport:
    """What happened to each frame of one retargeted demonstration.

    Attributes:
        robot: the imitator; ``demonstrator``: the model whose grid the demonstration was mapped from.
        mapping: ``"usm"`` or ``"nusm"``; ``snap``: whether targets were snapped to cell centres.
        source: the demonstration's source.
        time: time stamps ``(T,)`` [s].
        arms: the arms retargeted.
        demonstrator_cells: per arm, the demonstrator grid cell of each frame ``(T, 3)``.
        imitator_cells: per arm, the imitator grid cell of each frame ``(T, 3)``.
        inside: per arm, whether the mapped target fell inside the imitator's reachable cells ``(T,)``.
        status: per arm, :class:`~kinretarget.status.PoseStatus` flags ``(T,)``.
        p_demonstrator: per arm, the demonstrator's wrist relative to its shoulder, scaled to the
            ``human`` model (and fitted, if asked) ``(T, 3)`` [m], body frame.
        p_target: per arm, the mapped wrist target relative to the imitator's shoulder ``(T, 3)`` [m].
        p_robot: per arm, the wrist the robot's poses reach, relative to its shoulder ``(T, 3)`` [m].
        seconds: retargeting time (reading the file excluded) [s].
        max_joint_speed: largest joint speed of the trajectory [rad/s].
        steps: the trajectory's joint steps against the robot's velocity limits.
        swivel: per arm, the robot's swivel per frame ``(T,)`` [rad].
        swivel_wanted: per arm, the demonstrator's elbow direction as a swivel on the robot's elbow circle
            ``(T,)`` [rad] (empty when the elbow is not followed; NaN where the demonstration has no elbow).
        plan: what the continuity plan did (``None`` without one).
    """

    robot: str
    demonstrator: str
    mapping: MappingName
    snap: bool
    source: str
    time: np.ndarray
    arms: tuple[Side, ...]
    demonstrator_cells: dict[str, np.ndarray]
    imitator_cells: dict[str, np.ndarray]
    inside: dict[str, np.ndarray]
    status: dict[str, np.ndarray]
    p_demonstrator: dict[str, np.ndarray]
    p_target: dict[str, np.ndarray]
    p_robot: dict[str, np.ndarray]
    seconds: float
    max_joint_speed: float
    steps: JointSteps
    swivel: dict[str, np.ndarray]
    swivel_wanted: dict[str, np.ndarray]
    plan: PlanReport | None

    @property
    def n_frames(self) -> int:
        return int(self.time.shape[0])

    def share(self, what: Share) -> float:
        """Share of arm-frames that are ``"inside"`` the reachable space, or took an ``"alternative"``,
        were ``"held"`` or ``"clamped"``.

        Raises:
            UnknownNameError: another name (the message lists the four).
        """
        if what == "inside":
            return float(np.mean(np.concatenate([self.inside[s] for s in self.arms])))
        flags = {"alternative": _ALTERNATIVE, "held": _HELD, "clamped": _CLAMPED}
        if what not in flags:
            raise UnknownNameError("share", what, ["inside", *flags])
        status = np.concatenate([self.status[s] for s in self.arms])
        return float(np.mean(status & flags[what] != 0))

    @property
    def frames_per_second(self) -> float:
        """Frames retargeted per second of computation (both arms)."""
        return self.n_frames / self.seconds if self.seconds > 0 else math.inf

    def fidelity(self, side: Side) -> float:
        """Shape fidelity of one hand path: Procrustes disparity between the demonstrator's and the robot's
        wrist paths (each centred and scaled to unit size; 0 = the same shape, 1 = unrelated) ``[0, 1]``."""
        from scipy.spatial import procrustes

        a, b = self.p_demonstrator[side], self.p_robot[side]
        if np.ptp(a, axis=0).max() < 1e-9 or np.ptp(b, axis=0).max() < 1e-9:
            return 0.0 if np.ptp(a, axis=0).max() < 1e-9 and np.ptp(b, axis=0).max() < 1e-9 else 1.0
        return float(procrustes(a, b)[2])

    def summary(self) -> dict[str, Any]:
        """The report's figures as plain numbers (what ``to_json`` writes besides the per-frame data)."""
        return {
            "robot": self.robot,
            "demonstrator": self.demonstrator,
            "mapping": self.mapping,
            "snap": self.snap,
            "source": self.source,
            "frames": self.n_frames,
            "duration_s": float(self.time[-1] - self.time[0]) if self.n_frames else 0.0,
            "share_inside": self.share("inside"),
            "share_alternative": self.share("alternative"),
            "share_held": self.share("held"),
            "share_clamped": self.share("clamped"),
            "max_joint_speed_rad_s": self.max_joint_speed,
            "frames_per_second": self.frames_per_second,
            "fidelity": {side: self.fidelity(side) for side in self.arms},
            "joint_steps": self.steps.summary(),
            "swivel_deviation_deg": {
                side: _percentiles(np.degrees(np.abs(d))) for side, d in self.swivel_deviation().items()
            },
            "continuity": self.plan.summary() if self.plan is not None else None,
        }

    def swivel_deviation(self) -> dict[str, np.ndarray]:
        """Per arm followed, the robot's swivel minus the demonstrator's elbow direction ``(T,)`` [rad],
        wrapped to ``[-pi, pi)`` (NaN where either is undefined)."""
        return {
            side: (self.swivel[side] - wanted + np.pi) % (2.0 * np.pi) - np.pi
            for side, wanted in self.swivel_wanted.items()
        }

    def to_json(self) -> str:
        """Summary plus per-frame cells and status, as JSON."""
        data = self.summary()
        data["per_frame"] = {
            side: {
                "demonstrator_cell": self.demonstrator_cells[side].tolist(),
                "imitator_cell": self.imitator_cells[side].tolist(),
                "inside": self.inside[side].tolist(),
                "status": [int(s) for s in self.status[side]],
            }
            for side in self.arms
        }
        return json.dumps(data, indent=1)

    def save_json(self, path: str | Path) -> Path:
        """Write :meth:`to_json` atomically (a temporary file in the same folder, then a rename)."""
        return atomic_write_text(path, self.to_json())
