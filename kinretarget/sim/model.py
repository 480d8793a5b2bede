"""A URDF PyBullet reads the way Pinocchio does: resolved meshes, formats it decodes, inertias it will not invent.

PyBullet's URDF importer differs from Pinocchio's in ways that change the physics silently:

* it cannot resolve ``package://`` URIs (it strips the scheme and searches upwards from the URDF's folder);
* it decodes only Wavefront OBJ and *binary* STL reliably: an ASCII STL yields no shape at all and its
  Collada reader handles a small subset of the format (no units, no up axis);
* a link without ``<inertial>`` becomes a 1 kg body, and a free base of zero mass becomes static;
* it computes inertias from the collision shapes unless told to use the file's (``URDF_USE_INERTIA_FROM_FILE``).

:func:`prepare_urdf` writes a copy of the robot's URDF with absolute mesh paths, other formats converted
to binary STL (:func:`kinretarget.urdf_tools.convert_mesh`), explicit zero inertials on welded links
that have none, and refuses moving links without mass or inertia unless asked to repair them.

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

import numpy as np
from lxml import etree

from kinretarget.atomic import failed_io
from kinretarget.caches import CacheFolder, cache_folder, cache_root
from kinretarget.errors import FileWriteError, RobotModelError
from kinretarget.urdf_tools import (
    REPAIRED_INERTIA,
    REPAIRED_MASS,
    atomic_write_bytes,
    convert_mesh,
    float_or_nan,
    is_binary_stl,
    mesh_scale,
    moving_links,
    parse_urdf,
    resolve_mesh,
    root_link,
    set_child,
    whole_stl,
    write_inertial,
)

logger = logging.getLogger(__name__)

__all__ = ["MIN_MASS", "MIN_PRINCIPAL_INERTIA", "PreparedUrdf", "default_cache_dir", "inertial_defect", "prepare_urdf"]

MIN_MASS = 1e-9
"""A moving link lighter than this [kg] counts as massless."""

MIN_PRINCIPAL_INERTIA = 1e-14
"""A moving link whose smallest principal moment is below this [kg m^2] counts as inertia-less."""

_FORMAT_VERSION = "2"  # bump when the rewrite changes, so cached URDFs are rebuilt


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
    """:func:`~kinretarget.urdf_tools.convert_mesh` (which converts a damaged cached STL again), checked."""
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


def _mass_and_inertia(inertial: etree._Element) -> tuple[float, list[float]]:
    """The mass [kg] and ``(ixx, ixy, ixz, iyy, iyz, izz)`` [kg m^2] of an ``<inertial>`` (NaN where missing)."""
    mass_element = inertial.find("mass")
    mass = float_or_nan(mass_element.get("value") if mass_element is not None else None)
    inertia_element = inertial.find("inertia")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    return mass, [float_or_nan(inertia_element.get(k) if inertia_element is not None else None) for k in keys]


def _tensor(values: list[float]) -> np.ndarray:
    ixx, ixy, ixz, iyy, iyz, izz = values
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def _inertia_problem(values: list[float], moving: bool) -> str | None:
    """What PyBullet would do wrong with this tensor, or None.

    PyBullet diagonalises the tensor and *sets it to zero* (with only a printed warning) when a principal
    moment is negative or larger than the sum of the other two; a moving link also needs it positive.
    """
    shown = "[" + ", ".join(f"{v:g}" for v in values) + "] kg m^2"
    if not np.all(np.isfinite(values)):
        return f"inertia {shown} missing or not finite"
    a, b, c = np.linalg.eigvalsh(_tensor(values))  # ascending
    if a < 0.0 or (moving and a <= MIN_PRINCIPAL_INERTIA):
        return f"inertia {shown} not positive definite"
    if c > a + b:
        return f"inertia {shown} breaks the triangle inequality (PyBullet would set it to zero)"
    return None


def inertial_defect(link: etree._Element, *, moving: bool = True) -> str | None:
    """Why PyBullet would not simulate a link's mass properties as given, or None if it would.

    A moving link needs an ``<inertial>`` (PyBullet makes a link without one a 1 kg body), a mass of at
    least :data:`MIN_MASS` and a positive-definite inertia tensor. Any link with a mass needs a tensor
    PyBullet accepts: principal moments >= 0 that satisfy the triangle inequality (PyBullet silently
    zeroes one that does not). A welded link without ``<inertial>`` is not a defect: it is given an
    explicit zero one.
    """
    inertial = link.find("inertial")
    if inertial is None:
        return "no <inertial>" if moving else None
    mass, values = _mass_and_inertia(inertial)
    reasons = []
    if not np.isfinite(mass) or mass < (MIN_MASS if moving else 0.0):
        reasons.append(f"mass {mass:g} kg")
    if moving or mass > 0.0:
        problem = _inertia_problem(values, moving)
        if problem is not None:
            reasons.append(problem)
    return ", ".join(reasons) if reasons else None


def _repair(link: etree._Element, moving: bool) -> None:
    """Make a link's mass properties ones PyBullet simulates, changing as little as possible (in place).

    A missing or too small mass of a moving link becomes :data:`REPAIRED_MASS`; a tensor that is missing or
    not positive definite becomes :data:`REPAIRED_INERTIA` on the diagonal; a tensor that only breaks the
    triangle inequality keeps its axes and largest moment, and its two smaller moments are raised just
    enough to satisfy it.
    """
    inertial = link.find("inertial")
    if inertial is None:
        inertial = etree.SubElement(link, "inertial")
    mass, values = _mass_and_inertia(inertial)
    if not np.isfinite(mass) or mass < (MIN_MASS if moving else 0.0):
        mass = REPAIRED_MASS if moving else 0.0
    set_child(inertial, "mass", value=repr(mass))
    problem = _inertia_problem(values, moving) if (moving or mass > 0.0) else None
    if problem is None:
        return
    if "triangle" not in problem:
        write_inertial(inertial, mass, REPAIRED_INERTIA)
        return
    moments, axes = np.linalg.eigh(_tensor(values))
    # a margin well above the round-off of PyBullet's own diagonalisation
    deficit = (moments[2] - moments[0] - moments[1]) + 1e-5 * moments[2]
    moments[:2] += 0.5 * deficit
    T = axes @ np.diag(moments) @ axes.T
    keys = {"ixx": T[0, 0], "ixy": T[0, 1], "ixz": T[0, 2], "iyy": T[1, 1], "iyz": T[1, 2], "izz": T[2, 2]}
    set_child(inertial, "inertia", **{k: repr(float(v)) for k, v in keys.items()})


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
        package_dirs: folders ``package://`` URIs resolve in (see :func:`kinretarget.urdf_tools.resolve_mesh`).
        robot_name: for messages.
        free_base: the root link moves (it then needs a mass: PyBullet makes a massless base static).
        repair_inertia: instead of refusing the model, give moving links without mass or inertia
            :data:`REPAIRED_MASS` [kg] and :data:`REPAIRED_INERTIA` [kg m^2], and make tensors PyBullet
            would zero physical (see :func:`inertial_defect`).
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
    robot = parse_urdf(urdf_path)
    root = root_link(robot, urdf_path)
    moving = moving_links(robot, root if free_base else None)

    defects = {}
    zero_inertials = []
    for link in robot.iterfind("link"):
        name = link.get("name", "")
        defect = inertial_defect(link, moving=name in moving)
        if defect is not None:
            defects[name] = defect
        elif name not in moving and link.find("inertial") is None:
            inertial = etree.SubElement(link, "inertial")
            set_child(inertial, "mass", value="0")
            set_child(inertial, "inertia", ixx="0", iyy="0", izz="0", ixy="0", ixz="0", iyz="0")
            zero_inertials.append(name)
    if defects and not repair_inertia:
        listed = "; ".join(f"{k} ({v})" for k, v in defects.items())
        base_note = f" A free base of zero mass ({root}) would even be static." if root in defects and free_base else ""
        raise RobotModelError(
            f"robot {robot_name!r}: {len(defects)} links have mass properties PyBullet does not simulate faithfully "
            f"(a moving link without <inertial> becomes a 1 kg body, a bad tensor is zeroed): {listed}.{base_note} "
            "Give these links a real <inertial> in the URDF, or pass repair_inertia=True to give massless moving "
            f"links {REPAIRED_MASS:g} kg and {REPAIRED_INERTIA:g} kg m^2 and make bad tensors physical (listed in "
            "Simulation.model.repaired_inertias)."
        )
    repaired = []
    for link in robot.iterfind("link"):
        name = link.get("name", "")
        if name in defects:
            _repair(link, name in moving)
            repaired.append(f"{name}: {defects[name]}")
    if repaired:
        logger.info("%s: gave %d links a tiny inertial: %s", urdf_path, len(repaired), "; ".join(repaired))

    # the cache's folders when private and writable, else this process's temporary ones
    urdfs, meshes = _cache_folders(Path(cache_dir) if cache_dir is not None else None)
    in_cache = urdfs.writable and meshes.writable
    folders = (urdfs.path, meshes.path) if in_cache else _scratch_folders(urdfs, meshes)
    search_dirs = [urdf_path.resolve().parent, *(Path(d) for d in package_dirs)]
    options = (urdf_path, search_dirs, visuals, turn_y_up)
    try:
        path, converted = _write_model(copy.deepcopy(robot), *options, *folders)
    except RobotModelError as exc:
        # the cache passed the write probe but the files did not fit (a full disk): this process's
        # temporary folder instead, once
        if not failed_io(exc) or not in_cache:
            raise
        logger.warning("%s; writing the PyBullet model to a temporary folder instead", exc)
        path, converted = _write_model(robot, *options, *_scratch_folders(urdfs, meshes))
    return PreparedUrdf(
        path=path,
        root_link=root,
        converted_meshes=tuple(converted),
        repaired_inertias=tuple(repaired),
        zero_inertials=tuple(zero_inertials),
    )


def _write_model(
    robot: etree._Element,
    urdf_path: Path,
    search_dirs: list[Path],
    visuals: bool,
    turn_y_up: bool,
    cache: Path,
    mesh_folder: Path,
) -> tuple[Path, list[Path]]:
    """Convert the meshes and write the rewritten URDF ``robot`` (changed in place) into the folders.

    Returns:
        The URDF written and the source meshes converted.

    Raises:
        RobotModelError: a mesh cannot be read or converted, or a file cannot be written (caused by the
            ``OSError``).
    """
    converted: list[Path] = []
    for element in [*robot.iterfind("link/visual"), *robot.iterfind("link/collision")]:
        if element.tag == "visual" and not visuals:
            parent = element.getparent()
            if parent is not None:
                parent.remove(element)
            continue
        for mesh in element.iter("mesh"):
            source = resolve_mesh(mesh.get("filename"), search_dirs, urdf_path)
            if source.suffix.lower() == ".obj" or is_binary_stl(source):
                mesh.set("filename", str(source))
                continue
            target = _converted(source, mesh_scale(mesh, urdf_path), mesh_folder, urdf_path, honour_up_axis=turn_y_up)
            mesh.set("filename", str(target))
            mesh.attrib.pop("scale", None)  # baked into the converted file
            if source not in converted:
                converted.append(source)

    xml = etree.tostring(robot, encoding="utf-8", xml_declaration=True)
    stat = urdf_path.stat()
    key = f"{_FORMAT_VERSION}\0{urdf_path.resolve()}\0{stat.st_mtime_ns}\0{hashlib.sha256(xml).hexdigest()}"
    target_urdf = cache / f"{urdf_path.stem}-{hashlib.sha256(key.encode()).hexdigest()[:16]}.urdf"
    if not _holds(target_urdf, xml):  # missing, or damaged (truncated, garbled): written again
        try:
            atomic_write_bytes(target_urdf, xml)
        except (OSError, FileWriteError) as exc:
            raise RobotModelError(f"cannot write the PyBullet URDF of {urdf_path} to {cache}: {exc}") from exc
    return target_urdf, converted
