r"""Which known gesture a performance is: the nearest exemplar, corrected by a rule learnt across performers.

The nearest-exemplar rule picks the gesture ``c`` of smallest distance :math:`d_c`. It has only the
exemplars; it cannot learn that one gesture's performances by a new person always lie further from its
exemplars than another's do (a wave against a raise-up of the same hand), or that a performance near
two look-alike gestures tends to be the one its distances to the *other* gestures point at.
:class:`CrossPerformerDiscriminant` learns that from the repertoire's own distances: with
:math:`x_c = \log(d_c / \tau)`, a linear score per gesture

.. math:: s_c = -a\,x_c + (W x)_c + b_c

fitted by multinomial logistic regression, with an L2 penalty ``strength`` on :math:`W` and :math:`b`
(so that it shrinks to the nearest-exemplar rule, :math:`s_c = -a\,x_c`). Each exemplar is a training
row whose distances are those to the exemplars of *other* performers only (``Behaviour.performer``;
untagged ones each their own), which is what a new performer's performance sees. The score is read back
as a corrected distance, so confidences and verdicts stay as before:

.. math:: d'_c = \tau\,e^{-s_c / a} = d_c\,e^{-((W x)_c + b_c) / a},

with :math:`x` clipped to the range the rows spanned (a performance identical to an exemplar keeps
:math:`d'_c = 0`). A repertoire whose exemplars cannot form two gestures' rows (all by one performer,
or one gesture) gets the identity, the nearest-exemplar rule; so does :class:`NearestExemplar`.
The strength was chosen on the Bandai development part (``docs/recognition_experiment.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from kinretarget.checks import positive

__all__ = [
    "DEFAULT_STRENGTH",
    "CrossPerformerDiscriminant",
    "DistanceCorrection",
    "GestureRule",
    "NearestExemplar",
    "cross_performer_rows",
]

DEFAULT_STRENGTH = 0.1  # chosen on the dev part: 0.03 / 0.1 / 0.3 gave P2 89.0 / 88.5 / 86.8 % on hoap
_A_BOUNDS = (1e-3, 1e3)  # the slope of the nearest-exemplar term, kept positive and finite


@dataclass(frozen=True)
class DistanceCorrection:
    r"""A fitted rule: per-gesture distances ``(..., C)`` in, corrected distances out (module docstring).

    Attributes:
        tau: the confidence scale the log-distances are taken against [m].
        a: the slope of the nearest-exemplar term (> 0).
        W: ``(C, C)`` the weights of the other gestures' log-distances.
        b: ``(C,)`` the per-gesture offsets.
        x_range: ``(low, high)`` the log-distances the training rows spanned.
    """

    tau: float
    a: float
    W: np.ndarray
    b: np.ndarray
    x_range: tuple[float, float]

    @classmethod
    def identity(cls, n_gestures: int, tau: float) -> DistanceCorrection:
        """The nearest-exemplar rule: every distance unchanged."""
        return cls(tau, 1.0, np.zeros((n_gestures, n_gestures)), np.zeros(n_gestures), (0.0, 0.0))

    @property
    def is_identity(self) -> bool:
        """Whether :meth:`apply` returns its input."""
        return not (self.W.any() or self.b.any())

    def log_distances(self, distances: np.ndarray) -> np.ndarray:
        """``(..., C)`` :math:`x`, clipped to :attr:`x_range`."""
        # a zero distance is the range's bottom, an infinite one its top
        x = np.log(np.maximum(np.asarray(distances, dtype=float), 1e-300) / self.tau)
        out: np.ndarray = np.clip(x, *self.x_range)
        return out

    def apply(self, distances: np.ndarray) -> np.ndarray:
        """``(..., C)`` the corrected distances :math:`d'` of per-gesture distances ``(..., C)`` [m]."""
        d = np.asarray(distances, dtype=float)
        if self.is_identity:
            return d.copy()
        shift = (self.log_distances(d) @ self.W.T + self.b) / self.a
        out: np.ndarray = d * np.exp(-shift)
        return out


class GestureRule(Protocol):
    """A rule before fitting: learns a :class:`DistanceCorrection` from a repertoire's distances."""

    def fit(
        self, pairwise: np.ndarray, gesture_of: np.ndarray, n_gestures: int, tau: float, performer_of: np.ndarray
    ) -> DistanceCorrection:
        """The correction of a repertoire: exemplar distances ``(n, n)``, each exemplar's gesture and performer."""
        ...


@dataclass(frozen=True)
class NearestExemplar:
    """The nearest exemplar decides (003's rule): the identity correction."""

    def fit(
        self, pairwise: np.ndarray, gesture_of: np.ndarray, n_gestures: int, tau: float, performer_of: np.ndarray
    ) -> DistanceCorrection:
        """The identity, whatever the repertoire."""
        return DistanceCorrection.identity(n_gestures, tau)


def cross_performer_rows(
    pairwise: np.ndarray, gesture_of: np.ndarray, n_gestures: int, performer_of: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The training rows: per exemplar, each gesture's nearest exemplar by another performer.

    Returns:
        ``(m, C)`` distances [m] (``inf`` for a gesture with no exemplar by another performer) and the ``(m,)``
        gesture of each row, for the exemplars that see their own gesture and another one that way (a row
        without its own gesture would teach that the answer is the gesture never seen).
    """
    P = np.asarray(pairwise, dtype=float)
    g = np.asarray(gesture_of)
    other = np.asarray(performer_of)[:, None] != np.asarray(performer_of)[None, :]
    rows = np.full((len(g), n_gestures), np.inf)
    for c in range(n_gestures):
        cols = g == c
        if cols.any():
            rows[:, c] = np.where(other[:, cols], P[:, cols], np.inf).min(axis=1)
    keep = np.isfinite(rows[np.arange(len(g)), g]) & (np.isfinite(rows).sum(axis=1) >= 2)
    return rows[keep], g[keep]


@dataclass(frozen=True)
class CrossPerformerDiscriminant:
    """Learns the correction from rows of cross-performer distances (module docstring).

    Attributes:
        strength: the L2 penalty on ``W`` and ``b`` (larger: nearer the nearest-exemplar rule).

    Raises:
        InvalidInputError: a strength that is not a positive number.
    """

    strength: float = DEFAULT_STRENGTH

    def __post_init__(self) -> None:
        positive("strength of the cross-performer rule", self.strength)

    def fit(
        self, pairwise: np.ndarray, gesture_of: np.ndarray, n_gestures: int, tau: float, performer_of: np.ndarray
    ) -> DistanceCorrection:
        """The correction of a repertoire; the identity when its rows hold fewer than two gestures."""
        rows, y = cross_performer_rows(pairwise, gesture_of, n_gestures, performer_of)
        if len(np.unique(y)) < 2:
            return DistanceCorrection.identity(n_gestures, tau)
        with np.errstate(divide="ignore"):
            x = np.log(rows / tau)
        finite = x[np.isfinite(x)]
        x_range = (float(finite.min()), float(finite.max()))
        # a gesture no other performer showed is as far as the furthest the rows saw
        X = np.clip(np.nan_to_num(x, nan=x_range[1], posinf=x_range[1]), *x_range)
        a, W, b = _logistic(X, y, n_gestures, float(self.strength))
        return DistanceCorrection(float(tau), a, W, b, x_range)


def _logistic(X: np.ndarray, y: np.ndarray, C: int, strength: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Multinomial logistic regression of ``y`` on scores ``-a X + X W^T + b``, L2 on ``W`` and ``b``."""
    from scipy.optimize import minimize  # the recognizer's import stays light

    m = X.shape[0]
    Y = np.zeros((m, C))
    Y[np.arange(m), y] = 1.0

    def loss(theta: np.ndarray) -> tuple[float, np.ndarray]:
        a, b, W = theta[0], theta[1 : C + 1], theta[C + 1 :].reshape(C, C)
        S = -a * X + X @ W.T + b
        S -= S.max(axis=1, keepdims=True)
        P = np.exp(S)
        P /= P.sum(axis=1, keepdims=True)
        value = -float(np.sum(Y * np.log(np.maximum(P, 1e-300)))) / m + strength * float(b @ b + np.sum(W * W))
        R = (P - Y) / m
        grad_W = R.T @ X + 2 * strength * W
        grad = np.concatenate([[-np.sum(R * X)], R.sum(axis=0) + 2 * strength * b, grad_W.ravel()])
        return value, grad

    theta0 = np.zeros(1 + C + C * C)
    theta0[0] = 1.0
    bounds = [_A_BOUNDS] + [(None, None)] * (C + C * C)
    theta = minimize(loss, theta0, jac=True, method="L-BFGS-B", bounds=bounds).x
    return float(theta[0]), theta[C + 1 :].reshape(C, C).copy(), theta[1 : C + 1].copy()
