"""The measured data of an arm: what the IK reads, without the methods that call the IK.

:class:`ArmChain` is the ground the IK stands on: :mod:`kinretarget.ik` takes it, and
:class:`kinretarget.arms.Arm` (which measures it from a Pinocchio model and adds ``solve``) extends it.
Keeping the data here lets the IK import it without importing the arm that calls the IK.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from kinretarget.ik.geometry import ArmGeometry

__all__ = ["ArmChain"]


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
        geometry: the solver's constants; ``constants`` the same packed for the compiled kernels.
        model: the Pinocchio model the arm was measured on.
        elbow_parent: Pinocchio index of the joint that carries the elbow point.
        p_parent_elbow: the elbow point in that joint's frame [m].
    """

    robot_name: str
    side: str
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
    constants: np.ndarray = field(repr=False)
    elbow_parent: int = field(repr=False)
    p_parent_elbow: np.ndarray = field(repr=False)
