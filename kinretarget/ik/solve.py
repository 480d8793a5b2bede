"""Input checking, batching and refinement around the elbow-circle kernel."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.ik._vec import ScalarMath
from kinretarget.ik.kernel import screw_forward, solve_kernel, wrap_to_limits
from kinretarget.ik.refine import DampedLeastSquares, Refiner, _swivel_frame, swivel_about
from kinretarget.ik.solution import ArmSolution, Status

if TYPE_CHECKING:
    from kinretarget.arms import Arm

STATIONARY_TOL = 5e-2  # relative gradient below which an unreached target counts as out of reach
SWIVEL_TOL = 1e-6  # [rad] an offset arm's swivel further than this from the request is flagged
FIXED_POINT_ROUNDS = 6
RESTARTS = 12  # closed-form seeds spread around the elbow circle for samples that did not converge
CHUNK = 8192  # samples per kernel call: keeps the ~100 temporaries of a chunk in cache
_DEFAULT_REFINER = DampedLeastSquares()


def _as_targets(p: Any) -> np.ndarray:
    try:
        P = np.asarray(p, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"wrist targets must be numbers of shape (..., 3) [m]: {exc}") from exc
    if P.ndim == 0 or P.shape[-1] != 3:
        raise InvalidInputError(f"wrist targets must have shape (..., 3) [m], got shape {P.shape}")
    if not np.isfinite(P).all():
        bad = np.argwhere(~np.isfinite(P).all(axis=-1))[:3].tolist()
        raise InvalidInputError(f"wrist targets contain NaN or infinite values (first at batch index {bad})")
    return P


def _broadcast(name: str, x: Any, shape: tuple[int, ...], tail: tuple[int, ...]) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
        out = np.broadcast_to(a, shape + tail)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name} of shape {np.shape(x)} does not broadcast to the targets' batch shape {shape + tail}"
        ) from exc
    if not np.isfinite(out).all():
        raise InvalidInputError(f"{name} contains NaN or infinite values")
    return out


def solve_arm(
    arm: Arm,
    p_world_wrist: Any,
    swivel: Any = None,
    previous: Any = None,
    refiner: Refiner | object | None = None,
) -> ArmSolution:
    """See :meth:`kinretarget.arms.Arm.solve`."""
    P = _as_targets(p_world_wrist)
    shape = P.shape[:-1]
    if shape == () and _scalar_ok(swivel, previous):
        return _solve_one(arm, P, swivel, previous, refiner)
    N = int(np.prod(shape)) if shape else 1
    flat = np.ascontiguousarray(P.reshape(N, 3).T)
    psi = None if swivel is None else np.ascontiguousarray(_broadcast("swivel", swivel, shape, ()).reshape(N))
    prev = None
    if previous is not None:
        prev = np.ascontiguousarray(_broadcast("previous", previous, shape, (4,)).reshape(N, 4).T)
    q = np.empty((N, 4))
    elbow = np.empty((N, 3))
    target = np.empty((N, 3))
    psi_out = np.empty(N)
    clamped = np.empty(N, dtype=bool)
    inside = np.empty(N, dtype=bool)
    K = arm.constants
    if prev is not None and psi is None and not arm.spherical:
        # an offset arm keeps the previous real elbow's swivel (its elbow axis is not the idealised one)
        _, E_prev, _, _ = screw_forward(arm.geometry, np.ascontiguousarray(prev.T))
        psi = swivel_about(arm, E_prev, P.reshape(N, 3))
    for s in range(0, N, CHUNK):
        e = min(s + CHUNK, N)
        Pc = (flat[0, s:e], flat[1, s:e], flat[2, s:e])
        ref = None if prev is None else (prev[0, s:e], prev[1, s:e], prev[2, s:e], prev[3, s:e])
        out = solve_kernel(np, K, Pc, None if psi is None else psi[s:e], ref, prev is not None)
        for i in range(4):
            q[s:e, i] = out["q"][i]
        for i in range(3):
            elbow[s:e, i] = out["elbow"][i]
            target[s:e, i] = out["target"][i]
        psi_out[s:e] = out["psi"]
        clamped[s:e] = out["clamped"]
        inside[s:e] = out["inside"]
    iterations = np.zeros(N, dtype=np.int32)
    error = np.zeros(N)
    converged = np.ones(N, dtype=bool)
    moved = np.zeros(N, dtype=bool)
    if not arm.spherical:
        psi_asked = psi_out
        q, elbow, target, iterations, error, converged, clamped, psi_out = _refine(
            arm, refiner, q, P.reshape(N, 3), psi_out, None if prev is None else np.ascontiguousarray(prev.T)
        )
        inside = _within(arm, q)
        moved = converged & ~clamped & (np.abs(_wrap_angle(psi_out - psi_asked)) > SWIVEL_TOL)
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
        swivel=psi_out.reshape(shape),
        reached=~clamped.reshape(shape),
        within_limits=inside.reshape(shape),
        status=status.reshape(shape),
        iterations=iterations.reshape(shape),
        error=error.reshape(shape),
    )


def _refine(
    arm: Arm, refiner: Any, q: np.ndarray, P: np.ndarray, psi: np.ndarray, previous: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Refine an offset arm towards the unclamped targets.

    The closed form's clamp is not used: it is the idealised arm's reach. A target the real arm cannot
    reach leaves the wrist where no joint motion brings it closer; that is reported as clamped, any
    other failure as not converged.

    Returns:
        ``q, elbow, wrist, iterations, error, converged, clamped, swivel`` (the swivel reached).
    """
    r: Refiner = _DEFAULT_REFINER if refiner is None else refiner
    if previous is not None:
        # tracking: the previous solution is the best seed (a frame away); the closed form might sit
        # in another basin of the offset arm and make the joints jump
        q, elbow, wrist, iterations, error, converged = r.refine(arm, previous.copy(), P, psi)
    else:
        q, elbow, wrist, iterations, error, converged = _refine_from(arm, r, q, P, psi, psi_goal=psi)
    _wrap(arm, q)
    # near the reach limit an offset shoulder cannot hold every swivel, and a seed may lie in the wrong
    # basin (unreached, or outside the limits where a solution inside exists): restart those from
    # closed-form seeds spread around the elbow circle, sliding back towards the requested swivel
    for k, shift in enumerate(np.linspace(0.0, 2.0 * np.pi, RESTARTS, endpoint=False)[1:]):
        inside = _within(arm, q)
        # when tracking (previous given) continuity wins over a branch change into the limits
        bad = np.flatnonzero(~converged if previous is not None else ~converged | ~inside)
        if bad.size == 0:
            break
        Pb = P[bad]
        if k % 2 == 0:
            out0 = solve_kernel(np, arm.constants, (Pb[:, 0], Pb[:, 1], Pb[:, 2]), psi[bad] + shift, None, False)
            seed = np.stack(out0["q"], axis=1)
        else:  # every other round a posture inside the limits, the same for every sample (so a
            # sample's result does not depend on the batch it came in), to leave a stubborn basin
            u = np.random.default_rng(k).uniform(size=4)
            seed = np.broadcast_to(arm.lower + u * (arm.upper - arm.lower), (bad.size, 4)).copy()
        out = _refine_from(arm, r, seed, Pb, psi[bad] + shift, psi_goal=psi[bad])
        _wrap(arm, out[0])
        better = out[5] & (~converged[bad] | (_within(arm, out[0]) & ~inside[bad]))
        idx = bad[better]
        q[idx], elbow[idx], wrist[idx] = out[0][better], out[1][better], out[2][better]
        iterations[idx] += out[3][better]
        error[idx], converged[idx] = out[4][better], True
    bad = np.flatnonzero(~converged)
    clamped = np.zeros(len(q), dtype=bool)
    if bad.size:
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
    S, e1, e2 = _swivel_frame(arm, wrist)
    rel = elbow - S
    swivel = np.arctan2(np.einsum("ij,ij->i", rel, e2), np.einsum("ij,ij->i", rel, e1))
    return q, elbow, wrist, iterations, error, converged | clamped, clamped, swivel


def _wrap_angle(a: Any) -> Any:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _wrap(arm: Arm, q: np.ndarray) -> None:
    """Shift joint values by 2 pi into their limits where that is possible (in place; the wrist stays)."""
    g = arm.geometry
    for i in range(4):
        q[:, i], _ = wrap_to_limits(np, q[:, i], g.lower[i], g.upper[i])


def _refine_from(
    arm: Arm, r: Refiner, q: np.ndarray, P: np.ndarray, psi: np.ndarray, psi_goal: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Offset fixed point, then the refiner towards the swivel the fixed point reached (or ``psi_goal``)."""
    q = _offset_fixed_point(arm, q, P, psi)
    if psi_goal is None:
        _, E, _, _ = screw_forward(arm.geometry, q)
        S, e1, e2 = _swivel_frame(arm, P)
        rel = E - S
        psi_goal = np.arctan2(np.einsum("ij,ij->i", rel, e2), np.einsum("ij,ij->i", rel, e1))
    return r.refine(arm, q, P, psi_goal)


def _offset_fixed_point(arm: Arm, q: np.ndarray, P: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Move the closed form's targets by the offset error so the real arm lands near the real target.

    The real wrist differs from the idealised one by ``delta(q) = FK_real(q) - FK_ideal(q)``; solving
    the closed form for ``P - delta(q)`` again and again converges to joint values whose real wrist is
    at ``P`` (exactly, for an offset first axis as on talos, where ``delta`` depends on ``q1`` only).
    A few rounds bring the seed within millimetres, and the targets' reach is judged on the real arm.
    """
    K = arm.constants
    ideal = arm.geometry.idealised()
    for _ in range(FIXED_POINT_ROUNDS):
        W_real, _, _, _ = screw_forward(arm.geometry, q)
        W_ideal, _, _, _ = screw_forward(ideal, q)
        Pk = P - (W_real - W_ideal)
        ref = (q[:, 0], q[:, 1], q[:, 2], q[:, 3])
        out = solve_kernel(np, K, (Pk[:, 0], Pk[:, 1], Pk[:, 2]), psi, ref, True)
        q = np.stack(out["q"], axis=1)
    return q


def _within(arm: Arm, q: np.ndarray) -> np.ndarray:
    result: np.ndarray = np.all((q >= arm.lower - 1e-9) & (q <= arm.upper + 1e-9), axis=-1)
    return result


def _scalar_ok(swivel: Any, previous: Any) -> bool:
    if swivel is not None and np.ndim(swivel) != 0:
        return False
    return previous is None or np.shape(previous) == (4,)


def _solve_one(arm: Arm, P: np.ndarray, swivel: Any, previous: Any, refiner: Any) -> ArmSolution:
    """One target through the kernel on Python floats (no numpy call overhead)."""
    psi = None
    if swivel is not None:
        psi = float(swivel)
        if not np.isfinite(psi):
            raise InvalidInputError("swivel is NaN or infinite")
    ref = None
    if previous is not None:
        pv = _broadcast("previous", previous, (), (4,))
        ref = (float(pv[0]), float(pv[1]), float(pv[2]), float(pv[3]))
    x, y, z = P.tolist()
    if ref is not None and psi is None and not arm.spherical:
        _, E_prev, _, _ = screw_forward(arm.geometry, np.array([ref]))
        psi = float(swivel_about(arm, E_prev, P[None])[0])
    out = solve_kernel(ScalarMath, arm.constants, (x, y, z), psi, ref, ref is not None)
    q = np.array(out["q"])
    elbow = np.array(out["elbow"])
    target = np.array(out["target"])
    clamped = bool(out["clamped"])
    inside = bool(out["inside"])
    iterations = 0
    error = 0.0
    converged = True
    if not arm.spherical:
        qr, er, tr, it, err, conv, cl, sw = _refine(
            arm, refiner, q[None], P[None], np.array([out["psi"]]), None if ref is None else np.array([ref])
        )
        moved = bool(conv[0] and not cl[0] and abs(_wrap_angle(sw[0] - out["psi"])) > SWIVEL_TOL)
        out["psi"] = float(sw[0])
        q, elbow, target, iterations, error = qr[0], er[0], tr[0], int(it[0]), float(err[0])
        converged, clamped = bool(conv[0]), bool(cl[0])
        inside = bool(_within(arm, q))
    status = (Status.CLAMPED if clamped else 0) | (0 if inside else Status.OUTSIDE_LIMITS)
    status |= 0 if converged else Status.NOT_CONVERGED
    status |= Status.SWIVEL_MOVED if not arm.spherical and moved else 0
    return ArmSolution(
        q=q,
        elbow=elbow,
        wrist=target,
        swivel=np.array(out["psi"]),
        reached=np.array(not clamped),
        within_limits=np.array(inside),
        status=np.array(status, dtype=np.uint8),
        iterations=np.array(iterations, dtype=np.int32),
        error=np.array(error),
    )
