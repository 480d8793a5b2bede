"""The figures of seed 001: the covered object paths (Fig. 2) and the primitive graph (Fig. 3)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.errors import InvalidInputError

if TYPE_CHECKING:
    from kinretarget.actions.learner import ActionLearner

__all__ = ["plot_covered_paths", "plot_primitive_graph"]

_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive")


def _colour(label: int | None) -> str:
    return "0.6" if label is None else _COLOURS[label % len(_COLOURS)]


def plot_covered_paths(learner: ActionLearner, path: str | Path) -> Path:
    """Fig. 2: every learnt object path from its start (x, y [m]), coloured by class, over the model's
    states (their means and 2-sigma ellipses in x, y); a PNG written atomically.

    Raises:
        InvalidInputError: the learner has learnt nothing yet.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Ellipse

    from kinretarget.viz import save_figure

    if not learner.segments:
        raise InvalidInputError("the learner has learnt no demonstration: present some first")
    fig = Figure(figsize=(6.5, 6.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for segment, label in zip(learner.segments, learner.labels, strict=True):
        ax.plot(1000 * segment.positions[:, 0], 1000 * segment.positions[:, 1], lw=0.8, color=_colour(label))
    for mean, cov in zip(learner.model.means, learner.model.covariances, strict=True):
        values, vectors = np.linalg.eigh(cov[:2, :2])
        angle = float(np.degrees(np.arctan2(vectors[1, -1], vectors[0, -1])))
        width, height = 2 * 2 * 1000 * np.sqrt(np.maximum(values[::-1], 0.0))
        ax.add_patch(Ellipse(tuple(1000 * mean[:2]), width, height, angle=angle, fill=False, lw=0.6, color="0.3"))
        ax.plot(1000 * mean[0], 1000 * mean[1], ".", color="0.2", ms=3)
    for label in learner.classes:
        ax.plot([], [], color=_colour(label), label=f"class {label} ({len(learner.members(label))})")
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm] (from the object's start)")
    ax.set_ylabel("y [mm]")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8)
    ax.set_title(
        f"{len(learner.segments)} object paths, {learner.model.n_states} states (2σ), {len(learner.classes)} classes",
        fontsize=9,
    )
    return save_figure(fig, path)


def plot_primitive_graph(learner: ActionLearner, path: str | Path) -> Path:
    """Fig. 3: the primitives (state strings) as nodes, grouped and coloured by class, joined where they
    appear in the same demonstration; the common starts in grey; a PNG written atomically.

    Raises:
        InvalidInputError: the learner has no primitive graph yet.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from kinretarget.viz import save_figure

    graph = learner.graph
    if graph is None or not graph.primitives:
        raise InvalidInputError("the learner has no primitive graph yet: present some demonstrations first")
    n = len(graph.primitives)
    angle = 2 * np.pi * np.arange(n) / n
    order = np.argsort(np.array(graph.components), kind="stable")  # one arc of the circle per class
    xy = np.empty((n, 2))
    xy[order] = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    fig = Figure(figsize=(6.5, 6.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    edges = {(a, b) for m in graph.members for a in m for b in m if a < b}
    for a, b in edges:
        ax.plot(*xy[[a, b]].T, color="0.75", lw=0.6, zorder=1)
    label_of = {c: learner.labels[i] for i, c in enumerate(graph.classes) if c >= 0}
    for p, (x, y) in enumerate(xy):
        component = graph.components[p]
        colour = _colour(label_of.get(component)) if component >= 0 else "0.6"
        ax.scatter([x], [y], s=160, color=colour, zorder=2)
        text = "-".join(str(s) for s in graph.primitives[p][:6]) + ("…" if len(graph.primitives[p]) > 6 else "")
        ax.annotate(text, (x, y), xytext=(1.12 * x, 1.12 * y), fontsize=6, ha="center", va="center")
    ax.set_xlim(-1.5, 1.5)
    ax.set_ylim(-1.5, 1.5)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(
        f"{n} primitives (state strings), {len(set(label_of.values()))} classes; grey: common starts", fontsize=9
    )
    return save_figure(fig, path)
