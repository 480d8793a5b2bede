"""The recognition front end: a demonstration, retargeted, becomes a behaviour of the imitator (003 §5.2).

The :class:`~kinretarget.retarget.Retargeter` is the imitator's perception: what it memorises is what its
own arms would do, not the demonstrator's motion. Per demonstration:

1. the demonstration is resampled to :data:`DEFAULT_RATE` (30 Hz; ``rate=None`` keeps its own), so the
   outlier window (in frames) and the lengths of the sequences mean the same for every source;
2. it is retargeted (:meth:`~kinretarget.retarget.Retargeter.retarget`);
3. the report is encoded, both arms together:

   - ``cells``: the imitator grid cells of the wrist targets (``report.imitator_cells``, always reachable
     cells), outliers removed and self-transitions discarded (:func:`encode_cells`), as cell centres in
     each arm's shoulder frame;
   - ``paths``: the wrist the robot's poses reach relative to its shoulder (``report.p_robot``) [m], every
     frame at the resampled rate (``min_step`` [m] optionally drops frames where no wrist moved).

The behaviour's ``robot`` is the imitator's name and its ``grid`` the identifier of the imitator grids
(:func:`grid_id`), for both encodings: the paths went through the same grid mapping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.recognition.behaviour import (
    DEFAULT_TOLERANCE,
    DEFAULT_WINDOW,
    Behaviour,
    Encoding,
    clean_cells_frames,
    encode_cells,
    encode_paths,
    paths_frames,
)
from kinretarget.recognition.repertoire import Repertoire

if TYPE_CHECKING:
    from kinretarget.demonstration import Demonstration
    from kinretarget.retarget import Retargeter, RetargetReport
    from kinretarget.trajectory import JointTrajectory

__all__ = ["DEFAULT_RATE", "FrontEnd", "Observation", "behaviour_from_report", "grid_id"]

# [Hz] the Bandai clips' rate, where encode_cells' window and tolerance were measured (5 frames = 1/6 s);
# the CMU clips (120 Hz) come down to it, which also quarters the DTW work
DEFAULT_RATE = 30.0
_KEY_CHARS = 12  # hex digits of each grid key kept in the identifier: 48 bits, plenty to tell grids apart


def grid_id(retargeter: Retargeter) -> str:
    """The identifier of a retargeter's imitator grids, e.g. ``"left:96428c6b186b,right:84120b664600"``.

    Each arm's part is the start of its grid's cache key (a hash of the robot, the arm and the grid spec),
    so two retargeters share it exactly when their imitator grids are the same.
    """
    return ",".join(f"{side}:{retargeter.grids(side)[1].key[:_KEY_CHARS]}" for side in retargeter.arms)


@dataclass(frozen=True)
class Observation:
    """One demonstration as the imitator perceived it.

    Attributes:
        behaviour: the encoded behaviour.
        times: ``(K,)`` time stamp of each element of ``behaviour.sequence`` [s] (the frame it came from).
        report: the retargeting report it was encoded from.
        trajectory: the robot's joint trajectory it was retargeted to (every frame, at the report's rate;
            ``None`` when encoded from a report alone).
    """

    behaviour: Behaviour
    times: np.ndarray
    report: RetargetReport
    trajectory: JointTrajectory | None = None


class FrontEnd:
    """Demonstrations -> behaviours of one imitator, in one encoding.

    Args:
        retargeter: the demonstrator -> imitator pipeline (build it once: it loads the grids).
        encoding: ``"cells"`` or ``"paths"``.
        rate: frame rate the demonstrations are resampled to before retargeting [Hz]; ``None`` keeps theirs.
        window: cells: odd outlier window [frames at ``rate``].
        tolerance: cells: allowed distance from the window's median [cells].
        min_step: paths: drop a frame where no wrist moved more than this [m]; 0 keeps every frame.

    Raises:
        InvalidInputError: an unknown encoding, a bad rate, window, tolerance or min_step.
    """

    def __init__(
        self,
        retargeter: Retargeter,
        encoding: Encoding | str = Encoding.PATHS,
        rate: float | None = DEFAULT_RATE,
        window: int = DEFAULT_WINDOW,
        tolerance: int = DEFAULT_TOLERANCE,
        min_step: float = 0.0,
    ) -> None:
        if rate is not None and not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
            raise InvalidInputError(f"rate must be a positive frame rate [Hz] or None, got {rate!r}")
        self.retargeter = retargeter
        self.encoding = Encoding.of(encoding)
        self.rate = None if rate is None else float(rate)
        self.window = window
        self.tolerance = tolerance
        self.min_step = min_step
        # the checks of the encoders, now rather than at the first demonstration
        clean_cells_frames(np.zeros((1, 1, 3), dtype=np.int64), window, tolerance)
        paths_frames(np.zeros((1, 1, 3)), min_step)
        self.arms: tuple[str, ...] = retargeter.arms
        self.robot: str = retargeter.imitator.name
        self.grid: str = grid_id(retargeter)
        grids = [retargeter.grids(side)[1] for side in self.arms]
        resolutions = {g.resolution for g in grids}
        if self.encoding is Encoding.CELLS and len(resolutions) != 1:
            raise InvalidInputError(
                f"the imitator grids of {self.robot!r} have different resolutions per arm {sorted(resolutions)} m: "
                "a cells behaviour needs one cell size; use the paths encoding"
            )
        self._cell = float(grids[0].resolution)  # [m]
        self.resolution: float | None = self._cell if self.encoding is Encoding.CELLS else None
        self.origin = np.stack([g.origin for g in grids])  # (A, 3) [m], corner of each arm's cell (0, 0, 0)
        imitator = retargeter.imitator
        self.reach = max(float(imitator.arm(side).reach[1]) for side in self.arms)  # [m], scales the features

    def __repr__(self) -> str:
        return f"FrontEnd({self.robot!r}, {self.encoding.value}, rate={self.rate}, grid={self.grid!r})"

    def repertoire(self) -> Repertoire:
        """An empty repertoire that this front end's behaviours fit."""
        return Repertoire(self.robot, self.encoding, self.arms, self.grid, self.resolution, reach=self.reach)

    def from_report(self, report: RetargetReport, name: str, source: str | None = None) -> Observation:
        """Encode a retargeting report of this front end's retargeter (at the report's own frame rate).

        Raises:
            InvalidInputError: a report of another robot or arms, or an empty name.
        """
        if report.robot != self.robot or tuple(report.arms) != self.arms:
            raise InvalidInputError(
                f"a report of robot {report.robot!r} (arms {report.arms}) cannot be encoded by the front end of "
                f"{self.robot!r} (arms {self.arms})"
            )
        src = report.source if source is None else source
        if self.encoding is Encoding.CELLS:
            cells = np.stack([report.imitator_cells[side] for side in self.arms], axis=1)  # (T, A, 3)
            index = clean_cells_frames(cells, self.window, self.tolerance)
            sequence = encode_cells(cells, self._cell, self.origin, self.window, self.tolerance)
        else:
            paths = np.stack([report.p_robot[side] for side in self.arms], axis=1)
            index = paths_frames(paths, self.min_step)
            sequence = encode_paths(paths, self.min_step)
        behaviour = Behaviour(name, sequence, self.encoding, self.robot, self.grid, self.arms, src, self.resolution)
        return Observation(behaviour, np.asarray(report.time, dtype=float)[index], report)

    def observe(
        self, demonstration: Demonstration | str | Path, name: str | None = None, skeleton: str | None = None
    ) -> Observation:
        """Read (if a path), resample, retarget and encode one demonstration.

        Args:
            demonstration: a :class:`~kinretarget.trajectory.Demonstration` or a file
                :func:`~kinretarget.io.read_demonstration` reads.
            name: the behaviour's name; default the file's stem (of ``demonstration.source`` for a
                Demonstration). The behaviour's ``source`` is the file (or ``demonstration.source``).
            skeleton: files only: the skeleton preset (default: detected).

        Raises:
            MotionFileError: an unreadable file.
            InvalidInputError: a demonstration the retargeter cannot take, a name that cannot be derived.
        """
        from kinretarget.demonstration import Demonstration
        from kinretarget.io import read_demonstration

        if isinstance(demonstration, Demonstration):
            if skeleton is not None:
                raise InvalidInputError("skeleton= applies to files; this demonstration has been read already")
            demo = demonstration
            source = demo.source
        else:
            demo = read_demonstration(demonstration, skeleton)
            source = str(demonstration)  # an .npz keeps its own recording's source; the file given is this one
        if name is None:
            name = Path(source).stem if source else ""
            if not name:
                raise InvalidInputError("the demonstration has no source to name the behaviour after: pass name=")
        if self.rate is not None and demo.n_frames > 1 and not math.isclose(demo.frame_rate, self.rate, rel_tol=1e-6):
            demo = demo.resample(self.rate)
        trajectory, report = self.retargeter.retarget(demo)
        return replace(self.from_report(report, name, source), trajectory=trajectory)

    def behaviour(
        self, demonstration: Demonstration | str | Path, name: str | None = None, skeleton: str | None = None
    ) -> Behaviour:
        """:meth:`observe`'s behaviour."""
        return self.observe(demonstration, name, skeleton).behaviour


def behaviour_from_report(
    report: RetargetReport,
    encoding: Encoding | str,
    retargeter: Retargeter,
    name: str,
    window: int = DEFAULT_WINDOW,
    tolerance: int = DEFAULT_TOLERANCE,
    min_step: float = 0.0,
) -> Behaviour:
    """The behaviour of a retargeting report, in ``encoding`` (:meth:`FrontEnd.from_report`).

    Args:
        report: from ``retargeter.retarget(demo)``; encoded at its own frame rate.
        encoding: ``"cells"`` or ``"paths"``.
        retargeter: the retargeter that made it (its imitator grids give the cells' size and identifier).
        name: the behaviour's name.
        window: cells: odd outlier window [frames].
        tolerance: cells: allowed distance from the window's median [cells].
        min_step: paths: drop a frame where no wrist moved more than this [m].
    """
    front = FrontEnd(retargeter, encoding, None, window, tolerance, min_step)
    return front.from_report(report, name).behaviour
