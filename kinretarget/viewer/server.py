"""The viewer: a local viser web server showing a :class:`~kinretarget.viewer.model.SceneModel`.

:class:`Viewer` owns the server, the scene nodes, the controls (play / pause, speed, frame slider) and
the playback thread. Playback follows the wall clock: at speed 1 the timeline's time stamps are kept,
and frames the push rate cannot keep up with are skipped (``Viewer.pushed`` counts what was shown).
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
from dataclasses import dataclass
from types import TracebackType
from typing import Any

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.viewer.backend import require_viser
from kinretarget.viewer.model import SceneModel
from kinretarget.viewer.nodes import RobotNodes, SkeletonNodes, add_ground, add_paths
from kinretarget.viewer.pairs import ClosestPairs

__all__ = ["Viewer", "ViewerSettings"]


@dataclass(frozen=True)
class ViewerSettings:
    """How the viewer serves and plays.

    Attributes:
        host: the address the server listens on (``127.0.0.1``: this machine only).
        port: the port asked for; when it is in use the next free one is taken and :attr:`Viewer.note`
            says so.
        speed: the playback speed (1: the timeline's own pace).
        max_push_rate: frames pushed to the browsers per second at most during playback [Hz].
        closest_pairs: how many closest link pairs are listed for the chosen frame (0: none).
        loop: playback starts over at the end.
        environment_map: light the scene with viser's image-based lighting (on a machine without a GPU
            the browser's software renderer spends 15-20 s preparing it: turn it off there).
        shadows: the default lights cast shadows.
        label: the title of the control panel.
    """

    host: str = "127.0.0.1"
    port: int = 8080
    speed: float = 1.0
    max_push_rate: float = 60.0
    closest_pairs: int = 3
    loop: bool = True
    environment_map: bool = True
    shadows: bool = True
    label: str = "kinretarget"

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise InvalidInputError(f"port must be 0-65535 (0: any free port), got {self.port}")
        if not (np.isfinite(self.speed) and self.speed > 0.0):
            raise InvalidInputError(f"speed must be > 0, got {self.speed}")
        if not (np.isfinite(self.max_push_rate) and self.max_push_rate > 0.0):
            raise InvalidInputError(f"max_push_rate must be > 0 [Hz], got {self.max_push_rate}")
        if self.closest_pairs < 0:
            raise InvalidInputError(f"closest_pairs must be >= 0, got {self.closest_pairs}")


class _Controls:
    """The control panel: play / pause, speed, frame slider, the frame's badges and closest pairs."""

    def __init__(self, server: Any, scene: SceneModel, settings: ViewerSettings) -> None:
        gui = server.gui
        self.play = gui.add_button("Play")
        self.pause = gui.add_button("Pause", visible=False)
        self.speed = gui.add_slider("Speed", min=0.1, max=4.0, step=0.1, initial_value=settings.speed)
        self.frame = gui.add_slider("Frame", min=0, max=max(scene.n_frames - 1, 1), step=1, initial_value=0)
        self.cells = gui.add_checkbox("Reachable cells", False, hint="the arms' reachable grid cells (003 §4.4)")
        self.status = gui.add_markdown("")
        self.pairs = gui.add_markdown("")

    def playing(self, playing: bool) -> None:
        self.play.visible, self.pause.visible = not playing, playing


class Viewer:
    """A running viewer of one scene; close it with :meth:`close` (or use it as a context manager).

    Attributes:
        scene: what it shows.
        settings: how it serves and plays.
        url: the address to open in a browser.
        port: the port it serves on.
        note: what the user should know about how it started (a port in use), or ``""``.
        pushed: the frames pushed to the browsers by playback so far.
    """

    def __init__(self, scene: SceneModel, settings: ViewerSettings | None = None) -> None:
        viser = require_viser()
        self.scene = scene
        self.settings = settings or ViewerSettings()
        with contextlib.redirect_stdout(io.StringIO()):  # viser prints its address box whatever `verbose` says
            self.server = viser.ViserServer(host=self.settings.host, port=self.settings.port, verbose=False)
        self.port = int(self.server.get_port())
        shown_host = "localhost" if self.settings.host in ("127.0.0.1", "0.0.0.0") else self.settings.host
        self.url = f"http://{shown_host}:{self.port}"
        asked = self.settings.port
        self.note = (
            f"port {asked} is in use; serving on port {self.port} instead" if asked and asked != self.port else ""
        )
        self.pushed = 0
        self._lock = threading.RLock()
        self._frame = 0
        self._closed = threading.Event()
        self._playing = threading.Event()
        self._thread = threading.Thread(target=self._play_loop, name="kinretarget-viewer-playback", daemon=True)
        try:
            self._build()
        except BaseException:
            self.close()
            raise
        self._thread.start()

    def _build(self) -> None:
        server, scene = self.server, self.scene
        if not self.settings.environment_map:
            server.scene.configure_environment_map(None)
        server.scene.configure_default_lights(True, cast_shadow=self.settings.shadows)
        add_ground(server, scene)
        add_paths(server, scene)
        self.robots = [RobotNodes(server, track, i) for i, track in enumerate(scene.tracks)]
        self.executed = [RobotNodes(server, ghost, i, ghost=True) for i, ghost in scene.overlays]
        self.skeleton = SkeletonNodes(server, scene.skeleton) if scene.skeleton is not None else None
        self._pairs = [ClosestPairs(track.robot) for track in scene.tracks]
        self.controls = _Controls(server, scene, self.settings)
        self.controls.play.on_click(lambda _: self.play())
        self.controls.pause.on_click(lambda _: self.pause())
        self.controls.frame.on_update(lambda _: self._from_slider())
        self.controls.cells.on_update(lambda _: self.show_cells(bool(self.controls.cells.value)))
        self._cells: list[Any] = []
        self._pairs_frame: int | None = None  # the frame the panel's closest pairs are of
        # the pairs need the robots' collision models (coal, convex hulls): built when a browser first
        # looks, not before the viewer is up
        server.on_client_connect(lambda _: self._pairs_for_shown())
        self._show(0, pairs=False)

    # -- the frame ---------------------------------------------------------------------------------
    @property
    def frame(self) -> int:
        """The frame shown (an index of the scene's timeline)."""
        return self._frame

    @property
    def playing(self) -> bool:
        return self._playing.is_set()

    def set_frame(self, frame: int, *, pairs: bool = True) -> None:
        """Show the timeline's ``frame`` (with its closest link pairs unless ``pairs`` is false).

        Raises:
            InvalidInputError: ``frame`` is outside the timeline.
        """
        self._show(self.scene.check_frame(frame), pairs=pairs)

    def _from_slider(self) -> None:
        value = int(self.controls.frame.value)
        if value != self._frame:  # the slider moved by a user, not by playback
            self._show(value, pairs=not self.playing)

    def _show(self, frame: int, *, pairs: bool) -> None:
        """Push ``frame`` to the scene nodes and the panel (the closest pairs only when asked: they cost
        a collision query per robot)."""
        with self._lock, self.server.atomic():
            self._frame = frame
            frames = self.scene.frame(frame)
            for nodes, track_frame in zip(self.robots, frames, strict=True):
                nodes.show(track_frame)
            for ghost, k in zip(self.executed, self.scene.overlay_frames(frame), strict=True):
                ghost.pose(k)
            demo_frame = self.scene.skeleton_frame(frame)
            if self.skeleton is not None and demo_frame is not None:
                self.skeleton.show(demo_frame)
            if int(self.controls.frame.value) != frame:
                self.controls.frame.value = frame
            t = float(self.scene.time[frame] - self.scene.time[0])
            lines = [f"**frame {frame}** of {self.scene.n_frames}, t = {t:.2f} s"]
            lines += [f"- {tf.label}: " + ", ".join(f"{s} **{b.text}**" for s, b in tf.badges.items()) for tf in frames]
            self.controls.status.content = "\n".join(lines)
            if pairs and self.settings.closest_pairs:
                self.controls.pairs.content = self._pairs_text(frame)
                self._pairs_frame = frame

    def _pairs_for_shown(self) -> None:
        """The closest pairs of the frame shown, unless they are on the panel already or it plays."""
        with self._lock:
            if self._pairs_frame != self._frame and not self.playing and not self._closed.is_set():
                self._show(self._frame, pairs=True)

    def _pairs_text(self, frame: int) -> str:
        lines = ["**closest link pairs**"]
        for track, finder, tf in zip(self.scene.tracks, self._pairs, self.scene.frame(frame), strict=True):
            for pair in finder.at(track.Q[tf.frame], self.settings.closest_pairs):
                lines.append(f"- {track.label}: {pair.text()}")
        return "\n".join(lines)

    def closest_pairs(self, frame: int | None = None) -> dict[str, list[tuple[str, str, float]]]:
        """Per track, the closest link pairs of ``frame`` (default: the one shown) and their distance [m]."""
        k = self._frame if frame is None else self.scene.check_frame(frame)
        out = {}
        for track, finder, tf in zip(self.scene.tracks, self._pairs, self.scene.frame(k), strict=True):
            n = max(self.settings.closest_pairs, 1)
            out[track.label] = [(p.link_a, p.link_b, p.distance) for p in finder.at(track.Q[tf.frame], n)]
        return out

    def state(self) -> dict[str, Any]:
        """What the server shows now: the frame, per track its URDF configuration [rad], its root link's
        pose in the scene (``root_position`` [m], ``root_wxyz``: a floating base's pose) and badges, the
        skeleton's keypoints [m] (``None`` without one)."""
        with self._lock:
            frames = self.scene.frame(self._frame)
            demo_frame = self.scene.skeleton_frame(self._frame)
            return {
                "frame": self._frame,
                "playing": self.playing,
                "tracks": {
                    tf.label: {
                        "configuration": np.array(nodes.shown),
                        "root_position": np.array(nodes.root.position),
                        "root_wxyz": np.array(nodes.root.wxyz),
                        "badges": {s: b.text for s, b in tf.badges.items()},
                    }
                    for nodes, tf in zip(self.robots, frames, strict=True)
                },
                "executed": {g.track.label: np.array(g.shown) for g in self.executed},
                "skeleton": None if self.skeleton is None else np.array(self.skeleton.points.points),
                "skeleton_frame": demo_frame,
                "clients": len(self.server.get_clients()),
            }

    def show_cells(self, visible: bool = True) -> int:
        """Show (or hide) every arm's reachable grid cells; loaded on first use (cached grids: fast).

        Returns:
            The number of cell centres drawn.
        """
        if visible and not self._cells:
            for i, track in enumerate(self.scene.tracks):
                for side in track.robot.arms:
                    points = track.reachable_cells(side).astype(np.float32)
                    colour = (120, 170, 255) if side == "left" else (255, 190, 120)
                    name = f"/cells/robot_{i}_{side}"
                    self._cells.append(self.server.scene.add_point_cloud(name, points, colour, point_size=0.01))
        for handle in self._cells:
            handle.visible = visible
        if bool(self.controls.cells.value) != visible:
            self.controls.cells.value = visible
        return sum(len(handle.points) for handle in self._cells)

    # -- playback ----------------------------------------------------------------------------------
    def play(self) -> None:
        """Start playing from the frame shown (from the start when it is the last one)."""
        if self._frame >= self.scene.n_frames - 1:
            self._show(0, pairs=False)
        self._playing.set()
        self.controls.playing(True)

    def pause(self) -> None:
        """Stop playing; the frame shown gets its closest pairs."""
        self._playing.clear()
        self.controls.playing(False)
        self._show(self._frame, pairs=True)

    def _play_loop(self) -> None:
        time_s, period = self.scene.time, 1.0 / self.settings.max_push_rate
        while not self._closed.is_set():
            if not self._playing.wait(timeout=0.1):
                continue
            start_wall, start_t = time.perf_counter(), float(time_s[self._frame])
            speed = float(self.controls.speed.value)
            while self._playing.is_set() and not self._closed.is_set():
                tick = time.perf_counter()
                if float(self.controls.speed.value) != speed:  # a new speed runs on from the frame shown
                    start_wall, start_t, speed = tick, float(time_s[self._frame]), float(self.controls.speed.value)
                t = start_t + (tick - start_wall) * speed
                frame = int(np.searchsorted(time_s, t, side="right") - 1)
                if frame >= self.scene.n_frames - 1 and not self.settings.loop:
                    self._show(self.scene.n_frames - 1, pairs=False)
                    self.pause()
                    break
                if frame >= self.scene.n_frames - 1:  # start over
                    start_wall, start_t, frame = tick, float(time_s[0]), 0
                if frame != self._frame:
                    self._show(frame, pairs=False)
                    self.pushed += 1
                self._closed.wait(max(0.0, period - (time.perf_counter() - tick)))

    # -- life --------------------------------------------------------------------------------------
    def close(self) -> None:
        """Stop playback and the server (idempotent)."""
        if self._closed.is_set():
            return
        self._closed.set()
        self._playing.clear()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        with contextlib.redirect_stdout(io.StringIO()):  # and that it stopped
            self.server.stop()

    def __enter__(self) -> Viewer:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        labels = ", ".join(t.label for t in self.scene.tracks)
        return f"Viewer({self.url}, tracks: {labels}, {self.scene.n_frames} frames)"
