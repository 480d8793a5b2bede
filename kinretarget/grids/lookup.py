"""Look-up tables: a mapping tabulated once per reachable demonstrator cell (003's cell correspondence)."""

from __future__ import annotations

import json
import math
import zipfile
import zlib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from kinretarget.atomic import atomic_savez
from kinretarget.errors import InvalidInputError
from kinretarget.grids.mappings import GridMapping, MappedPoints
from kinretarget.grids.reach import as_points

__all__ = ["LookupTable"]

TABLE_FORMAT = 1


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

    mapping: str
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
        atomic_savez(
            p,
            {
                "format": np.array(TABLE_FORMAT),
                "mapping": np.array(self.mapping),
                "meta": np.array(json.dumps(self.meta, sort_keys=True)),
                "demo_origin": self.demo_origin,
                "demo_resolution": np.array(self.demo_resolution),
                "demo_shape": np.array(self.demo_shape),
                "demo_cells": self.demo_cells,
                "imit_origin": self.imit_origin,
                "imit_resolution": np.array(self.imit_resolution),
                "imit_shape": np.array(self.imit_shape),
                "imit_cells": self.imit_cells,
                "p_mapped": self.p_mapped,
                "inside": self.inside,
            },
        )
        return p

    @classmethod
    def load(cls, path: str | Path) -> LookupTable:
        """Read a table written by :meth:`save`.

        Raises:
            InvalidInputError: the file is missing, not a look-up table, or inconsistent.
        """
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                if int(z["format"]) != TABLE_FORMAT:
                    raise ValueError(f"format {int(z['format'])}, expected {TABLE_FORMAT}")
                demo_cells = np.asarray(z["demo_cells"], dtype=np.int64)
                imit_cells = np.asarray(z["imit_cells"], dtype=np.int64)
                p_mapped = np.asarray(z["p_mapped"], dtype=float)
                inside = np.asarray(z["inside"], dtype=bool)
                demo_shape = tuple(int(n) for n in z["demo_shape"])
                imit_shape = tuple(int(n) for n in z["imit_shape"])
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
                table = cls(
                    mapping=str(z["mapping"]),
                    meta={str(k): str(v) for k, v in json.loads(str(z["meta"])).items()},
                    demo_origin=np.asarray(z["demo_origin"], dtype=float).reshape(3),
                    demo_resolution=float(z["demo_resolution"]),
                    demo_shape=demo_shape,
                    demo_cells=demo_cells,
                    imit_origin=np.asarray(z["imit_origin"], dtype=float).reshape(3),
                    imit_resolution=float(z["imit_resolution"]),
                    imit_shape=imit_shape,
                    imit_cells=imit_cells,
                    p_mapped=p_mapped,
                    inside=inside,
                )
        except FileNotFoundError as exc:
            raise InvalidInputError(f"look-up table file {p} does not exist") from exc
        except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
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
