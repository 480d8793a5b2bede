r"""What the movement-sequence hierarchy answers: confidences, novelty, and what a presentation taught.

Confidences. For the ``B`` learnt behaviours (each an HMM) with log-probabilities :math:`\ell_b` of the
symbols seen, the confidence of behaviour ``b`` is its posterior with equal priors,
:math:`c_b = e^{\ell_b} / \sum_{b'} e^{\ell_{b'}} \in [0, 1]`; they sum to 1 (before any symbol, each is
:math:`1 / B`).

Novelty. With ``L`` symbols, a performance is novel when ``L = 0`` (no primitive moved: nothing any
behaviour explains), when nothing is learnt, or when the best behaviour's log-probability per symbol
:math:`\ell_{best} / L` is below :math:`\log(1/M) + m`: ``M`` symbols, ``m`` the ``novelty_margin``
[nats]. :math:`\log(1/M)` per symbol is what an HMM that knows nothing gives; a learnt sequence gives
about :math:`\log 0.3` to :math:`\log 0.9`, an unknown movement (a symbol the behaviour never emitted)
its prior's share, far below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kinretarget.learner import confidence_of, ranked_confidences

__all__ = ["Presentation", "SequenceVerdict", "posterior", "verdict_of"]


def posterior(log_likelihoods: np.ndarray) -> np.ndarray:
    """``(B,)`` the normalised posterior of log-probabilities ``(B,)`` [nats] with equal priors."""
    ll = np.asarray(log_likelihoods, dtype=float)
    if ll.size == 0:
        return np.zeros(0)
    w = np.exp(ll - ll.max())
    out: np.ndarray = w / w.sum()
    return out


@dataclass(frozen=True)
class SequenceVerdict:
    """The verdict on one performance (a :class:`~kinretarget.learner.Verdict`).

    Attributes:
        names: the learnt behaviours, in the order of :attr:`confidences`.
        confidences: ``(B,)`` in ``[0, 1]``, summing to 1 (empty when nothing is learnt).
        best: the most confident behaviour (``None`` when nothing is learnt).
        novel: whether the performance is none of the behaviours (module docstring).
        complete: whether the performance had ended (its open segments were closed and counted).
        log_likelihoods: ``(B,)`` each behaviour's log-probability [nats] of :attr:`symbols`.
        symbols: the active specializers, in order (``M - 1``: an unknown movement).
        threshold: the per-symbol log-probability [nats] below which the best behaviour is novel.
    """

    names: tuple[str, ...]
    confidences: np.ndarray
    best: str | None
    novel: bool
    complete: bool
    log_likelihoods: np.ndarray
    symbols: tuple[int, ...]
    threshold: float

    @property
    def recognised(self) -> str | None:
        """The behaviour recognised, or ``None`` when the performance is novel."""
        return None if self.novel else self.best

    @property
    def per_symbol(self) -> float:
        """The best behaviour's log-probability per symbol [nats] (``-inf`` without symbols or behaviours)."""
        if not self.symbols or not self.names:
            return -math.inf
        return float(self.log_likelihoods.max()) / len(self.symbols)

    def confidence(self, name: str) -> float:
        """The confidence of behaviour ``name``.

        Raises:
            UnknownNameError: no such behaviour.
        """
        return confidence_of(self.names, self.confidences, name)

    def __str__(self) -> str:
        rows = ranked_confidences(self.names, self.confidences)
        verdict = "novel" if self.novel else f"recognised as {self.best!r}"
        return f"{verdict} ({len(self.symbols)} movements, {self.per_symbol:.2f} nats/symbol; {rows})"


def verdict_of(
    names: tuple[str, ...],
    log_likelihoods: np.ndarray,
    symbols: tuple[int, ...],
    n_symbols: int,
    margin: float,
    complete: bool,
) -> SequenceVerdict:
    """The verdict on ``symbols`` given the behaviours' log-probabilities (the module docstring's rules)."""
    conf = posterior(log_likelihoods)
    threshold = -math.log(n_symbols) + margin
    if not names:
        return SequenceVerdict(names, conf, None, True, complete, log_likelihoods, symbols, threshold)
    best = int(np.argmax(log_likelihoods))
    novel = not symbols or float(log_likelihoods[best]) / len(symbols) < threshold
    return SequenceVerdict(names, conf, names[best], novel, complete, log_likelihoods, symbols, threshold)


@dataclass(frozen=True)
class Presentation:
    """What one demonstration taught the hierarchy.

    Attributes:
        learner: the HMM that learnt it (the winner, or the one of its label).
        name: that HMM's behaviour.
        new: whether the behaviour was new (the HMM had learnt nothing before).
        symbols: the active specializers, in order.
        log_likelihoods: ``(H,)`` every HMM's log-probability [nats] of the symbols before learning.
        assigned: specializers newly assigned by the demonstration.
        overflows: vectors a full pool gave to its nearest specializer beyond the threshold.
    """

    learner: int
    name: str
    new: bool
    symbols: tuple[int, ...]
    log_likelihoods: np.ndarray
    assigned: int
    overflows: int
