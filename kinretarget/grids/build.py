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
nearest already-checked configurations in the joint box (:class:`~kinretarget.grids.guided.Odds`): a
sample whose 8 nearest all collide is dropped unchecked, and of a cell's samples the one with the most
free neighbours is checked first. On PR2 this takes 2.7x fewer checks for slightly more cells
(``docs/grids.md``, Speed).

The parts: :mod:`~kinretarget.grids.sampling` (stage 1's samples, cells), :mod:`~kinretarget.grids.guided`
(the guided checks), :mod:`~kinretarget.grids.steering` (stage 3); this module holds the build's state and
its stages.
"""

from __future__ import annotations

import math
import sys
import time
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from kinretarget.grids.guided import Odds, settle_guided
from kinretarget.grids.reach import BuildStats, ReachGrid
from kinretarget.grids.sampling import ball_cells, dilate, group_by_cell, stage1_samples
from kinretarget.grids.spec import GridSpec, reach_bound
from kinretarget.grids.steering import frontier_pairs, steer, steer_targets

if TYPE_CHECKING:
    from kinretarget.collision import SelfCollision
    from kinretarget.options import Side
    from kinretarget.robots import Robot

__all__ = ["build_reach_grid"]

_CHUNK = 1 << 16  # configurations per collision batch (memory: chunk x nq doubles)
_FK_CHUNK = 1 << 18  # samples per forward-kinematics call


class _Builder:
    """The state of one grid build: marked cells, their witnesses, and the per-cell give-up counters."""

    def __init__(
        self,
        robot: Robot,
        side: Side,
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
        self.ball = ball_cells(self.origin, self.shape, self.res, self.radius)
        self.marked = np.zeros(self.n_cells, dtype=bool)
        self.pos = np.full(self.n_cells, -1, dtype=np.int64)  # row of a marked cell's witness
        self.tries = np.zeros(self.n_cells, dtype=np.int32)  # failed collision checks of an unmarked cell
        self.idle = np.zeros(self.n_cells, dtype=np.int32)  # stage-2 rounds a frontier cell got no sample
        self.found_cells: list[np.ndarray] = []
        self.found_q: list[np.ndarray] = []
        self.n_found = 0
        self.checks = 0
        self.odds = Odds(self.lower, self.upper) if guided else None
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
        groups = group_by_cell(flat)
        if self.odds is not None:
            return settle_guided(
                self.odds,
                q,
                groups,
                per_cell,
                spread=spread,
                rng=self.order_rng,
                marked=self.marked,
                check=lambda cells, rows: self._check(q, cells, rows),
            )
        order, cells, start, count = groups.order, groups.cells, groups.start, groups.count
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

    def _check(self, q: np.ndarray, cells: np.ndarray, rows: np.ndarray) -> int:
        """Collision-check the samples ``q[rows]``, one per cell of ``cells``; mark the free ones. Returns
        how many cells were marked."""
        hit = self.collides(q[rows])
        return self._mark(cells, q[rows], hit).size

    def witnesses(self) -> np.ndarray:
        return np.concatenate(self.found_q) if self.found_q else np.zeros((0, 4))

    # -- stages -------------------------------------------------------------------------------------
    def sample(self) -> None:
        """Stage 1: quasi-random joint samples, binned, a few collision checks per cell."""
        # per cell of the idealised arm's reach ball: the offset bound of talos' shoulder is loose
        cells = 4.0 / 3.0 * math.pi * self.arm.reach[1] ** 3 / self.res**3
        n = max(1 << 12, int(self.spec.samples_per_cell * cells))
        q = stage1_samples(self.arm, self.lower, self.upper, n, self.spec.face_fraction, self.spec.seed)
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
            frontier = dilate(marked3) & open_
            self.rounds += 1
            bar.update(1)
            if not frontier.any():
                break
            sources = np.flatnonzero(dilate(frontier) & marked3)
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
        pairs = frontier_pairs(marked3, open_)
        if pairs is None:
            return 0
        cells, source = pairs
        if self.odds is not None:  # a witness steered into the same cell again gives the same poses
            pair = np.ravel_multi_index(tuple(cells.T), shape) * self.n_cells + source
            fresh = ~np.isin(pair, self.steered)
            self.steered = np.union1d(self.steered, pair)
            cells, source = cells[fresh], source[fresh]
            if not cells.size:
                return 0
        target = steer_targets(self.origin, cells, self.res)
        q = np.tile(self.witnesses()[self.pos[source]], (3, 1))
        q = steer(self.arm, q, target, self.lower, self.upper, self.res, iterations)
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
    side: Side,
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
