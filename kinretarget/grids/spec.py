"""Grid and pair specifications: frozen dataclasses, validated when built, and the ``grids/*.toml`` loader.

A :class:`GridSpec` says how a reachable-space grid is laid out (cell size, bounds) and sampled. A
:class:`PairSpec` is one bundled demonstrator -> imitator pair from ``grids/``: the two grids, the
default mapping and the NUSM parameters.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from functools import cache
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from kinretarget.checks import positive
from kinretarget.errors import InvalidInputError, RobotSpecError, UnknownNameError
from kinretarget.options import MAPPINGS, MappingName, choice
from kinretarget.specs import bundled_specs, shipped_dir

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

if TYPE_CHECKING:
    from kinretarget.arms import Arm

__all__ = ["MAX_CELLS", "GridLayout", "GridSpec", "NusmParams", "PairSpec", "list_pairs", "load_pair", "reach_bound"]

MAX_CELLS = 5_000_000  # a grid larger than this is almost surely a unit mistake (cm given as m)
MAPPING_NAMES = MAPPINGS  # the registry of kinretarget.grids.mappings, sorted


def reach_bound(arm: Arm) -> float:
    """An upper bound of the arm's shoulder-to-wrist distance [m] over all joint values.

    The idealised reach ``d_max`` plus twice the shoulder's axis offset: on an offset shoulder (talos'
    first axis is 137 mm off the centre) the wrist moves up to that much further than the idealised arm.
    """
    return float(arm.reach[1] + 2.0 * arm.shoulder_offset)


class GridLayout(NamedTuple):
    """Where a grid lies (:meth:`GridSpec.layout`)."""

    origin: np.ndarray
    """The corner of cell ``(0, 0, 0)`` in the shoulder frame ``(3,)`` [m]."""
    shape: tuple[int, int, int]
    """Cells along x, y, z."""


@dataclass(frozen=True)
class GridSpec:
    """Layout and sampling of a reachable-space grid, in the arm's shoulder frame.

    Attributes:
        resolution: cell edge [m].
        bounds: ``((x_lo, y_lo, z_lo), (x_hi, y_hi, z_hi))`` in the shoulder frame [m], or ``None`` for a
            cube about the shoulder of half-size ``bounds_factor`` times the arm's reach bound
            (:func:`reach_bound`), laid out symmetrically so that the left and right grids mirror.
        bounds_factor: see ``bounds``.
        samples_per_cell: quasi-random joint samples drawn per cell of the reach ball (stage 1).
        face_fraction: share of those samples on the faces of the joint box and at the stretched elbow.
        candidates: samples of a cell collision-checked in stage 1 before the cell is left to stage 2.
        refine_rounds: largest number of frontier-expansion rounds (stage 2).
        refine_samples: joint-space perturbations per frontier source cell and round.
        max_tries: collision checks spent on one cell in stage 2 before it is given up.
        max_idle: stage-2 rounds a frontier cell may receive no perturbation before it is given up.
        steer_passes: stage-3 passes (witnesses steered into the open cells next to them).
        steer_iterations: damped least-squares steps per stage-3 pass.
        seed: seed of the scrambled Sobol sequence and of the perturbations.
    """

    resolution: float = 0.02
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    bounds_factor: float = 1.05
    samples_per_cell: float = 4.0
    face_fraction: float = 0.25
    candidates: int = 4
    refine_rounds: int = 40
    refine_samples: int = 6
    max_tries: int = 24
    max_idle: int = 4
    steer_passes: int = 2
    steer_iterations: int = 6
    seed: int = 0

    def __post_init__(self) -> None:
        positive("GridSpec.resolution", self.resolution, "m")
        positive("GridSpec.bounds_factor", self.bounds_factor)
        positive("GridSpec.samples_per_cell", self.samples_per_cell)
        if not (isinstance(self.face_fraction, (int, float)) and 0.0 <= self.face_fraction < 1.0):
            raise InvalidInputError(f"GridSpec.face_fraction must be in [0, 1), got {self.face_fraction!r}")
        for name in ("candidates", "refine_samples", "max_tries", "max_idle", "steer_iterations"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise InvalidInputError(f"GridSpec.{name} must be an integer >= 1, got {value!r}")
        for name in ("refine_rounds", "steer_passes"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 0):
                raise InvalidInputError(f"GridSpec.{name} must be an integer >= 0, got {value!r}")
        if not isinstance(self.seed, int):
            raise InvalidInputError(f"GridSpec.seed must be an integer, got {self.seed!r}")
        if self.bounds is not None:
            try:
                lo, hi = (np.asarray(b, dtype=float) for b in self.bounds)
            except (TypeError, ValueError) as exc:
                raise InvalidInputError(
                    f"GridSpec.bounds must be ((x_lo, y_lo, z_lo), (x_hi, y_hi, z_hi)) [m], got {self.bounds!r}"
                ) from exc
            if lo.shape != (3,) or hi.shape != (3,) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
                raise InvalidInputError(
                    f"GridSpec.bounds must be two finite 3-vectors (lo, hi) [m], got {self.bounds!r}"
                )
            if not np.all(lo < hi):
                raise InvalidInputError(f"GridSpec.bounds need lo < hi on every axis, got lo={lo}, hi={hi}")
            object.__setattr__(self, "bounds", (tuple(lo.tolist()), tuple(hi.tolist())))
            self._check_cells(self._shape(lo, hi))

    def _shape(self, lo: np.ndarray, hi: np.ndarray) -> tuple[int, int, int]:
        n = np.ceil((hi - lo) / self.resolution - 1e-9).astype(int)
        return (int(n[0]), int(n[1]), int(n[2]))

    def _check_cells(self, shape: tuple[int, int, int]) -> None:
        cells = shape[0] * shape[1] * shape[2]
        if cells > MAX_CELLS:
            raise InvalidInputError(
                f"a grid of {shape} = {cells:,} cells at resolution {self.resolution} m exceeds {MAX_CELLS:,} "
                "cells; use a coarser resolution (metres, not centimetres) or smaller bounds"
            )

    def layout(self, arm: Arm) -> GridLayout:
        """The grid's origin (corner of cell ``(0, 0, 0)``, shoulder frame) [m] and shape for ``arm``.

        Raises:
            InvalidInputError: the grid would have more than :data:`MAX_CELLS` cells.
        """
        if self.bounds is not None:
            lo = np.array(self.bounds[0])
            shape = self._shape(lo, np.array(self.bounds[1]))
        else:
            half = self.bounds_factor * reach_bound(arm)
            n = math.ceil(2.0 * half / self.resolution - 1e-9)
            n += 1 - n % 2  # odd: the shoulder sits at a cell centre, the lattice mirrors about every axis
            shape = (n, n, n)
            lo = np.full(3, -0.5 * n * self.resolution)
        self._check_cells(shape)
        return GridLayout(lo, shape)

    def key_fields(self) -> dict[str, Any]:
        """The fields as plain JSON values, for cache keys."""
        return {
            "resolution": self.resolution,
            "bounds": None if self.bounds is None else [list(self.bounds[0]), list(self.bounds[1])],
            "bounds_factor": self.bounds_factor,
            "samples_per_cell": self.samples_per_cell,
            "face_fraction": self.face_fraction,
            "candidates": self.candidates,
            "refine_rounds": self.refine_rounds,
            "refine_samples": self.refine_samples,
            "max_tries": self.max_tries,
            "max_idle": self.max_idle,
            "steer_passes": self.steer_passes,
            "steer_iterations": self.steer_iterations,
            "seed": self.seed,
        }


@dataclass(frozen=True)
class NusmParams:
    """Parameters of the non-uniform scale mapping (:class:`~kinretarget.grids.mappings.NonUniformScaleMapping`).

    Attributes:
        azimuth_steps: directions tabulated about the lateral axis (full turn).
        polar_steps: directions tabulated from the lateral pole to the medial pole (half turn).
        knee: fraction of the imitator's polar reach kept unchanged before compressing the rest (0..1).
        shrink: the radial target interval is shrunk by this many cells at each end, so that mapped points
            land inside the imitator's reachable cells rather than on their boundary.
    """

    azimuth_steps: int = 144
    polar_steps: int = 73
    knee: float = 0.75
    shrink: float = 0.5

    def __post_init__(self) -> None:
        for name, lowest in (("azimuth_steps", 8), ("polar_steps", 5)):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= lowest):
                raise InvalidInputError(f"NusmParams.{name} must be an integer >= {lowest}, got {value!r}")
        if not (isinstance(self.knee, (int, float)) and 0.0 <= self.knee <= 1.0):
            raise InvalidInputError(f"NusmParams.knee must be in [0, 1], got {self.knee!r}")
        if not (isinstance(self.shrink, (int, float)) and 0.0 <= self.shrink <= 2.0):
            raise InvalidInputError(f"NusmParams.shrink must be in [0, 2] cells, got {self.shrink!r}")


@dataclass(frozen=True)
class PairSpec:
    """One demonstrator -> imitator pair of ``grids/``.

    Attributes:
        demonstrator: robot name of the demonstrator model (``human``).
        imitator: robot name of the imitator.
        demonstrator_grid: the demonstrator's grid spec.
        imitator_grid: the imitator's grid spec.
        default_mapping: ``"nusm"`` or ``"usm"``.
        nusm: NUSM parameters.
        description: one line.
        source: the file it was read from.
    """

    demonstrator: str
    imitator: str
    demonstrator_grid: GridSpec = field(default_factory=GridSpec)
    imitator_grid: GridSpec = field(default_factory=GridSpec)
    default_mapping: MappingName = "nusm"
    nusm: NusmParams = field(default_factory=NusmParams)
    description: str = ""
    source: str = ""

    def __post_init__(self) -> None:
        robots = bundled_specs()
        for role in ("demonstrator", "imitator"):
            name = getattr(self, role)
            if name not in robots:
                raise UnknownNameError("robot", name, robots, hint=f"{self.source or 'pair spec'}: {role}")
        if self.default_mapping not in MAPPING_NAMES:
            raise UnknownNameError("mapping", self.default_mapping, MAPPING_NAMES, hint=self.source)


def _grid_spec(table: Mapping[str, Any], where: str) -> GridSpec:
    known = {f.name for f in fields(GridSpec)} - {"bounds"}  # bounds follow from the arm in a pair file
    unknown = sorted(set(table) - known)
    if unknown:
        raise RobotSpecError(f"{where}: unknown keys {unknown}; valid keys: {sorted(known)}")
    return GridSpec(**dict(table))


def parse_pair(table: Mapping[str, Any], source: str = "") -> PairSpec:
    """Build a :class:`PairSpec` from a parsed TOML table.

    Raises:
        RobotSpecError: a key is missing, unknown or has the wrong type.
        UnknownNameError: a robot or mapping name that does not exist.
        InvalidInputError: a grid or NUSM parameter out of range.
    """
    where = source or "pair spec"
    try:
        grid = table.get("grid", {})
        nusm = table.get("nusm", {})
        return PairSpec(
            demonstrator=str(table["demonstrator"]),
            imitator=str(table["imitator"]),
            demonstrator_grid=_grid_spec(grid.get("demonstrator", {}), f"{where} [grid.demonstrator]"),
            imitator_grid=_grid_spec(grid.get("imitator", {}), f"{where} [grid.imitator]"),
            default_mapping=choice("mapping", table.get("default_mapping", "nusm"), MAPPINGS, hint=where),
            nusm=NusmParams(**dict(nusm)),
            description=str(table.get("description", "")),
            source=source,
        )
    except KeyError as exc:
        if isinstance(exc, UnknownNameError):
            raise
        raise RobotSpecError(f"{where}: missing required key {exc}") from exc
    except TypeError as exc:
        raise RobotSpecError(f"{where}: malformed pair spec ({exc})") from exc


def _pair_file(demonstrator: str, imitator: str) -> str:
    return f"{demonstrator}_to_{imitator}.toml"


@cache
def bundled_pairs() -> dict[tuple[str, str], PairSpec]:
    """Every pair shipped in ``grids/``, by ``(demonstrator, imitator)``, sorted."""
    pairs: dict[tuple[str, str], PairSpec] = {}
    for path in sorted(shipped_dir("grids").glob("*.toml")):
        try:
            with open(path, "rb") as f:
                table = tomllib.load(f)
        except tomllib.TOMLDecodeError as exc:
            raise RobotSpecError(f"pair file {path} is not valid TOML: {exc}") from exc
        pair = parse_pair(table, source=str(path))
        if path.name != _pair_file(pair.demonstrator, pair.imitator):
            raise RobotSpecError(
                f"{path}: a {pair.demonstrator} -> {pair.imitator} pair must be in a file named "
                f"{_pair_file(pair.demonstrator, pair.imitator)!r}"
            )
        pairs[(pair.demonstrator, pair.imitator)] = pair
    return dict(sorted(pairs.items()))


def list_pairs() -> list[tuple[str, str]]:
    """The bundled ``(demonstrator, imitator)`` pairs, sorted."""
    return list(bundled_pairs())


def load_pair(demonstrator: str, imitator: str) -> PairSpec:
    """The bundled pair ``demonstrator -> imitator``.

    Raises:
        UnknownNameError: no such pair is bundled (the message lists them).
    """
    pairs = bundled_pairs()
    if (demonstrator, imitator) not in pairs:
        raise UnknownNameError(
            "pair",
            f"{demonstrator}->{imitator}",
            [f"{d}->{i}" for d, i in pairs],
            hint="add a grids/<demonstrator>_to_<imitator>.toml file, or build GridSpecs yourself",
        )
    return pairs[(demonstrator, imitator)]
