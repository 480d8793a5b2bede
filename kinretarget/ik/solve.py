"""The IK's one checked entry point (``Arm.solve``): the inputs checked, then the arm's own method.

:func:`solve_arm` refuses non-numbers, NaN, shapes that do not broadcast and implausible targets, then
hands the checked inputs to the method the chain was built with (``ArmChain.method``,
:mod:`kinretarget.ik.methods`): one target through :func:`~kinretarget.ik.methods.solve_single` (one
compiled call where the method can), a batch through the method's batch path.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from kinretarget.checks import MAX_COORDINATE, as_numbers, check_plausible
from kinretarget.errors import InvalidInputError
from kinretarget.ik.methods import solve_single
from kinretarget.ik.solution import ArmSolution, OnePose, Status

if TYPE_CHECKING:
    from kinretarget.ik.chain import ArmChain, Refiner

__all__ = ["solve_arm"]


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
    # one target in one compiled call, unless a refiner other than the default must refine it
    if shape == () and (refiner is None or not arm.method.refines) and _scalar_ok(swivel, previous):
        return _as_solution(solve_single(arm, P, _checked_swivel(swivel), _checked_previous(previous)))
    N = int(np.prod(shape)) if shape else 1
    psi = None if swivel is None else _broadcast("swivel", swivel, shape, ()).reshape(N)
    prev = None if previous is None else _broadcast("previous", previous, shape, (4,)).reshape(N, 4)
    sol = arm.method.batch(arm, P.reshape(N, 3), psi, prev, refiner)
    return ArmSolution(
        q=sol.q.reshape(*shape, 4),
        elbow=sol.elbow.reshape(*shape, 3),
        wrist=sol.wrist.reshape(*shape, 3),
        swivel=sol.swivel.reshape(shape),
        reached=sol.reached.reshape(shape),
        within_limits=sol.within_limits.reshape(shape),
        status=sol.status.reshape(shape),
        iterations=sol.iterations.reshape(shape),
        error=sol.error.reshape(shape),
    )


def _scalar_ok(swivel: Any, previous: Any) -> bool:
    if swivel is not None and np.ndim(swivel) != 0:
        return False
    return previous is None or np.shape(previous) == (4,)


def _checked_swivel(swivel: Any) -> float | None:
    if swivel is None:
        return None
    # a float or an int (a numpy float64 is a float) as it is; anything else must be a number
    psi = float(swivel) if isinstance(swivel, (float, int)) else float(as_numbers("swivel", swivel, "rad"))
    if not math.isfinite(psi):
        raise InvalidInputError("swivel is NaN or infinite")
    return psi


def _checked_previous(previous: Any) -> np.ndarray | None:
    """Previous joint values ``(4,)`` (the caller checked the shape) as finite float64 [rad]."""
    if previous is None:
        return None
    # the common case, a float64 array, checked without numpy reductions (NaN fails isfinite)
    pv = previous if type(previous) is np.ndarray and previous.dtype == np.float64 else None
    if pv is None or not (math.isfinite(pv[0]) and math.isfinite(pv[1]) and math.isfinite(pv[2])):
        pv = np.array(_broadcast("previous", previous, (), (4,)))  # a copy: a broadcast view is read-only
    if not math.isfinite(pv[3]):
        raise InvalidInputError("previous contains NaN or infinite values")
    return pv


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
