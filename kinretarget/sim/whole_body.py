"""Execute a whole-body trajectory (joints and floating base) in PyBullet; report the feet and the base.

:func:`execute_whole_body` starts the robot at rest at the first frame over a ground plane at ``z = 0``,
holds it, then its joints track the plan (default ``PositionControl``), while the base is

- ``"kinematic"``: put at the planned pose (slerped between frames) before every physics step, with the
  velocity that reaches the next step's, and free within the step. So the ground carries the weight through
  the legs (normal forces near ``m g``, friction bounded by them), friction sees the feet's planned sliding,
  and contacts are detected at the planned pose: a penetration of the plan is measured in full. (A fixed
  constraint with a moving pivot carries the weight itself and yields where the ground pushes back.) But
  with no foot on the ground the body falls freely within each step: gravity does not load the joints then.
- ``"free"``: not driven: did it fall (height drop or tilt against the *planned* pose), how far did it drift?

Per foot (:class:`FootReport`): the penetration from PyBullet's contact points with the ground, the slip of
each :class:`Stance` (per step while touching, the horizontal displacement of the foot's material point under
its contact centroid, summed) beside the same sum along the planned foot poses (Pinocchio's forward kinematics
of the plan: what the plan itself slides, e.g. a stance foot turned about the vertical, or a swing foot
grazing the ground); then joint errors, self-contacts, limit violations, a verdict on thresholds:
the :class:`WholeBodyExecution` of :mod:`kinretarget.sim.whole_body_report` (``print(report.summary())``).

The ground is the simulation's (:meth:`~kinretarget.sim.world.Simulation.set_ground` puts it at ``z = 0``,
where the retargeted soles are, and drops the contacts of earlier runs), the friction against the feet set on
the feet (:meth:`~kinretarget.sim.body.RobotBody.set_friction`)::

    trajectory, _ = WholeBodyRetargeter(Retargeter(robot)).retarget(demonstration)
    report = execute_whole_body(robot, trajectory)  # or a Simulation(robot, base="free", ...)
    print(report.summary())
"""

from __future__ import annotations

import math
import time as wallclock
from collections.abc import Mapping
from contextlib import nullcontext
from typing import Any

import numpy as np
import pinocchio as pin
import pybullet as pb
from scipy.spatial.transform import Rotation, Slerp

from kinretarget.errors import InvalidInputError, RobotSpecError
from kinretarget.options import choice
from kinretarget.robots import Robot
from kinretarget.sim.control import BoundController, Controller, PositionControl
from kinretarget.sim.events import Fall
from kinretarget.sim.plan import Plan, build_plan, interp_rows, target_of
from kinretarget.sim.records import Record, contact_episodes, episodes, limit_violations
from kinretarget.sim.state import SelfContact
from kinretarget.sim.whole_body_report import (
    BASE_MODES,
    BaseMode,
    FootReport,
    Stance,
    WholeBodyExecution,
    WholeBodyThresholds,
)
from kinretarget.sim.world import Simulation
from kinretarget.trajectory import JointTrajectory

__all__ = ["BASE_MODES", "BaseMode", "FootReport", "Stance", "WholeBodyExecution", "WholeBodyThresholds"]
__all__ += ["execute_whole_body"]


def _moved(T: pin.SE3, poses: np.ndarray) -> np.ndarray:
    """Poses ``(N, 7)`` (``x y z qx qy qz qw``) moved by ``T`` (``T * pose``)."""
    return np.array([pin.SE3ToXYZQUAT(T * pin.XYZQUATToSE3(p)) for p in poses]).reshape(-1, 7)


def _interp_poses(t: np.ndarray, poses: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Poses ``(T, 7)`` at stamps ``t`` [s] at times ``tau``: position linear, orientation slerp, clamped."""
    if t.size == 1:
        return np.repeat(poses, tau.size, axis=0)
    tau = np.clip(tau, t[0], t[-1])
    q = Slerp(t, Rotation.from_quat(poses[:, 3:]))(tau).as_quat()
    return np.concatenate([interp_rows(t, poses[:, :3], tau), q], axis=1)


def _drive(sim: Simulation, root: np.ndarray) -> list[tuple[list[float], ...]]:
    """Per step, PyBullet's base pose (the root's centre of mass) and velocity [m/s, rad/s] to the next step's,
    from the root's world poses ``(N + 1, 7)`` at the steps' starts."""
    T_bi, h = sim.body.T_base_inertial, sim.time_step
    R = Rotation.from_quat(root[:, 3:])
    p_com = root[:, :3] + R.apply(T_bi.translation)
    R_com = R * Rotation.from_matrix(T_bi.rotation)
    linear = np.diff(p_com, axis=0, append=p_com[-1:]) / h  # the last state: at rest
    angular = np.vstack([(R_com[1:] * R_com[:-1].inv()).as_rotvec(), np.zeros((1, 3))]) / h
    return list(zip(p_com.tolist(), R_com.as_quat().tolist(), linear.tolist(), angular.tolist(), strict=True))


#: A foot record's columns: least distance to the ground [m] (inf: none), touching points' centroid [m], link pose.
_DISTANCE, _CENTROID, _ORIGIN, _ROTATION = 0, slice(1, 4), slice(4, 7), slice(7, 11)


def _foot_links(sim: Simulation, feet: dict[str, str]) -> dict[int, str]:
    """PyBullet link index -> side, for every foot link and the links welded below it."""
    side = {sim.body.link_index(name): side for side, name in feet.items()}
    return {link: side[foot] for link, foot in sim.body.welded_below(side).items()}


def _sample_ground(
    sim: Simulation, links: dict[int, str], touch: float, rows: dict[str, np.ndarray], others: dict[str, float]
) -> None:
    """Store the last contact points with the ground in the feet's ``rows``, and in ``others`` the others'."""
    touching: dict[str, list[tuple[float, float, float]]] = {}
    for cp in pb.getContactPoints(bodyA=sim.body.id, bodyB=sim.ground, physicsClientId=sim.client):
        link, d = int(cp[3]), float(cp[8])
        if (side := links.get(link)) is not None:
            rows[side][_DISTANCE] = min(rows[side][_DISTANCE], d)
            if d < touch:
                touching.setdefault(side, []).append(cp[5])
        elif d < 0.0:
            name = sim.body.link_name(link)
            others[name] = max(others.get(name, 0.0), -d)
    for side, points in touching.items():
        rows[side][_CENTROID] = np.mean(points, axis=0)


def _run(
    sim: Simulation, bound: BoundController, plan: Plan, drive: list[Any] | None, feet: dict[str, str], touch: float
) -> tuple[Record, dict[str, np.ndarray], dict[str, float]]:
    """Command, step and read the robot for every planned step, putting a kinematic base first; the feet's
    records ``(N + 1, 11)`` are of the states the steps start from (where PyBullet detects contacts)."""
    c, body, state, n = sim.client, sim.body.id, sim.state, plan.q.shape[0]
    links, main = _foot_links(sim, feet), [sim.body.link_index(name) for name in feet.values()]
    feet_rec = {side: np.concatenate([np.full((n + 1, 1), np.inf), np.zeros((n + 1, 10))], axis=1) for side in feet}
    others: dict[str, float] = {}
    q, v = state.joint_state()
    q_rec, base_rec = np.empty((n + 1, q.size)), np.empty((n + 1, 7))
    q_rec[0], base_rec[0] = q, state.base_com_state()
    contacts: list[tuple[int, SelfContact]] = []
    started = wallclock.perf_counter()
    for k in range(n + 1):
        if drive is not None:
            position, orientation, linear, angular = drive[k]
            pb.resetBasePositionAndOrientation(body, position, orientation, physicsClientId=c)
            pb.resetBaseVelocity(body, linear, angular, physicsClientId=c)
        states = pb.getLinkStates(body, main, computeForwardKinematics=1, physicsClientId=c)
        for side, link_state in zip(feet, states, strict=True):
            feet_rec[side][k, 4:] = (*link_state[4], *link_state[5])
        if k == n:  # the last state: no step follows to detect its contacts
            pb.performCollisionDetection(physicsClientId=c)
        else:
            bound.apply(plan.q[k], plan.v[k], q, v)
            sim.step()
            q, v = state.joint_state()
            q_rec[k + 1], base_rec[k + 1] = q, state.base_com_state()
            if sim.self_collision:
                contacts.extend((k + 1, contact) for contact in state.self_contacts(0.0))
        _sample_ground(sim, links, touch, {side: rec[k] for side, rec in feet_rec.items()}, others)
    wall = wallclock.perf_counter() - started
    return Record(q_rec, state.base_poses_from_com(base_rec), contacts, wall), feet_rec, others


def _slips(rec: np.ndarray, planned: np.ndarray | None, touching: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per step ``(N,)`` while touching before and after it, the horizontal displacement [m] of the foot's
    material point under the contact centroid: in the record ``(N + 1, 11)``, and along the planned foot poses
    ``(N + 1, 7)`` (NaN without them)."""
    R, o, c = Rotation.from_quat(rec[:, _ROTATION]), rec[:, _ORIGIN], rec[:, _CENTROID]
    p_foot = R[:-1].inv().apply(c[:-1] - o[:-1])  # the point under the centroid, in the foot's frame
    both = touching[:-1] & touching[1:]
    slip = np.linalg.norm((o[1:] + R[1:].apply(p_foot) - c[:-1])[:, :2], axis=1) * both
    if planned is None:
        return slip, np.full_like(slip, np.nan)
    Rp, op = Rotation.from_quat(planned[:, 3:]), planned[:, :3]
    step = op[1:] + Rp[1:].apply(p_foot) - op[:-1] - Rp[:-1].apply(p_foot)
    return slip, np.linalg.norm(step[:, :2], axis=1) * both


def _foot_report(
    side: str, link: str, rec: np.ndarray, planned: np.ndarray | None, plan: Plan, touch: float
) -> FootReport:
    """Penetration per frame and the stances of one foot from its record ``(N + 1, 11)`` (see :func:`_run`)
    and its planned poses ``(N + 1, 7)`` (None: unknown)."""
    h, d, T = plan.h, rec[:, _DISTANCE], plan.time.size
    tau = plan.t_start + np.arange(d.size) * h
    frames = np.clip(np.searchsorted(plan.time, tau + 1e-9 * h, side="right") - 1, 0, T - 1)
    touching, penetration = d < touch, np.zeros(T)
    np.maximum.at(penetration, frames, np.clip(-d, 0.0, None))
    slip, planned_slip = _slips(rec, planned, touching)
    stances = tuple(
        Stance(
            float(tau[a]),
            (b - a) * h,
            float(slip[a : b - 1].sum()),
            int(frames[a]),
            int(frames[b - 1]),
            float(planned_slip[a : b - 1].sum()),
        )
        for a, b in episodes(touching)
    )
    return FootReport(
        side, link, penetration, stances, float(penetration.max()), max([0.0, *(s.slip for s in stances)])
    )


def _planned_feet(
    sim: Simulation, Qd0: np.ndarray, plan: Plan, root: np.ndarray, feet: dict[str, str]
) -> dict[str, np.ndarray]:
    """Per foot whose link is a Pinocchio frame, its planned world poses ``(N + 1, 7)`` at the recorded states:
    the root at ``root`` ``(N + 1, 7)``, the joints at ``Qd0`` then the plan's (Pinocchio forward kinematics)."""
    robot = sim.robot
    model, data = robot.model, robot.model.createData()
    ids = {side: model.getFrameId(link) for side, link in feet.items() if model.existFrame(link)}
    Q = np.tile(robot.q_neutral, (root.shape[0], 1))
    sim.body.joints.set_in_configuration(Q, np.vstack([Qd0, plan.q]))
    Q[:, :7] = _moved(robot.T_world_model.inverse(), root)
    out = {side: np.empty((Q.shape[0], 7)) for side in ids}
    for k, q in enumerate(Q):
        pin.forwardKinematics(model, data, q)
        for side, i in ids.items():
            out[side][k] = pin.SE3ToXYZQUAT(robot.T_world_model * pin.updateFramePlacement(model, data, i))
    return out


def _fall(plan: Plan, root: np.ndarray, real: np.ndarray, th: WholeBodyThresholds) -> Fall | None:
    """The first recorded root pose (``real``) lower than planned (``root``) or tilted from it beyond the thresholds."""
    drop = root[:, 2] - real[:, 2]
    up = (Rotation.from_quat(real[:, 3:]) * Rotation.from_quat(root[:, 3:]).inv()).apply([0.0, 0.0, 1.0])
    tilt = np.arccos(np.clip(up[:, 2], -1.0, 1.0))
    fallen = (drop > th.fall_height) | (tilt > th.fall_tilt)
    k = int(np.argmax(fallen))
    fall = Fall(plan.t_start + k * plan.h, float(drop[k]), float(tilt[k]), plan.phase(k), plan.frame(k))
    return fall if fallen.any() else None


def _prepare(sim: Simulation, feet: dict[str, str], friction: float) -> None:
    """The ground at ``z = 0`` (made if missing; old contacts dropped), ``friction`` between it and the feet."""
    sim.set_ground(0.0, friction=1.0)  # PyBullet multiplies the two bodies' coefficients: the feet's counts
    sim.body.set_friction(_foot_links(sim, feet), friction)


def _checked(
    robot: Robot, trajectory: JointTrajectory, sim: Simulation | None, feet: Mapping[str, str] | None, **numbers: float
) -> dict[str, str]:
    """The foot links by side (``feet``, or the legs' foot frames), once the inputs are checked."""
    if robot.spec.base != "free" or (sim is not None and sim.base != "free"):
        raise InvalidInputError(
            f"robot {robot.name!r}: a whole-body trajectory needs a free base, not a fixed one; load a free-base "
            "robot and simulate it with Simulation(robot, base='free'), or execute() arm trajectories"
        )
    if sim is not None and not sim.connected:
        raise InvalidInputError("the simulation is closed; build a new Simulation")
    trajectory.check_robot(robot)
    if trajectory.base is None:
        raise InvalidInputError(
            f"this {trajectory.robot!r} trajectory has no base: use from_configurations(with_base=True)"
        )
    for name, value in numbers.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
            raise InvalidInputError(f"{name} must be a finite number >= 0, got {value!r}")
    if feet is not None:
        return {str(side): str(link) for side, link in feet.items()}
    if not robot.spec.legs:
        raise RobotSpecError(
            f"robot {robot.name!r} has no legs in its spec, so no feet: add [legs.left] and "
            "[legs.right] (with foot_frame) to it, or name the foot links: feet={'left': ..., 'right': ...}"
        )
    return {side: leg.foot_frame for side, leg in robot.spec.legs.items()}


def _simulation(robot: Robot, repair_inertia: bool) -> Simulation:
    """The simulation :func:`execute_whole_body` builds for a robot."""
    return Simulation(robot, base="free", self_collision=True, repair_inertia=repair_inertia, ground_height=0.0)


def execute_whole_body(
    sim_or_robot: Simulation | Robot,
    trajectory: JointTrajectory,
    *,
    base: BaseMode = "kinematic",
    feet: Mapping[str, str] | None = None,
    controller: Controller | None = None,
    hold: float = 0.25,
    friction: float = 0.8,
    thresholds: WholeBodyThresholds | None = None,
    repair_inertia: bool = False,
) -> WholeBodyExecution:
    """Play a whole-body trajectory (joints and base) on the simulated robot; report its feet and base.

    Args:
        sim_or_robot: a free-base simulation (its ground is put at ``z = 0`` with friction 1, made if it has
            none, and its feet get ``friction``: :meth:`~kinretarget.sim.world.Simulation.set_ground`), or a
            robot: then ``Simulation(robot, base="free", self_collision=True, ground_height=0.0)``, closed after.
        trajectory: a trajectory with a ``base``; the joints it does not name are held at their neutral values.
        base: ``"kinematic"`` (driven along the plan) or ``"free"`` (see the module docstring).
        feet: the foot links by side (default: the spec's legs' ``foot_frame``).
        controller: the joints' control mode (default :class:`~kinretarget.sim.control.PositionControl`).
        hold: time held at the first frame, where the robot starts at rest, before the trajectory [s].
        friction: the Coulomb friction coefficient between the feet and the ground.
        thresholds: the verdict's thresholds (default :class:`WholeBodyThresholds`).
        repair_inertia: when a robot is given, build its simulation with ``repair_inertia`` (links without
            mass or inertia, as romeo's fingers, get a tiny one; see :class:`~kinretarget.sim.world.Simulation`).

    Raises:
        InvalidInputError: a fixed base, a closed simulation, another robot's trajectory or one without a base.
        RobotSpecError: the robot's spec has no legs and ``feet`` is not given.
        UnknownNameError: an unknown base mode, foot link or trajectory joint.
    """
    mode = choice("base mode", base, BASE_MODES, hint="the base follows the plan, or only the physics")
    sim = sim_or_robot if isinstance(sim_or_robot, Simulation) else None
    robot = sim_or_robot.robot if isinstance(sim_or_robot, Simulation) else sim_or_robot
    names = _checked(robot, trajectory, sim, feet, hold=hold, friction=friction)
    th = thresholds if thresholds is not None else WholeBodyThresholds()
    with nullcontext(sim) if sim is not None else _simulation(robot, repair_inertia) as world:
        _prepare(world, names, friction)
        settings = dict(base=mode, hold=hold, friction=friction, time_step=world.time_step, gravity=world.gravity)
        return _execute(world, trajectory, mode, names, controller, th, settings)


def _execute(
    sim: Simulation,
    trajectory: JointTrajectory,
    mode: BaseMode,
    feet: dict[str, str],
    controller: Controller | None,
    th: WholeBodyThresholds,
    settings: dict[str, Any],
) -> WholeBodyExecution:
    """Put the robot at the first frame, play, and compare what the body did with the plan."""
    robot, h, base, target = sim.robot, sim.time_step, np.asarray(trajectory.base), target_of(sim, trajectory)
    t, Qd = target.time, target.desired
    q0 = np.concatenate([base[0], robot.q_neutral[7:]])
    sim.body.joints.set_in_configuration(q0, Qd[0])
    sim.state.reset(q0)
    bound = (controller if controller is not None else PositionControl()).bind(sim)
    plan = build_plan(Qd[[0, 0]], Qd[[-1, -1]], t, Qd, h, approach=0.0, hold=settings["hold"], return_duration=0.0)
    tau = plan.t_start + np.arange(plan.q.shape[0] + 1) * h
    root = _interp_poses(t, _moved(robot.T_world_model, base), tau)  # the root's planned world poses
    drive = _drive(sim, root) if mode == "kinematic" else None
    record, feet_rec, others = _run(sim, bound, plan, drive, feet, th.touch)
    planned = _planned_feet(sim, Qd[0], plan, root, feet)
    realised = interp_rows(tau, record.q, t)[:, target.columns]
    error, wrap = realised - target.positions, sim.body.joints.continuous[target.columns]
    error[:, wrap] = (error[:, wrap] + np.pi) % (2.0 * np.pi) - np.pi
    free = mode == "free"
    real_base = _moved(robot.T_world_model.inverse(), _interp_poses(tau, record.base, t)) if free else base
    drift = float(np.linalg.norm(record.base[:, :3] - root[:, :3], axis=1).max()) if free else 0.0
    settings |= {"self_collision": sim.self_collision, "control": bound.describe(), "notes": list(sim.notes)}
    return WholeBodyExecution(
        robot=robot.name,
        base_mode=mode,
        realised=JointTrajectory(t, target.names, realised, robot.name, (), base=real_base),
        feet={
            side: _foot_report(side, link, feet_rec[side], planned.get(side), plan, th.touch)
            for side, link in feet.items()
        },
        joint_rms=np.sqrt(np.mean(error**2, axis=0)),
        joint_max=np.abs(error).max(axis=0),
        joint_max_frame=np.argmax(np.abs(error), axis=0).astype(np.intp),
        base_drift=drift,
        fall=_fall(plan, root, record.base, th) if free else None,
        contacts=tuple(contact_episodes(record, plan, h)),
        limit_violations=tuple(limit_violations(sim, record, plan, th.limit_tolerance)),
        ground_links=others,
        thresholds=th,
        settings=settings,
        wall_time=record.wall_time,
        simulated_time=plan.q.shape[0] * h,
    )
