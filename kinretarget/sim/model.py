"""A URDF PyBullet reads the way Pinocchio does: resolved meshes, formats it decodes, inertias it will not invent.

PyBullet's URDF importer differs from Pinocchio's in ways that change the physics silently:

* it cannot resolve ``package://`` URIs (it strips the scheme and searches upwards from the URDF's folder);
* it decodes only Wavefront OBJ and *binary* STL reliably: an ASCII STL yields no shape at all and its
  Collada reader handles a small subset of the format (no units, no up axis);
* a link without ``<inertial>`` becomes a 1 kg body, and a free base of zero mass becomes static;
* it computes inertias from the collision shapes unless told to use the file's (``URDF_USE_INERTIA_FROM_FILE``).

:func:`prepare_urdf` writes a copy of the robot's URDF with absolute mesh paths, other formats converted
to binary STL (:func:`kinretarget.urdf.meshes.convert_mesh`), explicit zero inertials on welded links
that have none, and refuses links whose mass properties break the rule of :mod:`kinretarget.urdf.inertia`
(the one MuJoCo's preparation follows too) unless asked to repair them. It reads and writes the URDF
through :class:`kinretarget.urdf.document.UrdfDocument` (yourdfpy).

The rewritten URDF and the converted meshes are cached in ``<cache>/pybullet`` (``$KINRETARGET_CACHE`` or the
user's cache directory), under the rule of every kinretarget cache (:func:`kinretarget.caches.cache_folder`):
created owner-only; a folder others can write is not used, and when the folder is refused or read-only the
files are written to a private temporary folder of the process instead. A cached file is checked before it
is used (the URDF must hold exactly the rewritten XML, a mesh must be a whole binary STL): a damaged one is
written again.
"""

from __future__ import annotations

import copy
import hashlib
import logging
from dataclasses import dataclass
from pathlib import Path

from kinretarget.atomic import atomic_write_bytes, failed_io
from kinretarget.caches import CacheFolder, cache_folder, cache_root
from kinretarget.errors import FileWriteError, RobotModelError
from kinretarget.urdf.document import UrdfDocument
from kinretarget.urdf.inertia import (
    CARRIED_SHARE,
    MIN_MASS,
    MIN_PRINCIPAL_INERTIA,
    REPAIRED_INERTIA,
    REPAIRED_MASS,
    inertia_defects,
    inertial_defect,
    repair_inertias,
    zero_welded_inertials,
)
from kinretarget.urdf.meshes import convert_mesh, is_binary_stl, rewrite_meshes, search_dirs, whole_stl

logger = logging.getLogger(__name__)

__all__ = ["MIN_MASS", "MIN_PRINCIPAL_INERTIA", "PreparedUrdf", "default_cache_dir", "inertial_defect", "prepare_urdf"]

# Part of the cached URDF's name (with a hash of the rewritten XML itself): bump when the rewrite changes.
# 3: read and written through yourdfpy (UrdfDocument), the one inertia rule of kinretarget.urdf.inertia.
_FORMAT_VERSION = "3"


@dataclass(frozen=True)
class PreparedUrdf:
    """The URDF written for PyBullet and what had to change on the way.

    Attributes:
        path: the rewritten URDF (in the cache folder).
        root_link: the URDF's root link (PyBullet's base).
        converted_meshes: source meshes converted to binary STL.
        repaired_inertias: ``"<link>: <defect>"`` for each link whose inertial was repaired
            (``repair_inertia=True`` only).
        zero_inertials: welded links without ``<inertial>``, given an explicit zero one (PyBullet would
            otherwise make each a 1 kg body).
    """

    path: Path
    root_link: str
    converted_meshes: tuple[Path, ...]
    repaired_inertias: tuple[str, ...]
    zero_inertials: tuple[str, ...]


def default_cache_dir() -> Path:
    """The folder rewritten URDFs and converted meshes go to when no ``cache_dir`` is given:
    ``<cache>/pybullet`` (:func:`kinretarget.caches.cache_root`)."""
    return cache_root() / "pybullet"


def _cache_folders(cache_dir: Path | None) -> tuple[CacheFolder, CacheFolder]:
    """The cache folders of the URDF and the converted meshes (``cache_dir``, or :func:`default_cache_dir`)."""
    root, parts = (cache_root(), ("pybullet",)) if cache_dir is None else (Path(cache_dir), ())
    return cache_folder(*parts, root=root), cache_folder(*parts, "meshes", root=root)


def _scratch_folders(urdfs: CacheFolder, meshes: CacheFolder) -> tuple[Path, Path]:
    """The private temporary folders of this process for the URDF and the meshes.

    Raises:
        RobotModelError: they cannot be made.
    """
    scratch = urdfs.scratch()
    try:
        if scratch is None:
            raise OSError("no temporary folder")
        (scratch / "meshes").mkdir(mode=0o700, exist_ok=True)
    except OSError as exc:
        raise RobotModelError(
            f"cannot write the PyBullet URDF: the cache {urdfs.path} is not usable ({urdfs.reason or meshes.reason}) "
            f"and no temporary folder can be made ({exc})"
        ) from exc
    return scratch, scratch / "meshes"


def _converted(
    source: Path, scale: tuple[float, float, float], folder: Path, urdf_path: Path, honour_up_axis: bool
) -> Path:
    """:func:`~kinretarget.urdf.meshes.convert_mesh` (which converts a damaged cached STL again), checked."""
    target = convert_mesh(source, scale, folder, urdf_path, honour_up_axis=honour_up_axis)
    if not whole_stl(target):
        raise RobotModelError(f"{urdf_path}: converting {source} did not give a whole binary STL ({target})")
    return target


def _holds(path: Path, content: bytes) -> bool:
    """Whether the file ``path`` holds exactly ``content``."""
    try:
        return path.stat().st_size == len(content) and path.read_bytes() == content
    except OSError:
        return False


def prepare_urdf(
    urdf_path: Path,
    package_dirs: list[Path],
    *,
    robot_name: str,
    free_base: bool,
    repair_inertia: bool = False,
    visuals: bool = False,
    cache_dir: Path | None = None,
    turn_y_up: bool = True,
) -> PreparedUrdf:
    """Write the URDF PyBullet should load, once per source file and options (cached).

    Args:
        urdf_path: the robot's URDF.
        package_dirs: folders ``package://`` URIs resolve in (see :func:`kinretarget.urdf.meshes.resolve_mesh`).
        robot_name: for messages.
        free_base: the root link moves (it then needs a mass: PyBullet makes a massless base static).
        repair_inertia: instead of refusing the model, repair the links whose mass properties break the
            rule of :mod:`kinretarget.urdf.inertia` (:func:`inertial_defect`): moving links without mass or
            inertia get a hundredth of the link they carry (:data:`CARRIED_SHARE`; at least
            :data:`REPAIRED_MASS` [kg] and :data:`REPAIRED_INERTIA` [kg m^2]), tensors PyBullet would zero
            are made physical.
        visuals: keep the visual elements (for the GUI); otherwise they are dropped, which also skips
            their meshes.
        cache_dir: folder for the URDF and the converted meshes (default :func:`default_cache_dir`); a folder
            others can write, or a read-only one, is replaced by a private temporary folder of the process.
        turn_y_up: turn Collada meshes that declare ``<up_axis>Y_UP`` z-up when converting them (the robot's
            :attr:`~kinretarget.robots.Robot.turns_y_up`: iCub yes, TIAGo no).

    Returns:
        The rewritten URDF and what was changed.

    Raises:
        RobotModelError: the URDF or a mesh is missing or unreadable, or a link's mass properties are ones
            PyBullet would not simulate faithfully and ``repair_inertia`` is False (the message names the
            links and the fix).
    """
    urdf_path = Path(urdf_path)
    document = UrdfDocument.load(urdf_path)
    root = document.root_link()
    moving = document.moving_links(free_root=root if free_base else None)
    defects = inertia_defects(document.robot, moving)
    if defects and not repair_inertia:
        raise _refusal(robot_name, defects, root if free_base else None)
    repaired = repair_inertias(document.robot, defects, moving, urdf_path)
    zero_inertials = zero_welded_inertials(document.robot, moving)

    # the cache's folders when private and writable, else this process's temporary ones
    urdfs, meshes = _cache_folders(Path(cache_dir) if cache_dir is not None else None)
    in_cache = urdfs.writable and meshes.writable
    folders = (urdfs.path, meshes.path) if in_cache else _scratch_folders(urdfs, meshes)
    options = (package_dirs, visuals, turn_y_up)
    try:
        path, converted = _write_model(copy.deepcopy(document), *options, *folders)
    except RobotModelError as exc:
        # the cache passed the write probe but the files did not fit (a full disk): this process's
        # temporary folder instead, once
        if not failed_io(exc) or not in_cache:
            raise
        logger.warning("%s; writing the PyBullet model to a temporary folder instead", exc)
        path, converted = _write_model(document, *options, *_scratch_folders(urdfs, meshes))
    return PreparedUrdf(
        path=path,
        root_link=root,
        converted_meshes=tuple(dict.fromkeys(converted)),  # each source once
        repaired_inertias=repaired,
        zero_inertials=zero_inertials,
    )


def _refusal(robot_name: str, defects: dict[str, str], free_root: str | None) -> RobotModelError:
    """The error naming the links whose mass properties PyBullet would not simulate, and the fix."""
    listed = "; ".join(f"{k} ({v})" for k, v in defects.items())
    base_note = f" A free base of zero mass ({free_root}) would even be static." if free_root in defects else ""
    return RobotModelError(
        f"robot {robot_name!r}: {len(defects)} links have mass properties PyBullet does not simulate faithfully "
        f"(a moving link without <inertial> becomes a 1 kg body, a bad tensor is zeroed): {listed}.{base_note} "
        "Give these links a real <inertial> in the URDF, or pass repair_inertia=True (the command line: "
        "--repair-inertia) to give massless moving "
        f"links {CARRIED_SHARE:.0%} of the mass and inertia of the link they carry (at least {REPAIRED_MASS:g} kg "
        f"and {REPAIRED_INERTIA:g} kg m^2) and make bad tensors physical (listed in "
        "Simulation.model.repaired_inertias)."
    )


def _write_model(
    document: UrdfDocument,
    package_dirs: list[Path],
    visuals: bool,
    turn_y_up: bool,
    cache: Path,
    mesh_folder: Path,
) -> tuple[Path, list[Path]]:
    """Convert the meshes and write the rewritten URDF (``document``, changed in place) into the folders.

    Returns:
        The URDF written and the source meshes converted.

    Raises:
        RobotModelError: a mesh cannot be read or converted, or a file cannot be written (caused by the
            ``OSError``).
    """
    urdf_path = document.path
    converted = rewrite_meshes(
        document.robot,
        urdf_path,
        search_dirs(urdf_path, package_dirs),
        readable=_pybullet_can_read,
        convert=lambda source, scale: _converted(source, scale, mesh_folder, urdf_path, turn_y_up),
        visuals=visuals,
    )
    xml = document.to_bytes()
    stat = urdf_path.stat()
    key = f"{_FORMAT_VERSION}\0{urdf_path.resolve()}\0{stat.st_mtime_ns}\0{hashlib.sha256(xml).hexdigest()}"
    target_urdf = cache / f"{urdf_path.stem}-{hashlib.sha256(key.encode()).hexdigest()[:16]}.urdf"
    if not _holds(target_urdf, xml):  # missing, or damaged (truncated, garbled): written again
        try:
            atomic_write_bytes(target_urdf, xml)
        except (OSError, FileWriteError) as exc:
            raise RobotModelError(f"cannot write the PyBullet URDF of {urdf_path} to {cache}: {exc}") from exc
    return target_urdf, converted


def _pybullet_can_read(path: Path) -> bool:
    """PyBullet decodes the file reliably: OBJ or a *binary* STL."""
    return path.suffix.lower() == ".obj" or is_binary_stl(path)
