"""Clearance tables: exact mesh checks skipped where a tabled distance proves a pair free.

An exact-mesh pair costs ~100 µs per collision check near contact, against ~1 µs for a hull pair (PR2's
left arm: its 4 such pairs take 357 of the 456 µs a free configuration costs). When the relative pose of
a pair's two links depends on at most two one-dof joints (the joints on the kinematic path between them),
so does its distance. A :class:`PairTable` keeps that distance at the nodes of a regular grid over those
joints, each computed on first use (coal's exact distance), and certifies a configuration free where

    d(node) - sum_j R_j |q_j - node_j| > margin + _EPS,

``node`` the nearest node and ``R_j`` [m/rad, or m/m for a prismatic joint] a bound on how far a point of
one link moves relative to the other per unit of joint ``j``: the largest distance of the link's points
from the joint's axis (exact where the link is rigidly attached to the joint's frame, else a chain of
fixed joint offsets plus the link's radius), the smaller of the two links' bounds. A rotation by ``δ``
moves a point at ``r`` from the axis by ``2 r sin(δ/2) <= r |δ|``, so the bound holds at any value of the
joints. Configurations it cannot certify go to the exact check: the answers are the exact check's.
The checkers use the tables in batch checks (``in_collision_batch``), where numpy's per-call cost is shared.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

__all__ = ["PairTable", "object_points", "shape_points"]

_EPS = 1e-5  # [m] a certified pair is at least this far beyond its margin (coal's own tolerances)
_SLACK = 2e-3  # [m] at most this displacement per joint between a configuration and its node
_MAX_STEP = 0.2  # [rad] or [m]: the coarsest node spacing
_MAX_NODES = 8192  # per table; the steps grow together until the grid fits
_MAX_JOINTS = 2
_LEVELS = 4  # tables per pair, each with twice the finer one's steps: coarse where the pair is far apart
_RIM_POINTS = 32  # points on each rim circle of a cylinder or cone


def shape_points(geometry: coal.CollisionGeometry) -> np.ndarray | None:
    """Points whose convex hull contains ``geometry``, in its own frame ``(n, 3)`` [m].

    Mesh and convex vertices; box corners; for a cylinder or cone, polygons circumscribing its rim
    circles; for an ellipsoid, its bounding box corners. ``None`` for shapes without a finite point set
    (sphere, capsule, half-space, ...).
    """
    if isinstance(geometry, coal.BVHModelBase):
        return np.asarray(geometry.vertices(), dtype=float).reshape(-1, 3)
    if isinstance(geometry, coal.ConvexBase):
        return np.asarray(geometry.points(), dtype=float).reshape(-1, 3)
    if isinstance(geometry, (coal.Box, coal.Ellipsoid)):
        h = np.asarray(geometry.halfSide if isinstance(geometry, coal.Box) else geometry.radii, dtype=float)
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        return signs * h
    if isinstance(geometry, (coal.Cylinder, coal.Cone)):
        a = 2.0 * np.pi * np.arange(_RIM_POINTS) / _RIM_POINTS
        r = geometry.radius / np.cos(np.pi / _RIM_POINTS)  # the polygon circumscribes the circle
        rim = np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], axis=1)
        h = geometry.halfLength
        bottom, top = rim + np.array([0.0, 0.0, -h]), rim + np.array([0.0, 0.0, h])
        return np.concatenate([bottom, top] if isinstance(geometry, coal.Cylinder) else [bottom, [[0.0, 0.0, h]]])
    return None


@dataclass(frozen=True)
class _Axis:
    """One joint of a table: where its value is in ``q``, and the table's nodes along it."""

    idx_q: int
    continuous: bool  # two values in q (cos, sin): the angle is atan2(sin, cos)
    periodic: bool  # the nodes cover one turn and wrap
    lower: float  # first node [rad] or [m]
    step: float  # node spacing [rad] or [m]
    n: int  # nodes
    rate: float  # R_j: largest displacement of a link point relative to the other link [m per unit]


def object_points(obj: pin.GeometryObject) -> tuple[np.ndarray, float] | None:
    """Points of ``obj`` in its parent joint's frame ``(n, 3)`` [m] and a pad [m]: every point of the shape
    is within the pad of the points' hull. ``None`` for shapes without either (a half-space, ...)."""
    pad = 0.0
    local = shape_points(obj.geometry)
    if local is None:
        if not isinstance(obj.geometry, (coal.Sphere, coal.Capsule)):
            return None
        half = float(getattr(obj.geometry, "halfLength", 0.0))
        local, pad = np.array([[0.0, 0.0, -half], [0.0, 0.0, half]]), float(obj.geometry.radius)
    pts = np.asarray(local, dtype=float) @ np.asarray(obj.placement.rotation).T + np.asarray(obj.placement.translation)
    return pts, pad


def _from_line(points: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> float:
    """Largest distance [m] of ``points (n, 3)`` from the line through ``origin`` along unit ``direction``."""
    rel = points - origin
    perp = rel - np.outer(rel @ direction, direction)
    return float(np.sqrt((perp * perp).sum(axis=1).max()))


def _chain(model: pin.Model, j: int, k: int) -> float:
    """Upper bound [m] of the distance between the origins of joints ``j`` and ``k`` at any configuration:
    the lengths of the fixed joint offsets on the tree path between them."""
    sj, sk = list(model.supports[j]), list(model.supports[k])
    common = 0
    while common < min(len(sj), len(sk)) and sj[common] == sk[common]:
        common += 1
    path = sj[common:] + sk[common:]
    return float(sum(np.linalg.norm(model.jointPlacements[i].translation) for i in path))


def _rate(model: pin.Model, j: int, axis: np.ndarray, body: int, shape: tuple[np.ndarray, float]) -> float:
    """How far a point of the link on joint ``body`` can be from joint ``j``'s axis [m] (``axis`` in ``j``'s frame)."""
    points, pad = shape
    if body == j:
        return _from_line(points, np.zeros(3), axis) + pad
    if int(model.parents[j]) == body:  # j's frame is fixed in the link's
        placement = model.jointPlacements[j]
        return _from_line(points, np.asarray(placement.translation), np.asarray(placement.rotation) @ axis) + pad
    return _chain(model, j, body) + float(np.sqrt((points * points).sum(axis=1).max())) + pad


def _joint(
    model: pin.Model, j: int, shapes: dict[int, tuple[np.ndarray, float]]
) -> tuple[int, bool, bool, float, float, float] | None:
    """``(idx_q, continuous, periodic, lower, upper, rate)`` of joint ``j``, or ``None`` if not a 1-dof joint
    that rotates about or slides along an axis."""
    jm = model.joints[j]
    if jm.nv != 1 or jm.nq not in (1, 2):
        return None
    jd = jm.createData()
    q0 = np.zeros(jm.nq)
    q0[0] = 1.0 if jm.nq == 2 else 0.0
    jm.calc(jd, q0)
    S = np.asarray(jd.S, dtype=float).ravel()
    linear, angular = S[:3], S[3:]
    i = int(jm.idx_q)
    lo, hi = float(model.lowerPositionLimit[i]), float(model.upperPositionLimit[i])
    bounded = jm.nq == 1 and math.isfinite(lo) and math.isfinite(hi) and hi >= lo
    if np.linalg.norm(angular) < 1e-12 and np.linalg.norm(linear) > 0.0:
        return (i, False, False, lo, hi, float(np.linalg.norm(linear))) if bounded else None
    if np.linalg.norm(linear) > 1e-12 or abs(np.linalg.norm(angular) - 1.0) > 1e-9:
        return None
    rate = min(_rate(model, j, angular, body, shape) for body, shape in shapes.items())
    periodic = not bounded or hi - lo >= 2.0 * math.pi
    return i, jm.nq == 2, periodic, lo, hi, rate


def _grid(joints: Sequence[tuple[int, bool, bool, float, float, float]], steps: Sequence[float]) -> list[_Axis]:
    """The nodes along each joint at (at most) ``steps`` [rad] or [m]."""
    axes = []
    for (i, continuous, periodic, lo, hi, rate), step in zip(joints, steps, strict=True):
        if periodic:
            n = max(1, math.ceil(2.0 * math.pi / step))
            axes.append(_Axis(i, continuous, True, -math.pi, 2.0 * math.pi / n, n, rate))
        elif hi - lo <= 0.0:  # a joint locked by its limits: one node
            axes.append(_Axis(i, continuous, False, lo, 1.0, 1, rate))
        else:
            n = max(1, math.ceil((hi - lo) / step)) + 1
            axes.append(_Axis(i, continuous, False, lo, (hi - lo) / (n - 1), n, rate))
    return axes


def _levels(joints: Sequence[tuple[int, bool, bool, float, float, float]]) -> list[list[_Axis]]:
    """The tables' nodes, coarsest first: the finest moves a point at most ``_SLACK`` per joint (coarsened
    until ``_MAX_NODES`` fit), each coarser one has twice its steps."""
    steps = [min(_MAX_STEP, 2.0 * _SLACK / max(rate, 1e-12)) for *_, rate in joints]
    finest = _grid(joints, steps)
    while (total := math.prod(a.n for a in finest)) > _MAX_NODES:
        steps = [s * (total / _MAX_NODES) ** (1.0 / len(steps)) * 1.01 for s in steps]
        finest = _grid(joints, steps)
    levels = [finest]
    for _ in range(_LEVELS - 1):
        steps = [2.0 * s for s in steps]
        levels.insert(0, _grid(joints, steps))
    return levels


class _Level:
    """One table: the distance at each node, computed on first use."""

    def __init__(self, axes: list[_Axis]) -> None:
        self.axes = axes
        self.distance = np.full(math.prod(a.n for a in axes), np.nan)  # [m], NaN: not yet computed

    def nodes(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest node of each row of ``Q (N, nq)`` and the bound on how far the pair moves from it [m]."""
        flat = np.zeros(Q.shape[0], dtype=np.int64)
        bound = np.zeros(Q.shape[0])
        for a in self.axes:
            v = np.arctan2(Q[:, a.idx_q + 1], Q[:, a.idx_q]) if a.continuous else Q[:, a.idx_q]
            k = np.rint((v - a.lower) / a.step)
            if a.periodic:
                delta = np.remainder(v - (a.lower + k * a.step) + math.pi, 2.0 * math.pi) - math.pi
                k = np.remainder(k, a.n)
            else:
                k = np.clip(k, 0, a.n - 1)
                delta = v - (a.lower + k * a.step)
            flat = flat * a.n + k.astype(np.int64)
            bound += a.rate * np.abs(delta)
        return flat, bound

    def configuration(self, flat: int, q: np.ndarray) -> None:
        """Write the joint values of node ``flat`` into ``q (nq,)``."""
        rest = flat
        for a in reversed(self.axes):
            rest, k = divmod(rest, a.n)
            v = a.lower + k * a.step
            if a.continuous:
                q[a.idx_q], q[a.idx_q + 1] = math.cos(v), math.sin(v)
            else:
                q[a.idx_q] = v


class PairTable:
    """The lazily filled distance table of one pair of geometry objects (see the module docstring).

    Build it with :meth:`build`. Not thread-safe (it keeps Pinocchio data), like the checkers that own it.

    Attributes:
        margin: the pair's security distance [m].
        axes: the joints the pair's distance depends on, with the table's nodes.
        computed: nodes whose distance was computed so far.
    """

    def __init__(
        self,
        model: pin.Model,
        obj_a: pin.GeometryObject,
        obj_b: pin.GeometryObject,
        margin: float,
        levels: list[list[_Axis]],
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.geom_model = pin.GeometryModel()
        self.geom_model.addGeometryObject(obj_a)
        self.geom_model.addGeometryObject(obj_b)
        self.geom_model.addCollisionPair(pin.CollisionPair(0, 1))
        self.geom_data = self.geom_model.createData()
        self.margin = float(margin)
        self.levels = [_Level(axes) for axes in levels]
        self.axes = levels[-1]
        self.computed = 0
        self._q = pin.neutral(model)

    @classmethod
    def build(
        cls, model: pin.Model, obj_a: pin.GeometryObject, obj_b: pin.GeometryObject, margin: float
    ) -> PairTable | None:
        """The table of the pair ``(obj_a, obj_b)`` checked with security ``margin`` [m].

        Returns:
            ``None`` where the pair cannot be tabled: more than two joints (or none) on the path between its
            links, a joint that neither rotates about nor slides along one axis (or slides without limits),
            a shape without points.
        """
        ja, jb = int(obj_a.parentJoint), int(obj_b.parentJoint)
        path = sorted((set(model.supports[ja]) ^ set(model.supports[jb])) - {0})
        if not path or len(path) > _MAX_JOINTS:
            return None
        shape_a, shape_b = object_points(obj_a), object_points(obj_b)
        if shape_a is None or shape_b is None:
            return None
        shapes = {ja: shape_a, jb: shape_b}
        joints = [_joint(model, j, shapes) for j in path]
        if any(j is None for j in joints):
            return None
        return cls(model, obj_a, obj_b, margin, _levels([j for j in joints if j is not None]))

    def _fill(self, level: _Level, nodes: np.ndarray) -> None:
        """Compute the distance at each flat node index of ``nodes`` (distinct, not yet computed)."""
        q = self._q.copy()
        for flat in nodes.tolist():
            level.configuration(int(flat), q)
            pin.updateGeometryPlacements(self.model, self.data, self.geom_model, self.geom_data, q)
            level.distance[flat] = float(pin.computeDistance(self.geom_model, self.geom_data, 0).min_distance)
            self.computed += 1

    def certified_free(self, Q: np.ndarray) -> np.ndarray:
        """Whether each row of ``Q (N, nq)`` is proven free of this pair ``(N,)`` (false: not proven).

        The coarsest table first; only the rows it cannot prove go to the next finer one.
        """
        out = np.zeros(Q.shape[0], dtype=bool)
        rows = np.arange(Q.shape[0])
        for level in self.levels:
            flat, bound = level.nodes(Q[rows])
            d = level.distance[flat]
            missing = np.isnan(d)
            if missing.any():
                self._fill(level, np.unique(flat[missing]))
                d = level.distance[flat]
            proven = d - bound > self.margin + _EPS
            out[rows[proven]] = True
            rows = rows[~proven]
            if not rows.size:
                break
        return out
