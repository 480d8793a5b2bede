"""Build a MuJoCo model from a URDF with the same bodies, joints and kinematics as Pinocchio's.

MuJoCo's own URDF importer is used, after the preparation every simulator's URDF gets
(:mod:`kinretarget.urdf`: read and written with yourdfpy) and one fix of MuJoCo's own:

* ``package://`` and relative mesh paths are resolved against the given package folders;
* meshes MuJoCo cannot decode (Collada, ASCII STL, ...) are converted once to binary STL in a cache;
* mass properties MuJoCo would refuse to compile are repaired (the rule of :mod:`kinretarget.urdf.inertia`,
  PyBullet's too), and welded links without ``<inertial>`` are made massless, as in Pinocchio (MuJoCo
  would otherwise infer their mass from their geoms);
* a ``<mujoco><compiler fusestatic="false" .../>`` block keeps every URDF link as a body of the same
  name, so frame names agree with Pinocchio's.

A free joint is added to the root body through :class:`mujoco.MjSpec` when the base is free.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import numpy.typing as npt
from lxml import etree

from kinretarget.atomic import failed_io
from kinretarget.caches import CacheFolder, cache_folder, cache_root
from kinretarget.errors import RobotModelError
from kinretarget.urdf.document import UrdfDocument
from kinretarget.urdf.inertia import (
    REPAIRED_INERTIA,
    REPAIRED_MASS,
    inertia_defects,
    repair_inertias,
    zero_welded_inertials,
)
from kinretarget.urdf.meshes import convert_mesh, is_binary_stl, rewrite_meshes, search_dirs

__all__ = [
    "FREE_JOINT_NAME",
    "REPAIRED_INERTIA",
    "REPAIRED_MASS",
    "BuildReport",
    "MujocoModelError",
    "build_mujoco_model",
    "build_mujoco_model_with_report",
    "default_cache_dir",
]

logger = logging.getLogger(__name__)

FREE_JOINT_NAME = "root_joint"
"""Name of the free joint added for a free base (Pinocchio's free-flyer is called the same)."""


class MujocoModelError(RobotModelError):
    """A URDF, or a mesh it references, that cannot be turned into a MuJoCo model."""


@dataclass
class BuildReport:
    """What :func:`build_mujoco_model_with_report` had to change to make the URDF compile.

    Attributes:
        urdf_path: the URDF that was built.
        converted_meshes: source meshes converted to binary STL (or found already converted in the cache).
        repaired_inertias: ``"<link>: <reason>"`` for every link whose mass properties were repaired
            (:func:`kinretarget.urdf.inertia.repair_inertial`).
        zero_inertials: welded links without ``<inertial>``, given an explicit zero one.
    """

    urdf_path: Path
    converted_meshes: list[Path] = field(default_factory=list)
    repaired_inertias: list[str] = field(default_factory=list)
    zero_inertials: list[str] = field(default_factory=list)


def default_cache_dir() -> Path:
    """The folder converted meshes are written to when no ``cache_dir`` is given: ``<cache>/mujoco_meshes``
    (:func:`kinretarget.caches.cache_root`)."""
    return cache_root() / "mujoco_meshes"


def _mesh_folder(cache_dir: Path | None) -> tuple[Path, CacheFolder]:
    """The folder converted meshes are read and written in: the cache's (``cache_dir``, or
    :func:`default_cache_dir`) when it is private and writable, else a private temporary folder of the process
    (the rule of :func:`kinretarget.caches.cache_folder`); and the cache folder itself.

    Raises:
        MujocoModelError: not even a temporary folder can be made.
    """
    folder = cache_folder("mujoco_meshes") if cache_dir is None else cache_folder(root=cache_dir)
    work = folder.work_folder()
    if work is None:
        raise MujocoModelError(
            f"cannot convert meshes: the cache {folder.path} is not usable ({folder.reason}) and no temporary "
            "folder can be made; pass cache_dir= a folder of your own"
        )
    return work, folder


def build_mujoco_model(
    urdf_path: Path,
    package_dirs: Sequence[Path],
    *,
    free_base: bool,
    cache_dir: Path | None = None,
    sites: Sequence[tuple[str, str, npt.ArrayLike]] = (),
    collision_meshes: bool = True,
    keep_joints: Sequence[str] | None = None,
) -> mujoco.MjModel:
    """Build a MuJoCo model whose bodies and joints carry the URDF's link and joint names.

    Args:
        urdf_path: the URDF file.
        package_dirs: folders ``package://pkg/rest`` URIs are resolved in, as ``<dir>/pkg/rest`` or
            ``<dir>/example-robot-data/robots/pkg/rest``; relative paths are also tried against them.
        free_base: add a free joint named ``root_joint`` to the root body. Its qpos is
            ``[x y z qw qx qy qz]`` [m, unit quaternion].
        cache_dir: folder for converted meshes; defaults to :func:`default_cache_dir`.
        sites: extra sites ``(site_name, body_name, position_in_body [m])`` to add, e.g. IK targets.
        collision_meshes: keep the URDF collision geometry. ``False`` drops every geom, which is
            enough for kinematics and skips mesh conversion (meshes are still checked to exist).
        keep_joints: if given, weld every other URDF joint at its zero (dropping mimic constraints
            on it), e.g. only an arm's joints: QP IK then works on an ``nv = 4`` problem. The kinematics
            equal the full model's with those joints at 0. The free joint is kept if ``free_base``.

    Returns:
        The compiled model.

    Raises:
        MujocoModelError: the URDF is missing or malformed, a mesh cannot be found or converted, a site
            names an unknown body, or MuJoCo cannot compile the result. The message names the file.
    """
    model, _ = build_mujoco_model_with_report(
        urdf_path,
        package_dirs,
        free_base=free_base,
        cache_dir=cache_dir,
        sites=sites,
        collision_meshes=collision_meshes,
        keep_joints=keep_joints,
    )
    return model


def build_mujoco_model_with_report(
    urdf_path: Path,
    package_dirs: Sequence[Path],
    *,
    free_base: bool,
    cache_dir: Path | None = None,
    sites: Sequence[tuple[str, str, npt.ArrayLike]] = (),
    collision_meshes: bool = True,
    keep_joints: Sequence[str] | None = None,
) -> tuple[mujoco.MjModel, BuildReport]:
    """:func:`build_mujoco_model`, also returning what had to be converted or repaired.

    Returns:
        The compiled model and a :class:`BuildReport`.
    """
    urdf_path = Path(urdf_path)
    report = BuildReport(urdf_path=urdf_path)
    document = UrdfDocument.load(urdf_path, MujocoModelError)
    root = document.root_link()
    if free_base and root == "world":
        raise MujocoModelError(
            f"{urdf_path}: the root link is 'world', i.e. the robot is fixed to the world; "
            "build it with free_base=False"
        )

    moving = document.moving_links(free_root=root if free_base else None)
    defects = inertia_defects(document.robot, moving)
    report.repaired_inertias += repair_inertias(document.robot, defects, moving, urdf_path)
    report.zero_inertials += zero_welded_inertials(document.robot, moving)
    report.converted_meshes += _prepare_meshes(document, package_dirs, cache_dir, collision_meshes)
    robot = document.write_xml()
    # yourdfpy has no element for MuJoCo's compiler options: the block is added to its XML. A <mujoco>
    # block of the file's (carried over) is replaced.
    for old in robot.findall("mujoco"):
        robot.remove(old)
    etree.SubElement(
        etree.SubElement(robot, "mujoco"),
        "compiler",
        fusestatic="false",
        discardvisual="true",
        strippath="false",
        angle="radian",
    )
    spec = _mujoco_spec(robot, urdf_path, root, free_base=free_base, sites=sites, keep_joints=keep_joints)
    try:
        model = spec.compile()
    except ValueError as exc:
        hint = "; collision_meshes=False skips the meshes" if collision_meshes and spec.meshes else ""
        raise MujocoModelError(f"{urdf_path}: MuJoCo cannot compile the model: {exc}{hint}") from exc
    return model, report


def _prepare_meshes(
    document: UrdfDocument, package_dirs: Sequence[Path], cache_dir: Path | None, collision_meshes: bool
) -> list[Path]:
    """Resolve every mesh, convert the collision meshes MuJoCo cannot read, drop visuals (and collision
    geometry unless ``collision_meshes``; MuJoCo drops visuals anyway, with ``discardvisual``).

    Returns:
        The source of every converted mesh.
    """
    urdf_path = document.path
    folder: CacheFolder | None = None  # found on the first mesh that needs converting: no folder made otherwise
    work: Path | None = None

    def convert(source: Path, scale: tuple[float, float, float]) -> Path:
        nonlocal folder, work
        if folder is None or work is None:
            work, folder = _mesh_folder(None if cache_dir is None else Path(cache_dir))
        try:
            return convert_mesh(source, scale, work, urdf_path, MujocoModelError)
        except MujocoModelError as exc:
            scratch = folder.scratch() if work == folder.path else None
            if not failed_io(exc) or scratch is None:
                raise
            # the folder passed the write probe but the mesh did not fit (a full disk)
            logger.warning("%s; converting the meshes in a temporary folder instead", exc)
            work = scratch
            return convert_mesh(source, scale, work, urdf_path, MujocoModelError)

    return rewrite_meshes(
        document.robot,
        urdf_path,
        search_dirs(urdf_path, package_dirs),
        readable=_mujoco_can_read,
        convert=convert,
        visuals=False,
        collisions=collision_meshes,
        check_dropped=True,  # so a broken URDF fails here and not later in Pinocchio or a viewer
        error=MujocoModelError,
    )


def _mujoco_spec(
    robot: etree._Element,
    urdf_path: Path,
    root: str,
    *,
    free_base: bool,
    sites: Sequence[tuple[str, str, npt.ArrayLike]],
    keep_joints: Sequence[str] | None,
) -> mujoco.MjSpec:
    """The MuJoCo spec of the prepared URDF ``robot``, welded to ``keep_joints``, with a free joint and ``sites``."""
    xml = etree.tostring(robot, encoding="unicode")
    try:
        spec = mujoco.MjSpec.from_string(xml)
    except ValueError as exc:
        raise MujocoModelError(f"{urdf_path}: MuJoCo cannot import this URDF: {exc}") from exc

    if keep_joints is not None:
        _weld_joints(spec, set(keep_joints), urdf_path)

    if free_base:
        root_body = spec.body(root)
        if root_body is None:  # pragma: no cover - the importer always creates the root body
            raise MujocoModelError(f"{urdf_path}: MuJoCo created no body for the root link {root!r}")
        if spec.joint(FREE_JOINT_NAME) is not None:
            raise MujocoModelError(
                f"{urdf_path}: a joint is already called {FREE_JOINT_NAME!r}; cannot add the free joint"
            )
        root_body.add_freejoint(name=FREE_JOINT_NAME)

    for site_name, body_name, position in sites:
        body = spec.body(body_name)
        if body is None:
            raise MujocoModelError(f"{urdf_path}: site {site_name!r} is on body {body_name!r}, which does not exist")
        pos = np.asarray(position, dtype=float)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise MujocoModelError(f"site {site_name!r}: position must be 3 finite numbers [m], got {position!r}")
        body.add_site(name=site_name, pos=pos.tolist())

    return spec


def _weld_joints(spec: mujoco.MjSpec, keep: set[str], urdf_path: Path) -> None:
    """Delete every joint not in ``keep``, and the joint equalities (mimics) that refer to one."""
    names = {joint.name for joint in spec.joints}
    unknown = sorted(keep - names)
    if unknown:
        raise MujocoModelError(f"{urdf_path}: keep_joints names unknown joints {unknown}; joints: {sorted(names)}")
    for equality in list(spec.equalities):
        if equality.type == mujoco.mjtEq.mjEQ_JOINT and not {equality.name1, equality.name2} <= keep - {""}:
            spec.delete(equality)
    for joint in list(spec.joints):
        if joint.name not in keep:
            spec.delete(joint)


def _mujoco_can_read(path: Path) -> bool:
    """MuJoCo decodes the file natively: OBJ, MSH, or a *binary* STL."""
    return path.suffix.lower() in (".obj", ".msh") or is_binary_stl(path)
