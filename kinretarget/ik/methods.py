"""How the IK solves a chain, chosen once per chain: the closed form, or the closed form and refinement.

A spherical shoulder (its three axes meet) is solved exactly by the closed form (:mod:`kinretarget.ik.kernel`);
an offset shoulder (talos, g1) by the closed form on its idealisation, refined on the real arm
(:mod:`kinretarget.ik.offset`, :mod:`kinretarget.ik.refine`). :func:`method_for` picks the method when
the chain is built (``Arm.build``) and the chain keeps it (``ArmChain.method``); every solve then calls
``chain.method`` without asking which kind of arm it has. Each method answers one target in one compiled
call (:meth:`~kinretarget.ik.chain.IkMethod.one`) and a batch (:meth:`~kinretarget.ik.chain.IkMethod.batch`);
:func:`solve_single` is one target with the batch as its fallback. Nothing here checks its inputs.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.ik.batch import solve_batch
from kinretarget.ik.geometry import screw_forward
from kinretarget.ik.kernel import LIMITS_FIRST, PREVIOUS, solve_pose
from kinretarget.ik.offset import solve_offset, within_limits
from kinretarget.ik.refine import DEFAULT_REFINER, swivel_about, track_one
from kinretarget.ik.solution import ArmSolution, OnePose, Status

if TYPE_CHECKING:
    from kinretarget.ik.chain import ArmChain, IkMethod, Refiner

__all__ = ["CLOSED_FORM", "REFINED", "SWIVEL_TOL", "ClosedFormMethod", "RefinedMethod", "method_for", "solve_single"]

SWIVEL_TOL = 1e-6  # [rad] an offset arm's swivel further than this from the request is flagged
_CLAMPED, _OUTSIDE, _MOVED = int(Status.CLAMPED), int(Status.OUTSIDE_LIMITS), int(Status.SWIVEL_MOVED)


def _wrap_angle(a: np.ndarray) -> np.ndarray:
    result: np.ndarray = (a + np.pi) % (2.0 * np.pi) - np.pi
    return result


def _flat_solution(
    q: np.ndarray,
    elbow: np.ndarray,
    wrist: np.ndarray,
    swivel: np.ndarray,
    *,
    clamped: np.ndarray,
    inside: np.ndarray,
    converged: np.ndarray,
    moved: np.ndarray,
    iterations: np.ndarray,
    error: np.ndarray,
) -> ArmSolution:
    """An :class:`ArmSolution` of ``N`` rows, its status flags made of the four conditions ``(N,)``."""
    status = (
        clamped.astype(np.uint8) * np.uint8(Status.CLAMPED)
        | (~inside).astype(np.uint8) * np.uint8(Status.OUTSIDE_LIMITS)
        | (~converged).astype(np.uint8) * np.uint8(Status.NOT_CONVERGED)
        | moved.astype(np.uint8) * np.uint8(Status.SWIVEL_MOVED)
    )
    return ArmSolution(
        q=q,
        elbow=elbow,
        wrist=wrist,
        swivel=swivel,
        reached=~clamped,
        within_limits=inside,
        status=status,
        iterations=iterations,
        error=error,
    )


class ClosedFormMethod:
    """Spherical shoulders: the closed form is exact (no refinement, every target answered)."""

    refines = False

    def one(self, chain: ArmChain, p: np.ndarray, swivel: float | None, previous: np.ndarray | None) -> OnePose:
        """One target in one call of the compiled kernel; ``previous`` picks the branch (and the swivel)."""
        options = LIMITS_FIRST if previous is None else LIMITS_FIRST | PREVIOUS
        reference = chain.geometry.q_neutral_array if previous is None else previous
        out = solve_pose(chain.constants, p, math.nan if swivel is None else swivel, reference, options)
        status = (_CLAMPED if out[8] else 0) | (0 if out[9] else _OUTSIDE)
        return OnePose(np.array(out[0:4]), np.array(out[4:7]), np.array(out[10:13]), out[7], status, 0, 0.0)

    def batch(
        self,
        chain: ArmChain,
        P: np.ndarray,
        swivel: np.ndarray | None,
        previous: np.ndarray | None,
        refiner: Refiner | None,
    ) -> ArmSolution:
        """Targets ``(N, 3)`` through the compiled batch loop (``refiner`` has nothing to do here)."""
        cf = solve_batch(chain.constants, P, swivel, previous, ref_is_previous=previous is not None)
        N = P.shape[0]
        return _flat_solution(
            cf.q, cf.elbow, cf.target, cf.psi, clamped=cf.clamped, inside=cf.inside,
            converged=np.ones(N, dtype=bool), moved=np.zeros(N, dtype=bool),
            iterations=np.zeros(N, dtype=np.int32), error=np.zeros(N),
        )  # fmt: skip


class RefinedMethod:
    """Offset shoulders: the closed form on the idealised arm, then refinement on the real one."""

    refines = True

    def one(self, chain: ArmChain, p: np.ndarray, swivel: float | None, previous: np.ndarray | None) -> OnePose | None:
        """One target refined from ``previous`` in one compiled call (the default refiner's settings).

        ``None`` without ``previous``, or where the refinement did not converge: the batch, with its
        restarts and its out-of-reach test, must decide.
        """
        if previous is None:
            return None
        t = track_one(chain, p, previous, swivel=swivel)
        if not t.error < max(DEFAULT_REFINER.tol, 1e-9):
            return None
        moved = abs((t.swivel - t.swivel_asked + math.pi) % (2.0 * math.pi) - math.pi) > SWIVEL_TOL
        status = (0 if t.inside else _OUTSIDE) | (_MOVED if moved else 0)
        return OnePose(t.q, t.elbow, t.wrist, t.swivel, status, t.iterations, t.error)

    def batch(
        self,
        chain: ArmChain,
        P: np.ndarray,
        swivel: np.ndarray | None,
        previous: np.ndarray | None,
        refiner: Refiner | None,
    ) -> ArmSolution:
        """Targets ``(N, 3)``: seeded from ``previous`` (or the closed form), refined, restarted where needed."""
        psi = swivel
        if previous is not None and psi is None:
            # an offset arm keeps the previous real elbow's swivel (its elbow axis is not the idealised one)
            psi = swivel_about(chain, screw_forward(chain.geometry, previous).elbow, P)
        # with previous values the refinement starts from them and the closed form is not needed
        if previous is None or psi is None:
            cf = solve_batch(chain.constants, P, psi, previous, ref_is_previous=previous is not None)
            q0, asked = cf.q, cf.psi
        else:
            q0, asked = previous, np.asarray(psi, dtype=float)
        off = solve_offset(chain, refiner, q0, P, asked, previous)
        moved = off.converged & ~off.clamped & (np.abs(_wrap_angle(off.swivel - asked)) > SWIVEL_TOL)
        return _flat_solution(
            off.q, off.elbow, off.wrist, off.swivel, clamped=off.clamped, inside=within_limits(chain, off.q),
            converged=off.converged, moved=moved, iterations=off.iterations, error=off.error,
        )  # fmt: skip


CLOSED_FORM = ClosedFormMethod()
REFINED = RefinedMethod()


def method_for(*, spherical: bool) -> IkMethod:
    """The method of a chain whose shoulder axes meet (``spherical``) or not."""
    return CLOSED_FORM if spherical else REFINED


def solve_single(arm: ArmChain, p: np.ndarray, swivel: float | None, previous: np.ndarray | None) -> OnePose:
    """Solve one target ``p (3,)`` float64 [m]; inputs are not checked (:mod:`kinretarget.ik.fast`).

    Args:
        arm: the arm.
        p: wrist target [m], world frame.
        swivel: the swivel [rad], or ``None`` for the one nearest ``previous`` (the lowest elbow without).
        previous: previous arm joint values ``(4,)`` float64 [rad], or ``None``.

    Returns:
        The pose: in one compiled call where the arm's method can (a spherical arm always; an offset arm
        refined from ``previous``), else the method's batch path on this one target.
    """
    one = arm.method.one(arm, p, swivel, previous)
    if one is not None:
        return one
    s = arm.method.batch(
        arm,
        p.reshape(1, 3),
        None if swivel is None else np.array([swivel], dtype=float),
        None if previous is None else previous.reshape(1, 4),
        None,
    )
    return OnePose(s.q[0], s.elbow[0], s.wrist[0], float(s.swivel[0]), int(s.status[0]), int(s.iterations[0]),
                   float(s.error[0]))  # fmt: skip
