"""What a grid build samples and bins: the cells of the reach ball, the quasi-random joint samples of
stage 1 (:func:`stage1_samples`), the 26-neighbourhood of marked cells, and samples grouped by cell."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from kinretarget.arms import Arm

__all__ = ["CellGroups", "ball_cells", "dilate", "group_by_cell", "stage1_samples"]


def ball_cells(origin: np.ndarray, shape: tuple[int, int, int], res: float, radius: float) -> np.ndarray:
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


def stage1_samples(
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


def dilate(a: np.ndarray) -> np.ndarray:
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


@dataclass(frozen=True)
class CellGroups:
    """Samples grouped by cell (:func:`group_by_cell`).

    Attributes:
        order: the samples' rows, cell by cell (in their order within a cell).
        cells: the cells, increasing; ``start``, ``count``: each cell's first position in ``order`` and its
            number of samples.
    """

    order: np.ndarray
    cells: np.ndarray
    start: np.ndarray
    count: np.ndarray


def group_by_cell(flat: np.ndarray) -> CellGroups:
    """Samples grouped by their cells ``flat (N,)`` (cells >= 0 only)."""
    order = np.argsort(flat, kind="stable")
    order = order[flat[order] >= 0]
    cells, start, count = np.unique(flat[order], return_index=True, return_counts=True)
    return CellGroups(order, cells, start, count)
