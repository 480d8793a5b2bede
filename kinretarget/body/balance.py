"""Static balance: the centre of mass against the support polygon of the feet in stance.

A frame's support polygon is the convex hull, seen from above, of the sole corners of its stance feet
(:class:`~kinretarget.body.feet.Foot`) placed by the frame's configuration: the corners are projected
straight down onto the ground plane (their world x, y). The frame's margin is the signed horizontal
distance [m] of the CoM's ground projection to the polygon's boundary: positive inside (how far the CoM
may move in the worst direction before it leaves), negative outside (how far it is from getting back in).
A frame with no foot in stance has no polygon: its margin is 0.0 and its ``supported`` flag False (the
margin never holds NaN or an infinity).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from kinretarget.body.feet import Foot, robot_feet
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.robots import Robot

__all__ = ["Balance", "balance", "convex_hull_2d", "polygon_margin", "support_polygon"]

#: The order of :attr:`Balance.support_feet`'s columns.
SIDES = ("left", "right")
#: [-] how far a base quaternion's norm may be from 1 before it is refused (within it, it is normalised).
_QUATERNION_SLACK = 1e-3


@dataclass(frozen=True, eq=False)
class Balance:
    """The static balance of a motion, frame by frame (:func:`balance`).

    Attributes:
        p_world_com: ``(T, 3)`` centre of mass in the world [m].
        margin: ``(T,)`` signed horizontal distance [m] of the CoM's ground projection to the support
            polygon's boundary: > 0 inside, < 0 outside; 0.0 in a frame without support (see ``supported``).
        supported: ``(T,)`` bool, at least one foot in stance.
        support_feet: ``(T, 2)`` bool, the left and right foot in stance (columns in :data:`SIDES` order).
        p_world_soles: side -> ``(T, k, 3)`` the foot's sole corners in the world [m], every frame (in stance
            or not); :meth:`polygon` makes a frame's support polygon of them.
        robot: the robot's name.
    """

    p_world_com: np.ndarray
    margin: np.ndarray
    supported: np.ndarray
    support_feet: np.ndarray
    p_world_soles: Mapping[str, np.ndarray] = field(default_factory=dict)
    robot: str = ""

    @property
    def n_frames(self) -> int:
        """The number of frames ``T``."""
        return int(self.margin.shape[0])

    def polygon(self, t: int) -> np.ndarray:
        """The support polygon ``(k, 2)`` of frame ``t`` in the world [m], counter-clockwise; ``(0, 2)``
        without support.

        Raises:
            InvalidInputError: ``t`` is not a frame index.
        """
        if not -self.n_frames <= t < self.n_frames:
            raise InvalidInputError(f"frame {t} is out of range; the balance has {self.n_frames} frames")
        sides = [s for s, on in zip(SIDES, self.support_feet[t], strict=True) if on and s in self.p_world_soles]
        if not sides:
            return np.zeros((0, 2))
        return convex_hull_2d(np.concatenate([self.p_world_soles[s][t, :, :2] for s in sides]))

    def summary(self) -> dict[str, float]:
        """The balance in numbers.

        Returns:
            ``frames``: T; ``supported``: the share of frames with a foot in stance; ``inside``: the share of
            the supported frames whose CoM is inside the polygon (margin > 0); ``min_margin``,
            ``median_margin``: over the supported frames [m]. The last three are 0.0 when no frame is
            supported.
        """
        m = self.margin[self.supported]
        return {
            "frames": float(self.n_frames),
            "supported": float(self.supported.mean()) if self.n_frames else 0.0,
            "inside": float((m > 0.0).mean()) if m.size else 0.0,
            "min_margin": float(m.min()) if m.size else 0.0,
            "median_margin": float(np.median(m)) if m.size else 0.0,
        }


def convex_hull_2d(points: np.ndarray) -> np.ndarray:
    """The convex hull ``(k, 2)`` of 2-D points ``(n, 2)``, counter-clockwise, without collinear vertices.

    Degenerate inputs give degenerate hulls: no point ``(0, 2)``, one distinct point ``(1, 2)``, collinear
    points their two ends. (Andrew's monotone chain: faster than Qhull on the few corners of two soles.)
    """
    P = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(P) == 0:
        return np.zeros((0, 2))
    pts = [tuple(p) for p in np.unique(P, axis=0).tolist()]  # sorted by x, then y; repeats dropped

    def chain(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for x, y in seq:
            while len(out) >= 2:
                (x0, y0), (x1, y1) = out[-2], out[-1]
                if (x1 - x0) * (y - y0) - (y1 - y0) * (x - x0) > 0.0:
                    break
                out.pop()
            out.append((x, y))
        return out

    lower, upper = chain(pts), chain(pts[::-1])
    hull = lower[:-1] + upper[:-1]
    if not hull:  # one distinct point
        hull = [pts[0]]
    return np.array(hull, dtype=float).reshape(-1, 2)


def polygon_margin(p_xy: np.ndarray, polygon: np.ndarray) -> float:
    """The signed distance [m] of the point ``p_xy (2,)`` to the boundary of a convex polygon ``(k, 2)``.

    Positive inside, negative outside, 0 on the boundary. The polygon must be convex and counter-clockwise
    (as :func:`convex_hull_2d` and :func:`support_polygon` give it); one point or a segment (``k`` = 1, 2)
    has no inside: the margin is minus the distance to it.

    Raises:
        InvalidInputError: the point is not ``(2,)``, the polygon not ``(k, 2)`` with ``k >= 1``, a value is
            not finite, or the polygon runs clockwise.
    """
    p = np.asarray(p_xy, dtype=float)
    V = np.asarray(polygon, dtype=float)
    if p.shape != (2,) or not np.isfinite(p).all():
        raise InvalidInputError(f"p_xy must be a finite (2,) point [m]; got shape {p.shape}")
    if V.ndim != 2 or V.shape[1] != 2 or len(V) == 0 or not np.isfinite(V).all():
        raise InvalidInputError(f"polygon must be a finite (k, 2) array with k >= 1 [m]; got shape {V.shape}")
    if float(_signed_areas(V)) < -1e-12:
        raise InvalidInputError("polygon runs clockwise; give its corners counter-clockwise (convex_hull_2d does)")
    return _margin(p, V)


def _margin(p: np.ndarray, V: np.ndarray) -> float:
    """:func:`polygon_margin` without the checks."""
    E = np.roll(V, -1, axis=0) - V
    rel = p - V
    L2 = (E * E).sum(axis=1)
    s = np.clip(np.divide((rel * E).sum(axis=1), L2, out=np.zeros_like(L2), where=L2 > 0.0), 0.0, 1.0)
    distance = float(np.sqrt(((rel - s[:, None] * E) ** 2).sum(axis=1).min()))
    inside = len(V) >= 3 and bool((E[:, 0] * rel[:, 1] - E[:, 1] * rel[:, 0] >= 0.0).all())
    return distance if inside else -distance


#: [m] how far a corner may lie on the wrong side of a line and still count as on it (rounding errors).
_ON_LINE = 1e-9


def _segments(rel: np.ndarray, E: np.ndarray) -> np.ndarray:
    """Distances ``(...)`` from a point to segments that start ``rel (..., 2)`` before it and run ``E (..., 2)``."""
    L2 = (E * E).sum(axis=-1)
    s = np.clip(np.divide((rel * E).sum(axis=-1), L2, out=np.zeros_like(L2), where=L2 > 0.0), 0.0, 1.0)
    return np.sqrt(((rel - s[..., None] * E) ** 2).sum(axis=-1))


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _hull_margins(p: np.ndarray, corners: list[np.ndarray]) -> np.ndarray:
    """The margins ``(N,)`` of points ``(N, 2)`` in the convex hull of one or two convex counter-clockwise
    polygons ``corners[i] (N, k_i, 2)`` per frame, without building the hulls.

    The hull of two convex polygons A, B has edges of A, edges of B and two bridges from a corner of one to a
    corner of the other. An edge of A is a hull edge when B's corners are on its left; a bridge a_i -> b_j
    when the neighbours of a_i and b_j are (convexity makes the rest follow); each within :data:`_ON_LINE`.
    The margin is the distance to the nearest hull edge, positive when the point is on the left of all.
    NaN marks a frame where no edge qualifies (or more than two polygons): the caller builds that hull.
    """
    A = corners[0] - p[:, None, :]  # the point at the origin: fewer rounding errors
    E_A = np.roll(A, -1, axis=1) - A
    if len(corners) == 1:
        inside = (_cross(E_A, -A) >= 0.0).all(axis=1)
        distance = _segments(-A, E_A).min(axis=1)
        return np.where(inside, distance, -distance)
    if len(corners) > 2:
        return np.full(len(p), np.nan)
    B = corners[1] - p[:, None, :]
    E_B = np.roll(B, -1, axis=1) - B
    d: list[np.ndarray] = []  # (N, m) distances to candidate edges
    left: list[np.ndarray] = []  # (N, m) the point is on the candidate's left
    valid: list[np.ndarray] = []  # (N, m) the candidate is a hull edge
    for P, E, Q in ((A, E_A, B), (B, E_B, A)):
        side = _cross(E[:, :, None, :], Q[:, None, :, :] - P[:, :, None, :])  # (N, k, k_other)
        L = np.sqrt((E * E).sum(axis=-1))
        valid.append((L > 1e-12) & (side >= -_ON_LINE * L[..., None]).all(axis=2))
        d.append(_segments(-P, E))
        left.append(_cross(E, -P) >= 0.0)
    a, b = A[:, :, None, :], B[:, None, :, :]  # bridges a_i -> b_j (N, kA, kB, 2); b_j -> a_i runs backwards
    E = b - a
    L = np.sqrt((E * E).sum(axis=-1))
    near = [np.roll(A, 1, axis=1)[:, :, None], np.roll(A, -1, axis=1)[:, :, None]]
    near += [np.roll(B, 1, axis=1)[:, None], np.roll(B, -1, axis=1)[:, None]]
    sides = np.stack([_cross(E, n - a) for n in near])
    n = len(p)
    forward = (L > 1e-12) & (sides >= -_ON_LINE * L).all(axis=0)
    backward = (L > 1e-12) & (sides <= _ON_LINE * L).all(axis=0)
    bridge_d = _segments(-a, E).reshape(n, -1)
    towards = _cross(E, -a).reshape(n, -1)
    d += [bridge_d, bridge_d]
    left += [towards >= 0.0, towards <= 0.0]
    valid += [forward.reshape(n, -1), backward.reshape(n, -1)]
    D, IN, OK = (np.concatenate(x, axis=1) for x in (d, left, valid))
    distance = np.where(OK, D, np.inf).min(axis=1)
    inside = (IN | ~OK).all(axis=1)
    return np.where(OK.any(axis=1), np.where(inside, distance, -distance), np.nan)


def _frame_margins(p: np.ndarray, soles: list[np.ndarray], table: np.ndarray) -> np.ndarray:
    """The margins ``(T,)`` of CoM projections ``p (T, 2)`` given every foot's world sole corners ``(T, k, 2)``
    and the stance ``table (T, n_feet)``; 0.0 without support."""
    margin = np.zeros(len(p))
    # a sole seen from below or edge-on (the foot turned over) is not counter-clockwise from above
    facing_down = np.column_stack([_signed_areas(c) > 1e-12 for c in soles])
    for pattern in {tuple(row) for row in table.tolist()}:
        if not any(pattern):
            continue
        frames = np.flatnonzero((table == pattern).all(axis=1))
        stance = np.flatnonzero(pattern)
        fast = frames[facing_down[np.ix_(frames, stance)].all(axis=1)]
        margin[fast] = _hull_margins(p[fast], [soles[c][fast] for c in stance])
        for t in np.union1d(np.setdiff1d(frames, fast), fast[np.isnan(margin[fast])]):
            hull = convex_hull_2d(np.concatenate([soles[c][t] for c in stance]))
            margin[t] = _margin(p[t], hull)
    return margin


def _signed_areas(V: np.ndarray) -> np.ndarray:
    """The signed areas ``(T,)`` of polygons ``(T, k, 2)`` (positive counter-clockwise)."""
    x, y = V[..., 0], V[..., 1]
    return 0.5 * (x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y).sum(axis=-1)


def _check_feet(robot: Robot, feet: Mapping[str, Foot] | None) -> Mapping[str, Foot]:
    if feet is None:
        return robot_feet(robot)
    for side, foot in feet.items():
        if not isinstance(foot, Foot):
            raise InvalidInputError(f"feet[{side!r}] must be a Foot (robot_feet(robot) gives them); got {foot!r}")
        if not 0 <= foot.frame_id < robot.model.nframes or robot.model.frames[foot.frame_id].name != foot.frame:
            raise InvalidInputError(
                f"feet[{side!r}] has frame id {foot.frame_id} ({foot.frame!r}), which is not a frame of that name on "
                f"robot {robot.name!r}; pass the feet of this robot (robot_feet(robot))"
            )
    return feet


def _check_sides(stance: Mapping[str, object], feet: Mapping[str, Foot], robot: Robot) -> None:
    for side in stance:
        if side not in feet:
            raise UnknownNameError(
                "foot side", str(side), feet, hint=f"robot {robot.name!r}; stance maps them to bools"
            )


def _check_q(robot: Robot, Q: np.ndarray, name: str) -> np.ndarray:
    """``Q`` as a float ``(T, nq)`` array with unit base quaternions (normalised within the slack)."""
    nq = robot.model.nq
    Q = np.array(Q, dtype=float)
    if Q.ndim != 2 or Q.shape[1] != nq:
        raise InvalidInputError(
            f"{name} must be (T, {nq}) configurations of {robot.name!r} (the base pose in the first 7 columns); "
            f"got shape {Q.shape}"
        )
    if not np.isfinite(Q).all():
        bad = np.flatnonzero(~np.isfinite(Q).all(axis=1))
        raise InvalidInputError(f"{name} has NaN or infinite values in frames {bad[:10].tolist()}; fill them first")
    if robot.model.joints[1].shortname() == "JointModelFreeFlyer":
        norm = np.linalg.norm(Q[:, 3:7], axis=1)
        bad = np.flatnonzero(np.abs(norm - 1.0) > _QUATERNION_SLACK)
        if bad.size:
            raise InvalidInputError(
                f"{name}[:, 3:7] must be unit base quaternions (x, y, z, w); frames {bad[:10].tolist()} have norms "
                f"{np.round(norm[bad[:10]], 4).tolist()}"
            )
        Q[:, 3:7] /= norm[:, None]
    return Q


def support_polygon(robot: Robot, q: np.ndarray, feet: Mapping[str, Foot], stance: Mapping[str, bool]) -> np.ndarray:
    """The support polygon ``(k, 2)`` [m] of one configuration: the convex hull of the stance feet's sole
    corners in the world, seen from above, counter-clockwise; ``(0, 2)`` when no foot is in stance.

    Args:
        robot: the robot.
        q: ``(nq,)`` its configuration, the floating base pose in ``q[:7]``.
        feet: its feet (:func:`~kinretarget.body.feet.robot_feet`).
        stance: side -> whether that foot is in stance (a side left out is not).

    Raises:
        InvalidInputError: ``q`` is not ``(nq,)`` and finite with a unit base quaternion.
        UnknownNameError: ``stance`` names a side ``feet`` lacks.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (robot.model.nq,):
        raise InvalidInputError(
            f"q must be one ({robot.model.nq},) configuration of {robot.name!r}; got shape {q.shape}"
        )
    q = _check_q(robot, q[None, :], "q")[0]
    feet = _check_feet(robot, feet)
    _check_sides(stance, feet, robot)
    pin.framesForwardKinematics(robot.model, robot.data, q)
    corners = [feet[s].p_world_sole(robot.data.oMf[feet[s].frame_id])[:, :2] for s, on in stance.items() if bool(on)]
    return convex_hull_2d(np.concatenate(corners)) if corners else np.zeros((0, 2))


def _stance_table(stance: Mapping[str, np.ndarray], feet: Mapping[str, Foot], robot: Robot, T: int) -> np.ndarray:
    """The stance flags ``(T, len(feet))`` bool, columns in the order of ``feet``."""
    _check_sides(stance, feet, robot)
    table = np.zeros((T, len(feet)), dtype=bool)
    for c, side in enumerate(feet):
        if side not in stance:
            continue
        a = np.asarray(stance[side])
        if a.shape != (T,):
            raise InvalidInputError(f"stance[{side!r}] must be ({T},), one flag per frame of Q; got shape {a.shape}")
        if a.dtype != bool and not (np.issubdtype(a.dtype, np.number) and np.isin(a, (0, 1)).all()):
            raise InvalidInputError(f"stance[{side!r}] must hold booleans (or 0 / 1); got dtype {a.dtype}")
        table[:, c] = a.astype(bool)
    return table


def balance(
    robot: Robot, Q: np.ndarray, stance: Mapping[str, np.ndarray], feet: Mapping[str, Foot] | None = None
) -> Balance:
    """The static balance of a motion: per frame, the CoM, its margin in the support polygon, the support.

    Args:
        robot: the robot (its ``data`` is the scratch space).
        Q: ``(T, nq)`` full configurations, the floating base pose in ``Q[:, :7]`` (position [m], quaternion
            x, y, z, w).
        stance: ``"left"`` / ``"right"`` -> ``(T,)`` bool, the foot in stance (a side left out never is).
        feet: the robot's feet (default: :func:`~kinretarget.body.feet.robot_feet`).

    Returns:
        The :class:`Balance`; a frame without a stance foot has margin 0.0 and ``supported`` False.

    Raises:
        InvalidInputError: ``Q`` is not ``(T, nq)`` with ``T >= 1``, finite, with unit base quaternions; a
            stance array is not ``(T,)`` booleans; ``feet`` are not this robot's.
        UnknownNameError: ``stance`` names a side the robot has no foot on.
    """
    Q = _check_q(robot, Q, "Q")
    T = len(Q)
    if T == 0:
        raise InvalidInputError(f"Q has no frame; give at least one ({robot.model.nq},) configuration")
    feet = _check_feet(robot, feet)
    table = _stance_table(stance, feet, robot, T)
    model, data = robot.model, robot.data
    order = list(feet.values())
    com = np.empty((T, 3))
    R = np.empty((len(order), T, 3, 3))
    p = np.empty((len(order), T, 3))
    for t in range(T):
        com[t] = pin.centerOfMass(model, data, Q[t], False)  # runs the forward kinematics as well
        for c, foot in enumerate(order):
            T_world_foot = pin.updateFramePlacement(model, data, foot.frame_id)
            R[c, t], p[c, t] = T_world_foot.rotation, T_world_foot.translation
    sides = list(feet)
    soles = {s: np.einsum("tij,kj->tki", R[c], order[c].p_foot_sole) + p[c, :, None, :] for c, s in enumerate(sides)}
    margin = _frame_margins(com[:, :2], [soles[s][..., :2] for s in sides], table)
    support = np.column_stack([table[:, sides.index(s)] if s in sides else np.zeros(T, bool) for s in SIDES])
    supported: np.ndarray = np.asarray(table.any(axis=1))
    for a in (com, margin, support, supported, *soles.values()):
        a.setflags(write=False)
    return Balance(com, margin, supported, support, soles, robot.name)
