"""What the 003 recognizer answers: confidences from distances, the repertoire's scale, the verdict.

The formulas are in :mod:`kinretarget.recognition.recognizer`'s docstring.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from kinretarget.learner import confidence_of, ranked_confidences

__all__ = [
    "DEFAULT_TAU_PER_ARM",
    "Recognition",
    "confidences_of",
    "repertoire_tau",
]

DEFAULT_TAU_PER_ARM = 0.15  # [m] the nearest-neighbour median of the Bandai repertoire is ~0.3 m for two arms
_TAU_FLOOR = 1e-3  # [m] identical memorised behaviours would otherwise give tau = 0


def confidences_of(distances: Any, tau: float) -> np.ndarray:
    """Confidences ``exp(-d / tau)`` in ``[0, 1]`` of normalised distances ``d`` [m] (``inf`` gives 0)."""
    d = np.asarray(distances, dtype=float)
    out: np.ndarray = np.exp(-d / tau)
    return out


def repertoire_tau(pairwise: Any, n_arms: int, gesture_of: Any = None) -> float:
    """The confidence scale ``tau`` [m] from a repertoire's pairwise normalised distances ``(n, n)``.

    The median over exemplars of the distance to the nearest exemplar of another gesture (``gesture_of``
    ``(n,)``: each exemplar's gesture; ``None``: every exemplar its own), each pair taken at the smaller
    of its two directions; :data:`DEFAULT_TAU_PER_ARM` times ``n_arms`` with fewer than two gestures or no
    finite distance; never below 1 mm.
    """
    M = np.asarray(pairwise, dtype=float)
    n = M.shape[0]
    g = np.arange(n) if gesture_of is None else np.asarray(gesture_of)
    if n < 2 or len(np.unique(g)) < 2:
        return DEFAULT_TAU_PER_ARM * n_arms
    S = np.fmin(M, M.T)
    S[g[:, None] == g[None, :]] = np.inf
    nearest = S.min(axis=1)
    finite = nearest[np.isfinite(nearest)]
    if finite.size == 0:
        return DEFAULT_TAU_PER_ARM * n_arms
    return max(float(np.median(finite)), _TAU_FLOOR)


@dataclass(frozen=True)
class Recognition:
    """The verdict on one performance.

    Attributes:
        names: the known gestures (behaviour labels), sorted.
        distances: ``(n,)`` normalised DTW distances [m] to each gesture's nearest exemplar (full or
            open-end, see ``complete``).
        confidences: ``(n,)`` in ``[0, 1]``, of the distances as the recognizer's gesture rule corrects them
            (:mod:`~kinretarget.recognition.discriminant`; the distances themselves for the nearest exemplar).
        best: the behaviour with the highest confidence (``None`` for an empty repertoire).
        novel: whether the performance is none of the gestures (:mod:`kinretarget.recognition.novelty`).
        margin: highest minus second-highest confidence (the highest alone for one behaviour; 0 for none).
        complete: whether the distances are full (both ends aligned) or open-end (a partial performance).
        tau: the confidence scale used [m].
    """

    names: tuple[str, ...]
    distances: np.ndarray
    confidences: np.ndarray
    best: str | None
    novel: bool
    margin: float
    complete: bool
    tau: float

    @property
    def recognised(self) -> str | None:
        """The behaviour recognised, or ``None`` when the performance is novel."""
        return None if self.novel else self.best

    def confidence(self, name: str) -> float:
        """The confidence of behaviour ``name``."""
        return confidence_of(self.names, self.confidences, name)

    def __str__(self) -> str:
        rows = ranked_confidences(self.names, self.confidences)
        verdict = "novel" if self.novel else f"recognised as {self.best!r}"
        return f"{verdict} (margin {self.margin:.2f}; {rows})"
