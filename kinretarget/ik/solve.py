"""Input checking and dispatch around the elbow-circle kernel: spherical arms in closed form, offset arms refined."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from kinretarget.checks import MAX_COORDINATE, as_numbers, check_plausible
from kinretarget.errors import InvalidInputError
from kinretarget.ik.geometry import screw_forward
from kinretarget.ik.kernel import solve_batch
from kinretarget.ik.offset import solve_offset, within_limits
from kinretarget.ik.refine import Refiner, swivel_about
from kinretarget.ik.single import SWIVEL_TOL, OnePose, solve_single
from kinretarget.ik.solution import ArmSolution, Status

if TYPE_CHECKING:
    from kinretarget.ik.chain import ArmChain


_CLAMPED, _OUTSIDE = int(Status.CLAMPED), int(Status.OUTSIDE_LIMITS)


def _as_targets(p: Any) -> np.ndarray:
    # the common single-target case, checked without numpy reductions (NaN fails the comparisons)
    single = type(p) is np.ndarray and p.shape == (3,) and p.dtype == np.float64
    if single and abs(p[0]) <= MAX_COORDINATE and abs(p[1]) <= MAX_COORDINATE and abs(p[2]) <= MAX_COORDINATE:
        return p
    P = as_numbers("wrist targets", p, "m")
    if P.ndim == 0 or P.shape[-1] != 3:
        raise InvalidInputError(f"wrist targets must have shape (..., 3) [m], got shape {P.shape}")
    if not np.isfinite(P).all():
        bad = np.argwhere(~np.isfinite(P).all(axis=-1))[:3].tolist()
        raise InvalidInputError(f"wrist targets contain NaN or infinite values (first at batch index {bad})")
    check_plausible(P, "wrist targets")
    return P


def _broadcast(name: str, x: Any, shape: tuple[int, ...], tail: tuple[int, ...]) -> np.ndarray:
    a = as_numbers(name, x, "rad")
    try:
        out = np.broadcast_to(a, shape + tail)
    except ValueError as exc:
        raise InvalidInputError(
            f"{name} of shape {a.shape} does not broadcast to the targets' batch shape {shape + tail}"
        ) from exc
    if not np.isfinite(out).all():
        raise InvalidInputError(f"{name} contains NaN or infinite values")
    return out


def _wrap_angle(a: np.ndarray) -> np.ndarray:
    result: np.ndarray = (a + np.pi) % (2.0 * np.pi) - np.pi
    return result


def solve_arm(
    arm: ArmChain,
    p_world_wrist: Any,
    swivel: Any = None,
    previous: Any = None,
    refiner: Refiner | None = None,
) -> ArmSolution:
    """See :meth:`kinretarget.arms.Arm.solve`."""
    P = _as_targets(p_world_wrist)
    shape = P.shape[:-1]
    if arm.spherical and shape == () and _scalar_ok(swivel, previous):
        return _solve_one(arm, P, swivel, previous)
    if not arm.spherical and shape == () and previous is not None and refiner is None and _scalar_ok(swivel, previous):
        tracked = _track_one(arm, P, swivel, previous)
        if tracked is not None:
            return tracked
    N = int(np.prod(shape)) if shape else 1
    flat = P.reshape(N, 3)
    psi = None if swivel is None else _broadcast("swivel", swivel, shape, ()).reshape(N)
    prev = None if previous is None else _broadcast("previous", previous, shape, (4,)).reshape(N, 4)
    if prev is not None and psi is None and not arm.spherical:
        # an offset arm keeps the previous real elbow's swivel (its elbow axis is not the idealised one)
        _, E_prev, _, _ = screw_forward(arm.geometry, prev)
        psi = swivel_about(arm, E_prev, flat)
    iterations = np.zeros(N, dtype=np.int32)
    error = np.zeros(N)
    converged = np.ones(N, dtype=bool)
    moved = np.zeros(N, dtype=bool)
    if arm.spherical:
        cf = solve_batch(arm.constants, flat, psi, prev, prev is not None)
        q, elbow, target, swivel_out, clamped, inside = cf.q, cf.elbow, cf.target, cf.psi, cf.clamped, cf.inside
    else:
        # with previous values the refinement starts from them and the closed form is not needed
        if prev is None or psi is None:
            cf = solve_batch(arm.constants, flat, psi, prev, prev is not None)
            q0, asked = cf.q, cf.psi
        else:
            q0, asked = prev, np.asarray(psi, dtype=float)
        off = solve_offset(arm, refiner, q0, flat, asked, prev)
        q, elbow, target, iterations, error = off.q, off.elbow, off.wrist, off.iterations, off.error
        converged, clamped, inside = off.converged, off.clamped, within_limits(arm, off.q)
        moved = converged & ~clamped & (np.abs(_wrap_angle(off.swivel - asked)) > SWIVEL_TOL)
        swivel_out = off.swivel
    status = (
        clamped.astype(np.uint8) * np.uint8(Status.CLAMPED)
        | (~inside).astype(np.uint8) * np.uint8(Status.OUTSIDE_LIMITS)
        | (~converged).astype(np.uint8) * np.uint8(Status.NOT_CONVERGED)
        | moved.astype(np.uint8) * np.uint8(Status.SWIVEL_MOVED)
    )
    return ArmSolution(
        q=q.reshape(*shape, 4),
        elbow=elbow.reshape(*shape, 3),
        wrist=target.reshape(*shape, 3),
        swivel=swivel_out.reshape(shape),
        reached=~clamped.reshape(shape),
        within_limits=inside.reshape(shape),
        status=status.reshape(shape),
        iterations=iterations.reshape(shape),
        error=error.reshape(shape),
    )


def _track_one(arm: ArmChain, P: np.ndarray, swivel: Any, previous: Any) -> ArmSolution | None:
    """One target on an offset arm, refined from the previous pose in one compiled call.

    Returns ``None`` when the refinement does not converge, so that the general path (with its
    restarts and its out-of-reach test) decides.
    """
    prev = np.array(_broadcast("previous", previous, (), (4,)), dtype=float)
    one = solve_single(arm, P, _checked_swivel(swivel), prev)
    return None if one is None else _as_solution(one)


def _checked_swivel(swivel: Any) -> float | None:
    if swivel is None:
        return None
    # a float or an int (a numpy float64 is a float) as it is; anything else must be a number
    psi = float(swivel) if isinstance(swivel, (float, int)) else float(as_numbers("swivel", swivel, "rad"))
    if not math.isfinite(psi):
        raise InvalidInputError("swivel is NaN or infinite")
    return psi


def _as_solution(one: OnePose) -> ArmSolution:
    return ArmSolution(
        q=one.q,
        elbow=one.elbow,
        wrist=one.wrist,
        swivel=np.array(one.swivel),
        reached=np.array(not one.status & _CLAMPED),
        within_limits=np.array(not one.status & _OUTSIDE),
        status=np.array(one.status, dtype=np.uint8),
        iterations=np.array(one.iterations, dtype=np.int32),
        error=np.array(one.error),
    )


def _scalar_ok(swivel: Any, previous: Any) -> bool:
    if swivel is not None and np.ndim(swivel) != 0:
        return False
    return previous is None or np.shape(previous) == (4,)


def _solve_one(arm: ArmChain, P: np.ndarray, swivel: Any, previous: Any) -> ArmSolution:
    """One target on a spherical arm: the compiled kernel, called directly."""
    psi = _checked_swivel(swivel)
    prev = None
    if previous is not None:
        pv = previous if type(previous) is np.ndarray and previous.dtype == np.float64 else None
        if pv is None or not (math.isfinite(pv[0]) and math.isfinite(pv[1]) and math.isfinite(pv[2])):
            pv = _broadcast("previous", previous, (), (4,))
        if not math.isfinite(pv[3]):
            raise InvalidInputError("previous contains NaN or infinite values")
        prev = pv
    one = solve_single(arm, P, psi, prev)
    assert one is not None  # a spherical arm always has a closed-form answer
    return _as_solution(one)
