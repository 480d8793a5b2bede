"""A robot pushing a box on a table in PyBullet (issue 17 §1): where things are, the push, its record.

A fixed-base robot pushes a box with one hand, forward (+x), left (+y) or right (-y), by a requested
distance (back, -x towards the robot, has no placement yet: :attr:`PushSetup.directions`). Everything is
sized by the arm's reach ``R``: the box is a cube of half size ``0.125 R`` resting on a thin static table
under its whole path; each direction has its own box position.

The push starts from a *ready* pose: the hand already behind the box at push height (the robot is put
there, then the table and the box are placed; approaching from the neutral posture would sweep the hand
through the table, and planning that approach is another problem). The controlled point is a *hand point*
``h`` beyond the wrist along the forearm (the wrist target is the hand point minus ``h`` times the forearm
direction of the previous solution, a few fixed-point passes of the pose selector), so that the hand, not
the wrist, meets the box. The hand's surface is ahead of that point: the gap measured in PyBullet at the
ready pose (``Simulation`` closest points) gives the hand's extent along the push, and the hand point stops
that much short, so that the box moves the requested distance. The hand then backs off; the record holds
the box and hand per physics step (:class:`PushRecord`), which :class:`~kinretarget.actions.demo.ObjectDemo`
reads.
"""

from __future__ import annotations

import math
import time as wallclock
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Literal, get_args

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.options import choice

if TYPE_CHECKING:
    from kinretarget.actions.params import ActionParams
    from kinretarget.poses import PoseSelector
    from kinretarget.robots import Robot
    from kinretarget.sim.world import Simulation
    from kinretarget.trajectory import JointTrajectory

__all__ = [
    "PUSH_DIRECTIONS",
    "PushDirection",
    "PushRecord",
    "PushSetup",
    "direction_error",
    "learner_params",
    "plan_push",
    "push_setup",
    "run_push",
]

PushDirection = Literal["forward", "back", "left", "right"]
PUSH_DIRECTIONS: tuple[PushDirection, ...] = get_args(PushDirection)
_UNIT = {"forward": (1.0, 0.0, 0.0), "back": (-1.0, 0.0, 0.0), "left": (0.0, 1.0, 0.0), "right": (0.0, -1.0, 0.0)}
# per direction, in reach units: box centre from the shoulder, hand point beyond the wrist, the hand point's
# height above the box centre (in box half sizes), and the start gap behind the box (chosen on hoap)
# (no placement found for back on hoap: the hand that pulls the box towards the body must reach over and
# beyond it, and every ready pose tried touched the box or lost its valid poses; see docs/actions.md)
_PLACES: dict[str, tuple[tuple[float, float, float], float, float, float]] = {
    "forward": ((0.75, 0.0, -0.6), 0.22, 0.0, 0.1),
    "left": ((0.75, 0.0, -0.6), 0.22, 0.0, 0.1),
    "right": ((0.75, -0.1, -0.6), 0.15, 0.0, 0.1),
}
BOX_HALF = 0.125  #: the box's half size [reach]
MAX_DISTANCE = 0.25  #: the longest push [reach]
RATE = 100.0  #: frames per second of the planned push [Hz]
_DENSITY = 400.0  # [kg/m^3] a light wooden box
_FRICTION = 0.5  # box-table (PyBullet multiplies the two bodies' coefficients; the table's is 1)
_HAND_PASSES = 6
# [m] how far the ready pose may overlap the box's edge: the contact shift measured at the unshifted pose
# moves the hand across the face, and on hoap left / right that brings the hand's side 4-5 mm into the box's
# corner before the push (the box is nudged at the reset); measuring again from the shifted pose was worse
_GRAZE = 0.006


@dataclass(frozen=True)
class PushSetup:
    """Where the table and the box are for pushes of one robot's arm.

    Attributes:
        robot: the robot's name.
        side: the pushing arm.
        reach: the arm's reach ``R`` [m].
        box_half: the box's half size [m].
        box_mass: [kg].
        p_world_box: per direction, the box centre at rest [m].
        hand_offset: per direction, the hand point's distance beyond the wrist along the forearm [m].
        lift: per direction, the hand point's height above the box centre [m].
        gap: per direction, how far behind the box the hand point starts [m].
        max_distance: the longest push [m].
        extent: per direction, how far the hand's surface is ahead of the hand point along the push [m]
            (measured in PyBullet at the ready pose: the hand point travels ``gap - extent`` before contact).
        shift: per direction, ``(3,)`` [m] moving the hand path across the push so that the hand meets the
            box's face at its middle (measured there too) and does not turn it.
    """

    robot: str
    side: str
    reach: float
    box_half: float
    box_mass: float
    p_world_box: dict[str, np.ndarray]
    hand_offset: dict[str, float]
    lift: dict[str, float]
    gap: dict[str, float]
    max_distance: float
    extent: dict[str, float]
    shift: dict[str, np.ndarray]

    @property
    def directions(self) -> tuple[str, ...]:
        """The directions with a box position, in :data:`PUSH_DIRECTIONS` order."""
        return tuple(d for d in PUSH_DIRECTIONS if d in self.p_world_box)

    def direction(self, direction: str) -> np.ndarray:
        """The unit vector ``(3,)`` of ``direction`` in the world.

        Raises:
            UnknownNameError: not one of :attr:`directions` (the message lists them).
        """
        return np.array(_UNIT[choice("push direction", direction, self.directions)])


def push_setup(robot: Robot, side: str = "right", selector: PoseSelector | None = None) -> PushSetup:
    """The scene of ``robot``'s ``side`` arm, sized to its reach, with each direction's hand extent and
    contact shift measured in PyBullet at its ready pose.

    Raises:
        UnknownNameError: an arm the robot does not have.
        InvalidInputError: a ready pose that touches the table or the box, or that has no valid pose.
    """
    from kinretarget.options import SIDES
    from kinretarget.poses import PoseSelector

    side = choice("arm", side, tuple(s for s in SIDES if s in robot.arms))
    arm = robot.arms[side]
    R = float(arm.reach[1])
    mirror = np.array([1.0, 1.0 if side == "right" else -1.0, 1.0])  # a left arm's scene is mirrored
    half = BOX_HALF * R
    boxes = {d: np.asarray(arm.shoulder) + R * np.array(p[0]) * mirror for d, p in _PLACES.items()}
    nominal = PushSetup(
        robot.name, side, R, half, _DENSITY * (2 * half) ** 3, boxes,
        {d: p[1] * R for d, p in _PLACES.items()}, {d: p[2] * half for d, p in _PLACES.items()},
        {d: p[3] * R for d, p in _PLACES.items()}, MAX_DISTANCE * R,
        dict.fromkeys(_PLACES, 0.0), {d: np.zeros(3) for d in _PLACES},
    )  # fmt: skip
    selector = selector if selector is not None else PoseSelector(robot)
    # both from the unshifted ready pose: measured again from the shifted one, the hand's nearest point is
    # another part of it, and left / right pushes fell 30 % short (measured on hoap)
    measured = {d: _contact(nominal, robot, selector, d) for d in nominal.directions}
    extent = {d: m[0] for d, m in measured.items()}
    return replace(nominal, extent=extent, shift={d: m[1] for d, m in measured.items()})


def _ready_pose(setup: PushSetup, robot: Robot, selector: PoseSelector, direction: str) -> np.ndarray:
    """The configuration ``(nq,)`` of a push's first frame (it does not depend on the distance)."""
    from kinretarget.status import PoseStatus

    start = _hand_path(setup, direction, setup.gap[direction] - setup.extent[direction], setup.shift[direction])[:1]
    Q, flags = _poses(robot, selector, setup.side, start, setup.hand_offset[direction])
    if flags[0] & int(PoseStatus.HELD | PoseStatus.CLAMPED):
        raise InvalidInputError(f"{setup.robot}'s {setup.side} arm has no valid ready pose for a {direction} push")
    out: np.ndarray = Q[0]
    return out


def _contact(setup: PushSetup, robot: Robot, selector: PoseSelector, direction: str) -> tuple[float, np.ndarray]:
    """The hand's extent ahead of the hand point [m] and the shift ``(3,)`` [m] that centres its contact."""
    import pybullet as pb

    from kinretarget.sim.world import Simulation

    with Simulation(robot, base="fixed", self_collision=True) as sim:
        sim.reset(_ready_pose(setup, robot, selector, direction))
        table, box = _bodies(sim, setup, direction, setup.max_distance)
        c, d = sim.client, setup.direction(direction)
        nearest = [
            min(pb.getClosestPoints(sim.body.id, b, setup.reach, physicsClientId=c), key=lambda p: p[8])
            for b in (box, table)
        ]
    if min(p[8] for p in nearest) <= 0.0:
        raise InvalidInputError(f"{setup.robot}'s ready pose for a {direction} push touches the table or the box")
    off_centre = np.asarray(nearest[0][5]) - setup.p_world_box[direction]  # the hand's point nearest the box
    shift = -(off_centre - (off_centre @ d) * d) * np.array([1.0, 1.0, 0.0])  # across the push, level
    return setup.gap[direction] - float(nearest[0][8]), shift


def _minimum_jerk(n: int) -> np.ndarray:
    u = np.linspace(0.0, 1.0, n)[:, None]
    out: np.ndarray = (10.0 - 15.0 * u + 6.0 * u * u) * u**3
    return out


def _hand_path(setup: PushSetup, direction: str, travel: float, shift: np.ndarray) -> np.ndarray:
    """``(T, 3)`` the hand point's path [m]: from ``gap`` behind the box (moved by ``shift``), ``travel``
    along the push, then back off."""
    d = setup.direction(direction)
    start = setup.p_world_box[direction] - d * (setup.box_half + setup.gap[direction]) + shift
    start = start + np.array([0.0, 0.0, setup.lift[direction]])
    end = start + d * travel
    n = max(10, round(RATE * (0.5 + travel / (0.25 * setup.reach))))
    back = end - d * setup.gap[direction] * _minimum_jerk(30)
    return np.concatenate([start + (end - start) * _minimum_jerk(n), np.repeat(end[None], 20, axis=0), back])


def _poses(
    robot: Robot, selector: PoseSelector, side: str, hand: np.ndarray, offset: float
) -> tuple[np.ndarray, np.ndarray]:
    """Configurations ``(T, nq)`` putting the hand point on ``hand (T, 3)``, and the selector's flags."""
    arm = robot.arms[side]
    wrist = hand - offset * np.array([0.0, 0.0, -1.0])
    for _ in range(_HAND_PASSES):  # the forearm direction of the last solution moves the wrist target
        track = selector.track({side: wrist}, robot.q_neutral)
        W, E = arm.forward_fast(track.q[:, arm.q_index])
        u = (W - E) / np.linalg.norm(W - E, axis=1, keepdims=True)
        wrist = hand - offset * u
    return track.q, track.status[side]


def plan_push(
    setup: PushSetup, robot: Robot, direction: str, distance: float, selector: PoseSelector | None = None
) -> JointTrajectory:
    """The push of ``distance`` [m] in ``direction`` as a joint trajectory retimed to the robot's limits.

    Args:
        setup: the scene.
        robot: its robot.
        direction: one of :data:`PUSH_DIRECTIONS`.
        distance: how far the box should move [m], in ``(0, setup.max_distance]``.
        selector: the pose selector (default ``PoseSelector(robot)``).

    Raises:
        InvalidInputError: a distance out of range, or a push the arm cannot make with valid poses.
        UnknownNameError: an unknown direction.
    """
    from kinretarget.poses import PoseSelector
    from kinretarget.status import PoseStatus
    from kinretarget.timing import retime
    from kinretarget.trajectory import JointTrajectory

    setup.direction(direction)
    if not (isinstance(distance, (int, float)) and 0.0 < distance <= setup.max_distance * (1 + 1e-9)):
        raise InvalidInputError(
            f"push distance must be in (0, {setup.max_distance:.4f}] m for {setup.robot} (a quarter of its reach), "
            f"got {distance!r}"
        )
    selector = selector if selector is not None else PoseSelector(robot)
    travel = setup.gap[direction] - setup.extent[direction] + distance  # to the contact, then the push
    hand = _hand_path(setup, direction, travel, setup.shift[direction])
    Q, flags = _poses(robot, selector, setup.side, hand, setup.hand_offset[direction])
    bad = flags & int(PoseStatus.HELD | PoseStatus.CLAMPED) != 0
    if bad.any():
        raise InvalidInputError(
            f"{setup.robot}'s {setup.side} arm has no valid pose for {int(bad.sum())} frames of a {direction} push of "
            f"{distance:.3f} m: push less far"
        )
    t = np.arange(len(Q)) / RATE
    trajectory = JointTrajectory.from_configurations(robot, t, Q, flags[:, None].astype(np.int32), arms=(setup.side,))
    retimed, _ = retime(trajectory, robot)
    return retimed


@dataclass(frozen=True)
class PushRecord:
    """One push as the simulation saw it, every physics step.

    Attributes:
        direction: the push's direction; ``distance``: the one asked for [m].
        time: ``(N,)`` [s] on the push's clock.
        p_world_box: ``(N, 3)`` the box centre [m]; ``v_world_box``: its velocity [m/s].
        p_world_hand: ``(N, 3)`` the hand point [m] (from the realised joints).
        feasible: what the execution report says (self-collision, limits).
        clearance: the ready pose's distance to the box [m] (negative: it grazes the box's edge, at most
            6 mm, see the module docstring).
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


def _bodies(sim: Simulation, setup: PushSetup, direction: str, distance: float) -> tuple[int, int]:
    """The static table under the box's whole path and the box, in ``sim``'s client."""
    import pybullet as pb

    c, d, half = sim.client, setup.direction(direction), setup.box_half
    margin = 0.05 * setup.reach
    along, across = half + distance / 2 + margin, half + margin
    extent = np.abs(d) * along + (1 - np.abs(d)) * across
    box = setup.p_world_box[direction]
    centre = box + d * distance / 2
    top_shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[extent[0], extent[1], 0.005], physicsClientId=c)
    table = pb.createMultiBody(0, top_shape, -1, [centre[0], centre[1], box[2] - half - 0.005], physicsClientId=c)
    box_shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[half] * 3, physicsClientId=c)
    body = pb.createMultiBody(setup.box_mass, box_shape, -1, box.tolist(), physicsClientId=c)
    pb.changeDynamics(table, -1, lateralFriction=1.0, physicsClientId=c)
    pb.changeDynamics(body, -1, lateralFriction=_FRICTION, physicsClientId=c)
    return table, body


def run_push(
    setup: PushSetup, robot: Robot, direction: str, distance: float, selector: PoseSelector | None = None
) -> PushRecord:
    """Plan, then execute a push in PyBullet (DIRECT, fixed base, self-collision on) and record it.

    Raises:
        InvalidInputError: see :func:`plan_push`; or a ready pose that touches the box or the table.
    """
    import pybullet as pb

    from kinretarget.poses import PoseSelector
    from kinretarget.sim.execute import execute
    from kinretarget.sim.world import Simulation

    selector = selector if selector is not None else PoseSelector(robot)
    trajectory = plan_push(setup, robot, direction, distance, selector)
    with Simulation(robot, base="fixed", self_collision=True) as sim:
        c = sim.client
        sim.reset(trajectory.configurations(robot)[0])
        table, box = _bodies(sim, setup, direction, distance)
        to_table = min(p[8] for p in pb.getClosestPoints(sim.body.id, table, setup.reach, physicsClientId=c))
        to_box = min(p[8] for p in pb.getClosestPoints(sim.body.id, box, setup.reach, physicsClientId=c))
        if to_table <= 0.0 or to_box < -_GRAZE:
            raise InvalidInputError(
                f"{setup.robot}'s ready pose for a {direction} push is {to_table:.4f} m from the table and "
                f"{to_box:.4f} m from the box: it must clear the table and graze the box by at most {_GRAZE} m"
            )
        steps: list[tuple[float, tuple[float, ...], tuple[float, ...], tuple[float, ...]]] = []

        def record(step: int, t: float) -> None:
            p, _ = pb.getBasePositionAndOrientation(box, physicsClientId=c)
            v, _ = pb.getBaseVelocity(box, physicsClientId=c)
            q, _ = sim.state.joint_state()
            steps.append((t, p, v, tuple(q)))

        start = wallclock.perf_counter()
        run = execute(sim, trajectory, approach=0.05, hold=0.3, return_to_neutral=False, on_step=record)
        wall = wallclock.perf_counter() - start
        joints = np.array([s[3] for s in steps])
        hand = _hand_points(sim, robot, setup, direction, joints)
    times = np.array([s[0] for s in steps])
    return PushRecord(
        direction, float(distance), times, np.array([s[1] for s in steps]), np.array([s[2] for s in steps]), hand,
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


def learner_params(setup: PushSetup) -> ActionParams:
    """The learner's parameters scaled to the scene: a small robot's pushes are short and slow (hoap's 2 cm
    push peaks at about 3 cm/s, under the default 3 cm/s speed floor): the speed floor ``0.025 R``/s, one
    Gaussian every ``0.1 R`` of arc, a covariance floor of ``0.01 R``."""
    from kinretarget.actions.params import ActionParams, CoverParams, SegmentParams

    R = setup.reach
    return ActionParams(
        segment=SegmentParams(min_speed=0.025 * R), cover=CoverParams(arc_step=0.1 * R, covariance_floor=0.01 * R)
    )


def direction_error(record: PushRecord, setup: PushSetup) -> float:
    """The angle [rad] between the box's displacement and the push direction (``pi`` if it did not move)."""
    moved = record.moved
    norm = float(np.linalg.norm(moved[:2]))
    if norm == 0.0:
        return math.pi
    return float(np.arccos(np.clip(moved[:2] @ setup.direction(record.direction)[:2] / norm, -1.0, 1.0)))
