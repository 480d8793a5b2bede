"""Poses the arms can hold against gravity within their joints' effort limits.

Timing cannot make a pose holdable: gravity's torque does not depend on how fast the arm gets there. Where
the demonstrator holds an arm out at shoulder height, a robot with weak shoulders (talos: 22 N m on its
shoulder roll against ~30 N m of gravity with the arm stretched sideways) sags in PyBullet up to 1.7 rad
below the plan, and a sagging arm grazes the body.

:func:`hold_against_gravity` replaces each such arm pose by a holdable one: the joints of the arm's
chain (the shoulder's joint and every joint below it that has an effort limit) may need at most
``fraction`` of their effort limits for gravity alone. It first tries other swivels at the same wrist
point, then moves the wrist point: turned about the shoulder in steps of ``step`` [rad], down towards
the direction of gravity or up away from it (an arm held out sideways is relieved by either, one raised
above the shoulder by going further up), up to ``max_turn``, and drawn in towards the shoulder down to
``min_scale`` of its distance (a stretched arm needs more torque than a bent one). The wrist points are
tried nearest first, until one has a pose that is holdable, inside the joint limits, free of
self-collision; of those it takes the one nearest the previous and the next frame's poses. Where that one
steps farther in a joint than the frame's own steps did plus 0.1 rad, the first pose within that bound at
a wrist point at most 3 cm farther is taken instead, if there is one. The frames
it changes carry :attr:`~kinretarget.status.PoseStatus.GRAVITY`; a frame with no such pose keeps its pose
and is reported.

The torques are Pinocchio's generalised gravity (``pinocchio.computeGeneralizedGravity``) of the
fixed-base model, the same model :func:`kinretarget.timing.joint_torques` and the executor use.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from kinretarget.errors import InvalidInputError
from kinretarget.status import PoseStatus
from kinretarget.timing import effort_limited_joints
from kinretarget.trajectory import JointTrajectory

if TYPE_CHECKING:
    from kinretarget.arms import Arm
    from kinretarget.collision import SelfCollision
    from kinretarget.robots import Robot
    from kinretarget.transitions import ConfigurationCheck

__all__ = ["Holdable", "Holding", "gravity_shares", "hold_against_gravity", "holdable_path"]

_GRAVITY = int(PoseStatus.GRAVITY)
_CHUNK = 8  # wrist points solved together
_SLACK = 0.1  # [rad]: how much farther from its neighbours than before a held pose may be, if one is
_FARTHER = 0.03  # [m]: how much farther a wrist point may move to find such a pose


@dataclass(frozen=True)
class Holding:
    """What :func:`hold_against_gravity` did.

    Attributes:
        fraction: the share of the effort limits gravity may take.
        swivelled: arm-frames made holdable by another swivel at the same wrist point.
        moved: arm-frames made holdable by moving the wrist point (turned about the shoulder, drawn in).
        unresolved: frames where an arm found no holdable valid pose (kept as they were).
        largest_shift: the farthest a wrist point moved [m].
        worst_before: the largest share of an effort limit that gravity took in an arm's chain, before.
        worst_after: the same, after.
    """

    fraction: float
    swivelled: int
    moved: int
    unresolved: tuple[int, ...]
    largest_shift: float
    worst_before: float
    worst_after: float

    def summary(self) -> dict[str, Any]:
        return {
            "fraction": self.fraction,
            "swivelled": self.swivelled,
            "moved": self.moved,
            "unresolved_frames": len(self.unresolved),
            "largest_shift_m": self.largest_shift,
            "worst_gravity_share_before": self.worst_before,
            "worst_gravity_share_after": self.worst_after,
        }


class _Chains:
    """The effort-limited joints of each arm's chain, resolved once."""

    def __init__(self, robot: Robot, sides: tuple[str, ...]) -> None:
        model = robot.model
        self.model = model
        self.data = model.createData()
        limited = {i for _, i in effort_limited_joints(model)}
        self.rows: dict[str, np.ndarray] = {}
        for side in sides:
            first = robot.joint_id(robot.arms[side].joint_names[0])
            rows = [model.joints[j].idx_v for j in model.subtrees[first] if model.joints[j].nv == 1]
            self.rows[side] = np.array([r for r in rows if r in limited], dtype=np.intp)
        self.effort = np.asarray(model.effortLimit, dtype=float)

    def shares(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        """Per arm, :meth:`share` of each row of ``Q (T, nq)`` (one gravity evaluation per row for all arms)."""
        out = {side: np.zeros(Q.shape[0]) for side in self.rows}
        if not any(rows.size for rows in self.rows.values()):
            return out
        for k, q in enumerate(Q):
            g = np.abs(pin.computeGeneralizedGravity(self.model, self.data, q))
            for side, rows in self.rows.items():
                if rows.size:
                    out[side][k] = float(np.max(g[rows] / self.effort[rows]))
        return out

    def share(self, side: str, q: np.ndarray) -> float:
        """The largest share of an effort limit gravity takes in the chain of arm ``side`` at ``q``."""
        rows = self.rows[side]
        if rows.size == 0:
            return 0.0
        g = pin.computeGeneralizedGravity(self.model, self.data, q)
        return float(np.max(np.abs(g[rows]) / self.effort[rows]))


def gravity_shares(robot: Robot, Q: np.ndarray, sides: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """Per arm, the largest share of an effort limit that gravity alone takes in its chain, per frame.

    Args:
        robot: the robot.
        Q: configurations ``(T, nq)``.
        sides: the arms (default: all of the robot's).

    Returns:
        Per side ``(T,)`` shares (1: a joint needs its whole effort limit to hold the pose).
    """
    return _Chains(robot, tuple(robot.arms) if sides is None else sides).shares(Q)


class Holdable:
    """A :class:`~kinretarget.transitions.ConfigurationCheck` that also refuses what the arms cannot hold: a
    configuration collides under ``checker``, or gravity alone takes more than ``fraction`` of an effort
    limit in an arm's chain. A move planned with it passes only through poses a slow motion can hold
    (talos' arm raised sideways to the horizontal needs 27 N m of its shoulder roll's 22 N m).

    Attributes:
        robot: the checker's robot.
        fraction: the share of the effort limits gravity may take, in (0, 1].
    """

    def __init__(self, checker: ConfigurationCheck, fraction: float = 0.8) -> None:
        if not (isinstance(fraction, int | float) and math.isfinite(fraction) and 0.0 < fraction <= 1.0):
            raise InvalidInputError(f"fraction must be in (0, 1], got {fraction!r}")
        self.robot = checker.robot
        self.fraction = float(fraction)
        self._checker = checker
        self._chains = _Chains(checker.robot, tuple(checker.robot.arms))

    def in_collision(self, q: np.ndarray) -> bool:
        """Whether ``q`` ``(nq,)`` collides or cannot be held."""
        return bool(self.in_collision_batch(np.asarray(q, dtype=float)[None, :])[0])

    def in_collision_batch(self, Q: np.ndarray) -> np.ndarray:
        """``(N,)`` whether each row of ``Q`` ``(N, nq)`` collides or cannot be held."""
        hit = np.asarray(self._checker.in_collision_batch(Q), dtype=bool)
        for share in self._chains.shares(Q).values():
            hit = hit | (share > self.fraction)
        return hit


def holdable_path(
    checker: ConfigurationCheck,
    q_a: np.ndarray,
    q_b: np.ndarray,
    *,
    fraction: float = 0.8,
    step: float = 0.02,
    seed: int = 0,
) -> np.ndarray | None:
    """A path ``(K, nq)`` from ``q_a`` to ``q_b`` (both included), free under ``checker``, through poses the
    arms can hold (:class:`Holdable` at ``fraction``; the arms' joints may move on the way, an elbow folded
    while the shoulder lifts) where one is found, else only collision-free; None if neither is found
    (:func:`kinretarget.transitions.free_path`).

    Raises:
        InvalidInputError: as :func:`~kinretarget.transitions.free_path` (an end in collision).
    """
    from kinretarget.transitions import free_path

    arms = np.concatenate([arm.q_index for arm in checker.robot.arms.values()])
    try:
        path = free_path(Holdable(checker, fraction), q_a, q_b, step=step, seed=seed, also=arms)
    except InvalidInputError:  # an end the arms cannot hold (or in collision: refused again below)
        path = None
    return path if path is not None else free_path(checker, q_a, q_b, step=step, seed=seed)


def _wrist_points(p: np.ndarray, down: np.ndarray, angles: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """Wrist points ``(N, 3)`` relative to the shoulder: ``p (3,)`` turned about the shoulder by each of
    ``angles`` [rad] (positive: towards the unit vector ``down``, negative: away from it; none past it) and
    scaled by each of ``scales``, nearest ``p`` first (``p`` itself first)."""
    u = p / np.linalg.norm(p)
    between = math.acos(min(max(float(u @ down), -1.0), 1.0))
    normal = np.cross(u, down)
    if np.linalg.norm(normal) < 1e-9:  # along gravity: no plane to turn in
        angles = angles[angles == 0.0]
    else:
        normal /= np.linalg.norm(normal)
        angles = angles[(angles <= between + 1e-12) & (angles >= between - math.pi - 1e-12)]
    # a turn about the normal, which is perpendicular to p: p cos(a) + (normal x p) sin(a)
    turned = np.cos(angles)[:, None] * p + np.sin(angles)[:, None] * np.cross(normal, p)
    points = (turned[:, None, :] * scales[None, :, None]).reshape(-1, 3)
    order = np.argsort(np.linalg.norm(points - p, axis=1), kind="stable")
    out: np.ndarray = points[order]
    return out


@dataclass(frozen=True)
class _Search:
    """The search for a holdable pose of one arm: its chain, checker, the swivels and the wrist points tried.

    Attributes:
        down: the unit direction of gravity (3,); ``angles``: the turns of a wrist point towards it [rad];
            ``scales``: the shares of its distance from the shoulder (:func:`_wrist_points`).
    """

    arm: Arm
    side: str
    chains: _Chains
    query: Callable[[np.ndarray], bool]
    fraction: float
    swivels: np.ndarray
    down: np.ndarray
    angles: np.ndarray
    scales: np.ndarray

    def points(self, p_shoulder_wrist: np.ndarray) -> np.ndarray:
        """The wrist points ``(N, 3)`` [m] tried for a wrist at ``p_shoulder_wrist (3,)``, nearest first."""
        return _wrist_points(p_shoulder_wrist, self.down, self.angles, self.scales)

    def pose(
        self, q: np.ndarray, previous: np.ndarray, following: np.ndarray, bound: float, points: np.ndarray
    ) -> tuple[np.ndarray, float] | None:
        """The holdable, valid arm pose at the first wrist point of ``points (N, 3)`` (from the shoulder)
        that has one, the nearest to ``previous (4,)`` and ``following (4,)``; where it is farther than
        ``bound`` [rad] from them in a joint, the first within the bound at a wrist point at most
        ``_FARTHER`` farther, if any. Returns it with how far the wrist point moved [m]."""
        found = self._first(q, previous, following, math.inf, points)
        if found is None:
            return None
        q_arm, shift = found
        if max(np.abs(q_arm - previous).max(), np.abs(q_arm - following).max()) <= bound:
            return found
        # a pose within the bound at a wrist point a little farther, if there is one
        near = points[np.linalg.norm(points - points[0], axis=1) <= shift + _FARTHER]
        bounded = self._first(q, previous, following, bound, near)
        return found if bounded is None else bounded

    def _first(
        self, q: np.ndarray, previous: np.ndarray, following: np.ndarray, bound: float, points: np.ndarray
    ) -> tuple[np.ndarray, float] | None:
        arm, n = self.arm, self.swivels.size
        starts = [0, *range(1, points.shape[0], _CHUNK)]  # the wrist point itself, then several at once
        for first, last in zip(starts, [*starts[1:], points.shape[0]], strict=True):
            chunk = points[first:last]
            m = chunk.shape[0]
            targets = np.repeat(arm.shoulder + chunk, n, axis=0)
            sol = arm.solve(targets, np.tile(self.swivels, m), np.repeat(previous[None], m * n, axis=0))
            q_arm = sol.q.reshape(m, n, 4)
            ok = sol.ok.reshape(m, n)
            for j in range(m):
                step = np.maximum(np.abs(q_arm[j] - previous), np.abs(q_arm[j] - following)).max(axis=1)
                order = np.argsort(step, kind="stable")
                for i in order[ok[j][order] & (step[order] <= bound)]:
                    full = q.copy()
                    full[arm.q_index] = q_arm[j, i]
                    if self.chains.share(self.side, full) <= self.fraction and not self.query(full):
                        return q_arm[j, i], float(np.linalg.norm(chunk[j] - points[0]))
        return None


def hold_against_gravity(
    trajectory: JointTrajectory,
    robot: Robot,
    checker: SelfCollision | None = None,
    *,
    fraction: float = 0.8,
    step: float = math.radians(3.0),
    max_turn: float = math.radians(60.0),
    min_scale: float = 0.6,
    swivels: int = 16,
) -> tuple[JointTrajectory, Holding]:
    """``trajectory`` with every arm pose holdable against gravity (see the module docstring).

    Args:
        trajectory: a trajectory of ``robot``.
        robot: its robot.
        checker: the collision checker (default: ``SelfCollision.build(robot)``, the pose selector's).
        fraction: the share of each effort limit gravity may take, in (0, 1].
        step: the turning step [rad], in (0, pi/4].
        max_turn: the largest turn of a wrist point [rad], in [0, pi].
        min_scale: the wrist point may be drawn in towards the shoulder down to this share of its distance,
            in (0, 1], in steps of 0.05. A frame with no holdable valid pose within ``max_turn`` and
            ``min_scale`` keeps its pose and is reported (``Holding.unresolved``).
        swivels: the swivels tried at each turn, evenly around the elbow circle, >= 2.

    Raises:
        InvalidInputError: a trajectory of another robot, or a setting out of range.
    """
    from kinretarget.collision import SelfCollision

    trajectory.check_robot(robot)
    _check_settings(fraction, step, max_turn, min_scale, swivels)
    sides = tuple(s for s in trajectory.arms if s in robot.arms)
    Q = trajectory.configurations(robot)
    Q0 = Q.copy()
    chains = _Chains(robot, sides)
    shares = chains.shares(Q)
    worst = _worst(shares)
    over = {side: np.flatnonzero(s > fraction) for side, s in shares.items()}
    if not any(f.size for f in over.values()):
        return trajectory, Holding(float(fraction), 0, 0, (), 0.0, worst, worst)
    checker = SelfCollision.build(robot) if checker is None else checker
    gravity = np.asarray(robot.model.gravity.linear, dtype=float)
    down = gravity / np.linalg.norm(gravity)
    turns = np.arange(step, max_turn + 1e-9, step)
    angles = np.concatenate([[0.0], np.stack([turns, -turns], axis=1).reshape(-1)])  # 0, +s, -s, +2s, ...
    scales = np.arange(1.0, min_scale - 1e-9, -0.05)
    psi = np.linspace(-math.pi, math.pi, swivels, endpoint=False)
    status = trajectory.status.copy()
    tally = _Tally()
    for side in sides:
        query = checker.arm_query(side)
        search = _Search(robot.arms[side], side, chains, query, float(fraction), psi, down, angles, scales)
        _hold_arm(search, over[side], shares[side], Q, Q0, status[:, trajectory.arms.index(side)], tally)
    out = _with_arm_joints(trajectory, robot, sides, Q, status)
    done = Holding(
        float(fraction),
        tally.swivelled,
        tally.moved,
        tuple(sorted(tally.unresolved)),
        tally.largest,
        worst,
        _worst(chains.shares(Q)),
    )
    return out, done


def _check_settings(fraction: float, step: float, max_turn: float, min_scale: float, swivels: int) -> None:
    """Refuse the settings of :func:`hold_against_gravity` out of range (``InvalidInputError``)."""
    if not (isinstance(fraction, int | float) and math.isfinite(fraction) and 0.0 < fraction <= 1.0):
        raise InvalidInputError(f"fraction must be in (0, 1] (a share of the effort limits), got {fraction!r}")
    if not (isinstance(step, int | float) and math.isfinite(step) and 0.0 < step <= math.pi / 4.0):
        raise InvalidInputError(f"step must be an angle in (0, pi/4] [rad], got {step!r}")
    if not (isinstance(max_turn, int | float) and math.isfinite(max_turn) and 0.0 <= max_turn <= math.pi):
        raise InvalidInputError(f"max_turn must be an angle in [0, pi] [rad], got {max_turn!r}")
    if not (isinstance(min_scale, int | float) and math.isfinite(min_scale) and 0.0 < min_scale <= 1.0):
        raise InvalidInputError(f"min_scale must be in (0, 1] (a share of the wrist's distance), got {min_scale!r}")
    if not (isinstance(swivels, int) and swivels >= 2):
        raise InvalidInputError(f"swivels must be an integer >= 2, got {swivels!r}")


def _worst(shares: dict[str, np.ndarray]) -> float:
    """The largest of the arms' gravity shares (0 without any)."""
    return max((float(s.max(initial=0.0)) for s in shares.values()), default=0.0)


@dataclass
class _Tally:
    """What the search changed, counted over the arms and frames."""

    swivelled: int = 0
    moved: int = 0
    largest: float = 0.0  # the farthest a wrist point moved [m]
    unresolved: set[int] = field(default_factory=set)

    def add(self, shift: float) -> None:
        """Count a frame made holdable by moving its wrist point by ``shift`` [m] (0: another swivel)."""
        self.moved += shift > 0.0
        self.swivelled += shift == 0.0
        self.largest = max(self.largest, shift)


def _hold_arm(
    search: _Search,
    frames: np.ndarray,
    shares: np.ndarray,
    Q: np.ndarray,
    Q0: np.ndarray,
    status: np.ndarray,
    tally: _Tally,
) -> None:
    """Replace the arm's poses at ``frames`` (its gravity ``shares (T,)`` over the fraction) by holdable
    ones, in ``Q (T, nq)`` and the arm's ``status (T,)`` column; ``Q0`` holds the poses before."""
    arm = search.arm
    wrists, _ = arm.forward_fast(np.ascontiguousarray(Q[frames][:, arm.q_index]))
    for k, wrist in zip(frames, wrists, strict=True):
        here = Q0[k, arm.q_index]
        previous = Q[k - 1, arm.q_index] if k > 0 else here
        # the next frame's pose where it stays (one that is replaced too will follow this one)
        stays = k + 1 < len(Q) and shares[k + 1] <= search.fraction
        following = Q0[k + 1, arm.q_index] if stays else previous
        # a holdable pose that steps no more than the frame's own steps did, plus the slack (else the
        # nearest one)
        step_in = np.abs(here - Q0[k - 1, arm.q_index]).max() if k > 0 else 0.0
        step_out = np.abs(Q0[k + 1, arm.q_index] - here).max() if k + 1 < len(Q) else 0.0
        bound = max(step_in, step_out) + _SLACK
        found = search.pose(Q[k], previous, following, bound, search.points(wrist - arm.shoulder))
        if found is None:
            tally.unresolved.add(int(k))
            continue
        Q[k, arm.q_index] = found[0]
        status[k] |= _GRAVITY
        tally.add(found[1])


def _with_arm_joints(
    trajectory: JointTrajectory, robot: Robot, sides: tuple[str, ...], Q: np.ndarray, status: np.ndarray
) -> JointTrajectory:
    """``trajectory`` with its arms' joints taken from the configurations ``Q (T, nq)`` and ``status``."""
    P = trajectory.positions.copy()
    for side in sides:
        for name, i in zip(robot.arms[side].joint_names, robot.arms[side].q_index, strict=True):
            if name in trajectory.joint_names:
                P[:, trajectory.joint_names.index(name)] = Q[:, i]
    return JointTrajectory(
        trajectory.time, trajectory.joint_names, P, trajectory.robot, trajectory.arms, status, trajectory.base
    )
