"""One wrist target, straight into the compiled kernels: no input checks, for hot loops.

:meth:`kinretarget.arms.Arm.solve` checks its inputs and then comes here for a single target; pose
selection, which checks a whole path once, calls :func:`solve_single` directly.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from kinretarget.ik.kernel import solve_one
from kinretarget.ik.refine import DEFAULT_REFINER, track_one
from kinretarget.ik.solution import Status

if TYPE_CHECKING:
    from kinretarget.ik.chain import ArmChain

SWIVEL_TOL = 1e-6  # [rad] an offset arm's swivel further than this from the request is flagged
_CLAMPED, _OUTSIDE, _MOVED = int(Status.CLAMPED), int(Status.OUTSIDE_LIMITS), int(Status.SWIVEL_MOVED)


class OnePose(NamedTuple):
    """The solution of one target: ``q (4,)`` [rad], ``elbow``/``wrist (3,)`` [m] (wrist: the target after
    clamping), ``swivel`` [rad], :class:`~kinretarget.ik.solution.Status` flags, refinement iterations and
    the wrist error [m]."""

    q: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    swivel: float
    status: int
    iterations: int
    error: float


def solve_single(arm: ArmChain, p: np.ndarray, swivel: float | None, previous: np.ndarray | None) -> OnePose | None:
    """Solve one finite target ``p (3,)`` (float64) [m] with the compiled kernels; inputs are not checked.

    Args:
        arm: the arm.
        p: wrist target [m], world frame.
        swivel: the swivel [rad], or ``None`` for the one nearest ``previous`` (the lowest elbow without).
        previous: previous arm joint values ``(4,)`` float64 [rad], or ``None``; required for offset arms.

    Returns:
        The pose; ``None`` for an offset arm whose refinement from ``previous`` did not converge (the
        general path of :meth:`~kinretarget.arms.Arm.solve`, with its restarts and out-of-reach test,
        must decide).
    """
    has_psi = swivel is not None
    psi = 0.0 if swivel is None else swivel
    if arm.spherical:
        if previous is None:
            r0, r1, r2, r3 = arm.geometry.q_neutral
        else:
            r0, r1, r2, r3 = previous[0], previous[1], previous[2], previous[3]
        out = solve_one(arm.constants, p[0], p[1], p[2], psi, has_psi, r0, r1, r2, r3, previous is not None, True)
        status = (_CLAMPED if out[8] else 0) | (0 if out[9] else _OUTSIDE)
        return OnePose(np.array(out[0:4]), np.array(out[4:7]), np.array(out[10:13]), out[7], status, 0, 0.0)
    if previous is None:
        return None
    axes, points, E0, W0 = arm.geometry.arrays
    q = np.empty(4)
    elbow = np.empty(3)
    wrist = np.empty(3)
    r = DEFAULT_REFINER
    it, err, psi_asked, psi_reached, inside = track_one(
        axes, points, E0, W0, arm.shoulder, arm.lower, arm.upper, previous, p, psi,
        not has_psi, r.tol, r.max_iterations, r.damping, r.max_step, q, elbow, wrist,
    )  # fmt: skip
    if not err < max(r.tol, 1e-9):
        return None
    moved = abs((psi_reached - psi_asked + math.pi) % (2.0 * math.pi) - math.pi) > SWIVEL_TOL
    status = (0 if inside else _OUTSIDE) | (_MOVED if moved else 0)
    return OnePose(q, elbow, wrist, psi_reached, status, it, err)
