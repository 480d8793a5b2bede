"""Dimensional analysis of encoded strokes (004 §2.6.1, §3.4.5, §5.2.1), with scikit-learn.

- :func:`pca_reconstruction_error`: the normalised reconstruction error of eq. 2.5,
  ε_norm(m) = E‖x − f(g(x))‖² / E‖x − E x‖², for PCA onto m = 0..K components
  (``sklearn.decomposition.PCA``, full SVD). With the components orthonormal, the residual of m
  components is the total variance minus the variance of the first m, so the curve is computed from one
  fit, is non-increasing in m and is 0 at full rank.
- :func:`topological_error`: eq. 5.1 per point: τ = Σ_k D(X, β_k) over its k nearest neighbours in the
  original space, τ̂ = Σ_k D(X̂, β̂_k) over the *same* neighbours after the embedding, ε = τ̂ / τ. The
  two clouds are first scaled to unit RMS distance from their mean (an LLE embedding has unit covariance
  whatever the data's scale, so raw distances would not compare): 1 means the neighbourhood kept its
  relative size, below 1 it collapsed. :func:`lle_vs_pca` compares
  ``sklearn.manifold.LocallyLinearEmbedding`` (standard LLE) with PCA at the same dimension (Fig. 5-5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from kinretarget.errors import InvalidInputError

__all__ = ["PcaCurve", "TopologyComparison", "lle_vs_pca", "pca_reconstruction_error", "topological_error"]


def _data(X: np.ndarray, what: str, min_rows: int = 2) -> np.ndarray:
    A = np.asarray(X, dtype=float)
    if A.ndim != 2 or A.shape[0] < min_rows or A.shape[1] < 1:
        raise InvalidInputError(f"{what} must have shape (N >= {min_rows}, d >= 1), got {A.shape}")
    if not np.isfinite(A).all():
        raise InvalidInputError(f"{what} contains NaN or infinite values")
    return A


@dataclass(frozen=True)
class PcaCurve:
    """Eq. 2.5 against the number of components.

    Attributes:
        components: ``(K + 1,)`` m = 0..K.
        error: ``(K + 1,)`` ε_norm(m): 1 at m = 0, non-increasing, 0 at full rank (to rounding, ~1e-15).
        explained: ``(K,)`` variance of each component.
    """

    components: np.ndarray
    error: np.ndarray
    explained: np.ndarray

    def components_for(self, error: float) -> int:
        """The fewest components whose error is at most ``error``."""
        return int(self.components[np.argmax(self.error <= error)])


def pca_reconstruction_error(X: np.ndarray) -> PcaCurve:
    """The PCA reconstruction error curve (eq. 2.5) of data ``X (N, d)``.

    Raises:
        InvalidInputError: fewer than 2 rows, NaN, or data with no variance.
    """
    A = _data(X, "X")
    from sklearn.decomposition import PCA  # scikit-learn loads in ~2 s: only when an analysis runs

    pca = PCA(svd_solver="full").fit(A)
    var = np.asarray(pca.explained_variance_, dtype=float)
    total = float(np.sum(np.var(A, axis=0, ddof=1)))
    if not total > 0.0:
        raise InvalidInputError("X has no variance: every row is the same")
    # what the first m components leave out; clipped: rounding must not make it negative or rising
    rest = np.concatenate([[total], total - np.cumsum(var)])
    error = np.minimum.accumulate(np.clip(rest / total, 0.0, 1.0))
    return PcaCurve(np.arange(error.size), error, var)


def _unit_rms(Y: np.ndarray) -> np.ndarray:
    c = Y - Y.mean(axis=0)
    rms = float(np.sqrt(np.mean(np.sum(c * c, axis=1))))
    if not rms > 0.0:
        raise InvalidInputError("a point cloud with no spread: every point is the same")
    out: np.ndarray = c / rms
    return out


def topological_error(X: np.ndarray, Y: np.ndarray, k: int = 8) -> np.ndarray:
    """Eq. 5.1 per point: the summed distance to its ``k`` nearest neighbours after / before.

    Args:
        X: ``(N, d)`` the original points.
        Y: ``(N, m)`` the same points embedded.
        k: neighbours (found in ``X``).

    Returns:
        ``(N,)`` ε per point (both clouds scaled to unit RMS radius first); points with ``τ = 0`` (k
        duplicates of themselves) get ``1.0``, nothing changed.

    Raises:
        InvalidInputError: shapes that do not match, ``k`` not in 1..N-1.
    """
    A, B = _data(X, "X"), _data(Y, "Y")
    if A.shape[0] != B.shape[0]:
        raise InvalidInputError(f"X and Y must hold the same points: {A.shape[0]} and {B.shape[0]} rows")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k < A.shape[0]:
        raise InvalidInputError(f"k must be an integer in 1..{A.shape[0] - 1}, got {k!r}")
    A, B = _unit_rms(A), _unit_rms(B)
    _, nb = cKDTree(A).query(A, k=k + 1)
    nb = nb[:, 1:]  # without the point itself
    tau = np.linalg.norm(A[nb] - A[:, None, :], axis=2).sum(axis=1)
    tau_hat = np.linalg.norm(B[nb] - B[:, None, :], axis=2).sum(axis=1)
    out: np.ndarray = np.divide(tau_hat, tau, out=np.ones_like(tau), where=tau > 0.0)
    return out


@dataclass(frozen=True)
class TopologyComparison:
    """Fig. 5-5: eq. 5.1 for PCA and LLE embeddings of the same data at the same dimension.

    Attributes:
        n_components: the embedding dimension.
        k: neighbours of eq. 5.1.
        pca: ``(N,)`` per-point errors of PCA, sorted ascending; ``lle``: of LLE.
    """

    n_components: int
    k: int
    pca: np.ndarray
    lle: np.ndarray

    def summary(self) -> dict[str, float]:
        """Median and mean |1 - ε| of each method (0 is a perfect neighbourhood)."""
        return {
            "pca_median": float(np.median(self.pca)),
            "lle_median": float(np.median(self.lle)),
            "pca_mean_abs_change": float(np.mean(np.abs(1.0 - self.pca))),
            "lle_mean_abs_change": float(np.mean(np.abs(1.0 - self.lle))),
        }


def lle_vs_pca(
    X: np.ndarray, n_components: int = 10, k: int = 8, lle_neighbours: int = 12, random_state: int = 0
) -> TopologyComparison:
    """Eq. 5.1 for PCA and standard LLE (scikit-learn) reductions of ``X (N, d)`` to ``n_components``.

    Raises:
        InvalidInputError: bad shapes, ``n_components`` not below d, too few points for the neighbours.
    """
    A = _data(X, "X", min_rows=3)
    if not 1 <= n_components < A.shape[1]:
        raise InvalidInputError(f"n_components must be in 1..{A.shape[1] - 1} (below d), got {n_components}")
    if not n_components < lle_neighbours < A.shape[0]:
        raise InvalidInputError(
            f"lle_neighbours must exceed n_components ({n_components}) and be below N ({A.shape[0]}), "
            f"got {lle_neighbours}"
        )
    from sklearn.decomposition import PCA
    from sklearn.manifold import LocallyLinearEmbedding

    Y_pca = PCA(n_components=n_components, svd_solver="full").fit_transform(A)
    lle = LocallyLinearEmbedding(
        n_neighbors=lle_neighbours, n_components=n_components, method="standard", random_state=random_state
    )
    Y_lle = lle.fit_transform(A)
    return TopologyComparison(
        n_components,
        k,
        np.sort(topological_error(A, Y_pca, k)),
        np.sort(topological_error(A, Y_lle, k)),
    )
