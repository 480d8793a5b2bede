"""Solving arms whose shoulder axes do not meet (talos, g1): closed form on the idealisation, then refinement.

The closed form solves the nearest spherical idealisation. An offset fixed point corrects its targets
by the offset error, a refiner (:mod:`kinretarget.ik.refine`) then reaches the real target while holding
the swivel, and the few samples that land in a wrong basin are restarted from other seeds.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from kinretarget.ik.batch import solve_batch, wrap_to_limits
from kinretarget.ik.geometry import screw_forward
from kinretarget.ik.kernel import LIMIT_TOL
from kinretarget.ik.refine import DEFAULT_REFINER, Refiner, RefineResult, swivel_about
from kinretarget.ik.solution import Candidates

if TYPE_CHECKING:
    from kinretarget.ik.chain import ArmChain

STATIONARY_TOL = 5e-2  # relative gradient below which an unreached target counts as out of reach
FIXED_POINT_ROUNDS = 6
RESTARTS = 12  # seed positions around the circle: 11 restart rounds for samples that did not converge
LIMIT_RESTARTS = 4  # of which the first, without history, also for samples that left the limits


class OffsetSolution(NamedTuple):
    """Refined solutions of a batch; one row per sample.

    Attributes: ``q (N, 4)`` [rad], ``elbow``/``wrist (N, 3)`` [m], ``iterations (N,)``, ``error (N,)`` [m],
    ``converged``/``clamped (N,)`` and ``swivel (N,)`` [rad], the one the real elbow reached.
    """

    q: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    iterations: np.ndarray
    error: np.ndarray
    converged: np.ndarray
    clamped: np.ndarray
    swivel: np.ndarray


def within_limits(arm: ArmChain, q: np.ndarray) -> np.ndarray:
    """Whether each row of ``q (N, 4)`` is inside the arm's limits (``LIMIT_TOL`` slack)."""
    result: np.ndarray = np.all((q >= arm.lower - LIMIT_TOL) & (q <= arm.upper + LIMIT_TOL), axis=-1)
    return result


def _wrap(arm: ArmChain, q: np.ndarray) -> None:
    """Shift joint values by 2 pi into their limits where that is possible (in place; the wrist stays)."""
    for i in range(4):
        q[:, i], _ = wrap_to_limits(q[:, i], float(arm.lower[i]), float(arm.upper[i]))


def solve_offset(
    arm: ArmChain, refiner: Refiner | None, q: np.ndarray, P: np.ndarray, psi: np.ndarray, previous: np.ndarray | None
) -> OffsetSolution:
    """Refine closed-form solutions ``q (N, 4)`` of an offset arm towards the unclamped targets ``P (N, 3)``.

    The closed form's clamp is not used: it is the idealised arm's reach. A target the real arm cannot
    reach leaves the wrist where no joint motion brings it closer; that is reported as clamped, any
    other failure as not converged.
    """
    r: Refiner = DEFAULT_REFINER if refiner is None else refiner
    if previous is not None:
        # tracking: the previous solution is the best seed (a frame away); the closed form might sit
        # in another basin of the offset arm and make the joints jump
        q, elbow, wrist, iterations, error, converged = r.refine(arm, previous.copy(), P, psi)
    else:
        q, elbow, wrist, iterations, error, converged = _refine_from(arm, r, q, P, psi, psi)
    _wrap(arm, q)
    if converged.all() and (previous is not None or within_limits(arm, q).all()):
        return OffsetSolution(q, elbow, wrist, iterations, error, converged, np.zeros(len(q), dtype=bool),
                              swivel_about(arm, elbow, wrist))  # fmt: skip
    # near the reach limit an offset shoulder cannot hold every swivel, and a seed may lie in the wrong
    # basin (unreached, or outside the limits where a solution inside exists): restart those from
    # closed-form seeds spread around the elbow circle, sliding back towards the requested swivel
    for k, shift in enumerate(np.linspace(0.0, 2.0 * np.pi, RESTARTS, endpoint=False)[1:]):
        inside = within_limits(arm, q)
        # when tracking, continuity wins over a branch change into the limits; and a few rounds
        # suffice to find a solution inside the limits where one exists at that swivel
        look_inside = previous is None and k < LIMIT_RESTARTS
        bad = np.flatnonzero(~converged | ~inside if look_inside else ~converged)
        if bad.size == 0:
            break
        if k % 2 == 0:
            seed = solve_batch(arm.constants, P[bad], psi[bad] + shift, None, ref_is_previous=False).q
        else:  # every other round a posture inside the limits, the same for every sample (so a
            # sample's result does not depend on the batch it came in), to leave a stubborn basin
            u = np.random.default_rng(k).uniform(size=4)
            seed = np.broadcast_to(arm.lower + u * (arm.upper - arm.lower), (bad.size, 4)).copy()
        out = _refine_from(arm, r, seed, P[bad], psi[bad] + shift, psi[bad])
        _wrap(arm, out[0])
        better = out[5] & (~converged[bad] | (within_limits(arm, out[0]) & ~inside[bad]))
        idx = bad[better]
        q[idx], elbow[idx], wrist[idx] = out[0][better], out[1][better], out[2][better]
        iterations[idx] += out[3][better]
        error[idx], converged[idx] = out[4][better], True
    clamped = _out_of_reach(arm, q, P, converged)
    return OffsetSolution(
        q, elbow, wrist, iterations, error, converged | clamped, clamped, swivel_about(arm, elbow, wrist)
    )


def refine_candidates(arm: ArmChain, P: np.ndarray, psi: np.ndarray, previous: np.ndarray | None = None) -> Candidates:
    """Candidate poses of an offset arm at given swivels, without restarts (for pose selection).

    Seeds from ``previous`` (a candidate near the previous pose) or from the closed form; a candidate
    whose refinement does not converge is simply not usable, the next one is tried instead.

    Returns:
        ``q (N, 4)``, ``elbow (N, 3)`` and ``usable (N,)``: converged, inside the limits, swivel held.
    """
    r = DEFAULT_REFINER
    if previous is not None:
        q, elbow, wrist, _, _, converged = r.refine(arm, previous.copy(), P, psi)
    else:
        seed = solve_batch(arm.constants, P, psi, None, ref_is_previous=False).q
        q, elbow, wrist, _, _, converged = _refine_from(arm, r, seed, P, psi, psi)
    _wrap(arm, q)
    held = np.abs((swivel_about(arm, elbow, wrist) - psi + np.pi) % (2.0 * np.pi) - np.pi) < 1e-6
    return Candidates(q, elbow, converged & within_limits(arm, q) & held)


def _out_of_reach(arm: ArmChain, q: np.ndarray, P: np.ndarray, converged: np.ndarray) -> np.ndarray:
    """Which unconverged samples are out of reach rather than stuck."""
    bad = np.flatnonzero(~converged)
    clamped = np.zeros(len(q), dtype=bool)
    if bad.size == 0:
        return clamped
    W, _, JW, _ = screw_forward(arm.geometry, q[bad], jacobian=True)
    assert JW is not None  # jacobian=True returns it
    res = W - P[bad]
    grad = np.einsum("nij,ni->nj", JW, res)
    scale = np.linalg.norm(JW, axis=(1, 2)) * np.linalg.norm(res, axis=1)
    stationary = np.linalg.norm(grad, axis=1) <= STATIONARY_TOL * scale
    # the real wrist is within 2 * (sum of axis offsets) of the idealised one: beyond that margin
    # outside the idealised reach, the target is out of reach for certain
    g = arm.geometry
    margin = 2.0 * sum(float(np.linalg.norm(np.cross(np.subtract(g.S, g.points[i]), g.axes[i]))) for i in range(3))
    d = np.linalg.norm(P[bad] - arm.shoulder, axis=1)
    clamped[bad] = stationary | (d > g.d_max + margin) | (d < g.d_min - margin)
    return clamped


def _refine_from(
    arm: ArmChain, r: Refiner, q: np.ndarray, P: np.ndarray, psi_seed: np.ndarray, psi_goal: np.ndarray
) -> RefineResult:
    """Offset fixed point at ``psi_seed``, then the refiner towards ``psi_goal``."""
    return r.refine(arm, _offset_fixed_point(arm, q, P, psi_seed), P, psi_goal)


def _offset_fixed_point(arm: ArmChain, q: np.ndarray, P: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Move the closed form's targets by the offset error so the real arm lands near the real target.

    The real wrist differs from the idealised one by ``delta(q) = FK_real(q) - FK_ideal(q)``; solving
    the closed form for ``P - delta(q)`` again and again converges to joint values whose real wrist is
    at ``P`` (exactly, for an offset first axis as on talos, where ``delta`` depends on ``q1`` only).
    A few rounds bring the seed within millimetres, and the targets' reach is judged on the real arm.
    """
    ideal = arm.geometry.idealised()
    for _ in range(FIXED_POINT_ROUNDS):
        W_real, _, _, _ = screw_forward(arm.geometry, q)
        W_ideal, _, _, _ = screw_forward(ideal, q)
        q = solve_batch(arm.constants, P - (W_real - W_ideal), psi, q, ref_is_previous=True).q
    return q
