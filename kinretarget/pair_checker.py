"""A coal check over a list of geometry pairs: one Pinocchio ``GeometryModel``/``GeometryData`` per list.

:class:`kinretarget.collision.SelfCollision` holds one :class:`PairChecker` per arm side and one over every
arm's pairs; :class:`LateChecker` defers the exact-mesh pairs, with the distance tables of
:mod:`kinretarget.clearance`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from kinretarget.clearance import PairTable

__all__ = [
    "PARALLEL_ROWS",
    "CollisionPair",
    "LateChecker",
    "PairChecker",
    "broadphase_pays",
    "default_threads",
]

#: batches smaller than this are checked on one thread: handing a few rows to a thread pool costs more than
#: checking them (13 configurations of hoap: 0.25 ms on one thread, 7.6 ms on two with the other core busy)
PARALLEL_ROWS = 256


def default_threads() -> int:
    """The threads of a batch check: ``OMP_NUM_THREADS`` when set (a Dask worker of ``retarget-batch`` sets
    1: processes share the cores), else the cores this process may run on; read at each call."""
    value = os.environ.get("OMP_NUM_THREADS", "")
    if value.isdigit() and int(value) > 0:
        return int(value)
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return int(os.cpu_count() or 1)


@dataclass(frozen=True)
class CollisionPair:
    """One checked pair of geometries.

    Attributes:
        link_a: the link (Pinocchio body frame) of the first geometry; it is on an arm.
        link_b: the link of the second geometry.
        geom_a: index of the first geometry in ``robot.collision_model``.
        geom_b: index of the second geometry in ``robot.collision_model``.
    """

    link_a: str
    link_b: str
    geom_a: int
    geom_b: int


def _requests(geom_data: pin.GeometryData, margins: Sequence[float]) -> None:
    for request, margin in zip(geom_data.collisionRequests, margins, strict=True):
        request.security_margin = margin
        # with contacts off, coal's GJK (warm-started from the pair's previous call) occasionally reported
        # a penetrating cylinder-hull pair of the G1 as free; with contacts on (EPA runs only on a hit, so
        # the cost is the same) no such miss was seen in 8000 configurations
        request.enable_contact = True


class PairChecker:
    """One GeometryModel/GeometryData over a list of pairs (its own geometry objects, shared shapes).

    Yes/no checks of meshes and hulls go through Pinocchio's broad phase (an AABB tree, AABBs inflated by
    the margin), which skips the narrow phase of far-apart pairs; capsule pairs are cheap enough to test
    one by one. Every-pair queries (:meth:`colliding`, :meth:`distances`) test each pair.

    ``late`` pairs (exact meshes among hulls: ~100 us each near contact, against ~1 us for a hull pair) are
    tested in the yes/no checks only where the other pairs found nothing: most colliding configurations are
    then decided without them (PR2: 1.5-1.9x fewer microseconds per configuration). Each comes with the
    convex hulls of its two meshes, tested first: where the hulls are apart by the margin, so are the
    meshes (g1's left arm query: 34 -> 23 us per configuration on the CMU clip's frames, its one late pair
    14 -> 5 us).
    """

    def __init__(
        self,
        model: pin.Model,
        pairs: Sequence[tuple[CollisionPair, pin.GeometryObject, pin.GeometryObject]],
        margin: float,
        broadphase: bool,
        pair_margins: Mapping[CollisionPair, float] | None = None,
        late: Collection[CollisionPair] = (),
        hulls: Mapping[int, pin.GeometryObject] | None = None,
    ) -> None:
        """``margin`` [m] for every pair but those of ``pair_margins`` (smaller ones, near at neutral); ``late``:
        the pairs deferred; ``hulls``: by geometry index, the convex hulls that contain the late pairs'
        geometries (a pair without both is tested without them)."""
        hulls = dict(hulls or {})
        self.model = model
        self.data = model.createData()
        self.geom_model = pin.GeometryModel()
        self.pairs: list[CollisionPair] = []
        index: dict[int, int] = {}  # id of a geometry object -> its index in geom_model
        for pair, obj_a, obj_b in pairs:
            ids = []
            for obj in (obj_a, obj_b):
                if id(obj) not in index:
                    index[id(obj)] = int(self.geom_model.addGeometryObject(obj))
                ids.append(index[id(obj)])
            self.geom_model.addCollisionPair(pin.CollisionPair(ids[0], ids[1]))
            self.pairs.append(pair)
        own = pair_margins or {}
        self.margins = [float(own.get(p, margin)) for p in self.pairs]
        self._built = (list(pairs), dict(own), set(late), hulls)  # what :meth:`subset` builds from
        self.geom_data = self._new_geom_data()
        self.margin = margin
        self._manager: pin.BroadPhaseManager_DynamicAABBTreeCollisionManager | None = None
        if broadphase and self.pairs:
            self._manager_data = self.model.createData()
            self._manager_geom_data = self._new_geom_data()
            self._manager = pin.BroadPhaseManager_DynamicAABBTreeCollisionManager(
                self.model, self.geom_model, self._manager_geom_data
            )
        self._pool: pin.BroadPhaseManagerPool_DynamicAABBTreeCollisionManager | None = None
        self._stages: tuple[PairChecker, LateChecker] | None = None
        first = [t for t in pairs if t[0] not in late]
        if first and len(first) < len(pairs):
            last = [t for t in pairs if t[0] in late]
            self._stages = (
                PairChecker(model, first, margin, broadphase, pair_margins),
                LateChecker(model, last, margin, own, hulls),
            )

    def subset(self, keep: Callable[[CollisionPair], bool]) -> PairChecker:
        """The checker of the pairs ``keep`` accepts: the same shapes, margins and late pairs."""
        triples, own, late, hulls = self._built
        mine = [t for t in triples if keep(t[0])]
        return PairChecker(
            self.model, mine, self.margin, broadphase_pays(mine), own, [p for p, *_ in mine if p in late], hulls
        )

    def _new_geom_data(self) -> pin.GeometryData:
        geom_data = self.geom_model.createData()
        _requests(geom_data, self.margins)
        # placements start uninitialised; the broad phase computes bounding boxes from them at once
        pin.updateGeometryPlacements(self.model, self.data, self.geom_model, geom_data, pin.neutral(self.model))
        return geom_data

    def in_collision(self, q: np.ndarray) -> bool:
        if not self.pairs:
            return False
        if self._stages is not None:
            return self._stages[0].in_collision(q) or self._stages[1].in_collision(q)
        if self._manager is not None:
            return bool(pin.computeCollisions(self.model, self._manager_data, self._manager, q, True))
        return bool(pin.computeCollisions(self.model, self.data, self.geom_model, self.geom_data, q, True))

    def in_collision_batch(self, Q: np.ndarray, threads: int) -> np.ndarray:
        if not self.pairs:
            return np.zeros(Q.shape[0], dtype=bool)
        if self._stages is not None:
            hit = self._stages[0].in_collision_batch(Q, threads)
            free = np.flatnonzero(~hit)
            if free.size:
                hit[free] = self._stages[1].in_collision_batch(np.ascontiguousarray(Q[free]), threads)
            return hit
        if self._pool is None or self._pool.size() != threads:
            self._pool = pin.BroadPhaseManagerPool_DynamicAABBTreeCollisionManager(self.model, self.geom_model, threads)
            self._pool.update(self.geom_data)  # the margins
        out = pin.computeCollisionsInParallel(threads, self._pool, np.asfortranarray(Q.T), True, False)
        return np.asarray(out, dtype=bool).reshape(Q.shape[0])

    def colliding(self, q: np.ndarray) -> list[CollisionPair]:
        if not self.pairs:
            return []
        pin.computeCollisions(self.model, self.data, self.geom_model, self.geom_data, q, False)
        return [p for p, r in zip(self.pairs, self.geom_data.collisionResults, strict=True) if r.isCollision()]

    def distances(self, q: np.ndarray) -> np.ndarray:
        if not self.pairs:
            return np.zeros(0)
        pin.computeDistances(self.model, self.data, self.geom_model, self.geom_data, q)
        return np.array([r.min_distance for r in self.geom_data.distanceResults])


class LateChecker:
    """The exact-mesh pairs of a staged check, one by one, each after its hulls: where the hulls are apart
    (by the pair's margin) the meshes they contain are too, and in batches a pair is also skipped where its
    clearance table (:class:`kinretarget.clearance.PairTable`) proves it free. Same answers as checking the
    meshes alone."""

    def __init__(
        self,
        model: pin.Model,
        pairs: Sequence[tuple[CollisionPair, pin.GeometryObject, pin.GeometryObject]],
        margin: float,
        pair_margins: Mapping[CollisionPair, float],
        hulls: Mapping[int, pin.GeometryObject],
    ) -> None:
        self.pairs = [p for p, _, _ in pairs]
        self._exact = [PairChecker(model, [t], margin, False, pair_margins) for t in pairs]
        self._hulls = [
            PairChecker(model, [(p, hulls[p.geom_a], hulls[p.geom_b])], margin, False, pair_margins)
            if p.geom_a in hulls and p.geom_b in hulls
            else None
            for p, _, _ in pairs
        ]
        self.tables = [PairTable.build(model, a, b, float(pair_margins.get(p, margin))) for p, a, b in pairs]

    def in_collision(self, q: np.ndarray) -> bool:
        # one configuration at a time the tables do not pay: numpy's per-call overhead (~30 us) and the nodes
        # a scattered sequence fills cost more than the exact checks they spare (iCub: 622 against 115 us)
        for hull, exact in zip(self._hulls, self._exact, strict=True):
            if (hull is None or hull.in_collision(q)) and exact.in_collision(q):
                return True
        return False

    def in_collision_batch(self, Q: np.ndarray, threads: int) -> np.ndarray:
        hit = np.zeros(Q.shape[0], dtype=bool)
        for table, hull, exact in zip(self.tables, self._hulls, self._exact, strict=True):
            rows = np.flatnonzero(~hit)
            if table is not None and rows.size:
                rows = rows[~table.certified_free(Q[rows])]
            if hull is not None and rows.size:
                rows = rows[hull.in_collision_batch(np.ascontiguousarray(Q[rows]), threads)]
            if rows.size:
                hit[rows] = exact.in_collision_batch(np.ascontiguousarray(Q[rows]), threads)
        return hit


def broadphase_pays(pairs: Sequence[tuple[CollisionPair, pin.GeometryObject, pin.GeometryObject]]) -> bool:
    """Whether Pinocchio's broad phase is expected to beat testing every pair (a rough cost model [µs]).

    Either way gives the same answers; measured on the bundled robots, a capsule pair costs about 0.1 µs,
    another primitive pair 0.3 µs, a pair with a mesh or a hull about 1 µs, and the broad phase about
    10 µs plus 1 µs per geometry.
    """

    def cost(a: coal.CollisionGeometry, b: coal.CollisionGeometry) -> float:
        heavy = (coal.BVHModelBase, coal.ConvexBase)
        if isinstance(a, heavy) or isinstance(b, heavy):
            return 1.0
        cheap = (coal.Capsule, coal.Sphere)
        return 0.1 if isinstance(a, cheap) and isinstance(b, cheap) else 0.3

    plain = sum(cost(oa.geometry, ob.geometry) for _, oa, ob in pairs)
    n_geometries = len({id(o) for _, oa, ob in pairs for o in (oa, ob)})
    return 10.0 + 1.0 * n_geometries < plain
