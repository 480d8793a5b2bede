"""Execute a joint trajectory in a :class:`~kinretarget.sim.world.Simulation` and report what the body did.

The motion is played as seed 004 §5.4.1 does it: a smooth interpolation (minimum jerk) from the current
state to the trajectory's first pose, a short hold there, the trajectory itself (played between its
samples as :mod:`kinretarget.interpolation` says, its derivative as the desired velocity), then optionally
a minimum-jerk return to the neutral posture. Joints the trajectory does not name hold their neutral
values throughout. The plan of every physics step is :mod:`kinretarget.sim.plan`'s; the loop commands the
bound controller, steps the world and reads the robot's state (``sim.state``) after every step.

The result is an :class:`~kinretarget.sim.report.Execution` (:mod:`kinretarget.sim.report`): joint and
hand errors against the plan, contacts, limit violations, a fall.

Every event and worst error names the trajectory frames that were playing (:meth:`Execution.culprits`).
A physics step belongs to frame ``i`` when its time ``τ`` is in ``[t[i], t[i + 1])``: the move from
frame ``i`` to frame ``i + 1`` was being played (the last frame from its stamp on). Steps of the approach,
the hold and the return play no frame: their frame is ``None``. Tracking errors are measured at the
frames' own stamps, so the worst error's frame is the frame where it was measured.
"""

from __future__ import annotations

import math
import numbers
import time as wallclock
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from kinretarget.errors import InvalidInputError
from kinretarget.sim.control import BoundController, Controller, PositionControl
from kinretarget.sim.plan import Plan, Target, interp_rows, plan_execution, target_of
from kinretarget.sim.records import Record, contact_episodes, limit_violations
from kinretarget.sim.report import Execution, Fall, TrajectoryLike
from kinretarget.sim.state import SelfContact
from kinretarget.sim.world import Simulation
from kinretarget.trajectory import JointTrajectory

if TYPE_CHECKING:
    from kinretarget.collision import SelfCollision

#: ``on_step(step, t, q)``: called after each physics step (index from 1, time [s] on the trajectory's clock,
#: the joint positions [rad] just read, in ``sim.body.joints`` order: read-only, copy to keep).
StepObserver = Callable[[int, float, np.ndarray], None]

__all__ = ["StepObserver", "execute"]


@dataclass(frozen=True)
class _Thresholds:
    """What counts as an event (see :func:`execute`)."""

    contact_tolerance: float  # [m]
    limit_tolerance: float  # [rad]
    fall_height: float  # [m]
    fall_tilt: float  # [rad]


def _check_durations(**durations: float) -> None:
    for what, value in durations.items():
        if not (isinstance(value, numbers.Real) and math.isfinite(value) and value >= 0.0):
            raise InvalidInputError(f"{what} must be a finite duration >= 0 [s], got {value!r}")


def _run(
    sim: Simulation, bound: BoundController, plan: Plan, contact_tolerance: float, on_step: StepObserver | None
) -> Record:
    """The control loop: command, step, read the state (and the contacts), for every planned step."""
    state, n_steps = sim.state, plan.q.shape[0]
    q, v = state.joint_state()
    q_rec = np.empty((n_steps + 1, q.size))
    base_rec = np.empty((n_steps + 1, 7))
    q_rec[0] = q
    base_rec[0] = state.base_com_state()
    contacts: list[tuple[int, SelfContact]] = []
    started = wallclock.perf_counter()
    for k in range(n_steps):
        bound.apply(plan.q[k], plan.v[k], q, v)
        sim.step()
        q, v = state.joint_state()
        q_rec[k + 1] = q
        base_rec[k + 1] = state.base_com_state()  # raw: converted once, after the loop
        if sim.self_collision:
            contacts.extend((k + 1, contact) for contact in state.self_contacts(contact_tolerance))
        if on_step is not None:
            on_step(k + 1, plan.t_start + (k + 1) * sim.time_step, q_rec[k + 1])
    wall = wallclock.perf_counter() - started
    return Record(q_rec, state.base_poses_from_com(base_rec), contacts, wall)


def _configurations(sim: Simulation, values: np.ndarray, base: np.ndarray | None) -> np.ndarray:
    """Pinocchio configurations ``(T, nq)`` of joint values ``(T, n)`` and, for a free base, of the root
    link's world poses ``(T, 7)`` (``x y z qx qy qz qw``, normalised here)."""
    robot = sim.robot
    Q = np.tile(robot.q_neutral, (values.shape[0], 1))
    sim.body.joints.set_in_configuration(Q, values)
    if base is not None:
        T_model_world = robot.T_world_model.inverse()
        for i, xyzquat in enumerate(base):
            xyzquat[3:] /= np.linalg.norm(xyzquat[3:])
            Q[i, :7] = pin.SE3ToXYZQUAT(T_model_world * pin.XYZQUATToSE3(xyzquat))
    return Q


def _wrist_positions(sim: Simulation, Q: np.ndarray) -> dict[str, np.ndarray]:
    """Per arm, the wrist frame's world positions ``(T, 3)`` [m] at Pinocchio configurations ``Q (T, nq)``."""
    robot = sim.robot
    model = robot.model
    data = model.createData()
    out = {side: np.empty((Q.shape[0], 3)) for side in robot.arms}
    for i, q in enumerate(Q):
        pin.forwardKinematics(model, data, q)
        for side, arm in robot.arms.items():
            out[side][i] = pin.updateFramePlacement(model, data, arm.wrist_frame_id).translation
    return out


def _fall(record: Record, plan: Plan, h: float, fall_height: float, fall_tilt: float) -> Fall | None:
    """The first step at which the base dropped more than ``fall_height`` or tilted more than ``fall_tilt``."""
    p_base, quats = record.base[:, :3], record.base[:, 3:]
    R0 = pin.Quaternion(quats[0, 3], *quats[0, :3]).matrix()
    up_in_base = R0.T @ np.array([0.0, 0.0, 1.0])
    # the world z of the base axis that pointed up at the start, for every recorded orientation
    ups_z = np.array([(pin.Quaternion(w, x, y, z).matrix() @ up_in_base)[2] for x, y, z, w in quats])
    tilt = np.arccos(np.clip(ups_z, -1.0, 1.0))
    drop = p_base[0, 2] - p_base[:, 2]
    fallen = (drop > fall_height) | (tilt > fall_tilt)
    if not fallen.any():
        return None
    k = int(np.argmax(fallen))
    return Fall(plan.t_start + k * h, float(drop[k]), float(tilt[k]), plan.phase(k), plan.frame(k))


def _settings(sim: Simulation, bound: BoundController, plan: Plan, thresholds: _Thresholds) -> dict[str, Any]:
    """The simulation and control parameters an execution used, for its report."""
    h = sim.time_step
    return {
        "base": sim.base,
        "gravity": sim.gravity,
        "time_step": h,
        "self_collision": sim.self_collision,
        "control": bound.describe(),
        "approach": plan.edges[0] * h,
        "hold": (plan.edges[1] - plan.edges[0]) * h,
        "return_duration": (plan.q.shape[0] - plan.edges[2]) * h,
        **asdict(thresholds),
    }


def _report(
    sim: Simulation, bound: BoundController, target: Target, plan: Plan, record: Record, thresholds: _Thresholds
) -> Execution:
    """Compare what the loop recorded with the plan, at the trajectory's stamps; list the events."""
    robot, h = sim.robot, sim.time_step
    t, names, P = target.time, target.names, target.positions
    tau = plan.t_start + np.arange(record.q.shape[0]) * h  # the time of each recorded state
    realised_all = interp_rows(tau, record.q, t)
    realised = realised_all[:, target.columns]
    error = realised - P
    wrap = sim.body.joints.continuous[target.columns]
    error[:, wrap] = (error[:, wrap] + np.pi) % (2.0 * np.pi) - np.pi
    base_at = interp_rows(tau, record.base, t) if sim.base == "free" else None
    hand_planned = _wrist_positions(sim, _configurations(sim, target.desired, None))
    hand_realised = _wrist_positions(sim, _configurations(sim, realised_all, base_at))
    distance = {side: np.linalg.norm(hand_realised[side] - hand_planned[side], axis=1) for side in robot.arms}
    p_base = record.base[:, :3]
    fall = _fall(record, plan, h, thresholds.fall_height, thresholds.fall_tilt) if sim.base == "free" else None
    return Execution(
        robot=robot.name,
        planned=JointTrajectory(time=t, joint_names=names, positions=P, robot=robot.name, arms=()),
        realised=JointTrajectory(time=t, joint_names=names, positions=realised, robot=robot.name, arms=()),
        joint_rms=np.sqrt(np.mean(error**2, axis=0)),
        joint_max=np.abs(error).max(axis=0),
        joint_max_frame=np.argmax(np.abs(error), axis=0).astype(np.intp),
        hand_planned=hand_planned,
        hand_realised=hand_realised,
        hand_rms={side: float(np.sqrt(np.mean(d**2))) for side, d in distance.items()},
        hand_max={side: float(d.max()) for side, d in distance.items()},
        contacts=tuple(contact_episodes(record, plan, h)),
        limit_violations=tuple(limit_violations(sim, record, plan, thresholds.limit_tolerance)),
        fall=fall,
        base_drift=float(np.linalg.norm(p_base - p_base[0], axis=1).max()),
        settings=_settings(sim, bound, plan, thresholds),
        notes=tuple(sim.notes),
        wall_time=record.wall_time,
        simulated_time=plan.q.shape[0] * h,
    )


def execute(
    sim: Simulation,
    trajectory: TrajectoryLike,
    controller: Controller | None = None,
    *,
    approach: float = 1.0,
    hold: float = 0.25,
    return_to_neutral: bool = True,
    return_duration: float = 1.0,
    contact_tolerance: float = 0.0,
    limit_tolerance: float = 0.01,
    fall_height: float = 0.1,
    fall_tilt: float = 0.5,
    checker: SelfCollision | None = None,
    on_step: StepObserver | None = None,
) -> Execution:
    """Play a joint trajectory on the simulated robot and compare what it did with the plan.

    Args:
        sim: the simulation; the motion starts from its current state.
        trajectory: a :class:`~kinretarget.trajectory.JointTrajectory` (or anything with ``time``,
            ``joint_names``, ``positions`` and ``robot``); joints are matched by name.
        controller: the control mode (default :class:`~kinretarget.sim.control.PositionControl`).
        approach: duration of the minimum-jerk move from the current state to the first pose [s]; longer
            where a joint would pass :data:`~kinretarget.sim.plan.MOVE_SPEED_SHARE` of its velocity limit.
        hold: time held at the first pose before the trajectory starts [s].
        return_to_neutral: end with a minimum-jerk move back to the neutral posture.
        return_duration: duration of that move [s]; longer as the approach.
        contact_tolerance: penetrations up to this depth are not reported [m].
        limit_tolerance: excursions beyond a joint limit up to this are not reported [rad].
        fall_height: a free base that drops more than this has fallen [m].
        fall_tilt: a free base that tilts more than this has fallen [rad].
        checker: the collision checker for the approach and the return: where their straight move collides
            they follow a collision-free path. Default: the simulation's
            (:meth:`~kinretarget.sim.world.Simulation.collision_checker`) when it checks self-collision.
        on_step: called after every physics step with the step's index (1 ..), its time on the
            trajectory's clock [s] (negative during the approach) and the joint positions [rad] read after
            it: to record what else the simulation holds (an object the robot pushes), without a second
            loop or a second read of the joints.

    Returns:
        The :class:`Execution` report; events are timed on the trajectory's clock and name the frames of
        ``trajectory`` that were playing (:meth:`Execution.culprits`).

    Raises:
        InvalidInputError: the trajectory is for another robot, malformed, or an argument is out of range.
        UnknownNameError: the trajectory names a joint the robot does not have.
    """
    if not sim.connected:
        raise InvalidInputError("the simulation is closed; build a new Simulation")
    target = target_of(sim, trajectory)
    thresholds = _Thresholds(contact_tolerance, limit_tolerance, fall_height, fall_tilt)
    _check_durations(approach=approach, hold=hold, return_duration=return_duration, **asdict(thresholds))
    bound = (controller if controller is not None else PositionControl()).bind(sim)
    if checker is None and sim.self_collision:
        checker = sim.collision_checker()
    plan = plan_execution(
        sim,
        checker,
        target.time,
        target.desired,
        approach=approach,
        hold=hold,
        return_duration=return_duration if return_to_neutral else None,
    )
    record = _run(sim, bound, plan, contact_tolerance, on_step)
    return _report(sim, bound, target, plan, record, thresholds)
