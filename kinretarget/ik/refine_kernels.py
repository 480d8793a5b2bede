"""The compiled damped least squares of :mod:`kinretarget.ik.refine`: one sample's three phases, the batch
loop over them, and the tracking step of one offset-arm target (its fast path).

Every kernel reads the arm from the packed chain array ``C`` (:mod:`kinretarget.ik.layout`) and the
refiner's settings from one ``options`` array (:data:`N_OPTIONS` numbers at :data:`_TOL`, :data:`_MAX_IT`,
:data:`_DAMPING`, :data:`_MAX_STEP`; ``DampedLeastSquares.options``).
"""

from __future__ import annotations

import math

import numpy as np

from kinretarget.ik.geometry import screw_one
from kinretarget.ik.kernel import nearest_turn, wrap_one
from kinretarget.ik.layout import _HI, _LO, _S
from kinretarget.ik.numerics import cache_twin, circle_basis_one
from kinretarget.jit import njit, prange

__all__ = ["N_OPTIONS", "PARALLEL_MIN", "prioritised_step", "refine_rows", "task_rows", "track_pose"]

REACHED_TOL = 1e-6  # [m] phase-1 error below which the target counts as reached (and phases 2-3 run)
SWIVEL_ITERATIONS = 60  # phase 2 steps at most
POLISH_ITERATIONS = 12  # phase 3 steps at most
SWIVEL_STEP_TOL = 1e-9  # [rad] a swivel step below this has settled
SWIVEL_DAMPING = 1e-3  # [m] damping of the null-space swivel step
SWIVEL_MAX_STEP = 0.1  # [rad] largest null-space swivel step per iteration
PARALLEL_MIN = 256  # samples from which the compiled loop spreads over the cores
# the options array: wrist tolerance [m], phase-1 iterations at most, damping [m], largest joint step [rad]
_TOL, _MAX_IT, _DAMPING, _MAX_STEP = 0, 1, 2, 3
N_OPTIONS = 4


@njit(cache=True)
def task_rows(
    W: np.ndarray,
    E: np.ndarray,
    JW: np.ndarray,
    JE: np.ndarray,
    target: np.ndarray,
    psi: float,
    S: np.ndarray,
    e1: np.ndarray,
    e2: np.ndarray,
    r: np.ndarray,
    J: np.ndarray,
) -> None:
    """Fill the 4-row residual ``r`` and Jacobian ``J (4, 4)``: position, then radius-weighted swivel."""
    x = (E[0] - S[0]) * e1[0] + (E[1] - S[1]) * e1[1] + (E[2] - S[2]) * e1[2]
    y = (E[0] - S[0]) * e2[0] + (E[1] - S[1]) * e2[1] + (E[2] - S[2]) * e2[2]
    radius = math.sqrt(x * x + y * y)
    dpsi = math.atan2(y, x) - psi
    dpsi = dpsi - 2.0 * math.pi * math.floor((dpsi + math.pi) / (2.0 * math.pi))
    safe = max(radius, 1e-12)
    for k in range(3):
        r[k] = W[k] - target[k]
    r[3] = radius * dpsi
    for j in range(4):
        for k in range(3):
            J[k, j] = JW[k, j]
        dx = e1[0] * JE[0, j] + e1[1] * JE[1, j] + e1[2] * JE[2, j]
        dy = e2[0] * JE[0, j] + e2[1] * JE[1, j] + e2[2] * JE[2, j]
        J[3, j] = (x * dy - y * dx) / safe  # radius * d(psi)/dq


@njit(cache=True)
def _inv3(A: np.ndarray, out: np.ndarray) -> None:
    """Inverse of a symmetric positive-definite 3x3 matrix (adjugate over determinant)."""
    a, b, c = A[0, 0], A[0, 1], A[0, 2]
    d, e, f = A[1, 0], A[1, 1], A[1, 2]
    g, h, i = A[2, 0], A[2, 1], A[2, 2]
    c0, c1, c2 = e * i - f * h, f * g - d * i, d * h - e * g
    inv = 1.0 / (a * c0 + b * c1 + c * c2)
    out[0, 0], out[0, 1], out[0, 2] = c0 * inv, (c * h - b * i) * inv, (b * f - c * e) * inv
    out[1, 0], out[1, 1], out[1, 2] = c1 * inv, (a * i - c * g) * inv, (c * d - a * f) * inv
    out[2, 0], out[2, 1], out[2, 2] = c2 * inv, (b * g - a * h) * inv, (a * e - b * d) * inv


@njit(cache=True)
def _damped_pinv(J: np.ndarray, lam: float, P: np.ndarray) -> None:
    """Damped pseudo-inverse of the position rows into ``P (4, 3)``: ``Jp^T (Jp Jp^T + lam I)^-1``."""
    A = np.empty((3, 3))
    Ai = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            s = 0.0
            for j in range(4):
                s += J[a, j] * J[b, j]
            A[a, b] = s + (lam if a == b else 0.0)
    _inv3(A, Ai)
    for j in range(4):
        for b in range(3):
            P[j, b] = J[0, j] * Ai[0, b] + J[1, j] * Ai[1, b] + J[2, j] * Ai[2, b]


@njit(cache=True)
def _position_step(r: np.ndarray, J: np.ndarray, lam: float, dq: np.ndarray) -> None:
    """Minimum-norm damped step on the position rows: ``dq = -Jp^T (Jp Jp^T + lam I)^-1 rp``."""
    P = np.empty((4, 3))
    _damped_pinv(J, lam, P)
    for j in range(4):
        dq[j] = -(P[j, 0] * r[0] + P[j, 1] * r[1] + P[j, 2] * r[2])


@njit(cache=True)
def prioritised_step(r: np.ndarray, J: np.ndarray, damping: float, max_step: float, dq: np.ndarray) -> None:
    """Position step, plus the swivel step inside the position's null space (damped and capped on its own)."""
    P = np.empty((4, 3))
    _damped_pinv(J, damping * damping, P)
    dq_p = np.empty(4)
    for j in range(4):
        dq_p[j] = -(P[j, 0] * r[0] + P[j, 1] * r[1] + P[j, 2] * r[2])
    jn = np.empty(4)  # swivel row restricted to the null space: js (I - P Jp)
    for j in range(4):
        s = J[3, j]
        for i in range(4):
            s -= J[3, i] * (P[i, 0] * J[0, j] + P[i, 1] * J[1, j] + P[i, 2] * J[2, j])
        jn[j] = s
    rs = r[3]
    for j in range(4):
        rs += J[3, j] * dq_p[j]
    denom = SWIVEL_DAMPING * SWIVEL_DAMPING
    for j in range(4):
        denom += jn[j] * jn[j]
    big_s = 0.0
    big_p = 0.0
    for j in range(4):
        big_s = max(big_s, abs(jn[j] * rs / denom))
        big_p = max(big_p, abs(dq_p[j]))
    fs = min(1.0, SWIVEL_MAX_STEP / max(big_s, 1e-300))
    fp = min(1.0, max_step / max(big_p, 1e-300))
    for j in range(4):
        dq[j] = dq_p[j] * fp - jn[j] * (rs / denom) * fs


@njit(cache=True)
def _refine_one(
    C: np.ndarray, q: np.ndarray, target: np.ndarray, psi: float, e1: np.ndarray, e2: np.ndarray, options: np.ndarray
) -> int:
    """The three phases for one sample, ``q`` in place; returns the iterations used."""
    tol, max_iterations = options[_TOL], int(options[_MAX_IT])
    damping, max_step = options[_DAMPING], options[_MAX_STEP]
    S = C[_S : _S + 3]
    W = np.empty(3)
    E = np.empty(3)
    JW = np.empty((3, 4))
    JE = np.empty((3, 4))
    r = np.empty(4)
    J = np.empty((4, 4))
    dq = np.empty(4)
    q_try = np.empty(4)
    it = 0
    # phase 1: Levenberg-Marquardt on the position, accepting only improving steps
    screw_one(C, q, W, E, JW, JE)
    task_rows(W, E, JW, JE, target, psi, S, e1, e2, r, J)
    cost = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    lam = 1e-4
    for _ in range(max_iterations):
        if cost <= tol * tol:
            break
        _position_step(r, J, lam, dq)
        for j in range(4):
            q_try[j] = q[j] + dq[j]
        screw_one(C, q_try, W, E, JW, JE)
        c_try = (W[0] - target[0]) ** 2 + (W[1] - target[1]) ** 2 + (W[2] - target[2]) ** 2
        it += 1
        if c_try < cost:
            for j in range(4):
                q[j] = q_try[j]
            screw_one(C, q, W, E, JW, JE)
            task_rows(W, E, JW, JE, target, psi, S, e1, e2, r, J)
            cost = c_try
            lam = max(lam / 4.0, 1e-12)
        else:
            lam *= 8.0
    if math.sqrt(cost) >= REACHED_TOL:
        return it  # out of reach, or stuck: the arm rests at its closest point
    # phase 2: slide towards the swivel along the self-motion manifold, holding the position
    for _ in range(SWIVEL_ITERATIONS):
        screw_one(C, q, W, E, JW, JE)
        task_rows(W, E, JW, JE, target, psi, S, e1, e2, r, J)
        prioritised_step(r, J, damping, max_step, dq)
        err = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
        big = max(abs(dq[0]), abs(dq[1]), abs(dq[2]), abs(dq[3]))
        if err < tol and big < SWIVEL_STEP_TOL:
            break
        for j in range(4):
            q[j] += dq[j]
        it += 1
    # phase 3: minimum-norm Newton steps on the position
    for _ in range(POLISH_ITERATIONS):
        screw_one(C, q, W, E, JW, JE)
        task_rows(W, E, JW, JE, target, psi, S, e1, e2, r, J)
        if math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]) < tol:
            break
        _position_step(r, J, damping * damping, dq)
        big = max(abs(dq[0]), abs(dq[1]), abs(dq[2]), abs(dq[3]))
        f = min(1.0, max_step / max(big, 1e-300))
        for j in range(4):
            q[j] += dq[j] * f
        it += 1
    return it


def _refine_loop(
    C: np.ndarray,
    q: np.ndarray,
    target: np.ndarray,
    psi: np.ndarray,
    e1: np.ndarray,
    e2: np.ndarray,
    options: np.ndarray,
    iterations: np.ndarray,
) -> None:
    for n in prange(q.shape[0]):
        iterations[n] = _refine_one(C, q[n], target[n], psi[n], e1[n], e2[n], options)


_refine_serial = njit(cache=True)(_refine_loop)
_refine_parallel = njit(cache=True, parallel=True)(cache_twin(_refine_loop, "_parallel"))  # own cache files


def refine_rows(
    C: np.ndarray,
    q: np.ndarray,
    target: np.ndarray,
    psi: np.ndarray,
    e1: np.ndarray,
    e2: np.ndarray,
    options: np.ndarray,
) -> np.ndarray:
    """Refine the rows of ``q (N, 4)`` in place towards ``target (N, 3)`` at ``psi (N,)``; the iterations used.

    ``e1``, ``e2 (N, 3)`` are the swivel reference directions of the targets; every array C-contiguous float64.
    """
    iterations = np.zeros(q.shape[0], dtype=np.int32)
    loop = _refine_parallel if q.shape[0] >= PARALLEL_MIN else _refine_serial
    loop(C, q, target, psi, e1, e2, options, iterations)
    return iterations


@njit(cache=True)
def _swivel_basis(S: np.ndarray, p: np.ndarray, e1: np.ndarray, e2: np.ndarray) -> None:
    """The swivel reference directions ``e1, e2`` for the line from ``S`` to ``p`` (in place)."""
    v0, v1, v2 = p[0] - S[0], p[1] - S[1], p[2] - S[2]
    d = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    a, b = circle_basis_one((v0 / d, v1 / d, v2 / d))
    e1[0], e1[1], e1[2] = a
    e2[0], e2[1], e2[2] = b


@njit(cache=True)
def track_pose(
    C: np.ndarray,
    target: np.ndarray,
    swivel: float,
    previous: np.ndarray,
    options: np.ndarray,
    q: np.ndarray,
    elbow: np.ndarray,
    wrist: np.ndarray,
) -> tuple[int, float, float, float, bool]:
    """One offset-arm target refined from the previous pose, all compiled (the tracking fast path).

    The swivel is ``swivel`` [rad], or where it is NaN that of the previous real elbow about the new
    shoulder-to-target line. ``q``, ``elbow`` and ``wrist`` are filled in place; joint values are shifted
    by 2 pi into their limits where possible, to the turn nearest the previous value.

    Returns:
        Iterations used, the wrist error [m], the swivel asked for and the swivel reached [rad], and
        whether every joint is inside its limits.
    """
    S = C[_S : _S + 3]
    e1 = np.empty(3)
    e2 = np.empty(3)
    JW = np.empty((3, 4))
    JE = np.empty((3, 4))
    _swivel_basis(S, target, e1, e2)
    for j in range(4):
        q[j] = previous[j]
    psi = swivel
    if swivel != swivel:  # NaN: keep the previous elbow's swivel
        screw_one(C, q, wrist, elbow, JW, JE)
        x = (elbow[0] - S[0]) * e1[0] + (elbow[1] - S[1]) * e1[1] + (elbow[2] - S[2]) * e1[2]
        y = (elbow[0] - S[0]) * e2[0] + (elbow[1] - S[1]) * e2[1] + (elbow[2] - S[2]) * e2[2]
        psi = math.atan2(y, x)
    it = _refine_one(C, q, target, psi, e1, e2, options)
    inside = True
    for j in range(4):
        q[j], ok = wrap_one(q[j], C[_LO + j], C[_HI + j])
        if ok:
            q[j] = nearest_turn(q[j], previous[j], C[_LO + j], C[_HI + j])
        inside = inside and ok
    screw_one(C, q, wrist, elbow, JW, JE)
    err = math.sqrt((wrist[0] - target[0]) ** 2 + (wrist[1] - target[1]) ** 2 + (wrist[2] - target[2]) ** 2)
    _swivel_basis(S, wrist, e1, e2)
    x = (elbow[0] - S[0]) * e1[0] + (elbow[1] - S[1]) * e1[1] + (elbow[2] - S[2]) * e1[2]
    y = (elbow[0] - S[0]) * e2[0] + (elbow[1] - S[1]) * e2[1] + (elbow[2] - S[2]) * e2[2]
    return it, err, psi, math.atan2(y, x), inside
