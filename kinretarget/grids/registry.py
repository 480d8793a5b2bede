"""The registry of mappings by name: :func:`list_mappings` and the :func:`mapping` factory."""

from __future__ import annotations

from collections.abc import Callable

from kinretarget.errors import InvalidInputError
from kinretarget.grids.mappings import GridMapping, UniformScaleMapping
from kinretarget.grids.nusm import NonUniformScaleMapping
from kinretarget.grids.reach import ReachGrid
from kinretarget.grids.spec import MAPPING_NAMES, NusmParams
from kinretarget.options import MAPPINGS, MappingName, choice

__all__ = ["MAPPING_NAMES", "list_mappings", "mapping"]

_REGISTRY: dict[str, Callable[..., GridMapping]] = {
    "nusm": NonUniformScaleMapping,
    "usm": UniformScaleMapping,
}
assert tuple(_REGISTRY) == MAPPING_NAMES  # the pair-file validation uses the same names


def list_mappings() -> list[str]:
    """Names of the mappings, sorted."""
    return list(_REGISTRY)


def mapping(
    name: MappingName, demo_grid: ReachGrid, imit_grid: ReachGrid, params: NusmParams | None = None
) -> GridMapping:
    """Build the mapping called ``name`` (see :func:`list_mappings`) between two grids.

    Args:
        name: ``"nusm"`` or ``"usm"``.
        demo_grid: the demonstrator's grid; ``imit_grid``: the imitator's grid, same arm side.
        params: NUSM parameters (NUSM only).

    Raises:
        UnknownNameError: no mapping has that name (the message lists them).
        InvalidInputError: the grids are of different sides, or ``params`` given to a mapping without any.
    """
    name = choice("mapping", name, MAPPINGS)
    if name == "nusm":
        return NonUniformScaleMapping(demo_grid, imit_grid, params)
    if params is not None:
        raise InvalidInputError(f"mapping {name!r} takes no parameters, got {params!r}")
    return _REGISTRY[name](demo_grid, imit_grid)
