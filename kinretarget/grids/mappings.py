"""Demonstrator -> imitator mappings between reachable-space grids (003 §4.4): the base and USM.

Both mappings take wrist points in the demonstrator's shoulder frame and return points in the imitator's
shoulder frame (x forward, y left, z up; see :mod:`kinretarget.grids.reach`), snapped to the nearest
reachable imitator cell (:class:`MappedPoints`):

- :class:`UniformScaleMapping` (USM): scale by the ratio of the stretched-arm lengths
  ``(l1 + l2)_imitator / (l1 + l2)_demonstrator``, then take the nearest reachable cell.
- :class:`~kinretarget.grids.nusm.NonUniformScaleMapping` (NUSM): a transformation between the *shapes*
  of the two reachable spaces (:mod:`kinretarget.grids.nusm`).

:func:`kinretarget.grids.mapping` builds either by name; :class:`~kinretarget.grids.lookup.LookupTable`
tabulates one per demonstrator cell.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.grids.reach import ReachGrid, as_points
from kinretarget.options import MappingName

__all__ = ["GridMapping", "MappedPoints", "UniformScaleMapping"]


@dataclass(frozen=True)
class MappedPoints:
    """Imitator targets for demonstrator wrist points; every field has the batch's leading shape.

    Attributes:
        p_shoulder: imitator wrist points in its shoulder frame ``(..., 3)`` [m]: the nearest reachable cell
            centre (``snap=True``), or the mapped point itself when it lies in a reachable cell (continuous
            mode) and else the nearest reachable cell centre.
        p_mapped: the mapped point before snapping ``(..., 3)`` [m].
        inside: whether ``p_mapped`` lies in a reachable imitator cell ``(...)``; where it does not, the
            target was moved to the nearest reachable cell.
        demo_cell: the demonstrator cell of each input point ``(..., 3)`` (may lie outside its grid).
        demo_reachable: whether the input point lies in a reachable demonstrator cell ``(...)``.
        imit_cell: the reachable imitator cell of ``p_shoulder`` ``(..., 3)``.
    """

    p_shoulder: np.ndarray
    p_mapped: np.ndarray
    inside: np.ndarray
    demo_cell: np.ndarray
    demo_reachable: np.ndarray
    imit_cell: np.ndarray

    @property
    def inside_share(self) -> float:
        """Fraction of points whose mapped point lies in a reachable imitator cell (1.0 for no points)."""
        return float(self.inside.mean()) if self.inside.size else 1.0


def _snap(imit: ReachGrid, mapped: np.ndarray, snap: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Targets, inside flags and imitator cells of mapped points ``(N, 3)`` [m]."""
    inside = imit.contains(mapped)
    cells = imit.nearest_cell(mapped)  # a point in a reachable cell keeps its own cell
    centres = imit.centre_of(cells)
    target = centres if snap else np.where(inside[:, None], mapped, centres)
    return target, inside, cells


class GridMapping(abc.ABC):
    """A mapping from a demonstrator's grid to an imitator's grid (same arm side).

    Subclasses implement :meth:`transform`, the continuous geometric transformation; :meth:`map` adds
    the snapping to reachable imitator cells.

    Attributes:
        name: registry name.
        demo: the demonstrator's grid.
        imit: the imitator's grid.
    """

    name: ClassVar[MappingName]

    def __init__(self, demo: ReachGrid, imit: ReachGrid) -> None:
        if not (isinstance(demo, ReachGrid) and isinstance(imit, ReachGrid)):
            raise InvalidInputError("a mapping is built from two ReachGrid objects (demonstrator, imitator)")
        if demo.side != imit.side:
            raise InvalidInputError(
                f"the demonstrator grid is of the {demo.side} arm and the imitator grid of the {imit.side} arm; "
                "map an arm onto the same side"
            )
        if demo.n_reachable == 0 or imit.n_reachable == 0:
            raise InvalidInputError("a grid without reachable cells cannot be mapped")
        self.demo = demo
        self.imit = imit

    @property
    def side(self) -> str:
        """The arm side."""
        return self.demo.side

    @abc.abstractmethod
    def transform(self, p_shoulder_demo: np.ndarray) -> np.ndarray:
        """The mapped points ``(N, 3)`` [m] (imitator shoulder frame) of demonstrator points ``(N, 3)`` [m]."""

    def map(self, p_shoulder_wrist_demo: Any, *, snap: bool = True) -> MappedPoints:
        """Map demonstrator wrist points into the imitator's reachable space.

        Args:
            p_shoulder_wrist_demo: demonstrator wrists in its shoulder frame ``(..., 3)`` [m].
            snap: return reachable cell centres (default); ``False`` is the continuous mode: the mapped
                point itself where it lies in a reachable cell, else the nearest reachable cell centre.

        Raises:
            InvalidInputError: not an array of shape ``(..., 3)``, or NaN / infinite values.
        """
        P, lead = as_points(p_shoulder_wrist_demo, "p_shoulder_wrist_demo")
        mapped = self.transform(P)
        target, inside, cells = _snap(self.imit, mapped, snap)
        demo_cell = self.demo.cell_of(P)
        return MappedPoints(
            p_shoulder=target.reshape(*lead, 3),
            p_mapped=mapped.reshape(*lead, 3),
            inside=inside.reshape(lead),
            demo_cell=demo_cell.reshape(*lead, 3),
            demo_reachable=self.demo.is_reachable(demo_cell).reshape(lead),
            imit_cell=cells.reshape(*lead, 3),
        )

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}({self.demo.robot_name} {self.demo.side} -> {self.imit.robot_name} {self.imit.side})"
        )


class UniformScaleMapping(GridMapping):
    """USM (003 §4.4): scale by the ratio of the stretched-arm lengths, then snap.

    Attributes:
        scale: ``(l1 + l2)_imitator / (l1 + l2)_demonstrator``.
    """

    name = "usm"

    def __init__(self, demo: ReachGrid, imit: ReachGrid) -> None:
        super().__init__(demo, imit)
        self.scale = imit.stretched_length / demo.stretched_length

    def transform(self, p_shoulder_demo: np.ndarray) -> np.ndarray:
        out: np.ndarray = np.asarray(p_shoulder_demo, dtype=float) * self.scale
        return out
