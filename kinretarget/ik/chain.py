"""The measured data of an arm: what the IK reads, without the methods that call the IK; and the two
interfaces the IK works through.

:class:`ArmChain` is the ground the IK stands on: :mod:`kinretarget.ik` takes it, and
:class:`kinretarget.arms.Arm` (which measures it from a Pinocchio model and adds ``solve``) extends it.
Keeping the data here lets the IK import it without importing the arm that calls the IK.

- :class:`IkMethod`: how a chain is solved, closed form (spherical shoulder) or closed form and
  refinement (offset shoulder). It is chosen once, when the chain is built, and kept on the chain
  (``ArmChain.method``, :func:`kinretarget.ik.methods.method_for`): no call asks again.
- :class:`Refiner`: the numeric step of offset shoulders (``Arm.solve(..., refiner=)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np
import pinocchio as pin

from kinretarget.ik.geometry import ArmGeometry
from kinretarget.ik.solution import ArmSolution, OnePose
from kinretarget.options import Side

__all__ = ["ArmChain", "IkMethod", "RefineResult", "Refiner"]


#: ``(q (N, 4) [rad], elbow (N, 3) [m], wrist (N, 3) [m], iterations (N,), error (N,) [m], converged (N,))``.
class RefineResult(NamedTuple):
    """What a :class:`Refiner` returns, one row per sample."""

    q: np.ndarray
    """Joint values ``(N, 4)`` [rad]."""
    elbow: np.ndarray
    """Elbow positions ``(N, 3)`` [m], world frame."""
    wrist: np.ndarray
    """Wrist positions ``(N, 3)`` [m], world frame."""
    iterations: np.ndarray
    """Iterations used ``(N,)``."""
    error: np.ndarray
    """Distance of the wrist from its target ``(N,)`` [m]."""
    converged: np.ndarray
    """Whether the error is within the refiner's tolerance ``(N,)``."""


class Refiner(Protocol):
    """Moves analytic joint values ``q0 (N, 4)`` until the wrist reaches ``target (N, 3)`` at swivel ``psi (N,)``."""

    def refine(self, arm: ArmChain, q0: np.ndarray, target: np.ndarray, psi: np.ndarray) -> RefineResult:
        """Refine ``q0 (N, 4)`` [rad] towards ``target (N, 3)`` [m] at swivels ``psi (N,)`` [rad]."""
        ...


class IkMethod(Protocol):
    """How the IK solves one kind of chain (:mod:`kinretarget.ik.methods`); the inputs are checked already.

    Attributes:
        refines: whether a :class:`Refiner` takes part (offset shoulders).
    """

    refines: bool

    def one(self, chain: ArmChain, p: np.ndarray, swivel: float | None, previous: np.ndarray | None) -> OnePose | None:
        """One target ``(3,)`` [m] in one compiled call; ``None`` where only :meth:`batch` can answer."""
        ...

    def batch(
        self,
        chain: ArmChain,
        P: np.ndarray,
        swivel: np.ndarray | None,
        previous: np.ndarray | None,
        refiner: Refiner | None,
    ) -> ArmSolution:
        """Targets ``(N, 3)`` [m], swivels ``(N,)`` [rad] and previous values ``(N, 4)`` [rad] or ``None``."""
        ...


@dataclass(frozen=True, eq=False)
class ArmChain:
    """The measured data of one arm chain: three shoulder rotations and an elbow, lengths and limits.

    What every IK function reads; built by :meth:`kinretarget.arms.Arm.build`, which adds the arm's
    methods (solve, forward kinematics) on top.

    Attributes:
        robot_name: the robot it belongs to.
        side: ``"left"`` or ``"right"``.
        joint_names: the four joints, shoulder first.
        joint_ids: their Pinocchio joint indices.
        q_index: their indices into the configuration vector ``q``.
        v_index: their indices into the velocity vector.
        wrist_frame: the frame the IK places; ``wrist_frame_id`` its Pinocchio index.
        shoulder: shoulder centre in the world at the reference posture [m].
        upper_arm_length: ``l1`` [m]; ``forearm_length``: ``l2`` [m].
        elbow_offset: distance of the elbow point from the straight shoulder-wrist line at q = 0 [m].
        shoulder_offset: largest distance of a shoulder axis from the shoulder centre [m].
        spherical: whether the shoulder axes meet exactly (to 1e-10 m); if not, solutions are refined.
        lower, upper: joint limits [rad].
        q_reference: the full configuration the arm was measured at (arm joints at their neutral values).
        geometry: the solver's constants.
        model: the Pinocchio model the arm was measured on.
        method: how the IK solves this chain, chosen by ``spherical`` when it is built.
        elbow_parent: Pinocchio index of the joint that carries the elbow point.
        p_parent_elbow: the elbow point in that joint's frame [m].
        constants: the packed chain array the compiled kernels read (``geometry.packed``; not an argument).
    """

    robot_name: str
    side: Side
    joint_names: tuple[str, ...]
    joint_ids: tuple[int, ...]
    q_index: np.ndarray
    v_index: np.ndarray
    wrist_frame: str
    wrist_frame_id: int
    shoulder: np.ndarray
    upper_arm_length: float
    forearm_length: float
    elbow_offset: float
    shoulder_offset: float
    spherical: bool
    lower: np.ndarray
    upper: np.ndarray
    q_reference: np.ndarray
    geometry: ArmGeometry
    model: pin.Model = field(repr=False)
    method: IkMethod = field(repr=False)
    elbow_parent: int = field(repr=False)
    p_parent_elbow: np.ndarray = field(repr=False)
    constants: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "constants", self.geometry.packed)
