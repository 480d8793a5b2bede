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

__all__ = ["Decoder", "OnlineViterbi", "VectorisedGaussianHMM"]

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

    def squared_distances(self, positions: np.ndarray, path: np.ndarray) -> np.ndarray:
        """``(n,)`` the squared Mahalanobis distance of each of ``positions (n, 3)`` [m] from the mean of its
        state on ``path (n,)``."""
        hmm = self.hmm
        z = np.einsum("nij,nj->ni", hmm._whiten[path], np.asarray(positions, dtype=float) - hmm.means_[path])
        out: np.ndarray = (z * z).sum(axis=1)
        return out

    def decode(self, positions: np.ndarray) -> tuple[float, np.ndarray]:
        """The log-probability [nats] of the Viterbi path and the path ``(n,)`` of ``positions`` ``(n, 3)`` [m]."""
        log_prob, path = self.hmm.decode(np.asarray(positions, dtype=float), algorithm="viterbi")
        return float(log_prob), np.asarray(path, dtype=int)


class OnlineViterbi:
    """The Viterbi path of a sequence that grows frame by frame, each frame decoded once.

    hmmlearn's Viterbi decodes a whole sequence per call: watching a push, the frames seen so far were
    decoded again at every frame (0.6 ms for 250 frames and 72 states, plus as much in input checks). The
    lattice and its back-pointers are kept here while the sequence only grows (same ``key``); a path then
    costs one step per new frame and a back-trace. The recursion is hmmlearn's (ties to the lower state),
    so the paths are the same (the tests compare them).

    Args:
        decoder: λM frozen as an HMM; :attr:`version` is its model version.
    """

    def __init__(self, decoder: Decoder) -> None:
        hmm = decoder.hmm
        with np.errstate(divide="ignore"):  # a transition that never happens: log 0 = -inf, as hmmlearn
            self._log_start = np.log(hmm.startprob_)
            self._log_trans = np.log(hmm.transmat_)
        self._hmm = hmm
        self.version = decoder.version
        K = self._log_start.shape[0]
        self._key: object = None
        self._n = 0  # rows of the lattice that hold frames of the current sequence
        self._lattice = np.empty((64, K))
        self._pointers = np.zeros((64, K), dtype=np.intp)

    def decode(self, positions: np.ndarray, key: object) -> np.ndarray:
        """The Viterbi path ``(n,)`` of ``positions (n, 3)`` [m], ``n >= 1``.

        Args:
            positions: the sequence's frames; while ``key`` stays the same, its first frames must be those
                of the earlier calls (it may be shorter or longer than before).
            key: what identifies the sequence (e.g. its start frame and origin); a new key starts afresh.
        """
        m = positions.shape[0]
        if m == 0:
            raise InvalidInputError("OnlineViterbi.decode: no frames to decode")
        if key != self._key:
            self._key, self._n = key, 0
        if m > self._n:
            self._extend(positions)
        path = np.empty(m, dtype=np.intp)
        state = int(np.argmax(self._lattice[m - 1]))
        pointers = self._pointers
        for t in range(m - 1, 0, -1):
            path[t] = state
            state = int(pointers[t, state])
        path[0] = state
        return path

    def _extend(self, positions: np.ndarray) -> None:
        n, m = self._n, positions.shape[0]
        if m > self._lattice.shape[0]:  # grow by doubling: amortised one copy per frame
            size = max(m, 2 * self._lattice.shape[0])
            self._lattice = np.vstack(
                [self._lattice, np.empty((size - self._lattice.shape[0], self._lattice.shape[1]))]
            )
            self._pointers = np.vstack(
                [
                    self._pointers,
                    np.zeros_like(self._pointers, shape=(size - self._pointers.shape[0], self._pointers.shape[1])),
                ]
            )
        frames = self._hmm._compute_log_likelihood(np.asarray(positions[n:m], dtype=float))
        lattice, pointers, log_trans = self._lattice, self._pointers, self._log_trans
        columns = np.arange(log_trans.shape[0])
        for t in range(n, m):
            if t == 0:
                lattice[0] = self._log_start + frames[0]
                continue
            scores = lattice[t - 1][:, None] + log_trans  # (from, to)
            best = np.argmax(scores, axis=0)
            pointers[t] = best
            lattice[t] = scores[best, columns] + frames[t - n]
        self._n = m
