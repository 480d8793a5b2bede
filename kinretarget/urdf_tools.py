"""Helpers shared by the simulators' URDF rewriters (:mod:`kinretarget.mujoco_model`, :mod:`kinretarget.sim`).

Each simulator reads URDFs a little differently, but they all need the same few repairs made on the XML
first: ``package://`` mesh URIs resolved against package folders, meshes in formats the simulator cannot
decode converted once to binary STL in a cache, inertials read and rewritten, files written atomically.

Functions take the exception class to raise (a subclass of :class:`~kinretarget.errors.RobotModelError`),
so each caller keeps its own error type.
"""

from __future__ import annotations

import hashlib
import logging
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from lxml import etree

from kinretarget.atomic import atomic_write_bytes
from kinretarget.errors import FileWriteError, RobotModelError

logger = logging.getLogger(__name__)

__all__ = [
    "REPAIRED_INERTIA",
    "REPAIRED_MASS",
    "atomic_write_bytes",
    "collada_is_y_up",
    "collada_unit",
    "convert_mesh",
    "float_or_nan",
    "is_binary_stl",
    "mesh_scale",
    "moving_links",
    "parse_urdf",
    "resolve_mesh",
    "root_link",
    "set_child",
    "whole_stl",
    "write_inertial",
]

REPAIRED_MASS = 1e-5
"""Mass given to a link whose mass is missing, zero or negative [kg]."""

REPAIRED_INERTIA = 1e-8
"""Principal moment given to a link whose inertia is missing or not physical [kg m^2]."""

_CACHE_FORMAT_VERSION = "1"
_COLLADA_UNIT = re.compile(rb"<unit\b[^>]*\bmeter\s*=\s*[\"']([^\"']+)[\"']")
_COLLADA_Y_UP = re.compile(rb"<up_axis>\s*Y_UP\s*</up_axis>")


def parse_urdf(urdf_path: Path, error: type[RobotModelError] = RobotModelError) -> etree._Element:
    """The ``<robot>`` element of a URDF file.

    Raises:
        error: the file is missing, not well-formed XML, or its root is not ``<robot>``.
    """
    if not urdf_path.is_file():
        raise error(f"URDF file not found: {urdf_path}")
    # No entity expansion or network access: a URDF is plain XML.
    parser = etree.XMLParser(resolve_entities=False, no_network=True, remove_comments=True)
    try:
        tree = etree.parse(str(urdf_path), parser)
    except (etree.XMLSyntaxError, OSError) as exc:
        raise error(f"malformed URDF {urdf_path}: {exc}") from exc
    robot = tree.getroot()
    if robot.tag != "robot":
        raise error(f"malformed URDF {urdf_path}: the root element is <{robot.tag}>, not <robot>")
    return robot


def root_link(robot: etree._Element, urdf_path: Path, error: type[RobotModelError] = RobotModelError) -> str:
    """The one link that is no joint's child."""
    links = [link.get("name", "") for link in robot.iterfind("link")]
    children = {child.get("link") for child in robot.iterfind("joint/child")}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise error(f"malformed URDF {urdf_path}: expected one root link, found {roots}")
    return roots[0]


def moving_links(robot: etree._Element, free_root: str | None) -> set[str]:
    """Links that move with a joint: children of non-fixed joints, plus ``free_root`` (a free base) if given."""
    moving = {
        child.get("link", "")
        for joint in robot.iterfind("joint")
        if joint.get("type") != "fixed"
        for child in joint.iterfind("child")
    }
    if free_root is not None:
        moving.add(free_root)
    return moving


def float_or_nan(text: str | None) -> float:
    """``float(text)``, or NaN when it is missing or not a number."""
    try:
        return float(text) if text is not None else float("nan")
    except ValueError:
        return float("nan")


def set_child(parent: etree._Element, tag: str, **attributes: str) -> None:
    """Give ``parent`` one ``<tag>`` child with exactly ``attributes`` (created if missing)."""
    child = parent.find(tag)
    if child is None:
        child = etree.SubElement(parent, tag)
    child.attrib.clear()
    child.attrib.update(attributes)


def write_inertial(inertial: etree._Element, mass: float, inertia: float) -> None:
    """Set the mass [kg] and a diagonal inertia [kg m^2] of an ``<inertial>``, keeping its ``<origin>``."""
    set_child(inertial, "mass", value=repr(mass))
    d = repr(inertia)
    set_child(inertial, "inertia", ixx=d, iyy=d, izz=d, ixy="0", ixz="0", iyz="0")


def resolve_mesh(
    uri: str | None, search_dirs: Sequence[Path], urdf_path: Path, error: type[RobotModelError] = RobotModelError
) -> Path:
    """The existing file a URDF mesh URI points at.

    Args:
        uri: the ``filename`` of a ``<mesh>``: ``package://pkg/rest``, ``file://...``, absolute or relative.
        search_dirs: ``search_dirs[0]`` is the URDF's folder; the others are package folders, where
            ``package://pkg/rest`` is looked up as ``<dir>/pkg/rest``,
            ``<dir>/example-robot-data/robots/pkg/rest`` or (a package folder given directly) ``<dir>/rest``.
        urdf_path: the URDF, for messages.
        error: the exception class to raise.

    Raises:
        error: no candidate file exists (the message lists those tried).
    """
    if not uri:
        raise error(f"{urdf_path}: a <mesh> has no filename")
    candidates: list[Path] = []
    if uri.startswith("package://"):
        package, _, rest = uri[len("package://") :].partition("/")
        for directory in search_dirs[1:]:
            candidates += [
                directory / package / rest,
                directory / "example-robot-data" / "robots" / package / rest,
            ]
            if directory.name == package:
                candidates.append(directory / rest)
    else:
        path = Path(uri[len("file://") :] if uri.startswith("file://") else uri)
        candidates = [path] if path.is_absolute() else [directory / path for directory in search_dirs]
    for candidate in candidates:
        if candidate.is_file():
            return candidate.resolve()
    tried = ", ".join(str(c) for c in candidates) or "no package folder was given"
    raise error(f"{urdf_path}: mesh {uri!r} not found (tried {tried})")


def is_binary_stl(path: Path) -> bool:
    """The file is a binary STL with at least one face (by its size: 84 bytes + 50 per face)."""
    if path.suffix.lower() != ".stl":
        return False
    # A binary STL's header may well start with "solid", so that word does not tell ASCII apart; the size does.
    size = path.stat().st_size
    if size < 84:
        return False
    with path.open("rb") as handle:
        handle.seek(80)
        n_faces = int.from_bytes(handle.read(4), "little")
    return size == 84 + 50 * n_faces and n_faces > 0


def mesh_scale(
    mesh: etree._Element, urdf_path: Path, error: type[RobotModelError] = RobotModelError
) -> tuple[float, float, float]:
    """The URDF ``scale`` attribute of a ``<mesh>`` (default 1 1 1; one number scales all axes)."""
    text = mesh.get("scale")
    if text is None:
        return (1.0, 1.0, 1.0)
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        values = []
    if len(values) == 1:
        values *= 3
    if len(values) != 3 or not all(np.isfinite(values)) or any(v == 0.0 for v in values):
        raise error(f"{urdf_path}: mesh {mesh.get('filename')!r} has an invalid scale {text!r}")
    return (values[0], values[1], values[2])


def convert_mesh(
    source: Path,
    scale: tuple[float, float, float],
    cache_dir: Path,
    urdf_path: Path,
    error: type[RobotModelError] = RobotModelError,
    *,
    honour_up_axis: bool = False,
) -> Path:
    """Convert a mesh to a scaled binary STL in ``cache_dir``, once per (file, mtime, scale, up-axis handling).

    Args:
        source: the mesh file (any format trimesh reads: Collada, ASCII STL, OBJ, PLY, ...).
        scale: the URDF scale, baked into the output.
        cache_dir: the folder the STL is written to.
        urdf_path: the URDF, for messages.
        error: the exception class to raise.
        honour_up_axis: turn a Collada file that declares ``<up_axis>Y_UP`` into z-up (+90 deg about x),
            as :class:`kinretarget.Robot` does for its collision model (trimesh, like Pinocchio's
            loader, ignores the declaration).

    Returns:
        The path of the binary STL.

    Raises:
        error: the mesh cannot be read, has no triangles, or the STL cannot be written.
    """
    import trimesh

    y_up = honour_up_axis and collada_is_y_up(source)
    stat = source.stat()
    key = f"{_CACHE_FORMAT_VERSION}\0{source}\0{stat.st_mtime_ns}\0{stat.st_size}\0{scale!r}"
    if y_up:  # only then, so the cache entries of existing callers keep their names
        key += "\0y_up"
    digest = hashlib.sha256(key.encode()).hexdigest()[:20]
    target = cache_dir / f"{source.stem}-{digest}.stl"
    if target.is_file():
        if whole_stl(target):
            return target
        logger.warning("the cached mesh %s is damaged (not a whole binary STL); converting %s again", target, source)

    try:
        mesh = trimesh.load(str(source), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many unrelated types for unreadable files
        raise error(f"{urdf_path}: cannot read mesh {source}: {exc}") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise error(f"{urdf_path}: mesh {source} has no triangles")
    factor = np.array(scale, dtype=float) * collada_unit(source)
    # A mirroring scale (negative determinant) also flips the winding, which trimesh does here.
    mesh.apply_transform(np.diag([*factor, 1.0]))
    if y_up:
        R_zup_yup = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
        mesh.apply_transform(R_zup_yup)

    encoded = mesh.export(file_type="stl")
    if not isinstance(encoded, bytes):  # pragma: no cover - trimesh's "stl" is the binary writer
        raise error(f"{urdf_path}: trimesh did not produce a binary STL for {source}")
    try:
        atomic_write_bytes(target, encoded)
    except (OSError, FileWriteError) as exc:
        raise error(f"{urdf_path}: cannot write the converted mesh of {source} to {cache_dir}: {exc}") from exc
    logger.info("converted mesh %s -> %s (scale %s%s)", source, target, scale, ", y-up turned z-up" if y_up else "")
    return target


def whole_stl(path: Path) -> bool:
    """Whether ``path`` is a whole binary STL: the size its face count gives, finite coordinates."""
    try:
        if not is_binary_stl(path):
            return False
        data = path.read_bytes()
    except OSError:
        return False
    faces = np.frombuffer(
        data, dtype=np.dtype([("normal", "<f4", 3), ("corners", "<f4", 9), ("spare", "<u2")]), offset=84
    )
    return bool(np.isfinite(faces["corners"]).all())


def collada_unit(source: Path) -> float:
    """Metres per Collada length unit (``<asset><unit meter=...>``); 1 for other formats.

    trimesh records the unit but does not apply it, whereas ROS tools (assimp) do.
    """
    if source.suffix.lower() != ".dae":
        return 1.0
    with source.open("rb") as handle:
        head = handle.read(65536)
    match = _COLLADA_UNIT.search(head)
    if match is None:
        return 1.0
    try:
        unit = float(match.group(1))
    except ValueError:
        return 1.0
    return unit if np.isfinite(unit) and unit > 0.0 else 1.0


def collada_is_y_up(source: Path) -> bool:
    """The file is Collada and declares ``<up_axis>Y_UP</up_axis>`` in its header."""
    if source.suffix.lower() != ".dae":
        return False
    try:
        with source.open("rb") as handle:
            return bool(_COLLADA_Y_UP.search(handle.read(4096)))
    except OSError:
        return False
