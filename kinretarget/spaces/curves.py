"""Curves of the feature search (004 §4.3): 2-D paths on unit time, normalised, and their metric F.

See :mod:`kinretarget.spaces.search` for the method.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from kinretarget.errors import InvalidInputError

__all__ = ["check_path", "metric", "normalise", "project_path", "time_normalise"]

_MIN_EXTENT = 1e-9  # [input units] a path smaller than this has no shape


def check_path(path: object, what: str = "trajectory_2d") -> np.ndarray:
    """``path`` as a ``(T >= 4, 2)`` float array that moves.

    Raises:
        InvalidInputError: not numbers, another shape, NaN or infinite values, or a path without extent.
    """
    try:
        P = np.asarray(path, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what} must be an array of numbers (T, 2): {exc}") from exc
    if P.ndim != 2 or P.shape[1] != 2 or P.shape[0] < 4:
        raise InvalidInputError(f"{what} must have shape (T >= 4, 2), got {P.shape}")
    if not np.isfinite(P).all():
        raise InvalidInputError(f"{what} contains NaN or infinite values")
    if np.max(np.linalg.norm(P - P.mean(axis=0), axis=1)) < _MIN_EXTENT:
        raise InvalidInputError(f"{what} does not move: a point has no shape to mimic")
    return P


def time_normalise(path: np.ndarray, n_samples: int = 32, time: np.ndarray | None = None) -> np.ndarray:
    """A path ``(T, k)`` on unit time: a cubic spline through its samples, at ``n_samples`` even times.

    Args:
        path: the samples.
        n_samples: samples out.
        time: ``(T,)`` strictly increasing time stamps [s]; None: uniformly sampled.

    Raises:
        InvalidInputError: time stamps of the wrong shape or not increasing.
    """
    P = np.asarray(path, dtype=float)
    if time is None:
        u = np.linspace(0.0, 1.0, P.shape[0])
    else:
        t = np.asarray(time, dtype=float)
        if t.shape != (P.shape[0],) or not (np.diff(t) > 0).all():
            raise InvalidInputError(f"time must be ({P.shape[0]},) strictly increasing, got shape {t.shape}")
        u = (t - t[0]) / (t[-1] - t[0])
    out: np.ndarray = CubicSpline(u, P, axis=0)(np.linspace(0.0, 1.0, n_samples))
    return out


def normalise(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean removed and scaled into the unit circle: curves ``(..., T, 2)`` and their factors α ``(...)``.

    α = 1 / (largest distance of a sample from the curve's mean) [1 / the curve's unit]; a curve that does
    not move gets α = inf and stays at the origin.
    """
    C = np.asarray(curves, dtype=float)
    centred = C - C.mean(axis=-2, keepdims=True)
    radius = np.linalg.norm(centred, axis=-1).max(axis=-1)
    with np.errstate(divide="ignore"):
        alpha = np.where(radius > 0.0, 1.0 / np.maximum(radius, 1e-300), np.inf)
    scaled: np.ndarray = centred * np.where(np.isfinite(alpha), alpha, 0.0)[..., None, None]
    return scaled, alpha


def metric(a: np.ndarray, z: np.ndarray) -> np.ndarray:
    """F: the RMS distance between normalised curves ``(..., T, 2)`` at the same unit times (broadcast)."""
    d2 = np.sum((np.asarray(a) - np.asarray(z)) ** 2, axis=-1)
    out: np.ndarray = np.sqrt(d2.mean(axis=-1))
    return out


def project_path(points: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """3-D points ``(..., 3)`` [m] in the plane's 2-D coordinates ``(..., 2)``: ``points @ plane``."""
    out: np.ndarray = np.asarray(points, dtype=float) @ plane
    return out
