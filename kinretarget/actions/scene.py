"""A robot pushing a box on a table in PyBullet (issue 17 §1): where things are, and the push as a plan.

A fixed-base robot pushes a box with one hand, forward (+x), back (-x, towards the robot), left (+y) or
right (-y), by a requested distance. Everything is sized by the arm's reach ``R``: the box is a cube of half
size ``0.125 R`` resting on a thin static table under its whole path; each direction has its own box
position (:func:`push_setup`).

The push starts from a *ready* pose: the hand already behind the box at push height (the robot is put
there, then the table and the box are placed; :mod:`kinretarget.actions.approach` plans the way there from
the neutral posture, around the table). The controlled point is a *hand point*
``h`` beyond the wrist along the forearm (the wrist target is the hand point minus ``h`` times the forearm
direction of the previous solution, a few fixed-point passes of the pose selector), so that the hand, not
the wrist, meets the box. The hand's surface is ahead of that point: the gap measured in PyBullet at the
ready pose (``Simulation`` closest points) gives the hand's extent along the push, and the hand point stops
that much short; the gap left at the end of the longest push stretches the travel (the forearm turns as the
hand goes), so that the box moves the requested distance. The hand then backs off.
:func:`~kinretarget.actions.push.run_push` executes and records a push.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Literal, get_args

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
    "GRAZE",
    "PHYSICS_STEP",
    "PLACEMENTS",
    "PUSH_DIRECTIONS",
    "ROBOT_PLACEMENTS",
    "Placement",
    "PushDirection",
    "PushSetup",
    "learner_params",
    "place_bodies",
    "plan_push",
    "push_setup",
    "push_simulation",
]

PushDirection = Literal["forward", "back", "left", "right"]
PUSH_DIRECTIONS: tuple[PushDirection, ...] = get_args(PushDirection)
_UNIT = {"forward": (1.0, 0.0, 0.0), "back": (-1.0, 0.0, 0.0), "left": (0.0, 1.0, 0.0), "right": (0.0, -1.0, 0.0)}


@dataclass(frozen=True)
class Placement:
    """Where the box and the hand are for one push direction, in units of the arm's reach ``R`` (a right
    arm's; a left arm's scene is its mirror image).

    Attributes:
        box: the box centre from the shoulder ``(x, y, z)`` [R].
        hand_offset: the hand point beyond the wrist along the forearm [R].
        lift: the hand point's height above the box centre [box half sizes].
        gap: how far behind the box the hand point starts [R].
        swivel: the elbow's wanted swivel [rad] (NaN: the pose selector's own, nearest the previous pose).
    """

    box: tuple[float, float, float]
    hand_offset: float
    lift: float
    gap: float = 0.1
    swivel: float = math.nan


#: The placements chosen on hoap (the default for every robot). Back: the hand reaches beyond the box and
#: pulls it in, so its forearm crosses above the box: with the elbow raised high and out (-2.4 rad) and the
#: hand on the box's upper half the forearm clears the box's top edge; every other placement tried touched
#: the box (docs/actions.md).
PLACEMENTS: dict[str, Placement] = {
    "forward": Placement((0.75, 0.0, -0.6), 0.22, 0.0),
    "back": Placement((0.55, -0.2, -0.5), 0.1, 0.9, 0.15, -2.4),
    "left": Placement((0.75, 0.0, -0.6), 0.22, 0.0),
    "right": Placement((0.75, -0.1, -0.6), 0.15, 0.0),
}
#: Per robot, its own placements instead of :data:`PLACEMENTS` (chosen on that robot; a direction left out
#: has no placement on it). talos: its gripper
#: hangs about 0.2 m below the wrist frame, so the hand point rides 1.5-2 box half sizes above the box centre
#: and the gripper's fingers meet the box (at hoap's heights every ready pose touched the table).
ROBOT_PLACEMENTS: dict[str, dict[str, Placement]] = {
    "talos": {
        "forward": Placement((0.6, -0.15, -0.6), 0.0, 2.0),
        "back": Placement((0.5, -0.15, -0.6), 0.1, 1.5, 0.15, -2.4),
        "left": Placement((0.6, 0.0, -0.8), 0.1, 1.5),
        "right": Placement((0.6, -0.15, -0.8), 0.1, 2.0),
    },
}
_MIRRORED = {"left": "right", "right": "left"}
BOX_HALF = 0.125  #: the box's half size [reach]
MAX_DISTANCE = 0.25  #: the longest push [reach]
RATE = 100.0  #: frames per second of the planned push [Hz]
#: the push scene's physics step [s]: half PyBullet's default 1/240 s rate; on hoap's 12 pushes the box moved
#: the same distances within 2 % of the pushed distance but one (+17 % at 1/240 s, -7 % here), 0.3-6 deg off
#: the direction either way, in 60 % of the wall time (docs/actions.md)
PHYSICS_STEP = 1.0 / 120.0
_DENSITY = 400.0  # [kg/m^3] a light wooden box
_FRICTION = 0.3  # box-table (PyBullet multiplies the two bodies' coefficients; the table's is 1)
_HAND_PASSES = 6
# [m] how far the ready pose may overlap the box's edge: the contact shift measured at the unshifted pose
# moves the hand across the face, and on hoap left / right that brings the hand's side 4-5 mm into the box's
# corner before the push (the box is nudged at the reset); measuring again from the shifted pose was worse
GRAZE = 0.006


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
        swivel: per direction, the elbow's wanted swivel [rad] (0: lowest on its circle, pi: highest; NaN:
            the pose selector's own, nearest the previous pose).
        stretch: per direction, the factor on the hand point's travel that makes the hand's surface reach
            the box's final place (measured at the end of the longest push; 1: none).
        calibration: per direction, ``(u, v)``: a push planned for ``D`` moved the box ``u + v D`` [m, -] in
            the simulation (:func:`~kinretarget.actions.push.calibrate`); a request is planned for
            ``(D - u) / v``. ``(0, 1)``: not calibrated.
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
    swivel: dict[str, float]
    stretch: dict[str, float]
    calibration: dict[str, tuple[float, float]]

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


def push_setup(
    robot: Robot,
    side: str = "right",
    selector: PoseSelector | None = None,
    placements: Mapping[str, Placement] | None = None,
) -> PushSetup:
    """The scene of ``robot``'s ``side`` arm, sized to its reach, with each direction's hand extent,
    contact shift and travel stretch measured in PyBullet.

    Args:
        robot: the robot.
        side: the pushing arm.
        selector: the pose selector (default ``PoseSelector(robot)``).
        placements: per direction (a subset of :data:`PUSH_DIRECTIONS`), where the box and the hand are;
            default: the robot's :data:`ROBOT_PLACEMENTS`, else :data:`PLACEMENTS`.

    Raises:
        UnknownNameError: an arm the robot does not have, or a direction that is not a push direction.
        InvalidInputError: a ready pose that touches the table or the box, or that has no valid pose.
    """
    from kinretarget.options import SIDES
    from kinretarget.poses import PoseSelector

    side = choice("arm", side, tuple(s for s in SIDES if s in robot.arms))
    if placements is None:
        placements = ROBOT_PLACEMENTS.get(robot.name, PLACEMENTS)
    for d in placements:
        choice("push direction", d, PUSH_DIRECTIONS)
    arm = robot.arms[side]
    R = float(arm.reach[1])
    mirror = np.array([1.0, 1.0 if side == "right" else -1.0, 1.0])  # a left arm's scene is mirrored
    # ... so its left push is the mirror image of the right arm's right push (outwards), and so on
    places = {d: placements[_MIRRORED.get(d, d) if side == "left" else d] for d in placements}
    half = BOX_HALF * R
    nominal = PushSetup(
        robot.name, side, R, half, _DENSITY * (2 * half) ** 3,
        {d: np.asarray(arm.shoulder) + R * np.array(p.box) * mirror for d, p in places.items()},
        {d: p.hand_offset * R for d, p in places.items()}, {d: p.lift * half for d, p in places.items()},
        {d: p.gap * R for d, p in places.items()}, MAX_DISTANCE * R,
        dict.fromkeys(places, 0.0), {d: np.zeros(3) for d in places},
        {d: p.swivel * mirror[1] for d, p in places.items()}, dict.fromkeys(places, 1.0),
        dict.fromkeys(places, (0.0, 1.0)),
    )  # fmt: skip
    selector = selector if selector is not None else PoseSelector(robot)
    with push_simulation(robot) as sim:
        # both from the unshifted ready pose: measured again from the shifted one, the hand's nearest point
        # is another part of it, and left / right pushes fell 30 % short (measured on hoap)
        measured = {d: _contact(sim, nominal, robot, selector, d) for d in nominal.directions}
        setup = replace(
            nominal, extent={d: m[0] for d, m in measured.items()}, shift={d: m[1] for d, m in measured.items()}
        )
        return replace(setup, stretch={d: _stretch(sim, setup, robot, selector, d) for d in setup.directions})


def _ready_pose(setup: PushSetup, robot: Robot, selector: PoseSelector, direction: str) -> np.ndarray:
    """The configuration ``(nq,)`` of a push's first frame (it does not depend on the distance)."""
    from kinretarget.status import PoseStatus

    start = _hand_path(setup, direction, setup.gap[direction] - setup.extent[direction], setup.shift[direction])[:1]
    Q, flags = _poses(robot, selector, setup.side, start, setup.hand_offset[direction], setup.swivel[direction])
    if flags[0] & int(PoseStatus.HELD | PoseStatus.CLAMPED):
        raise InvalidInputError(f"{setup.robot}'s {setup.side} arm has no valid ready pose for a {direction} push")
    out: np.ndarray = Q[0]
    return out


def _nearest(sim: Simulation, setup: PushSetup, direction: str, q: np.ndarray, distance: float) -> list[Any]:
    """PyBullet's closest points between the robot at ``q (nq,)`` and the box (moved ``distance`` [m] along
    the push), then the table; the bodies are removed after."""
    import pybullet as pb

    c = sim.client
    sim.reset(q)
    moved = {**setup.p_world_box, direction: setup.p_world_box[direction] + setup.direction(direction) * distance}
    table, box = place_bodies(sim, replace(setup, p_world_box=moved), direction, setup.max_distance - distance)
    try:
        return [
            min(pb.getClosestPoints(sim.body.id, b, setup.reach, physicsClientId=c), key=lambda p: p[8])
            for b in (box, table)
        ]
    finally:
        pb.removeBody(box, physicsClientId=c)
        pb.removeBody(table, physicsClientId=c)


def _contact(
    sim: Simulation, setup: PushSetup, robot: Robot, selector: PoseSelector, direction: str
) -> tuple[float, np.ndarray]:
    """The hand's extent ahead of the hand point [m] and the shift ``(3,)`` [m] that centres its contact."""
    d = setup.direction(direction)
    nearest = _nearest(sim, setup, direction, _ready_pose(setup, robot, selector, direction), 0.0)
    if min(p[8] for p in nearest) <= 0.0:
        raise InvalidInputError(f"{setup.robot}'s ready pose for a {direction} push touches the table or the box")
    off_centre = np.asarray(nearest[0][5]) - setup.p_world_box[direction]  # the hand's point nearest the box
    shift = -(off_centre - (off_centre @ d) * d) * np.array([1.0, 1.0, 0.0])  # across the push, level
    return setup.gap[direction] - float(nearest[0][8]), shift


def _stretch(sim: Simulation, setup: PushSetup, robot: Robot, selector: PoseSelector, direction: str) -> float:
    """How much farther than planned the hand point must go (a factor): at the end of the longest push the
    hand's surface is a few millimetres short of where the box's face should be, since the forearm turns as
    the hand goes and the hand's extent along the push changes with it (right pushes on hoap: 5 mm of 55,
    which was the whole of their 11 % shortfall). Taken as growing with the travel."""
    travel = setup.gap[direction] - setup.extent[direction] + setup.max_distance
    hand = _hand_path(setup, direction, travel, setup.shift[direction])
    Q, _ = _poses(robot, selector, setup.side, hand, setup.hand_offset[direction], setup.swivel[direction])
    deepest = int(np.argmax(hand @ setup.direction(direction)))
    short = float(_nearest(sim, setup, direction, Q[deepest], setup.max_distance)[0][8])
    if not -0.5 * travel < short < 0.5 * travel:
        raise InvalidInputError(
            f"{setup.robot}'s hand ends a {direction} push {short:+.4f} m from the box's face after {travel:.4f} m: "
            "its placement does not make a push"
        )
    return 1.0 / (1.0 - short / travel)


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
    robot: Robot,
    selector: PoseSelector,
    side: str,
    hand: np.ndarray,
    offset: float,
    swivel: float,
    q_start: np.ndarray | None = None,
    forearm: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Configurations ``(T, nq)`` putting the hand point on ``hand (T, 3)`` (the elbow at ``swivel`` [rad]
    where it is not NaN), and the selector's flags; the track starts from ``q_start`` (default neutral),
    the first wrist targets take the forearm along ``forearm (3,)`` (default down)."""
    arm = robot.arms[side]
    q_start = robot.q_neutral if q_start is None else q_start
    wrist = hand - offset * (np.array([0.0, 0.0, -1.0]) if forearm is None else forearm)
    wanted = {side: np.full(hand.shape[0], swivel)}
    for _ in range(_HAND_PASSES):  # the forearm direction of the last solution moves the wrist target
        track = selector.track({side: wrist}, q_start, wanted)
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
    u, v = setup.calibration[direction]
    planned = (distance - u) / v  # what the calibration says moves the box ``distance``
    # to the contact, then the push, stretched by what the hand's turning surface gives away
    travel = (setup.gap[direction] - setup.extent[direction] + planned) * setup.stretch[direction]
    hand = _hand_path(setup, direction, travel, setup.shift[direction])
    Q, flags = _poses(robot, selector, setup.side, hand, setup.hand_offset[direction], setup.swivel[direction])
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


def place_bodies(sim: Simulation, setup: PushSetup, direction: str, distance: float) -> tuple[int, int]:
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


def push_simulation(robot: Robot, time_step: float = PHYSICS_STEP) -> Simulation:
    """A simulation for pushes (DIRECT, fixed base, self-collision on, physics step ``time_step`` [s]): one
    serves a whole scene, since loading the robot costs more than a short push's physics (0.1 s on hoap).
    Use it as a context manager."""
    from kinretarget.sim.world import Simulation

    return Simulation(robot, base="fixed", self_collision=True, time_step=time_step)


def learner_params(setup: PushSetup) -> ActionParams:
    """The learner's parameters scaled to the scene: a small robot's pushes are short and slow (hoap's 2 cm
    push peaks at about 3 cm/s, under the default 3 cm/s speed floor): the speed floor ``0.025 R``/s, one
    Gaussian every ``0.1 R`` of arc, a covariance floor of ``0.01 R``."""
    from kinretarget.actions.params import ActionParams, CoverParams, SegmentParams

    R = setup.reach
    return ActionParams(
        segment=SegmentParams(min_speed=0.025 * R), cover=CoverParams(arc_step=0.1 * R, covariance_floor=0.01 * R)
    )
