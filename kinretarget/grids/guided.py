"""Guided collision checks of a grid build (``docs/grids.md``, Speed): every sample is judged by its nearest
already-checked configurations in the joint box (:class:`Odds`), and a stage settles its cells in waves,
checking of each cell's samples the most promising one (:func:`settle_guided`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree

from kinretarget.grids.sampling import CellGroups

__all__ = ["MIN_EVIDENCE", "MIN_FREE", "NEIGHBOURS", "Odds", "settle_guided"]

NEIGHBOURS = 8  # nearest checked configurations that judge a sample
MIN_FREE = 1  # of them free, or the sample is dropped unchecked
MIN_EVIDENCE = 2048  # checks before any sample is judged
_LOOK = 4  # unchecked samples of a cell judged per wave; the most promising one is checked
_EXAMINE = 4  # a settle looks at most at this many samples of a cell per check it may spend
_FIRST_WAVE = 4096  # cells of a settle's first wave; a wave has at most as many cells as there are checks


class Odds:
    """What the collision checks so far say about the configurations not yet checked.

    Every checked configuration is kept, normalised to the joint box, with its verdict. A sample is judged
    by its ``NEIGHBOURS`` nearest checked configurations (a KD-tree, rebuilt whenever the checks have
    grown by a quarter; approximate neighbours): with fewer than ``MIN_FREE`` of them free it lies deep
    in the colliding part of the joint box and is dropped unchecked. Only checks are saved this way: every
    marked cell still has a witness the checker found free.
    """

    def __init__(self, lower: np.ndarray, upper: np.ndarray) -> None:
        self.lower = lower
        self.scale = 1.0 / np.maximum(upper - lower, 1e-12)
        self.x: list[np.ndarray] = []
        self.hit: list[np.ndarray] = []
        self.n = 0
        self.dropped = 0  # samples judged hopeless and left unchecked (settle_guided)
        self._tree: cKDTree | None = None
        self._tree_free = np.zeros(0, dtype=bool)
        self._tree_n = 0

    def add(self, q: np.ndarray, hit: np.ndarray) -> None:
        self.x.append((q - self.lower) * self.scale)
        self.hit.append(hit.copy())
        self.n += q.shape[0]

    def free_count(self, q: np.ndarray) -> np.ndarray:
        """How many of the ``NEIGHBOURS`` nearest checked configurations of each row of ``q (N, 4)`` are
        free ``(N,)``; ``NEIGHBOURS`` for all until there are ``MIN_EVIDENCE`` checks."""
        if self.n < MIN_EVIDENCE or not q.shape[0]:
            return np.full(q.shape[0], NEIGHBOURS, dtype=np.int64)
        if self._tree is None or self.n >= 1.25 * self._tree_n:
            self.x = [np.concatenate(self.x)]
            self.hit = [np.concatenate(self.hit)]
            self._tree = cKDTree(self.x[0], leafsize=32)
            self._tree_free, self._tree_n = ~self.hit[0], self.n
        # approximate neighbours (within twice the true distances) are as good a guide and 2x faster
        _, nearest = self._tree.query((q - self.lower) * self.scale, k=NEIGHBOURS, eps=1.0, workers=-1)
        out: np.ndarray = self._tree_free[nearest].sum(axis=1)
        return out


def settle_guided(
    odds: Odds,
    q: np.ndarray,
    groups: CellGroups,
    per_cell: int,
    *,
    spread: bool,
    rng: np.random.Generator,
    marked: np.ndarray,
    check: Callable[[np.ndarray, np.ndarray], int],
) -> int:
    """Collision-check samples of unmarked cells guided by the checks so far (:class:`Odds`).

    Cells are settled in waves, in a seeded random order, the least checked first. A wave looks at
    the next ``_LOOK`` unchecked samples of each of its cells: the hopeless ones (fewer than
    ``MIN_FREE`` of their nearest checked configurations free) are dropped, and the one with the most
    free neighbours is checked (ties: the first in the cell's order). The first waves are small
    (``_FIRST_WAVE`` cells, then at most as many cells as there are checks so far), so that later ones
    are guided everywhere in the joint box. A cell gets at most ``per_cell`` checks, and only its first
    ``_EXAMINE * per_cell`` samples are looked at.

    Args:
        odds: the checks so far (``odds.dropped`` counts the samples dropped).
        q: the samples ``(N, 4)`` [rad]; ``groups``: their unmarked cells.
        per_cell: largest number of checks per cell.
        spread: look at a cell's samples spread over them instead of the first ones.
        rng: draws the order in which the cells are settled.
        marked: the marked cells ``(n_cells,)``, as ``check`` updates them.
        check: checks the rows ``(n,)`` of ``q`` for their cells ``(n,)`` and marks the free ones; returns
            how many cells it marked.

    Returns:
        The number of newly marked cells.
    """
    order, cells, start, count = groups.order, groups.cells, groups.start, groups.count
    if not cells.size:
        return 0
    cell_of = np.repeat(np.arange(cells.size), count)
    rank = np.arange(order.size) - np.repeat(start, count)
    if spread:  # a cell's samples in the order (r * per_cell) mod n, then r: spread over its samples
        n = count[cell_of]
        order = order[np.lexsort((rank, np.where(n <= per_cell, rank, (rank * per_cell) % n), cell_of))]
    limit = np.minimum(count, _EXAMINE * per_cell)
    done = rank >= limit[cell_of]  # checked, dropped, or beyond the samples a cell may look at
    checked = np.zeros(cells.size, dtype=np.int64)
    priority = rng.permutation(cells.size)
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
        keep = free >= MIN_FREE
        done[at[~keep]] = True
        odds.dropped += int(np.count_nonzero(~keep))
        owner, at, free = owner[keep], at[keep], free[keep]
        if owner.size:
            best = np.lexsort((at, -free, owner))
            best = best[np.r_[True, owner[best][1:] != owner[best][:-1]]]
            who, pick = wave[owner[best]], order[at[best]]
            done[at[best]] = True
            checked[who] += 1
            new += check(cells[who], pick)
        left = np.add.reduceat(~done, start)  # samples a cell may still look at
        pending = pending[~marked[cells[pending]] & (checked[pending] < per_cell) & (left[pending] > 0)]
        pending = pending[np.lexsort((priority[pending], checked[pending]))]  # the least checked first
    return new
