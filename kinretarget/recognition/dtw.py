r"""Dynamic time warping (Sakoe & Chiba 1978) of behaviours, offline and online (003 §5.3).

Definitions (``x`` the observed sequence, frames ``i = 0..n-1``; ``y`` a memorised one, ``j = 0..m-1``;
both ``(·, A, 3)`` [m]):

- local cost, ``metric="euclidean"`` (the default): :math:`c(i, j) = \sum_a \lVert x_{i,a} - y_{j,a}\rVert_2`
  [m], the wrist distances summed over arms; ``metric="sqeuclidean"``: :math:`\sum_a \lVert x_{i,a} -
  y_{j,a}\rVert_2^2` [m²] (dtaidistance's default, kept to compare with it).
- accumulated cost: :math:`D(0, 0) = c(0, 0)`,
  :math:`D(i, j) = c(i, j) + \min\{D(i-1, j-1), D(i-1, j), D(i, j-1)\}` (steps (1,1), (1,0), (0,1), weight 1),
  with :math:`D = \infty` outside the band. ``K(i, j)`` is the number of aligned pairs on the path that
  gives ``D(i, j)`` (predecessor ties go to the diagonal, then to ``(i-1, j)``, then to ``(i, j-1)``).
- band (optional, Sakoe-Chiba): cell ``(i, j)`` is allowed when :math:`|i - j| \le w`, with
  :math:`w = \lceil \text{band} \cdot m\rceil` per memorised behaviour, so the band scales with the
  behaviour's length. The diagonal ``j = i`` assumes the performance runs at the memorised speed; a copy
  played ``s`` times slower ends at ``i = s m``, so the full distance needs ``band >= |s - 1|``.
  ``band=None`` is no band; a band of ``max(n, m) / m`` or more is the same.
- full distance: :math:`D(n-1, m-1)` (the whole of ``y``); normalised (``normalisation="path"``):
  :math:`D(n-1, m-1) / K(n-1, m-1)`, or (``"lengths"``) :math:`D(n-1, m-1) / (n + m)`.
- open-end distance (the observed prefix against the best prefix of ``y``):
  :math:`\min_j D(n-1, j) / K(n-1, j)`, or (``"lengths"``) :math:`\min_j D(n-1, j) / (n + j + 1)`.
- weights (optional): a sequence's frame may hold ``G`` groups of 3 numbers (the arms, or the feature
  groups of :mod:`kinretarget.recognition.features`), and group ``g`` of memorised behaviour ``b``
  costs :math:`\max(w^x_g, w^y_{b,g})\,\lVert x_{i,g} - y_{j,g}\rVert`, with ``w^y`` fixed per behaviour and
  ``w^x`` given with each observed frame (default 0: the memorised weights alone, which are 1 by default).

Normalisation by the path length ``K`` makes the distance the mean local cost along the alignment, in
metres (per arm sum), whatever the lengths; it is path-dependent, which is why ``K`` rides along with
``D``, and the DP minimises ``D``, not ``D / K``, the usual approximation. Dividing by ``n + m`` instead
(the path's extent, not its count of pairs) does not reward a path for taking many cheap steps: on the
Bandai gestures across styles it is 10-20 points better (``docs/recognition_experiment.md``), and it is
the :class:`~kinretarget.recognition.Recognizer`'s default.

dtaidistance's ``dtw_ndim.distance(x, y)`` (``inner_dist="squared euclidean"``) is
:math:`\sqrt{D}` of our ``sqeuclidean`` metric on the arms flattened to ``(n, 3A)``; with
``inner_dist="euclidean"`` it is our ``euclidean`` ``D`` for one arm (for several arms it takes the norm
of the concatenated vector, not the sum of per-arm norms).

The compiled kernels (one for a whole repertoire): :mod:`kinretarget.recognition.dtw_kernels`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal, get_args

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.options import choice
from kinretarget.recognition.behaviour import as_sequence
from kinretarget.recognition.dtw_kernels import pair_distance, run_columns, step_columns

__all__ = [
    "METRICS",
    "NORMALISATIONS",
    "DtwResult",
    "DtwTrace",
    "Metric",
    "Normalisation",
    "OnlineDtw",
    "band_widths",
    "check_frame",
    "dtw_distance",
    "pairwise_distances",
]

#: The local cost of a DTW cell (see the module docstring).
Metric = Literal["euclidean", "sqeuclidean"]
METRICS: tuple[Metric, ...] = get_args(Metric)

#: What a DTW distance is divided by: the path's count of aligned pairs, or the two lengths' sum.
Normalisation = Literal["path", "lengths"]
NORMALISATIONS: tuple[Normalisation, ...] = get_args(Normalisation)


def _check_metric(metric: object) -> bool:
    """Whether ``metric`` (checked) is the squared euclidean one.

    Raises:
        UnknownNameError: not one of :data:`METRICS` (the message lists them).
    """
    return choice("DTW metric", metric, METRICS) == "sqeuclidean"


def _by_lengths(normalisation: object) -> bool:
    """Whether ``normalisation`` (checked) divides by the lengths' sum.

    Raises:
        UnknownNameError: not one of :data:`NORMALISATIONS`.
    """
    return choice("DTW normalisation", normalisation, NORMALISATIONS) == "lengths"


def band_widths(lengths: Any, band: float | None) -> np.ndarray:
    """Band half-widths ``ceil(band * m)`` [frames] per memorised length ``m``, or ``-1`` (no band) for ``None``.

    Raises:
        InvalidInputError: a band that is not a positive finite number.
    """
    m = np.asarray(lengths, dtype=np.int64)
    if band is None:
        return np.full(m.shape, -1, dtype=np.int64)
    if not (isinstance(band, (int, float)) and math.isfinite(band) and band > 0):
        raise InvalidInputError(f"band must be a positive fraction of the memorised length (or None), got {band!r}")
    out: np.ndarray = np.ceil(band * m - 1e-9).astype(np.int64)
    return out


@dataclass(frozen=True)
class DtwResult:
    """Full DTW of two sequences.

    Attributes:
        distance: ``D(n-1, m-1)``, [m] for ``euclidean`` ([m²] for ``sqeuclidean``); ``inf`` if the band
            excludes the end.
        path_length: ``K(n-1, m-1)``, aligned pairs on the optimal path (0 if excluded).
        normalised: ``distance / path_length`` (or ``/ (n + m)``), the mean local cost [m] (``inf`` if excluded).
    """

    distance: float
    path_length: int
    normalised: float


def dtw_distance(
    x: Any, y: Any, metric: Metric = "euclidean", band: float | None = None, normalisation: Normalisation = "path"
) -> DtwResult:
    """Offline full DTW of an observed sequence ``x`` against a memorised one ``y`` (see the module docstring).

    Args:
        x: ``(n, A, 3)`` [m] (``(n, 3)`` for one arm).
        y: ``(m, A, 3)`` [m], the same number of arms.
        metric: ``"euclidean"`` or ``"sqeuclidean"``.
        band: Sakoe-Chiba half-width as a fraction of ``m``, or ``None``.
        normalisation: ``"path"`` (by ``K``) or ``"lengths"`` (by ``n + m``).

    Raises:
        InvalidInputError: bad sequences, different arm counts, bad band.
        UnknownNameError: an unknown metric or normalisation.
    """
    sq = _check_metric(metric)
    by_lengths = _by_lengths(normalisation)
    xa = as_sequence(x, "x")
    ya = as_sequence(y, "y", arms=xa.shape[1])
    w = int(band_widths([ya.shape[0]], band)[0])
    d, k = pair_distance(xa, ya, w, sq)
    if k == 0:
        return DtwResult(float(d), 0, math.inf)
    return DtwResult(float(d), int(k), float(d / (xa.shape[0] + ya.shape[0] if by_lengths else k)))


def _buffer(sequences: Sequence[Any], arms: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    if len(sequences) == 0:
        return np.zeros((0, arms or 1, 3)), np.zeros(1, dtype=np.int64)
    arrays = [as_sequence(s, f"sequence {k}", arms=arms) for k, s in enumerate(sequences)]
    A = arrays[0].shape[1]
    for k, a in enumerate(arrays):
        if a.shape[1] != A:
            raise InvalidInputError(f"sequence {k} has {a.shape[1]} arm(s), sequence 0 has {A}: they must agree")
    offsets = np.zeros(len(arrays) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum([a.shape[0] for a in arrays])
    return np.ascontiguousarray(np.concatenate(arrays, axis=0)), offsets


def pairwise_distances(
    sequences: Sequence[Any],
    metric: Metric = "euclidean",
    band: float | None = None,
    normalisation: Normalisation = "path",
) -> np.ndarray:
    """Normalised full DTW distances ``(n, n)`` [m] between sequences: entry ``[a, b]`` is ``a`` observed against ``b``.

    The diagonal is 0 (each row is one compiled pass of ``a`` against all the others).

    Raises:
        InvalidInputError: bad sequences, mixed arm counts, bad band.
        UnknownNameError: an unknown metric or normalisation.
    """
    dtw = OnlineDtw(sequences, metric, band, normalisation=normalisation)
    out = np.zeros((dtw.n, dtw.n))
    for a in range(dtw.n):
        out[a] = dtw.evaluate(dtw.sequence(a)).normalised
        out[a, a] = 0.0
    return out


@dataclass(frozen=True)
class DtwTrace:
    """An observed sequence run through the online DTW against every memorised one.

    Attributes:
        open_trace: ``(T, n)`` open-end normalised distances after each observed frame [m].
        full: ``(n,)`` full distances ``D(T-1, m-1)`` (unnormalised).
        path_length: ``(n,)`` their path lengths ``K``.
        normalised: ``(n,)`` normalised full distances [m] (``inf`` where the band excludes the end).
    """

    open_trace: np.ndarray
    full: np.ndarray
    path_length: np.ndarray
    normalised: np.ndarray

    @property
    def open_end(self) -> np.ndarray:
        """``(n,)`` open-end normalised distances after the last frame [m]."""
        out: np.ndarray = self.open_trace[-1]
        return out


def check_frame(frame: Any, groups: int, t: int = 0) -> np.ndarray:
    """``frame`` (observed frame ``t``) as a float ``(groups, 3)`` array [m].

    Raises:
        InvalidInputError: a wrong shape or non-finite values.
    """
    try:
        x = np.ascontiguousarray(frame, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"a frame must be numbers of shape ({groups}, 3) [m]: {exc}") from exc
    if x.shape == (3,) and groups == 1:
        x = x[None, :]
    if x.shape != (groups, 3):
        raise InvalidInputError(f"a frame must have shape ({groups}, 3) (arms, xyz) [m], got {x.shape}")
    # a finite sum proves every entry finite, and is cheaper than isfinite on a 6-element array
    if not math.isfinite(float(x.sum())) and not np.isfinite(x).all():
        raise InvalidInputError(f"frame {t} has NaN or infinite values: {x.tolist()}")
    return x


def _check_weights(weights: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    try:
        w = np.ascontiguousarray(weights, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what} must be numbers of shape {shape}: {exc}") from exc
    if w.shape != shape:
        raise InvalidInputError(f"{what} must have shape {shape} (one per group of 3 numbers), got {w.shape}")
    if not (np.isfinite(w).all() and (w >= 0).all()):
        raise InvalidInputError(f"{what} must be finite and non-negative, got {w.tolist()}")
    return w


class OnlineDtw:
    """Open-end, start-anchored DTW of one observed stream against many memorised sequences at once.

    Each memorised sequence ``b`` keeps its last DTW column ``D(i, ·)`` (and path lengths ``K``) in one
    concatenated buffer (``offsets[b]:offsets[b+1]``, stored coordinate-major so that the local costs of
    a frame against the whole repertoire are one vectorised pass); :meth:`update` advances them all by one
    observed frame in one compiled call, ``O(sum of lengths)``.

    Args:
        sequences: memorised ``(m_b, G, 3)`` arrays [m], all with the same ``G`` (arms or feature groups).
        metric: ``"euclidean"`` or ``"sqeuclidean"`` (see the module docstring).
        band: Sakoe-Chiba half-width as a fraction of each memorised length, or ``None``.
        arms: the number of groups ``G``, needed when ``sequences`` is empty (default 1 then).
        weights: ``(n, G)`` non-negative weights of each memorised sequence's groups (default 1).
        normalisation: ``"path"`` or ``"lengths"`` (see the module docstring).

    Raises:
        InvalidInputError: bad sequences, mixed group counts, bad band or weights.
        UnknownNameError: an unknown metric or normalisation.
    """

    def __init__(
        self,
        sequences: Sequence[Any],
        metric: Metric = "euclidean",
        band: float | None = None,
        arms: int | None = None,
        *,
        weights: Any = None,
        normalisation: Normalisation = "path",
    ) -> None:
        self._sq = _check_metric(metric)
        self._by_lengths = _by_lengths(normalisation)
        self.metric: Metric = metric
        self.normalisation: Normalisation = normalisation
        self.band = band
        seq, self._offsets = _buffer(sequences, arms)
        self._seq = seq
        self.n_arms = int(seq.shape[1])
        self._cols = np.ascontiguousarray(seq.reshape(seq.shape[0], 3 * self.n_arms).T)  # (3G, N)
        self.lengths: np.ndarray = np.diff(self._offsets)
        self._widths = band_widths(self.lengths, band)
        N, n = seq.shape[0], len(self.lengths)
        shape = (n, self.n_arms)
        self._wy = np.ones(shape) if weights is None else _check_weights(weights, shape, "memorised weights")
        self._wx0 = np.zeros(self.n_arms)
        self._D = np.full(N, np.inf)
        self._K = np.zeros(N)
        self._cost = np.zeros(N)
        self._open = np.full(n, np.inf)
        self._full = np.full(n, np.inf)
        self._full_k = np.zeros(n)
        self.t = 0

    @property
    def n(self) -> int:
        """Number of memorised sequences."""
        return len(self.lengths)

    @property
    def weights(self) -> np.ndarray:
        """``(n, G)`` the memorised sequences' group weights."""
        return self._wy.copy()

    def sequence(self, b: int) -> np.ndarray:
        """Memorised sequence ``b`` ``(m_b, G, 3)`` [m] (a read-only view of the buffer)."""
        view = self._seq[self._offsets[b] : self._offsets[b + 1]]
        view.setflags(write=False)
        return view

    def reset(self) -> None:
        """Forget the observed stream (the next frame is frame 0)."""
        self._D.fill(np.inf)
        self._K.fill(0.0)
        self._open.fill(np.inf)
        self._full.fill(np.inf)
        self._full_k.fill(0.0)
        self.t = 0

    def check_frame(self, frame: Any) -> np.ndarray:
        """``frame`` as a float ``(G, 3)`` array [m]; raises InvalidInputError on a wrong shape or non-finite values."""
        return check_frame(frame, self.n_arms, self.t)

    def update(self, frame: Any, weights: Any = None) -> np.ndarray:
        """Advance by one observed frame ``(G, 3)`` [m]; returns the open-end normalised distances ``(n,)`` [m].

        Args:
            frame: the observed frame.
            weights: ``(G,)`` the observed frame's group weights (default 0: the memorised ones rule).
        """
        x = self.check_frame(frame)
        wx = self._wx0 if weights is None else _check_weights(weights, (self.n_arms,), "frame weights")
        step_columns(
            x,
            self._cols,
            self._offsets,
            self._widths,
            0,
            self.t,
            wx,
            self._wy,
            self._sq,
            self._by_lengths,
            self._D,
            self._K,
            self._cost,
            self._open,
            self._full,
            self._full_k,
        )
        self.t += 1
        return self._open.copy()

    @property
    def open_end(self) -> np.ndarray:
        """``(n,)`` open-end normalised distances after the last frame [m] (``inf`` before any)."""
        return self._open.copy()

    @property
    def full(self) -> np.ndarray:
        """``(n,)`` full distances ``D(t-1, m-1)`` (unnormalised)."""
        return self._full.copy()

    @property
    def path_length(self) -> np.ndarray:
        """``(n,)`` path lengths ``K(t-1, m-1)`` (integers)."""
        out: np.ndarray = self._full_k.astype(np.int64)
        return out

    def _normalise(self, full: np.ndarray, k: np.ndarray, t: int) -> np.ndarray:
        out = np.full(full.shape, np.inf)
        ok = k > 0
        out[ok] = full[ok] / ((t + self.lengths[ok]) if self._by_lengths else k[ok])
        return out

    @property
    def normalised(self) -> np.ndarray:
        """``(n,)`` normalised full distances [m] (``inf`` where the band excludes the end)."""
        return self._normalise(self._full, self._full_k, self.t)

    def evaluate(self, xs: Any, first: int = 0, weights: Any = None) -> DtwTrace:
        """Run a whole observed sequence ``(T, G, 3)`` [m] from a fresh state; the online state is untouched.

        Args:
            xs: the observed sequence.
            first: compare with memorised sequences ``first..n-1`` only (the others are left ``inf``).
            weights: ``(T, G)`` the observed frames' group weights (default 0, see :meth:`update`).
        """
        x = as_sequence(xs, "observed sequence", arms=self.n_arms)
        if not (isinstance(first, (int, np.integer)) and 0 <= first <= self.n):
            raise InvalidInputError(f"first must be in [0, {self.n}], got {first!r}")
        T = x.shape[0]
        wxs = np.zeros((T, self.n_arms)) if weights is None else _check_weights(weights, (T, self.n_arms), "weights")
        N = self._seq.shape[0]
        D = np.full(N, np.inf)
        K = np.zeros(N)
        cost = np.zeros(N)
        trace = np.full((T, self.n), np.inf)
        full = np.full(self.n, np.inf)
        full_k = np.zeros(self.n)
        if first < self.n:
            run_columns(
                x,
                self._cols,
                self._offsets,
                self._widths,
                int(first),
                wxs,
                self._wy,
                self._sq,
                self._by_lengths,
                D,
                K,
                cost,
                trace,
                full,
                full_k,
            )
        return DtwTrace(trace, full, full_k.astype(np.int64), self._normalise(full, full_k, T))
