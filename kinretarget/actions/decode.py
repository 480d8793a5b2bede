"""Viterbi decoding on λM, with hmmlearn.

λM is an hmmlearn :class:`~hmmlearn.hmm.GaussianHMM` with full covariances and fixed parameters
(``init_params=""``, ``params=""``: nothing is estimated, the states come from the covering and the
merges); hmmlearn's compiled Viterbi finds the state path. One thing is replaced: the frame
log-likelihoods. hmmlearn computes them state by state with scipy (a Cholesky factor and a triangular
solve per state and call), 480 ms for 60 states and 250 frames on this machine (AMD EPYC, 2 shared
cores), against 4 ms for the same values computed for all states at once from factors kept while the
model is unchanged; online decoding calls it at every frame. The override is checked against hmmlearn's
own in the tests.
"""

from __future__ import annotations

import numpy as np
from hmmlearn.hmm import GaussianHMM

from kinretarget.actions.merge import ActionModel
from kinretarget.errors import InvalidInputError

__all__ = ["Decoder", "VectorisedGaussianHMM"]

_LOG_2PI = float(np.log(2.0 * np.pi))


class VectorisedGaussianHMM(GaussianHMM):
    """A full-covariance :class:`~hmmlearn.hmm.GaussianHMM` whose emissions are evaluated in one pass.

    Call :meth:`set_gaussians` (not the ``means_`` / ``covars_`` setters alone) so the factors follow.
    """

    def set_gaussians(self, means: np.ndarray, covariances: np.ndarray) -> None:
        """Set the states' means ``(N, d)`` [m] and covariances ``(N, d, d)`` [m²] and their factors."""
        self.means_ = means
        self.covars_ = covariances
        L = np.linalg.cholesky(covariances)
        self._whiten = np.linalg.inv(L)  # L⁻¹: z = L⁻¹ (x - μ) has unit covariance
        self._log_norm = -0.5 * (means.shape[1] * _LOG_2PI) - np.log(np.diagonal(L, axis1=1, axis2=2)).sum(axis=1)

    def _compute_log_likelihood(self, X: np.ndarray) -> np.ndarray:
        # the hook hmmlearn's BaseHMM leaves to its emission subclasses; same values as GaussianHMM's
        z = (X[None, :, :] - self.means_[:, None, :]) @ np.swapaxes(self._whiten, 1, 2)  # (N, T, d)
        out: np.ndarray = self._log_norm[None, :] - 0.5 * (z * z).sum(axis=2).T
        return out


class Decoder:
    """λM frozen as an HMM: the Viterbi state path of a sequence of object positions.

    Args:
        model: λM with at least one state; the decoder keeps a copy of its parameters (see
            :attr:`version`).
    """

    def __init__(self, model: ActionModel) -> None:
        if model.n_states == 0:
            raise InvalidInputError("nothing to decode with: the model has no states (present a demonstration first)")
        hmm = VectorisedGaussianHMM(n_components=model.n_states, covariance_type="full", init_params="", params="")
        hmm.n_features = 3
        hmm.startprob_ = model.start_probabilities()
        hmm.transmat_ = model.transition_matrix()
        hmm.set_gaussians(model.means, model.covariances)
        self.hmm = hmm
        #: the model version the decoder was built from
        self.version = model.version

    def decode(self, positions: np.ndarray) -> tuple[float, np.ndarray]:
        """The log-probability [nats] of the Viterbi path and the path ``(n,)`` of ``positions`` ``(n, 3)`` [m]."""
        log_prob, path = self.hmm.decode(np.asarray(positions, dtype=float), algorithm="viterbi")
        return float(log_prob), np.asarray(path, dtype=int)
