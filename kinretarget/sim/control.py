"""Joint control modes: PyBullet's position servo, and the spring-damper torque law of seed 004 (eq. 2.1).

A mode is a small frozen description (:class:`PositionControl`, :class:`SpringDamperControl`); binding it
to a :class:`~kinretarget.sim.world.Simulation` resolves joint names and limits into arrays once and
returns a :class:`BoundController` whose :meth:`~BoundController.apply` is all the control loop calls.

Every joint of the robot is controlled: joints a trajectory does not move are held at their target
(their neutral value) by the same law.

Where a mode arrives by name (the command line's ``--mode``), it is a :data:`ControlMode`, and
:func:`controller_for` is where the name is checked and turned into a controller.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol, get_args

import numpy as np
import pinocchio as pin
import pybullet as pb

from kinretarget.errors import InvalidInputError
from kinretarget.options import choice

if TYPE_CHECKING:
    from kinretarget.sim.world import Simulation

__all__ = [
    "CONTROL_MODES",
    "PD_FREQUENCY",
    "BoundController",
    "ControlMode",
    "Controller",
    "PositionControl",
    "SpringDamperControl",
    "controller_for",
    "stability_index",
]

#: A control mode by name: PyBullet's position servo (``"position"``, :class:`PositionControl`), or
#: spring-damper joints (``"pd"``, :class:`SpringDamperControl` at :data:`PD_FREQUENCY`).
ControlMode = Literal["position", "pd"]
CONTROL_MODES: tuple[ControlMode, ...] = get_args(ControlMode)
PD_FREQUENCY = 6.0
"""[Hz] the natural frequency of the joints of the ``"pd"`` mode (:meth:`SpringDamperControl.from_frequency`)."""

Gains = float | Mapping[str, float]
"""One value for every joint, or values by joint name (joints not named take ``default``)."""

_STABILITY_LIMIT = 4.0  # semi-implicit Euler on m x'' = -k x - c x' diverges at k h^2/m + 2 c h/m >= 4


class BoundController(Protocol):
    """A control mode bound to one simulation: it writes the joint commands for the next physics step."""

    def apply(self, q_desired: np.ndarray, v_desired: np.ndarray, q: np.ndarray, v: np.ndarray) -> None:
        """Command the joints towards ``q_desired`` [rad] / ``v_desired`` [rad/s] from state ``q``, ``v`` ``(n,)``."""

    def describe(self) -> dict[str, object]:
        """The mode and its parameters, for reports."""


class Controller(Protocol):
    """A control mode that can be bound to a simulation."""

    def bind(self, sim: Simulation) -> BoundController:
        """Resolve the mode's parameters against ``sim``'s joints and set PyBullet's motors up for it."""


def _per_joint(value: Gains, names: tuple[str, ...], what: str, unit: str) -> np.ndarray:
    """Gains ``(n,)`` from one number or a mapping by joint name; finite and >= 0."""
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(names))
        if unknown:
            from kinretarget.errors import UnknownNameError

            raise UnknownNameError("joint", unknown[0], names, hint=f"{what} names joints the robot lacks: {unknown}")
        missing = [n for n in names if n not in value]
        if missing:
            raise InvalidInputError(
                f"{what}: a mapping must give every joint a value [{unit}]; missing: {', '.join(missing[:10])}"
                + (f" and {len(missing) - 10} more" if len(missing) > 10 else "")
            )
        out = np.array([float(value[n]) for n in names])
    else:
        out = np.full(len(names), float(value))
    if not (np.isfinite(out).all() and (out >= 0.0).all()):
        raise InvalidInputError(f"{what} must be finite and >= 0 [{unit}], got {value!r}")
    return out


def _joint_inverse_inertia(sim: Simulation) -> np.ndarray:
    """The inverse joint-space inertia ``(n, n)`` [1/(kg m^2)] the controlled joints see at the neutral posture.

    For a free base the base moves with the joints (``M^-1`` restricted to them); for a fixed base it does
    not (the inverse of ``M`` restricted to them). Either way the lightest motion is the one that limits the
    gains of an explicit controller.
    """
    model = sim.robot.model
    data = model.createData()
    M = pin.crba(model, data, sim.robot.q_neutral)
    M = np.triu(M) + np.triu(M, 1).T
    v = sim.body.joints.v_index
    if sim.base == "free":
        inverse: np.ndarray = np.linalg.inv(M)[np.ix_(v, v)]
    else:
        inverse = np.linalg.inv(M[np.ix_(v, v)])
    return inverse


def stability_index(sim: Simulation, stiffness: np.ndarray, damping: np.ndarray) -> float:
    """``h^2 λmax(M^-1 Kp) + 2 h λmax(M^-1 Kd)`` at the neutral posture; an explicit PD diverges near 4.

    Args:
        sim: the simulation (its time step ``h`` [s] and joints).
        stiffness: ``Kp`` per joint ``(n,)`` [N m/rad].
        damping: ``Kd`` per joint ``(n,)`` [N m s/rad].
    """
    Minv = _joint_inverse_inertia(sim)
    h = sim.time_step

    def lam(K: np.ndarray) -> float:
        s = np.sqrt(K)
        return float(np.linalg.eigvalsh(s[:, None] * Minv * s[None, :]).max()) if K.size else 0.0

    return h * h * lam(stiffness) + 2.0 * h * lam(damping)


@dataclass(frozen=True)
class PositionControl:
    """PyBullet's position servo (``POSITION_CONTROL``) with the URDF's effort and velocity limits.

    PyBullet solves each joint's servo as a velocity constraint aiming at
    ``position_gain (q_d - q) / h + velocity_gain (v_d - v)``, clamped to the velocity limit, with at most
    the effort limit as force. The trajectory's velocity is passed as ``v_d``.

    A joint whose URDF gives no effort limit (0, negative or not finite: romeo's fingers) takes the limit
    of its nearest ancestor joint that has one (a joint carries no more than the joint that carries it),
    and one without a velocity limit :data:`~kinretarget.robots.DEFAULT_VELOCITY_LIMIT`, as the
    retiming assumes; the bound controller's ``describe()`` lists them (``assumed_limits``).

    Attributes:
        position_gain: PyBullet's ``positionGain`` (dimensionless, in (0, 1]; 1 closes the error in one step).
        velocity_gain: PyBullet's ``velocityGain`` (dimensionless, >= 0).
        effort_scale: multiplies the URDF effort limits used as maximum forces (> 0).
        assume_missing: take the limits above for joints without them; ``False``: refuse such a robot.
    """

    position_gain: float = 0.2
    velocity_gain: float = 1.0
    effort_scale: float = 1.0
    assume_missing: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.position_gain) and 0.0 < self.position_gain <= 1.0):
            raise InvalidInputError(f"position_gain must be in (0, 1], got {self.position_gain}")
        if not (math.isfinite(self.velocity_gain) and self.velocity_gain >= 0.0):
            raise InvalidInputError(f"velocity_gain must be finite and >= 0, got {self.velocity_gain}")
        if not (math.isfinite(self.effort_scale) and self.effort_scale > 0.0):
            raise InvalidInputError(f"effort_scale must be finite and > 0, got {self.effort_scale}")

    def bind(self, sim: Simulation) -> _BoundPosition:
        """Set every joint's servo limits and return the bound controller.

        Raises:
            InvalidInputError: ``assume_missing`` is off and a joint has no positive effort or velocity limit
                in the URDF, or no ancestor of a joint without an effort limit has one.
        """
        j = sim.body.joints
        effort, velocity, assumed = _servo_limits(sim)
        if assumed and not self.assume_missing:
            raise InvalidInputError(
                f"robot {sim.robot.name!r}: position control needs a positive effort and velocity <limit> on every "
                f"joint; missing on {', '.join(assumed)}. Add them to the URDF, use PositionControl("
                "assume_missing=True) or SpringDamperControl"
            )
        forces = effort * self.effort_scale
        # The velocity clamp is kept by PyBullet's motor between commands: set it once, here, because the
        # array call that runs every step cannot pass it.
        for index, force, vmax in zip(j.bullet.tolist(), forces.tolist(), velocity.tolist(), strict=True):
            pb.setJointMotorControl2(
                sim.body.id, index, pb.POSITION_CONTROL, force=force, maxVelocity=vmax, physicsClientId=sim.client
            )
        return _BoundPosition(self, sim.body.id, sim.client, j.bullet.tolist(), forces.tolist(), assumed)


def _servo_limits(sim: Simulation) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """Effort [N m] and velocity [rad/s] limits per joint of ``sim.body.joints``, the missing ones assumed (see
    :class:`PositionControl`), and the names of the joints that had a limit missing."""
    j = sim.body.joints
    model = sim.robot.model
    effort = j.effort.copy()
    usable_v = np.isfinite(j.velocity) & (j.velocity > 0.0)
    velocity = sim.robot.velocity_limits(j.names)  # the URDF's, or DEFAULT_VELOCITY_LIMIT where it has none
    missing = ~(np.isfinite(effort) & (effort > 0.0))
    for k in np.flatnonzero(missing).tolist():
        jid = model.parents[model.getJointId(j.names[k])]
        while jid > 0:
            e = float(model.effortLimit[model.joints[jid].idx_v]) if model.joints[jid].nv == 1 else 0.0
            if math.isfinite(e) and e > 0.0:
                effort[k] = e
                break
            jid = model.parents[jid]
        else:
            raise InvalidInputError(
                f"robot {sim.robot.name!r}: joint {j.names[k]!r} has no effort <limit> in the URDF and no joint "
                "between it and the base has one to assume; add the limits to the URDF or use SpringDamperControl"
            )
    assumed = tuple(n for n, m, v in zip(j.names, missing, usable_v, strict=True) if m or not v)
    return effort, velocity, assumed


class _BoundPosition:
    def __init__(
        self,
        mode: PositionControl,
        body: int,
        client: int,
        indices: list[int],
        forces: list[float],
        assumed: tuple[str, ...],
    ) -> None:
        self._mode = mode
        self._assumed = assumed
        self._body = body
        self._client = client
        self._indices = indices
        self._forces = forces
        self._kp = [mode.position_gain] * len(indices)
        self._kd = [mode.velocity_gain] * len(indices)

    def apply(self, q_desired: np.ndarray, v_desired: np.ndarray, q: np.ndarray, v: np.ndarray) -> None:
        pb.setJointMotorControlArray(
            self._body,
            self._indices,
            pb.POSITION_CONTROL,
            targetPositions=q_desired.tolist(),
            targetVelocities=v_desired.tolist(),
            forces=self._forces,
            positionGains=self._kp,
            velocityGains=self._kd,
            physicsClientId=self._client,
        )

    def describe(self) -> dict[str, object]:
        return {
            "mode": "position",
            "position_gain": self._mode.position_gain,
            "velocity_gain": self._mode.velocity_gain,
            "effort_scale": self._mode.effort_scale,
            "assumed_limits": list(self._assumed),
        }


@dataclass(frozen=True)
class SpringDamperControl:
    """Spring-damper joints (004 eq. 2.1): ``τ = Kp (q_d − q) − Kd q̇``, clipped to the effort limit.

    Joint torques are applied directly (``TORQUE_CONTROL``) after PyBullet's velocity motors are switched
    off. There is no gravity compensation: a soft joint sags under its load, as Cog's arms did (004 §5.4.2).

    Attributes:
        stiffness: ``Kp`` [N m/rad], one value or one per joint name (every joint).
        damping: ``Kd`` [N m s/rad], one value or one per joint name (every joint).
        check_stability: refuse gains that make the explicit control law diverge at the simulation's time
            step (:func:`stability_index` >= 4 at the neutral posture).
    """

    stiffness: Gains
    damping: Gains
    check_stability: bool = True

    @classmethod
    def from_frequency(
        cls, sim: Simulation, frequency: float, damping_ratio: float = 1.0, *, check_stability: bool = True
    ) -> SpringDamperControl:
        """Gains that give every joint a natural frequency [Hz] and a damping ratio, whatever its load.

        ``Kp_i = m_i (2 π f)^2`` and ``Kd_i = 2 ζ m_i (2 π f)``, with ``m_i = 1 / (M^-1)_ii`` the inertia
        joint ``i`` moves at the neutral posture when the other joints are free [kg m^2] (the lightest
        motion it can make, which is what bounds an explicit controller): the same softness on a light
        wrist and a heavy shoulder, and gains that stay stable at the simulation's time step up to about
        13 Hz at 240 Hz. Held by their own springs, the joints move more inertia than ``m_i``, so they
        are slower and less damped than ``f`` and ``ζ`` say; raise ``damping_ratio`` for a calmer arm.

        Raises:
            InvalidInputError: ``frequency`` or ``damping_ratio`` is not positive and finite.
        """
        if not (math.isfinite(frequency) and frequency > 0.0):
            raise InvalidInputError(f"frequency must be a positive number of Hz, got {frequency}")
        if not (math.isfinite(damping_ratio) and damping_ratio > 0.0):
            raise InvalidInputError(f"damping_ratio must be positive, got {damping_ratio}")
        m = 1.0 / np.diag(_joint_inverse_inertia(sim))
        w = 2.0 * math.pi * frequency
        names = sim.body.joints.names
        return cls(
            stiffness=dict(zip(names, (m * w * w).tolist(), strict=True)),
            damping=dict(zip(names, (2.0 * damping_ratio * m * w).tolist(), strict=True)),
            check_stability=check_stability,
        )

    def bind(self, sim: Simulation) -> _BoundSpringDamper:
        """Switch the velocity motors off and return the bound controller.

        Raises:
            UnknownNameError: a gain names a joint the robot lacks.
            InvalidInputError: a gain is negative or missing, or the gains would diverge at this time step.
        """
        j = sim.body.joints
        kp = _per_joint(self.stiffness, j.names, "stiffness", "N m/rad")
        kd = _per_joint(self.damping, j.names, "damping", "N m s/rad")
        if self.check_stability:
            index = stability_index(sim, kp, kd)
            if index >= _STABILITY_LIMIT:
                raise InvalidInputError(
                    f"robot {sim.robot.name!r}: these spring-damper gains diverge at time_step {sim.time_step:g} s "
                    f"(stability index {index:.3g} >= {_STABILITY_LIMIT:g}: the lightest joints cannot take them). "
                    "Lower the stiffness or damping, use a smaller time_step, or use "
                    "SpringDamperControl.from_frequency(sim, ...) for gains scaled to each joint's inertia"
                )
        sim.body.release_motors()
        return _BoundSpringDamper(self, sim.body.id, sim.client, j.bullet.tolist(), kp, kd, j.effort.copy())


class _BoundSpringDamper:
    def __init__(
        self,
        mode: SpringDamperControl,
        body: int,
        client: int,
        indices: list[int],
        kp: np.ndarray,
        kd: np.ndarray,
        effort: np.ndarray,
    ) -> None:
        self._mode = mode
        self._body = body
        self._client = client
        self._indices = indices
        self._kp = kp
        self._kd = kd
        # A joint without an effort limit in the URDF is not clipped.
        self._effort = np.where(effort > 0.0, effort, np.inf)

    def apply(self, q_desired: np.ndarray, v_desired: np.ndarray, q: np.ndarray, v: np.ndarray) -> None:
        tau = np.clip(self._kp * (q_desired - q) - self._kd * v, -self._effort, self._effort)
        pb.setJointMotorControlArray(
            self._body, self._indices, pb.TORQUE_CONTROL, forces=tau.tolist(), physicsClientId=self._client
        )

    def describe(self) -> dict[str, object]:
        def summary(values: np.ndarray) -> object:
            return float(values[0]) if values.size and np.all(values == values[0]) else [float(x) for x in values]

        return {
            "mode": "spring_damper",
            "stiffness": summary(self._kp),
            "damping": summary(self._kd),
        }


def controller_for(mode: ControlMode, sim: Simulation, *, frequency: float = PD_FREQUENCY) -> Controller:
    """The controller a mode name stands for, on ``sim``'s robot.

    Args:
        mode: ``"position"``: ``PositionControl()``; ``"pd"``: ``SpringDamperControl.from_frequency(sim,
            frequency)``.
        sim: the simulation (the spring-damper gains are scaled to its joints' inertia).
        frequency: the spring-damper joints' natural frequency [Hz].

    Raises:
        UnknownNameError: ``mode`` is not one of :data:`CONTROL_MODES`.
        InvalidInputError: ``frequency`` is not positive and finite.
    """
    mode = choice("control mode", mode, CONTROL_MODES)
    if mode == "position":
        return PositionControl()
    return SpringDamperControl.from_frequency(sim, frequency)
