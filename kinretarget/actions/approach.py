"""The hand planned from the neutral posture to the box (issue 17 §1): a push that starts where the robot stands.

A push (:func:`~kinretarget.actions.scene.plan_push`) starts from a *ready* pose, the hand behind the box
at push height. Getting there from the neutral posture is a motion planning problem: the arm hangs below
the table's top, so a straight joint-space swing sweeps the hand through the table's edge, and a straight
lift of the hand next to the body leaves the arm's valid poses. Three small pieces:

- :func:`scene_boxes`: the table and the box of a push as boxes in the world (the same ones
  :func:`~kinretarget.actions.scene.place_bodies` puts into PyBullet);
- :class:`SceneCollision`: the pose selector's self-collision check plus the pushing arm's collision
  geometry against those boxes (coal, with a margin), with the interface
  :func:`~kinretarget.transitions.free_path` plans with;
- :func:`plan_approach`: neutral to a *pre-ready* pose (the ready pose backed off from the box along the
  push and raised), a collision-free joint-space path (RRT-Connect in the arm's joints, shortcut), then the
  hand on a straight line down and in to the ready pose (the pose selector, valid poses), retimed to the
  joints' limits. :func:`plan_reach_and_push` puts it in front of the push.

Why a pre-ready pose: the ready pose is closer to the box than any useful margin (a left or right push's
hand grazes the box's edge by up to :data:`~kinretarget.actions.scene.GRAZE`), so the planner cannot end
there; the last few centimetres are the hand's own straight line, which the pose selector solves like the
push itself and which :func:`plan_approach` checks against the table with the same margin.
"""

from __future__ import annotations

import itertools
import math
import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from kinretarget.errors import InvalidInputError

if TYPE_CHECKING:
    from kinretarget.actions.scene import PushSetup
    from kinretarget.collision import SelfCollision
    from kinretarget.poses import PoseSelector
    from kinretarget.robots import Robot
    from kinretarget.trajectory import JointTrajectory

__all__ = [
    "APPROACH_MARGIN",
    "LEAD_INS",
    "LEAD_IN_FRAMES",
    "SceneBox",
    "SceneCollision",
    "approachable",
    "plan_approach",
    "plan_reach_and_push",
    "scene_boxes",
]

#: the distance the pushing arm keeps from the table and the box while it approaches [reach]: the position
#: controller lags the plan by a few hundredths of a radian in PyBullet, a centimetre at the hand of hoap
APPROACH_MARGIN = 0.05
#: the pre-ready hand point from the ready one, tried in turn: (away from the box, up) [reach]
LEAD_INS: tuple[tuple[float, float], ...] = (
    (0.15, 0.1), (0.1, 0.1), (0.0, 0.15), (0.1, 0.0), (0.2, 0.0), (0.05, 0.15), (0.0, 0.25), (0.2, 0.2),
)  # fmt: skip
#: how much closer than the ready pose the lead-in may come to the table or the box [reach] (the hand's
#: surface turns as it arrives: 0.1 mm on hoap's forward push; the push itself then comes closer still)
_DIP = 0.01
#: frames of the hand's line from the pre-ready pose to the ready pose, both included (0.4 s at 100 Hz)
LEAD_IN_FRAMES = 40


@dataclass(frozen=True)
class SceneBox:
    """A static box of the scene.

    Attributes:
        name: ``"table"`` or ``"box"``.
        p_world_centre: ``(3,)`` its centre [m] (axis-aligned in the world).
        half: ``(3,)`` its half extents [m].
    """

    name: str
    p_world_centre: np.ndarray
    half: np.ndarray


def scene_boxes(setup: PushSetup, direction: str, distance: float) -> tuple[SceneBox, SceneBox]:
    """The table under the box's whole path of ``distance`` [m] and the box at rest, for a ``direction`` push."""
    d, half = setup.direction(direction), setup.box_half
    margin = 0.05 * setup.reach
    along, across = half + distance / 2 + margin, half + margin
    extent = np.abs(d) * along + (1 - np.abs(d)) * across
    box = np.asarray(setup.p_world_box[direction], dtype=float)
    centre = box + d * distance / 2
    table = SceneBox("table", np.array([centre[0], centre[1], box[2] - half - 0.005]), np.array([*extent[:2], 0.005]))
    return table, SceneBox("box", box.copy(), np.full(3, half))


#: Each checker's arm shapes (joint, placement, convex hull) per side: building talos' hulls costs ~0.2 s, and
#: every push plans with a new :class:`SceneCollision` on the same checker (entries go with their checker).
_ARM_SHAPES: weakref.WeakKeyDictionary[SelfCollision, dict[str, list[tuple[int, Any, Any]]]] = (
    weakref.WeakKeyDictionary()
)


def _arm_shapes(checker: SelfCollision, side: str) -> list[tuple[int, Any, Any]]:
    """The collision shapes that move with arm ``side``: (parent joint, placement, convex hull or shape)."""
    from kinretarget.shapes import convex_hull

    by_side = _ARM_SHAPES.setdefault(checker, {})
    if side not in by_side:
        robot = checker.robot
        first = robot.arms[side].joint_ids[0]
        moved = {j for j in range(robot.model.njoints) if first in list(robot.model.supports[j])}
        by_side[side] = [
            (int(o.parentJoint), o.placement, convex_hull(o.geometry) or o.geometry)
            for o in robot.collision_model.geometryObjects
            if o.parentJoint in moved
        ]
    return by_side[side]


class SceneCollision:
    """Self-collision (the pose selector's check) or one arm's geometry within ``margin`` of a scene box.

    It has what :func:`~kinretarget.transitions.free_path` needs (``robot``, ``in_collision``,
    ``in_collision_batch``). The arm's meshes are taken as their convex hulls (which contain them: the
    check stays conservative, and GJK on a hull and a box is ten times faster than on the mesh's triangles on
    talos); only the arm is checked against the boxes, since the rest of the robot does not move while it
    pushes. Not thread-safe: it keeps Pinocchio data.

    Args:
        checker: the self-collision check.
        side: the moving arm.
        boxes: the scene's static boxes.
        margin: the distance the arm keeps from them [m].

    Raises:
        InvalidInputError: a negative or non-finite margin.
    """

    def __init__(self, checker: SelfCollision, side: str, boxes: tuple[SceneBox, ...], margin: float) -> None:
        import coal

        if not (math.isfinite(margin) and margin >= 0.0):
            raise InvalidInputError(f"margin must be a finite distance >= 0 [m], got {margin!r}")
        robot = checker.robot
        self.robot = robot
        self.checker = checker
        self.margin = float(margin)
        self._shapes = _arm_shapes(checker, side)
        self._data = robot.model.createData()
        self._boxes = [
            (coal.Box(*(2.0 * b.half)), coal.Transform3s(np.eye(3), np.asarray(b.p_world_centre, dtype=float)))
            for b in boxes
        ]
        self._request = coal.CollisionRequest()
        self._request.security_margin = self.margin

    def _placed(self, q: np.ndarray) -> list[tuple[Any, Any]]:
        """Each arm shape and its world placement (a coal transform) at ``q`` ``(nq,)``."""
        import coal
        import pinocchio as pin

        pin.forwardKinematics(self.robot.model, self._data, np.asarray(q, dtype=float))
        out = []
        for joint, placement, shape in self._shapes:
            M = self._data.oMi[joint] * placement
            out.append((shape, coal.Transform3s(M.rotation, M.translation)))
        return out

    def touches_scene(self, q: np.ndarray) -> bool:
        """Whether the arm is within the margin of a scene box at ``q`` ``(nq,)``."""
        import coal

        for shape, T in self._placed(q):
            for box, T_world_box in self._boxes:
                if coal.collide(shape, T, box, T_world_box, self._request, coal.CollisionResult()):
                    return True
        return False

    def distances(self, q: np.ndarray) -> np.ndarray:
        """``(boxes,)`` the smallest distance [m] between the arm and each scene box at ``q`` ``(nq,)``
        (negative: inside)."""
        import coal

        out = np.full(len(self._boxes), math.inf)
        for shape, T in self._placed(q):
            for j, (box, T_world_box) in enumerate(self._boxes):
                d = coal.distance(shape, T, box, T_world_box, coal.DistanceRequest(), coal.DistanceResult())
                out[j] = min(out[j], float(d))
        return out

    def clearance(self, q: np.ndarray) -> float:
        """The smallest distance [m] between the arm and the scene's boxes at ``q`` ``(nq,)``."""
        return float(self.distances(q).min())

    def in_collision(self, q: np.ndarray) -> bool:
        """Whether ``q`` ``(nq,)`` self-collides or touches the scene."""
        return bool(self.checker.in_collision(q)) or self.touches_scene(np.asarray(q, dtype=float))

    def in_collision_batch(self, Q: np.ndarray) -> np.ndarray:
        """:meth:`in_collision` of each row of ``Q`` ``(N, nq)``: ``(N,)`` booleans."""
        Q = np.asarray(Q, dtype=float)
        hit = np.asarray(self.checker.in_collision_batch(Q), dtype=bool).copy()
        for i in np.flatnonzero(~hit):
            hit[i] = self.touches_scene(Q[i])
        return hit


def approachable(
    setup: PushSetup,
    robot: Robot,
    direction: str,
    distance: float,
    selector: PoseSelector | None = None,
    margin: float | None = None,
) -> bool:
    """Whether the table and the box of a ``direction`` push of ``distance`` [m] keep ``margin`` [m] (default
    :data:`APPROACH_MARGIN` of the reach) from the neutral arm, which :func:`plan_approach` needs: a long
    back push's table reaches under the hanging arm (hoap: beyond 0.19 R; talos: every back push of its
    placement)."""
    from kinretarget.poses import PoseSelector

    selector = selector if selector is not None else PoseSelector(robot)
    margin = APPROACH_MARGIN * setup.reach if margin is None else float(margin)
    scene = SceneCollision(_self_check(selector), setup.side, scene_boxes(setup, direction, distance), 0.0)
    return scene.clearance(robot.q_neutral) >= margin


def _self_check(selector: PoseSelector) -> SelfCollision:
    """The selector's self-collision check (built with it)."""
    if selector.checker is None:  # pragma: no cover - a PoseSelector builds its checker when it is made
        raise InvalidInputError("the pose selector has no collision checker")
    return selector.checker


def _lead_in(
    setup: PushSetup,
    robot: Robot,
    selector: PoseSelector,
    direction: str,
    q_ready: np.ndarray,
    offset: tuple[float, float],
) -> tuple[np.ndarray, np.ndarray]:
    """The lead-in from the pre-ready pose to ``q_ready`` ``(nq,)``: configurations ``(L, nq)`` ending at
    ``q_ready`` and the selector's flags ``(L,)``. Solved backwards from the ready pose, so that it joins the
    push on the same elbow branch."""
    from kinretarget.actions.scene import _minimum_jerk, _poses

    arm = robot.arms[setup.side]
    W, E = arm.forward_fast(q_ready[arm.q_index][None])
    u = (W[0] - E[0]) / np.linalg.norm(W[0] - E[0])
    ready = W[0] + setup.hand_offset[direction] * u  # the hand point of the push's first frame
    away = -setup.direction(direction) * offset[0] + np.array([0.0, 0.0, offset[1]])
    hand = ready + setup.reach * away * _minimum_jerk(LEAD_IN_FRAMES)  # from the ready pose outwards
    swivel = setup.swivel[direction]
    if math.isnan(swivel):  # the ready pose's own: nearest-previous would let the elbow drift off it
        from kinretarget.ik.refine import swivel_angles

        swivel = float(swivel_angles(np.asarray(arm.shoulder)[None], E, W)[0])
    q, status = _poses(robot, selector, setup.side, hand, setup.hand_offset[direction], swivel, q_ready, u)
    # the first frame is the ready pose solved again, which the fixed-point passes may leave a few
    # hundredths of a radian off q_ready: q_ready itself ends the lead-in
    Q = np.concatenate([np.asarray(q)[:0:-1], q_ready[None]])
    flags = np.asarray(status)
    return Q, np.concatenate([flags[:0:-1], flags[:1] * 0])


def _choose_lead_in(
    setup: PushSetup,
    robot: Robot,
    selector: PoseSelector,
    direction: str,
    q_ready: np.ndarray,
    scene: SceneCollision,
    margin: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The first of :data:`LEAD_INS` whose poses are all valid, whose pre-ready pose keeps ``margin`` [m]
    from the table and the box, and that comes no closer to either than the ready pose itself does or
    ``margin``, whichever is less (the ready pose may graze the box by design)."""
    from kinretarget.status import PoseStatus

    floors = np.minimum(margin, scene.distances(q_ready)) - _DIP * setup.reach
    tried: list[str] = []
    for offset in LEAD_INS:
        Q, flags = _lead_in(setup, robot, selector, direction, q_ready, offset)
        if (flags & int(PoseStatus.HELD | PoseStatus.CLAMPED)).any():
            tried.append(f"{offset}: no valid pose")
            continue
        near = np.min([scene.distances(q) for q in Q], axis=0)
        start = scene.clearance(Q[0])
        if (near >= floors).all() and start >= margin:
            return Q, flags
        tried.append(f"{offset}: {float(near.min()):.4f} m from the scene, the pre-ready pose {start:.4f} m")
    raise InvalidInputError(
        f"{setup.robot}'s {setup.side} arm has no lead-in to a {direction} push that keeps {margin:.4f} m from "
        f"the table and the box (tried (away, up) [reach] {'; '.join(tried)})"
    )


def plan_approach(
    setup: PushSetup,
    robot: Robot,
    direction: str,
    distance: float,
    q_ready: np.ndarray,
    selector: PoseSelector | None = None,
    *,
    margin: float | None = None,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """The arm from the neutral posture to the ready pose ``q_ready`` ``(nq,)`` of a ``direction`` push of
    ``distance`` [m], clear of the table and the box (see the module docstring): configurations ``(K, nq)``
    from ``robot.q_neutral`` to ``q_ready`` and their flags ``(K,)``
    (:attr:`~kinretarget.status.PoseStatus.DETOUR` on the planned path, no joint changing more than
    0.02 rad between two of its frames).

    Args:
        setup: the scene.
        robot: its robot.
        direction: the push's direction.
        distance: the push's distance [m] (the table is laid under the box's path).
        q_ready: the push's first configuration (:func:`~kinretarget.actions.scene.plan_push`).
        selector: the pose selector (default ``PoseSelector(robot)``).
        margin: the distance kept from the table and the box [m] (default :data:`APPROACH_MARGIN` of the
            reach).
        seed: the planner's random seed (the plan is deterministic for a seed).

    Raises:
        InvalidInputError: a distance out of range, a ``q_ready`` that is not a finite configuration, the
            table within the margin of the neutral arm (a long back push: its table reaches under the
            hanging arm), no lead-in (:data:`LEAD_INS`), or no free path.
        UnknownNameError: an unknown direction.
    """
    from kinretarget.poses import PoseSelector
    from kinretarget.status import PoseStatus
    from kinretarget.transitions import free_path

    setup.direction(direction)
    if not (isinstance(distance, int | float) and 0.0 < distance <= setup.max_distance * (1 + 1e-9)):
        raise InvalidInputError(f"push distance must be in (0, {setup.max_distance:.4f}] m, got {distance!r}")
    q_ready = np.asarray(q_ready, dtype=float)
    if q_ready.shape != (robot.model.nq,) or not np.isfinite(q_ready).all():
        raise InvalidInputError(f"q_ready must be a finite configuration ({robot.model.nq},) of {robot.name}")
    selector = selector if selector is not None else PoseSelector(robot)
    margin = APPROACH_MARGIN * setup.reach if margin is None else float(margin)
    scene = SceneCollision(_self_check(selector), setup.side, scene_boxes(setup, direction, distance), margin)
    at_rest = scene.clearance(robot.q_neutral)
    if at_rest < margin:
        raise InvalidInputError(
            f"the table and the box of a {distance:.4f} m {direction} push are {at_rest:.4f} m from "
            f"{setup.robot}'s neutral arm, within the approach's {margin:.4f} m: push less far, or start from "
            "the ready pose (plan_push)"
        )
    lead_Q, lead_flags = _choose_lead_in(setup, robot, selector, direction, q_ready, scene, margin)
    path = free_path(scene, robot.q_neutral.copy(), lead_Q[0], seed=seed, max_samples=4000)
    if path is None:
        raise InvalidInputError(
            f"no collision-free path found from {setup.robot}'s neutral posture to the pre-ready pose of a "
            f"{direction} push (margin {margin:.4f} m): try another seed or a smaller margin"
        )
    planned = _densify(path, 0.02)
    Q = np.concatenate([planned, lead_Q[1:]])
    # the whole approach is a move inserted before the push: the ready pose (the push's) is the first unflagged
    flags = np.concatenate([np.full(len(planned), int(PoseStatus.DETOUR)), lead_flags[1:-1] | int(PoseStatus.DETOUR)])
    flags = np.concatenate([flags, lead_flags[-1:]])
    return Q, flags


def _densify(path: np.ndarray, step: float) -> np.ndarray:
    """The waypoints ``path (K, nq)`` with samples in between, no joint changing more than ``step`` [rad]."""
    out = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(math.ceil(float(np.abs(b - a).max()) / step), 1)
        out.append(a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a))
    return np.concatenate(out)


def plan_reach_and_push(
    setup: PushSetup, robot: Robot, direction: str, distance: float, selector: PoseSelector | None = None
) -> JointTrajectory:
    """:func:`plan_approach` then :func:`~kinretarget.actions.scene.plan_push`: a push of ``distance`` [m]
    that starts at the neutral posture, as one trajectory retimed to the joints' limits.

    Raises:
        InvalidInputError: see :func:`plan_approach` and :func:`~kinretarget.actions.scene.plan_push`.
    """
    from kinretarget.actions.scene import RATE, plan_push
    from kinretarget.poses import PoseSelector
    from kinretarget.timing import retime
    from kinretarget.trajectory import JointTrajectory

    selector = selector if selector is not None else PoseSelector(robot)
    push = plan_push(setup, robot, direction, distance, selector)
    Q_push = push.configurations(robot)
    Q_approach, flags = plan_approach(setup, robot, direction, distance, Q_push[0], selector)
    Q = np.concatenate([Q_approach, Q_push[1:]])
    status = np.concatenate([flags[:, None], push.status[1:]]).astype(np.int32)
    # the push's steps keep the durations its retiming gave them; the approach's are retimed here
    time = np.concatenate(
        [np.arange(len(Q_approach)) / RATE, (len(Q_approach) - 1) / RATE + push.time[1:] - push.time[0]]
    )
    retimed, _ = retime(JointTrajectory.from_configurations(robot, time, Q, status, arms=(setup.side,)), robot)
    return retimed
