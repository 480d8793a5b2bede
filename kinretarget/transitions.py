"""Collision-free moves between consecutive frames of a trajectory.

Every frame the pose selector returns is valid, but a controller moves the joints in a straight line
between frames, and where a frame holds, jumps to an alternative swivel or the hand passes close to the
body, that straight move can graze it (Bandai ``bow`` clips: the hand through the thigh between two
valid frames). Three small pieces:

- :func:`colliding_segments`: which straight joint-space moves between consecutive configurations
  collide, checked at samples no more than ``step`` apart in every joint [rad];
- :func:`free_path`: a collision-free path between two free configurations: RRT-Connect in the joints
  that change (inside their limits, every edge checked like a segment), then shortcutting;
- :func:`repair_transitions`: a trajectory whose colliding moves are replaced by such detours (the
  waypoints inserted as frames flagged :attr:`~kinretarget.status.PoseStatus.DETOUR`, inside the same time
  interval), and a :class:`TransitionRepair` report.

The checker is a :class:`~kinretarget.collision.SelfCollision` (by default the one the pose selector uses:
convex hulls with the robot's margin), so "valid" means the same for frames and for the moves between them.
:func:`colliding_segments` and :func:`free_path` take any :class:`ConfigurationCheck` (e.g. one that adds
the scene's objects, :class:`kinretarget.actions.approach.SceneCollision`).
"""

from __future__ import annotations

import json
import math
import time as _time
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from kinretarget.checks import positive
from kinretarget.errors import InvalidInputError
from kinretarget.status import PoseStatus
from kinretarget.trajectory import JointTrajectory, robot_joints

if TYPE_CHECKING:
    from kinretarget.collision import SelfCollision
    from kinretarget.robots import Robot

__all__ = [
    "ConfigurationCheck",
    "TransitionRepair",
    "colliding_segments",
    "edge_free",
    "free_path",
    "repair_transitions",
    "to_root",
]


class ConfigurationCheck(Protocol):
    """What moves are checked and planned with: the robot, and whether configurations collide."""

    robot: Robot

    def in_collision(self, q: np.ndarray) -> bool:
        """Whether ``q`` ``(nq,)`` collides."""

    def in_collision_batch(self, Q: np.ndarray) -> np.ndarray:
        """``(N,)`` whether each row of ``Q`` ``(N, nq)`` collides."""


def _interior(Q: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples strictly inside each move ``Q[k] -> Q[k+1]`` (at most ``step`` apart) and their move index."""
    dQ = np.diff(Q, axis=0)
    n = np.maximum(np.ceil(np.abs(dQ).max(axis=1) / step).astype(np.int64), 1)  # pieces per move
    move = np.repeat(np.arange(dQ.shape[0]), n - 1)
    first = np.repeat(np.cumsum(n - 1) - (n - 1), n - 1)
    s = (np.arange(move.size) - first + 1) / np.repeat(n, n - 1)
    return Q[move] + s[:, None] * dQ[move], move


def colliding_segments(checker: ConfigurationCheck, Q: np.ndarray, step: float = 0.02) -> np.ndarray:
    """``(T - 1,)`` whether the straight move between consecutive configurations ``Q (T, nq)`` collides.

    The frames themselves are not checked (see ``checker.in_collision_batch``); the moves are sampled so
    that no joint changes by more than ``step`` [rad] between samples.

    Raises:
        InvalidInputError: ``Q`` not ``(T, nq)`` of the checker's robot; a bad ``step``.
    """
    step = positive("step", step, "rad")
    A = np.asarray(Q, dtype=float)
    nq = checker.robot.model.nq
    if A.ndim != 2 or A.shape[1] != nq or not np.isfinite(A).all():
        raise InvalidInputError(f"Q must be finite configurations (T, {nq}) of {checker.robot.name!r}, got {A.shape}")
    out = np.zeros(max(A.shape[0] - 1, 0), dtype=bool)
    if A.shape[0] < 2:
        return out
    samples, move = _interior(A, step)
    if samples.shape[0]:
        hit = checker.in_collision_batch(samples)
        out[np.unique(move[hit])] = True
    return out


def to_root(nodes: list[np.ndarray], parents: list[int], i: int) -> list[np.ndarray]:
    """The nodes of a tree (``parents[i]`` the index of node ``i``'s parent, ``-1`` at the root) from node
    ``i`` back to the root."""
    out = []
    while i >= 0:
        out.append(nodes[i])
        i = parents[i]
    return out


def edge_free(checker: ConfigurationCheck, a: np.ndarray, b: np.ndarray, step: float) -> bool:
    """Whether the straight move ``a -> b`` is free at samples at most ``step`` [rad] apart (``b`` included)."""
    n = max(math.ceil(float(np.abs(b - a).max()) / step), 1)
    s = np.linspace(0.0, 1.0, n + 1)[1:]
    return not bool(checker.in_collision_batch(a + s[:, None] * (b - a)).any())


def free_path(
    checker: ConfigurationCheck,
    q_a: np.ndarray,
    q_b: np.ndarray,
    *,
    step: float = 0.02,
    seed: int = 0,
    max_samples: int = 2000,
    shortcuts: int = 40,
    also: np.ndarray | None = None,
) -> np.ndarray | None:
    """A collision-free path ``(K, nq)`` from ``q_a`` to ``q_b`` (both included), or None if none was found.

    RRT-Connect (two trees grown towards random samples and each other, steps of at most 0.25 rad) in the
    1-dof joints where ``q_a`` and ``q_b`` differ and those of ``also`` (indices into ``q``: e.g. an elbow
    that may bend on the way though both ends keep it), inside their position limits; the other
    coordinates stay as they are. Every edge is checked at ``step`` [rad]; the path is then shortcut
    (``shortcuts`` random pairs of waypoints joined when the straight move between them is free). Samples
    are drawn first in the box around the two configurations widened by 0.5 rad, then (after half of
    ``max_samples``) anywhere inside the limits. Deterministic for a ``seed``.

    Raises:
        InvalidInputError: configurations not ``(nq,)``, a coordinate other than a 1-dof joint's that
            differs or is in ``also``, an index of ``also`` outside ``q``, an endpoint in collision, bad
            ``step`` or ``max_samples``.
    """
    step = positive("step", step, "rad")
    if isinstance(max_samples, bool) or not isinstance(max_samples, int) or max_samples < 1:
        raise InvalidInputError(f"max_samples must be a positive integer, got {max_samples!r}")
    a, b, differ = _free_endpoints(checker, q_a, q_b, also)
    if differ.size == 0 or edge_free(checker, a, b, step):
        return np.stack([a, b])
    rng = np.random.default_rng(seed)
    path = _rrt_connect(checker, a, b, differ, step, rng, max_samples)
    if path is None:
        return None
    return _shortcut(checker, path, step, rng, shortcuts)


def _free_endpoints(
    checker: ConfigurationCheck, q_a: np.ndarray, q_b: np.ndarray, also: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``q_a``, ``q_b`` as arrays and the indices of the coordinates that may move (where they differ, and
    ``also``), checked.

    Raises:
        InvalidInputError: see :func:`free_path`.
    """
    robot = checker.robot
    nq = robot.model.nq
    a, b = (np.asarray(x, dtype=float) for x in (q_a, q_b))
    if a.shape != (nq,) or b.shape != (nq,) or not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise InvalidInputError(f"q_a and q_b must be finite configurations ({nq},) of {robot.name!r}")
    one_dof = np.zeros(nq, dtype=bool)
    for _, i, n in robot_joints(robot):
        if n == 1:
            one_dof[i] = True
    differ = np.flatnonzero(a != b)
    if also is not None and differ.size:
        extra = np.asarray(also, dtype=np.intp)
        if extra.ndim != 1 or ((extra < 0) | (extra >= nq)).any():
            raise InvalidInputError(f"also must be indices of configuration coordinates in [0, {nq})")
        differ = np.union1d(differ, extra)
    if (~one_dof[differ]).any():
        raise InvalidInputError("q_a and q_b differ in coordinates that are not 1-dof joints (a moving base?)")
    for name, q in (("q_a", a), ("q_b", b)):
        if checker.in_collision(q):
            raise InvalidInputError(f"{name} is in collision: a free path must start and end free")
    return a, b, differ


def _rrt_connect(
    checker: ConfigurationCheck,
    a: np.ndarray,
    b: np.ndarray,
    differ: np.ndarray,
    step: float,
    rng: np.random.Generator,
    max_samples: int,
) -> list[np.ndarray] | None:
    """RRT-Connect between ``a`` and ``b`` in the coordinates ``differ``: the waypoints ``(nq,)``, or None."""
    lo = checker.robot.model.lowerPositionLimit[differ]
    hi = checker.robot.model.upperPositionLimit[differ]
    lo = np.where(np.isfinite(lo), lo, -math.pi)
    hi = np.where(np.isfinite(hi), hi, math.pi)
    near_lo = np.maximum(np.minimum(a[differ], b[differ]) - 0.5, lo)
    near_hi = np.minimum(np.maximum(a[differ], b[differ]) + 0.5, hi)
    reach = 0.25  # [rad] the largest step a tree grows by

    def full(x: np.ndarray) -> np.ndarray:
        q = a.copy()
        q[differ] = x
        return q

    trees = ([a[differ].copy()], [b[differ].copy()])
    parents: tuple[list[int], list[int]] = ([-1], [-1])

    def extend(k: int, target: np.ndarray) -> tuple[int, bool]:
        """Grow tree ``k`` from its nearest node towards ``target``: (new node or -1, reached)."""
        nodes = np.asarray(trees[k])
        i = int(np.argmin(np.abs(nodes - target).max(axis=1)))
        d = target - nodes[i]
        far = float(np.abs(d).max())
        new = target if far <= reach else nodes[i] + d * (reach / far)
        if not edge_free(checker, full(nodes[i]), full(new), step):
            return -1, False
        trees[k].append(new)
        parents[k].append(i)
        return len(trees[k]) - 1, far <= reach

    for n in range(max_samples):
        box = (near_lo, near_hi) if n < max_samples // 2 else (lo, hi)
        x = rng.uniform(*box)
        k = n % 2  # the trees take turns
        i, _ = extend(k, x)
        if i < 0:
            continue
        j, reached = extend(1 - k, trees[k][i])
        while j >= 0 and not reached:  # connect: keep growing the other tree towards the new node
            j, reached = extend(1 - k, trees[k][i])
        if j >= 0 and reached:
            ends = {k: i, 1 - k: j}
            return [
                full(x)
                for x in to_root(trees[0], parents[0], ends[0])[::-1] + to_root(trees[1], parents[1], ends[1])[1:]
            ]
    return None


def _shortcut(
    checker: ConfigurationCheck, P: list[np.ndarray], step: float, rng: np.random.Generator, shortcuts: int
) -> np.ndarray:
    """``P`` with ``shortcuts`` random pairs of waypoints joined where the straight move between them is free."""
    for _ in range(shortcuts):
        if len(P) <= 2:
            break
        i, j = sorted(rng.choice(len(P), 2, replace=False))
        if j - i > 1 and edge_free(checker, P[i], P[j], step):
            P = P[: i + 1] + P[j:]
    return np.stack(P)


@dataclass(frozen=True)
class TransitionRepair:
    """What :func:`repair_transitions` did.

    Attributes:
        moves: moves between consecutive frames checked; ``colliding``: their indices that collided
            (move k: frame k to k + 1 of the input).
        repaired: indices of the colliding moves replaced by a detour; ``failed``: those left as they were
            (no free path found, or an end frame in collision).
        inserted: frames inserted (the detours' waypoints).
        step: the check resolution [rad]; ``seconds``: wall time.
    """

    moves: int
    colliding: tuple[int, ...]
    repaired: tuple[int, ...]
    failed: tuple[int, ...]
    inserted: int
    step: float
    seconds: float

    @property
    def ok(self) -> bool:
        """Whether every move of the result is free."""
        return not self.failed

    def to_json(self) -> str:
        """The report as a JSON object."""
        d: dict[str, Any] = asdict(self)
        return json.dumps(d)


def repair_transitions(
    trajectory: JointTrajectory,
    robot: Robot,
    checker: SelfCollision | None = None,
    *,
    step: float = 0.02,
    seed: int = 0,
) -> tuple[JointTrajectory, TransitionRepair]:
    """``trajectory`` with every colliding move between frames replaced by a collision-free detour.

    A detour's waypoints are inserted between the two frames, spread over the same time interval in
    proportion to their joint-space distance, with the end frame's status plus
    :attr:`~kinretarget.status.PoseStatus.DETOUR`; the frames themselves are kept. A detour is longer
    than the straight move in the same time: ``JointTrajectory.retimed_to_limits`` slows it where a joint
    would pass its velocity limit.

    Args:
        trajectory: a trajectory of ``robot`` (e.g. from :meth:`kinretarget.retarget.Retargeter.retarget`).
        robot: its robot.
        checker: the collision checker (default: ``SelfCollision.build(robot)``, the pose selector's).
        step: check resolution [rad].
        seed: the planner's seed.

    Raises:
        InvalidInputError: a trajectory of another robot; a bad ``step``.
    """
    from kinretarget.collision import SelfCollision

    trajectory.check_robot(robot)
    step = positive("step", step, "rad")
    t0 = _time.perf_counter()
    checker = SelfCollision.build(robot) if checker is None else checker
    Q = trajectory.configurations(robot)
    bad = np.flatnonzero(colliding_segments(checker, Q, step))
    repaired, failed = [], []
    blocks_q: list[np.ndarray] = []
    blocks_t: list[np.ndarray] = []
    blocks_s: list[np.ndarray] = []
    status = trajectory.status
    last = 0
    for k in bad:
        try:
            path = free_path(checker, Q[k], Q[k + 1], step=step, seed=seed + int(k))
        except InvalidInputError:  # an end frame in collision
            path = None
        if path is None:
            failed.append(int(k))
            continue
        repaired.append(int(k))
        inner = path[1:-1]
        lengths = np.abs(np.diff(path, axis=0)).max(axis=1)
        share = np.cumsum(lengths)[:-1] / lengths.sum()
        t_inner = trajectory.time[k] + share * (trajectory.time[k + 1] - trajectory.time[k])
        blocks_q += [Q[last : k + 1], inner]
        blocks_t += [trajectory.time[last : k + 1], t_inner]
        s_inner = np.repeat(status[k + 1 : k + 2] | int(PoseStatus.DETOUR), inner.shape[0], axis=0)
        blocks_s += [status[last : k + 1], s_inner]
        last = k + 1
    blocks_q.append(Q[last:])
    blocks_t.append(trajectory.time[last:])
    blocks_s.append(status[last:])
    out = JointTrajectory.from_configurations(
        robot, np.concatenate(blocks_t), np.concatenate(blocks_q), np.concatenate(blocks_s), arms=trajectory.arms
    )
    report = TransitionRepair(
        moves=max(Q.shape[0] - 1, 0),
        colliding=tuple(int(k) for k in bad),
        repaired=tuple(repaired),
        failed=tuple(failed),
        inserted=out.n_frames - trajectory.n_frames,
        step=step,
        seconds=_time.perf_counter() - t0,
    )
    return out, report
