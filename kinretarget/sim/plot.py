"""Planned vs realised motion as a PNG, in the manner of seed 004 Fig. 5-13.

Left: joint angles over time, planned (dashed) and realised (solid), each joint's largest tracking error
marked at its frame and the self-collision contacts shaded. Right: each hand's path seen from the front
(the y-z plane of the kinretarget world, the plane a watcher facing the robot sees), planned and
realised: gravity sag and the compressed vertical range of a soft arm show here.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.viz import save_figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from matplotlib.gridspec import SubplotSpec

    from kinretarget.sim.report import Execution

__all__ = ["plot_execution"]


def _default_joints(execution: Execution, n: int) -> list[str]:
    """The ``n`` joints that move most in the plan (largest range), in trajectory order."""
    names = execution.planned.joint_names
    P = execution.planned.positions
    if not names:
        return []
    span = np.ptp(P, axis=0)
    keep = sorted(np.argsort(-span, kind="stable")[:n].tolist())
    return [names[i] for i in keep]


def _check_joints(execution: Execution, joints: Sequence[str] | None, max_joints: int) -> list[str]:
    """The joints to plot: ``joints``, or the ``max_joints`` that move most in the plan; checked."""
    if max_joints < 1:
        raise InvalidInputError(f"max_joints must be >= 1, got {max_joints}")
    chosen = list(joints) if joints is not None else _default_joints(execution, max_joints)
    names = execution.planned.joint_names
    for name in chosen:
        if name not in names:
            raise UnknownNameError("joint", name, names, hint=f"the trajectory executed on {execution.robot!r}")
    return chosen


def _contact_spans(execution: Execution) -> list[tuple[float, float]]:
    """The self-collision contacts ``(start, end)`` [s], where they overlap the trajectory's time span."""
    t = execution.planned.time
    return [
        (max(c.time, float(t[0])), min(c.time + c.duration, float(t[-1])))
        for c in execution.contacts
        if c.time < t[-1] and c.time + c.duration > t[0]
    ]


def _plot_joints(fig: Figure, cells: Sequence[SubplotSpec], execution: Execution, chosen: list[str]) -> None:
    """One panel per joint: planned dashed, realised solid, the largest error marked, the contacts shaded."""
    t = execution.planned.time
    names = execution.planned.joint_names
    worst = dict(zip(names, execution._joint_max_frames().tolist(), strict=True))
    spans = _contact_spans(execution)
    first = None
    for row, name in enumerate(chosen):
        col = names.index(name)
        ax = fig.add_subplot(cells[row], sharex=first)
        first = first or ax
        for k, (a, b) in enumerate(spans):
            ax.axvspan(a, b, color="C3", alpha=0.12, lw=0, label="self-collision contact" if k == 0 else None)
        ax.plot(t, execution.planned.positions[:, col], "--", color="0.35", label="planned")
        ax.plot(t, execution.realised.positions[:, col], "-", color="C0", label="realised")
        f = int(worst[name])
        ax.plot(t[f], execution.realised.positions[f, col], "x", color="C3", ms=6, label=f"max error (frame {f})")
        ax.set_ylabel(f"{name}\n[rad]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7, loc="best")
        if row == len(cells) - 1:
            ax.set_xlabel("time [s]")


def _plot_hands(fig: Figure, cell: SubplotSpec, execution: Execution) -> None:
    """Each hand's path seen from the front (the world's y-z plane), planned dashed and realised solid."""
    sides = list(execution.hand_planned)
    hand_grid = cell.subgridspec(len(sides), 1)
    for k, side in enumerate(sides):
        ax = fig.add_subplot(hand_grid[k, 0])
        planned, realised = execution.hand_planned[side], execution.hand_realised[side]
        ax.plot(planned[:, 1], planned[:, 2], "--", color="0.35", label="planned")
        ax.plot(realised[:, 1], realised[:, 2], "-", color="C3", label="realised")
        ax.plot(planned[0, 1], planned[0, 2], "o", color="0.35", markersize=3)
        ax.set_aspect("equal", adjustable="datalim")
        # seen from the front, the robot's left (+y) is on the watcher's right
        ax.invert_xaxis()
        ax.set_title(
            f"{side} hand, front view: RMS {1000 * execution.hand_rms[side]:.1f} mm, "
            f"max {1000 * execution.hand_max[side]:.1f} mm",
            fontsize=8,
        )
        ax.set_xlabel("y [m]", fontsize=8)
        ax.set_ylabel("z [m]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7, loc="best")


def plot_execution(
    execution: Execution, path: str | Path, *, joints: Sequence[str] | None = None, max_joints: int = 8
) -> Path:
    """Write a PNG of planned vs realised joints and hand paths (atomically: a temporary file, then a rename).

    Args:
        execution: the report of :func:`kinretarget.sim.execute`.
        path: the PNG file to write.
        joints: joints to plot (default: the ``max_joints`` that move most in the plan).
        max_joints: how many joints to plot by default.

    Returns:
        The path written.

    Raises:
        UnknownNameError: ``joints`` names a joint the trajectory does not have.
        InvalidInputError: ``max_joints`` < 1.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    chosen = _check_joints(execution, joints, max_joints)
    n_rows = max(len(chosen), 1)
    fig = Figure(figsize=(12.0, max(4.0, 1.6 * n_rows)), layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(n_rows, 2, width_ratios=[1.6, 1.0])
    _plot_joints(fig, [grid[row, 0] for row in range(len(chosen))], execution, chosen)
    if execution.hand_planned:
        _plot_hands(fig, grid[:, 1], execution)
    control = execution.settings.get("control", {})
    fig.suptitle(
        f"{execution.robot}: planned vs realised ({control.get('mode', '?')} control, "
        f"gravity {'on' if execution.settings.get('gravity', True) else 'off'}, "
        f"{'feasible' if execution.feasible else 'not feasible'})",
        fontsize=10,
    )
    return save_figure(fig, path)
