"""From valid whole-body frames to a motion a robot can execute: collision-free moves, then a timing.

:meth:`kinretarget.body.retarget.WholeBodyRetargeter.retarget` returns frames that are each valid; the
moves between them are not checked, and the steps are at the demonstration's pace. The whole-body
counterpart of :func:`kinretarget.executable.make_executable`, :func:`make_whole_body_executable`,

1. replaces every straight move between consecutive frames that collides under the whole-body checker
   (:class:`BodyChecker` by default: the retargeter's own two checks, arms at the spec's margin, legs at the
   legs' margin) by a collision-free detour of the limbs that collide. The rest of the body (torso, the
   other limbs, a stance leg) and the floating base go on along their straight move, at the same share of
   the interval: a stance foot stays where the frames put it. A leg in swing in both frames may detour
   too; as a last resort, so may a standing leg that the frames do not hold still (:mod:`~kinretarget.body.
   loose_legs`: lifting off, touching down, or its sole moved by the frames; ``stance_detours``). A leg's
   detour, swing or loose, keeps its foot out of the floor along its edges. A move where only legs standing
   still collide is left as it is and reported (``leg_only``);
2. slows the steps where the base moves faster than ``max_base_speed`` [m/s] or turns faster than
   ``max_base_turn`` [rad/s], then retimes (:func:`kinretarget.timing.retime`: velocity and effort limits
   of the joints). Retiming only lengthens steps, so the base caps still hold after it; the base is
   re-stamped with the poses' new times.
3. checks the moves as the executor plays them (each joint on the curve of :mod:`kinretarget.interpolation`,
   not the straight segment) and splits those that graze onto their straight move, retiming again
   (:func:`kinretarget.played_moves.free_played_moves`; the base at the same shares of its own move).

Detours are planned in the colliding limbs' joints and the move's share ``s`` (increasing along a detour):
RRT-Connect, edges checked at ``step`` [rad], then shortcut. :func:`kinretarget.transitions.free_path` moves
every joint that differs (a stance leg's too) and refuses a moving base.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple, TypeAlias, cast

import numpy as np

from kinretarget.body.base_speeds import Speeds, base_speeds, capped, speeds
from kinretarget.body.limbs import body_limbs, legs_view
from kinretarget.body.loose_legs import SoleCheck, densified, with_base
from kinretarget.checks import positive
from kinretarget.collision import SelfCollision
from kinretarget.errors import InvalidInputError
from kinretarget.interpolation import base_between
from kinretarget.played_moves import PlayedMoves, free_played_moves
from kinretarget.robots import Robot
from kinretarget.shapes import Shapes
from kinretarget.status import PoseStatus
from kinretarget.timing import DEFAULT_EFFORT_FRACTION, Retimer, Retiming
from kinretarget.trajectory import JointTrajectory
from kinretarget.transitions import colliding_segments, edge_free, to_root

__all__ = ["BodyChecker", "BodyMoves", "Checker", "Speeds", "WholeBodyExecutable", "base_speeds"]
__all__ += ["DEFAULT_MAX_BASE_SPEED", "DEFAULT_MAX_BASE_TURN", "make_whole_body_executable"]

#: The base's largest linear speed by default [m/s]: a brisk walk (the CMU clip's, scaled: up to 1.4 on talos).
DEFAULT_MAX_BASE_SPEED = 1.5
#: The base's largest angular speed by default [rad/s]: a quick turn (the CMU clip's pelvis: up to 5.7 in a step).
DEFAULT_MAX_BASE_TURN = 3.0
_REACH = 0.25  # [rad] the largest step a detour's tree grows by (free_path's)
_SWING, _LOOSE = ("swing",), ("swing", "loose")  # the limbs a detour may move: arms are "swing"
_MIN_SHARE = 1e-3  # the least share of a move between two waypoints: their time stamps must differ


class BodyChecker:
    """Self-collision of the whole body as :class:`~kinretarget.body.retarget.WholeBodyRetargeter` checks
    its frames: every pair an arm moves at the spec's margin (against the legs too), every pair a leg moves
    against the other leg and the trunk at ``leg_margin`` [m] (the spec's margin, sized for arms that lag
    in PyBullet, keeps g1's hip roll hull off its pelvis: 279 of 300 valid frames would collide). Sides are
    the limbs: ``left_arm``, ``right_arm``, ``left_leg``, ``right_leg``. Raises ``InvalidInputError`` for a
    robot without legs or a bad ``leg_margin``.
    """

    def __init__(self, robot: Robot, shapes: Shapes = Shapes.CONVEX, leg_margin: float = 0.005) -> None:
        body_limbs(robot)  # the no-legs check and its message
        self.robot = robot
        self._arms = SelfCollision.build(robot, shapes)
        self._legs = SelfCollision.build(legs_view(robot), shapes, leg_margin)
        self._of = {f"{s}_arm": (self._arms, s) for s in self._arms.sides}
        self._of.update({f"{s}_leg": (self._legs, s) for s in self._legs.sides})
        self.sides = tuple(self._of)

    def in_collision(self, q: np.ndarray) -> bool:
        """Whether any limb collides at ``q`` ``(nq,)``."""
        return self._arms.in_collision(q) or self._legs.in_collision(q)

    def in_collision_batch(self, Q: np.ndarray, side: str | None = None) -> np.ndarray:
        """Per row of ``Q (N, nq)``, whether any limb (or the limb ``side``) collides."""
        if side is None:
            out: np.ndarray = self._arms.in_collision_batch(Q) | self._legs.in_collision_batch(Q)
            return out
        if side not in self._of:
            raise InvalidInputError(f"no limb {side!r} in the whole-body checker; its limbs are {list(self.sides)}")
        checker, limb = self._of[side]
        return checker.in_collision_batch(Q, side=limb)


#: A test of ``[s, q]`` rows ``(K, 1 + nq)``: a move's shares and configurations (the base at the origin).
Rows: TypeAlias = Callable[[np.ndarray], bool]
#: What the repair checks with: any whole-body checker whose sides are the limbs.
Checker: TypeAlias = "SelfCollision | BodyChecker"
#: Per leg (``left``, ``right``), ``(T,)`` whether its foot stands on the ground in each frame.
Stance: TypeAlias = Mapping[str, Sequence[bool] | np.ndarray]


@dataclass(frozen=True)
class BodyMoves:
    """The moves between consecutive frames (move ``k``: input frame ``k`` to ``k + 1``) and their repair.

    Attributes:
        moves: moves checked; ``colliding``: those that collided under the checker.
        repaired: per move replaced by a detour, the limbs that detoured.
        stance_kept: repaired moves where a leg in stance kept its straight move (only the other limbs
            detoured: the foot stays on the ground).
        failed: per move left colliding, the limbs that collide in it.
        leg_only: the moves of ``failed`` where only legs in stance collide.
        stance_known: whether stance flags were given (without them every leg counts as in stance).
        inserted: waypoints inserted.
        stance_detours: repaired moves where a loose leg in stance detoured, its sole kept up
            (:mod:`~kinretarget.body.loose_legs`).
        into_floor: moves whose straight move put a foot into the floor (a leg's joints jumping,
            :meth:`~kinretarget.body.loose_legs.SoleCheck.dipping`): repaired or failed as colliding ones.
    """

    moves: int
    colliding: tuple[int, ...]
    repaired: dict[int, tuple[str, ...]]
    stance_kept: tuple[int, ...]
    failed: dict[int, tuple[str, ...]]
    leg_only: tuple[int, ...]
    stance_known: bool
    inserted: int
    stance_detours: tuple[int, ...] = ()
    into_floor: tuple[int, ...] = ()


@dataclass(frozen=True)
class WholeBodyExecutable:
    """What :func:`make_whole_body_executable` did.

    Attributes:
        moves: the moves and their repair.
        before, after: the steps against the limits, of the input and of the result.
        caps: the base's largest linear [m/s] and angular [rad/s] speed.
        retiming: the joints' retiming (None when the time was kept), the one after ``played`` included.
        step: the collision check's resolution [rad]; ``seconds``: wall time [s].
        played: the moves as the executor plays them, split where they grazed the body
            (:func:`~kinretarget.played_moves.free_played_moves`).
    """

    moves: BodyMoves
    before: Speeds
    after: Speeds
    caps: tuple[float, float]
    retiming: Retiming | None
    step: float
    seconds: float
    played: PlayedMoves

    @property
    def ok(self) -> bool:
        """Whether every move is free, as a straight move and as played, and no step is above a limit or cap."""
        free = not self.moves.failed and self.played.ok
        return free and self.after.steps_over == 0 and self.after.base_steps_over == 0

    def summary(self) -> dict[str, Any]:
        """The figures as plain values (for the JSON report)."""
        out: dict[str, Any] = {"moves": asdict(self.moves), "before": self.before._asdict()}
        out.update(after=self.after._asdict(), max_base_speed_m_s=self.caps[0], max_base_turn_rad_s=self.caps[1])
        out.update(retiming=None if self.retiming is None else self.retiming.summary(), step_rad=self.step)
        return out | {"played": asdict(self.played), "seconds": self.seconds}


def _limb_q(robot: Robot, side: str) -> np.ndarray:
    """The configuration indices of the 1-dof joints a limb (checker side) moves: its chain and all after."""
    limb = robot.legs[side[:-4]] if side.endswith("_leg") else robot.arms[side.removesuffix("_arm")]
    model, first = robot.model, limb.joint_ids[0]
    moved = [model.joints[j] for j in range(1, model.njoints) if first in list(model.supports[j])]
    return np.array([j.idx_q for j in moved if j.nq == 1 and j.nv == 1], dtype=np.intp)


class _Plan(NamedTuple):
    """The planner's settings: check resolution [rad], seed, samples per detour."""

    step: float
    seed: int
    max_samples: int


def _detour(
    checker: Checker,
    qa: np.ndarray,
    qb: np.ndarray,
    free: np.ndarray,
    plan: _Plan,
    up: Rows | None = None,
    close: bool = False,
) -> np.ndarray | None:
    """A free path from ``qa`` to ``qb`` (both valid) on which the coordinates ``free`` detour and the others
    follow their straight move: the waypoints' shares of the move ``(K,)`` (0 to 1, strictly increasing) and
    their configurations as ``(K, 1 + nq)`` columns ``[s, q]``; None if none was found. ``up``: whether
    ``[s, q]`` rows keep the moving legs' feet up, checked along every edge too; ``close``: a loose leg
    moves (its edges are checked at half the step)."""
    step, max_samples = plan.step, plan.max_samples
    rng = np.random.default_rng(plan.seed)
    model = checker.robot.model
    lo, hi = model.lowerPositionLimit[free], model.upperPositionLimit[free]
    lo, hi = np.where(np.isfinite(lo), lo, -math.pi), np.where(np.isfinite(hi), hi, math.pi)
    near = (np.maximum(np.minimum(qa[free], qb[free]) - 0.5, lo), np.minimum(np.maximum(qa[free], qb[free]) + 0.5, hi))
    dq = qb - qa

    def q_of(x: np.ndarray) -> np.ndarray:  # x = [s, free coordinates]
        q = qa + x[0] * dq
        q[free] = x[1:]
        return q

    # a loose leg's detour runs close by the other leg: its edges are checked at half the step, so that
    # the frames split into them later (played moves) do not fall between the samples onto a contact
    fine = step / 2 if close else step

    def edge_ok(xa: np.ndarray, xb: np.ndarray) -> bool:
        if not edge_free(checker, q_of(xa), q_of(xb), fine):
            return False
        return up is None or up(densified(np.stack([np.r_[xa[0], q_of(xa)], np.r_[xb[0], q_of(xb)]]), step))

    trees = ([np.r_[0.0, qa[free]]], [np.r_[1.0, qb[free]]])
    parents: tuple[list[int], list[int]] = ([-1], [-1])

    def nearest(k: int, x: np.ndarray) -> int:  # tree 0 grows to larger shares, tree 1 to smaller ones
        nodes = np.asarray(trees[k])
        ok = nodes[:, 0] < x[0] - _MIN_SHARE if k == 0 else nodes[:, 0] > x[0] + _MIN_SHARE
        if not ok.any():
            return -1
        d = np.abs(nodes[:, 1:] - x[1:]).max(axis=1)
        return int(np.flatnonzero(ok)[np.argmin(d[ok])])

    for n in range(max_samples):
        box = near if n < max_samples // 2 else (lo, hi)
        x = np.r_[rng.uniform(0.0, 1.0), rng.uniform(*box)]
        k = n % 2  # the trees take turns
        i = nearest(k, x)
        if i < 0:
            continue
        far = float(np.abs(q_of(x) - q_of(trees[k][i])).max())  # [rad]
        new = x if far <= _REACH else trees[k][i] + (x - trees[k][i]) * (_REACH / far)
        if abs(new[0] - trees[k][i][0]) < _MIN_SHARE / 10 or not edge_ok(trees[k][i], new):
            continue
        trees[k].append(new)
        parents[k].append(i)
        j = nearest(1 - k, new)
        if j >= 0 and edge_ok(new, trees[1 - k][j]):
            ends = (len(trees[k]) - 1, j) if k == 0 else (j, len(trees[k]) - 1)
            P = to_root(trees[0], parents[0], ends[0])[::-1] + to_root(trees[1], parents[1], ends[1])
            for _ in range(40):  # shortcuts: random pairs of waypoints joined where the straight move is free
                a, b = sorted(int(v) for v in rng.choice(len(P), 2, replace=False))
                if b - a > 1 and edge_ok(P[a], P[b]):
                    P = P[: a + 1] + P[b:]
                if len(P) <= 2:
                    break
            return np.array([np.r_[x[0], q_of(x)] for x in P])
    return None


def _plan_move(
    checker: Checker, robot: Robot, ends: tuple[np.ndarray, np.ndarray], legs: Mapping[str, str], plan: _Plan,
    soles_up: Callable[[tuple[str, ...]], Rows], into_floor: tuple[str, ...] = (),
) -> tuple[np.ndarray | None, tuple[str, ...], tuple[str, ...]]:  # fmt: skip
    """A detour for the colliding move ``ends`` ``qa -> qb`` (configurations at the origin): its ``[s, q]`` waypoints
    (None if none was found), the limbs that collide inside the move, and the limbs that detoured (or were
    tried first). ``legs``: per leg side, ``"swing"``, ``"loose"`` or ``"still"``. First the colliding arms
    and swing legs, then every arm and swing leg, then also the loose legs, on a detour that keeps their
    soles up (``soles_up(those legs)``: the test of ``[s, q]`` rows)."""
    qa, qb = ends
    n = max(math.ceil(float(np.abs(qb - qa).max()) / plan.step), 2)
    samples = qa + (np.arange(1, n) / n)[:, None] * (qb - qa)
    limbs = tuple(side for side in checker.sides if checker.in_collision_batch(samples, side=side).any())
    limbs = tuple(dict.fromkeys((*limbs, *into_floor)))  # a leg whose foot goes into the floor must move too
    tries: list[tuple[str, ...]] = []
    for among, allowed in ((limbs, _SWING), (checker.sides, _SWING), (limbs, _LOOSE), (checker.sides, _LOOSE)):
        movers = tuple(side for side in among if legs.get(side, "swing") in allowed)
        if set(movers) & set(limbs) and all(set(movers) != set(t) for t in tries):  # it moves a colliding limb
            tries.append(movers)
    if not tries or checker.in_collision(qa) or checker.in_collision(qb):  # an end frame collides: no detour
        return None, limbs, tries[0] if tries else ()
    for movers in tries:
        free = np.unique(np.concatenate([_limb_q(robot, side) for side in movers]))
        moving_legs = tuple(side for side in movers if side in legs)  # swing or loose: no foot under the floor
        close = any(legs[side] == "loose" for side in moving_legs)
        path = _detour(checker, qa, qb, free, plan, soles_up(moving_legs) if moving_legs else None, close)
        if path is not None:
            return path, limbs, movers
    return None, limbs, tries[0]


def _repair_moves(
    trajectory: JointTrajectory, robot: Robot, checker: Checker, flags: Stance | None, plan: _Plan
) -> tuple[JointTrajectory, BodyMoves]:
    """``trajectory`` with its colliding moves replaced by detours of the limbs that may move (module
    docstring, step 1); the base of each waypoint interpolated at its share of the move."""
    stance = _checked_stance(flags, robot, trajectory.n_frames)
    Q = trajectory.configurations(robot)
    base = Q[:, :7].copy()
    Q[:, :7] = robot.q_neutral[:7]  # self-collision does not depend on the base: checked at the origin
    soles = SoleCheck(robot)
    bad = np.flatnonzero(colliding_segments(cast("SelfCollision", checker), Q, plan.step))
    dips, colliding_moves, into_floor = soles.dipping(Q, base, plan.step), set(bad.tolist()), []
    repaired: dict[int, tuple[str, ...]] = {}
    failed: dict[int, tuple[str, ...]] = {}
    kept, leg_only, loose_moves = [], [], []
    blocks: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []  # time, Q, base, status
    time, status, last = trajectory.time, trajectory.status, 0
    for k in sorted(colliding_moves | set(dips)):
        ends = with_base(np.stack([np.r_[0.0, Q[k]], np.r_[1.0, Q[k + 1]]]), base[k], base[k + 1])
        legs = soles.states(ends[0], ends[1], {side: (bool(s[k]), bool(s[k + 1])) for side, s in stance.items()})
        into = tuple(side for side in dips.get(k, ()) if legs[side] != "still")  # a still leg keeps its move
        if into:
            into_floor.append(k)
        elif k not in colliding_moves:
            continue

        def soles_up(sides: tuple[str, ...], k: int = k, ends: np.ndarray = ends, soles: SoleCheck = soles) -> Rows:
            bounds = soles.bounds(ends[0], ends[1], sides)
            return lambda rows: soles.above(with_base(rows, base[k], base[k + 1]), bounds)

        path, limbs, movers = _plan_move(
            checker, robot, (Q[k], Q[k + 1]), legs, plan._replace(seed=plan.seed + k), soles_up, into
        )
        if path is None:
            failed[k] = limbs
            if all(side.endswith("_leg") and legs[side] != "swing" for side in limbs):
                leg_only.append(k)
            continue
        repaired[k] = movers
        if any(legs.get(side) == "loose" for side in movers):
            loose_moves.append(k)
        if any(not (side in movers or legs[side] == "swing") for side in legs):
            kept.append(k)
        s, inner = path[1:-1, 0], path[1:-1, 1:]
        blocks.append((time[last : k + 1], Q[last : k + 1], base[last : k + 1], status[last : k + 1]))
        s_inner = np.repeat(status[k + 1 : k + 2] | int(PoseStatus.DETOUR), s.size, axis=0)
        blocks.append((time[k] + s * (time[k + 1] - time[k]), inner, base_between(base[k], base[k + 1], s), s_inner))
        last = k + 1
    blocks.append((time[last:], Q[last:], base[last:], status[last:]))
    time_out, Q_out, base_out, status_out = (np.concatenate([b[i] for b in blocks]) for i in range(4))
    Q_out[:, :7] = base_out
    out = JointTrajectory.from_configurations(robot, time_out, Q_out, status_out, arms=trajectory.arms, with_base=True)
    n, colliding, inserted = (
        max(trajectory.n_frames - 1, 0),
        tuple(int(k) for k in bad),
        out.n_frames - trajectory.n_frames,
    )
    info = (tuple(kept), failed, tuple(leg_only), flags is not None, inserted, tuple(loose_moves), tuple(into_floor))
    return out, BodyMoves(n, colliding, repaired, *info)


def _checked_stance(stance: Stance | None, robot: Robot, T: int) -> dict[str, np.ndarray]:
    """Per leg of ``robot``, its ``(T,)`` stance flags (all in stance when ``stance`` is None); a leg missing
    or flags of another length raise ``InvalidInputError``."""
    if stance is None:
        return {side: np.ones(T, dtype=bool) for side in robot.legs}
    missing = [side for side in robot.legs if side not in stance]
    if missing:
        raise InvalidInputError(
            f"stance has no flags for the {missing[0]} leg; pass the retargeter's report.targets.stance, or None "
            "to keep every leg on its straight move"
        )
    out = {side: np.asarray(stance[side], dtype=bool) for side in robot.legs}
    for side, flags in out.items():
        if flags.shape != (T,):
            raise InvalidInputError(f"stance[{side!r}] must have one flag per frame ({T},), got shape {flags.shape}")
    return out


def _check_input(trajectory: JointTrajectory, robot: Robot, checker: Checker | None) -> None:
    """Refuse a trajectory the whole-body steps cannot use (``InvalidInputError``)."""
    trajectory.check_robot(robot)
    if robot.spec.base != "free":
        raise InvalidInputError(f"robot {robot.name!r} has a fixed base: make its arms executable (make_executable)")
    if trajectory.base is None:
        raise InvalidInputError(
            "the trajectory has no base pose: make_whole_body_executable takes a whole-body trajectory "
            "(WholeBodyRetargeter.retarget); for an arms-only one use kinretarget.executable.make_executable"
        )
    if checker is not None and checker.robot.model.nq != robot.model.nq:
        raise InvalidInputError(
            f"the checker is for robot {checker.robot.name!r}, not {robot.name!r}: build it with BodyChecker(robot)"
        )


def make_whole_body_executable(
    trajectory: JointTrajectory,
    robot: Robot,
    checker: Checker | None = None,
    *,
    stance: Stance | None = None,
    effort_fraction: float = DEFAULT_EFFORT_FRACTION,
    max_base_speed: float = DEFAULT_MAX_BASE_SPEED,
    max_base_turn: float = DEFAULT_MAX_BASE_TURN,
    keep_time: bool = False,
    step: float = 0.02,
    seed: int = 0,
    max_samples: int = 2000,
) -> tuple[JointTrajectory, WholeBodyExecutable]:
    """Repair the colliding moves of a whole-body trajectory and retime it (see the module docstring).

    Args:
        trajectory: a whole-body trajectory of ``robot`` (with its ``base``).
        robot: its robot (a floating base and legs).
        checker: the self-collision checker, its sides the limbs (default: :class:`BodyChecker`, the
            retargeter's checks; ``whole_body_collision(robot, Shapes.MESH, 0.0)`` for exact meshes).
        stance: per leg (``left``, ``right``) ``(T,)`` whether its foot stands in each frame
            (``report.targets.stance``); a leg in stance never detours. None: every leg counts as in stance.
        effort_fraction: share of the effort limits the motion may need, in (0, 1] (:func:`retime`).
        max_base_speed: the base's largest linear speed [m/s].
        max_base_turn: the base's largest angular speed [rad/s].
        keep_time: keep the time stamps (no retiming; detours fit in their moves' intervals).
        step: collision check resolution [rad].
        seed: the planner's seed (deterministic for a seed).
        max_samples: the planner's samples per detour.

    Returns:
        The trajectory (the input frames with the input base, at new times; detour waypoints and the
        frames that split grazing played moves between them) and the :class:`WholeBodyExecutable` report.

    Raises:
        InvalidInputError: a trajectory of another robot or without a base, a fixed-base robot, a
            checker of another robot, stance flags that do not fit, a setting out of range.
    """
    t0 = _time.perf_counter()
    _check_input(trajectory, robot, checker)
    caps = (positive("max_base_speed", max_base_speed, "m/s"), positive("max_base_turn", max_base_turn, "rad/s"))
    step = positive("step", step, "rad")
    if not (isinstance(effort_fraction, int | float) and math.isfinite(effort_fraction) and 0 < effort_fraction <= 1):
        raise InvalidInputError(f"effort_fraction must be in (0, 1], got {effort_fraction!r}")
    if isinstance(max_samples, bool) or not isinstance(max_samples, int) or max_samples < 1:
        raise InvalidInputError(f"max_samples must be a positive integer, got {max_samples!r}")
    checker = BodyChecker(robot) if checker is None else checker
    out, moves = _repair_moves(trajectory, robot, checker, stance, _Plan(step, int(seed), max_samples))
    retimed = Retimer(robot, effort_fraction, prepare=lambda tr: capped(tr, *caps))
    if not keep_time:
        out = retimed(out)
    out, played = free_played_moves(out, robot, checker, retimer=None if keep_time else retimed, step=step)
    before, after = speeds(trajectory, robot, caps), speeds(out, robot, caps)
    seconds = _time.perf_counter() - t0
    return out, WholeBodyExecutable(moves, before, after, caps, retimed.report, step, seconds, played)
