"""What the feature search answers (004 §3.4.7, §5.4.1): a :class:`Match`, the :class:`SearchResult` of a
search and the :class:`MimicResponse` that plays the best match; the minimum-jerk moves between them.

See :mod:`kinretarget.spaces.search` for the method.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.options import Side
from kinretarget.spaces.curves import metric, normalise, project_path, time_normalise
from kinretarget.trajectory import JointTrajectory

__all__ = ["CHECKED_MATCHES", "Match", "MatchKind", "MimicResponse", "SearchResult", "transition"]

#: What a match plays: a node of its space's forest, or a link of a compound space (two halves' nodes).
MatchKind = Literal["node", "link"]
#: Matches ranked for a response when collisions are checked: the best ones whose motion collides are
#: passed over, so more of the ranking than ``top`` is needed.
CHECKED_MATCHES = 50


@dataclass(frozen=True)
class Match:
    """One answer of the search.

    Attributes:
        space: the space's name; ``kind``: ``"node"`` or ``"link"``; ``index``: the node or link row.
        side: the arm that executes it.
        F: the metric (dimensionless); ``score``: F with the larger-space bias (the ranking).
        alpha: the projected path's scale factor [1/m].
        vector: ``(d,)`` the primitive in the language's chain coordinates [rad].
        curve: ``(n_samples, 2)`` its normalised projected path.
    """

    space: str
    kind: MatchKind
    index: int
    side: Side
    F: float
    score: float
    alpha: float
    vector: np.ndarray = field(repr=False)
    curve: np.ndarray = field(repr=False)


class SearchResult(NamedTuple):
    """What :meth:`FeatureSearch.search` finds (a tuple: ``matches, curve, planes = ...`` works too)."""

    matches: list[Match]  #: the best matches, best first
    curve: np.ndarray  #: the normalised input curve ``(n_samples, 2)``
    planes: dict[Side, np.ndarray]  #: per side, the gaze plane ``(3, 2)`` the candidates were projected on


@dataclass(frozen=True)
class MimicResponse:
    """The answer to a perceived 2-D path.

    Attributes:
        best: the primitive executed; ``matches``: the best ones (collision-free ones, with a checker),
            best first (``matches[0] is best``).
        trajectory: the whole motion (state → primitive start, the primitive, → neutral), every joint.
        interval: ``(t0, t1)`` [s] the primitive's part of ``trajectory``.
        input_curve: ``(n_samples, 2)`` the normalised input.
        plane: ``(3, 2)`` the gaze plane's world y and z directions of the executing arm's side.
        skipped: better-ranked matches passed over because their motion collides (with a checker).
    """

    best: Match
    matches: tuple[Match, ...]
    trajectory: JointTrajectory
    interval: tuple[float, float]
    input_curve: np.ndarray = field(repr=False)
    plane: np.ndarray = field(repr=False)
    skipped: int = 0

    def evaluate(self, time: np.ndarray, hand: np.ndarray) -> float:
        """F of a realised hand path ``hand (T, 3)`` [m] at ``time (T,)`` [s], over the primitive's interval.

        E.g. ``Execution.hand_realised[side]`` at ``Execution.planned.time`` of :func:`kinretarget.sim.execute`.

        Raises:
            InvalidInputError: fewer than 4 samples inside the interval.
        """
        t = np.asarray(time, dtype=float)
        H = np.asarray(hand, dtype=float)
        inside = (t >= self.interval[0] - 1e-9) & (t <= self.interval[1] + 1e-9)
        if inside.sum() < 4 or H.shape != (t.size, 3):
            raise InvalidInputError("hand must be (T, 3) with at least 4 samples inside the primitive's interval")
        curve, _ = normalise(time_normalise(project_path(H[inside], self.plane), self.input_curve.shape[0], t[inside]))
        return float(metric(self.input_curve, curve))


def transition(a: np.ndarray, b: np.ndarray, rate: float, speed: float) -> np.ndarray:
    """A minimum-jerk move from configuration ``a`` to ``b``, without ``a``: ``(k, nq)`` at ``rate`` [Hz].

    It lasts the largest joint displacement over ``speed`` [rad/s] (an average speed), at least 0.5 s.
    """
    k = max(round(max(float(np.max(np.abs(b - a))) / speed, 0.5) * rate), 2)
    tau = np.linspace(0.0, 1.0, k + 1)[1:, None]
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    out: np.ndarray = a + (b - a) * s
    return out
