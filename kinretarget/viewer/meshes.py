"""The robots' visual meshes as the viewer draws them, cached so that a viewer starts without trimesh.

Reading a URDF's meshes takes yourdfpy and trimesh (which imports scipy and networkx): 0.6-1 s of imports
and 0.3-0.5 s of decoding on every start. What the viewer needs of them is small: per URDF joint (in
yourdfpy's ``joint_map`` order, viser's), the scene node of its child link; per mesh, its node and the mesh
in its link's frame as GLB bytes (what ``viser.extras.ViserUrdf`` sends) with its vertices and faces (for
the see-through execution overlay). :func:`visual_scene` builds that once per robot and keeps it in
``<cache>/viewer`` (the rule of :func:`kinretarget.caches.cache_folder`), keyed by a hash of what it depends
on: the URDF's and every visual mesh file's contents, the resolved mesh paths, the versions of viser,
trimesh and yourdfpy. A cache file is written atomically (concurrent viewers write the same bytes; the last
rename wins) and checked when it is read: one that is missing, damaged or for another key is rebuilt.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib.util import find_spec
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from kinretarget.errors import FileWriteError, MotionFileError, RobotModelError

if TYPE_CHECKING:
    from kinretarget.robots import Robot

__all__ = ["FILE_FORMAT", "FILE_VERSION", "VisualMesh", "VisualScene", "cache_path", "scene_key", "visual_scene"]

FILE_FORMAT = "kinretarget-viewer-meshes"
FILE_VERSION = 1  # bump when what is stored changes: it enters the key, so old files are then ignored
_log = logging.getLogger(__name__)
_memory: dict[str, VisualScene] = {}  # per key, for the viewers of one process


@dataclass(frozen=True, eq=False)
class VisualMesh:
    """One visual mesh of a link, in the frame of its link's scene node.

    Attributes:
        node: its scene node, relative to the robot's visual root (``"torso/head/head_visual"``).
        glb: the mesh as binary glTF, its colours included.
        vertices: ``(V, 3)`` float32 [m].
        faces: ``(F, 3)`` int32 vertex indices.
    """

    node: str
    glb: bytes
    vertices: np.ndarray
    faces: np.ndarray


@dataclass(frozen=True, eq=False)
class VisualScene:
    """A robot's URDF as the viewer draws it.

    Attributes:
        root_link: the URDF's root link (the scene's base frame).
        parents: per URDF joint (``joint_map`` order), its parent link.
        children: per URDF joint, its child link.
        nodes: per URDF joint, the scene node of its child link, relative to the visual root.
        actuated: the URDF's actuated joint names, in yourdfpy's order (the configuration's columns).
        meshes: the visual meshes.
    """

    root_link: str
    parents: tuple[str, ...]
    children: tuple[str, ...]
    nodes: tuple[str, ...]
    actuated: tuple[str, ...]
    meshes: tuple[VisualMesh, ...]


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _module_stamp(name: str) -> str:
    """Where module ``name`` lives and when it was installed (without importing it): an upgrade changes it."""
    spec = find_spec(name)
    origin = spec.origin if spec is not None else None
    if origin is None:
        return "missing"
    return f"{origin}:{os.stat(origin).st_mtime_ns}"


def scene_key(robot: Robot) -> str:
    """The cache key of ``robot``'s visual scene: a hash of what it depends on (see the module docstring).

    Raises:
        RobotModelError: the URDF cannot be read or parsed, or a visual mesh file is missing.
    """
    from kinretarget.urdf.meshes import resolve_mesh, search_dirs

    urdf_path = Path(robot.urdf_path)
    try:
        urdf = urdf_path.read_bytes()
        root = ET.fromstring(urdf)
    except (OSError, ET.ParseError) as exc:
        raise RobotModelError(f"the viewer cannot read the URDF {urdf_path}: {exc}") from exc
    folders = search_dirs(urdf_path, robot.package_dirs)
    meshes = []
    for uri in sorted({m.get("filename") or "" for v in root.iter("visual") for m in v.iter("mesh")}):
        path = resolve_mesh(uri, folders, urdf_path)
        try:
            meshes.append([uri, str(path), _sha256(path)])
        except OSError as exc:
            raise RobotModelError(f"the viewer cannot read the mesh {path} of {urdf_path}: {exc}") from exc
    fields = {
        "format": FILE_VERSION,
        "robot": robot.name,
        "urdf_sha256": hashlib.sha256(urdf).hexdigest(),
        "meshes": meshes,
        "modules": [_module_stamp(m) for m in ("viser", "trimesh", "yourdfpy")],
    }
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()


def cache_path(robot: Robot, key: str) -> Path:
    """Where the visual scene of ``robot`` with ``key`` is cached (the folder may be refused: see
    :func:`kinretarget.caches.cache_folder`)."""
    from kinretarget.caches import cache_root

    return cache_root() / "viewer" / f"{robot.name}_{key[:24]}.npz"


def _node(scene: Any, frame: str) -> str:
    """The scene node of ``frame`` relative to the visual root: the links from the root down (viser's
    ``_viser_name_from_frame``, whose names the export and the tests see)."""
    frames = []
    while frame != scene.graph.base_frame:
        frames.append(frame)
        frame = scene.graph.transforms.parents[frame]
    return "/".join(frames[::-1])


def build_visual_scene(robot: Robot) -> VisualScene:
    """``robot``'s visual scene from its URDF with yourdfpy and trimesh (the slow path: no cache).

    Raises:
        RobotModelError: the URDF or one of its meshes cannot be read.
    """
    import trimesh

    from kinretarget.viewer.backend import load_visual_urdf

    urdf = load_visual_urdf(robot)
    scene = urdf.scene
    if scene is None:
        raise RobotModelError(f"{robot.urdf_path}: yourdfpy built no visual scene of it")
    joints = list(urdf.joint_map.values())
    meshes = []
    for name, mesh in scene.geometry.items():
        if not isinstance(mesh, trimesh.Trimesh):  # what ViserUrdf draws: triangle meshes
            continue
        moved = mesh.copy()
        moved.apply_transform(urdf.get_transform(name, scene.graph.transforms.parents[name]))
        glb = moved.export(file_type="glb")
        if not isinstance(glb, bytes):  # trimesh returns a GLB as bytes
            raise RobotModelError(f"{robot.urdf_path}: trimesh exported mesh {name!r} as {type(glb).__name__}")
        vertices = np.asarray(moved.vertices, dtype=np.float32)
        meshes.append(VisualMesh(_node(scene, name), glb, vertices, np.asarray(moved.faces, dtype=np.int32)))
    return VisualScene(
        str(scene.graph.base_frame),
        tuple(str(j.parent) for j in joints),
        tuple(str(j.child) for j in joints),
        tuple(_node(scene, j.child) for j in joints),
        tuple(str(n) for n in urdf.actuated_joint_names),
        tuple(meshes),
    )


def _save(visual: VisualScene, key: str, path: Path) -> None:
    from kinretarget.atomic import atomic_savez
    from kinretarget.files import with_metadata

    meta = {
        "key": key,
        "root_link": visual.root_link,
        "parents": list(visual.parents),
        "children": list(visual.children),
        "nodes": list(visual.nodes),
        "actuated": list(visual.actuated),
        "meshes": [m.node for m in visual.meshes],
    }
    arrays: dict[str, np.ndarray] = {}
    for i, m in enumerate(visual.meshes):
        arrays[f"glb_{i}"] = np.frombuffer(m.glb, dtype=np.uint8)
        arrays[f"vertices_{i}"], arrays[f"faces_{i}"] = m.vertices, m.faces
    atomic_savez(path, with_metadata(FILE_FORMAT, FILE_VERSION, meta, arrays))


def _mesh(arrays: dict[str, np.ndarray], i: int, node: str) -> VisualMesh:
    """Mesh ``i`` of a cache file, checked (``ValueError`` where it is damaged)."""
    glb = arrays[f"glb_{i}"].tobytes()
    if len(glb) < 12 or glb[:4] != b"glTF" or int.from_bytes(glb[8:12], "little") != len(glb):
        raise ValueError(f"mesh {i} is not a whole GLB")
    vertices, faces = arrays[f"vertices_{i}"], arrays[f"faces_{i}"]
    if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.isfinite(vertices).all():
        raise ValueError(f"mesh {i}: vertices of shape {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or (faces.size and not 0 <= faces.min() <= faces.max() < len(vertices)):
        raise ValueError(f"mesh {i}: faces of shape {faces.shape} that do not index its vertices")
    return VisualMesh(node, glb, vertices, faces)


def load_visual_scene(path: Path, key: str) -> VisualScene:
    """The visual scene cached in ``path`` for ``key``.

    Raises:
        MotionFileError: missing, damaged, or for another key.
    """
    from kinretarget.files import read_versioned_npz

    meta, arrays = read_versioned_npz(path, FILE_FORMAT, FILE_VERSION, "viewer mesh cache")
    try:
        if meta["key"] != key:
            raise ValueError("it was built for another key")
        parents, children, nodes = (tuple(str(x) for x in meta[k]) for k in ("parents", "children", "nodes"))
        if not len(parents) == len(children) == len(nodes):
            raise ValueError("its joint lists differ in length")
        meshes = tuple(_mesh(arrays, i, str(node)) for i, node in enumerate(meta["meshes"]))
        if len(arrays) != 3 * len(meshes):
            raise ValueError(f"{len(arrays)} arrays for {len(meshes)} meshes")
        actuated = tuple(str(x) for x in meta["actuated"])
        return VisualScene(str(meta["root_link"]), parents, children, nodes, actuated, meshes)
    except (KeyError, TypeError, ValueError) as exc:
        raise MotionFileError(f"{path}: not a usable viewer mesh cache ({exc})") from exc


def visual_scene(robot: Robot) -> VisualScene:
    """``robot``'s visual scene: from this process's memory, the cache, or built (and then cached).

    Raises:
        RobotModelError: the URDF or one of its meshes cannot be read.
    """
    from kinretarget.caches import cache_folder

    key = scene_key(robot)
    if key in _memory:
        return _memory[key]
    folder = cache_folder("viewer")
    path = cache_path(robot, key)
    visual = None
    if folder.readable and path.exists():
        try:
            visual = load_visual_scene(path, key)
        except MotionFileError as exc:  # damaged or stale: rebuilt and written again, never trusted
            _log.warning("rebuilding the viewer's meshes of %s: %s", robot.name, exc)
    if visual is None:
        visual = build_visual_scene(robot)
        if folder.writable:
            try:
                _save(visual, key, path)
            except FileWriteError as exc:  # a full disk: the next start builds it again
                _log.warning("cannot cache the viewer's meshes of %s: %s", robot.name, exc)
    _memory[key] = visual
    return visual
