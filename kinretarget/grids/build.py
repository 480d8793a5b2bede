"""Building a reachable-space grid from the body model (deterministic for a seed).

1. *Joint-space sampling.* A scrambled Sobol sequence fills the arm's joint box (about ``samples_per_cell``
   samples per cell of the idealised reach ball; a share ``face_fraction`` on the faces of the box and at
   the stretched and most bent elbow, whose images bound the reachable volume). The compiled, vectorised
   :meth:`~kinretarget.arms.Arm.forward_fast` gives their wrists, which are binned into cells. Each cell's
   samples are collision-checked a few at a time (``candidates``, spread over its samples) in batches
   (``in_collision_batch``); the first free one is the witness.
2. *Frontier expansion.* Sampling leaves cells empty where the wrist density is low: along the boundary of
   the reachable volume (joint limits, body surface) and in thin regions. The witnesses next to unmarked
   cells are perturbed in joint space (a fraction of a cell to a few cells), their wrists binned, and the
   perturbations landing in unmarked cells collision-checked. Rounds repeat until two rounds find nothing;
   a cell is given up after ``max_tries`` failed checks or ``max_idle`` rounds without a perturbation in it.
3. *Steering.* The witnesses next to the remaining unmarked cells are pulled by damped least squares
   towards the cells' nearest, farthest and centre points: the slivers of the cells cut by the reach's
   outer and inner surfaces.

Stage 2 is what closes the holes sampling leaves: at 2 cm, stage 1 alone marks 84-91 % of the cells whose
centre the IK reaches with a valid pose, stages 1-3 all of a random sample (``docs/grids.md``).

*Guided checks.* Collision checks are the cost of a build, and most of them find a collision: cells the
wrist reaches only through the body. With exact-mesh pairs in the checker (PR2's shoulder and elbow
links: 0.2-0.5 ms per configuration) every stage settles its cells in waves, each sample judged by its
nearest already-checked configurations in the joint box (:class:`_Odds`): a sample whose 8 nearest all
collide is dropped unchecked, and of a cell's samples the one with the most free neighbours is checked
first. On PR2 this takes 2.7x fewer checks for slightly more cells (``docs/grids.md``, Speed).
"""

from __future__ import annotations

import math
import sys
import time
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree
from tqdm import tqdm

from kinretarget.grids.reach import BuildStats, ReachGrid
from kinretarget.grids.spec import GridSpec, reach_bound
from kinretarget.ik.geometry import screw_forward

if TYPE_CHECKING:
    from kinretarget.arms import Arm
    from kinretarget.collision import SelfCollision
    from kinretarget.robots import Robot

__all__ = ["build_reach_grid"]

_CHUNK = 1 << 16  # configurations per collision batch (memory: chunk x nq doubles)
_FK_CHUNK = 1 << 18  # samples per forward-kinematics call
# guided checks (_Odds, _Builder._settle_guided)
_NEIGHBOURS = 8  # nearest checked configurations that judge a sample
_MIN_FREE = 1  # of them free, or the sample is dropped unchecked
_MIN_EVIDENCE = 2048  # checks before any sample is judged
_LOOK = 4  # unchecked samples of a cell judged per wave; the most promising one is checked
_EXAMINE = 4  # a settle looks at most at this many samples of a cell per check it may spend
_FIRST_WAVE = 4096  # cells of a settle's first wave; a wave has at most as many cells as there are checks


def _ball(origin: np.ndarray, shape: tuple[int, int, int], res: float, radius: float) -> np.ndarray:
    """Cells ``(nx, ny, nz)`` whose nearest point to the shoulder is within ``radius`` [m]."""
    d2 = np.zeros(shape)
    for axis in range(3):
        lo = origin[axis] + np.arange(shape[axis]) * res
        gap = np.maximum(np.maximum(lo, -(lo + res)), 0.0)  # distance from 0 to [lo, lo + res]
        view = [1, 1, 1]
        view[axis] = shape[axis]
        d2 = d2 + (gap**2).reshape(view)
    out: np.ndarray = d2 <= radius**2
    return out


def _stage1_samples(
    arm: Arm, lower: np.ndarray, upper: np.ndarray, n: int, face_fraction: float, seed: int
) -> np.ndarray:
    """Quasi-random arm configurations ``(M, 4)`` [rad]: the joint box, then its faces and the stretch.

    The boundary of the reachable volume is the image of the joint box's faces (joint limits) and of the
    arm's singular configurations (the elbow at its longest or shortest reach); a share ``face_fraction``
    of the samples lies on those 3-D sets, where box samples are sparse. Sobol's balance holds for powers
    of two, so every set gets a power of two.
    """
    from scipy.stats import qmc  # 0.7 s to import: only where a grid is built, not where one is loaded

    box = qmc.Sobol(4, scramble=True, seed=seed).random_base2(max(1, round(math.log2(n * (1.0 - face_fraction)))))
    parts = [lower + box * (upper - lower)]
    faces: list[tuple[int, float]] = [(j, float(v)) for j in range(4) for v in (lower[j], upper[j])]
    phi0 = arm.geometry.phi0
    for q4 in (-phi0, np.pi - phi0):  # cos(phi0 + q4) = +-1: the longest and shortest wrist distance
        shifted = q4 + 2.0 * np.pi * np.round((0.5 * (lower[3] + upper[3]) - q4) / (2.0 * np.pi))
        if lower[3] < shifted < upper[3]:
            faces.append((3, float(shifted)))
    if face_fraction > 0:
        m = max(1, round(math.log2(max(2.0, n * face_fraction / len(faces)))))
        for k, (j, value) in enumerate(faces):
            u = qmc.Sobol(3, scramble=True, seed=seed + 1 + k).random_base2(m)
            free = [i for i in range(4) if i != j]
            face = np.empty((u.shape[0], 4))
            face[:, free] = lower[free] + u * (upper[free] - lower[free])
            face[:, j] = value
            parts.append(face)
    return np.concatenate(parts)


def _dilate(a: np.ndarray) -> np.ndarray:
    """Dilation of a 3-D boolean array by its 26-neighbourhood (separably, one axis at a time)."""
    out = a.copy()
    for axis in range(3):
        src = out.copy()
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis], hi[axis] = slice(None, -1), slice(1, None)
        out[tuple(hi)] |= src[tuple(lo)]
        out[tuple(lo)] |= src[tuple(hi)]
    return out


def _group(flat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Samples grouped by cell (cells >= 0 only): sort order, the cells, each group's start and size."""
    order = np.argsort(flat, kind="stable")
    order = order[flat[order] >= 0]
    cells, start, count = np.unique(flat[order], return_index=True, return_counts=True)
    return order, cells, start, count


class _Odds:
    """What the collision checks so far say about the configurations not yet checked.

    Every checked configuration is kept, normalised to the joint box, with its verdict. A sample is judged
    by its ``_NEIGHBOURS`` nearest checked configurations (a KD-tree, rebuilt whenever the checks have
    grown by a quarter; approximate neighbours): with fewer than ``_MIN_FREE`` of them free it lies deep
    in the colliding part of the joint box and is dropped unchecked. Only checks are saved this way: every
    marked cell still has a witness the checker found free.
    """

    def __init__(self, lower: np.ndarray, upper: np.ndarray) -> None:
        self.lower = lower
        self.scale = 1.0 / np.maximum(upper - lower, 1e-12)
        self.x: list[np.ndarray] = []
        self.hit: list[np.ndarray] = []
        self.n = 0
        self._tree: cKDTree | None = None
        self._tree_free = np.zeros(0, dtype=bool)
        self._tree_n = 0

    def add(self, q: np.ndarray, hit: np.ndarray) -> None:
        self.x.append((q - self.lower) * self.scale)
        self.hit.append(hit.copy())
        self.n += q.shape[0]

    def free_count(self, q: np.ndarray) -> np.ndarray:
        """How many of the ``_NEIGHBOURS`` nearest checked configurations of each row of ``q (N, 4)`` are
        free ``(N,)``; ``_NEIGHBOURS`` for all until there are ``_MIN_EVIDENCE`` checks."""
        if self.n < _MIN_EVIDENCE or not q.shape[0]:
            return np.full(q.shape[0], _NEIGHBOURS, dtype=np.int64)
        if self._tree is None or self.n >= 1.25 * self._tree_n:
            self.x = [np.concatenate(self.x)]
            self.hit = [np.concatenate(self.hit)]
            self._tree = cKDTree(self.x[0], leafsize=32)
            self._tree_free, self._tree_n = ~self.hit[0], self.n
        # approximate neighbours (within twice the true distances) are as good a guide and 2x faster
        _, nearest = self._tree.query((q - self.lower) * self.scale, k=_NEIGHBOURS, eps=1.0, workers=-1)
        out: np.ndarray = self._tree_free[nearest].sum(axis=1)
        return out


class _Builder:
    """The state of one grid build: marked cells, their witnesses, and the per-cell give-up counters."""

    def __init__(
        self,
        robot: Robot,
        side: str,
        spec: GridSpec,
        checker: SelfCollision,
        threads: int | None,
        *,
        guided: bool = True,
    ) -> None:
        self.robot = robot
        self.side = side
        self.arm = arm = robot.arm(side)
        self.spec = spec
        self.checker = checker
        self.threads = threads
        self.origin, self.shape = spec.layout(arm)
        self.res = spec.resolution
        self.n_cells = self.shape[0] * self.shape[1] * self.shape[2]
        lower = np.where(np.isfinite(arm.lower), arm.lower, -np.pi)
        upper = np.where(np.isfinite(arm.upper), arm.upper, np.pi)
        self.lower, self.upper = lower, np.minimum(upper, lower + 2.0 * np.pi)  # a wider range repeats itself
        self.radius = reach_bound(arm)
        self.ball = _ball(self.origin, self.shape, self.res, self.radius)
        self.marked = np.zeros(self.n_cells, dtype=bool)
        self.pos = np.full(self.n_cells, -1, dtype=np.int64)  # row of a marked cell's witness
        self.tries = np.zeros(self.n_cells, dtype=np.int32)  # failed collision checks of an unmarked cell
        self.idle = np.zeros(self.n_cells, dtype=np.int32)  # stage-2 rounds a frontier cell got no sample
        self.found_cells: list[np.ndarray] = []
        self.found_q: list[np.ndarray] = []
        self.n_found = 0
        self.checks = 0
        self.skipped = 0  # samples not checked because their checked neighbours all collide
        self.odds = _Odds(self.lower, self.upper) if guided else None
        self.steered = np.zeros(0, dtype=np.int64)  # stage 3: (cell, source cell) pairs steered (guided)
        self.order_rng = np.random.default_rng(spec.seed + 7)  # the order in which cells are settled
        self.samples = 0
        self.refine_samples = 0
        self.rounds = 0

    # -- primitives ---------------------------------------------------------------------------------
    def cells_of(self, q: np.ndarray) -> np.ndarray:
        """Flat cell index of each configuration's wrist ``(N,)`` (-1 outside the bounds)."""
        dims = np.asarray(self.shape)
        out = np.empty(q.shape[0], dtype=np.int64)
        for s in range(0, q.shape[0], _FK_CHUNK):
            W, _ = self.arm.forward_fast(q[s : s + _FK_CHUNK])
            c = np.floor((W - self.arm.shoulder - self.origin) / self.res).astype(np.int64)
            ok = np.all((c >= 0) & (c < dims), axis=1)
            flat = np.full(c.shape[0], -1, dtype=np.int64)
            flat[ok] = np.ravel_multi_index(tuple(c[ok].T), self.shape)
            out[s : s + _FK_CHUNK] = flat
        return out

    def collides(self, q: np.ndarray) -> np.ndarray:
        """Whether each arm configuration ``(N, 4)`` collides (the rest of the body at neutral)."""
        out = np.empty(q.shape[0], dtype=bool)
        for s in range(0, q.shape[0], _CHUNK):
            Q = np.tile(self.robot.q_neutral, (min(_CHUNK, q.shape[0] - s), 1))
            Q[:, self.arm.q_index] = q[s : s + _CHUNK]
            out[s : s + _CHUNK] = self.checker.in_collision_batch(Q, side=self.side, threads=self.threads)
        self.checks += q.shape[0]
        if self.odds is not None:
            self.odds.add(q, out)
        return out

    def _mark(self, cells: np.ndarray, q: np.ndarray, hit: np.ndarray) -> np.ndarray:
        """Record the checks of one sample per cell: the free ones become witnesses. Returns those cells."""
        self.tries[cells[hit]] += 1
        got = cells[~hit]
        self.marked[got] = True
        self.pos[got] = self.n_found + np.arange(got.size)
        self.n_found += got.size
        self.found_cells.append(got)
        self.found_q.append(q[~hit])
        return got

    def settle(self, q: np.ndarray, flat: np.ndarray, per_cell: int, *, spread: bool = False) -> int:
        """Collision-check up to ``per_cell`` samples of each unmarked cell, in order; mark the free ones.

        Args:
            q: configurations ``(N, 4)`` [rad]; ``flat``: their cells ``(N,)`` (-1: ignore).
            per_cell: largest number of checks per cell.
            spread: pick the checked samples spread over a cell's samples instead of the first ones
                (neighbours in a quasi-random sequence are alike).

        Returns:
            The number of newly marked cells.
        """
        flat = np.where(flat >= 0, flat, -1)
        flat[self.marked[np.maximum(flat, 0)]] = -1
        order, cells, start, count = _group(flat)
        if self.odds is not None:
            return self._settle_guided(q, order, cells, start, count, per_cell, spread)
        pending = np.arange(cells.size)
        new = 0
        for k in range(per_cell):
            sel = pending[count[pending] > k]
            if not sel.size:
                break
            n = count[sel]
            offset = np.where(n <= per_cell, k, (k * n) // per_cell) if spread else k
            pick = order[start[sel] + offset]
            hit = self.collides(q[pick])
            new += self._mark(cells[sel], q[pick], hit).size
            pending = sel[hit]
        return new

    def _settle_guided(
        self,
        q: np.ndarray,
        order: np.ndarray,
        cells: np.ndarray,
        start: np.ndarray,
        count: np.ndarray,
        per_cell: int,
        spread: bool,
    ) -> int:
        """:meth:`settle` guided by the checks so far (:class:`_Odds`).

        Cells are settled in waves, in a seeded random order, the least checked first. A wave looks at
        the next ``_LOOK`` unchecked samples of each of its cells: the hopeless ones (fewer than
        ``_MIN_FREE`` of their nearest checked configurations free) are dropped, and the one with the most
        free neighbours is checked (ties: the first in the cell's order). The first waves are small
        (``_FIRST_WAVE`` cells, then at most as many cells as there are checks so far), so that later ones
        are guided everywhere in the joint box. A cell gets at most ``per_cell`` checks, and only its first
        ``_EXAMINE * per_cell`` samples are looked at.
        """
        odds = self.odds
        if odds is None or not cells.size:
            return 0
        cell_of = np.repeat(np.arange(cells.size), count)
        rank = np.arange(order.size) - np.repeat(start, count)
        if spread:  # a cell's samples in the order (r * per_cell) mod n, then r: spread over its samples
            n = count[cell_of]
            order = order[np.lexsort((rank, np.where(n <= per_cell, rank, (rank * per_cell) % n), cell_of))]
        limit = np.minimum(count, _EXAMINE * per_cell)
        done = rank >= limit[cell_of]  # checked, dropped, or beyond the samples a cell may look at
        checked = np.zeros(cells.size, dtype=np.int64)
        priority = self.order_rng.permutation(cells.size)
        pending = np.argsort(priority)  # cells, in their settling order
        new = 0
        while pending.size:
            wave = pending[: max(_FIRST_WAVE, odds.n)]
            # each wave cell's first `limit` samples, then the first _LOOK of them not yet done
            seg = np.cumsum(limit[wave]) - limit[wave]
            owner = np.repeat(np.arange(wave.size), limit[wave])
            at = start[wave[owner]] + np.arange(owner.size) - seg[owner]
            open_ = ~done[at]
            before = np.cumsum(open_) - open_  # open samples before each one
            look = open_ & (before - before[seg][owner] < _LOOK)
            owner, at = owner[look], at[look]
            free = odds.free_count(q[order[at]])
            keep = free >= _MIN_FREE
            done[at[~keep]] = True
            self.skipped += int(np.count_nonzero(~keep))
            owner, at, free = owner[keep], at[keep], free[keep]
            if owner.size:
                best = np.lexsort((at, -free, owner))
                best = best[np.r_[True, owner[best][1:] != owner[best][:-1]]]
                who, pick = wave[owner[best]], order[at[best]]
                done[at[best]] = True
                checked[who] += 1
                hit = self.collides(q[pick])
                new += self._mark(cells[who], q[pick], hit).size
            left = np.add.reduceat(~done, start)  # samples a cell may still look at
            pending = pending[~self.marked[cells[pending]] & (checked[pending] < per_cell) & (left[pending] > 0)]
            pending = pending[np.lexsort((priority[pending], checked[pending]))]  # the least checked first
        return new

    def witnesses(self) -> np.ndarray:
        return np.concatenate(self.found_q) if self.found_q else np.zeros((0, 4))

    # -- stages -------------------------------------------------------------------------------------
    def sample(self) -> None:
        """Stage 1: quasi-random joint samples, binned, a few collision checks per cell."""
        # per cell of the idealised arm's reach ball: the offset bound of talos' shoulder is loose
        cells = 4.0 / 3.0 * math.pi * self.arm.reach[1] ** 3 / self.res**3
        n = max(1 << 12, int(self.spec.samples_per_cell * cells))
        q = _stage1_samples(self.arm, self.lower, self.upper, n, self.spec.face_fraction, self.spec.seed)
        self.samples = q.shape[0]
        self.settle(q, self.cells_of(q), self.spec.candidates, spread=True)

    def expand(self, bar: tqdm) -> None:
        """Stage 2: perturb the witnesses next to open cells until two rounds find nothing."""
        spec, shape = self.spec, self.shape
        rng = np.random.default_rng(spec.seed)
        step = self.res / self.radius  # [rad] a joint step that moves the wrist by about a cell at full reach
        quiet = 0
        for _ in range(spec.refine_rounds):
            marked3 = self.marked.reshape(shape)
            open_ = self.ball & ~marked3
            open_ &= (self.tries.reshape(shape) < spec.max_tries) & (self.idle.reshape(shape) < spec.max_idle)
            frontier = _dilate(marked3) & open_
            self.rounds += 1
            bar.update(1)
            if not frontier.any():
                break
            sources = np.flatnonzero(_dilate(frontier) & marked3)
            witness = self.witnesses()
            base = np.repeat(witness[self.pos[sources]], spec.refine_samples, axis=0)
            scale = step * np.exp(rng.uniform(math.log(0.3), math.log(4.0), size=(base.shape[0], 1)))
            trial = np.clip(base + scale * rng.standard_normal(base.shape), self.lower, self.upper)
            self.refine_samples += trial.shape[0]
            flat = self.cells_of(trial)
            # any open cell counts, not only the frontier: a perturbation may jump over a marked cell
            flat[~open_.ravel()[np.maximum(flat, 0)]] = -1
            landed = np.zeros(self.n_cells, dtype=bool)
            landed[flat[flat >= 0]] = True
            # a frontier cell no perturbation lands in, round after round, is beyond the limits: give it up
            self.idle[frontier.ravel() & ~landed] += 1
            new = self.settle(trial, flat, 2)
            bar.set_postfix(cells=self.n_found, new=new)
            quiet = quiet + 1 if new == 0 else 0
            if quiet >= 2:
                break

    def steer_frontier(self, iterations: int) -> int:
        """Stage 3: steer witnesses into the open cells next to them by damped least squares.

        For each open cell next to a marked one, the witnesses of up to two marked neighbours are pulled by
        ``iterations`` damped Gauss-Newton steps (positional Jacobian of the screw model, joint limits
        clipped) towards three points of the cell: its point nearest to the shoulder, its farthest point
        (both pulled 2 % of a cell towards the centre) and its centre. Cells cut by the outer (inner)
        reach surface are reachable near their nearest (farthest) point only, a sliver that random
        samples seldom hit. Works the same for offset shoulders (no IK restarts). A guided build does not
        steer a witness into a cell it was steered into in an earlier pass: the poses would be the same.

        Returns:
            The number of newly marked cells.
        """
        shape = self.shape
        marked3 = self.marked.reshape(shape)
        open_ = self.ball & ~marked3 & (self.tries.reshape(shape) < self.spec.max_tries)
        targets_flat: list[np.ndarray] = []
        sources_flat: list[np.ndarray] = []
        have = np.zeros(shape, dtype=np.int8)
        # the 26 neighbours, nearest first: faces, then edges, then corners
        offsets = sorted(
            ((i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if (i, j, k) != (0, 0, 0)),
            key=lambda o: abs(o[0]) + abs(o[1]) + abs(o[2]),
        )
        for o in offsets:
            # cells whose neighbour at offset o is marked: shift the marked array by -o
            src = np.zeros(shape, dtype=bool)
            dst = tuple(slice(max(0, -d), n - max(0, d)) for d, n in zip(o, shape, strict=True))
            from_ = tuple(slice(max(0, d), n - max(0, -d)) for d, n in zip(o, shape, strict=True))
            src[dst] = marked3[from_]
            take = src & open_ & (have < 2)
            if not take.any():
                continue
            have[take] += 1
            cells = np.argwhere(take)
            targets_flat.append(cells)
            sources_flat.append(np.ravel_multi_index(tuple((cells + np.asarray(o)).T), shape))
        if not targets_flat:
            return 0
        cells = np.concatenate(targets_flat)
        source = np.concatenate(sources_flat)
        if self.odds is not None:  # a witness steered into the same cell again gives the same poses
            pair = np.ravel_multi_index(tuple(cells.T), shape) * self.n_cells + source
            fresh = ~np.isin(pair, self.steered)
            self.steered = np.union1d(self.steered, pair)
            cells, source = cells[fresh], source[fresh]
            if not cells.size:
                return 0
        lo = self.origin + cells * self.res
        hi = lo + self.res
        centre = lo + 0.5 * self.res
        near = np.clip(0.0, lo, hi)
        far = np.where(np.abs(lo) > np.abs(hi), lo, hi)
        target = np.concatenate([centre + 0.98 * (near - centre), centre + 0.98 * (far - centre), centre])
        q = np.tile(self.witnesses()[self.pos[source]], (3, 1))
        damping2 = self.res**2
        for _ in range(iterations):
            W, _, J, _ = screw_forward(self.arm.geometry, q, jacobian=True)
            assert J is not None  # asked for
            e = target - (W - self.arm.shoulder)
            JJt = np.einsum("nij,nkj->nik", J, J) + damping2 * np.eye(3)
            dq = np.einsum("nji,nj->ni", J, np.linalg.solve(JJt, e[..., None])[..., 0])
            norm = np.linalg.norm(dq, axis=1, keepdims=True)
            dq *= np.minimum(1.0, 0.5 / np.maximum(norm, 1e-12))  # at most 0.5 rad per step
            q = np.clip(q + dq, self.lower, self.upper)
        self.refine_samples += q.shape[0]
        flat = self.cells_of(q)  # the witness is what forward kinematics says, not what was aimed at
        flat[~open_.ravel()[np.maximum(flat, 0)]] = -1
        return self.settle(q, flat, 3)

    def result(self, key: str, seconds: float) -> ReachGrid:
        cells = np.concatenate(self.found_cells) if self.found_cells else np.zeros(0, dtype=np.int64)
        sort = np.argsort(cells)
        return ReachGrid(
            robot_name=self.robot.name,
            side=self.side,
            spec=self.spec,
            origin=self.origin,
            shape=self.shape,
            reachable=self.marked.reshape(self.shape),
            witness=self.witnesses()[sort],
            upper_arm_length=self.arm.upper_arm_length,
            forearm_length=self.arm.forearm_length,
            max_reach=self.radius,
            key=key,
            stats=BuildStats(
                samples=self.samples,
                refine_samples=self.refine_samples,
                rounds=self.rounds,
                collision_checks=self.checks,
                seconds=seconds,
            ),
        )


def build_reach_grid(
    robot: Robot,
    side: str,
    spec: GridSpec,
    checker: SelfCollision,
    threads: int | None = None,
    *,
    progress: bool = True,
    key: str = "",
    guided: bool | None = None,
) -> ReachGrid:
    """Build a grid (no cache): sampling, frontier expansion and steering (see the module docstring).

    Args:
        robot: the robot; ``side``: the arm.
        spec: layout and sampling.
        checker: the self-collision checker whose verdict makes a pose valid.
        threads: collision-checking threads (default: every core).
        progress: show a progress bar on stderr.
        key: the cache key to record in the grid.
        guided: drop, unchecked, the samples whose nearest checked configurations all collide
            (``True``), or check every candidate (``False``, the build of earlier versions). Default: guided
            when the checker checks some pair with exact meshes (its shapes or a fallback), where one
            check costs 100-400 us and the guidance (about 3 us per sample judged) pays; hull and capsule
            checks (5-30 us) cost about what the guidance would save.
    """
    t0 = time.perf_counter()
    if guided is None:
        from kinretarget.collision import Shapes

        guided = checker.shapes is Shapes.MESH or Shapes.MESH in checker.fallback.values()
    builder = _Builder(robot, side, spec, checker, threads, guided=guided)
    with tqdm(
        total=1 + spec.refine_rounds + spec.steer_passes,
        desc=f"reach grid {robot.name} {side} {spec.resolution:g} m",
        unit="step",
        file=sys.stderr,
        disable=not progress,
        leave=False,
    ) as bar:
        builder.sample()
        bar.update(1)
        bar.set_postfix(cells=builder.n_found)
        builder.expand(bar)
        # the rounds and passes are upper bounds: the bar's total shrinks to what is left when a stage
        # stops early, so that it ends full instead of at half
        bar.total = bar.n + spec.steer_passes
        bar.refresh()
        for _ in range(spec.steer_passes):
            new = builder.steer_frontier(spec.steer_iterations)
            bar.update(1)
            bar.set_postfix(cells=builder.n_found, new=new)
            if new == 0:
                break
        bar.total = bar.n
        bar.refresh()
    return builder.result(key, time.perf_counter() - t0)
