"""Algorithm 1 of 001: cover an object path with Gaussians by arc length.

A Gaussian formed by accumulating frames over time is tiny where the object moves slowly (a push starts
and ends slowly); 001 places them by arc length instead, so that each covers the same stretch of path.
A path of arc length ``L`` is cut at multiples of θ (:attr:`~kinretarget.actions.params.CoverParams.arc_step`)
from its start into ``⌈L / θ⌉`` pieces; a last piece shorter than θ/2 joins the one before (a piece of a
few millimetres would be a Gaussian of noise). Each piece's frames give a Gaussian: their mean and their
covariance, plus a floor on the diagonal (:attr:`~kinretarget.actions.params.CoverParams.covariance_floor`)
so that the frames of a straight, noise-free push, which lie on a line, do not give a singular one.

The pieces are kept as sufficient statistics (frame count, sum, sum of outer products), so that merging
states of several sequences (:mod:`~kinretarget.actions.merge`) pools their frames exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kinretarget.actions.params import CoverParams
from kinretarget.errors import InvalidInputError

__all__ = ["LAST_SHARE", "Covering", "PooledGaussians", "cover_path", "gaussian_of"]

#: A last piece shorter than this share of θ joins the piece before it.
LAST_SHARE = 0.5


def gaussian_of(count: np.ndarray, total: np.ndarray, outer: np.ndarray, floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Means ``(K, 3)`` [m] and covariances ``(K, 3, 3)`` [m²] (biased, plus ``floor²`` on the diagonal) of
    frames summarised by their counts ``(K,)``, sums ``(K, 3)`` and sums of outer products ``(K, 3, 3)``."""
    n = count[:, None]
    mean = total / n
    cov = outer / n[:, :, None] - mean[:, :, None] * mean[:, None, :]
    cov = 0.5 * (cov + np.swapaxes(cov, 1, 2)) + (floor * floor) * np.eye(3)
    return mean, cov


class PooledGaussians:
    """Gaussians kept as pooled moments (frames ``counts``, position ``sums``, ``outers`` products) with a
    covariance ``floor`` [m]: what a covering's pieces and the model's states both are."""

    counts: np.ndarray
    sums: np.ndarray
    outers: np.ndarray
    floor: float

    @property
    def means(self) -> np.ndarray:
        """``(K, 3)`` the Gaussians' means [m]."""
        return gaussian_of(self.counts, self.sums, self.outers, self.floor)[0]

    @property
    def covariances(self) -> np.ndarray:
        """``(K, 3, 3)`` the Gaussians' covariances [m²], floor included."""
        return gaussian_of(self.counts, self.sums, self.outers, self.floor)[1]


@dataclass(frozen=True)
class Covering(PooledGaussians):
    """The Gaussians covering one object path, in path order.

    Attributes:
        counts: ``(K,)`` frames of each piece.
        sums: ``(K, 3)`` the sum of their positions [m].
        outers: ``(K, 3, 3)`` the sum of their outer products [m²].
        arc_starts: ``(K,)`` the arc length [m] where each piece starts (0 for the first).
        arc_ends: ``(K,)`` where it ends [m] (the path's arc length for the last).
        arc_sums: ``(K,)`` the sum of the arc lengths [m] of its frames.
        labels: ``(n,)`` the piece of each frame of the path.
        floor: the covariance floor [m] (a standard deviation).
    """

    counts: np.ndarray
    sums: np.ndarray
    outers: np.ndarray
    arc_starts: np.ndarray
    arc_ends: np.ndarray
    arc_sums: np.ndarray
    labels: np.ndarray
    floor: float

    @property
    def n_gaussians(self) -> int:
        """The number of Gaussians ``K``."""
        return int(self.counts.shape[0])

    @property
    def arc_length(self) -> float:
        """The arc length [m] of the path covered."""
        return float(self.arc_ends[-1])


def _piece_ends(length: float, step: float) -> np.ndarray:
    """The arc lengths [m] where the pieces of a path of ``length`` end, cut at multiples of ``step``."""
    k = max(1, math.ceil(length / step - 1e-9))
    ends = np.minimum(step * np.arange(1, k + 1), length)
    ends[-1] = length
    if k > 1 and length - step * (k - 1) < LAST_SHARE * step:
        ends = np.delete(ends, -2)  # the short remainder joins the piece before
    return ends


def cover_path(positions: object, arc: object, params: CoverParams | None = None) -> Covering:
    """Algorithm 1: the Gaussians covering a path, placed by its arc length.

    Args:
        positions: ``(n, 3)`` the frames the Gaussians are made of [m] (a segment's measured positions).
        arc: ``(n,)`` the arc length [m] of each frame along the path (non-decreasing, from 0; a
            segment's smoothed arc lengths, since noise would inflate the raw ones).
        params: θ and the covariance floor (default :class:`CoverParams`).

    Raises:
        InvalidInputError: shapes that differ, fewer than 2 frames, non-finite values, an arc length that
            decreases, or a path of zero length.
    """
    params = params if params is not None else CoverParams()
    P = np.asarray(positions, dtype=float)
    s = np.asarray(arc, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or s.shape != (P.shape[0],) or P.shape[0] < 2:
        raise InvalidInputError(
            f"cover_path needs positions (n, 3) and arc lengths (n,) with n >= 2, got {P.shape} and {s.shape}"
        )
    if not (np.isfinite(P).all() and np.isfinite(s).all()):
        raise InvalidInputError("cover_path: the positions or arc lengths have NaN or infinite values")
    if (np.diff(s) < 0).any() or s[-1] <= 0.0:
        raise InvalidInputError(f"cover_path: arc lengths must not decrease and must end above 0 m, got {s[-1]!r}")
    ends = _piece_ends(float(s[-1] - s[0]), params.arc_step)
    labels = np.minimum(np.searchsorted(ends, s - s[0], side="right"), ends.shape[0] - 1)
    # a piece without frames (the path stepped over it) gives its stretch to the piece after
    kept = np.unique(labels)
    ends = ends[kept]
    ends[-1] = float(s[-1] - s[0])
    labels = np.searchsorted(kept, labels)
    k = kept.shape[0]
    counts = np.bincount(labels, minlength=k)
    sums = np.zeros((k, 3))
    np.add.at(sums, labels, P)
    outers = np.zeros((k, 3, 3))
    np.add.at(outers, labels, P[:, :, None] * P[:, None, :])
    arc_sums = np.bincount(labels, weights=s - s[0], minlength=k)
    starts = np.concatenate([[0.0], ends[:-1]])
    return Covering(counts, sums, outers, starts, ends, arc_sums, labels, params.covariance_floor)
