"""A robot in its own PyBullet world, in the kinretarget world frame.

:class:`Simulation` is the world: one physics client (never PyBullet's global default one), gravity, the
time step, the ground, stepping and the client's lifetime. The robot in it, loaded from the URDF written
by :func:`kinretarget.sim.model.prepare_urdf` with its names resolved once and its pairs filtered, is
``sim.body`` (:class:`~kinretarget.sim.body.RobotBody`); the state it is in (joint and base state, frame
positions, contacts), read and written, is ``sim.state`` (:class:`~kinretarget.sim.state.RobotState`). A
free-base robot stands on a ground plane put under its lowest collision shape at the neutral posture, so
the world frame stays where kinretarget puts it; or at a given height (``ground_height``, 0 for a
whole-body trajectory, whose soles are on ``z = 0``), with a given friction (``ground_friction``), both
changeable later (:meth:`Simulation.set_ground`). :meth:`Simulation.clear_contacts` drops the contacts
PyBullet keeps from the last step, so that a run does not start from the forces of the one before.
"""

from __future__ import annotations

import contextlib
import math
import weakref
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING

import numpy as np
import pybullet as pb

from kinretarget.errors import InvalidInputError, RobotModelError
from kinretarget.robots import Robot
from kinretarget.sim.body import RobotBody
from kinretarget.sim.model import PreparedUrdf, prepare_urdf
from kinretarget.sim.state import RobotState

if TYPE_CHECKING:
    from kinretarget.collision import SelfCollision
    from kinretarget.options import Base

__all__ = ["GRAVITY", "Simulation"]

GRAVITY = 9.81
"""Gravitational acceleration [m/s^2] when gravity is on."""

_GROUND_PROBE = 5.0  # [m] the ground is first put this far below the base, then raised to the lowest shape
_CLEARING_HEIGHT = 1e4  # [m] where clear_contacts() lifts the robot: far from every body of the world


def _checked_base(robot: Robot, base: Base | None) -> Base:
    """``base``, default the robot's, once checked: ``"fixed"``, or ``"free"`` for a free-base model."""
    base = robot.spec.base if base is None else base
    if base not in ("fixed", "free"):
        raise InvalidInputError(f"base must be 'fixed' or 'free', got {base!r}")
    if base == "free" and robot.spec.base != "free":
        raise InvalidInputError(
            f"robot {robot.name!r} was built with a fixed base, so its Pinocchio model cannot follow a free one; "
            "build it with a free base (Robot.from_urdf(..., base='free')) or simulate it with base='fixed'"
        )
    return base


def _check_steps(time_step: float, touching_distance: float) -> None:
    """Refuse a time step [s] outside ``(0, 0.05]``, a touching distance [m] that is not finite and >= 0."""
    if not (isinstance(time_step, (int, float)) and math.isfinite(time_step) and 0.0 < time_step <= 0.05):
        raise InvalidInputError(f"time_step must be in (0, 0.05] s, got {time_step!r}")
    if not (math.isfinite(touching_distance) and touching_distance >= 0.0):
        raise InvalidInputError(f"touching_distance must be a finite distance >= 0 [m], got {touching_distance}")


def _check_ground(height: float | None, friction: float | None, ground: bool | None = True) -> None:
    """Refuse a ground height [m] that is not finite, a friction coefficient that is not finite and >= 0, and
    either with no ground (``ground`` False)."""
    if height is not None and not (isinstance(height, (int, float)) and math.isfinite(height)):
        raise InvalidInputError(f"ground_height must be a finite height [m], got {height!r}")
    if friction is not None and not (isinstance(friction, (int, float)) and math.isfinite(friction) and friction >= 0):
        raise InvalidInputError(f"ground_friction must be a finite coefficient >= 0, got {friction!r}")
    if ground is False and (height is not None or friction is not None):
        raise InvalidInputError("ground_height and ground_friction need a ground; leave ground=None or set it True")


class Simulation:
    """One robot in one PyBullet physics client, in the kinretarget world frame.

    Use it as a context manager, or call :meth:`close`; the client is also disconnected when the object is
    garbage-collected.

    Attributes:
        robot: the kinretarget robot (its Pinocchio model gives the names, limits and forward kinematics).
        client: the PyBullet physics client id this simulation owns.
        body: the robot loaded in the client (:class:`~kinretarget.sim.body.RobotBody`): its PyBullet id
            (``body.id``), links, joints matched by name (``body.joints``, a
            :class:`~kinretarget.sim.body.JointMap`), frames, and the link pairs whose self-collision is
            ignored because they touch at the neutral posture (``body.excluded_pairs``).
        state: the robot's state in the client, read and written (:class:`~kinretarget.sim.state.RobotState`).
        base: ``"fixed"`` or ``"free"``.
        time_step: physics step [s].
        gravity: whether gravity acts.
        self_collision: whether self-collision is simulated (and reported).
        model: the URDF that was loaded and what had to change in it (:class:`PreparedUrdf`).
        ground: the ground plane's PyBullet body id (None: no ground).
        ground_height: height of the ground plane [m] (None: no ground).
        ground_friction: the ground plane's friction coefficient (None: no ground); see :meth:`set_ground`.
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
        ground_height: float | None = None,
        ground_friction: float | None = None,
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
            repair_inertia: give moving links without mass or inertia a hundredth of the link they carry and
                make inertia tensors PyBullet would zero physical (see :func:`~kinretarget.sim.model.prepare_urdf`),
                instead of refusing the model.
            ground: add a ground plane; default: for a free base, or when ``ground_height`` is given.
            ground_height: the ground plane's height [m]; default: touching the robot's lowest collision shape
                at the neutral posture.
            ground_friction: the ground plane's lateral friction coefficient (see :meth:`set_ground`); default
                PyBullet's, 0.5.
            touching_distance: pairs closer than this at the neutral posture are excluded [m].
            cache_dir: folder for the rewritten URDF and converted meshes.

        Raises:
            InvalidInputError: a base other than ``"fixed"`` / ``"free"``, a bad time step, distance, ground
                height or friction, or a ground height or friction with ``ground=False``.
            RobotModelError: the model cannot be loaded, or has links whose mass properties PyBullet would
                not simulate faithfully (and ``repair_inertia`` is False).
        """
        base = _checked_base(robot, base)
        _check_steps(time_step, touching_distance)
        _check_ground(ground_height, ground_friction, ground)
        self.robot = robot
        self.base = base
        self.time_step = float(time_step)
        self.gravity = bool(gravity)
        self.self_collision = bool(self_collision)
        self._checker: SelfCollision | None = None
        self._notes: list[str] = []  # the world's; the body keeps its own
        self.ground: int | None = None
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
            self._load(touching_distance, ground, ground_height, ground_friction)
        except BaseException:
            self.close()
            raise

    # -- loading ----------------------------------------------------------------------------------------
    def _load(
        self, touching_distance: float, ground: bool | None, ground_height: float | None, ground_friction: float | None
    ) -> None:
        c = self.client
        pb.setTimeStep(self.time_step, physicsClientId=c)
        pb.setGravity(0.0, 0.0, -GRAVITY if self.gravity else 0.0, physicsClientId=c)
        self.body = RobotBody(
            c, self.robot, self.model, fixed_base=self.base == "fixed", self_collision=self.self_collision
        )
        self.state = RobotState(self.body)
        # The default velocity motors (PyBullet's joint friction emulation) would fight every controller;
        # a controller sets its own mode when it binds.
        self.body.release_motors()
        self.state.reset()
        if self.self_collision:
            self.body.filter_pairs(touching_distance)
        want_ground = (self.base == "free" or ground_height is not None) if ground is None else bool(ground)
        self.ground_height: float | None = None
        if want_ground and ground_height is not None:
            self.set_ground(ground_height)
        elif want_ground:
            self.ground_height = self._add_ground()
        if ground_friction is not None and self.ground is not None:
            self.set_ground(friction=ground_friction)

    def _add_ground(self) -> float | None:
        """A static plane touching the lowest collision shape at the current (neutral) posture; its height [m]."""
        c = self.client
        shape = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        self.ground = int(pb.createMultiBody(0.0, shape, basePosition=[0.0, 0.0, -_GROUND_PROBE], physicsClientId=c))
        points = pb.getClosestPoints(self.body.id, self.ground, 2.0 * _GROUND_PROBE, physicsClientId=c)
        if not points:
            pb.removeBody(self.ground, physicsClientId=c)
            self.ground = None
            self._notes.append("no ground: the robot has no collision geometry to stand on")
            return None
        height = -_GROUND_PROBE + min(float(cp[8]) for cp in points)
        pb.resetBasePositionAndOrientation(self.ground, [0.0, 0.0, height], [0.0, 0.0, 0.0, 1.0], physicsClientId=c)
        return height

    # -- the world --------------------------------------------------------------------------------------
    def reset(self, q: np.ndarray | None = None) -> None:
        """Put the robot at Pinocchio configuration ``q`` ``(nq,)`` at rest (default: neutral): ``state.reset(q)``.

        The one state method kept on the world: putting the simulation back is what callers do between runs.

        Raises:
            InvalidInputError: ``q`` has the wrong shape or is not finite.
        """
        self.state.reset(q)

    @property
    def notes(self) -> tuple[str, ...]:
        """What a user should know about this simulation: the model and its pairs (the body's), the ground."""
        return (*self.body.notes, *self._notes)

    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` steps of :attr:`time_step`."""
        for _ in range(n):
            pb.stepSimulation(physicsClientId=self.client)

    def set_ground(self, height: float | None = None, *, friction: float | None = None) -> None:
        """Put the ground plane at ``height`` [m] (made if there is none), give it the friction ``friction``.

        PyBullet's friction between two bodies is the product of their coefficients: each link's is 0.5 unless
        its URDF ``<contact>`` says otherwise (:meth:`~kinretarget.sim.body.RobotBody.set_friction` changes
        it), so a ground of friction 1 leaves the Coulomb coefficient to the links. Moving the ground drops
        the robot's cached contacts (:meth:`clear_contacts`); the robot does not move.

        Args:
            height: the plane's height [m]; None: where it is.
            friction: its lateral friction coefficient (>= 0); None: unchanged.

        Raises:
            InvalidInputError: a height or friction that is not finite (or a negative friction), or no
                height while there is no ground.
        """
        _check_ground(height, friction)
        c = self.client
        if self.ground is None:
            if height is None:
                raise InvalidInputError("this simulation has no ground: give its height, set_ground(height=...)")
            shape = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
            self.ground = int(pb.createMultiBody(0.0, shape, basePosition=[0.0, 0.0, height], physicsClientId=c))
        if height is not None:
            pb.resetBasePositionAndOrientation(self.ground, [0.0, 0.0, height], [0.0, 0.0, 0.0, 1.0], physicsClientId=c)
            self.ground_height = float(height)
            self.clear_contacts()
        if friction is not None:
            pb.changeDynamics(self.ground, -1, lateralFriction=float(friction), physicsClientId=c)

    @property
    def ground_friction(self) -> float | None:
        """The ground plane's lateral friction coefficient (None: no ground)."""
        if self.ground is None:
            return None
        return float(pb.getDynamicsInfo(self.ground, -1, physicsClientId=self.client)[1])

    def clear_contacts(self) -> None:
        """Drop the contact points PyBullet keeps between the robot and the other bodies (the ground).

        PyBullet keeps the contacts of the last collision detection and starts the next step's solver from
        their forces (warm starting), so a run started where another ended would begin with that run's
        ground forces. The robot is lifted far away for one collision detection and put back, with its
        state unchanged. Its self-contacts move with it and stay.
        """
        c, body = self.client, self.body.id
        position, orientation = pb.getBasePositionAndOrientation(body, physicsClientId=c)
        linear, angular = pb.getBaseVelocity(body, physicsClientId=c)
        pb.resetBasePositionAndOrientation(body, [0.0, 0.0, _CLEARING_HEIGHT], orientation, physicsClientId=c)
        pb.performCollisionDetection(physicsClientId=c)
        pb.resetBasePositionAndOrientation(body, position, orientation, physicsClientId=c)
        pb.resetBaseVelocity(body, linear, angular, physicsClientId=c)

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
