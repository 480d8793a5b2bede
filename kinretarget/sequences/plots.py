"""The base primitives' reconstruction of a movement (000 Fig. 4): original, reconstruction, error per joint.

Figures are :class:`matplotlib.figure.Figure` objects on an Agg canvas, outside pyplot
(:func:`kinretarget.viz.save_figure`), written atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.sequences.primitives import BasePrimitive
from kinretarget.sequences.segments import Segment, reconstruct
from kinretarget.viz import save_figure

__all__ = ["plot_reconstruction"]


def plot_reconstruction(
    primitive: BasePrimitive,
    configurations: np.ndarray,
    segments: tuple[Segment, ...],
    path: str | Path,
    *,
    title: str = "",
) -> Path:
    """Plot a primitive's joints over time: original, the segments' reconstruction, and the error (Fig. 4).

    Args:
        primitive: whose joints (one row each).
        configurations: ``(T, k)`` the observed configurations [rad].
        segments: the primitive's segments of them (they give the frame time).
        path: the PNG to write.
        title: a title above the plot.

    Returns:
        The PNG written.

    Raises:
        InvalidInputError: configurations that do not fit the primitive, or no segments.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    Q = np.asarray(configurations, dtype=float)
    if Q.ndim != 2 or Q.shape[1] != primitive.n_joints:
        raise InvalidInputError(
            f"configurations must be (T, {primitive.n_joints}) for {primitive.name!r}, got {Q.shape}"
        )
    if not segments:
        raise InvalidInputError("no segments to reconstruct from: segment the movement first")
    dt = segments[0].frame_time
    R = reconstruct(segments, Q.shape[0], primitive.n_joints)
    t = np.arange(Q.shape[0]) * dt
    fig = Figure(figsize=(10, 2.2 * primitive.n_joints + 0.6))
    FigureCanvasAgg(fig)
    axes = fig.subplots(primitive.n_joints, 3, sharex=True, squeeze=False)
    columns = (("original", np.degrees(Q)), ("reconstruction", np.degrees(R)), ("error", np.degrees(Q - R)))
    for j, joint in enumerate(primitive.joints):
        for c, (label, values) in enumerate(columns):
            ax = axes[j, c]
            ax.plot(t, values[:, j], lw=0.9, color=("0.2", "tab:blue", "tab:red")[c])
            if c == 1:
                ax.set_ylim(axes[j, 0].get_ylim())  # the same scale as the original, to compare them
                for seg in segments:
                    ax.axvline(seg.start * dt, color="0.8", lw=0.5, zorder=0)
            if j == 0:
                ax.set_title(label, fontsize=9)
            if c == 0:
                ax.set_ylabel(f"{joint}\n[deg]", fontsize=8)
            ax.grid(True, lw=0.3)
            ax.tick_params(labelsize=7)
    for c in range(3):
        axes[-1, c].set_xlabel("time [s]", fontsize=8)
    rms = float(np.degrees(np.sqrt(np.nanmean(np.sum((Q - R) ** 2, axis=1)))))
    head = f"{title}: " if title else ""
    fig.suptitle(
        f"{head}{primitive.name}, {len(segments)} linear velocity models, RMS error {rms:.2f} deg", fontsize=10
    )
    fig.tight_layout()
    return save_figure(fig, path)
