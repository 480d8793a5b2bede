"""The repertoire: the behaviours an imitator has memorised (003 §5.3-5.4), and its file format.

All behaviours of a repertoire share the imitator (``robot``), the encoding, the arms and, for cells, the
grid and its resolution: they are compared frame against frame, so they must live in the same space.

File format (``.npz``, read with ``np.load(path, allow_pickle=False)``; no pickles):

- ``metadata``: a 0-d unicode array holding one JSON object::

      {"format": "kinretarget-repertoire", "version": 1,
       "robot": "talos", "grid": "3f2a...", "encoding": "cells" | "paths",
       "arms": ["left", "right"], "resolution": 0.02 | null, "reach": 0.2 | null,
       "behaviours": [{"name": "wave", "label": "wave", "performer": "", "array": "b0000", "source": "...",
                       "frames": 57}, ...]}

  ``reach`` (the imitator's arm reach [m], which scales :class:`~kinretarget.recognition.StyleFeatures`)
  ``label`` (the gesture a behaviour is an exemplar of) and ``performer`` were added within version 1: a
  file without them reads as ``reach`` unknown, each behaviour its own label, performers unknown.

- ``b0000``, ``b0001``, ...: one float64 array ``(T, A, 3)`` [m] per behaviour (shoulder frame of each
  arm), in the order of ``behaviours``; array keys do not depend on the names, which may be any string.

Writes are atomic (a temporary file in the same folder, then ``os.replace``). A file of a newer
``version`` is refused.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from kinretarget.atomic import atomic_savez
from kinretarget.checks import positive
from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.files import read_versioned_npz, with_metadata
from kinretarget.recognition.behaviour import Behaviour, Encoding, as_sequence

__all__ = ["FORMAT", "FORMAT_VERSION", "CellMapper", "Repertoire"]

FORMAT = "kinretarget-repertoire"
FORMAT_VERSION = 1

CellMapper = Callable[[np.ndarray], np.ndarray]
"""Maps a cells sequence ``(T, A, 3)`` [m] of the recorded grid to cell centres ``(T', A, 3)`` [m] of another."""


class Repertoire:
    """Memorised behaviours of one imitator, by name.

    Args:
        robot: the imitator's name.
        encoding: :class:`~kinretarget.recognition.behaviour.Encoding` (or ``"cells"`` / ``"paths"``).
        arms: arm names, one per column of the sequences.
        grid: the imitator grid's identifier; required (non-empty) for cells.
        resolution: the cell edge [m]; required for cells, ``None`` for paths.
        behaviours: initial behaviours (added in order).
        reach: the imitator's arm reach [m] (its largest shoulder-to-wrist distance), or ``None``.

    Raises:
        InvalidInputError: missing or inconsistent metadata, or a behaviour that does not fit.
    """

    def __init__(
        self,
        robot: str,
        encoding: Encoding | str,
        arms: Sequence[str] = ("left", "right"),
        grid: str = "",
        resolution: float | None = None,
        behaviours: Iterable[Behaviour] = (),
        *,
        reach: float | None = None,
    ) -> None:
        self._encoding = Encoding.of(encoding)
        self._reach = None if reach is None else positive("reach of a repertoire's imitator", reach, "m")
        if not isinstance(robot, str) or not robot.strip():
            raise InvalidInputError(f"a repertoire needs the imitator's name (robot), got {robot!r}")
        arms_t = (arms,) if isinstance(arms, str) else tuple(arms)
        if not arms_t or not all(isinstance(a, str) and a for a in arms_t) or len(set(arms_t)) != len(arms_t):
            raise InvalidInputError(f"arms must be distinct non-empty names, got {arms!r}")
        if not isinstance(grid, str):
            raise InvalidInputError(f"grid must be a string identifier, got {grid!r}")
        if self._encoding is Encoding.CELLS:
            if not grid:
                raise InvalidInputError("a cells repertoire needs the grid identifier it was recorded on (grid='...')")
            resolution = positive("resolution of a cells repertoire", resolution, "m")
        elif resolution is not None:
            raise InvalidInputError("a paths repertoire has no resolution: pass resolution=None")
        self._robot = robot
        self._arms = arms_t
        self._grid = grid
        self._resolution = resolution
        self._behaviours: dict[str, Behaviour] = {}
        self.revision = 0  # bumped on every change, so a Recognizer knows its buffers are stale
        for b in behaviours:
            self.add(b)

    @property
    def robot(self) -> str:
        """The imitator."""
        return self._robot

    @property
    def encoding(self) -> Encoding:
        """The behaviours' encoding."""
        return self._encoding

    @property
    def arms(self) -> tuple[str, ...]:
        """Arm names, one per column of the sequences."""
        return self._arms

    @property
    def grid(self) -> str:
        """The grid identifier (``""`` for a paths repertoire without one)."""
        return self._grid

    @property
    def resolution(self) -> float | None:
        """Cell edge [m] (``None`` for paths)."""
        return self._resolution

    @property
    def reach(self) -> float | None:
        """The imitator's arm reach [m], or ``None`` when unknown."""
        return self._reach

    @property
    def names(self) -> tuple[str, ...]:
        """Behaviour names, sorted."""
        return tuple(sorted(self._behaviours))

    @property
    def labels(self) -> tuple[str, ...]:
        """The gestures the behaviours are exemplars of, sorted (each once)."""
        return tuple(sorted({b.label for b in self._behaviours.values()}))

    def exemplars(self, label: str) -> tuple[Behaviour, ...]:
        """The behaviours of ``label``, in name order.

        Raises:
            UnknownNameError: no behaviour has that label (the message lists the labels).
        """
        out = tuple(b for b in self if b.label == label)
        if not out:
            raise UnknownNameError("gesture label", label, self.labels, hint=self._where())
        return out

    def free_name(self, label: str) -> str:
        """``label`` if no behaviour is named so, else the first free ``label#k`` (``k = 2, 3, ...``)."""
        if label not in self._behaviours:
            return label
        k = 2
        while f"{label}#{k}" in self._behaviours:
            k += 1
        return f"{label}#{k}"

    def __len__(self) -> int:
        return len(self._behaviours)

    def __contains__(self, name: object) -> bool:
        return name in self._behaviours

    def __iter__(self) -> Iterator[Behaviour]:
        """The behaviours in the order of :attr:`names`."""
        return iter([self._behaviours[n] for n in self.names])

    def __getitem__(self, name: str) -> Behaviour:
        if name not in self._behaviours:
            raise UnknownNameError("behaviour", name, self._behaviours, hint=self._where())
        return self._behaviours[name]

    def _where(self) -> str:
        return f"repertoire of {self._robot!r} ({self._encoding.value}, {len(self)} behaviours)"

    def __repr__(self) -> str:
        grid = f", grid={self._grid!r}" if self._grid else ""
        return f"Repertoire({self._robot!r}, {self._encoding.value}, arms={self._arms}{grid}, names={self.names})"

    def behaviour(self, name: str, sequence: Any, source: str = "", label: str = "", performer: str = "") -> Behaviour:
        """A behaviour with this repertoire's metadata (not added)."""
        return Behaviour(
            name,
            sequence,
            self._encoding,
            self._robot,
            self._grid,
            self._arms,
            source,
            self._resolution,
            label,
            performer,
        )

    def _check_fits(self, b: Behaviour) -> None:
        if not isinstance(b, Behaviour):
            raise InvalidInputError(f"only a Behaviour can be added to a repertoire, got {type(b).__name__}")
        problems = []
        if b.robot != self._robot:
            problems.append(f"robot {b.robot!r} (repertoire: {self._robot!r})")
        if b.encoding is not self._encoding:
            problems.append(f"encoding {b.encoding.value!r} (repertoire: {self._encoding.value!r})")
        if b.arms != self._arms:
            problems.append(f"arms {b.arms} (repertoire: {self._arms})")
        if b.grid != self._grid:
            problems.append(f"grid {b.grid!r} (repertoire: {self._grid!r})")
        if self._resolution is not None and not (
            b.resolution is not None and math.isclose(b.resolution, self._resolution, rel_tol=1e-12)
        ):
            problems.append(f"resolution {b.resolution} m (repertoire: {self._resolution} m)")
        if problems:
            raise InvalidInputError(
                f"behaviour {b.name!r} does not fit the {self._where()}: "
                + "; ".join(problems)
                + ". Record it on the same robot and grid, or re-map it first."
            )

    def add(self, behaviour: Behaviour, *, replace: bool = False) -> None:
        """Memorise a behaviour.

        Raises:
            InvalidInputError: its metadata differ from the repertoire's, or its name is taken and not ``replace``.
        """
        self._check_fits(behaviour)
        if behaviour.name in self._behaviours and not replace:
            raise InvalidInputError(
                f"the repertoire already has a behaviour named {behaviour.name!r}; "
                "pass replace=True to overwrite it or choose another name"
            )
        self._behaviours[behaviour.name] = behaviour
        self.revision += 1

    def remove(self, name: str) -> Behaviour:
        """Forget a behaviour and return it.

        Raises:
            UnknownNameError: no behaviour of that name (the message lists the names).
        """
        b = self[name]
        del self._behaviours[name]
        self.revision += 1
        return b

    def sequences(self) -> list[np.ndarray]:
        """The sequences ``(T, A, 3)`` [m] in the order of :attr:`names`."""
        return [b.sequence for b in self]

    # ---------------------------------------------------------------------------------------------- files

    def save(self, path: str | Path) -> Path:
        """Write the repertoire to ``path`` (``.npz``, see the module docstring), atomically.

        Returns:
            The path written.
        """
        path = Path(path)
        behaviours = list(self)
        meta = {
            "robot": self._robot,
            "grid": self._grid,
            "encoding": self._encoding.value,
            "arms": list(self._arms),
            "resolution": self._resolution,
            "reach": self._reach,
            "behaviours": [
                {
                    "name": b.name,
                    "label": b.label,
                    "performer": b.performer,
                    "array": f"b{k:04d}",
                    "source": b.source,
                    "frames": b.n_frames,
                }
                for k, b in enumerate(behaviours)
            ],
        }
        arrays = {f"b{k:04d}": np.ascontiguousarray(b.sequence, dtype=np.float64) for k, b in enumerate(behaviours)}
        return atomic_savez(path, with_metadata(FORMAT, FORMAT_VERSION, meta, arrays))

    @classmethod
    def load(
        cls,
        path: str | Path,
        robot: str | None = None,
        grid: str | None = None,
        *,
        remap: bool = False,
        arm_lengths: tuple[float, float] | None = None,
        cell_mapper: CellMapper | None = None,
        resolution: float | None = None,
    ) -> Repertoire:
        """Read a repertoire file, for the imitator ``robot`` (and, for cells, the grid ``grid``).

        Args:
            path: the ``.npz`` file.
            robot: the imitator it will be used on; ``None`` accepts the recorded one.
            grid: the grid identifier it will be used with; ``None`` accepts the recorded one. Only cells
                repertoires depend on a grid: for paths it is ignored.
            remap: re-map a repertoire recorded on another robot or grid instead of refusing it
                (:meth:`remapped`).
            arm_lengths: for paths, ``(recorded, requested)`` stretched arm lengths [m].
            cell_mapper: for cells, the mapping from the recorded grid to the requested one.
            resolution: for cells, the requested grid's cell edge [m].

        Raises:
            MotionFileError: missing, corrupt or foreign file, or a newer format version.
            InvalidInputError: recorded on another robot / grid and ``remap`` is false, or remapping
                impossible with what was given.
        """
        rep = cls._read(Path(path))
        robot_differs = robot is not None and robot != rep.robot
        grid_differs = grid is not None and rep.encoding is Encoding.CELLS and grid != rep.grid
        if not (robot_differs or grid_differs):
            return rep
        if not remap:
            wanted = f"robot {robot if robot is not None else rep.robot!r}"
            recorded = f"robot {rep.robot!r}"
            if rep.encoding is Encoding.CELLS:
                wanted += f", grid {grid if grid is not None else rep.grid!r}"
                recorded += f", grid {rep.grid!r}"
            raise InvalidInputError(
                f"{path} was recorded on {recorded} but {wanted} was requested. Load it for the robot it was "
                "recorded on, or pass remap=True (paths: with arm_lengths=(recorded, requested) [m]; cells: "
                "with a cell_mapper and the new resolution)."
            )
        return rep.remapped(
            robot if robot is not None else rep.robot,
            grid if grid is not None else rep.grid,
            arm_lengths=arm_lengths,
            cell_mapper=cell_mapper,
            resolution=resolution,
        )

    @classmethod
    def _read(cls, path: Path) -> Repertoire:
        meta, arrays = read_versioned_npz(path, FORMAT, FORMAT_VERSION, "repertoire")
        try:
            rep = cls(
                meta["robot"], meta["encoding"], meta["arms"], meta["grid"], meta["resolution"], reach=meta.get("reach")
            )
            for e in meta["behaviours"]:
                seq = arrays[e["array"]]
                if seq.dtype != np.float64 or seq.ndim != 3 or seq.shape[0] != e["frames"]:
                    raise MotionFileError(
                        f"{path}: behaviour {e['name']!r} has an array of {seq.dtype} {seq.shape}, "
                        f"expected float64 ({e['frames']}, {len(rep.arms)}, 3)"
                    )
                rep.add(rep.behaviour(e["name"], seq, e["source"], e.get("label", ""), e.get("performer", "")))
        except (KeyError, TypeError, InvalidInputError) as exc:
            raise MotionFileError(f"repertoire file {path} is malformed: {exc}") from exc
        return rep

    def remapped(
        self,
        robot: str,
        grid: str = "",
        arm_lengths: tuple[float, float] | None = None,
        cell_mapper: CellMapper | None = None,
        resolution: float | None = None,
    ) -> Repertoire:
        """This repertoire moved to another imitator (and grid).

        Paths are scaled by ``requested / recorded`` arm length (003's uniform scale mapping). Cells need
        the grid mapping (e.g. USM / NUSM between the two grids): ``cell_mapper`` gets each recorded
        sequence of cell centres and returns the requested grid's cell centres; self-transitions created
        by the mapping are discarded again.

        Raises:
            InvalidInputError: paths without valid ``arm_lengths``; cells without ``cell_mapper``,
                ``resolution`` or ``grid``; a mapper returning a bad sequence.
        """
        if self._encoding is Encoding.PATHS:
            if arm_lengths is None:
                raise InvalidInputError(
                    f"re-mapping a paths repertoire from {self._robot!r} to {robot!r} scales the wrist paths by "
                    "the ratio of arm lengths: pass arm_lengths=(recorded, requested) [m]"
                )
            try:
                recorded, requested = arm_lengths
            except (TypeError, ValueError):
                raise InvalidInputError(f"arm_lengths must be (recorded, requested) [m], got {arm_lengths!r}") from None
            k = positive("requested arm length", requested, "m") / positive("recorded arm length", recorded, "m")
            reach = None if self._reach is None else self._reach * k
            out = Repertoire(robot, self._encoding, self._arms, grid, reach=reach)
            for b in self:
                out.add(out.behaviour(b.name, b.sequence * k, b.source, b.label, b.performer))
            return out
        if cell_mapper is None or not callable(cell_mapper):
            raise InvalidInputError(
                f"re-mapping a cells repertoire from {self._robot!r} (grid {self._grid!r}) to {robot!r} "
                f"(grid {grid!r}) requires the grid mapping: pass cell_mapper=f, f((T, A, 3) cell centres [m]) -> "
                "(T, A, 3) cell centres of the new grid, and resolution=<its cell edge [m]>"
            )
        if resolution is None:
            raise InvalidInputError("re-mapping a cells repertoire needs the new grid's resolution [m]")
        out = Repertoire(robot, self._encoding, self._arms, grid, resolution)
        for b in self:
            mapped = as_sequence(
                cell_mapper(b.sequence.copy()), f"cell_mapper output for {b.name!r}", arms=len(self._arms)
            )
            change = np.ones(mapped.shape[0], dtype=bool)
            change[1:] = np.any(mapped[1:] != mapped[:-1], axis=(1, 2))
            out.add(out.behaviour(b.name, mapped[change], b.source, b.label, b.performer))
        return out
