"""Reachable-space grids and the demonstrator -> imitator mappings of seed 003 §4.4.

- :func:`reach_grid` builds (or loads from the cache) the :class:`ReachGrid` of one arm: the cells of a
  cube about the shoulder that the wrist reaches with a valid pose, in the shoulder frame.
- :func:`mapping` builds a USM or NUSM :class:`GridMapping` between a demonstrator's and an imitator's
  grid; :class:`LookupTable` tabulates one per demonstrator cell.
- :func:`load_pair` reads a bundled pair spec from ``grids/``; :func:`pair_mapping` builds its mapping.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from kinretarget.grids.cache import cache_dir, grid_key, reach_grid
from kinretarget.grids.lookup import LookupTable
from kinretarget.grids.mappings import GridMapping, MappedPoints, UniformScaleMapping
from kinretarget.grids.nusm import DirectionTable, NonUniformScaleMapping, NusmDetail
from kinretarget.grids.reach import BuildStats, RadialReach, ReachGrid
from kinretarget.grids.registry import list_mappings, mapping
from kinretarget.grids.spec import GridSpec, NusmParams, PairSpec, list_pairs, load_pair, reach_bound
from kinretarget.options import MappingName, Side

if TYPE_CHECKING:
    from kinretarget.robots import Robot

__all__ = [
    "BuildStats",
    "DirectionTable",
    "GridMapping",
    "GridSpec",
    "LookupTable",
    "MappedPoints",
    "NonUniformScaleMapping",
    "NusmDetail",
    "NusmParams",
    "PairSpec",
    "RadialReach",
    "ReachGrid",
    "UniformScaleMapping",
    "cache_dir",
    "grid_key",
    "list_mappings",
    "list_pairs",
    "load_pair",
    "mapping",
    "pair_mapping",
    "reach_bound",
    "reach_grid",
]


def pair_mapping(
    pair: PairSpec,
    side: Side,
    name: MappingName | None = None,
    demonstrator: Robot | None = None,
    imitator: Robot | None = None,
    *,
    cache: bool = True,
    progress: bool = True,
) -> GridMapping:
    """The mapping of a pair for one arm: both grids (cached) and the pair's default mapping.

    Args:
        pair: the pair spec (:func:`load_pair`).
        side: the arm.
        name: the mapping (default ``pair.default_mapping``).
        demonstrator, imitator: the robots, if already loaded (default: loaded by name).
        cache: use the grid cache.
        progress: show progress bars while building grids.

    Raises:
        UnknownNameError: unknown mapping name, or a robot without arm ``side``.
    """
    from kinretarget.robots import load_robot

    demo_robot = load_robot(pair.demonstrator) if demonstrator is None else demonstrator
    imit_robot = load_robot(pair.imitator) if imitator is None else imitator
    demo = reach_grid(demo_robot, side, pair.demonstrator_grid, cache=cache, progress=progress)
    imit = reach_grid(imit_robot, side, pair.imitator_grid, cache=cache, progress=progress)
    chosen = pair.default_mapping if name is None else name
    return mapping(chosen, demo, imit, pair.nusm if chosen == "nusm" else None)
