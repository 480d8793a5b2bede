"""Savitzky-Golay smoothing as linear operators built once per window (scipy's ``mode="interp"``).

:func:`scipy.signal.savgol_filter` in ``mode="interp"`` fits a polynomial by least squares to the first
and the last window of frames at every call (``polyfit`` per axis and edge): 3.5 ms of the 7.5 ms an
online update of :class:`~kinretarget.actions.ActionLearner` took per frame. The fit is linear in the
data, so the whole filter is one ``(w, w)`` matrix per window size, polynomial order and derivative: its
middle row slides over the interior, its first and last halves map the first and last ``w`` frames.
Same values as scipy's (the tests compare them).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.ndimage import correlate1d

from kinretarget.errors import InvalidInputError

__all__ = ["savgol"]


@lru_cache(maxsize=64)
def _operator(window: int, order: int, deriv: int) -> np.ndarray:
    """``(w, w)``: row ``i`` gives the ``deriv``-th derivative at frame ``i`` of the window's least-squares
    polynomial of degree ``order``, per unit frame step."""
    x = np.arange(window, dtype=float) - (window - 1) / 2.0  # centred: better conditioned
    V = np.vander(x, order + 1, increasing=True)  # (w, order + 1)
    fit = np.linalg.pinv(V)  # coefficients from the window's values
    powers = np.arange(order + 1)
    D = np.zeros_like(V)  # the derivative of each monomial at each x
    for p in powers[deriv:]:
        factor = float(np.prod(np.arange(p - deriv + 1, p + 1))) if deriv else 1.0
        D[:, p] = factor * x ** (p - deriv)
    op: np.ndarray = D @ fit
    op.setflags(write=False)
    return op


def savgol(values: np.ndarray, window: int, order: int, deriv: int = 0, delta: float = 1.0) -> np.ndarray:
    """``values (T, d)`` filtered along axis 0 as ``savgol_filter(values, window, order, deriv, delta,
    axis=0, mode="interp")``.

    Raises:
        InvalidInputError: an even window, or one longer than the frames, or an order not below it.
    """
    T = values.shape[0]
    if window % 2 == 0 or not 0 < window <= T or not 0 <= order < window or deriv < 0:
        raise InvalidInputError(
            f"savgol: needs an odd window <= the {T} frames and 0 <= order < window, got window {window}, "
            f"order {order}, deriv {deriv}"
        )
    op = _operator(window, order, deriv)
    half = window // 2
    # interior: the middle row slid over every full window (the edges' values are replaced below)
    out: np.ndarray = correlate1d(np.asarray(values, dtype=float), op[half], axis=0, mode="nearest")
    out[:half] = op[:half] @ values[:window]
    out[T - half :] = op[half + 1 :] @ values[T - window :]
    if deriv:
        out /= delta**deriv
    return out
