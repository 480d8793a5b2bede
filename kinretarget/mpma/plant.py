"""The plant the paired models control: joint velocities in, the next joint state (scaled to [0, 1]) out.

Seed 002 §4 controls four arm joints (one shoulder joint and the elbow of each arm) with joint-angle
velocities and scales the joint angles to ``[0, 1]``; here the scale is each joint's position range
(:class:`JointScale`). Two plants share the :class:`Plant` protocol:

- :class:`KinematicPlant`: ``x_{t+1} = clip(x_t + u dt, 0, 1)``, for tests and benchmarks;
- :class:`BulletPlant`: the robot in PyBullet, fixed base, the commanded velocity integrated into a moving set
  point for the controller (:class:`~kinretarget.sim.control.PositionControl` by default: PyBullet's servo
  with the velocity as its target velocity); the state is read back after the ``dt / time_step`` physics
  steps of one time step (60 Hz physics by default). By default (``body="reduced"``) only the plant's joints
  are movable: the others are welded at their neutral values and the welded links merged, without geometry
  (:mod:`kinretarget.mpma.bullet_body`; the same rigid-body dynamics, 4-8 degrees of freedom instead of
  20-32, no hold motors, nothing to collide), solved by PyBullet's exact MLCP solver (``solver="dantzig"``;
  its default iterative solver does not converge on hoap's eight light arm links in 50 iterations).
  ``body="full"`` simulates every joint (:class:`~kinretarget.sim.world.Simulation`), the others held at
  neutral by the controller: about 6 times slower on hoap, 20 on talos.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol, cast, get_args

import numpy as np

from kinretarget.errors import InvalidInputError, UnknownNameError

if TYPE_CHECKING:
    from collections.abc import Callable

    from kinretarget.mpma.bullet_body import ReducedSimulation, Solver
    from kinretarget.robots import Robot
    from kinretarget.sim.control import Controller
    from kinretarget.sim.state import JointState
    from kinretarget.sim.world import Simulation

__all__ = [
    "BODY_KINDS",
    "DEFAULT_SOLVER_ITERATIONS",
    "BodyKind",
    "BulletPlant",
    "JointScale",
    "KinematicPlant",
    "Plant",
    "joint_scale",
]

#: What :class:`BulletPlant` simulates: only the plant's joints (``"reduced"``) or every joint (``"full"``).
BodyKind = Literal["reduced", "full"]
BODY_KINDS: tuple[BodyKind, ...] = get_args(BodyKind)
DEFAULT_SOLVER_ITERATIONS = 50
"""PyBullet's constraint solver iterations per physics step of the reduced body (PyBullet's default)."""


@dataclass(frozen=True)
class JointScale:
    """Named joints and their position ranges: joint angles [rad] <-> scaled states in ``[0, 1]``.

    Attributes:
        robot: the robot's name.
        names: the joints, in state order.
        lower, upper: position limits ``(J,)`` [rad].
    """

    robot: str
    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray

    @property
    def span(self) -> np.ndarray:
        """``upper - lower`` ``(J,)`` [rad]."""
        return self.upper - self.lower

    def scaled(self, q: np.ndarray) -> np.ndarray:
        """Scaled states ``(..., J)`` of joint angles ``(..., J)`` [rad]."""
        return (np.asarray(q, dtype=float) - self.lower) / self.span

    def angles(self, x: np.ndarray) -> np.ndarray:
        """Joint angles ``(..., J)`` [rad] of scaled states ``(..., J)``."""
        return self.lower + np.asarray(x, dtype=float) * self.span


def joint_scale(robot: Robot, names: Sequence[str]) -> JointScale:
    """The scale of ``robot``'s joints ``names`` (1-dof joints with finite position limits).

    Raises:
        UnknownNameError: a name that is not such a joint of the robot (the message lists the valid ones).
        InvalidInputError: no names, or a name given twice.
    """
    model = robot.model
    valid = [
        str(model.names[j])
        for j in range(1, model.njoints)
        if model.joints[j].nq == 1
        and np.isfinite(model.lowerPositionLimit[model.joints[j].idx_q])
        and np.isfinite(model.upperPositionLimit[model.joints[j].idx_q])
        and model.upperPositionLimit[model.joints[j].idx_q] > model.lowerPositionLimit[model.joints[j].idx_q]
    ]
    names = tuple(str(n) for n in names)
    if not names or len(set(names)) != len(names):
        raise InvalidInputError(f"the plant's joints must be distinct names, at least one; got {list(names)}")
    for n in names:
        if n not in valid:
            raise UnknownNameError("joint", n, valid, hint=f"robot {robot.name!r}: a bounded 1-dof joint")
    idx = [model.joints[model.getJointId(n)].idx_q for n in names]
    return JointScale(robot.name, names, model.lowerPositionLimit[idx].copy(), model.upperPositionLimit[idx].copy())


class Plant(Protocol):
    """What the architecture controls (see the module docstring)."""

    @property
    def n_joints(self) -> int:
        """``J``: the state's size."""
        ...

    @property
    def dt(self) -> float:
        """One time step [s]."""
        ...

    def reset(self, x: np.ndarray) -> np.ndarray:
        """Put the plant at scaled state ``x`` ``(J,)`` at rest; returns the state it is in."""
        ...

    def step(self, u: np.ndarray) -> np.ndarray:
        """Apply the joint velocities ``u`` ``(J,)`` [scaled units/s] for one time step; the next state."""
        ...

    def close(self) -> None:
        """Release what the plant holds (a physics client)."""
        ...


def _check_state(x: np.ndarray, n: int, what: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != (n,) or not np.isfinite(x).all():
        raise InvalidInputError(f"{what} must be {n} finite numbers, got shape {x.shape}")
    return x


class KinematicPlant:
    """``x_{t+1} = clip(x_t + u dt, 0, 1)``: perfect velocity tracking inside the joint limits."""

    def __init__(self, n_joints: int, dt: float) -> None:
        if n_joints < 1 or not dt > 0.0:
            raise InvalidInputError(f"a kinematic plant needs n_joints >= 1 and dt > 0 [s], got {n_joints}, {dt}")
        self._n = int(n_joints)
        self._dt = float(dt)
        self._x = np.zeros(self._n)

    @property
    def n_joints(self) -> int:
        return self._n

    @property
    def dt(self) -> float:
        return self._dt

    def reset(self, x: np.ndarray) -> np.ndarray:
        self._x = np.clip(_check_state(x, self._n, "the state"), 0.0, 1.0)
        return self._x.copy()

    def step(self, u: np.ndarray) -> np.ndarray:
        self._x = np.minimum(np.maximum(self._x + self._dt * u, 0.0), 1.0)  # np.clip costs 3 times more
        return self._x

    def close(self) -> None:
        """Nothing to release."""


class BulletPlant:
    """The robot's named joints in PyBullet, commanded by joint velocities (see the module docstring).

    Attributes:
        scale: the joints and their ranges.
        sim: the simulation: a :class:`~kinretarget.mpma.bullet_body.ReducedSimulation` (``body="reduced"``,
            the default) or a :class:`~kinretarget.sim.world.Simulation` (``body="full"``); fixed base, no
            self-collision either way (the dance is not checked for it).
    """

    def __init__(
        self,
        robot: Robot,
        joints: Sequence[str],
        dt: float,
        *,
        time_step: float = 1.0 / 60.0,
        gravity: bool = True,
        controller: Controller | None = None,
        body: BodyKind = "reduced",
        solver: Solver = "dantzig",
        solver_iterations: int = DEFAULT_SOLVER_ITERATIONS,
    ) -> None:
        """Load the robot and bind the controller.

        Args:
            robot: the robot.
            joints: the plant's joints, in state order (bounded 1-dof joints).
            dt: one time step [s] (rounded to a whole number of physics steps).
            time_step: the physics step [s], in ``(0, 0.05]``.
            gravity: gravity on (9.81 m/s^2 along -z) or off.
            controller: the joints' controller (default ``PositionControl()``: PyBullet's servo).
            body: ``"reduced"``: only the plant's joints movable, the others welded at neutral, no geometry
                (:mod:`kinretarget.mpma.bullet_body`); ``"full"``: every joint simulated, the others held at
                neutral by the controller (5-20 times slower).
            solver: PyBullet's constraint solver (``"reduced"`` only; the full body keeps PyBullet's
                default, ``"si"``): ``"dantzig"``, exact, or ``"si"``, iterative (see
                :data:`~kinretarget.mpma.bullet_body.Solver`).
            solver_iterations: the iterations of ``"si"`` per physics step (``"reduced"`` only; the full
                body keeps PyBullet's 50).

        Raises:
            UnknownNameError: a joint that is not a bounded 1-dof joint of the robot, an unknown ``body`` or
                ``solver``.
            InvalidInputError: no joints or a repeated one, a bad time step or iteration count.
            RobotModelError: PyBullet cannot load the robot.
        """
        from kinretarget.options import choice
        from kinretarget.sim.control import PositionControl

        self.scale = joint_scale(robot, joints)
        self.body: BodyKind = choice("body kind", body, BODY_KINDS)
        if not (np.isfinite(time_step) and 0.0 < time_step <= 0.05 and np.isfinite(dt) and dt > 0.0):
            raise InvalidInputError(f"time_step must be in (0, 0.05] s and dt > 0 [s], got {time_step!r}, {dt!r}")
        self._substeps = max(1, round(dt / time_step))
        self._dt = self._substeps * time_step
        self.sim, self._joint_state, self._put = self._load(robot, time_step, gravity, (solver, solver_iterations))
        try:
            joint_map = self.sim.body.joints
            self._columns = np.array([joint_map.position(n) for n in self.scale.names])
            self._hold = joint_map.joints_from_configuration(robot.q_neutral)
            mode = controller if controller is not None else PositionControl()
            # the reduced simulation offers what a controller reads of a simulation (see bullet_body)
            self._bound = mode.bind(cast("Simulation", self.sim))
        except BaseException:
            self.sim.close()
            raise
        self._read_every_step = not isinstance(mode, PositionControl)
        self._ramp = time_step * np.arange(1, self._substeps + 1)[:, None]  # [s] into the time step, a column
        self._q_set = self._hold.copy()  # the set point of every simulated joint [rad]
        self._lower = np.full_like(self._hold, -np.inf)
        self._upper = np.full_like(self._hold, np.inf)
        self._lower[self._columns], self._upper[self._columns] = self.scale.lower, self.scale.upper

    def _load(
        self, robot: Robot, time_step: float, gravity: bool, solver: tuple[Solver, int]
    ) -> tuple[Simulation | ReducedSimulation, Callable[[], JointState], Callable[[np.ndarray], None]]:
        """The simulation, how its joint state is read, and how its joints are put at values at rest."""
        if self.body == "reduced":
            from kinretarget.mpma.bullet_body import ReducedSimulation

            reduced = ReducedSimulation(
                robot,
                self.scale.names,
                time_step=time_step,
                gravity=gravity,
                solver=solver[0],
                solver_iterations=solver[1],
            )
            return reduced, reduced.body.joint_state, reduced.body.reset
        from kinretarget.sim.world import Simulation

        sim = Simulation(robot, base="fixed", gravity=gravity, time_step=time_step)

        def put(values: np.ndarray) -> None:
            q = robot.q_neutral.copy()
            sim.body.joints.set_in_configuration(q, values)
            sim.reset(q)

        return sim, sim.state.joint_state, put

    @property
    def n_joints(self) -> int:
        return len(self.scale.names)

    @property
    def dt(self) -> float:
        """One time step [s]: a whole number of physics steps, the nearest to the ``dt`` asked for."""
        return self._dt

    def reset(self, x: np.ndarray) -> np.ndarray:
        x = np.clip(_check_state(x, self.n_joints, "the state"), 0.0, 1.0)
        values = self._hold.copy()
        values[self._columns] = self.scale.angles(x)
        self._put(values)
        self._q_set = values
        return self.state()

    def state(self) -> np.ndarray:
        """The named joints' scaled state ``(J,)`` now."""
        return np.asarray(self.scale.scaled(self._joint_state().positions[self._columns]))

    def step(self, u: np.ndarray) -> np.ndarray:
        lower, upper = self._lower, self._upper
        v_cmd = np.zeros_like(self._hold)
        v_cmd[self._columns] = np.asarray(u, dtype=float) * self.scale.span  # [rad/s]
        # the set point of each physics step at once: a constant velocity clipped at the limits (in range at
        # the start) is the set point integrated and clipped step by step
        q_sets = np.minimum(np.maximum(self._q_set + self._ramp * v_cmd, lower), upper)
        v_sets = np.where((q_sets <= lower) | (q_sets >= upper), 0.0, v_cmd)
        for k in range(self._substeps):
            # PyBullet's servo does not read the state it is given: the set point stands in for it
            q, v = self._joint_state() if self._read_every_step else (q_sets[k], v_sets[k])
            self._bound.apply(q_sets[k], v_sets[k], q, v)
            self.sim.step()
        self._q_set = q_sets[-1]
        return self.state()

    def close(self) -> None:
        self.sim.close()
