"""The figures of seed 002: which module controls when (Fig. 4) and the trajectory it produced (Fig. 5)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kinretarget.mpma.architecture import Epoch
from kinretarget.mpma.ymca import Dance

__all__ = ["plot_responsibilities"]

_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive")


def _colour(module: int) -> str:
    return _COLOURS[module % len(_COLOURS)]


def plot_responsibilities(epoch: Epoch, dance: Dance, path: str | Path, title: str = "") -> Path:
    """Fig. 4 and 5 in one PNG, written atomically: above, ``λ_i`` (solid) and ``p_i`` (dashed) of every
    module over the time steps, the letters' switch points marked; below, the target and the actual state
    of each joint (scaled), on a background coloured by the module in control."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from kinretarget.viz import save_figure

    T, M = epoch.lam.shape
    fig = Figure(figsize=(9.0, 6.5), layout="constrained")
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True)
    steps = np.arange(T)
    for i in range(M):
        top.plot(steps, epoch.lam[:, i], color=_colour(i), lw=1.4, label=f"λ module {i + 1}")
        top.plot(steps, epoch.prior[:, i], color=_colour(i), lw=0.9, ls="--")
    for ax in (top, bottom):
        for s in dance.starts[1:]:
            ax.axvline(s, color="0.3", lw=0.8, ls=":")
    for name, s in zip(dance.letters, dance.starts, strict=True):
        top.text(s + 1, 1.03, name, fontsize=10, weight="bold")
    top.set_ylim(-0.02, 1.12)
    top.set_ylabel("λ (solid), p (dashed)")
    top.legend(fontsize=7, ncol=M, loc="center right")
    controller = epoch.controller
    change = np.flatnonzero(np.diff(controller)) + 1
    for a, b in zip(np.r_[0, change], np.r_[change, T], strict=True):
        bottom.axvspan(a - 0.5, b - 0.5, color=_colour(int(controller[a])), alpha=0.18, lw=0)
    for j, name in enumerate(dance.scale.names):
        line = bottom.plot(steps, dance.states[1:, j], lw=1.6, color="0.15")[0]
        bottom.plot(steps, epoch.states[1:, j], lw=1.0, color=_colour(j + 4), label=name)
        line.set_label("target" if j == 0 else "_target")
    bottom.set_xlabel("time step")
    bottom.set_ylabel("state (scaled to [0, 1])")
    bottom.legend(fontsize=7, ncol=5, loc="upper center", bbox_to_anchor=(0.5, -0.15))  # below: no data hidden
    bottom.set_title("background: the module in control", fontsize=8)
    if title:
        top.set_title(title, fontsize=9)
    return save_figure(fig, path)
