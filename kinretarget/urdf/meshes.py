"""The meshes of a URDF: found on disk, converted to a format the simulator decodes, written back.

Every simulator reads mesh URIs and formats a little differently, but the preparation is the same: each
``<mesh>`` of the elements it keeps is resolved (``package://`` URIs against package folders, relative
paths against the URDF's folder), a file it cannot decode is converted once to a scaled binary STL in a
cache (:func:`convert_mesh`), and the URDF is made to point at the file (:func:`rewrite_meshes`).
"""

from __future__ import annotations

import hashlib
import logging
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.atomic import atomic_write_bytes
from kinretarget.errors import FileWriteError, RobotModelError

if TYPE_CHECKING:
    import yourdfpy

logger = logging.getLogger(__name__)

__all__ = [
    "MeshConverter",
    "collada_is_y_up",
    "collada_unit",
    "convert_mesh",
    "is_binary_stl",
    "mesh_scale",
    "resolve_mesh",
    "rewrite_meshes",
    "search_dirs",
    "whole_stl",
]

MeshConverter = Callable[[Path, tuple[float, float, float]], Path]
"""``convert(source, scale)``: the file a simulator reads for the mesh ``source`` at ``scale``."""

_CACHE_FORMAT_VERSION = "1"  # bump when the conversion changes, so cached meshes are converted again
_COLLADA_UNIT = re.compile(rb"<unit\b[^>]*\bmeter\s*=\s*[\"']([^\"']+)[\"']")
_COLLADA_Y_UP = re.compile(rb"<up_axis>\s*Y_UP\s*</up_axis>")


def search_dirs(urdf_path: Path, package_dirs: Sequence[Path]) -> list[Path]:
    """The folders :func:`resolve_mesh` looks in: the URDF's own folder, then the package folders."""
    return [Path(urdf_path).resolve().parent, *(Path(d) for d in package_dirs)]


def rewrite_meshes(
    robot: yourdfpy.Robot,
    urdf_path: Path,
    folders: Sequence[Path],
    *,
    readable: Callable[[Path], bool],
    convert: MeshConverter,
    visuals: bool,
    collisions: bool = True,
    check_dropped: bool = False,
    error: type[RobotModelError] = RobotModelError,
) -> list[Path]:
    """Point every mesh the simulator keeps at a file it decodes, and drop the elements it does not keep.

    Visual elements are handled first, then collision elements, each in the file's order. A kept mesh is
    resolved (:func:`resolve_mesh`); a file ``readable`` accepts is used as it is (absolute path), any other
    is replaced by ``convert(source, scale)`` and its ``scale`` is dropped (baked into the converted file).

    Args:
        robot: the yourdfpy model, edited in place.
        urdf_path: the URDF, for messages.
        folders: where meshes are looked for (:func:`search_dirs`).
        readable: the simulator decodes this file natively.
        convert: the converted file of a mesh it does not decode.
        visuals: keep the ``<visual>`` elements (else every link loses them).
        collisions: keep the ``<collision>`` elements.
        check_dropped: resolve the meshes of dropped elements too, so a broken URDF fails here and not
            later in Pinocchio or a viewer.
        error: the exception class to raise.

    Returns:
        The source mesh of every converted element, in that order (a mesh used twice is listed twice).

    Raises:
        error: a mesh is not found, or has an invalid scale; or what ``convert`` raises.
    """
    converted: list[Path] = []
    for kind, keep in (("visuals", visuals), ("collisions", collisions)):
        for link in robot.links:
            for element in getattr(link, kind):
                mesh = element.geometry.mesh if element.geometry is not None else None
                if mesh is None or not (keep or check_dropped):
                    continue
                source = resolve_mesh(mesh.filename, folders, urdf_path, error)
                if not keep:
                    continue
                if readable(source):
                    mesh.filename = str(source)
                    continue
                mesh.filename = str(convert(source, mesh_scale(mesh, urdf_path, error)))
                mesh.scale = None  # baked into the converted file
                converted.append(source)
            if not keep:
                setattr(link, kind, [])
    return converted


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
    mesh: yourdfpy.Mesh, urdf_path: Path, error: type[RobotModelError] = RobotModelError
) -> tuple[float, float, float]:
    """The URDF ``scale`` of a ``<mesh>`` (default 1 1 1; one number scales all axes).

    Raises:
        error: the scale does not have 1 or 3 finite, non-zero numbers.
    """
    if mesh.scale is None:
        return (1.0, 1.0, 1.0)
    values = [float(v) for v in np.atleast_1d(np.asarray(mesh.scale, dtype=float))]
    if len(values) == 1:
        values *= 3
    if len(values) != 3 or not all(np.isfinite(values)) or any(v == 0.0 for v in values):
        raise error(f"{urdf_path}: mesh {mesh.filename!r} has an invalid scale {mesh.scale!r}")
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
