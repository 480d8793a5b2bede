r"""Discrete HMMs: the scaled forward and backward recursions and Baum-Welch's expected counts (Rabiner 1989).

An HMM of ``N`` states over ``M`` symbols is its start distribution ``pi (N,)``, transitions ``A (N, N)``
(rows: from) and emissions ``B (N, M)``. The scaled forward variables
:math:`\hat\alpha_t = \alpha_t / P(o_0 \dots o_t)` and their scales :math:`c_t` give
:math:`\log P(O) = \sum_t \log c_t` without underflow (000 §4.3 uses this scaled implementation);
the scaled backward variables give the expected counts of one sequence that a Baum-Welch re-estimation
adds up (:func:`expected_counts`).

Why not hmmlearn's ``CategoricalHMM`` (measured on this machine, 10 HMMs of 6 states over 31 symbols,
sequences of 12): its ``score`` takes 7.2 ms for the 10 HMMs where :func:`log_likelihoods` takes 0.29 ms,
and online it would score the whole prefix again at every new symbol (6.0 ms) where
:meth:`OnlineForward.step` takes 0.01 ms; its ``fit`` re-estimates from the sequences it is given only,
so the winner of a competition either forgets what it learnt (fitted on the new sequence alone, a variant
differing in one symbol scores ``-inf``) or is refitted on every sequence it ever won (47 ms for 100). The
tests check these recursions against hmmlearn's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Counts", "OnlineForward", "expected_counts", "forward", "log_likelihoods"]


def forward(pi: np.ndarray, A: np.ndarray, B: np.ndarray, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The scaled forward variables ``(L, N)`` and scales ``(L,)`` of one HMM on symbols ``obs (L,)``."""
    return _forward(pi, A, B[:, obs].T)


def _forward(pi: np.ndarray, A: np.ndarray, Bo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`forward` from the emission probabilities of the observed symbols ``Bo (L, N)``."""
    L = Bo.shape[0]
    alpha = np.empty((L, pi.shape[0]))
    scale = np.empty(L)
    a = pi * Bo[0]
    for t in range(L):
        if t:
            a = (alpha[t - 1] @ A) * Bo[t]
        scale[t] = a.sum()
        alpha[t] = a / scale[t]
    return alpha, scale


def log_likelihoods(pi: np.ndarray, A: np.ndarray, B: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """``(H,)`` the log-probabilities [nats] of symbols ``obs (L,)`` under ``H`` HMMs at once.

    ``pi (H, N)``, ``A (H, N, N)``, ``B (H, N, M)``; an empty sequence has probability 1 (log 0).
    """
    out = np.zeros(pi.shape[0])
    if obs.shape[0] == 0:
        return out
    a = pi * B[:, :, obs[0]]
    for t in range(obs.shape[0]):
        if t:
            a = np.einsum("hi,hij->hj", a, A) * B[:, :, obs[t]]
        c = a.sum(axis=1)
        out += np.log(c)
        a = a / c[:, None]
    return out


@dataclass(frozen=True)
class Counts:
    """The expected counts of one sequence under an HMM (the E-step of Baum-Welch).

    Attributes:
        start: ``(N,)`` expected first states.
        transitions: ``(N, N)`` expected transitions (rows: from).
        emissions: ``(N, M)`` expected emissions.
        log_likelihood: the sequence's log-probability [nats].
    """

    start: np.ndarray
    transitions: np.ndarray
    emissions: np.ndarray
    log_likelihood: float


def expected_counts(pi: np.ndarray, A: np.ndarray, B: np.ndarray, obs: np.ndarray) -> Counts:
    """The expected counts of ``obs (L,)`` (``L >= 1``) under one HMM, by the scaled forward-backward recursions."""
    Bo = B[:, obs].T  # (L, N) the observed symbols' emission probabilities
    alpha, scale = _forward(pi, A, Bo)
    L, N = alpha.shape
    beta = np.empty((L, N))
    beta[-1] = 1.0
    for t in range(L - 2, -1, -1):
        beta[t] = A @ (Bo[t + 1] * beta[t + 1]) / scale[t + 1]
    gamma = alpha * beta
    gamma /= gamma.sum(axis=1, keepdims=True)  # 1 up to rounding; exactly a distribution per frame
    if L > 1:
        right = Bo[1:] * beta[1:] / scale[1:, None]  # (L-1, N)
        transitions = A * (alpha[:-1].T @ right)
    else:
        transitions = np.zeros((N, N))
    emissions = np.zeros(B.shape)
    np.add.at(emissions.T, obs, gamma)
    return Counts(gamma[0].copy(), transitions, emissions, float(np.log(scale).sum()))


class OnlineForward:
    """The forward recursion of ``H`` HMMs one symbol at a time (a snapshot of their parameters).

    Args:
        pi: ``(H, N)`` start distributions.
        A: ``(H, N, N)`` transitions.
        B: ``(H, N, M)`` emissions.

    Attributes:
        log_likelihood: ``(H,)`` the log-probabilities [nats] of the symbols stepped so far (0 before any).
        n_symbols: symbols stepped since the reset.
    """

    def __init__(self, pi: np.ndarray, A: np.ndarray, B: np.ndarray) -> None:
        self.pi, self.A, self.B = pi, A, B
        self.reset()

    def reset(self) -> None:
        """Forget the symbols stepped."""
        self._alpha: np.ndarray | None = None
        self.log_likelihood = np.zeros(self.pi.shape[0])
        self.n_symbols = 0

    def copy(self) -> OnlineForward:
        """An independent copy (the parameters are shared: they are never changed)."""
        other = OnlineForward(self.pi, self.A, self.B)
        other._alpha = None if self._alpha is None else self._alpha.copy()
        other.log_likelihood = self.log_likelihood.copy()
        other.n_symbols = self.n_symbols
        return other

    def step(self, symbol: int) -> np.ndarray:
        """Take the next symbol; returns the log-probabilities ``(H,)`` [nats] of the symbols so far."""
        if self._alpha is None:
            a = self.pi * self.B[:, :, symbol]
        else:
            a = np.einsum("hi,hij->hj", self._alpha, self.A) * self.B[:, :, symbol]
        c = a.sum(axis=1)
        self._alpha = a / c[:, None]
        self.log_likelihood = self.log_likelihood + np.log(c)
        self.n_symbols += 1
        return self.log_likelihood.copy()
