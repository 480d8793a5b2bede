"""Sequences of primitives for paths longer than one movement (004 §3.4.7: "the primitive, or sequence of
primitives, that best match the perceptual input").

- :func:`split_path`: a perceived 2-D path is cut where the hand slows down, the 2-D analogue of the
  zero-velocity crossing of eq. 3.2: at local minima of its speed below ``slow`` times the median speed,
  slowest first, keeping every piece at least ``min_samples`` long.
- :func:`mimic_sequence`: each piece is answered by :meth:`FeatureSearch.search` from the configuration
  the previous primitive ends in, so that every primitive starts near where the last one stopped (with
  ``SearchParams(source="transitions")`` the candidates are the transition-graph successors of the
  primitives active there, Fig. 3-9); the primitives are played one after another with minimum-jerk moves
  between them, from the state and back to neutral. With the searcher's collision checker, a primitive
  whose motion (with the move to it, and the return after the last) collides is passed over.
- The whole answer is judged by **F over the whole path** (:class:`SequenceResponse`): the input and the
  primitives' projected hand paths, each piece on its share of the samples (proportional to its
  duration), concatenated and normalised together, so that the pieces' relative sizes and places count,
  which searching the pieces one by one ignores. A one-piece sequence has the F of :func:`search`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from itertools import pairwise

import numpy as np

from kinretarget.checks import positive
from kinretarget.errors import InvalidInputError
from kinretarget.spaces.activation import SearchParams
from kinretarget.spaces.chains import check_state, gaze_plane
from kinretarget.spaces.curves import check_path, metric, normalise, project_path, time_normalise
from kinretarget.spaces.responses import CHECKED_MATCHES, Match, transition
from kinretarget.spaces.search import FeatureSearch
from kinretarget.trajectory import JointTrajectory

__all__ = ["SequenceResponse", "mimic_sequence", "split_path"]


def _times(time: np.ndarray | None, T: int) -> np.ndarray:
    if time is None:
        return np.arange(T, dtype=float)
    t = np.asarray(time, dtype=float)
    if t.shape != (T,) or not np.isfinite(t).all() or not (np.diff(t) > 0).all():
        raise InvalidInputError(f"time must be ({T},) finite and strictly increasing, got shape {t.shape}")
    return t


def split_path(
    trajectory_2d: np.ndarray,
    time: np.ndarray | None = None,
    *,
    slow: float = 0.25,
    min_samples: int = 8,
    max_pieces: int | None = None,
) -> list[tuple[int, int]]:
    """Pieces ``[(first, last), ...]`` (sample indices, inclusive; consecutive pieces share a sample).

    Args:
        trajectory_2d: ``(T, 2)`` the perceived path (any unit).
        time: ``(T,)`` its time stamps [s]; None: uniform.
        slow: a cut is a local minimum of the speed (3-sample moving average) below ``slow`` times the
            median speed.
        min_samples: every piece keeps at least this many samples (>= 4, what a search needs).
        max_pieces: at most this many pieces (None: no limit).

    Raises:
        InvalidInputError: a bad path or time, ``slow`` not in (0, 1], ``min_samples`` < 4, ``max_pieces`` < 1.
    """
    P = check_path(trajectory_2d)
    t = _times(time, P.shape[0])
    if isinstance(slow, bool) or not isinstance(slow, (int, float)) or not 0.0 < slow <= 1.0:
        raise InvalidInputError(f"slow must be a fraction in (0, 1], got {slow!r}")
    if isinstance(min_samples, bool) or not isinstance(min_samples, (int, np.integer)) or min_samples < 4:
        raise InvalidInputError(f"min_samples must be an integer >= 4, got {min_samples!r}")
    if max_pieces is not None and (isinstance(max_pieces, bool) or not isinstance(max_pieces, int) or max_pieces < 1):
        raise InvalidInputError(f"max_pieces must be a positive integer or None, got {max_pieces!r}")
    T = P.shape[0]
    speed = np.linalg.norm(np.gradient(P, t, axis=0), axis=1)
    speed = np.convolve(np.pad(speed, 1, mode="edge"), np.full(3, 1.0 / 3.0), mode="valid")
    threshold = slow * float(np.median(speed))
    inner = np.arange(1, T - 1)
    minima = inner[(speed[inner] <= speed[inner - 1]) & (speed[inner] <= speed[inner + 1]) & (speed[inner] < threshold)]
    cuts: list[int] = []
    for i in minima[np.argsort(speed[minima], kind="stable")]:  # the slowest first
        if max_pieces is not None and len(cuts) + 1 >= max_pieces:
            break
        bounds = sorted([0, T - 1, *cuts])
        k = int(np.searchsorted(bounds, i))
        if i - bounds[k - 1] + 1 >= min_samples and bounds[k] - i + 1 >= min_samples:
            cuts.append(int(i))
    bounds = sorted([0, T - 1, *cuts])
    return list(pairwise(bounds))


def _check_pieces(pieces: Sequence[tuple[int, int]], T: int) -> list[tuple[int, int]]:
    try:
        out = [(int(a), int(b)) for a, b in pieces]
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"pieces must be (first, last) pairs of sample indices: {exc}") from exc
    if not out or out[0][0] != 0 or out[-1][1] != T - 1:
        raise InvalidInputError(f"pieces must cover the path's samples 0..{T - 1}, got {out}")
    for (a, b), nxt in zip(out, [*out[1:], None], strict=True):
        if b - a + 1 < 4 or (nxt is not None and nxt[0] != b):
            raise InvalidInputError(
                f"pieces must be consecutive (each starts where the last ends) with >= 4 samples each, got {out}"
            )
    return out


def _shares(t: np.ndarray, pieces: list[tuple[int, int]], n_samples: int) -> list[int]:
    """Samples per piece: ``n_samples`` per piece on average, in proportion to its duration (>= 4 each)."""
    total = n_samples * len(pieces)
    durations = np.array([t[b] - t[a] for a, b in pieces])
    return [max(4, round(total * d / durations.sum())) for d in durations]


@dataclass(frozen=True)
class SequenceResponse:
    """The answer to a path of several movements: one primitive per piece, played in turn.

    Attributes:
        steps: the primitive answering each piece (one of the ``beam`` best of its search).
        pieces: ``(first, last)`` the input's samples of each piece.
        trajectory: the whole motion (state → first primitive → ... → last → neutral), every joint.
        intervals: ``(t0, t1)`` [s] each primitive's part of ``trajectory``.
        F: the metric over the whole path (see the module docstring) of the plan.
        input_curve: ``(N, 2)`` the normalised input, each piece on its share of the samples.
        shares: samples of each piece in ``input_curve``.
        planes: ``(3, 2)`` per piece, the gaze plane at the configuration its search started from.
    """

    steps: tuple[Match, ...]
    pieces: tuple[tuple[int, int], ...]
    trajectory: JointTrajectory
    intervals: tuple[tuple[float, float], ...]
    F: float
    input_curve: np.ndarray = field(repr=False)
    shares: tuple[int, ...] = ()
    planes: tuple[np.ndarray, ...] = field(default=(), repr=False)

    def evaluate(self, time: np.ndarray, hands: Mapping[str, np.ndarray]) -> float:
        """F over the whole path of realised hand paths ``hands[side] (T, 3)`` [m] at ``time (T,)`` [s].

        E.g. ``Execution.hand_realised`` at ``Execution.planned.time`` of :func:`kinretarget.sim.execute`.

        Raises:
            InvalidInputError: a side missing from ``hands``, shapes that do not match, or fewer than 4
                samples inside a primitive's interval.
        """
        t = np.asarray(time, dtype=float)
        parts = []
        for k, (m, (t0, t1)) in enumerate(zip(self.steps, self.intervals, strict=True)):
            if m.side not in hands:
                raise InvalidInputError(f"hands has no {m.side!r} hand path; step {k} is played by that arm")
            H = np.asarray(hands[m.side], dtype=float)
            inside = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
            if H.shape != (t.size, 3) or inside.sum() < 4:
                raise InvalidInputError(
                    f"hands[{m.side!r}] must be (T, 3) with >= 4 samples inside step {k}'s interval [{t0}, {t1}] s"
                )
            parts.append(project_path(time_normalise(H[inside], self.shares[k], t[inside]), self.planes[k]))
        curve, _ = normalise(np.concatenate(parts))
        return float(metric(self.input_curve, curve))


@dataclass(frozen=True)
class _Partial:
    """A beam entry: the steps so far, the configuration each started from, the projected paths."""

    steps: tuple[Match, ...]
    starts: tuple[np.ndarray, ...]
    end: np.ndarray
    answers: tuple[np.ndarray, ...]
    planes: tuple[np.ndarray, ...]
    F: float


@dataclass(frozen=True)
class _Pieces:
    """The input cut into pieces: per piece its path, time stamps (None: uniform), share of the samples and
    time-normalised path (at its share)."""

    paths: tuple[np.ndarray, ...]
    times: tuple[np.ndarray | None, ...]
    shares: tuple[int, ...]
    targets: tuple[np.ndarray, ...]

    def __len__(self) -> int:
        return len(self.paths)


@dataclass(frozen=True)
class _Beam:
    """The beam search of one arm: ``beam`` partial sequences, each extended by up to ``beam`` primitives."""

    searcher: FeatureSearch
    params: SearchParams  # of one arm
    beam: int
    rate: float  # [Hz]
    speed: float  # [rad/s]

    def run(self, pieces: _Pieces, q0: np.ndarray) -> _Partial | None:
        """The best whole sequence from ``q0``, or None when some piece cannot be answered."""
        entries = [_Partial((), (), q0, (), (), 0.0)]
        for k in range(len(pieces)):
            target, _ = normalise(np.concatenate(pieces.targets[: k + 1]))
            grown = [g for e in entries for g in self._extend(e, pieces, k, target)]
            entries = sorted(grown, key=lambda x: x.F)[: self.beam]
            if not entries:
                return None
        return entries[0]

    def _extend(self, e: _Partial, pieces: _Pieces, k: int, target: np.ndarray) -> list[_Partial]:
        """``e`` extended by the best collision-free primitives of piece ``k`` (at most ``beam``)."""
        searcher, robot = self.searcher, self.searcher.robot
        # with a checker, more of the ranking is searched: spares for colliding motions
        ranked = self.beam if searcher.collision is None else max(self.beam, CHECKED_MATCHES)
        try:
            matches = searcher.search(pieces.paths[k], e.end, self.params, time=pieces.times[k], top=ranked)[0]
        except InvalidInputError:
            return []  # nothing activated from here: this partial sequence ends
        plane = gaze_plane(robot, e.end, self.params.sides[0])
        neutral = np.asarray(robot.q_neutral, dtype=float)
        grown: list[_Partial] = []
        for m in matches:
            if len(grown) == self.beam:
                break
            Q = searcher.motion(m, e.end, self.rate)
            moves = [transition(e.end, Q[0], self.rate, self.speed), Q]
            if k == len(pieces) - 1:
                moves.append(transition(Q[-1], neutral, self.rate, self.speed))
            if not searcher.is_free(np.concatenate(moves)):
                continue  # with a checker: this motion collides
            path = project_path(searcher.hand_path(m, e.end, pieces.shares[k]), plane)
            answer, _ = normalise(np.concatenate([*e.answers, path]))
            F = float(metric(target, answer))
            grown.append(_Partial((*e.steps, m), (*e.starts, e.end), Q[-1], (*e.answers, path), (*e.planes, plane), F))
        return grown


def _play(
    searcher: FeatureSearch, best: _Partial, q0: np.ndarray, rate: float, speed: float
) -> tuple[JointTrajectory, tuple[tuple[float, float], ...]]:
    """The whole motion of a sequence (state, moves and primitives, neutral) and each primitive's interval [s]."""
    robot = searcher.robot
    blocks, intervals, clock = [q0[None]], [], 0
    q = q0
    for m, start in zip(best.steps, best.starts, strict=True):
        Q = searcher.motion(m, start, rate)
        move = transition(q, Q[0], rate, speed)
        blocks += [move, Q[1:]]
        clock += move.shape[0]
        intervals.append((clock / rate, (clock + Q.shape[0] - 1) / rate))
        clock += Q.shape[0] - 1
        q = Q[-1]
    blocks.append(transition(q, np.asarray(robot.q_neutral, dtype=float), rate, speed))
    Q_all = np.concatenate(blocks)
    return JointTrajectory.from_configurations(robot, np.arange(Q_all.shape[0]) / rate, Q_all), tuple(intervals)


def mimic_sequence(
    searcher: FeatureSearch,
    trajectory_2d: np.ndarray,
    state: np.ndarray,
    params: SearchParams | None = None,
    *,
    time: np.ndarray | None = None,
    pieces: Sequence[tuple[int, int]] | None = None,
    beam: int = 4,
    rate: float = 50.0,
    speed: float = 1.0,
    slow: float = 0.25,
    min_samples: int = 8,
) -> SequenceResponse:
    """Answer a 2-D path with a sequence of primitives, one per piece, played by one arm.

    A beam search: for each arm of ``params.sides``, the ``beam`` best partial sequences (by F over the
    pieces so far) are each extended by the ``beam`` best primitives of the next piece, searched from the
    configuration the partial sequence ends in; the sequence with the lowest F over the whole path wins.
    ``beam=1`` is the greedy answer (each piece's best primitive).

    Args:
        searcher: the feature search of a language and robot.
        trajectory_2d: ``(T, 2)`` the perceived path in the gaze plane's (y, z) convention (any unit).
        state: ``(nq,)`` the robot's configuration at the start.
        params: the search parameters of every piece.
        time: ``(T,)`` the input's time stamps [s]; None: uniform.
        pieces: the pieces (as :func:`split_path` gives); None: :func:`split_path` with ``slow`` and
            ``min_samples``.
        beam: partial sequences kept, and primitives tried per piece and partial sequence.
        rate: sampling rate of the trajectory [Hz]; ``speed``: average joint speed of the moves [rad/s].
        slow: see :func:`split_path`.
        min_samples: see :func:`split_path`.

    Raises:
        InvalidInputError: a bad path, state, time, pieces, beam, rate or speed; a piece for which nothing
            was activated near any configuration it could start from (the message names it).
    """
    positive("rate", rate, "Hz")
    positive("speed", speed, "rad/s")
    if isinstance(beam, bool) or not isinstance(beam, (int, np.integer)) or beam < 1:
        raise InvalidInputError(f"beam must be an integer >= 1, got {beam!r}")
    p = SearchParams() if params is None else params
    P = check_path(trajectory_2d)
    t = _times(time, P.shape[0])
    cut = (
        _check_pieces(pieces, P.shape[0])
        if pieces is not None
        else split_path(P, t, slow=slow, min_samples=min_samples)
    )
    shares = _shares(t, cut, p.n_samples)
    q0 = check_state(searcher.robot, state)
    times = tuple(None if time is None else t[a : b + 1] for a, b in cut)
    targets = tuple(time_normalise(P[a : b + 1], n, ts) for (a, b), n, ts in zip(cut, shares, times, strict=True))
    split = _Pieces(tuple(P[a : b + 1] for a, b in cut), times, tuple(shares), targets)
    best: _Partial | None = None
    for side in p.sides:
        found = _Beam(searcher, replace(p, sides=(side,)), int(beam), rate, speed).run(split, q0)
        if found is not None and (best is None or found.F < best.F):
            best = found
    if best is None:
        raise InvalidInputError(
            f"no sequence of primitives answers all {len(cut)} pieces: nothing was activated near the "
            "configurations some piece would start from, or (with a collision checker) every motion collided; "
            "raise SearchParams.activation"
        )
    trajectory, intervals = _play(searcher, best, q0, rate, speed)
    target, _ = normalise(np.concatenate(targets))
    return SequenceResponse(best.steps, tuple(cut), trajectory, intervals, best.F, target, tuple(shares), best.planes)
