"""Self-collision checking of the arms (003 App. B, "Collision detection").

The seed checks every IK answer for collisions between the model's links (RAPID on triangle meshes)
before the arm is moved, and searches the elbow circle for an alternative when a pose collides. This
module is that check, on Pinocchio and coal.

Pairs. Only the pairs that matter for the arms are checked: every geometry on an arm (on the links moved
by the arm's first shoulder joint) against every geometry of the rest of the body (torso, head, legs,
base, the other arm), and against the links of its own arm that the arm's four joints move it relative
to (the hand against the upper arm, across the elbow; pairs inside the hand or the forearm do not depend
on the arm). Removed: pairs of adjacent links (same joint, or one joint the parent of the other, skipping
joints that carry no geometry, so that a 2-dof elbow or a 3-dof shoulder made of 1-dof joints with
massless links in between still counts as one joint), the SRDF's ``disable_collisions`` pairs, and the
pairs in contact at the neutral posture (permanent contacts of the model; see ``notes``). A pair closer
than the margin at the neutral posture but not touching is kept with a share of its neutral distance (the
spec's ``near_share``, half by default) as its own margin (``pair_margins``), so that the neutral posture
stays free and a larger margin never drops a shoulder-torso pair from the check.

Checkers. One Pinocchio ``GeometryModel``/``GeometryData`` per arm side, so
:meth:`SelfCollision.arm_in_collision` checks only that arm's pairs (the other arm included, at its pose
in ``q``) and stops at the first collision, and one over every arm's pairs for :meth:`~SelfCollision.in_collision`.

Shapes (:class:`Shapes`, chosen once at build time). The exact meshes, their convex hulls (qhull, via
coal's ``buildConvexHull``; ``buildConvexRepresentation`` only wraps the mesh's points as a "convex"
without computing a hull, which misses real mesh collisions on g1, icub, romeo and talos), or one capsule
per geometry containing all its vertices. Hulls contain the meshes and capsules contain the vertices,
so both approximations are conservative: a pair that collides with meshes collides with hulls and with
capsules. A pair whose approximations touch at the neutral posture while its meshes do not is checked
with the next finer shapes (capsule, then hull, then mesh), which keeps the neutral posture free and the
check conservative (``fallback``).

Note: coal detects mesh-mesh collisions by triangle intersection, so a mesh entirely inside another one
without crossing its surface is not a MESH collision (a hull or a capsule does see it).

Example:
    >>> checker = SelfCollision.build(kr.load_robot("talos"), Shapes.CAPSULE)
    >>> checker.arm_in_collision("left", q)        # bool, q (nq,)
    >>> checker.colliding_pairs(q)                 # [("arm_left_5_link", "torso_2_link"), ...]
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import pinocchio as pin

from kinretarget.clearance import shape_points
from kinretarget.errors import InvalidInputError, RobotModelError, UnknownNameError
from kinretarget.pair_checker import PARALLEL_ROWS, CollisionPair, PairChecker, broadphase_pays, default_threads
from kinretarget.pair_policy import nearest_carrying_ancestor, srdf_pairs
from kinretarget.robots import Robot
from kinretarget.shapes import Shapes, convert_objects, finer_or_equal, fit_capsule

__all__ = [
    "PARALLEL_ROWS",
    "CollisionPair",
    "SelfCollision",
    "Shapes",
    "default_threads",
    "fit_capsule",
    "sample_configurations",
    "shape_points",
]

BOTH = "both"  # key of the checker over the pairs of every arm


def sample_configurations(robot: Robot, n: int, seed: int | np.random.Generator | None = 0) -> np.ndarray:
    """Random in-limit configurations ``(n, nq)``: every one-dof joint uniform within its limits.

    The base (free flyer) and joints without finite limits stay at the neutral posture.
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    model = robot.model
    Q = np.tile(robot.q_neutral, (n, 1))
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq != 1:
            continue
        i = jm.idx_q
        lo, hi = model.lowerPositionLimit[i], model.upperPositionLimit[i]
        if np.isfinite(lo) and np.isfinite(hi) and hi > lo:
            Q[:, i] = rng.uniform(lo, hi, size=n)
    return Q


class SelfCollision:
    """Self-collision checker of a robot's arms (003 App. B). Build it with :meth:`build` or :meth:`exact`.

    Not thread-safe: it keeps Pinocchio data for its checks. Build one per thread.

    Attributes:
        robot: the robot.
        shapes: the shape set checked.
        margin: security distance [m]; pairs closer than this count as colliding.
        pair_margins: the pairs closer than ``margin`` at the neutral posture, with their own smaller
            margin [m] (the spec's ``near_share`` of their neutral distance, half by default).
        sides: the arms, e.g. ``("left", "right")``.
        notes: what the build decided that a user should know (SRDF entries ignored, neutral contacts
            removed, pairs checked with finer shapes).
        removed: number of candidate pairs removed, by reason (``"same_arm"``: within the hand or forearm,
            ``"adjacent"``, ``"srdf"``, ``"neutral"``).
        fallback: the pairs checked with finer shapes than ``shapes``, and those shapes.
    """

    def __init__(
        self,
        robot: Robot,
        shapes: Shapes,
        margin: float,
        checkers: dict[str, PairChecker],
        notes: list[str],
        removed: dict[str, int],
        fallback: dict[CollisionPair, Shapes],
        pair_margins: Mapping[CollisionPair, float] | None = None,
    ) -> None:
        self.robot = robot
        self.shapes = shapes
        self.margin = margin
        self.pair_margins = dict(pair_margins or {})
        self.sides = tuple(s for s in checkers if s != BOTH)
        self.notes = notes
        self.removed = removed
        self.fallback = fallback
        self._checkers = checkers
        self._subsets: dict[tuple[str, int], PairChecker] = {}  # arm_query_batch's, by (side, moved_by)

    @classmethod
    def exact(cls, robot: Robot) -> SelfCollision:
        """The exact checker: collision meshes, zero margin (what the guarantees are tested against)."""
        return cls.build(robot, Shapes.MESH, margin=0.0)

    @classmethod
    def build(cls, robot: Robot, shapes: Shapes = Shapes.CONVEX, margin: float | None = None) -> SelfCollision:
        """Select the arm pairs of ``robot`` and build the checkers.

        Args:
            robot: the robot; its ``collision_model`` is loaded if it is not yet.
            shapes: the shape set to check (:class:`Shapes`).
            margin: security distance [m] (default ``robot.spec.collision.margin``).

        Raises:
            RobotModelError: an arm has no collision geometry (its spec must supply capsules), or the
                SRDF cannot be read.
            InvalidInputError: ``margin`` is negative or not finite, or ``shapes`` is not a :class:`Shapes`.
        """
        if not isinstance(shapes, Shapes):
            raise InvalidInputError(f"shapes must be one of {[s.name for s in Shapes]}, got {shapes!r}")
        margin = float(robot.spec.collision.margin if margin is None else margin)
        if not (np.isfinite(margin) and margin >= 0.0):
            raise InvalidInputError(f"margin must be a finite distance >= 0 [m], got {margin}")
        model = robot.model
        objects = list(robot.collision_model.geometryObjects)
        link = [str(model.frames[o.parentFrame].name) for o in objects]
        notes: list[str] = []
        arm_of = _arm_of(robot, objects)
        disabled = srdf_pairs(robot, notes)
        removed = {"same_arm": 0, "adjacent": 0, "srdf": 0, "neutral": 0}
        candidates = _candidate_pairs(robot, objects, link, arm_of, disabled, removed)
        kept, pair_margins = _neutral_contacts(robot, objects, candidates, margin, notes, removed)
        shape_objects, choice = _shape_choice(robot, objects, kept, shapes, margin, pair_margins, notes)
        fallback = {p: s for p, s in choice.items() if s is not shapes}
        if fallback:
            counts = {s: sum(1 for v in fallback.values() if v is s) for s in Shapes}
            what = ", ".join(f"{n} with {s.name}" for s, n in counts.items() if n)
            notes.append(
                f"{len(fallback)} pairs whose {shapes.name} shapes touch at the neutral posture while their meshes "
                f"do not are checked with finer shapes ({what}), which keeps the check conservative"
            )

        def triple(p: CollisionPair) -> tuple[CollisionPair, pin.GeometryObject, pin.GeometryObject]:
            objs = shape_objects[choice[p]]
            return p, objs[p.geom_a], objs[p.geom_b]

        checkers: dict[str, PairChecker] = {}
        for side in [*robot.arms, BOTH]:
            mine = [triple(p) for p in kept if side == BOTH or side in (arm_of[p.geom_a], arm_of[p.geom_b])]
            late = [p for p, *_ in mine if choice[p] is Shapes.MESH and shapes is not Shapes.MESH]
            hulls = shape_objects.get(Shapes.CONVEX)  # a late mesh pair's hulls are tested before it
            checkers[side] = PairChecker(model, mine, margin, broadphase_pays(mine), pair_margins, late, hulls)
        return cls(robot, shapes, margin, checkers, notes, removed, fallback, pair_margins)

    def _q(self, q: np.ndarray | Sequence[float]) -> np.ndarray:
        nq = self.robot.model.nq
        if type(q) is np.ndarray and q.dtype == np.float64 and q.shape == (nq,):
            a = q  # the common case, checked in well under a microsecond
        else:
            try:
                a = np.asarray(q, dtype=float)
            except (TypeError, ValueError) as exc:
                raise InvalidInputError(f"q must be an array of {nq} numbers, got {type(q).__name__}") from exc
            if a.shape != (nq,):
                raise InvalidInputError(f"q must have shape ({nq},) for robot {self.robot.name!r}, got {a.shape}")
        if not math.isfinite(a @ a) and not np.all(np.isfinite(a)):
            raise InvalidInputError("q contains NaN or infinite values")
        return a

    def _checker(self, side: str | None) -> PairChecker:
        key = BOTH if side is None else side
        if key not in self._checkers or (key == BOTH and side is not None):
            raise UnknownNameError("arm", str(side), self.sides, hint=f"robot {self.robot.name!r}")
        return self._checkers[key]

    def pairs(self, side: str | None = None) -> list[CollisionPair]:
        """The checked pairs of arm ``side`` (every arm's if ``None``)."""
        return list(self._checker(side).pairs)

    def arm_in_collision(self, side: str, q: np.ndarray | Sequence[float]) -> bool:
        """Whether arm ``side`` collides at ``q`` (the other arm at its pose in ``q``); stops at the first hit.

        Args:
            side: the arm.
            q: full configuration ``(nq,)``.
        """
        return self._checker(side).in_collision(self._q(q))

    def arm_query(self, side: str) -> Callable[[np.ndarray], bool]:
        """The yes/no check of arm ``side`` without input checks, for hot loops that check their inputs once.

        Returns:
            A function of a float64 configuration ``(nq,)`` that is true where the arm collides.
        """
        return self._checker(side).in_collision

    def arm_query_batch(self, side: str, moved_by: int | None = None) -> Callable[[np.ndarray], np.ndarray]:
        """:meth:`arm_query` of float64 rows ``(N, nq)`` (C-contiguous): true per colliding row (a few dozen cost
        2-4x less than single queries); ``moved_by``: only the pairs with a geometry this joint (an id) moves."""
        checker = self._checker(side)
        if moved_by is not None:
            if (side, moved_by) not in self._subsets:  # kept: a subset's checker costs milliseconds to build
                model, objects = self.robot.model, self.robot.collision_model.geometryObjects
                moved = [moved_by in list(model.supports[o.parentJoint]) for o in objects]
                self._subsets[side, moved_by] = checker.subset(lambda p: moved[p.geom_a] or moved[p.geom_b])
            checker = self._subsets[side, moved_by]
        return lambda Q: checker.in_collision_batch(Q, default_threads() if Q.shape[0] >= PARALLEL_ROWS else 1)

    def in_collision(self, q: np.ndarray | Sequence[float]) -> bool:
        """Whether any arm collides at ``q`` ``(nq,)``; stops at the first hit."""
        return self._checkers[BOTH].in_collision(self._q(q))

    def in_collision_batch(self, Q: np.ndarray, side: str | None = None, threads: int | None = None) -> np.ndarray:
        """:meth:`in_collision` (or :meth:`arm_in_collision` of ``side``) for each row of ``Q`` ``(N, nq)``.

        Args:
            Q: configurations ``(N, nq)``.
            side: check only this arm's pairs (default: every arm).
            threads: worker threads (default :func:`default_threads`, one below :data:`PARALLEL_ROWS` rows).

        Returns:
            ``(N,)`` booleans.
        """
        nq = self.robot.model.nq
        try:
            A = np.asarray(Q, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"Q must be an (N, {nq}) array, got {type(Q).__name__}") from exc
        if A.ndim != 2 or A.shape[1] != nq:
            raise InvalidInputError(f"Q must have shape (N, {nq}) for robot {self.robot.name!r}, got {A.shape}")
        if not np.all(np.isfinite(A)):
            raise InvalidInputError("Q contains NaN or infinite values")
        if threads is None:
            threads = default_threads() if A.shape[0] >= PARALLEL_ROWS else 1
        n_threads = max(1, int(threads))
        return self._checker(side).in_collision_batch(np.ascontiguousarray(A), n_threads)

    def colliding_pairs(self, q: np.ndarray | Sequence[float], side: str | None = None) -> list[tuple[str, str]]:
        """The link pairs in collision at ``q`` (arm link first), for diagnostics; checks every pair."""
        seen: list[tuple[str, str]] = []
        for p in self._checker(side).colliding(self._q(q)):
            if (p.link_a, p.link_b) not in seen:
                seen.append((p.link_a, p.link_b))
        return seen

    def min_distance(self, q: np.ndarray | Sequence[float], side: str | None = None) -> float:
        """Smallest distance [m] over the checked pairs at ``q`` (coal's ``computeDistances``).

        Zero or negative in collision (a penetration depth for convex shapes); ``inf`` without pairs.
        """
        d = self._checker(side).distances(self._q(q))
        return float(d.min()) if d.size else float("inf")

    def clearance(self, q: np.ndarray | Sequence[float], side: str | None = None) -> float:
        """Smallest distance beyond its margin over the checked pairs at ``q`` [m]: negative exactly where
        :meth:`in_collision` (or :meth:`arm_in_collision` of ``side``) is true; ``inf`` without pairs."""
        checker = self._checker(side)
        d = checker.distances(self._q(q)) - np.asarray(checker.margins)
        return float(d.min()) if d.size else float("inf")

    def pair_distances(
        self, q: np.ndarray | Sequence[float], side: str | None = None
    ) -> list[tuple[CollisionPair, float]]:
        """Each checked pair with its distance [m] at ``q``."""
        checker = self._checker(side)
        d = checker.distances(self._q(q))
        return list(zip(checker.pairs, (float(x) for x in d), strict=True))

    def __repr__(self) -> str:
        counts = ", ".join(f"{s}={len(self._checkers[s].pairs)}" for s in self.sides)
        return (
            f"SelfCollision({self.robot.name!r}, {self.shapes.name}, margin={self.margin:g} m, "
            f"pairs: {counts}, total={len(self._checkers[BOTH].pairs)})"
        )


def _arm_of(robot: Robot, objects: Sequence[pin.GeometryObject]) -> list[str | None]:
    """Per geometry object, the side of the arm that moves it (None: not on an arm).

    Raises:
        RobotModelError: an arm carries no geometry.
    """
    model = robot.model
    arm_of: list[str | None] = [None] * len(objects)
    for side, arm in robot.arms.items():
        first = arm.joint_ids[0]
        moved = {j for j in range(model.njoints) if first in list(model.supports[j])}
        on_arm = [k for k, o in enumerate(objects) if o.parentJoint in moved]
        if not on_arm:
            raise RobotModelError(
                f"robot {robot.name!r} has no collision geometry on its {side} arm (joints "
                f"{', '.join(arm.joint_names)} and after), so its self-collisions cannot be checked; its "
                "spec must supply capsules: add [[collision.capsules]] entries (link, to, radius) for the "
                "upper arm, forearm and hand and for the torso, or pass capsules=... to Robot.from_urdf"
            )
        for k in on_arm:
            arm_of[k] = side
    return arm_of


def _candidate_pairs(
    robot: Robot,
    objects: Sequence[pin.GeometryObject],
    link: Sequence[str],
    arm_of: Sequence[str | None],
    disabled: set[frozenset[str]],
    removed: dict[str, int],
) -> list[CollisionPair]:
    """Arm geometry against everything not on the same arm, and against the links of its own arm that the
    arm's four joints move it relative to (the hand against the upper arm, across the elbow).

    Pairs within the hand or the forearm (fingers, wrist) do not depend on the arm. Adjacency skips the
    joints that carry no geometry, so that links joined by a chain of one-dof joints with massless links in
    between (a 2-dof elbow, a 3-dof shoulder) count as adjacent. ``removed`` counts what each rule removed.
    """
    model = robot.model
    carrying = {int(o.parentJoint) for o in objects}
    parent = [int(p) for p in model.parents]
    gparent = [0] + [nearest_carrying_ancestor(j, parent.__getitem__, carrying, 0) for j in range(1, model.njoints)]
    arm_joints = {side: set(arm.joint_ids) for side, arm in robot.arms.items()}

    def moved_by_arm(side: str, ja: int, jb: int) -> bool:
        sa, sb = set(model.supports[ja]), set(model.supports[jb])
        return bool((sa ^ sb) & arm_joints[side])  # the joints on the path between the two links

    candidates: list[CollisionPair] = []
    for a in range(len(objects)):
        if arm_of[a] is None:
            continue
        for b in range(len(objects)):
            if b == a or (arm_of[b] is not None and b < a):
                continue  # pairs of two arm geometries are made once, from the lower index
            ja, jb = objects[a].parentJoint, objects[b].parentJoint
            side_a = arm_of[a]
            if side_a == arm_of[b] and side_a is not None and not moved_by_arm(side_a, ja, jb):
                removed["same_arm"] += 1
                continue
            if ja == jb or gparent[ja] == jb or gparent[jb] == ja:
                removed["adjacent"] += 1
                continue
            if frozenset((link[a], link[b])) in disabled:
                removed["srdf"] += 1
                continue
            candidates.append(CollisionPair(link[a], link[b], a, b))
    return candidates


def _neutral_contacts(
    robot: Robot,
    objects: Sequence[pin.GeometryObject],
    candidates: list[CollisionPair],
    margin: float,
    notes: list[str],
    removed: dict[str, int],
) -> tuple[list[CollisionPair], dict[CollisionPair, float]]:
    """The candidates kept, and the margins of those closer than ``margin`` at the neutral posture.

    On the exact shapes the pairs in contact at the neutral posture are removed; those closer than the
    margin keep a share (``near_share``) of their distance as their margin: dropping them would leave a
    shoulder unchecked against the torso as soon as the margin grows past their gap.
    """
    model, neutral, near_share = robot.model, robot.q_neutral, robot.spec.collision.near_share
    exact = PairChecker(model, [(p, objects[p.geom_a], objects[p.geom_b]) for p in candidates], margin, False)
    near = exact.colliding(neutral)
    at_zero = PairChecker(model, [(p, objects[p.geom_a], objects[p.geom_b]) for p in near], 0.0, False)
    touching = set(at_zero.colliding(neutral))
    if touching:
        removed["neutral"] = len(touching)
        names = sorted({f"{p.link_a}-{p.link_b}" for p in touching})
        notes.append(
            f"{len(touching)} pairs in contact at the neutral posture were removed as permanent contacts of "
            f"the model: {', '.join(names)}"
        )
    pair_margins: dict[CollisionPair, float] = {
        p: max(float(d), 0.0) * near_share
        for p, d in zip(near, at_zero.distances(neutral), strict=True)
        if p not in touching
    }
    if pair_margins:
        notes.append(
            f"{len(pair_margins)} pairs closer than the {margin:g} m margin at the neutral posture are checked with "
            f"{near_share:g} of their neutral distance as margin: "
            + ", ".join(f"{p.link_a}-{p.link_b} {1000 * m:.1f} mm" for p, m in sorted(pair_margins.items(), key=str))
        )
    return [p for p in candidates if p not in touching], pair_margins


def _shape_choice(
    robot: Robot,
    objects: Sequence[pin.GeometryObject],
    kept: list[CollisionPair],
    shapes: Shapes,
    margin: float,
    pair_margins: dict[CollisionPair, float],
    notes: list[str],
) -> tuple[dict[Shapes, dict[int, pin.GeometryObject]], dict[CollisionPair, Shapes]]:
    """The geometry objects per shape set, and per pair the coarsest shapes at most as coarse as ``shapes``
    that do not touch at the neutral posture (the meshes at the end)."""
    model, neutral = robot.model, robot.q_neutral
    shape_objects: dict[Shapes, dict[int, pin.GeometryObject]] = {Shapes.MESH: dict(enumerate(objects))}
    order = [s for s in (Shapes.CAPSULE, Shapes.CONVEX, Shapes.MESH) if finer_or_equal(s, shapes)]
    used = sorted({k for p in kept for k in (p.geom_a, p.geom_b)})
    for s in order[:-1]:
        shape_objects[s] = convert_objects(objects, used, s, notes)
    choice: dict[CollisionPair, Shapes] = {}
    pending = kept
    for s in order:
        if s is Shapes.MESH:
            for p in pending:
                choice[p] = Shapes.MESH
            break
        objs = shape_objects[s]
        usable = [p for p in pending if p.geom_a in objs and p.geom_b in objs]
        trial = PairChecker(model, [(p, objs[p.geom_a], objs[p.geom_b]) for p in usable], margin, False, pair_margins)
        bad = set(trial.colliding(neutral))
        for p in usable:
            if p not in bad:
                choice[p] = s
        pending = [p for p in pending if p not in choice]
    return shape_objects, choice
