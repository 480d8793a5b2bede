"""The results of the IK: a batch (:class:`ArmSolution`), one target (:class:`OnePose`), candidates."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from kinretarget.status import Status

__all__ = ["ArmSolution", "Candidates", "OnePose", "Status"]


class OnePose(NamedTuple):
    """The solution of one target: ``q (4,)`` [rad], ``elbow``/``wrist (3,)`` [m] (wrist: the target after
    clamping), ``swivel`` [rad], :class:`~kinretarget.ik.solution.Status` flags, refinement iterations and
    the wrist error [m]."""

    q: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    swivel: float
    status: int
    iterations: int
    error: float


class Candidates(NamedTuple):
    """Candidate poses of one arm at given swivels: ``q (n, 4)`` [rad], ``elbow (n, 3)`` [m] and ``usable (n,)``
    (inside the limits; for an offset arm also converged and at the swivel asked for)."""

    q: np.ndarray
    elbow: np.ndarray
    usable: np.ndarray


@dataclass(frozen=True)
class ArmSolution:
    """Joint values and diagnostics for a batch of wrist targets; every field has the batch's shape.

    Attributes:
        q: arm joint values ``(..., 4)`` [rad], shoulder first.
        elbow: elbow point ``(..., 3)`` [m], world frame.
        wrist: the wrist position the solution reaches, i.e. the target after clamping ``(..., 3)`` [m].
        swivel: swivel angle ``(...)`` [rad] in [-pi, pi]; 0 is the lowest elbow on the circle. For an
            offset shoulder it is measured on the real elbow about the line from ``Arm.shoulder`` to the wrist.
        reached: the target was within reach (no clamping) ``(...)``.
        within_limits: every joint value is inside its limits ``(...)``.
        status: :class:`Status` flags ``(...)`` as ``uint8``.
        iterations: numeric refinement iterations used ``(...)`` (0 for exactly spherical arms).
        error: distance between the reached wrist and the (clamped) target ``(...)`` [m]; computed by the
            refinement, 0 for the closed form (exact to rounding; the tests check it to 1e-9 m).
    """

    q: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    swivel: np.ndarray
    reached: np.ndarray
    within_limits: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    error: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """Samples with no status flag."""
        return self.status == 0

    def status_names(self) -> list[str]:
        """Readable names of the flags present anywhere in the batch."""
        present = int(np.bitwise_or.reduce(self.status.ravel())) if self.status.size else 0
        return [f.name for f in Status if f and present & f and f.name]
