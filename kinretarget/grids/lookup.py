"""Look-up tables: a mapping tabulated once per reachable demonstrator cell (003's cell correspondence)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from kinretarget.atomic import atomic_savez
from kinretarget.errors import InvalidInputError, MotionFileError
from kinretarget.files import read_versioned_npz, with_metadata
from kinretarget.grids.mappings import GridMapping, MappedPoints
from kinretarget.grids.reach import as_points
from kinretarget.options import MAPPINGS, MappingName, choice

__all__ = ["LookupTable"]

#: The file layout (:func:`kinretarget.files.with_metadata`); version 2: metadata as JSON, read by the helper.
FORMAT = "kinretarget-lookup-table"
FORMAT_VERSION = 2


@dataclass(frozen=True, eq=False)
class LookupTable:
    """A mapping tabulated once per reachable demonstrator cell: demonstrator cell -> imitator cell.

    Self-contained (it keeps the two grids' layouts, not the grids), so it can be saved and loaded.

    Attributes:
        mapping: name of the mapping it tabulates.
        meta: robot names, sides and grid keys of both grids.
        demo_origin, demo_resolution, demo_shape: the demonstrator grid's layout ([m], [m], cells).
        demo_cells: the reachable demonstrator cells ``(K, 3)``, in C order.
        imit_origin, imit_resolution, imit_shape: the imitator grid's layout.
        imit_cells: the reachable imitator cell of each demonstrator cell ``(K, 3)``.
        p_mapped: the mapped demonstrator cell centres before snapping ``(K, 3)`` [m].
        inside: whether each ``p_mapped`` lies in a reachable imitator cell ``(K,)``.
    """

    mapping: MappingName
    meta: dict[str, str]
    demo_origin: np.ndarray
    demo_resolution: float
    demo_shape: tuple[int, int, int]
    demo_cells: np.ndarray
    imit_origin: np.ndarray
    imit_resolution: float
    imit_shape: tuple[int, int, int]
    imit_cells: np.ndarray
    p_mapped: np.ndarray
    inside: np.ndarray

    @classmethod
    def build(cls, m: GridMapping) -> LookupTable:
        """Tabulate ``m`` over the centres of every reachable demonstrator cell."""
        res = m.map(m.demo.centres(), snap=True)
        return cls(
            mapping=m.name,
            meta={
                "demonstrator": m.demo.robot_name,
                "imitator": m.imit.robot_name,
                "side": m.side,
                "demo_key": m.demo.key,
                "imit_key": m.imit.key,
            },
            demo_origin=np.asarray(m.demo.origin, dtype=float),
            demo_resolution=m.demo.resolution,
            demo_shape=m.demo.shape,
            demo_cells=m.demo.cells.copy(),
            imit_origin=np.asarray(m.imit.origin, dtype=float),
            imit_resolution=m.imit.resolution,
            imit_shape=m.imit.shape,
            imit_cells=res.imit_cell,
            p_mapped=res.p_mapped,
            inside=res.inside,
        )

    @cached_property
    def _row(self) -> np.ndarray:
        rows = np.full(int(np.prod(self.demo_shape)), -1, dtype=np.int64)
        rows[np.ravel_multi_index(tuple(self.demo_cells.T), self.demo_shape)] = np.arange(len(self.demo_cells))
        return rows

    @cached_property
    def _tree(self) -> cKDTree:
        return cKDTree(self.demo_origin + (self.demo_cells + 0.5) * self.demo_resolution)

    def lookup(self, p_shoulder_wrist_demo: Any) -> MappedPoints:
        """Imitator targets (cell centres) for demonstrator wrist points ``(..., 3)`` [m].

        A point in an unreachable demonstrator cell (or outside the grid) uses the nearest reachable
        demonstrator cell (``demo_reachable`` is false for it).

        Raises:
            InvalidInputError: not an array of shape ``(..., 3)``, or NaN / infinite values.
        """
        P, lead = as_points(p_shoulder_wrist_demo, "p_shoulder_wrist_demo")
        cells = np.floor((P - self.demo_origin) / self.demo_resolution).astype(np.int64)
        ok = np.all((cells >= 0) & (cells < np.asarray(self.demo_shape)), axis=1)
        rows = np.full(P.shape[0], -1, dtype=np.int64)
        rows[ok] = self._row[np.ravel_multi_index(tuple(cells[ok].T), self.demo_shape)]
        reachable = rows >= 0
        if not reachable.all():
            _, rows[~reachable] = self._tree.query(P[~reachable])
        imit_cells = self.imit_cells[rows]
        return MappedPoints(
            p_shoulder=(self.imit_origin + (imit_cells + 0.5) * self.imit_resolution).reshape(*lead, 3),
            p_mapped=self.p_mapped[rows].reshape(*lead, 3),
            inside=self.inside[rows].reshape(lead),
            demo_cell=cells.reshape(*lead, 3),
            demo_reachable=reachable.reshape(lead),
            imit_cell=imit_cells.reshape(*lead, 3),
        )

    def save(self, path: str | Path) -> Path:
        """Write the table to ``path`` (``.npz``, atomically). Returns the path written."""
        p = Path(path)
        if p.suffix != ".npz":
            p = p.with_name(p.name + ".npz")
        meta = {
            "mapping": self.mapping,
            "tables": dict(sorted(self.meta.items())),
            "demo_resolution": float(self.demo_resolution),
            "demo_shape": [int(n) for n in self.demo_shape],
            "imit_resolution": float(self.imit_resolution),
            "imit_shape": [int(n) for n in self.imit_shape],
        }
        arrays = {
            "demo_origin": self.demo_origin,
            "demo_cells": self.demo_cells,
            "imit_origin": self.imit_origin,
            "imit_cells": self.imit_cells,
            "p_mapped": self.p_mapped,
            "inside": self.inside,
        }
        atomic_savez(p, with_metadata(FORMAT, FORMAT_VERSION, meta, arrays))
        return p

    @classmethod
    def load(cls, path: str | Path) -> LookupTable:
        """Read a table written by :meth:`save`.

        Raises:
            InvalidInputError: the file is missing, not a look-up table, or inconsistent.
        """
        p = Path(path)
        try:
            meta, arrays = read_versioned_npz(p, FORMAT, FORMAT_VERSION, "look-up table")
            table = _table(cls, meta, arrays)
        except MotionFileError as exc:
            raise InvalidInputError(str(exc)) from exc
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            raise InvalidInputError(f"{p} is not a readable kinretarget look-up table: {exc}") from exc
        if not (math.isfinite(table.demo_resolution) and table.demo_resolution > 0):
            raise InvalidInputError(f"{p}: demonstrator resolution {table.demo_resolution} is not a positive number")
        return table

    def __repr__(self) -> str:
        m = self.meta
        return (
            f"LookupTable({self.mapping}: {m.get('demonstrator')} -> {m.get('imitator')} {m.get('side')}, "
            f"{len(self.demo_cells)} cells, {self.inside.mean():.1%} inside)"
        )


def _table(cls: type[LookupTable], meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> LookupTable:
    """The table of a file's metadata and arrays, checked for consistent shapes and cells inside the grids."""
    demo_cells = np.asarray(arrays["demo_cells"], dtype=np.int64)
    imit_cells = np.asarray(arrays["imit_cells"], dtype=np.int64)
    p_mapped = np.asarray(arrays["p_mapped"], dtype=float)
    inside = np.asarray(arrays["inside"], dtype=bool)
    demo_shape = tuple(int(n) for n in meta["demo_shape"])
    imit_shape = tuple(int(n) for n in meta["imit_shape"])
    K = demo_cells.shape[0]
    if (
        demo_cells.shape != (K, 3)
        or imit_cells.shape != (K, 3)
        or p_mapped.shape != (K, 3)
        or inside.shape != (K,)
        or len(demo_shape) != 3
        or len(imit_shape) != 3
        or np.any((demo_cells < 0) | (demo_cells >= np.asarray(demo_shape)))
        or np.any((imit_cells < 0) | (imit_cells >= np.asarray(imit_shape)))
    ):
        raise ValueError("arrays of inconsistent shapes or cells outside the grids")
    return cls(
        mapping=choice("mapping", meta["mapping"], MAPPINGS),
        meta={str(k): str(v) for k, v in meta["tables"].items()},
        demo_origin=np.asarray(arrays["demo_origin"], dtype=float).reshape(3),
        demo_resolution=float(meta["demo_resolution"]),
        demo_shape=(demo_shape[0], demo_shape[1], demo_shape[2]),
        demo_cells=demo_cells,
        imit_origin=np.asarray(arrays["imit_origin"], dtype=float).reshape(3),
        imit_resolution=float(meta["imit_resolution"]),
        imit_shape=(imit_shape[0], imit_shape[1], imit_shape[2]),
        imit_cells=imit_cells,
        p_mapped=p_mapped,
        inside=inside,
    )
