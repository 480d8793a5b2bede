"""The plant the paired models control: joint velocities in, the next joint state (scaled to [0, 1]) out.

Seed 002 §4 controls four arm joints (one shoulder joint and the elbow of each arm) with joint-angle
velocities and scales the joint angles to ``[0, 1]``; here the scale is each joint's position range
(:class:`JointScale`). Two plants share the :class:`Plant` protocol:

- :class:`KinematicPlant`: ``x_{t+1} = clip(x_t + u dt, 0, 1)``, for tests and benchmarks;
- :class:`BulletPlant`: the robot in PyBullet (:class:`~kinretarget.sim.world.Simulation`, fixed base),
  the commanded velocity integrated into a moving set point for the simulation's controller
  (:class:`~kinretarget.sim.control.PositionControl` by default: PyBullet's servo with the velocity as
  its target velocity), the other joints held at their neutral values; the state is read back after the
  ``dt / time_step`` physics steps of one time step (60 Hz physics by default: a physics step of hoap
  costs about 0.3 ms here whatever its length, and the servo tracks the four joints at 60 Hz as well).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from kinretarget.errors import InvalidInputError, UnknownNameError

if TYPE_CHECKING:
    from kinretarget.robots import Robot
    from kinretarget.sim.control import Controller

__all__ = ["BulletPlant", "JointScale", "KinematicPlant", "Plant", "joint_scale"]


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
        sim: the simulation (fixed base, no self-collision: the four-joint dance is not checked for it).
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
    ) -> None:
        from kinretarget.sim.control import PositionControl
        from kinretarget.sim.world import Simulation

        self.scale = joint_scale(robot, joints)
        self._substeps = max(1, round(dt / time_step))
        self._dt = self._substeps * time_step
        self.sim = Simulation(robot, base="fixed", gravity=gravity, time_step=time_step)
        try:
            joint_map = self.sim.body.joints
            # PyBullet's servo does not read the state it is given: read it once a time step, not every physics step
            self._columns = np.array([joint_map.position(n) for n in self.scale.names])
            self._hold = joint_map.joints_from_configuration(robot.q_neutral)
            mode = controller if controller is not None else PositionControl()
            self._bound = mode.bind(self.sim)
        except BaseException:
            self.sim.close()
            raise
        self._read_every_step = not isinstance(mode, PositionControl)
        self._q_set = self._hold.copy()  # the set point of every joint [rad]

    @property
    def n_joints(self) -> int:
        return len(self.scale.names)

    @property
    def dt(self) -> float:
        """One time step [s]: a whole number of physics steps, the nearest to the ``dt`` asked for."""
        return self._dt

    def reset(self, x: np.ndarray) -> np.ndarray:
        x = np.clip(_check_state(x, self.n_joints, "the state"), 0.0, 1.0)
        q = self.sim.robot.q_neutral.copy()
        values = self._hold.copy()
        values[self._columns] = self.scale.angles(x)
        self.sim.body.joints.set_in_configuration(q, values)
        self.sim.reset(q)
        self._q_set = values
        return self.state()

    def state(self) -> np.ndarray:
        """The named joints' scaled state ``(J,)`` now."""
        positions = self.sim.state.joint_state().positions
        return np.asarray(self.scale.scaled(positions[self._columns]))

    def step(self, u: np.ndarray) -> np.ndarray:
        h = self.sim.time_step
        v_cmd = np.zeros_like(self._hold)
        v_cmd[self._columns] = np.asarray(u, dtype=float) * self.scale.span  # [rad/s]
        lower = np.full_like(self._hold, -np.inf)
        upper = np.full_like(self._hold, np.inf)
        lower[self._columns], upper[self._columns] = self.scale.lower, self.scale.upper
        q, v = self.sim.state.joint_state()
        for _ in range(self._substeps):
            self._q_set = np.clip(self._q_set + h * v_cmd, lower, upper)
            v_set = np.where((self._q_set <= lower) | (self._q_set >= upper), 0.0, v_cmd)
            if self._read_every_step:
                q, v = self.sim.state.joint_state()
            self._bound.apply(self._q_set, v_set, q, v)
            self.sim.step()
        return self.state()

    def close(self) -> None:
        self.sim.close()
