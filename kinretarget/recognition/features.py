r"""Features of a wrist path that do not depend on where, how large and with which arm a performer moves.

Measured on the Bandai gestures across styles (``docs/recognition_experiment.md``, issue 15): the raw
wrist paths fail because performers gesture at different heights and sizes, and because the arm that
hardly moves still costs as much as the one that gestures. :class:`StyleFeatures` maps a wrist path
``p`` ``(T, A, 3)`` [m] (each arm in its shoulder frame, at ``rate`` [Hz]) to ``2A`` groups of 3 numbers
per frame, and each group gets a weight, every quantity *causal* (frame ``t`` uses frames ``0..t`` only,
so :class:`FeatureStream` gives online exactly what :meth:`StyleFeatures.transform` gives offline):

- **position, centred and scaled** (groups ``0..A-1``): with :math:`\mu_{t,a}` the running mean of arm
  ``a``'s wrist and :math:`\sigma_t` the running spread about it, pooled over the arms
  (:math:`\sigma_t^2 = \overline{|p|^2} - \overline{|\mu|^2}`, averaged over arms and frames ``0..t``),

  .. math:: u_{t,a} = R\,\frac{p_{t,a} - \mu_{t,a}}{\max(\sigma_t,\ s_0 R)}

  with ``R`` the robot's reach [m] and :math:`s_0` = ``spread_floor`` (a still arm is not blown up);
- **direction of motion** (groups ``A..2A-1``): with :math:`v_{t,a} = (p_{t,a} - p_{t-d,a})\,f/d` [m/s]
  (``d`` = ``lag`` frames, ``f`` = ``rate``, :math:`p_{t<0} = p_0`),

  .. math:: r_{t,a} = R\,\frac{v_{t,a}}{\sqrt{|v_{t,a}|^2 + (v_0 R)^2}}

  a unit direction for fast motion that fades to zero below :math:`v_0 R` (``direction_floor`` times the
  reach per second);
- **weights**: group weights ``position_weight`` and ``1 - position_weight``, each times its arm's share
  of the motion so far, :math:`W_{t,a} = A (L_{t,a} + e) / \sum_b (L_{t,b} + e)` with :math:`L_{t,a}` the
  wrist's path length up to ``t`` and :math:`e` = ``arm_floor`` times the mean :math:`L_t` (two arms that
  move alike weigh 1 each; a still arm weighs little). A memorised behaviour keeps the weights of its
  last frame; the DTW cost of a group is weighted by the larger of the observed and the memorised weight
  (:mod:`kinretarget.recognition.dtw`), so an arm counts when either performance moves it.

Features are in metres of reach (``R`` times a dimensionless number), so distances keep the scale of
the raw paths' and a repertoire's confidence scale reads the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.recognition.behaviour import Encoding, as_sequence

if TYPE_CHECKING:
    from kinretarget.recognition.repertoire import Repertoire

__all__ = [
    "FeatureMap",
    "FeatureStream",
    "Features",
    "RawFeatures",
    "RawStream",
    "StyleFeatures",
    "default_features",
]

_DEFAULT_REACH = 0.5  # [m] a human-sized arm, for a paths repertoire with neither reach nor exemplars
_TINY = 1e-12  # [m] keeps the arm shares defined before anything moved (every arm then weighs 1)


@dataclass(frozen=True)
class Features:
    """A behaviour's sequence in feature space: what the DTW compares.

    Attributes:
        sequence: ``(T, G, 3)`` features per frame (``G`` groups of 3 numbers).
        weights: ``(T, G)`` non-negative group weights per frame (the running ones for a causal map).
    """

    sequence: np.ndarray
    weights: np.ndarray

    @property
    def final_weights(self) -> np.ndarray:
        """``(G,)`` the weights after the last frame (a memorised behaviour's)."""
        out: np.ndarray = self.weights[-1]
        return out


@dataclass(frozen=True)
class StyleFeatures:
    """Centred, scaled positions and directions of motion, arms weighted by motion (module docstring).

    Attributes:
        reach: the robot's arm reach ``R`` [m] (its largest shoulder-to-wrist distance).
        rate: frames per second of the sequences [Hz].
        spread_floor: ``s_0``, the lowest spread as a share of the reach.
        lag: ``d``, frames of the backward difference that gives the velocity.
        direction_floor: ``v_0``, the speed below which the direction fades, as reaches per second.
        position_weight: the positions' share of the cost (the directions get the rest).
        arm_floor: ``e`` as a share of the mean path length.

    Raises:
        InvalidInputError: a parameter out of its range.
    """

    reach: float
    rate: float = 30.0
    spread_floor: float = 0.05
    lag: int = 3
    direction_floor: float = 0.25
    position_weight: float = 0.5
    arm_floor: float = 0.05

    def __post_init__(self) -> None:
        for name in ("reach", "rate", "spread_floor", "direction_floor"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InvalidInputError(f"StyleFeatures.{name} must be a positive number, got {value!r}")
        if not (isinstance(self.lag, int) and self.lag >= 1):
            raise InvalidInputError(f"StyleFeatures.lag must be a whole number of frames >= 1, got {self.lag!r}")
        if not (isinstance(self.position_weight, (int, float)) and 0.0 <= self.position_weight <= 1.0):
            raise InvalidInputError(f"StyleFeatures.position_weight must be in [0, 1], got {self.position_weight!r}")
        if not (isinstance(self.arm_floor, (int, float)) and self.arm_floor >= 0):
            raise InvalidInputError(f"StyleFeatures.arm_floor must be >= 0, got {self.arm_floor!r}")

    #: DTW of these features is not symmetric: the observed side's arm weights are running ones.
    symmetric = False

    def groups(self, arms: int) -> int:
        """Feature groups per frame for ``arms`` arms."""
        return 2 * arms

    def transform(self, sequence: Any) -> Features:
        """The features of a whole wrist path ``(T, A, 3)`` [m] (``(T, 3)`` for one arm).

        Raises:
            InvalidInputError: a bad sequence (shape, no frame, NaN).
        """
        p = as_sequence(sequence, "wrist path")
        T, A = p.shape[:2]
        count = np.arange(1, T + 1, dtype=float)
        mu = np.cumsum(p, axis=0) / count[:, None, None]
        mean_sq = np.cumsum((p**2).sum(axis=2).mean(axis=1)) / count
        spread = np.sqrt(np.maximum(mean_sq - (mu**2).sum(axis=2).mean(axis=1), 0.0))
        R = float(self.reach)
        u = R * (p - mu) / np.maximum(spread, self.spread_floor * R)[:, None, None]
        d = self.lag
        before = np.concatenate([np.repeat(p[:1], d, axis=0), p[:-d]], axis=0) if d < T else np.repeat(p[:1], T, 0)
        v = (p - before) * (self.rate / d)
        speed_sq = (v**2).sum(axis=2, keepdims=True)
        r = R * v / np.sqrt(speed_sq + (self.direction_floor * R) ** 2)
        steps = np.zeros((T, A))
        steps[1:] = np.linalg.norm(np.diff(p, axis=0), axis=2)
        shares = self._shares(np.cumsum(steps, axis=0))
        weights = np.concatenate([self.position_weight * shares, (1.0 - self.position_weight) * shares], axis=1)
        return Features(np.ascontiguousarray(np.concatenate([u, r], axis=1)), weights)

    def _shares(self, lengths: np.ndarray) -> np.ndarray:
        """``(..., A)`` arm shares of motion from path lengths ``(..., A)`` [m]."""
        A = lengths.shape[-1]
        e = self.arm_floor * np.maximum(lengths.mean(axis=-1, keepdims=True), _TINY)
        out: np.ndarray = A * (lengths + e) / (lengths + e).sum(axis=-1, keepdims=True)
        return out

    def stream(self, arms: int) -> FeatureStream:
        """A fresh online map of ``arms`` arms."""
        return FeatureStream(self, arms)


class FeatureStream:
    """:class:`StyleFeatures` frame by frame, in ``O(A)`` per frame (running sums and the last ``lag`` frames).

    Args:
        features: the map.
        arms: the number of arms ``A`` of a frame ``(A, 3)``.
    """

    def __init__(self, features: StyleFeatures, arms: int) -> None:
        self.features = features
        self.arms = int(arms)
        self.reset()

    def reset(self) -> None:
        """Forget the frames seen (the next is frame 0)."""
        A = self.arms
        self.t = 0
        self._sum = np.zeros((A, 3))
        self._sum_sq = 0.0
        self._length = np.zeros(A)
        self._recent: list[np.ndarray] = []

    def update(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The features ``(2A, 3)`` and group weights ``(2A,)`` of the next frame ``(A, 3)`` [m] (checked finite)."""
        f = self.features
        p = frame
        if self._recent:
            self._length += np.sqrt(((p - self._recent[-1]) ** 2).sum(axis=1))
        self.t += 1
        self._sum += p
        self._sum_sq += float((p * p).sum()) / self.arms
        mu = self._sum / self.t
        spread = math.sqrt(max(self._sum_sq / self.t - float((mu * mu).sum()) / self.arms, 0.0))
        R = float(f.reach)
        u = R * (p - mu) / max(spread, f.spread_floor * R)
        before = self._recent[0] if self._recent else p  # p[t - lag], or p[0] near the start
        v = (p - before) * (f.rate / f.lag)
        r = R * v / np.sqrt((v * v).sum(axis=1, keepdims=True) + (f.direction_floor * R) ** 2)
        self._recent.append(p.copy())
        if len(self._recent) > f.lag:
            self._recent.pop(0)
        shares = f._shares(self._length)
        weights = np.concatenate([f.position_weight * shares, (1.0 - f.position_weight) * shares])
        return np.concatenate([u, r], axis=0), weights


@dataclass(frozen=True)
class RawFeatures:
    """The sequence itself, one group per arm, every weight 1: 003's comparison of wrist points or cells."""

    #: unit weights: DTW of raw sequences is symmetric, each pair needs one direction.
    symmetric = True

    def groups(self, arms: int) -> int:
        """Feature groups per frame for ``arms`` arms."""
        return arms

    def transform(self, sequence: Any) -> Features:
        """The sequence ``(T, A, 3)`` [m] and unit weights.

        Raises:
            InvalidInputError: a bad sequence (shape, no frame, NaN).
        """
        p = as_sequence(sequence, "sequence")
        return Features(p, np.ones(p.shape[:2]))

    def stream(self, arms: int) -> RawStream:
        """A fresh online map of ``arms`` arms."""
        return RawStream(arms)


class RawStream:
    """:class:`RawFeatures` frame by frame."""

    def __init__(self, arms: int) -> None:
        self._ones = np.ones(int(arms))

    def reset(self) -> None:
        """Nothing to forget."""

    def update(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The frame ``(A, 3)`` and unit weights ``(A,)``."""
        return frame, self._ones


FeatureMap = StyleFeatures | RawFeatures
"""What a :class:`~kinretarget.recognition.Recognizer` compares: :class:`StyleFeatures` or :class:`RawFeatures`."""


def default_features(repertoire: Repertoire) -> FeatureMap:
    """The feature map a :class:`~kinretarget.recognition.Recognizer` uses unless told: :class:`StyleFeatures`
    for wrist paths (scaled by the repertoire's ``reach``, or else by the largest wrist distance of its
    exemplars, or 0.5 m when it has none), :class:`RawFeatures` for grid cells (they carry no timing)."""
    if repertoire.encoding is Encoding.CELLS:
        return RawFeatures()
    reach = repertoire.reach
    if reach is None:
        seen = [float(np.linalg.norm(b.sequence, axis=2).max()) for b in repertoire]
        reach = max(max(seen, default=_DEFAULT_REACH), 0.01)
    return StyleFeatures(reach=reach)
