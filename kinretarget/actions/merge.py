r"""The model λM: left-right HMMs of the covered sequences, merged one sequence at a time (001 §II-A).

The first sequence's Gaussians are the states of λM, one per Gaussian, left to right. Each later
sequence's Gaussians are compared with λM's states by the Kullback-Leibler divergence between Gaussians
(001 eq. 1, closed form for ``n = 3``):

.. math::

    D_{KL}(P \| Q) = \tfrac12\left(\log\frac{|\Sigma_Q|}{|\Sigma_P|} + \operatorname{tr}(\Sigma_Q^{-1}\Sigma_P)
    + (\mu_Q - \mu_P)^T \Sigma_Q^{-1} (\mu_Q - \mu_P) - n\right)

with ``P`` the new state and ``Q`` the model's. It is not symmetrised, on purpose: the question is
whether the model state explains the new state's frames (the expected extra log-loss of coding them with
``Q``), and a short push's last Gaussian, a part of the longer push's Gaussian at the same place, is
explained by it (0.7 nats for half of it) though the converse is not (2.3 nats): a symmetric divergence
would split one direction into a state per distance. A new state closer than the threshold to its
nearest model state merges with it, else it is added; all of a sequence's states are compared with λM
as it was before that sequence.

Merging pools the frames: the merged state's Gaussian is the mean and covariance of the frames of both,
which is the moment-matched single Gaussian of the mixture of the two (weighted by their frames); the
states are close by construction, so the mixture is unimodal and one Gaussian loses little, and an HMM
of single Gaussians decodes fast. Transitions are counts: each piece's frames give ``count - 1`` stays,
one move to the next piece's state, and the first piece one start; a merged state's transitions are
redirected to the state it merged with (counts added), and the HMM's probabilities are the counts
normalised per row (a state no frame leaves stays).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinretarget.actions.cover import Covering, PooledGaussians
from kinretarget.checks import positive
from kinretarget.errors import InvalidInputError

__all__ = ["ActionModel", "Merge", "kl_divergence", "kl_matrix"]


def kl_matrix(means_p: np.ndarray, covs_p: np.ndarray, means_q: np.ndarray, covs_q: np.ndarray) -> np.ndarray:
    """``(A, B)`` the divergences ``D_KL(P_a ‖ Q_b)`` [nats] (eq. 1) of Gaussians ``P`` ``(A, n)``,
    ``(A, n, n)`` from Gaussians ``Q`` ``(B, n)``, ``(B, n, n)`` (means [m], covariances [m²])."""
    n = means_p.shape[1]
    inv_q = np.linalg.inv(covs_q)
    logdet_p = np.linalg.slogdet(covs_p)[1]
    logdet_q = np.linalg.slogdet(covs_q)[1]
    trace = np.einsum("bij,aji->ab", inv_q, covs_p)
    d = means_q[None, :, :] - means_p[:, None, :]
    maha = np.einsum("abi,bij,abj->ab", d, inv_q, d)
    out: np.ndarray = 0.5 * (logdet_q[None, :] - logdet_p[:, None] + trace + maha - n)
    return out


def kl_divergence(mean_p: object, cov_p: object, mean_q: object, cov_q: object) -> float:
    """``D_KL(P ‖ Q)`` [nats] between the Gaussians ``P = N(mean_p, cov_p)`` and ``Q = N(mean_q, cov_q)``.

    Raises:
        InvalidInputError: shapes that do not fit, or a covariance that is not positive definite.
    """
    mp, mq = np.asarray(mean_p, dtype=float), np.asarray(mean_q, dtype=float)
    cp, cq = np.asarray(cov_p, dtype=float), np.asarray(cov_q, dtype=float)
    n = mp.shape[0] if mp.ndim == 1 else -1
    if n < 1 or mq.shape != (n,) or cp.shape != (n, n) or cq.shape != (n, n):
        raise InvalidInputError(f"kl_divergence needs means (n,) and covariances (n, n), got {mp.shape}, {cp.shape}, "
                                f"{mq.shape}, {cq.shape}")  # fmt: skip
    for name, c in (("cov_p", cp), ("cov_q", cq)):
        if not np.isfinite(c).all() or not np.allclose(c, c.T) or np.linalg.eigvalsh(c).min() <= 0.0:
            raise InvalidInputError(f"kl_divergence: {name} must be a symmetric positive definite matrix [m²]")
    return float(kl_matrix(mp[None], cp[None], mq[None], cq[None])[0, 0])


@dataclass(frozen=True)
class Merge:
    """What merging one sequence into λM did.

    Attributes:
        states: the model state of each of the sequence's Gaussians, in path order.
        merged: whether each Gaussian merged with an existing state (else it was added).
        divergences: ``(K,)`` each Gaussian's divergence [nats] to its nearest model state before the
            merge (``inf`` for the first sequence).
        added: how many states were added.
    """

    states: tuple[int, ...]
    merged: tuple[bool, ...]
    divergences: np.ndarray
    added: int


class ActionModel(PooledGaussians):
    """λM: states as pooled frame statistics, transitions and starts as counts.

    Args:
        floor: the covariance floor [m] (a standard deviation) of every state's Gaussian.
    """

    def __init__(self, floor: float) -> None:
        self.floor = positive("ActionModel: floor", floor, "m")
        self.counts = np.zeros(0)
        self.sums = np.zeros((0, 3))
        self.outers = np.zeros((0, 3, 3))
        self.arc_sums = np.zeros(0)  # the frames' arc lengths [m], summed
        self.reach_sums = np.zeros(0)  # the pieces' end arc lengths [m] weighted by their frames, summed
        self.transitions = np.zeros((0, 0))
        self.starts = np.zeros(0)
        #: bumped by every change, so that a decoder built from the model knows when it is stale
        self.version = 0

    @property
    def n_states(self) -> int:
        """The number of states of λM."""
        return int(self.counts.shape[0])

    @property
    def mean_arcs(self) -> np.ndarray:
        """``(N,)`` the mean arc length [m] of each state's frames along their paths."""
        out: np.ndarray = self.arc_sums / self.counts
        return out

    @property
    def reaches(self) -> np.ndarray:
        """``(N,)`` the arc length [m] where each state's pieces end, on average (weighted by frames)."""
        out: np.ndarray = self.reach_sums / self.counts
        return out

    def transition_matrix(self) -> np.ndarray:
        """``(N, N)`` the transition probabilities: the counts normalised per row (no exit: stay)."""
        T = self.transitions.copy()
        idle = T.sum(axis=1) == 0
        T[idle, idle] = 1.0
        out: np.ndarray = T / T.sum(axis=1, keepdims=True)
        return out

    def start_probabilities(self) -> np.ndarray:
        """``(N,)`` the start probabilities: the start counts normalised."""
        out: np.ndarray = self.starts / self.starts.sum()
        return out

    def _grow(self, k: int) -> None:
        n = self.n_states
        self.counts = np.concatenate([self.counts, np.zeros(k)])
        self.sums = np.concatenate([self.sums, np.zeros((k, 3))])
        self.outers = np.concatenate([self.outers, np.zeros((k, 3, 3))])
        self.arc_sums = np.concatenate([self.arc_sums, np.zeros(k)])
        self.reach_sums = np.concatenate([self.reach_sums, np.zeros(k)])
        self.starts = np.concatenate([self.starts, np.zeros(k)])
        T = np.zeros((n + k, n + k))
        T[:n, :n] = self.transitions
        self.transitions = T

    def merge(self, covering: Covering, threshold: float) -> Merge:
        """Merge one sequence's Gaussians into λM (the module docstring's rules).

        Args:
            covering: the sequence's Gaussians (Algorithm 1).
            threshold: the divergence [nats] below which a Gaussian merges with its nearest state.

        Raises:
            InvalidInputError: a covering with another covariance floor.
        """
        if not np.isclose(covering.floor, self.floor):
            raise InvalidInputError(
                f"a covering with floor {covering.floor:g} m cannot merge into a model of floor {self.floor:g} m"
            )
        k = covering.n_gaussians
        if self.n_states:
            D = kl_matrix(covering.means, covering.covariances, self.means, self.covariances)
            nearest, divergence = D.argmin(axis=1), D.min(axis=1)
        else:
            nearest, divergence = np.zeros(k, dtype=int), np.full(k, np.inf)
        merged = divergence < threshold
        states = np.where(merged, nearest, 0)
        added = int((~merged).sum())
        states[~merged] = self.n_states + np.arange(added)
        self._grow(added)
        np.add.at(self.counts, states, covering.counts)
        np.add.at(self.sums, states, covering.sums)
        np.add.at(self.outers, states, covering.outers)
        np.add.at(self.arc_sums, states, covering.arc_sums)
        np.add.at(self.reach_sums, states, covering.counts * covering.arc_ends)
        np.add.at(self.transitions, (states, states), covering.counts - 1)
        np.add.at(self.transitions, (states[:-1], states[1:]), 1.0)
        self.starts[states[0]] += 1.0
        self.version += 1
        return Merge(tuple(states.tolist()), tuple(merged.tolist()), divergence, added)
