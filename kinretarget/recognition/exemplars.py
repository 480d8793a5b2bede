"""The distances between a repertoire's exemplars, which the confidence scale and the novelty rule need.

DTW of features is asymmetric (the observed side brings its running arm weights, the memorised side its
final ones), so each pair is taken at the smaller of its two directions. :class:`ExemplarDistances`
computes a pair once and keeps it for as long as it lives (while the feature map stays the same), so a
:class:`~kinretarget.recognition.Recognizer` that learns one behaviour computes one row and one column,
and one whose repertoire loses a gesture and gets the same :class:`Behaviour` objects back computes nothing.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from kinretarget.recognition.behaviour import Behaviour
from kinretarget.recognition.dtw import OnlineDtw
from kinretarget.recognition.features import FeatureMap, Features

__all__ = ["ExemplarDistances"]


class ExemplarDistances:
    """Pair distances of every exemplar seen, keyed by the :class:`Behaviour` objects (which it pins, so
    that their ids are not reused)."""

    def __init__(self) -> None:
        self._pairs: dict[tuple[int, int], float] = {}
        self._seen: dict[int, Behaviour] = {}
        self._features: FeatureMap | None = None

    def matrix(
        self, behaviours: Sequence[Behaviour], mapped: Sequence[Features], dtw: OnlineDtw, features: FeatureMap
    ) -> np.ndarray:
        """``(n, n)`` normalised full distances between ``behaviours``, symmetric, 0 on the diagonal.

        Args:
            behaviours: the exemplars.
            mapped: their features, in the same order.
            dtw: the online DTW whose memorised sequences are ``mapped`` (its metric, band, weights and
                normalisation are the distances').
            features: the feature map of ``mapped``; another one than the last call's clears the cache.
        """
        if self._features != features:
            self._pairs.clear()
            self._seen.clear()
            self._features = features
        n = len(behaviours)
        keys = [id(b) for b in behaviours]
        new = [k for k, key in enumerate(keys) if key not in self._seen]
        old = [k for k, key in enumerate(keys) if key in self._seen]
        M = np.zeros((n, n))
        for a in old:
            for c in old:
                if a < c:
                    M[a, c] = M[c, a] = self._pairs[keys[a], keys[c]]
        if new:
            both = _rows(new, mapped, dtw, features.symmetric)
            M[new, :] = both
            M[:, new] = both.T
            for i, a in enumerate(new):
                for c in range(n):
                    self._pairs[keys[a], keys[c]] = self._pairs[keys[c], keys[a]] = float(both[i, c])
            self._seen.update({keys[a]: behaviours[a] for a in new})
        M[np.arange(n), np.arange(n)] = 0.0
        return M


def _rows(new: list[int], mapped: Sequence[Features], dtw: OnlineDtw, symmetric: bool) -> np.ndarray:
    """``(len(new), n)`` the distances of the new exemplars to every one, each pair at its smaller direction."""
    n = len(mapped)
    if symmetric and len(new) == n:
        # a symmetric cost: each pair once, the earlier exemplar played against the later ones
        M = np.zeros((n, n))
        for a in range(n - 1):
            d = dtw.evaluate(mapped[a].sequence, first=a + 1).normalised[a + 1 :]
            M[a, a + 1 :] = d
            M[a + 1 :, a] = d
        return M
    rows = np.stack([dtw.evaluate(mapped[a].sequence, weights=mapped[a].weights).normalised for a in new])
    if symmetric:
        return rows
    if len(new) == n:
        out: np.ndarray = np.fmin(rows, rows.T)
        return out
    return _against_new(new, rows, mapped, dtw)


def _against_new(new: list[int], rows: np.ndarray, mapped: Sequence[Features], dtw: OnlineDtw) -> np.ndarray:
    """``(len(new), n)``: each new exemplar against every one (``rows``) and every one against the new alone."""
    fresh = OnlineDtw(
        [mapped[a].sequence for a in new],
        dtw.metric,
        dtw.band,
        weights=np.stack([mapped[a].final_weights for a in new]),
        normalisation=dtw.normalisation,
    )
    cols = np.stack([fresh.evaluate(f.sequence, weights=f.weights).normalised for f in mapped])
    out: np.ndarray = np.fmin(rows, cols.T)
    return out
