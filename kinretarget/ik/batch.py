"""The compiled loops over a batch of targets: the closed form of :mod:`kinretarget.ik.kernel` per row, and
the shift of joint values into their limits.

A batch of at least :data:`PARALLEL_MIN` targets is spread over the cores; a smaller one runs on one (a
thread start costs ~1 ms).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from kinretarget.ik.kernel import LIMITS_FIRST, PREVIOUS, solve_pose, wrap_one
from kinretarget.ik.layout import _QN
from kinretarget.ik.numerics import cache_twin
from kinretarget.jit import njit, prange

__all__ = ["PARALLEL_MIN", "ClosedForm", "solve_batch", "wrap_to_limits"]


def _solve_loop(
    C: np.ndarray,
    P: np.ndarray,
    psi: np.ndarray,
    R: np.ndarray,
    options: int,
    q: np.ndarray,
    elbow: np.ndarray,
    psi_out: np.ndarray,
    flags: np.ndarray,
    target: np.ndarray,
) -> None:
    for i in prange(P.shape[0]):
        out = solve_pose(C, P[i], psi[i], R[i], options)
        q[i, 0], q[i, 1], q[i, 2], q[i, 3] = out[0], out[1], out[2], out[3]
        elbow[i, 0], elbow[i, 1], elbow[i, 2] = out[4], out[5], out[6]
        psi_out[i] = out[7]
        flags[i, 0] = out[8]
        flags[i, 1] = out[9]
        target[i, 0], target[i, 1], target[i, 2] = out[10], out[11], out[12]


# one loop, compiled twice: threads pay off only on large batches (their start costs ~1 ms)
_solve_serial = njit(cache=True)(_solve_loop)
_solve_parallel = njit(cache=True, parallel=True)(cache_twin(_solve_loop, "_parallel"))
PARALLEL_MIN = 4096


class ClosedForm(NamedTuple):
    """Closed-form solutions of a batch: ``q (N, 4)``, ``elbow (N, 3)``, ``psi (N,)``, ``clamped (N,)``,
    ``inside (N,)`` (all four joints in limits), ``target (N, 3)`` (the target after clamping)."""

    q: np.ndarray
    elbow: np.ndarray
    psi: np.ndarray
    clamped: np.ndarray
    inside: np.ndarray
    target: np.ndarray


def solve_batch(
    C: np.ndarray,
    P: np.ndarray,
    psi: np.ndarray | None,
    ref: np.ndarray | None,
    *,
    ref_is_previous: bool,
    prefer_limits: bool = True,
) -> ClosedForm:
    """Solve ``P (N, 3)`` with the compiled kernel.

    Args:
        C: the packed chain array (``ArmChain.constants``).
        P: wrist targets [m].
        psi: swivel angles ``(N,)`` [rad], or ``None`` (from ``ref`` if ``ref_is_previous``, else 0).
        ref: reference joint values ``(N, 4)`` [rad], or ``None`` for the neutral posture.
        ref_is_previous: whether ``ref`` are previous joint values (then they also set the swivel).
        prefer_limits: pick branches inside the limits first; ``False``: nearest ``ref`` only.
    """
    N = P.shape[0]
    P = np.ascontiguousarray(P, dtype=float)
    # a contiguous copy of the neutral posture, not a broadcast view: another layout is another compilation
    R = np.tile(C[_QN : _QN + 4], (N, 1)) if ref is None else np.ascontiguousarray(ref, dtype=float)
    psi_arr = np.full(N, np.nan) if psi is None else np.ascontiguousarray(psi, dtype=float)
    options = (PREVIOUS if ref_is_previous else 0) | (LIMITS_FIRST if prefer_limits else 0)
    q = np.empty((N, 4))
    elbow = np.empty((N, 3))
    psi_out = np.empty(N)
    flags = np.empty((N, 2), dtype=np.bool_)
    target = np.empty((N, 3))
    loop = _solve_parallel if N >= PARALLEL_MIN else _solve_serial
    loop(C, P, psi_arr, R, options, q, elbow, psi_out, flags, target)
    return ClosedForm(q, elbow, psi_out, flags[:, 0].copy(), flags[:, 1].copy(), target)


@njit(cache=True)
def _wrap_batch(q: np.ndarray, lo: float, hi: float, out: np.ndarray, inside: np.ndarray) -> None:
    for i in range(q.shape[0]):
        out[i], inside[i] = wrap_one(q[i], lo, hi)


def wrap_to_limits(q: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`wrap_one` over an array ``(N,)``: the shifted values and whether each is inside."""
    out = np.empty(q.shape[0])
    inside = np.empty(q.shape[0], dtype=np.bool_)
    _wrap_batch(np.ascontiguousarray(q, dtype=float), lo, hi, out, inside)
    return out, inside
