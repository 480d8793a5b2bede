"""Confidence over time (003 Fig. 8): every memorised behaviour's confidence while a performance unfolds.

The curves are the online, open-end confidences (:meth:`Recognizer.confidence_trace`): after each observed
element, the observed prefix against the best prefix of every memorised behaviour. The verdict in the
title is the whole performance's (:meth:`Recognizer.recognize`, full distances), so it may differ from the
curves' last values when a performance is the beginning of a longer behaviour.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.errors import InvalidInputError

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from kinretarget.recognition.frontend import Observation
    from kinretarget.recognition.recognizer import Recognizer

__all__ = ["draw_confidences", "plot_confidences"]

_HIGHLIGHT = 4  # behaviours drawn in colour (the highest at the end); the others in grey, to stay readable


def draw_confidences(
    ax: Axes,
    times: np.ndarray,
    trace: np.ndarray,
    names: Sequence[str],
    performed: str | None = None,
    title: str = "",
) -> None:
    """Draw confidences ``trace (K, n)`` against ``times (K,)`` [s] on ``ax``.

    The ``performed`` behaviour (if known and memorised) is thick and black; the :data:`_HIGHLIGHT`
    others with the highest final confidence are coloured, the rest grey.

    Raises:
        InvalidInputError: shapes that do not agree.
    """
    import matplotlib

    trace = np.asarray(trace, dtype=float)
    t = np.asarray(times, dtype=float)
    if trace.ndim != 2 or trace.shape != (t.shape[0], len(names)):
        raise InvalidInputError(
            f"trace must have shape (len(times), len(names)) = ({t.shape[0]}, {len(names)}), got {trace.shape}"
        )
    t = t - t[0] if t.size else t
    order = [int(i) for i in np.argsort(-trace[-1], kind="stable")] if trace.size else []
    top = [i for i in order if names[i] != performed][:_HIGHLIGHT]
    colours = matplotlib.colormaps["tab10"]
    for i, name in enumerate(names):
        if name == performed:
            ax.plot(t, trace[:, i], color="black", lw=2.4, label=f"{name} (performed)", zorder=5)
        elif i in top:
            ax.plot(t, trace[:, i], color=colours(top.index(i)), lw=1.4, label=name)
        else:
            ax.plot(t, trace[:, i], color="0.75", lw=0.8)
    ax.set_ylim(0.0, 1.02)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("confidence")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    if title:
        ax.set_title(title, fontsize=9)


def plot_confidences(
    recognizer: Recognizer,
    observation: Observation,
    path: str | Path,
    performed: str | None = None,
    title: str | None = None,
) -> Path:
    """Write the confidence-over-time plot of one observed performance as a PNG (atomically).

    Args:
        recognizer: the recogniser (its repertoire is not changed, nor its online state).
        observation: the performance, from :meth:`FrontEnd.observe`.
        path: the PNG to write.
        performed: the behaviour actually performed, when known (drawn black).
        title: the figure's title; default the source and the verdict.

    Returns:
        The PNG written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from kinretarget.viz import save_figure

    behaviour = observation.behaviour
    trace = recognizer.confidence_trace(behaviour)
    # confidence_trace skips repeated frames of a cells repertoire; the front end's cells have none
    times = observation.times if observation.times.shape[0] == trace.shape[0] else np.arange(trace.shape[0])
    verdict = recognizer.recognize(behaviour)
    word = "novel" if verdict.novel else f"recognised as {verdict.best!r}"
    head = title if title is not None else f"{Path(behaviour.source).name or behaviour.name}"
    fig = Figure(figsize=(8.0, 4.2))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    draw_confidences(
        ax,
        times,
        trace,
        recognizer.names,
        performed,
        f"{head}\n{behaviour.robot}, {behaviour.encoding.value}: {word} (margin {verdict.margin:.2f})",
    )
    if times is not observation.times:
        ax.set_xlabel("observed element")
    fig.tight_layout()
    return save_figure(fig, path)
