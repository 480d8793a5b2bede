"""mink (QP differential IK) timing baseline for the analytic IK benchmark."""

from __future__ import annotations

import time
from collections.abc import Sequence

import mujoco
import numpy as np
import numpy.typing as npt

from kinretarget.ik.mink_backend import MinkPointIK


def time_mink(
    mj_model: mujoco.MjModel,
    joint_names: Sequence[str],
    body_name: str,
    point: npt.ArrayLike,
    targets: npt.ArrayLike,
    q_init: npt.ArrayLike,
    *,
    tol: float = 1e-6,
    max_iters: int = 200,
) -> dict[str, float]:
    """Time :class:`MinkPointIK` on a batch of point targets, each solved from ``q_init``.

    The IK is built (names resolved, limits set up) before the clock starts, so only solves are timed.

    Args:
        mj_model: MuJoCo model.
        joint_names: the arm joints that move.
        body_name: body carrying the point.
        point: the point in ``body_name``'s frame [m], shape (3,).
        targets: world targets [m], shape (N, 3).
        q_init: start arm configuration for every solve [rad], shape (n,).
        tol: position tolerance counted as success [m].
        max_iters: QP step budget per solve.

    Returns:
        ``solves_per_s``, ``us_per_solve`` (mean wall time [µs]), ``failures`` (solves ending above
        ``tol``), ``mean_iterations`` (QP steps per solve) and ``n`` (number of targets).
    """
    ik = MinkPointIK(mj_model, joint_names, body_name, np.asarray(point, dtype=float))
    targets_arr = np.asarray(targets, dtype=float).reshape(-1, 3)
    start = np.asarray(q_init, dtype=float)
    n = len(targets_arr)
    if n == 0:
        raise ValueError("targets is empty")
    iterations = np.empty(n)
    errors = np.empty(n)
    clock = time.perf_counter()
    for i, target in enumerate(targets_arr):
        _, iterations[i], errors[i] = ik.solve(target, start, tol=tol, max_iters=max_iters)
    elapsed = time.perf_counter() - clock
    return {
        "solves_per_s": n / elapsed,
        "us_per_solve": elapsed / n * 1e6,
        "failures": int(np.count_nonzero(errors > tol)),
        "mean_iterations": float(iterations.mean()),
        "n": n,
    }
