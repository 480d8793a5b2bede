r"""Playing back what a sequence learner represents: symbols -> linear velocity models -> a joint trajectory.

000 had no execution stage. A behaviour's HMM is turned into a motion in three steps:

1. **The most likely specializer sequence** (:func:`most_likely_symbols`): the symbols :math:`o_{1..L}` of
   largest :math:`P(o_{1..L})` under the HMM, summed over its state paths (the forward recursion), plus a
   Gaussian term per movement for the gap between where it starts and where its primitive was, found by a
   beam search over the assigned specializers (the unknown movement is not one to play). Not the Viterbi
   path's symbols: a left-right model that learns two movements in one state gives each little weight on
   any one path, and the joint maximum over (path, symbols) then drops one (measured on the aerobic
   sequences: docs/sequences.md). ``L`` defaults to the mean length of the sequences the HMM learnt (its
   expected emission counts over its expected starts).
2. **Each symbol's linear model** (:func:`play`): a specializer holds a movement's initial and final
   configurations and velocity slopes (:attr:`~kinretarget.sequences.segments.Segment.parameters`) and its
   duration ``D`` (:attr:`~kinretarget.sequences.specializers.SpecializerPool.durations`). The model
   :math:`q(\tau) = q_i + a \tau + b \tau^2 / 2` with the slope ``b`` and :math:`a = (q_f - q_i)/D - bD/2`
   goes from :math:`q_i` to :math:`q_f` in ``D``. Where the primitive is not at :math:`q_i` (the previous
   movement ended elsewhere) the difference fades out linearly over the movement, so that the joints never
   jump and every movement still ends at its specializer's final configuration.
3. **Timing**: symbols are in the order their movements ended (:mod:`~kinretarget.sequences.ordering`); a
   movement lasts its specializer's duration and ends the delay the demonstrations had between this pair
   of symbols after the one before it (:class:`~kinretarget.sequences.memory.PlaybackMemory`; the first:
   after the start), so that movements made together are played together and movements made one after
   the other are played so, but never before its primitive's previous movement has ended (it then holds
   still). Joints no primitive owns stay at ``rest``.

The frames are then kept inside the joint limits (clamped, counted); self-collision, the moves between
frames and the velocity and effort limits are the pose machinery's, as for a retargeted trajectory
(:func:`~kinretarget.executable.make_executable`), before PyBullet executes it (docs/sequences.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.options import SIDES, choice
from kinretarget.sequences.primitives import frame_limits, neutral_frame
from kinretarget.trajectory import JointTrajectory

if TYPE_CHECKING:
    from kinretarget.poses import PoseSelector
    from kinretarget.robots import Robot
    from kinretarget.sequences.hierarchy import MovementSequences

__all__ = ["Playback", "PlayedMovement", "joint_dtw_distance", "most_likely_symbols", "play", "valid_motion"]

_BEAM = 64
_MIN_DURATION_FRAMES = 2  # a movement lasts at least two frame steps (a duration of 0: never learnt one)


@dataclass(frozen=True)
class PlayedMovement:
    """One symbol of a played sequence.

    Attributes:
        symbol: the symbol (specializer of a primitive).
        primitive: the primitive's index in the hierarchy.
        specializer: the specializer's index in that primitive's pool.
        start: when the movement starts [s].
        duration: how long it lasts [s].
    """

    symbol: int
    primitive: int
    specializer: int
    start: float
    duration: float


@dataclass(frozen=True)
class Playback:
    """A behaviour played back.

    Attributes:
        behaviour: its name.
        movements: the symbols played, in order, with their timing.
        trajectory: the motion, frames at the hierarchy's rate in its joint order [rad].
        clamped: frames in which a joint was moved back inside its position limits.
    """

    behaviour: str
    movements: tuple[PlayedMovement, ...]
    trajectory: JointTrajectory
    clamped: int

    @property
    def symbols(self) -> tuple[int, ...]:
        """The symbols played, in order."""
        return tuple(m.symbol for m in self.movements)


def _playable(hierarchy: MovementSequences) -> np.ndarray:
    """``(M,)`` which symbols are assigned specializers (the unknown symbol is not)."""
    out = np.zeros(hierarchy.n_symbols, dtype=bool)
    for offset, pool in zip(hierarchy.symbol_offsets, hierarchy.pools, strict=True):
        out[offset : offset + pool.size] = pool.assigned
    return out


@dataclass(frozen=True)
class _Vocabulary:
    """The playable symbols: each one's primitive, its joints' columns among all primitives' and its ends."""

    symbols: np.ndarray  # (S,)
    columns: tuple[np.ndarray, ...]  # per symbol, (k,) columns in the concatenated primitive configurations
    q_initial: tuple[np.ndarray, ...]
    q_final: tuple[np.ndarray, ...]


def _vocabulary(hierarchy: MovementSequences) -> _Vocabulary:
    playable = np.flatnonzero(_playable(hierarchy))
    offsets = hierarchy.symbol_offsets
    widths = [p.n_joints for p in hierarchy.primitives]
    starts = np.concatenate([[0], np.cumsum(widths)[:-1]]).astype(int)
    columns, q_i, q_f = [], [], []
    for symbol in playable:
        k = int(np.searchsorted(offsets, symbol, side="right") - 1)
        centre, n = hierarchy.pools[k].centres[symbol - offsets[k]], widths[k]
        columns.append(np.arange(starts[k], starts[k] + n))
        q_i.append(centre[:n])
        q_f.append(centre[n : 2 * n])
    return _Vocabulary(playable, tuple(columns), tuple(q_i), tuple(q_f))


def _gap_log_terms(v: _Vocabulary, current: np.ndarray, sigma: float) -> np.ndarray:
    """``(K, S)`` log N(gap; 0, sigma) (unnormalised) of starting each symbol where each sequence left its
    primitive; 0 where that is unknown (NaN: no start given)."""
    gaps = np.stack([np.linalg.norm(current[:, c] - q, axis=1) for c, q in zip(v.columns, v.q_initial, strict=True)])
    out: np.ndarray = np.nan_to_num(-0.5 * (gaps.T / sigma) ** 2, nan=0.0)
    return out


def most_likely_symbols(
    hierarchy: MovementSequences,
    name: str,
    length: int | None = None,
    *,
    start: np.ndarray | None = None,
    beam: int = _BEAM,
) -> tuple[int, ...]:
    r"""The most probable playable symbol sequence of length ``length`` of behaviour ``name`` (a beam search).

    A sequence scores its log-probability under the behaviour's HMM plus, per movement, a Gaussian
    log-term of the gap between where the movement starts and where its primitive was (``start`` for the
    primitive's first movement): :math:`-\frac{1}{2}(\mathrm{gap}/d_{thresh})^2`.

    Args:
        hierarchy: the learnt hierarchy.
        name: the behaviour.
        length: symbols; default the mean length of the sequences its HMM learnt (at least 1).
        start: ``(n,)`` the frame [rad] the motion starts from; default the mean first frame of the
            behaviour's demonstrations (no gap term for the first movements if it has none).
        beam: the sequences kept after each symbol; more: closer to the exact most probable sequence.

    Raises:
        UnknownNameError: no such behaviour.
        InvalidInputError: a length or beam below 1, a bad start frame, or no specializer assigned.
    """
    h = hierarchy.learner_of(name)
    learners = hierarchy.learners
    if length is None:
        starts = learners.stats_start[h].sum()
        length = max(1, round(learners.stats_emissions[h].sum() / starts)) if starts > 0 else 1
    for what, value in (("length", length), ("beam", beam)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise InvalidInputError(f"{what} must be a whole number >= 1, got {value!r}")
    v = _vocabulary(hierarchy)
    if not v.symbols.size:
        raise InvalidInputError("no specializer is assigned: the hierarchy has learnt no movement to play")
    frame = _start_frame(hierarchy, h, start)
    current = np.concatenate([p.configurations(frame) for p in hierarchy.primitives])[None, :]
    sigma = hierarchy.params.specializer.d_thresh
    A, B = learners.transitions[h], learners.emissions[h][:, v.symbols].T  # (N, N), (S, N)
    # each kept sequence: its forward vector scaled to sum 1, its score and where its primitives are
    alphas, scores = learners.start[h][None, :], np.zeros(1)
    paths = np.zeros((1, 0), dtype=np.intp)
    for t in range(int(length)):
        joint = (alphas if t == 0 else alphas @ A)[:, None, :] * B[None, :, :]  # (K, S, N)
        mass = joint.sum(axis=2)
        with np.errstate(divide="ignore"):
            total = scores[:, None] + np.log(mass) + _gap_log_terms(v, current, sigma)  # (K, S)
        k, o = np.unravel_index(np.argsort(-total, axis=None, kind="stable")[: int(beam)], total.shape)
        alphas = joint[k, o] / np.maximum(mass[k, o], np.finfo(float).tiny)[:, None]
        scores, paths, current = total[k, o], np.concatenate([paths[k], o[:, None]], axis=1), current[k].copy()
        for j, symbol in enumerate(o):
            current[j, v.columns[symbol]] = v.q_final[symbol]
    return tuple(int(v.symbols[o]) for o in paths[0])


def _start_frame(hierarchy: MovementSequences, h: int, start: np.ndarray | None) -> np.ndarray:
    """The frame a played motion of HMM ``h`` starts from; NaN where nothing says (no gap terms)."""
    if start is not None:
        return hierarchy.layout.frame(start)
    first = hierarchy.memory.first_frame(h)
    return first if first is not None else np.full(hierarchy.layout.n_joints, np.nan)


def _movement_path(centre: np.ndarray, duration: float, start_q: np.ndarray, tau: np.ndarray, w: float) -> np.ndarray:
    """``(len(tau), k)`` one specializer's model from ``start_q``: its linear velocities, the start faded."""
    k = start_q.size
    q_i, q_f = centre[:k], centre[k : 2 * k]
    b = centre[2 * k :] / w if w > 0 else np.zeros(k)
    a = (q_f - q_i) / duration - 0.5 * b * duration
    t = tau[:, None]
    out: np.ndarray = q_i + a * t + 0.5 * b * t * t + (start_q - q_i) * (1.0 - t / duration)
    return out


def _timeline(hierarchy: MovementSequences, symbols: tuple[int, ...]) -> list[PlayedMovement]:
    offsets, dt = hierarchy.symbol_offsets, 1.0 / hierarchy.layout.rate
    clock = np.zeros(len(hierarchy.pools))
    last_end: float = 0.0
    previous: int | None = None
    out = []
    for symbol in symbols:
        k = int(np.searchsorted(offsets, symbol, side="right") - 1)
        i = symbol - int(offsets[k])
        duration = max(float(hierarchy.pools[k].durations[i]), _MIN_DURATION_FRAMES * dt)
        end = max(clock[k] + duration, last_end + hierarchy.memory.delay(previous, symbol))
        out.append(PlayedMovement(symbol, k, i, end - duration, duration))
        clock[k], last_end, previous = end, end, symbol
    return out


def play(
    hierarchy: MovementSequences,
    name: str,
    robot: Robot,
    *,
    length: int | None = None,
    rest: np.ndarray | None = None,
) -> Playback:
    """Behaviour ``name`` of ``hierarchy`` as a joint trajectory of ``robot`` (the module docstring's steps).

    Args:
        hierarchy: the learnt hierarchy (of ``robot``).
        name: the behaviour.
        robot: the robot whose frames the hierarchy reads (for the limits and the neutral posture).
        length: symbols to play (default: :func:`most_likely_symbols`'s).
        rest: ``(n,)`` the frame [rad] the motion starts from (the primitives' joints move on from it, the
            others stay); default the mean first frame of the behaviour's demonstrations, else the robot's
            neutral posture.

    Raises:
        UnknownNameError: no such behaviour.
        InvalidInputError: a robot other than the hierarchy's, a bad ``rest`` or ``length``.
    """
    layout = hierarchy.layout
    if robot.name != layout.robot:
        raise InvalidInputError(f"the hierarchy reads frames of robot {layout.robot!r}, not {robot.name!r}")
    first = hierarchy.memory.first_frame(hierarchy.learner_of(name))
    if rest is not None:
        base = layout.frame(rest)
    else:
        base = first if first is not None else neutral_frame(robot)
    symbols = most_likely_symbols(hierarchy, name, length, start=base)
    movements = _timeline(hierarchy, symbols)
    dt, w = 1.0 / layout.rate, hierarchy.params.primitive.slope_weight
    n_frames = int(np.ceil(max(m.start + m.duration for m in movements) / dt - 1e-9)) + 1
    X = np.tile(base, (n_frames, 1))
    times = np.arange(n_frames) * dt
    for k, prim in enumerate(hierarchy.primitives):
        mine = [m for m in movements if m.primitive == k]
        cols = list(prim.columns)
        if not mine:
            continue
        current = base[cols].copy()  # the first movement fades in from the start frame: no jump
        for m in mine:
            lo = int(np.ceil(m.start / dt - 1e-9))
            X[lo:, cols] = current  # held until the movement starts (and after the last one)
            hi = min(n_frames - 1, int(np.floor((m.start + m.duration) / dt + 1e-9)))
            tau = times[lo : hi + 1] - m.start
            centre = hierarchy.pools[k].centres[m.specializer]
            path = _movement_path(centre, m.duration, current, tau, w)
            X[lo : hi + 1, cols] = path
            current = _movement_path(centre, m.duration, current, np.array([m.duration]), w)[0]
            X[hi + 1 :, cols] = current
    lower, upper = frame_limits(robot)
    clipped = np.clip(X, lower, upper)
    clamped = int(np.any(clipped != X, axis=1).sum())
    trajectory = JointTrajectory(times, layout.joint_names, clipped, robot.name)
    return Playback(name, tuple(movements), trajectory, clamped)


def joint_dtw_distance(x: np.ndarray, y: np.ndarray) -> float:
    """The DTW distance of two joint-space motions ``(n, J)`` and ``(m, J)`` [rad]: the sum of the Euclidean
    joint-space distances along the best alignment, over ``n + m`` (the mean cost per aligned frame).

    Raises:
        InvalidInputError: not two finite 2-D arrays of the same joints with at least one frame each.
    """
    a, b = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1] or not (len(a) and len(b)):
        raise InvalidInputError(f"two motions (n, J) and (m, J) [rad] of the same joints, got {a.shape} and {b.shape}")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise InvalidInputError("the motions must be finite joint values [rad]")
    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)  # (n, m)
    previous = np.full(b.shape[0], np.inf)
    previous_diagonal = np.concatenate([[0.0], previous[:-1]])
    for i in range(a.shape[0]):
        # D[i, j] = min(E[j], c[j] + D[i, j-1]) with E[j] = c[j] + min(D[i-1, j-1], D[i-1, j]); unrolled, a
        # running minimum over prefix sums S: D[i, j] = S[j] + min_{k <= j} (E[k] - S[k])
        c = cost[i]
        e = c + np.minimum(previous_diagonal, previous)
        s = np.cumsum(c)
        row = s + np.minimum.accumulate(e - s)
        previous, previous_diagonal = row, np.concatenate([[np.inf], row[:-1]])
    return float(previous[-1] / (a.shape[0] + b.shape[0]))


def valid_motion(playback: Playback, robot: Robot, selector: PoseSelector | None = None) -> JointTrajectory:
    """The played frames made valid by the retargeting's pose machinery, frame by frame and arm by arm.

    A played frame inside the limits (:func:`play` clamps) and free of self-collision is kept as it is.
    Where an arm collides, the pose selector takes over for that arm (003 eq. 9: its wrist where the
    played pose puts it, the nearest valid swivel of the elbow circle around the played one, else the
    last valid pose held), flagged as the retargeting flags it; a step that then exceeds a joint's
    velocity limit at the frame rate is flagged ``JUMPED``, so that
    :func:`~kinretarget.executable.make_executable` bridges it (and then repairs the moves between
    frames, keeps off the limits and retimes to the velocity and effort limits).

    Args:
        playback: what :func:`play` made (of ``robot``).
        robot: its robot.
        selector: the pose selector (default ``PoseSelector(robot)``, the retargeter's default).

    Raises:
        InvalidInputError: a playback of another robot.
    """
    from kinretarget.ik.refine import swivel_angles
    from kinretarget.poses import PoseSelector
    from kinretarget.status import PoseStatus

    played = playback.trajectory
    played.check_robot(robot)
    selector = selector if selector is not None else PoseSelector(robot)
    assert selector.checker is not None  # PoseSelector builds one when none is given
    Q = played.configurations(robot)
    arms = tuple(robot.arms)
    status = np.zeros((len(Q), len(arms)), dtype=np.int32)
    for a, name in enumerate(arms):
        side = choice("arm", name, SIDES)  # an arm is named by its side
        colliding = np.flatnonzero(selector.checker.in_collision_batch(Q, side=side))
        if not colliding.size:
            continue
        arm = robot.arms[side]
        W, E = arm.forward_fast(Q[:, arm.q_index])
        swivel = swivel_angles(np.broadcast_to(np.asarray(arm.shoulder), W.shape), E, W)
        for t in colliding:
            q = Q[t].copy()
            q[arm.q_index] = Q[t - 1, arm.q_index] if t > 0 else robot.q_neutral[arm.q_index]
            previous = float(swivel[t - 1]) if t > 0 else math.nan
            status[t, a] = int(selector.select_arm(side, W[t], q, previous, float(swivel[t])).status)
            Q[t] = q
    out = JointTrajectory.from_configurations(robot, played.time, Q, status, arms=arms)
    fast = out.steps(robot).above() + 1  # the frame each too-fast step arrives at
    status[fast] |= int(PoseStatus.JUMPED)
    return JointTrajectory.from_configurations(robot, played.time, Q, status, arms=arms)
