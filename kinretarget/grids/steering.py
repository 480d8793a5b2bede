"""Stage 3 of a grid build: witnesses steered into the open cells next to them by damped least squares
(:func:`frontier_pairs`, :func:`steer_targets`, :func:`steer`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from kinretarget.ik.geometry import screw_forward

if TYPE_CHECKING:
    from kinretarget.arms import Arm

__all__ = ["frontier_pairs", "steer", "steer_targets"]


def frontier_pairs(marked3: np.ndarray, open_: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The open cells next to marked ones, each with up to two of its marked neighbours (faces first, then
    edges, then corners).

    Args:
        marked3: the marked cells ``(nx, ny, nz)``.
        open_: the cells still open ``(nx, ny, nz)``.

    Returns:
        The open cells' indices ``(N, 3)`` and each one's marked neighbour as a flat cell ``(N,)``; ``None``
        where no open cell has a marked neighbour.
    """
    shape = marked3.shape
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
        return None
    return np.concatenate(targets_flat), np.concatenate(sources_flat)


def steer_targets(origin: np.ndarray, cells: np.ndarray, res: float) -> np.ndarray:
    """The three points each of the cells ``(N, 3)`` is aimed at, relative to the shoulder ``(3N, 3)`` [m]:
    its point nearest to the shoulder and its farthest point (both pulled 2 % of a cell towards the
    centre), then its centre; ``origin (3,)`` [m] is the grid's corner, ``res`` [m] its cell size."""
    lo = origin + cells * res
    hi = lo + res
    centre = lo + 0.5 * res
    near = np.clip(0.0, lo, hi)
    far = np.where(np.abs(lo) > np.abs(hi), lo, hi)
    out: np.ndarray = np.concatenate([centre + 0.98 * (near - centre), centre + 0.98 * (far - centre), centre])
    return out


def steer(
    arm: Arm,
    q: np.ndarray,
    target: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    res: float,
    iterations: int,
) -> np.ndarray:
    """Arm configurations ``q (N, 4)`` [rad] pulled towards wrist points ``target (N, 3)`` [m] (from the
    shoulder) by ``iterations`` damped Gauss-Newton steps: the screw model's positional Jacobian, damping
    ``res`` [m] (a cell), at most 0.5 rad per step, clipped to ``[lower, upper]`` [rad]."""
    damping2 = res**2
    for _ in range(iterations):
        W, _, J, _ = screw_forward(arm.geometry, q, jacobian=True)
        assert J is not None  # asked for
        e = target - (W - arm.shoulder)
        JJt = np.einsum("nij,nkj->nik", J, J) + damping2 * np.eye(3)
        dq = np.einsum("nji,nj->ni", J, np.linalg.solve(JJt, e[..., None])[..., 0])
        norm = np.linalg.norm(dq, axis=1, keepdims=True)
        dq *= np.minimum(1.0, 0.5 / np.maximum(norm, 1e-12))  # at most 0.5 rad per step
        q = np.clip(q + dq, lower, upper)
    return q
