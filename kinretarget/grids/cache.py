"""The grid cache: keys, atomic ``.npz`` files, and :func:`reach_grid` (load, or build and store).

Grids live in ``<cache>/grids`` (``$KINRETARGET_CACHE`` or the user's cache directory) as
``<robot>_<side>_<key>.npz``. The grids of every bundled robot pair are also shipped, prebuilt, in
``grids/prebuilt`` (written by ``grids/make_prebuilt.py``; cells only, no witness poses) and read, checked
the same way, before anything is built: a bundled robot's first retargeting loads its grids in a second.
The key hashes everything a grid depends on; a file that cannot be read, is inconsistent or was built for
another key is rebuilt, never trusted. The folder follows the rule of
every kinretarget cache (:func:`kinretarget.caches.cache_folder`): created owner-only; a folder others can
write is neither read nor written, and a read-only one is read only: the grid is then built in memory.
"""

from __future__ import annotations

import hashlib
import json
import logging
import zipfile
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from kinretarget.atomic import atomic_savez
from kinretarget.caches import CACHE_ENV, cache_folder, cache_root
from kinretarget.errors import FileWriteError, InvalidInputError, MotionFileError, RobotModelError
from kinretarget.files import read_versioned_npz, with_metadata
from kinretarget.grids.build import build_reach_grid
from kinretarget.grids.reach import BuildStats, ReachGrid
from kinretarget.grids.spec import GridSpec
from kinretarget.options import SIDES, Side, choice

if TYPE_CHECKING:
    from kinretarget.arms import Arm
    from kinretarget.collision import SelfCollision
    from kinretarget.robots import Robot

__all__ = [
    "BUILD_VERSION",
    "CACHE_ENV",
    "FILE_FORMAT",
    "FILE_VERSION",
    "atomic_savez",
    "cache_dir",
    "grid_key",
    "reach_grid",
    "shipped_path",
]

# bump when the build changes: it enters every key, so old cache files are then ignored (2: the checker keeps
# the pairs near at the neutral posture with their own margin)
BUILD_VERSION = 2
# the file layout (kinretarget.files.with_metadata): bump when it changes; the key need not change with it
FILE_FORMAT = "kinretarget-reach-grid"
FILE_VERSION = 1
_log = logging.getLogger(__name__)


def cache_dir() -> Path:
    """The folder of kinretarget's cached artefacts: ``$KINRETARGET_CACHE`` or the user's cache directory
    (:func:`kinretarget.caches.cache_root`)."""
    return cache_root()


def _file_hash(path: Path) -> str:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return "missing"


def _read(path: Path) -> bytes | None:
    try:
        return path.read_bytes()
    except OSError:
        return None


def grid_key(robot: Robot, side: Side, spec: GridSpec, shapes: str = "convex", margin: float | None = None) -> str:
    """The cache key of a grid: a hash of everything the grid depends on.

    Robot name, the URDF file's content, the arm's joints, limits and wrist frame, the neutral posture (the
    other arm sits there), the collision checker's shapes, margin and near-pair share, the spec's capsules
    and SRDF, whether y-up Collada meshes are turned (robots with Collada meshes), the :class:`GridSpec` and
    the build version (:data:`BUILD_VERSION`).
    """
    arm = robot.arm(side)
    col = robot.spec.collision
    urdf = _read(robot.urdf_path)
    fields_: dict[str, Any] = {
        "format": BUILD_VERSION,
        "robot": robot.name,
        "urdf_sha256": hashlib.sha256(urdf).hexdigest() if urdf is not None else "missing",
        "side": side,
        "joints": list(arm.joint_names),
        "wrist_frame": arm.wrist_frame,
        "lower": [float(x).hex() for x in arm.lower],
        "upper": [float(x).hex() for x in arm.upper],
        "q_neutral": [float(x).hex() for x in robot.q_neutral],
        "shapes": shapes,
        "margin": float(col.margin if margin is None else margin).hex(),
        "near_share": float(col.near_share).hex(),
        "capsules": [[c.link, c.to, float(c.radius).hex()] for c in col.capsules],
        "srdf_sha256": _file_hash(robot.spec.resolve(col.srdf)) if col.srdf else None,
        "spec": spec.key_fields(),
    }
    if urdf is not None and b".dae" in urdf:  # Collada meshes: whether y-up ones are turned changes them
        fields_["turn_y_up"] = col.turn_y_up if col.turn_y_up is not None else robot.turns_y_up
    return hashlib.sha256(json.dumps(fields_, sort_keys=True).encode()).hexdigest()


def _file_name(robot_name: str, side: Side, key: str) -> str:
    return f"{robot_name}_{side}_{key[:24]}.npz"


def _cache_path(robot_name: str, side: Side, key: str) -> Path:
    return cache_dir() / "grids" / _file_name(robot_name, side, key)


def shipped_path(robot_name: str, side: Side, key: str) -> Path | None:
    """Where the shipped (prebuilt) grid of this key lives, or ``None`` when the package ships no grids."""
    from kinretarget.specs import shipped_dir

    try:
        return shipped_dir("grids") / "prebuilt" / _file_name(robot_name, side, key)
    except RobotModelError:
        return None


_CORRUPT = (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile, zlib.error, MotionFileError)


def _save(grid: ReachGrid, path: Path) -> None:
    """Write ``grid`` atomically; a grid without witnesses (a shipped one) is written without them."""
    s = grid.stats
    meta = {
        "key": grid.key,
        "robot_name": grid.robot_name,
        "side": grid.side,
        "shape": [int(n) for n in grid.shape],
        "lengths": [float(grid.upper_arm_length), float(grid.forearm_length), float(grid.max_reach)],
        "stats": [0, 0, 0, 0, 0.0]
        if s is None
        else [s.samples, s.refine_samples, s.rounds, s.collision_checks, s.seconds],
    }
    arrays = {"origin": grid.origin, "reachable": np.packbits(grid.reachable.ravel())}
    if grid.witness is not None:
        arrays["witness"] = grid.witness
    atomic_savez(path, with_metadata(FILE_FORMAT, FILE_VERSION, meta, arrays))


def _reachable(meta: dict[str, Any], arrays: dict[str, np.ndarray], shape_expected: tuple[int, ...]) -> np.ndarray:
    """The grid's cells, unpacked (``shape_expected`` booleans)."""
    shape = tuple(int(n) for n in meta["shape"])
    n_cells = int(np.prod(shape))
    bits = arrays["reachable"]
    if shape != shape_expected or bits.dtype != np.uint8 or bits.size != (n_cells + 7) // 8:
        raise ValueError("reachable array has the wrong size")
    return np.unpackbits(bits, count=n_cells).astype(bool).reshape(shape)


def _witness(arrays: dict[str, np.ndarray], reachable: np.ndarray, arm: Arm) -> np.ndarray:
    """The witness pose of every reachable cell ``(R, 4)`` [rad], checked."""
    witness = np.asarray(arrays["witness"], dtype=float)
    if witness.shape != (int(reachable.sum()), 4):
        raise ValueError("arrays of inconsistent shapes")
    if not np.all(np.isfinite(witness)):
        raise ValueError("non-finite values")
    if np.any((witness < arm.lower - 1e-9) | (witness > arm.upper + 1e-9)):
        raise ValueError("witness poses outside the joint limits")
    return witness


def _older_layout(path: Path) -> bool:
    """Whether ``path`` is a grid file of the layout before :data:`FILE_VERSION` 1 (a ``format`` member, no
    metadata): a cache an earlier kinretarget wrote, replaced without a warning."""
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
    except (OSError, zipfile.BadZipFile):
        return False
    return "format.npy" in names and "metadata.npy" not in names


def _load(path: Path, key: str, spec: GridSpec, arm: Arm, *, shipped: bool = False) -> ReachGrid | None:
    """The grid cached at ``path`` if the file is whole, was built for ``key`` and fits ``arm``, else ``None``.

    ``shipped``: the file is a shipped grid, which keeps no witness poses (a cache file must have them).
    """
    if not path.is_file():
        return None
    origin_expected, shape_expected = spec.layout(arm)
    try:
        meta, arrays = read_versioned_npz(path, FILE_FORMAT, FILE_VERSION, "reachable grid")
        if meta.get("key") != key:
            return None
        reachable = _reachable(meta, arrays, shape_expected)
        witness = None if shipped else _witness(arrays, reachable, arm)
        origin = np.asarray(arrays["origin"], dtype=float)
        lengths = np.asarray(meta["lengths"], dtype=float)
        stats = np.asarray(meta["stats"], dtype=float)
        if lengths.shape != (3,) or stats.shape != (5,):
            raise ValueError("arrays of inconsistent shapes")
        if origin.shape != (3,) or not np.allclose(origin, origin_expected, rtol=0.0, atol=1e-12):
            raise ValueError("the grid's origin does not fit the spec")
        if not np.all(np.isfinite(lengths)):
            raise ValueError("non-finite values")
        return ReachGrid(
            robot_name=str(meta["robot_name"]),
            side=choice("side", meta["side"], SIDES),
            spec=spec,
            origin=origin,
            shape=shape_expected,
            reachable=reachable,
            witness=witness,
            upper_arm_length=float(lengths[0]),
            forearm_length=float(lengths[1]),
            max_reach=float(lengths[2]),
            key=key,
            stats=BuildStats(int(stats[0]), int(stats[1]), int(stats[2]), int(stats[3]), float(stats[4])),
        )
    except _CORRUPT as exc:
        if _older_layout(path):  # looked at only when the file did not load: no second read on the way
            _log.debug("cached grid %s has the layout of an earlier kinretarget; not used", path)
        else:
            _log.warning("cached grid %s is unreadable (%s); rebuilding it", path, exc)
        return None


def reach_grid(
    robot: Robot,
    side: Side,
    spec: GridSpec | None = None,
    *,
    cache: bool = True,
    progress: bool = True,
    checker: SelfCollision | None = None,
    threads: int | None = None,
    shipped: bool = True,
) -> ReachGrid:
    """The reachable-space grid of one arm: loaded from the cache or the shipped grids, or built (and cached).

    Args:
        robot: the robot.
        side: the arm.
        spec: layout and sampling (default :class:`GridSpec`: 2 cm cells).
        cache: read and write the cache (``<cache>/grids``; a folder others can write is not used, a
            read-only one is only read).
        progress: show a progress bar on stderr while building.
        checker: the self-collision checker (default ``SelfCollision.build(robot)``: convex hulls, the
            spec's margin); its shapes and margin enter the cache key.
        threads: collision-checking threads (default: every core).
        shipped: with ``cache``, also read the grids the library ships (``grids/prebuilt``: the bundled
            robot pairs' grids, for the installed robot models); they keep no witness poses. ``False``:
            a grid with witnesses, from the user cache or built.

    Raises:
        UnknownNameError: the robot has no arm ``side``.
        InvalidInputError: the spec's grid would be too large, or ``checker`` is another robot's.
    """
    arm = robot.arm(side)
    spec = GridSpec() if spec is None else spec
    if not isinstance(spec, GridSpec):
        raise InvalidInputError(f"spec must be a GridSpec, got {type(spec).__name__}")
    if checker is not None and checker.robot is not robot:
        raise InvalidInputError(
            f"the collision checker is for robot {checker.robot.name!r}, not for {robot.name!r}; build one with "
            "SelfCollision.build(robot)"
        )
    spec.layout(arm)  # fail on a too-large grid before anything else
    shapes = "convex" if checker is None else checker.shapes.value
    key = grid_key(robot, side, spec, shapes, None if checker is None else checker.margin)
    path = _cache_path(robot.name, side, key)
    folder = cache_folder("grids") if cache else None
    if folder is not None and folder.readable:
        found = _load(path, key, spec, arm)
        if found is not None:
            return found
    ship = shipped_path(robot.name, side, key) if cache and shipped else None
    if ship is not None:
        found = _load(ship, key, spec, arm, shipped=True)
        if found is not None:
            return found
    if checker is None:
        from kinretarget.collision import SelfCollision

        checker = SelfCollision.build(robot)
    grid = build_reach_grid(robot, side, spec, checker, threads=threads, progress=progress, key=key)
    if folder is not None and folder.writable:
        try:
            _save(grid, path)
        except (OSError, FileWriteError) as exc:  # a full disk must not stop the work
            _log.warning("cannot write the grid cache %s: %s", path, exc)
    return grid
