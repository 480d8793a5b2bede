"""A push executed in PyBullet and recorded every physics step (issue 17 §1): :func:`run_push` plans it
(:func:`~kinretarget.actions.scene.plan_push`), places the table and the box
(:func:`~kinretarget.actions.scene.push_setup` says where), executes it with the simulation layer's
controllers and records the box and the hand (:class:`PushRecord`), which
:class:`~kinretarget.actions.demo.ObjectDemo` reads.
"""

from __future__ import annotations

import math
import time as wallclock
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, TypeAlias

import numpy as np

from kinretarget.actions.scene import GRAZE, PushSetup, place_bodies, plan_push, push_simulation
from kinretarget.errors import InvalidInputError

if TYPE_CHECKING:
    from kinretarget.poses import PoseSelector
    from kinretarget.robots import Robot
    from kinretarget.sim.world import Simulation
    from kinretarget.trajectory import JointTrajectory

__all__ = ["CALIBRATION_SHARES", "PushPlanner", "PushRecord", "calibrate", "direction_error", "run_push"]

#: what plans a push: :func:`~kinretarget.actions.scene.plan_push` (from the ready pose) or
#: :func:`~kinretarget.actions.approach.plan_reach_and_push` (from the neutral posture); called as
#: ``plan(setup, robot, direction, distance, selector)``
PushPlanner: TypeAlias = "Callable[[PushSetup, Robot, str, float, PoseSelector], JointTrajectory]"

#: the calibration's two pushes, in shares of the longest push
CALIBRATION_SHARES = (0.4, 1.0)


@dataclass(frozen=True)
class PushRecord:
    """One push as the simulation saw it, every physics step.

    Attributes:
        direction: the push's direction; ``distance``: the one asked for [m].
        time: ``(N,)`` [s] on the push's clock.
        p_world_box: ``(N, 3)`` the box centre [m]; ``v_world_box``: its velocity [m/s].
        p_world_hand: ``(N, 3)`` the hand point [m] (from the realised joints).
        feasible: what the execution report says (self-collision, limits).
        clearance: the first pose's distance to the box [m] (the ready pose's: negative where it grazes the
            box's edge, at most 6 mm, see :mod:`~kinretarget.actions.scene`; the neutral posture's for a push
            planned from there).
        wall_time: the simulation's wall-clock time [s].
    """

    direction: str
    distance: float
    time: np.ndarray
    p_world_box: np.ndarray
    v_world_box: np.ndarray
    p_world_hand: np.ndarray
    feasible: bool
    clearance: float
    wall_time: float

    @property
    def moved(self) -> np.ndarray:
        """``(3,)`` the box's displacement, last step minus first [m]."""
        out: np.ndarray = self.p_world_box[-1] - self.p_world_box[0]
        return out


def run_push(
    setup: PushSetup,
    robot: Robot,
    direction: str,
    distance: float,
    selector: PoseSelector | None = None,
    sim: Simulation | None = None,
    plan: PushPlanner = plan_push,
) -> PushRecord:
    """Plan, then execute a push in PyBullet (DIRECT, fixed base, self-collision on) and record it.

    Args:
        setup, robot, direction, distance, selector: see :func:`plan_push`.
        sim: the simulation to push in (:func:`push_simulation`; the table and the box are removed after
            the push); default: a new one for this push.
        plan: the planner (:data:`PushPlanner`); the robot is put at the plan's first pose, then the table
            and the box are placed.

    Raises:
        InvalidInputError: see :func:`plan_push`; a ready pose that touches the box or the table; a ``sim``
            of another robot, or without a fixed base and self-collision.
    """
    from kinretarget.poses import PoseSelector

    selector = selector if selector is not None else PoseSelector(robot)
    trajectory = plan(setup, robot, direction, distance, selector)
    if sim is None:
        with push_simulation(robot) as own:
            return _push_in(own, setup, robot, direction, distance, trajectory)
    if sim.robot.name != robot.name or sim.base != "fixed" or not sim.self_collision:
        raise InvalidInputError(
            f"run_push: sim must hold {robot.name} with a fixed base and self-collision on (push_simulation), got "
            f"{sim.robot.name} with a {sim.base} base, self_collision={sim.self_collision}"
        )
    return _push_in(sim, setup, robot, direction, distance, trajectory)


def _push_in(
    sim: Simulation, setup: PushSetup, robot: Robot, direction: str, distance: float, trajectory: JointTrajectory
) -> PushRecord:
    """Place the table and the box, execute ``trajectory``, record it; the bodies are removed after."""
    import pybullet as pb

    from kinretarget.sim.execute import execute

    c = sim.client
    sim.reset(trajectory.configurations(robot)[0])
    table, box = place_bodies(sim, setup, direction, distance)
    try:
        to_table = min(p[8] for p in pb.getClosestPoints(sim.body.id, table, setup.reach, physicsClientId=c))
        to_box = min(p[8] for p in pb.getClosestPoints(sim.body.id, box, setup.reach, physicsClientId=c))
        if to_table <= 0.0 or to_box < -GRAZE:
            raise InvalidInputError(
                f"{setup.robot}'s ready pose for a {direction} push is {to_table:.4f} m from the table and "
                f"{to_box:.4f} m from the box: it must clear the table and graze the box by at most {GRAZE} m"
            )
        times: list[float] = []
        boxes: list[tuple[float, ...]] = []
        velocities: list[tuple[float, ...]] = []
        joints: list[np.ndarray] = []

        def record(step: int, t: float, q: np.ndarray) -> None:
            times.append(t)
            boxes.append(pb.getBasePositionAndOrientation(box, physicsClientId=c)[0])
            velocities.append(pb.getBaseVelocity(box, physicsClientId=c)[0])
            joints.append(q.copy())

        start = wallclock.perf_counter()
        run = execute(sim, trajectory, approach=0.05, hold=0.3, return_to_neutral=False, on_step=record)
        wall = wallclock.perf_counter() - start
    finally:
        pb.removeBody(box, physicsClientId=c)
        pb.removeBody(table, physicsClientId=c)
    hand = _hand_points(sim, robot, setup, direction, np.array(joints))
    return PushRecord(
        direction, float(distance), np.array(times), np.array(boxes), np.array(velocities), hand,
        bool(run.feasible), float(to_box), wall,
    )  # fmt: skip


def _hand_points(sim: Simulation, robot: Robot, setup: PushSetup, direction: str, joints: np.ndarray) -> np.ndarray:
    """``(N, 3)`` the hand point [m] at the simulation's joint values ``(N, n)`` (Pinocchio kinematics)."""
    arm = robot.arms[setup.side]
    Q = np.tile(robot.q_neutral, (len(joints), 1))
    sim.body.joints.set_in_configuration(Q, joints)
    W, E = arm.forward_fast(Q[:, arm.q_index])
    u = (W - E) / np.maximum(np.linalg.norm(W - E, axis=1, keepdims=True), 1e-12)
    out: np.ndarray = W + setup.hand_offset[direction] * u
    return out


def direction_error(record: PushRecord, setup: PushSetup) -> float:
    """The angle [rad] between the box's displacement and the push direction (``pi`` if it did not move)."""
    moved = record.moved
    norm = float(np.linalg.norm(moved[:2]))
    if norm == 0.0:
        return math.pi
    return float(np.arccos(np.clip(moved[:2] @ setup.direction(record.direction)[:2] / norm, -1.0, 1.0)))


def calibrate(
    setup: PushSetup,
    robot: Robot,
    selector: PoseSelector | None = None,
    sim: Simulation | None = None,
    plan: PushPlanner = plan_push,
) -> PushSetup:
    """``setup`` calibrated in the simulation: per direction, two pushes (:data:`CALIBRATION_SHARES` of the
    longest) planned as the setup plans them, and the line through what the box did (``u + v D`` [m] for a
    push planned for ``D``, by ``plan``), which :func:`~kinretarget.actions.scene.plan_push` then inverts. The geometry
    (hand extent, contact shift, stretch) leaves what it cannot see: a gripper's fingers that give under
    the box (talos' right pushes fell 2 cm short whatever their length), the box sliding on after the hand.

    Raises:
        InvalidInputError: a direction whose calibration pushes do not move the box forward along it (the
            longer must move it farther).
    """
    from kinretarget.poses import PoseSelector

    selector = selector if selector is not None else PoseSelector(robot)
    plain = replace(setup, calibration=dict.fromkeys(setup.directions, (0.0, 1.0)))
    if sim is None:
        with push_simulation(robot) as own:
            return calibrate(setup, robot, selector, own, plan)
    lines: dict[str, tuple[float, float]] = {}
    for direction in setup.directions:
        planned = [share * setup.max_distance for share in CALIBRATION_SHARES]
        moved = [
            float(run_push(plain, robot, direction, D, selector, sim, plan).moved @ setup.direction(direction))
            for D in planned
        ]
        v = (moved[1] - moved[0]) / (planned[1] - planned[0])
        if not (moved[0] > 0.0 and v > 0.1):
            raise InvalidInputError(
                f"{setup.robot}'s {direction} pushes of {planned[0]:.4f} and {planned[1]:.4f} m moved the box "
                f"{moved[0]:.4f} and {moved[1]:.4f} m along the push: no calibration (check its placement)"
            )
        lines[direction] = (moved[0] - v * planned[0], v)
    return replace(setup, calibration=lines)
