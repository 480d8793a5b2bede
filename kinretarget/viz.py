"""Plots (matplotlib, Agg): the demonstrator's and the robot's hand paths side by side (003 Fig. 7).

Every writer saves to a temporary file in the target folder and renames it, so a figure on disk is
never half-written.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from kinretarget.atomic import atomic_write

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from kinretarget.retarget import RetargetReport

__all__ = ["plot_hand_paths", "save_figure"]

_COLOURS = {"left": "tab:blue", "right": "tab:red"}


def save_figure(fig: Figure, path: str | Path, dpi: int = 110) -> Path:
    """Save ``fig`` as PNG atomically (parent folders made) and close it."""
    import matplotlib.pyplot as plt

    try:
        return atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=dpi), make_parents=True)
    finally:
        plt.close(fig)


def plot_hand_paths(report: RetargetReport, path: str | Path) -> Path:
    """Demonstrator (scaled to the human model) and robot wrist paths relative to their shoulders.

    Two rows (demonstrator, robot) and two views (frontal y-z, sagittal x-z), both arms, in metres;
    frames where an arm held its pose are marked.

    Returns:
        The PNG written.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(9, 8))
    rows = [(f"demonstrator ({report.demonstrator} model)", report.p_demonstrator), (report.robot, report.p_robot)]
    for r, (title, paths) in enumerate(rows):
        for side in report.arms:
            p = paths[side]
            held = report.status[side] & 2 != 0
            for c, (i, j, label) in enumerate([(1, 2, "frontal: y left [m]"), (0, 2, "sagittal: x forward [m]")]):
                ax = axes[r, c]
                ax.plot(p[:, i], p[:, j], color=_COLOURS.get(side, "k"), lw=1.0, label=f"{side} wrist")
                if r == 1 and held.any():
                    ax.plot(p[held, i], p[held, j], "x", color="k", ms=3, label=f"{side} held")
                ax.set_xlabel(label)
                ax.set_aspect("equal", adjustable="datalim")
                ax.grid(True, lw=0.3)
        axes[r, 0].set_ylabel(f"{title}\nz up [m]")
    axes[0, 0].legend(loc="best", fontsize=7)
    axes[1, 0].legend(loc="best", fontsize=7)
    inside = report.share("inside")
    fig.suptitle(
        f"{Path(report.source).name} -> {report.robot} ({report.mapping.upper()}): "
        f"{inside:.1%} of frames inside the reachable space, {report.share('held'):.1%} held",
        fontsize=10,
    )
    fig.tight_layout()
    return save_figure(fig, path)
