"""Execute a joint trajectory in a :class:`~kinretarget.sim.world.Simulation` and report what the body did.

The motion is played as seed 004 §5.4.1 does it: a smooth interpolation (minimum jerk) from the current
state to the trajectory's first pose, a short hold there, the trajectory itself (linear between its
samples, its slope as the desired velocity), then optionally a minimum-jerk return to the neutral posture.
Joints the trajectory does not name hold their neutral values throughout.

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
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.sim.control import BoundController, Controller, PositionControl
from kinretarget.sim.report import PHASES, Contact, Execution, Fall, LimitViolation, TrajectoryLike
from kinretarget.sim.world import Simulation
from kinretarget.timing import min_jerk
from kinretarget.trajectory import JointTrajectory

if TYPE_CHECKING:
    from kinretarget.collision import SelfCollision

__all__ = ["execute", "min_jerk"]


def _check_trajectory(sim: Simulation, trajectory: TrajectoryLike) -> tuple[np.ndarray, tuple[str, ...], np.ndarray]:
    """Time ``(T,)``, joint names and positions ``(T, n)`` of a trajectory for ``sim``'s robot, validated."""
    robot = sim.robot
    name = getattr(trajectory, "robot", None)
    if name != robot.name:
        raise InvalidInputError(
            f"this trajectory is for robot {name!r}, but the simulation runs {robot.name!r}; "
            f"simulate it with kinretarget.load_robot({name!r}) or retarget again for {robot.name!r}"
        )
    names = tuple(str(n) for n in trajectory.joint_names)
    for n in names:
        if n not in sim.joints.names:
            raise UnknownNameError(
                "joint",
                n,
                sim.joints.names,
                hint=f"robot {robot.name!r} has no 1-dof joint of that name; the trajectory cannot be executed",
            )
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise InvalidInputError(f"the trajectory names joints more than once: {', '.join(dup)}")
    t = np.asarray(trajectory.time, dtype=float)
    if t.ndim != 1 or t.size < 1 or not np.isfinite(t).all() or (np.diff(t) <= 0).any():
        raise InvalidInputError("trajectory time must be (T,) finite, strictly increasing time stamps [s], T >= 1")
    Q = np.asarray(trajectory.positions, dtype=float)
    if Q.shape != (t.size, len(names)) or not np.isfinite(Q).all():
        raise InvalidInputError(
            f"trajectory positions must be finite with shape (T, n) = ({t.size}, {len(names)}), got {Q.shape}"
        )
    return t, names, Q


def _check_durations(**durations: float) -> None:
    for what, value in durations.items():
        if not (isinstance(value, numbers.Real) and math.isfinite(value) and value >= 0.0):
            raise InvalidInputError(f"{what} must be a finite duration >= 0 [s], got {value!r}")


def _interp_rows(t_grid: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Rows ``values (N, ...)`` sampled at ``t_grid (N,)``, linearly interpolated at ``t`` (clamped at the ends)."""
    if t_grid.size == 1:
        return np.repeat(values[:1], t.size, axis=0)
    i = np.clip(np.searchsorted(t_grid, t, side="right") - 1, 0, t_grid.size - 2)
    w = np.clip((t - t_grid[i]) / (t_grid[i + 1] - t_grid[i]), 0.0, 1.0)
    w = w.reshape((-1,) + (1,) * (values.ndim - 1))
    out: np.ndarray = (1.0 - w) * values[i] + w * values[i + 1]
    return out


def _episodes(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` index ranges of the runs of True in a 1-D mask."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist(), strict=True))


@dataclass(frozen=True)
class _Plan:
    """The desired state at the end of every physics step, and where the phases end (step counts)."""

    q: np.ndarray  # (N, n) [rad]
    v: np.ndarray  # (N, n) [rad/s]
    edges: tuple[int, int, int]  # last step of the approach, of the hold, of the trajectory
    t_start: float  # the time of the state before the first step [s], on the trajectory's clock
    time: np.ndarray  # (T,) the trajectory's stamps [s]
    h: float  # the physics time step [s]

    def phase(self, k: int) -> str:
        """The phase the state after ``k`` steps belongs to."""
        return PHASES[int(np.searchsorted(np.array(self.edges), k, side="left"))] if k > 0 else PHASES[0]

    def frames(self, steps: np.ndarray) -> np.ndarray:
        """The trajectory frame playing at the state after each of ``steps`` steps; ``-1`` outside the trajectory.

        In the trajectory phase (``edges[1] < k <= edges[2]``) the state after ``k`` steps is at
        ``τ = t[0] + (k - edges[1]) h`` and belongs to frame ``i`` with ``t[i] <= τ < t[i + 1]`` (the last
        frame from its stamp on); a step landing on a stamp up to rounding belongs to that stamp's frame.
        """
        k = np.asarray(steps, dtype=np.intp)
        tau = self.time[0] + (k - self.edges[1]) * self.h
        i = np.searchsorted(self.time, tau + 1e-9 * self.h, side="right") - 1
        i = np.clip(i, 0, self.time.size - 1)
        inside = (k > self.edges[1]) & (k <= self.edges[2])
        out: np.ndarray = np.where(inside, i, -1).astype(np.intp)
        return out

    def frame(self, k: int) -> int | None:
        """:meth:`frames` of one step, ``None`` outside the trajectory."""
        f = int(self.frames(np.array([k]))[0])
        return None if f < 0 else f

    def frame_range(self, start: int, stop: int) -> tuple[int | None, int | None]:
        """The first and last frames played by the states after ``start`` to ``stop - 1`` steps (``None``: none)."""
        f = self.frames(np.arange(start, stop))
        f = f[f >= 0]
        return (int(f.min()), int(f.max())) if f.size else (None, None)


def _min_jerk_segment(path: np.ndarray, steps: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities ``(steps, n)`` at the end of each step of a minimum-jerk move along the
    waypoints ``path (K, n)`` (K >= 2), timed by its length in the largest joint change per segment."""
    s, ds = min_jerk(np.arange(1, steps + 1) / max(steps, 1))
    seg = np.diff(path, axis=0)
    lengths = np.abs(seg).max(axis=1)
    total = float(lengths.sum())
    if path.shape[0] == 2 or total == 0.0:
        delta = path[-1] - path[0]
        return path[0] + s[:, None] * delta, ds[:, None] * delta / max(steps * h, h)
    knots = np.concatenate([[0.0], np.cumsum(lengths)])
    arc = s * total
    q = np.stack([np.interp(arc, knots, path[:, j]) for j in range(path.shape[1])], axis=1)
    k = np.clip(np.searchsorted(knots, arc, side="right") - 1, 0, lengths.size - 1)
    direction = seg[k] / np.where(lengths[k] > 0.0, lengths[k], 1.0)[:, None]
    return q, direction * (ds * total / max(steps * h, h))[:, None]


def _waypoints(sim: Simulation, checker: SelfCollision | None, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Joint values ``(K, n)`` from ``a`` to ``b``: the straight move, or where it collides (``checker``) a
    collision-free path (:func:`kinretarget.transitions.free_path`) if one is found."""
    straight = np.stack([a, b])
    if checker is None or np.array_equal(a, b):
        return straight
    from kinretarget.transitions import colliding_segments, free_path

    joints = sim.joints
    Q = np.tile(sim.robot.q_neutral, (2, 1))
    joints.set_in_configuration(Q, straight)
    try:
        if not colliding_segments(checker, Q)[0]:
            return straight
        path = free_path(checker, Q[0], Q[1])
    except InvalidInputError:  # an end in collision, or a continuous joint that moves: the straight move
        return straight
    return straight if path is None else joints.joints_from_configuration(path)


def _plan(
    approach_path: np.ndarray,
    return_path: np.ndarray,
    t: np.ndarray,
    Qd: np.ndarray,
    h: float,
    approach: float,
    hold: float,
    return_duration: float,
) -> _Plan:
    """Minimum jerk from ``q0`` to ``Qd[0]`` (along ``approach_path``, whose ends they are), a hold, ``Qd``
    linear between its stamps, minimum jerk to neutral (along ``return_path``)."""
    n_approach, n_hold, n_return = round(approach / h), round(hold / h), round(return_duration / h)
    n_traj = math.ceil((t[-1] - t[0]) / h - 1e-9)
    q_approach, v_approach = _min_jerk_segment(approach_path, n_approach, h)
    t_steps = t[0] + np.arange(1, n_traj + 1) * h
    q_traj = _interp_rows(t, Qd, t_steps)
    if t.size > 1:
        slope = np.diff(Qd, axis=0) / np.diff(t)[:, None]
        segment = np.clip(np.searchsorted(t, t_steps, side="left") - 1, 0, t.size - 2)
        v_traj = np.where((t_steps <= t[-1])[:, None], slope[segment], 0.0)
    else:
        v_traj = np.zeros_like(q_traj)
    q_return, v_return = _min_jerk_segment(return_path, n_return, h)
    q = np.concatenate([q_approach, np.tile(Qd[0], (n_hold, 1)), q_traj, q_return])
    v = np.concatenate([v_approach, np.zeros((n_hold, Qd.shape[1])), v_traj, v_return])
    edges = (n_approach, n_approach + n_hold, n_approach + n_hold + n_traj)
    return _Plan(q, v, edges, float(t[0] - (n_approach + n_hold) * h), t, h)


@dataclass(frozen=True)
class _Record:
    """What the physics loop saw after every step (row 0: before the first)."""

    q: np.ndarray  # (N + 1, n) joint positions [rad]
    base: np.ndarray  # (N + 1, 7) root link poses, x y z qx qy qz qw [m]
    contacts: list[tuple[int, str, str, float]]  # (step, link_a, link_b, penetration [m])
    wall_time: float  # [s]


def _run(sim: Simulation, bound: BoundController, plan: _Plan, contact_tolerance: float) -> _Record:
    """The control loop: command, step, read the state (and the contacts), for every planned step."""
    n_steps = plan.q.shape[0]
    q, v = sim.joint_state()
    q_rec = np.empty((n_steps + 1, q.size))
    base_rec = np.empty((n_steps + 1, 7))
    q_rec[0] = q
    base_rec[0] = sim.base_com_state()
    contacts: list[tuple[int, str, str, float]] = []
    started = wallclock.perf_counter()
    for k in range(n_steps):
        bound.apply(plan.q[k], plan.v[k], q, v)
        sim.step()
        q, v = sim.joint_state()
        q_rec[k + 1] = q
        base_rec[k + 1] = sim.base_com_state()  # raw: converted once, after the loop
        if sim.self_collision:
            contacts.extend((k + 1, a, b, depth) for a, b, depth in sim.self_contacts(contact_tolerance))
    wall = wallclock.perf_counter() - started
    return _Record(q_rec, sim.base_poses_from_com(base_rec), contacts, wall)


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


def _limit_violations(sim: Simulation, record: _Record, plan: _Plan, tolerance: float) -> list[LimitViolation]:
    """One event per joint and episode beyond a limit by more than ``tolerance``, at its worst sample."""
    joints, h = sim.joints, sim.time_step
    events = []
    for limit, sign in ((joints.lower, -1.0), (joints.upper, 1.0)):
        excess = sign * (record.q - limit[None, :])  # > 0 beyond the limit
        for j in np.flatnonzero((excess > tolerance).any(axis=0)):
            for start, stop in _episodes(excess[:, j] > tolerance):
                k = start + int(np.argmax(excess[start:stop, j]))
                first, last = plan.frame_range(start, stop)
                events.append(
                    LimitViolation(
                        time=plan.t_start + k * h,
                        joint=joints.names[j],
                        value=float(record.q[k, j]),
                        limit=float(limit[j]),
                        duration=(stop - start) * h,
                        phase=plan.phase(k),
                        frame=plan.frame(k),
                        first_frame=first,
                        last_frame=last,
                    )
                )
    return sorted(events, key=lambda e: e.time)


def _contact_episodes(record: _Record, plan: _Plan, h: float) -> list[Contact]:
    """One event per link pair and run of consecutive steps in contact, with its deepest penetration."""
    depth: dict[tuple[str, str], np.ndarray] = {}
    n = record.q.shape[0]
    for k, a, b, d in record.contacts:
        per_step = depth.setdefault((a, b), np.zeros(n))
        per_step[k] = max(per_step[k], d, np.finfo(float).tiny)  # a touch of zero depth still counts
    events = []
    for (a, b), per_step in depth.items():
        for start, stop in _episodes(per_step > 0.0):
            first, last = plan.frame_range(start, stop)
            events.append(
                Contact(
                    time=plan.t_start + start * h,
                    link_a=a,
                    link_b=b,
                    penetration=float(per_step[start:stop].max()),
                    duration=(stop - start) * h,
                    phase=plan.phase(start),
                    first_frame=first,
                    last_frame=last,
                )
            )
    return sorted(events, key=lambda e: e.time)


def _fall(record: _Record, plan: _Plan, h: float, fall_height: float, fall_tilt: float) -> Fall | None:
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
) -> Execution:
    """Play a joint trajectory on the simulated robot and compare what it did with the plan.

    Args:
        sim: the simulation; the motion starts from its current state.
        trajectory: a :class:`~kinretarget.trajectory.JointTrajectory` (or anything with ``time``,
            ``joint_names``, ``positions`` and ``robot``); joints are matched by name.
        controller: the control mode (default :class:`~kinretarget.sim.control.PositionControl`).
        approach: duration of the minimum-jerk move from the current state to the first pose [s].
        hold: time held at the first pose before the trajectory starts [s].
        return_to_neutral: end with a minimum-jerk move back to the neutral posture.
        return_duration: duration of that move [s].
        contact_tolerance: penetrations up to this depth are not reported [m].
        limit_tolerance: excursions beyond a joint limit up to this are not reported [rad].
        fall_height: a free base that drops more than this has fallen [m].
        fall_tilt: a free base that tilts more than this has fallen [rad].
        checker: the collision checker for the approach and the return: where their straight move collides
            they follow a collision-free path. Default: the simulation's
            (:meth:`~kinretarget.sim.world.Simulation.collision_checker`) when it checks self-collision.

    Returns:
        The :class:`Execution` report; events are timed on the trajectory's clock and name the frames of
        ``trajectory`` that were playing (:meth:`Execution.culprits`).

    Raises:
        InvalidInputError: the trajectory is for another robot, malformed, or an argument is out of range.
        UnknownNameError: the trajectory names a joint the robot does not have.
    """
    if not sim.connected:
        raise InvalidInputError("the simulation is closed; build a new Simulation")
    t, names, P = _check_trajectory(sim, trajectory)
    _check_durations(
        approach=approach,
        hold=hold,
        return_duration=return_duration,
        contact_tolerance=contact_tolerance,
        limit_tolerance=limit_tolerance,
        fall_height=fall_height,
        fall_tilt=fall_tilt,
    )
    bound = (controller if controller is not None else PositionControl()).bind(sim)
    joints, robot, h = sim.joints, sim.robot, sim.time_step
    cols = np.array([joints.position(n) for n in names], dtype=np.intp)
    Qd = np.tile(joints.q_neutral, (t.size, 1))  # the trajectory's joints; the others neutral
    Qd[:, cols] = P
    q0, _ = sim.joint_state()
    if checker is None and sim.self_collision:
        checker = sim.collision_checker()
    back = _waypoints(sim, checker, Qd[-1], joints.q_neutral) if return_to_neutral else np.stack([Qd[-1], Qd[-1]])
    paths = (_waypoints(sim, checker, q0, Qd[0]), back)
    plan = _plan(*paths, t, Qd, h, approach, hold, return_duration if return_to_neutral else 0.0)
    record = _run(sim, bound, plan, contact_tolerance)

    # The realised joints and base at the trajectory's stamps; the errors.
    tau = plan.t_start + np.arange(record.q.shape[0]) * h  # the time of each recorded state
    realised_all = _interp_rows(tau, record.q, t)
    realised = realised_all[:, cols]
    error = realised - P
    wrap = joints.continuous[cols]
    error[:, wrap] = (error[:, wrap] + np.pi) % (2.0 * np.pi) - np.pi
    Q_plan = np.tile(robot.q_neutral, (t.size, 1))
    joints.set_in_configuration(Q_plan, Qd)
    Q_real = np.tile(robot.q_neutral, (t.size, 1))
    joints.set_in_configuration(Q_real, realised_all)
    if sim.base == "free":
        base_at = _interp_rows(tau, record.base, t)
        T_model_world = robot.T_world_model.inverse()
        for i, xyzquat in enumerate(base_at):
            xyzquat[3:] /= np.linalg.norm(xyzquat[3:])
            Q_real[i, :7] = pin.SE3ToXYZQUAT(T_model_world * pin.XYZQUATToSE3(xyzquat))
    hand_planned, hand_realised = _wrist_positions(sim, Q_plan), _wrist_positions(sim, Q_real)
    distance = {side: np.linalg.norm(hand_realised[side] - hand_planned[side], axis=1) for side in robot.arms}

    p_base = record.base[:, :3]
    settings: dict[str, Any] = {
        "base": sim.base,
        "gravity": sim.gravity,
        "time_step": h,
        "self_collision": sim.self_collision,
        "control": bound.describe(),
        "approach": plan.edges[0] * h,
        "hold": (plan.edges[1] - plan.edges[0]) * h,
        "return_duration": (plan.q.shape[0] - plan.edges[2]) * h,
        "contact_tolerance": contact_tolerance,
        "limit_tolerance": limit_tolerance,
        "fall_height": fall_height,
        "fall_tilt": fall_tilt,
    }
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
        contacts=tuple(_contact_episodes(record, plan, h)),
        limit_violations=tuple(_limit_violations(sim, record, plan, limit_tolerance)),
        fall=_fall(record, plan, h, fall_height, fall_tilt) if sim.base == "free" else None,
        base_drift=float(np.linalg.norm(p_base - p_base[0], axis=1).max()),
        settings=settings,
        notes=tuple(sim.notes),
        wall_time=record.wall_time,
        simulated_time=plan.q.shape[0] * h,
    )
