"""What an execution commands at every physics step: approach, hold, the trajectory, return (seed 004 §5.4.1).

:func:`target_of` checks a trajectory against a simulation's robot and gives every joint's desired value at
its stamps (a :class:`Target`: the joints it does not name held at their neutral values). A :class:`Plan`
holds the desired joint state at the end of every physics step and where its phases end; it also says which
trajectory frame plays at a step (see :mod:`kinretarget.sim.execute` for the rule). :func:`plan_execution`
builds it for a simulation: a minimum-jerk approach from the current state to the first pose (around the
body where the straight move collides), a hold, the trajectory played between its stamps as
:mod:`kinretarget.interpolation` says (a monotone C1 curve, its derivative the desired velocity), and a
minimum-jerk return to neutral. The approach and the return take the time they are given, or longer where a
joint would pass :data:`MOVE_SPEED_SHARE` of its velocity limit (:func:`paced_duration`): talos' arm turned
2 rad in the default second, at 4.7 rad/s, lagged 0.09 rad behind and brushed its gripper on the base.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.interpolation import play
from kinretarget.sim.events import PHASES, Phase
from kinretarget.timing import min_jerk

if TYPE_CHECKING:
    from kinretarget.collision import SelfCollision
    from kinretarget.sim.report import TrajectoryLike
    from kinretarget.sim.world import Simulation

__all__ = [
    "MOVE_HOLD_SHARE",
    "MOVE_SPEED_SHARE",
    "Plan",
    "Target",
    "build_plan",
    "interp_rows",
    "paced_duration",
    "plan_execution",
    "target_of",
    "waypoints",
]

#: The share of a joint's velocity limit the approach and the return may reach (the bridges' default too).
MOVE_SPEED_SHARE = 0.5

#: The share of an effort limit gravity alone may take along the approach and the return (as
#: :func:`kinretarget.executable.make_executable` holds the frames).
MOVE_HOLD_SHARE = 0.8

_MIN_JERK_PEAK = 1.875  # the minimum-jerk profile's peak speed over its mean speed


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
        if n not in sim.body.joints.names:
            raise UnknownNameError(
                "joint",
                n,
                sim.body.joints.names,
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


@dataclass(frozen=True)
class Target:
    """A trajectory as the simulation plays it.

    Attributes:
        time: its stamps ``(T,)`` [s].
        names: its joints.
        positions: their positions ``(T, m)`` [rad].
        columns: their columns ``(m,)`` in the body's :class:`~kinretarget.sim.body.JointMap`.
        desired: every joint's desired value ``(T, n)`` [rad]: the trajectory's, the others' neutral.
    """

    time: np.ndarray
    names: tuple[str, ...]
    positions: np.ndarray
    columns: np.ndarray
    desired: np.ndarray


def target_of(sim: Simulation, trajectory: TrajectoryLike) -> Target:
    """The validated trajectory, with every joint's desired value (the ones it does not name held neutral).

    Raises:
        InvalidInputError: the trajectory is for another robot, names a joint twice, or is malformed.
        UnknownNameError: it names a joint the robot does not have.
    """
    t, names, P = _check_trajectory(sim, trajectory)
    joints = sim.body.joints
    cols = np.array([joints.position(n) for n in names], dtype=np.intp)
    Qd = np.tile(joints.q_neutral, (t.size, 1))
    Qd[:, cols] = P
    return Target(t, names, P, cols, Qd)


@dataclass(frozen=True)
class Plan:
    """The desired state at the end of every physics step, and where the phases end (step counts).

    Attributes:
        q: desired joint positions ``(N, n)`` [rad], one row per physics step.
        v: desired joint velocities ``(N, n)`` [rad/s].
        edges: the last step of the approach, of the hold and of the trajectory.
        t_start: the time of the state before the first step [s], on the trajectory's clock.
        time: the trajectory's stamps ``(T,)`` [s].
        h: the physics time step [s].
    """

    q: np.ndarray
    v: np.ndarray
    edges: tuple[int, int, int]
    t_start: float
    time: np.ndarray
    h: float

    def phase(self, k: int) -> Phase:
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


def interp_rows(t_grid: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Rows ``values (N, ...)`` sampled at ``t_grid (N,)``, linearly interpolated at ``t`` (clamped at the ends)."""
    if t_grid.size == 1:
        return np.repeat(values[:1], t.size, axis=0)
    i = np.clip(np.searchsorted(t_grid, t, side="right") - 1, 0, t_grid.size - 2)
    w = np.clip((t - t_grid[i]) / (t_grid[i + 1] - t_grid[i]), 0.0, 1.0)
    w = w.reshape((-1,) + (1,) * (values.ndim - 1))
    out: np.ndarray = (1.0 - w) * values[i] + w * values[i + 1]
    return out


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


def paced_duration(path: np.ndarray, speed: np.ndarray, at_least: float) -> float:
    """The duration [s] of a minimum-jerk move along ``path (K, n)`` (timed as :func:`build_plan` times it)
    in which no joint passes ``speed (n,)`` [rad/s]; at least ``at_least`` [s]."""
    seg = np.abs(np.diff(path, axis=0))
    lengths = seg.max(axis=1)
    total = float(lengths.sum())
    if total == 0.0:
        return at_least
    # on segment i joint j moves at seg_ij / length_i of the speed along the path, which peaks at
    # _MIN_JERK_PEAK * total / duration
    share = (seg / np.where(lengths > 0.0, lengths, 1.0)[:, None]).max(axis=0)
    return max(at_least, float((_MIN_JERK_PEAK * total * share / speed).max()))


def waypoints(sim: Simulation, checker: SelfCollision | None, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Joint values ``(K, n)`` from ``a`` to ``b``: the straight move, or where it collides (``checker``) or
    passes poses the arms cannot hold (:class:`~kinretarget.holding.Holdable` at :data:`MOVE_HOLD_SHARE`) a
    path (:func:`kinretarget.transitions.free_path`) that does not, if one is found; else one that is only
    collision-free."""
    straight = np.stack([a, b])
    if checker is None or np.array_equal(a, b):
        return straight
    from kinretarget.holding import holdable_path

    joints = sim.body.joints
    Q = np.tile(sim.robot.q_neutral, (2, 1))
    joints.set_in_configuration(Q, straight)
    try:
        # the straight move itself where it is free and holdable (free_path checks it first)
        path = holdable_path(checker, Q[0], Q[1], fraction=MOVE_HOLD_SHARE)
    except InvalidInputError:  # an end in collision, or a continuous joint that moves: the straight move
        return straight
    return straight if path is None else joints.joints_from_configuration(path)


def _trajectory_steps(t: np.ndarray, Qd: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities ``(steps, n)`` of ``Qd`` played between its stamps
    (:func:`kinretarget.interpolation.play`), at every step after ``t[0]``."""
    n_traj = math.ceil((t[-1] - t[0]) / h - 1e-9)
    t_steps = t[0] + np.arange(1, n_traj + 1) * h
    return play(t, Qd, t_steps)


def build_plan(
    approach_path: np.ndarray,
    return_path: np.ndarray,
    t: np.ndarray,
    Qd: np.ndarray,
    h: float,
    *,
    approach: float,
    hold: float,
    return_duration: float,
) -> Plan:
    """Minimum jerk from ``q0`` to ``Qd[0]`` (along ``approach_path``, whose ends they are), a hold, ``Qd``
    played between its stamps ``t`` [s] (:func:`kinretarget.interpolation.play`), minimum jerk to neutral
    (along ``return_path``), at steps of ``h`` [s].

    Args:
        approach_path, return_path: waypoints ``(K, n)`` of the approach and of the return.
        t: the trajectory's stamps ``(T,)`` [s].
        Qd: every joint's desired value at the stamps ``(T, n)`` [rad].
        h: the physics time step [s].
        approach, hold, return_duration: the phases' durations [s].
    """
    n_approach, n_hold, n_return = round(approach / h), round(hold / h), round(return_duration / h)
    q_approach, v_approach = _min_jerk_segment(approach_path, n_approach, h)
    q_traj, v_traj = _trajectory_steps(t, Qd, h)
    q_return, v_return = _min_jerk_segment(return_path, n_return, h)
    q = np.concatenate([q_approach, np.tile(Qd[0], (n_hold, 1)), q_traj, q_return])
    v = np.concatenate([v_approach, np.zeros((n_hold, Qd.shape[1])), v_traj, v_return])
    edges = (n_approach, n_approach + n_hold, n_approach + n_hold + q_traj.shape[0])
    return Plan(q, v, edges, float(t[0] - (n_approach + n_hold) * h), t, h)


def plan_execution(
    sim: Simulation,
    checker: SelfCollision | None,
    t: np.ndarray,
    Qd: np.ndarray,
    *,
    approach: float,
    hold: float,
    return_duration: float | None,
) -> Plan:
    """The plan that plays ``Qd`` ``(T, n)`` at stamps ``t`` [s] from ``sim``'s current joint state.

    Args:
        sim: the simulation (its current state is where the approach starts).
        checker: where the straight approach or return collides under it, they go around (None: straight).
        t: the trajectory's stamps ``(T,)`` [s].
        Qd: every joint's desired value at the stamps ``(T, n)`` [rad].
        approach, hold: the approach's shortest and the hold's durations [s].
        return_duration: the return to neutral's shortest duration [s]; None: no return.
    """
    q0 = sim.state.joint_state().positions
    speed = MOVE_SPEED_SHARE * sim.robot.velocity_limits(sim.body.joints.names)
    if return_duration is None:
        back = np.stack([Qd[-1], Qd[-1]])
    else:
        back = waypoints(sim, checker, Qd[-1], sim.body.joints.q_neutral)
        return_duration = paced_duration(back, speed, return_duration)
    there = waypoints(sim, checker, q0, Qd[0])
    approach = paced_duration(there, speed, approach)
    return build_plan(
        there,
        back,
        t,
        Qd,
        sim.time_step,
        approach=approach,
        hold=hold,
        return_duration=0.0 if return_duration is None else return_duration,
    )
