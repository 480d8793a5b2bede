r"""When a performance is none of the known gestures (003 §5.4): two rules, calibrated once per repertoire.

A rule is calibrated on the repertoire's own distances (:meth:`SpreadRule.calibrate`: the pairwise
normalised DTW distances of its exemplars and the gesture each stands for), which gives a
:class:`Judge` that decides from one performance's per-gesture distances and confidences.

- :class:`SpreadRule` (the default for wrist paths): novel when the nearest gesture ``c`` is further than
  its threshold :math:`\theta_c`. For a gesture with several exemplars, :math:`\theta_c = \alpha_\text{multi}
  \cdot q_c`, with :math:`q_c` the ``quantile`` (0.9) over its exemplars of the distance to their nearest
  exemplar of the same gesture by another performer (``Behaviour.performer``; untagged exemplars each
  their own): how far apart the known performances of ``c`` by different people already are. Two takes
  by one performer are much closer than two performers' (on the Bandai data, a threshold from any other
  exemplar called half the known performances of a new style novel). A gesture without exemplars by
  two performers takes the median :math:`q` of the others; when no gesture has them,
  :math:`\theta = \alpha_\text{single} \cdot \tau` (the repertoire's confidence scale: the median distance of
  an exemplar to the nearest exemplar of another gesture). The factors were calibrated on the Bandai
  development part to call at most 10 % of known performances novel (``docs/recognition_experiment.md``).
- :class:`ConfidenceRule` (003's reading of "none of the confidences stands out"; the default for grid
  cells): recognised when the best confidence is at least ``min_confidence`` and leads the second by at
  least ``margin``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from kinretarget.errors import InvalidInputError

__all__ = [
    "DEFAULT_ALPHA_MULTI",
    "DEFAULT_ALPHA_SINGLE",
    "ConfidenceRule",
    "Judge",
    "NoveltyRule",
    "SpreadJudge",
    "SpreadRule",
]

DEFAULT_ALPHA_MULTI = 1.2
DEFAULT_ALPHA_SINGLE = 1.2


class Judge(Protocol):
    """A calibrated rule: decides whether one performance is novel."""

    def novel(self, distances: np.ndarray, confidences: np.ndarray) -> bool:
        """Whether the performance with these per-gesture distances and confidences ``(C,)`` is novel."""
        ...

    def why(self, distances: np.ndarray, confidences: np.ndarray) -> str:
        """One line on what the decision rests on."""
        ...


class NoveltyRule(Protocol):
    """A rule before calibration."""

    def calibrate(
        self, pairwise: np.ndarray, gesture_of: np.ndarray, n_gestures: int, tau: float, performer_of: np.ndarray
    ) -> Judge:
        """The judge for a repertoire.

        Args:
            pairwise: ``(n, n)`` normalised distances between the ``n`` exemplars.
            gesture_of: ``(n,)`` the gesture index of each exemplar.
            n_gestures: ``C``, the number of gestures.
            tau: the repertoire's confidence scale [m].
            performer_of: ``(n,)`` a performer index per exemplar (distinct for unknown performers).
        """
        ...


def _unit_interval(name: str, value: Any) -> float:
    if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
        raise InvalidInputError(f"{name} must be in [0, 1], got {value!r}")
    return float(value)


def _positive(name: str, value: Any) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise InvalidInputError(f"{name} must be a positive number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class ConfidenceRule:
    """Recognised when ``c1 >= min_confidence`` and ``c1 - c2 >= margin`` (module docstring).

    Raises:
        InvalidInputError: a value outside ``[0, 1]``.
    """

    min_confidence: float = 0.25
    margin: float = 0.05

    def __post_init__(self) -> None:
        _unit_interval("min_confidence", self.min_confidence)
        _unit_interval("margin", self.margin)

    def calibrate(
        self, pairwise: np.ndarray, gesture_of: np.ndarray, n_gestures: int, tau: float, performer_of: np.ndarray
    ) -> Judge:
        """Needs no calibration: the confidences already carry the repertoire's scale."""
        return self

    def novel(self, distances: np.ndarray, confidences: np.ndarray) -> bool:
        """Whether no confidence stands out."""
        if confidences.size == 0:
            return True
        top = np.sort(confidences)[::-1]
        c1 = float(top[0])
        c2 = float(top[1]) if top.size > 1 else 0.0
        return not (c1 >= self.min_confidence and c1 - c2 >= self.margin)

    def why(self, distances: np.ndarray, confidences: np.ndarray) -> str:
        """The best confidence and its lead against what recognising needs."""
        top = np.sort(confidences)[::-1]
        c1 = float(top[0]) if top.size else 0.0
        lead = c1 - (float(top[1]) if top.size > 1 else 0.0)
        return (
            f"best confidence {c1:.2f}, lead {lead:.2f}; recognising needs >= {self.min_confidence:.2f} and a "
            f"lead >= {self.margin:.2f}"
        )


@dataclass(frozen=True)
class SpreadJudge:
    """:class:`SpreadRule` calibrated: one distance threshold per gesture.

    Attributes:
        thresholds: ``(C,)`` :math:`\theta_c` [m].
    """

    thresholds: np.ndarray

    def novel(self, distances: np.ndarray, confidences: np.ndarray) -> bool:
        """Whether the nearest gesture is further than its threshold."""
        if distances.size == 0:
            return True
        best = int(np.argmin(distances))
        return not bool(distances[best] <= self.thresholds[best])

    def why(self, distances: np.ndarray, confidences: np.ndarray) -> str:
        """The nearest gesture's distance against its threshold."""
        if distances.size == 0:
            return "no gesture known"
        best = int(np.argmin(distances))
        side = "within" if distances[best] <= self.thresholds[best] else "beyond"
        return f"the nearest gesture at {distances[best]:.3f}, {side} its threshold {self.thresholds[best]:.3f}"


@dataclass(frozen=True)
class SpreadRule:
    """Novel beyond a threshold scaled by how far apart each gesture's exemplars are (module docstring).

    Raises:
        InvalidInputError: non-positive factors, a quantile outside ``[0, 1]``.
    """

    alpha_multi: float = DEFAULT_ALPHA_MULTI
    alpha_single: float = DEFAULT_ALPHA_SINGLE
    quantile: float = 0.9

    def __post_init__(self) -> None:
        _positive("alpha_multi", self.alpha_multi)
        _positive("alpha_single", self.alpha_single)
        _unit_interval("quantile", self.quantile)

    def spreads(
        self, pairwise: np.ndarray, gesture_of: np.ndarray, n_gestures: int, performer_of: np.ndarray
    ) -> np.ndarray:
        """``(C,)`` :math:`q_c` [m], ``nan`` for a gesture without exemplars by two performers."""
        S = np.fmin(pairwise, pairwise.T)
        same = (gesture_of[:, None] == gesture_of[None, :]) & (performer_of[:, None] != performer_of[None, :])
        nearest = np.where(same, S, np.inf).min(axis=1) if len(S) else np.zeros(0)
        out = np.full(n_gestures, np.nan)
        for c in range(n_gestures):
            values = nearest[(gesture_of == c) & np.isfinite(nearest)]
            if values.size:
                out[c] = float(np.quantile(values, self.quantile))
        return out

    def calibrate(
        self, pairwise: np.ndarray, gesture_of: np.ndarray, n_gestures: int, tau: float, performer_of: np.ndarray
    ) -> Judge:
        """The per-gesture thresholds of a repertoire."""
        q = self.spreads(np.asarray(pairwise, dtype=float), np.asarray(gesture_of), n_gestures, performer_of)
        known = np.isfinite(q)
        if known.any():
            theta = self.alpha_multi * np.where(known, q, float(np.median(q[known])))
        else:
            theta = np.full(n_gestures, self.alpha_single * tau)
        return SpreadJudge(theta)
