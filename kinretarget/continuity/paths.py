"""The shortest path over a window's candidates (dynamic programming, :func:`shortest_path`), and the
shortest one free of self-collision, checked lazily (:func:`free_path`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from kinretarget.continuity.candidates import WindowCandidates
from kinretarget.continuity.kernels import step_table, viterbi

__all__ = ["free_path", "path_over", "shortest_path", "step_costs"]


def step_costs(
    cand: np.ndarray,
    q_before: np.ndarray | None,
    step_limits: np.ndarray,
    jump_steps: np.ndarray,
    overspeed_weight: float,
    jump_weight: float,
) -> np.ndarray:
    """The cost of every step between a window's candidates ``cand (L, K, 4)`` [rad] (from ``q_before (4,)``
    [rad] into the first frame; ``None``: a free start), as :func:`~kinretarget.continuity.kernels.step_table`
    ``(L, K, K)``: computed once per window, shared by the shortest paths of its lazy collision checks.

    Args:
        cand: the candidates ``(L, K, 4)`` [rad].
        q_before: the pose before the window ``(4,)`` [rad] (``None``: a free start).
        step_limits: row ``t`` bounds the step into frame ``t`` ``(L, 4)`` [rad].
        jump_steps: the smallest jump into each frame ``(L,)`` [rad].
        overspeed_weight, jump_weight: the step cost's weights (:class:`~kinretarget.continuity.ContinuityPlanner`).
    """
    before = np.zeros(4) if q_before is None else np.ascontiguousarray(q_before, dtype=float)
    table: np.ndarray = step_table(
        np.ascontiguousarray(cand), before, q_before is not None, np.ascontiguousarray(step_limits),
        np.ascontiguousarray(jump_steps, dtype=float), float(overspeed_weight), float(jump_weight),
    )  # fmt: skip
    return table


def path_over(node: np.ndarray, table: np.ndarray, has_before: bool) -> np.ndarray:
    """The cheapest path over ``node (L, K)`` costs (inf: not a node) with the steps' costs ``table``
    (:func:`step_costs`; ``has_before``: its first row holds the steps into the first frame). Ties go to the
    lower index. Returns the chosen candidate per frame ``(L,)``."""
    path: np.ndarray = viterbi(np.ascontiguousarray(node), table, has_before)
    return path


def shortest_path(
    node: np.ndarray,
    cand: np.ndarray,
    q_before: np.ndarray | None,
    step_limits: np.ndarray,
    jump_steps: np.ndarray,
    overspeed_weight: float,
    jump_weight: float,
) -> np.ndarray:
    """Dynamic programming over ``node (L, K)`` costs (inf: not a node) and candidates ``cand (L, K, 4)``
    [rad], from ``q_before (4,)`` [rad] (``None``: a free start): :func:`path_over` the :func:`step_costs`.

    Returns:
        The chosen candidate per frame ``(L,)``.
    """
    table = step_costs(cand, q_before, step_limits, jump_steps, overspeed_weight, jump_weight)
    return path_over(node, table, q_before is not None)


def free_path(
    node: np.ndarray,
    shortest: Callable[[np.ndarray], np.ndarray],
    window: WindowCandidates,
    frames: np.ndarray,
    idx: np.ndarray,
    query: Callable[[np.ndarray], np.ndarray],
) -> np.ndarray:
    """The ``shortest`` path over ``node (L, K)`` whose nodes are free of self-collision.

    Collisions are checked lazily: only the nodes of the current shortest path, until it is free (most
    candidates are; checking every one would cost more than all the rest). ``window.valid`` and
    ``window.checked`` are updated, and ``node`` (a collision makes its node inf).

    Args:
        node: the nodes' costs ``(L, K)``, inf where ``window.valid`` is false.
        shortest: the shortest path over costs ``(L, K)`` (:func:`shortest_path`).
        window: the candidates.
        frames: the full configurations the arm's candidates are checked in ``(L, nq)`` [rad].
        idx: the arm's joints in a configuration ``(4,)``.
        query: true per row where configurations ``(N, nq)`` collide (a batch: the new nodes of a path at once).
    """
    rows = np.arange(node.shape[0])
    while True:
        path = shortest(node)
        new = ~window.checked[rows, path]
        if not new.any():
            return path
        t_new = rows[new]
        full = frames[t_new].copy()
        full[:, idx] = window.q[t_new, path[new]]
        hit = np.asarray(query(np.ascontiguousarray(full)), dtype=bool)
        window.checked[t_new, path[new]] = True
        window.valid[t_new[hit], path[new][hit]] = False
        node[t_new[hit], path[new][hit]] = np.inf
