"""The state of the robot in its PyBullet world, read and written in the kinretarget world frame.

:class:`RobotState` reads and writes the state of one :class:`~kinretarget.sim.body.RobotBody` in its
physics client: joint positions and velocities (:class:`JointState`), the base pose (the root link's URDF
frame, or PyBullet's raw centre-of-mass frame, :class:`BaseComPose`, cheap to record every step), the
Pinocchio configuration, frame and wrist positions, and the self-contacts of the last step
(:class:`SelfContact`). :class:`~kinretarget.sim.world.Simulation` holds one as ``sim.state``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin
import pybullet as pb

from kinretarget.errors import InvalidInputError
from kinretarget.sim.body import RobotBody, pose_of, quat_matrices, se3

__all__ = ["BaseComPose", "JointState", "RobotState", "SelfContact"]


class JointState(NamedTuple):
    """The 1-dof joints' state, in the order of the body's :class:`~kinretarget.sim.body.JointMap`.

    Attributes:
        positions: joint positions ``(n,)`` [rad or m].
        velocities: joint velocities ``(n,)`` [rad/s or m/s].
    """

    positions: np.ndarray
    velocities: np.ndarray


class BaseComPose(NamedTuple):
    """PyBullet's raw base pose: the root link's centre-of-mass frame in the world, ``x y z qx qy qz qw``.

    A tuple, so that it fills a row of a ``(N, 7)`` record as it is
    (:meth:`RobotState.base_poses_from_com` turns such rows into root link poses).

    Attributes:
        x, y, z: position [m].
        qx, qy, qz, qw: orientation, a unit quaternion.
    """

    x: float
    y: float
    z: float
    qx: float
    qy: float
    qz: float
    qw: float


@dataclass(frozen=True)
class SelfContact:
    """One self-collision contact point of the last physics step.

    Attributes:
        link_a, link_b: the links' URDF names, sorted.
        penetration: how deep they interpenetrate [m] (> 0).
    """

    link_a: str
    link_b: str
    penetration: float


class RobotState:
    """Reads and writes the state of one robot body in its physics client (see the module docstring).

    Attributes:
        body: the robot body whose state this is.
    """

    def __init__(self, body: RobotBody) -> None:
        self.body = body
        self._client = body.client
        self._id = body.id
        self._joint_indices = body.joints.bullet.tolist()

    def reset(self, q: np.ndarray | None = None) -> None:
        """Put the robot at Pinocchio configuration ``q`` ``(nq,)`` at rest (default: the neutral posture).

        The base pose of a free-base robot is taken from ``q`` too; a fixed base stays where it was loaded.

        Raises:
            InvalidInputError: ``q`` has the wrong shape or is not finite.
        """
        robot = self.body.robot
        q = robot.q_neutral if q is None else np.asarray(q, dtype=float)
        if q.shape != (robot.model.nq,) or not np.isfinite(q).all():
            raise InvalidInputError(f"q must be {robot.model.nq} finite numbers (a configuration), got shape {q.shape}")
        values = self.body.joints.joints_from_configuration(q)
        for j, value in zip(self._joint_indices, values.tolist(), strict=True):
            pb.resetJointState(self._id, j, value, 0.0, physicsClientId=self._client)
        if not self.body.fixed_base:
            T_model_root = pin.XYZQUATToSE3(q[:7])
            self.set_base_pose(robot.T_world_model * T_model_root)

    def joint_state(self) -> JointState:
        """Joint positions [rad] and velocities [rad/s] ``(n,)``, in the order of ``body.joints``."""
        states = pb.getJointStates(self._id, self._joint_indices, physicsClientId=self._client)
        arr = np.array([s[:2] for s in states], dtype=float).reshape(-1, 2)
        return JointState(arr[:, 0], arr[:, 1])

    def base_pose(self) -> pin.SE3:
        """``T_world_base``: the root link's URDF frame in the world (not PyBullet's centre-of-mass frame)."""
        position, orientation = pb.getBasePositionAndOrientation(self._id, physicsClientId=self._client)
        return se3(position, orientation) * self.body.T_base_inertial.inverse()

    def base_com_state(self) -> BaseComPose:
        """PyBullet's raw base pose, its centre-of-mass frame (cheap: for recording every step)."""
        position, orientation = pb.getBasePositionAndOrientation(self._id, physicsClientId=self._client)
        return BaseComPose(*position, *orientation)

    def base_poses_from_com(self, com: np.ndarray) -> np.ndarray:
        """Root link URDF frame poses ``(N, 7)`` (``x y z qx qy qz qw``) from rows of :meth:`base_com_state`."""
        p_com, q_com = com[:, :3], com[:, 3:]
        R_world_com = quat_matrices(q_com)
        T_com_base = self.body.T_base_inertial.inverse()
        p = p_com + np.einsum("nij,j->ni", R_world_com, T_com_base.translation)
        R = R_world_com @ T_com_base.rotation
        out = np.empty_like(com)
        out[:, :3] = p
        out[:, 3:] = [pin.Quaternion(Ri).coeffs() for Ri in R]
        return out

    def set_base_pose(self, T_world_base: pin.SE3) -> None:
        """Move the root link's URDF frame to ``T_world_base`` (at rest)."""
        position, orientation = pose_of(T_world_base * self.body.T_base_inertial)
        pb.resetBasePositionAndOrientation(self._id, position, orientation, physicsClientId=self._client)
        pb.resetBaseVelocity(self._id, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=self._client)

    def configuration(self) -> np.ndarray:
        """The current state as a Pinocchio configuration ``(nq,)`` (base pose included for a free base)."""
        robot = self.body.robot
        q = robot.q_neutral.copy()
        self.body.joints.set_in_configuration(q, self.joint_state().positions)
        if not self.body.fixed_base:
            q[:7] = pin.SE3ToXYZQUAT(robot.T_world_model.inverse() * self.base_pose())
        return q

    def frame_position(self, frame: str) -> np.ndarray:
        """World position [m] of Pinocchio frame ``frame``, from PyBullet's link state.

        Raises:
            UnknownNameError: the model has no such frame.
        """
        return self._link_point(*self.body.frame_link(self.body.robot.frame_id(frame)))

    def wrist_positions(self) -> dict[str, np.ndarray]:
        """World position [m] of each arm's wrist frame, from PyBullet's link state."""
        return {side: self._link_point(link, offset) for side, (link, offset) in self.body.wrists.items()}

    def _link_point(self, link: int, offset: pin.SE3) -> np.ndarray:
        if link < 0:
            T_world_link = self.base_pose()
        else:
            state = pb.getLinkState(self._id, link, computeForwardKinematics=True, physicsClientId=self._client)
            T_world_link = se3(state[4], state[5])  # the URDF link frame, not the inertial one
        p: np.ndarray = (T_world_link * offset).translation.copy()
        return p

    def self_contacts(self, tolerance: float = 0.0) -> list[SelfContact]:
        """Self-collision contact points after the last step, deeper than ``tolerance`` [m]."""
        out = []
        for cp in pb.getContactPoints(bodyA=self._id, bodyB=self._id, physicsClientId=self._client):
            if -cp[8] > tolerance:
                a, b = sorted((self.body.link_name(int(cp[3])), self.body.link_name(int(cp[4]))))
                out.append(SelfContact(a, b, -float(cp[8])))
        return out

    def __repr__(self) -> str:
        return f"RobotState({self.body.robot.name!r}, client={self._client})"
