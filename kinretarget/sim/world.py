"""A robot in its own PyBullet world, in the kinretarget world frame: the world and the robot's state in it.

:class:`Simulation` owns one physics client (never PyBullet's global default one): gravity, the time
step, the ground, stepping, and the robot's state (reset, joint and base state, frame positions, contacts).
The robot itself, loaded from the URDF written by :func:`kinretarget.sim.model.prepare_urdf` with its names
resolved once and its pairs filtered, is a :class:`~kinretarget.sim.body.RobotBody`. A free-base robot
stands on a ground plane put under its lowest collision shape at the neutral posture, so the world frame
stays where kinretarget puts it.
"""

from __future__ import annotations

import contextlib
import math
import weakref
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
import pybullet as pb

from kinretarget.errors import InvalidInputError, RobotModelError
from kinretarget.robots import Robot
from kinretarget.sim.body import RobotBody, pose_of, quat_matrices, se3
from kinretarget.sim.model import PreparedUrdf, prepare_urdf

if TYPE_CHECKING:
    from kinretarget.collision import SelfCollision
    from kinretarget.specs import Base

__all__ = ["GRAVITY", "Simulation"]

GRAVITY = 9.81
"""Gravitational acceleration [m/s^2] when gravity is on."""

_GROUND_PROBE = 5.0  # [m] the ground is first put this far below the base, then raised to the lowest shape


class Simulation:
    """One robot in one PyBullet physics client, in the kinretarget world frame.

    Use it as a context manager, or call :meth:`close`; the client is also disconnected when the object is
    garbage-collected.

    Attributes:
        robot: the kinretarget robot (its Pinocchio model gives the names, limits and forward kinematics).
        client: the PyBullet physics client id this simulation owns.
        robot_body: the robot loaded in the client (:class:`~kinretarget.sim.body.RobotBody`: its links,
            joints, frames and filtered pairs); ``body``, ``link_names``, ``base_link``, ``joints``,
            ``notes`` and ``excluded_pairs`` are its.
        body: the robot's PyBullet body id.
        base: ``"fixed"`` or ``"free"``.
        time_step: physics step [s].
        gravity: whether gravity acts.
        self_collision: whether self-collision is simulated (and reported).
        joints: the 1-dof joints, matched by name (:class:`JointMap`).
        model: the URDF that was loaded and what had to change in it (:class:`PreparedUrdf`).
        ground_height: height of the ground plane [m] (None: no ground).
        excluded_pairs: link pairs whose self-collision is ignored because they touch at the neutral
            posture (overlapping meshes of the model, not collisions of the motion).
        notes: what a user should know about the model and the pair filtering.
    """

    def __init__(
        self,
        robot: Robot,
        *,
        base: Base | None = None,
        gravity: bool = True,
        time_step: float = 1.0 / 240.0,
        self_collision: bool = False,
        gui: bool = False,
        repair_inertia: bool = False,
        ground: bool | None = None,
        touching_distance: float = 1e-3,
        cache_dir: str | Path | None = None,
    ) -> None:
        """Load ``robot`` into a new PyBullet physics client at its neutral posture.

        Args:
            robot: the robot.
            base: ``"fixed"`` or ``"free"``; default ``robot.spec.base``.
            gravity: gravity on (9.81 m/s^2 along -z) or off.
            time_step: physics step [s], > 0 and at most 0.05.
            self_collision: simulate self-collision: links collide with each other, except parent/child
                links (PyBullet's default), links joined through geometry-less links, the pairs the robot's
                SRDF disables, and pairs closer than ``touching_distance`` at the neutral posture.
            gui: open PyBullet's GUI instead of the headless (DIRECT) engine.
            repair_inertia: give moving links without mass or inertia a tiny one and make inertia tensors
                PyBullet would zero physical (see :func:`~kinretarget.sim.model.prepare_urdf`), instead of
                refusing the model.
            ground: add a ground plane under the robot's lowest collision shape at neutral; default: for a
                free base only.
            touching_distance: pairs closer than this at the neutral posture are excluded [m].
            cache_dir: folder for the rewritten URDF and converted meshes.

        Raises:
            InvalidInputError: a base other than ``"fixed"`` / ``"free"``, or a bad time step or distance.
            RobotModelError: the model cannot be loaded, or has links whose mass properties PyBullet would
                not simulate faithfully (and ``repair_inertia`` is False).
        """
        base = robot.spec.base if base is None else base
        if base not in ("fixed", "free"):
            raise InvalidInputError(f"base must be 'fixed' or 'free', got {base!r}")
        if not (isinstance(time_step, (int, float)) and math.isfinite(time_step) and 0.0 < time_step <= 0.05):
            raise InvalidInputError(f"time_step must be in (0, 0.05] s, got {time_step!r}")
        if not (math.isfinite(touching_distance) and touching_distance >= 0.0):
            raise InvalidInputError(f"touching_distance must be a finite distance >= 0 [m], got {touching_distance}")
        if base == "free" and robot.spec.base != "free":
            raise InvalidInputError(
                f"robot {robot.name!r} was built with a fixed base, so its Pinocchio model cannot follow a free one; "
                "build it with a free base (Robot.from_urdf(..., base='free')) or simulate it with base='fixed'"
            )
        self.robot = robot
        self.base = base
        self.time_step = float(time_step)
        self.gravity = bool(gravity)
        self.self_collision = bool(self_collision)
        self._checker: SelfCollision | None = None
        self.model: PreparedUrdf = prepare_urdf(
            robot.urdf_path,
            list(robot.package_dirs),
            robot_name=robot.name,
            free_base=base == "free",
            repair_inertia=repair_inertia,
            visuals=gui,
            cache_dir=Path(cache_dir) if cache_dir is not None else None,
            turn_y_up=robot.turns_y_up,
        )
        self.client = int(pb.connect(pb.GUI if gui else pb.DIRECT))
        if self.client < 0:
            raise RobotModelError("PyBullet could not open a physics client (only one GUI client per process)")
        self._finalizer = weakref.finalize(self, _disconnect, self.client)
        try:
            self._load(touching_distance, ground)
        except BaseException:
            self.close()
            raise

    # -- loading ----------------------------------------------------------------------------------------
    def _load(self, touching_distance: float, ground: bool | None) -> None:
        c = self.client
        pb.setTimeStep(self.time_step, physicsClientId=c)
        pb.setGravity(0.0, 0.0, -GRAVITY if self.gravity else 0.0, physicsClientId=c)
        self.robot_body = RobotBody(
            c, self.robot, self.model, fixed_base=self.base == "fixed", self_collision=self.self_collision
        )
        self.body = self.robot_body.id
        self.link_names = self.robot_body.link_names
        self.base_link = self.robot_body.base_link
        self.joints = self.robot_body.joints
        self.notes = self.robot_body.notes
        # The default velocity motors (PyBullet's joint friction emulation) would fight every controller;
        # a controller sets its own mode when it binds.
        self.release_motors()
        self.reset()
        if self.self_collision:
            self.robot_body.filter_pairs(touching_distance)
        self.excluded_pairs = self.robot_body.excluded_pairs
        want_ground = self.base == "free" if ground is None else bool(ground)
        self.ground_height: float | None = self._add_ground() if want_ground else None

    def _add_ground(self) -> float | None:
        """A static plane touching the lowest collision shape at the current (neutral) posture; its height [m]."""
        c = self.client
        shape = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        self.ground: int | None = int(
            pb.createMultiBody(0.0, shape, basePosition=[0.0, 0.0, -_GROUND_PROBE], physicsClientId=c)
        )
        points = pb.getClosestPoints(self.body, self.ground, 2.0 * _GROUND_PROBE, physicsClientId=c)
        if not points:
            pb.removeBody(self.ground, physicsClientId=c)
            self.ground = None
            self.notes.append("no ground: the robot has no collision geometry to stand on")
            return None
        height = -_GROUND_PROBE + min(float(cp[8]) for cp in points)
        pb.resetBasePositionAndOrientation(self.ground, [0.0, 0.0, height], [0.0, 0.0, 0.0, 1.0], physicsClientId=c)
        return height

    # -- names ------------------------------------------------------------------------------------------
    def link_name(self, index: int) -> str:
        """The URDF name of PyBullet link ``index`` (-1: the base link)."""
        return self.robot_body.link_name(index)

    def link_index(self, name: str) -> int:
        """The PyBullet index of URDF link ``name`` (-1: the base link).

        Raises:
            UnknownNameError: no such link.
        """
        return self.robot_body.link_index(name)

    # -- state ------------------------------------------------------------------------------------------
    def release_motors(self) -> None:
        """Switch PyBullet's default velocity motors off (zero force), so joints move only by what is applied."""
        idx = self.joints.bullet.tolist()
        pb.setJointMotorControlArray(
            self.body, idx, pb.VELOCITY_CONTROL, forces=[0.0] * len(idx), physicsClientId=self.client
        )

    def reset(self, q: np.ndarray | None = None) -> None:
        """Put the robot at Pinocchio configuration ``q`` ``(nq,)`` at rest (default: the neutral posture).

        The base pose of a free-base robot is taken from ``q`` too; a fixed base stays where it was loaded.

        Raises:
            InvalidInputError: ``q`` has the wrong shape or is not finite.
        """
        q = self.robot.q_neutral if q is None else np.asarray(q, dtype=float)
        if q.shape != (self.robot.model.nq,) or not np.isfinite(q).all():
            raise InvalidInputError(
                f"q must be {self.robot.model.nq} finite numbers (a configuration), got shape {q.shape}"
            )
        values = self.joints.joints_from_configuration(q)
        for j, value in zip(self.joints.bullet.tolist(), values.tolist(), strict=True):
            pb.resetJointState(self.body, j, value, 0.0, physicsClientId=self.client)
        if self.base == "free":
            T_model_root = pin.XYZQUATToSE3(q[:7])
            self.set_base_pose(self.robot.T_world_model * T_model_root)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions [rad] and velocities [rad/s] ``(n,)``, in :attr:`joints` order."""
        states = pb.getJointStates(self.body, self.joints.bullet.tolist(), physicsClientId=self.client)
        arr = np.array([s[:2] for s in states], dtype=float).reshape(-1, 2)
        return arr[:, 0], arr[:, 1]

    def base_pose(self) -> pin.SE3:
        """Pose of the root link's URDF frame in the world (not PyBullet's base centre of mass frame)."""
        position, orientation = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        return se3(position, orientation) * self.robot_body.T_base_inertial.inverse()

    def base_com_state(self) -> tuple[float, ...]:
        """PyBullet's raw base state: its centre-of-mass frame as ``x y z qx qy qz qw`` (cheap: for recording)."""
        position, orientation = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        return (*position, *orientation)

    def base_poses_from_com(self, com: np.ndarray) -> np.ndarray:
        """Root link URDF frame poses ``(N, 7)`` (``x y z qx qy qz qw``) from raw states of :meth:`base_com_state`."""
        p_com, q_com = com[:, :3], com[:, 3:]
        R_world_com = quat_matrices(q_com)
        T_com_base = self.robot_body.T_base_inertial.inverse()
        p = p_com + np.einsum("nij,j->ni", R_world_com, T_com_base.translation)
        R = R_world_com @ T_com_base.rotation
        out = np.empty_like(com)
        out[:, :3] = p
        out[:, 3:] = [pin.Quaternion(Ri).coeffs() for Ri in R]
        return out

    def set_base_pose(self, T_world_base: pin.SE3) -> None:
        """Move the root link's URDF frame to ``T_world_base`` (at rest)."""
        position, orientation = pose_of(T_world_base * self.robot_body.T_base_inertial)
        pb.resetBasePositionAndOrientation(self.body, position, orientation, physicsClientId=self.client)
        pb.resetBaseVelocity(self.body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=self.client)

    def configuration(self) -> np.ndarray:
        """The current state as a Pinocchio configuration ``(nq,)`` (base pose included for a free base)."""
        q = self.robot.q_neutral.copy()
        positions, _ = self.joint_state()
        self.joints.set_in_configuration(q, positions)
        if self.base == "free":
            q[:7] = pin.SE3ToXYZQUAT(self.robot.T_world_model.inverse() * self.base_pose())
        return q

    def frame_position(self, frame: str) -> np.ndarray:
        """World position [m] of Pinocchio frame ``frame``, from PyBullet's link state.

        Raises:
            UnknownNameError: the model has no such frame.
        """
        return self._link_point(*self.robot_body.frame_link(self.robot.frame_id(frame)))

    def wrist_positions(self) -> dict[str, np.ndarray]:
        """World position [m] of each arm's wrist frame, from PyBullet's link state."""
        return {side: self._link_point(link, offset) for side, (link, offset) in self.robot_body.wrists.items()}

    def _link_point(self, link: int, offset: pin.SE3) -> np.ndarray:
        if link < 0:
            T_world_link = self.base_pose()
        else:
            state = pb.getLinkState(self.body, link, computeForwardKinematics=True, physicsClientId=self.client)
            T_world_link = se3(state[4], state[5])  # the URDF link frame, not the inertial one
        p: np.ndarray = (T_world_link * offset).translation.copy()
        return p

    def self_contacts(self, tolerance: float = 0.0) -> list[tuple[str, str, float]]:
        """Self-collision contacts after the last step, deeper than ``tolerance`` [m].

        Returns:
            ``(link_a, link_b, penetration [m])`` per contact point, link names sorted within a pair.
        """
        out = []
        for cp in pb.getContactPoints(bodyA=self.body, bodyB=self.body, physicsClientId=self.client):
            if -cp[8] > tolerance:
                a, b = sorted((self.link_name(int(cp[3])), self.link_name(int(cp[4]))))
                out.append((a, b, -float(cp[8])))
        return out

    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` steps of :attr:`time_step`."""
        for _ in range(n):
            pb.stepSimulation(physicsClientId=self.client)

    def collision_checker(self) -> SelfCollision:
        """The robot's self-collision checker (the pose selector's ``SelfCollision.build``), built on first use
        and kept: :func:`~kinretarget.sim.execute.execute` plans its approach and return moves with it."""
        if self._checker is None:
            from kinretarget.collision import SelfCollision

            self._checker = SelfCollision.build(self.robot)
        return self._checker

    # -- lifetime ---------------------------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        """Whether the physics client is still open."""
        return bool(self._finalizer.alive)

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        self._finalizer()

    def __enter__(self) -> Simulation:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        return (
            f"Simulation({self.robot.name!r}, base={self.base!r}, gravity={self.gravity}, "
            f"time_step={self.time_step:g}, self_collision={self.self_collision}, client={self.client})"
        )


def _disconnect(client: int) -> None:
    with contextlib.suppress(pb.error):  # already gone (the process is shutting down)
        pb.disconnect(physicsClientId=client)
