"""The reachable-space grid of one arm (003 §4.4, Fig. 5b-c) and its queries.

Frame. A grid is expressed in the arm's **shoulder frame**: origin at ``Arm.shoulder`` (the shoulder
centre in the world at the neutral posture), axes the robot's world axes at its neutral posture (x
forward, y left, z up). A wrist at ``p_world`` is at ``p_shoulder = p_world - arm.shoulder``.

Reachable. A cell is reachable when some *valid* arm pose puts the wrist in it: every arm joint inside
its limits and the arm free of self-collision under the robot's default checker
(:class:`~kinretarget.collision.SelfCollision`, convex hulls and the spec's margin), the rest of the body,
the other arm included, at the neutral posture. One such pose, the cell's *witness*, is kept per cell
(not by the grids the library ships, which keep the cells only: 2 MB -> 6 kB a grid).
Grids are built by :mod:`kinretarget.grids.build` and cached by :mod:`kinretarget.grids.cache`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from kinretarget.errors import InvalidInputError
from kinretarget.grids.spec import GridSpec
from kinretarget.options import Side

__all__ = ["BuildStats", "RadialReach", "ReachGrid", "as_points"]


def as_points(p: Any, name: str = "points") -> tuple[np.ndarray, tuple[int, ...]]:
    """``p (..., 3)`` [m] as a float ``(N, 3)`` array and its leading shape.

    Raises:
        InvalidInputError: not numbers of shape ``(..., 3)``, or NaN / infinite entries.
    """
    try:
        a = np.asarray(p, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be numbers of shape (..., 3) [m]: {exc}") from exc
    if a.ndim == 0 or a.shape[-1] != 3:
        raise InvalidInputError(f"{name} must have shape (..., 3) [m], got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InvalidInputError(f"{name} contain NaN or infinite values")
    return a.reshape(-1, 3), a.shape[:-1]


@dataclass(frozen=True)
class RadialReach:
    """Reach along rays from the shoulder.

    Attributes:
        r_in: smallest reachable distance along each ray ``(M,)`` [m] (0 where ``hit`` is false).
        r_out: largest reachable distance along each ray ``(M,)`` [m] (0 where ``hit`` is false).
        hit: whether the ray passes through any reachable cell ``(M,)``.
    """

    r_in: np.ndarray
    r_out: np.ndarray
    hit: np.ndarray


@dataclass(frozen=True)
class BuildStats:
    """How a grid was built: stage-1 samples, stage-2 samples and rounds, collision checks, seconds."""

    samples: int
    refine_samples: int
    rounds: int
    collision_checks: int
    seconds: float


@dataclass(frozen=True, eq=False)
class ReachGrid:
    """The reachable cells of one arm, in its shoulder frame (see the module docstring).

    Attributes:
        robot_name: the robot.
        side: ``"left"`` or ``"right"``.
        spec: the grid spec it was built with.
        origin: corner of cell ``(0, 0, 0)`` in the shoulder frame ``(3,)`` [m].
        shape: cells per axis ``(nx, ny, nz)``.
        reachable: ``(nx, ny, nz)`` booleans.
        witness: one valid arm pose per reachable cell ``(K, 4)`` [rad], in the order of :attr:`cells`;
            ``None`` for a shipped grid (:func:`kinretarget.grids.cache.reach_grid` with ``shipped=True``).
        upper_arm_length: ``l1`` [m]; ``forearm_length``: ``l2`` [m].
        max_reach: an upper bound of the shoulder-to-wrist distance [m] (:func:`reach_bound`).
        key: the cache key (hash of everything the grid depends on).
        stats: how it was built.
    """

    robot_name: str
    side: Side
    spec: GridSpec
    origin: np.ndarray
    shape: tuple[int, int, int]
    reachable: np.ndarray
    witness: np.ndarray | None
    upper_arm_length: float
    forearm_length: float
    max_reach: float
    key: str = ""
    stats: BuildStats | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        shape = tuple(int(n) for n in self.shape)
        if len(shape) != 3 or np.shape(self.reachable) != shape or np.shape(self.origin) != (3,):
            raise InvalidInputError(
                f"a ReachGrid needs a 3-D reachable array of its shape {self.shape} and a 3-vector origin"
            )
        if self.witness is not None and np.shape(self.witness) != (int(np.count_nonzero(self.reachable)), 4):
            raise InvalidInputError(
                f"a ReachGrid needs one witness pose (4 values) per reachable cell, got {np.shape(self.witness)} "
                f"for {int(np.count_nonzero(self.reachable))} cells"
            )
        # the arrays are the grid: read-only, so that the lazily built KD-tree cannot go stale
        for name in ("origin", "reachable", "witness"):
            if getattr(self, name) is None:
                continue
            a = np.array(getattr(self, name), dtype=bool if name == "reachable" else float)
            a.flags.writeable = False
            object.__setattr__(self, name, a)
        object.__setattr__(self, "shape", shape)

    @property
    def resolution(self) -> float:
        """Cell edge [m]."""
        return self.spec.resolution

    @property
    def n_reachable(self) -> int:
        """Number of reachable cells ``K``."""
        return int(self._flat.size)

    @property
    def volume(self) -> float:
        """Volume of the reachable cells [m³]."""
        return self.n_reachable * self.resolution**3

    @property
    def stretched_length(self) -> float:
        """``l1 + l2`` [m], the length of the stretched arm (003's USM scale)."""
        return self.upper_arm_length + self.forearm_length

    @cached_property
    def cells(self) -> np.ndarray:
        """Indices of the reachable cells ``(K, 3)``, in C order."""
        return np.argwhere(self.reachable)

    @cached_property
    def _flat(self) -> np.ndarray:
        return np.flatnonzero(self.reachable)

    @cached_property
    def _tree(self) -> cKDTree:
        # built once, on the first nearest-cell query
        return cKDTree(self.centres())

    def centres(self) -> np.ndarray:
        """Centres of the reachable cells ``(K, 3)`` in the shoulder frame [m], in the order of :attr:`cells`."""
        out: np.ndarray = self.origin + (self.cells + 0.5) * self.resolution
        return out

    def centre_of(self, cells: np.ndarray) -> np.ndarray:
        """Centres ``(N, 3)`` [m] of cells ``(N, 3)`` (any cells, reachable or not)."""
        out: np.ndarray = self.origin + (np.asarray(cells) + 0.5) * self.resolution
        return out

    def cell_of(self, p_shoulder: Any) -> np.ndarray:
        """The cell index of each point ``(..., 3)`` [m] (shoulder frame), as ``(..., 3)`` integers.

        Points outside the bounds get indices outside ``[0, shape)``.
        """
        P, lead = as_points(p_shoulder, "p_shoulder")
        cells = np.floor((P - self.origin) / self.resolution).astype(np.int64)
        return cells.reshape(*lead, 3)

    def in_bounds(self, cells: np.ndarray) -> np.ndarray:
        """Whether each cell index ``(..., 3)`` lies inside the grid ``(...)``."""
        c = np.asarray(cells)
        out: np.ndarray = np.all((c >= 0) & (c < np.asarray(self.shape)), axis=-1)
        return out

    def is_reachable(self, cells: np.ndarray) -> np.ndarray:
        """Whether each cell index ``(..., 3)`` is a reachable cell (``False`` outside the bounds) ``(...)``."""
        c = np.asarray(cells, dtype=np.int64)
        ok = self.in_bounds(c)
        out = np.zeros(ok.shape, dtype=bool)
        inside = c[ok]
        out[ok] = self.reachable[inside[:, 0], inside[:, 1], inside[:, 2]]
        return out

    def contains(self, p_shoulder: Any) -> np.ndarray:
        """Whether each point ``(..., 3)`` [m] lies in a reachable cell; points outside the bounds do not."""
        return self.is_reachable(self.cell_of(p_shoulder))

    def nearest_cell(self, p_shoulder: Any) -> np.ndarray:
        """The reachable cell whose centre is nearest to each point ``(..., 3)`` [m], as ``(..., 3)`` indices.

        A point in a reachable cell gets its own cell (the cells of a cubic lattice are its Voronoi cells).
        """
        P, lead = as_points(p_shoulder, "p_shoulder")
        if self.n_reachable == 0:
            raise InvalidInputError(f"{self!r} has no reachable cell to snap to")
        cells = np.floor((P - self.origin) / self.resolution).astype(np.int64)
        own = self.is_reachable(cells)
        if not np.all(own):
            _, k = self._tree.query(P[~own])
            cells[~own] = self.cells[k]
        return cells.reshape(*lead, 3)

    def nearest(self, p_shoulder: Any) -> np.ndarray:
        """The nearest reachable cell centre ``(..., 3)`` [m] to each point ``(..., 3)`` [m]."""
        return self.centre_of(self.nearest_cell(p_shoulder))

    def witness_of(self, cells: np.ndarray) -> np.ndarray:
        """The witness arm pose ``(N, 4)`` [rad] of reachable cells ``(N, 3)``.

        Raises:
            InvalidInputError: a cell is not reachable, or the grid keeps no witnesses (a shipped grid).
        """
        if self.witness is None:
            raise InvalidInputError(
                f"the {self.robot_name} {self.side} grid is a shipped one and keeps no witness poses; build it with "
                "reach_grid(robot, side, spec, shipped=False) to have them"
            )
        c = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
        ok = self.is_reachable(c)
        if not np.all(ok):
            raise InvalidInputError(f"cells {c[~ok][:3].tolist()} are not reachable cells of this grid")
        flat = np.ravel_multi_index(tuple(c.T), self.shape)
        result: np.ndarray = self.witness[np.searchsorted(self._flat, flat)]
        return result

    def ray_profile(self, u: Any, step: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Which samples along rays from the shoulder lie in reachable cells.

        Args:
            u: directions ``(M, 3)`` (normalised here).
            step: sampling step along the rays [m] (default a quarter cell).

        Returns:
            ``(r, hit)``: sample distances ``(K,)`` [m] (``step / 2, 3 step / 2, ...`` up to the farthest
            point a reachable cell can have) and ``hit (M, K)``.
        """
        U, _ = as_points(u, "directions")
        norm = np.linalg.norm(U, axis=1, keepdims=True)
        if np.any(norm < 1e-12):
            raise InvalidInputError("directions must be non-zero vectors")
        h = 0.25 * self.resolution if step is None else float(step)
        if not (math.isfinite(h) and h > 0):
            raise InvalidInputError(f"step must be a positive distance [m], got {step}")
        r = np.arange(0.5 * h, self.max_reach + math.sqrt(3.0) * self.resolution, h)
        cells = np.floor(((U / norm)[:, None, :] * r[None, :, None] - self.origin) / self.resolution)
        return r, self.is_reachable(cells.astype(np.int64))

    def reach_along(self, u: Any, step: float | None = None) -> RadialReach:
        """Smallest and largest reachable distance along rays from the shoulder.

        Args:
            u: directions ``(M, 3)`` (normalised here).
            step: sampling step along the rays [m] (default a quarter cell).

        Returns:
            Per ray the first and last sample distance that falls in a reachable cell [m].
        """
        r, hit = self.ray_profile(u, step)
        any_hit = hit.any(axis=1)
        first = np.argmax(hit, axis=1)
        last = r.size - 1 - np.argmax(hit[:, ::-1], axis=1)
        hits: np.ndarray = np.asarray(any_hit, dtype=bool)
        return RadialReach(r_in=np.where(hits, r[first], 0.0), r_out=np.where(hits, r[last], 0.0), hit=hits)

    def __repr__(self) -> str:
        return (
            f"ReachGrid({self.robot_name!r}, {self.side!r}, {self.resolution:g} m, shape={self.shape}, "
            f"reachable={self.n_reachable}, volume={self.volume:.3f} m³)"
        )
