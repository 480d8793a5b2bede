"""A static export of a viewer's scene: one self-contained HTML file that plays without Python or network.

viser's scene serializer records the scene (meshes, skeleton, paths, ground) and then every exported
frame with the time between frames; ``StateSerializer.as_html`` puts that recording into viser's own
client (one HTML file with its JavaScript inlined, nothing fetched), which plays it with its own
timeline bar. What the export does not carry: the control panel (speed and frame sliders, the badges and
closest pairs as text; the badges above the robots and the arm colours are scene nodes and do play).
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.atomic import atomic_write_text
from kinretarget.errors import InvalidInputError

if TYPE_CHECKING:
    from kinretarget.viewer.server import Viewer

__all__ = ["export_frames", "export_html"]


def export_frames(n_frames: int, time_s: np.ndarray, rate: float) -> np.ndarray:
    """The timeline frames an export keeps: at most ``rate`` per second of the timeline [Hz]."""
    if not (np.isfinite(rate) and rate > 0.0):
        raise InvalidInputError(f"the export's frame rate must be > 0 [Hz], got {rate}")
    wanted = np.arange(float(time_s[0]), float(time_s[-1]) + 1e-9, 1.0 / rate)
    frames: np.ndarray = np.unique(np.clip(np.searchsorted(time_s, wanted, side="right") - 1, 0, n_frames - 1))
    return frames


def export_html(viewer: Viewer, path: str | Path, rate: float = 30.0) -> Path:
    """Write ``viewer``'s scene, played at ``rate`` frames per second at most, as one HTML file.

    The viewer is paused while it records and is left on the frame it showed.

    Args:
        viewer: a running viewer.
        path: the ``.html`` file to write (atomically; parent folders are made).
        rate: the exported frames per second of the timeline [Hz] (a lower rate: a smaller file).

    Returns:
        The path written.

    Raises:
        InvalidInputError: ``path`` does not end in ``.html``, or a bad ``rate``.
        FileWriteError: the file cannot be written.
    """
    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        raise InvalidInputError(f"the export is an HTML file: give a path ending in .html, got {path}")
    scene = viewer.scene
    frames = export_frames(scene.n_frames, scene.time, rate)
    shown = viewer.frame
    viewer.pause()
    viewer.set_frame(int(frames[0]))
    serializer = viewer.server.get_scene_serializer()  # the scene as it is now, then every update
    for before, frame in itertools.pairwise(frames):
        serializer.insert_sleep(float(scene.time[frame] - scene.time[before]))
        viewer.set_frame(int(frame), pairs=False)
    html = serializer.as_html()
    viewer.set_frame(shown)
    return atomic_write_text(path, html)
