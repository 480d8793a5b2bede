r"""Sequence learners (000 §3.3): a fixed set of HMMs over the specializers, in winner-takes-all competition.

Every HMM has the same ``M`` symbols: the specializers of all primitives, and one *unknown* symbol for a
movement no specializer represents (recognition only: learning assigns it a specializer). All HMMs score
the time series of active specializers of a demonstration; the one with the highest log-probability wins
(ties: the lowest index) and only it learns the demonstration (:meth:`SequenceLearners.update`).

What an HMM learns is its kept expected counts :math:`S` (start, transitions, emissions). Its
distributions are :math:`\mathrm{normalise}(S + P)`, where the prior :math:`P` (pseudo-counts, fixed when
the HMM is made) spreads ``prior`` per row unevenly at random (between 0.5 and 1.5 times an even share),
so that neither two HMMs nor two states of one start alike: Baum-Welch cannot separate states that start
equal. A left-right HMM (the default, ``LearnerParams.topology``) has no prior, hence zero probability, on
starting anywhere but in its first state and on moving backward or more than ``max_jump`` states forward:
it learns an order of movements, and a sequence that skips most of another's movements (one arm of a
two-arm sequence) is not explained by it.

Winning a demonstration :math:`O`, an HMM keeps ``memory`` times its counts and adds the expected counts
of :math:`O`, re-estimated ``iterations`` times (each an E-step against the kept counts plus the latest
estimate): an incremental Baum-Welch, one demonstration at a time, as 000 presents them.
"""

from __future__ import annotations

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.sequences.hmm import Counts, OnlineForward, expected_counts, log_likelihoods
from kinretarget.sequences.params import LearnerParams

__all__ = ["SequenceLearners"]

_ARRAYS = ("stats_start", "stats_transitions", "stats_emissions", "prior_start", "prior_transitions", "prior_emissions")


def _uneven(rng: np.random.Generator, shape: tuple[int, ...], total: float) -> np.ndarray:
    """Pseudo-counts of ``shape`` whose last axis sums to about ``total``, each 0.5 to 1.5 times an even share."""
    out: np.ndarray = total / shape[-1] * (0.5 + rng.random(shape))
    return out


def _normalised(x: np.ndarray) -> np.ndarray:
    out: np.ndarray = x / x.sum(axis=-1, keepdims=True)
    return out


class SequenceLearners:
    """``H`` HMMs of ``N`` states over ``M`` symbols, and what each has won.

    Args:
        n_symbols: ``M``, the symbols (specializers and the unknown symbol).
        params: ``H``, ``N``, the prior, the memory and the iterations.
        rng: draws the priors.

    Attributes:
        wins: ``(H,)`` demonstrations each HMM has learnt.
    """

    def __init__(self, n_symbols: int, params: LearnerParams, rng: np.random.Generator) -> None:
        H, N, M = params.n_learners, params.n_states, n_symbols
        self.params = params
        self.n_symbols = M
        self.prior_start = _uneven(rng, (H, N), params.prior)
        self.prior_transitions = _uneven(rng, (H, N, N), params.prior)
        self.prior_emissions = _uneven(rng, (H, N, M), params.prior)
        if params.topology == "left-right":
            # zero pseudo-counts stay zero probabilities through Baum-Welch: the structure is kept
            self.prior_start[:, 1:] = 0.0
            i, j = np.indices((N, N))
            self.prior_transitions *= (j >= i) & (j - i <= params.max_jump)
        self.stats_start = np.zeros((H, N))
        self.stats_transitions = np.zeros((H, N, N))
        self.stats_emissions = np.zeros((H, N, M))
        self.wins = np.zeros(H, dtype=np.int64)
        self._refresh()

    def _refresh(self) -> None:
        self.start = _normalised(self.stats_start + self.prior_start)
        self.transitions = _normalised(self.stats_transitions + self.prior_transitions)
        self.emissions = _normalised(self.stats_emissions + self.prior_emissions)

    @property
    def n_learners(self) -> int:
        """``H``, the HMMs."""
        return int(self.params.n_learners)

    def _check(self, symbols: np.ndarray) -> np.ndarray:
        obs = np.asarray(symbols)
        if obs.ndim != 1 or obs.dtype.kind not in "iu" or (obs.size and (obs.min() < 0 or obs.max() >= self.n_symbols)):
            raise InvalidInputError(
                f"a symbol sequence must be integers in [0, {self.n_symbols}) of shape (L,), got {obs.dtype} "
                f"{obs.shape}"
            )
        return obs.astype(np.intp)

    def log_likelihoods(self, symbols: np.ndarray) -> np.ndarray:
        """``(H,)`` each HMM's log-probability [nats] of ``symbols (L,)``."""
        return log_likelihoods(self.start, self.transitions, self.emissions, self._check(symbols))

    def winner(self, symbols: np.ndarray) -> tuple[int, np.ndarray]:
        """The HMM that best explains ``symbols`` (the lowest index on a tie), and every HMM's log-probability."""
        ll = self.log_likelihoods(symbols)
        return int(np.argmax(ll)), ll

    def update(self, h: int, symbols: np.ndarray) -> Counts:
        """HMM ``h`` learns ``symbols`` (the module docstring's incremental Baum-Welch); returns the last counts.

        Raises:
            InvalidInputError: no such HMM, or an empty or bad symbol sequence.
        """
        obs = self._check(symbols)
        if not 0 <= h < self.n_learners:
            raise InvalidInputError(f"there are {self.n_learners} sequence learners; got learner {h}")
        if obs.size == 0:
            raise InvalidInputError("a sequence learner cannot learn an empty sequence: no specializer was active")
        m = self.params.memory
        kept = (m * self.stats_start[h], m * self.stats_transitions[h], m * self.stats_emissions[h])
        base = (kept[0] + self.prior_start[h], kept[1] + self.prior_transitions[h], kept[2] + self.prior_emissions[h])
        pi, A, B = (_normalised(x) for x in base)
        for _ in range(self.params.iterations):
            counts = expected_counts(pi, A, B, obs)
            pi = _normalised(base[0] + counts.start)
            A = _normalised(base[1] + counts.transitions)
            B = _normalised(base[2] + counts.emissions)
        self.stats_start[h] = kept[0] + counts.start
        self.stats_transitions[h] = kept[1] + counts.transitions
        self.stats_emissions[h] = kept[2] + counts.emissions
        self.wins[h] += 1
        self._refresh()
        return counts

    def online(self, learners: np.ndarray | None = None) -> OnlineForward:
        """A forward recursion over the HMMs ``learners`` (indices; default all), one symbol at a time."""
        idx = np.arange(self.n_learners) if learners is None else np.asarray(learners, dtype=np.intp)
        return OnlineForward(self.start[idx], self.transitions[idx], self.emissions[idx])

    def arrays(self) -> dict[str, np.ndarray]:
        """The learnt and prior counts and the wins by name (for a model file)."""
        out = {name: getattr(self, name).copy() for name in _ARRAYS}
        out["wins"] = self.wins.copy()
        return out

    @classmethod
    def from_arrays(cls, n_symbols: int, params: LearnerParams, arrays: dict[str, np.ndarray]) -> SequenceLearners:
        """The learners :meth:`arrays` described.

        Raises:
            InvalidInputError: a missing array, one of the wrong shape, negative counts or non-positive priors.
        """
        self = cls(n_symbols, params, np.random.default_rng(0))  # the priors are replaced below
        for name in (*_ARRAYS, "wins"):
            if name not in arrays:
                raise InvalidInputError(f"sequence learners need the array {name!r}")
            value = np.asarray(arrays[name])
            if value.shape != getattr(self, name).shape:
                raise InvalidInputError(f"{name} must have shape {getattr(self, name).shape}, got {value.shape}")
            if not np.isfinite(value).all() or (value < 0).any():
                raise InvalidInputError(f"{name} must be finite non-negative counts")
            setattr(self, name, value.astype(np.int64 if name == "wins" else float))
        for kind in ("start", "transitions", "emissions"):
            total = (getattr(self, f"stats_{kind}") + getattr(self, f"prior_{kind}")).sum(axis=-1)
            if (total <= 0).any():
                raise InvalidInputError(f"every row of the {kind} counts and priors needs a positive sum")
        self._refresh()
        return self
