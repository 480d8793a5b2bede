"""Build a MuJoCo model from a URDF with the same bodies, joints and kinematics as Pinocchio's.

MuJoCo's own URDF importer is used, after four fixes made on the XML first:

* ``package://`` and relative mesh paths are resolved against the given package folders;
* meshes MuJoCo cannot decode (Collada, ASCII STL, ...) are converted once to binary STL in a cache;
* degenerate inertias (which MuJoCo refuses to compile) are replaced by a tiny valid one;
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
from kinretarget.urdf_tools import (
    REPAIRED_INERTIA,
    REPAIRED_MASS,
    convert_mesh,
    float_or_nan,
    is_binary_stl,
    mesh_scale,
    moving_links,
    parse_urdf,
    resolve_mesh,
    root_link,
    set_child,
    write_inertial,
)

logger = logging.getLogger(__name__)

FREE_JOINT_NAME = "root_joint"
"""Name of the free joint added for a free base (Pinocchio's free-flyer is called the same)."""

# Below these, MuJoCo either rejects a moving body (mjMINVAL = 1e-15) or the value is noise.
_MIN_MASS = 1e-12
_MIN_PRINCIPAL_INERTIA = 1e-14
# MuJoCo checks A + B >= C exactly on its own eigen-decomposition; keep a relative margin so a
# tensor on the boundary (thin ring, flat plate) cannot pass here and fail there through rounding.
_TRIANGLE_MARGIN = 1e-9


class MujocoModelError(RobotModelError):
    """A URDF, or a mesh it references, that cannot be turned into a MuJoCo model."""


@dataclass
class BuildReport:
    """What :func:`build_mujoco_model_with_report` had to change to make the URDF compile.

    Attributes:
        urdf_path: the URDF that was built.
        converted_meshes: source meshes converted to binary STL (or found already converted in the cache).
        repaired_inertias: ``"<link>: <reason>"`` for every link whose inertial was replaced.
    """

    urdf_path: Path
    converted_meshes: list[Path] = field(default_factory=list)
    repaired_inertias: list[str] = field(default_factory=list)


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
    robot = parse_urdf(urdf_path, MujocoModelError)
    root = root_link(robot, urdf_path, MujocoModelError)
    if free_base and root == "world":
        raise MujocoModelError(
            f"{urdf_path}: the root link is 'world', i.e. the robot is fixed to the world; "
            "build it with free_base=False"
        )

    _repair_inertias(robot, moving_links(robot, root if free_base else None), urdf_path, report)
    _prepare_meshes(robot, urdf_path, package_dirs, cache_dir, collision_meshes, report)
    for old in robot.findall("mujoco"):
        robot.remove(old)
    mujoco_block = etree.SubElement(robot, "mujoco")
    etree.SubElement(
        mujoco_block,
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


def _repair_inertias(robot: etree._Element, moving: set[str], urdf_path: Path, report: BuildReport) -> None:
    """Replace the degenerate inertias of the URDF's links (MuJoCo refuses them), noted in ``report``."""
    for link in robot.iterfind("link"):
        reason = _repair_inertial(link, link.get("name", "") in moving)
        if reason is not None:
            report.repaired_inertias.append(f"{link.get('name')}: {reason}")
    if report.repaired_inertias:
        logger.info(
            "%s: replaced %d degenerate inertias: %s",
            urdf_path,
            len(report.repaired_inertias),
            "; ".join(report.repaired_inertias),
        )


def _prepare_meshes(
    robot: etree._Element,
    urdf_path: Path,
    package_dirs: Sequence[Path],
    cache_dir: Path | None,
    collision_meshes: bool,
    report: BuildReport,
) -> None:
    """Resolve every mesh, convert the collision meshes MuJoCo cannot read, drop visuals (and collision
    meshes unless ``collision_meshes``)."""
    search_dirs = [urdf_path.resolve().parent, *(Path(d) for d in package_dirs)]
    cache: Path | None = None  # found on the first mesh that needs converting: no folder made otherwise
    cache_folder_: CacheFolder | None = None
    for element in [*robot.iterfind("link/visual"), *robot.iterfind("link/collision")]:
        is_visual = element.tag == "visual"
        for mesh in element.iter("mesh"):
            # Resolved even where the geometry is then dropped, so a broken URDF fails here and
            # not later in Pinocchio or a viewer.
            source = resolve_mesh(mesh.get("filename"), search_dirs, urdf_path, MujocoModelError)
            if is_visual or not collision_meshes:
                continue
            if _mujoco_can_read(source):
                mesh.set("filename", str(source))
                continue
            if cache is None:
                cache, cache_folder_ = _mesh_folder(None if cache_dir is None else Path(cache_dir))
            scale = mesh_scale(mesh, urdf_path, MujocoModelError)
            try:
                converted = convert_mesh(source, scale, cache, urdf_path, MujocoModelError)
            except MujocoModelError as exc:
                in_cache = cache_folder_ is not None and cache == cache_folder_.path
                scratch = cache_folder_.scratch() if cache_folder_ is not None and in_cache else None
                if not failed_io(exc) or scratch is None:
                    raise
                # the folder passed the write probe but the mesh did not fit (a full disk)
                logger.warning("%s; converting the meshes in a temporary folder instead", exc)
                cache = scratch
                converted = convert_mesh(source, scale, cache, urdf_path, MujocoModelError)
            mesh.set("filename", str(converted))
            # The scale is baked into the converted file.
            mesh.attrib.pop("scale", None)
            report.converted_meshes.append(source)
        # MuJoCo drops visuals anyway (discardvisual); removing them first also skips their meshes.
        if is_visual or not collision_meshes:
            parent = element.getparent()
            assert parent is not None
            parent.remove(element)


def _mujoco_spec(
    robot: etree._Element,
    urdf_path: Path,
    root: str,
    *,
    free_base: bool,
    sites: Sequence[tuple[str, str, npt.ArrayLike]],
    keep_joints: Sequence[str] | None,
) -> mujoco.MjSpec:
    """The MuJoCo spec of the prepared URDF, welded to ``keep_joints``, with a free joint and ``sites``."""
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


def _repair_inertial(link: etree._Element, moving: bool) -> str | None:
    """Replace a link's inertial by a tiny valid one if MuJoCo would reject it.

    Args:
        link: a ``<link>`` element, edited in place.
        moving: the link gets a joint in MuJoCo, so it needs a positive mass and inertia.

    Returns:
        Why the inertial was replaced, or None if it was kept.
    """
    inertial = link.find("inertial")
    if inertial is None:
        if not moving:
            return None  # a massless welded body is fine in MuJoCo
        inertial = etree.SubElement(link, "inertial")
        write_inertial(inertial, REPAIRED_MASS, REPAIRED_INERTIA)
        return "no <inertial> on a moving link"

    mass_element = inertial.find("mass")
    mass = float_or_nan(mass_element.get("value") if mass_element is not None else None)
    inertia_element = inertial.find("inertia")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    values = [float_or_nan(inertia_element.get(k) if inertia_element is not None else None) for k in keys]

    # A welded body may be massless or inertia-free (sensor frames, tool points); MuJoCo only rejects
    # negative or non-physical values there. A moving body needs both strictly positive.
    reasons = []
    if not (np.isfinite(mass) and (mass > _MIN_MASS or (not moving and mass >= 0.0))):
        reasons.append(f"mass {mass:g} kg")
        mass = REPAIRED_MASS
    inertia: float | None = None
    welded_zero = not moving and all(v == 0.0 for v in values)
    if not (welded_zero or _inertia_is_physical(values)):
        shown = ", ".join(f"{v:g}" for v in values)
        reasons.append(f"inertia [{shown}] not positive definite or violates A + B >= C")
        inertia = REPAIRED_INERTIA
    if not reasons:
        return None
    if inertia is None:
        # Mass alone was bad; keep the (valid) tensor.
        set_child(inertial, "mass", value=repr(mass))
    else:
        write_inertial(inertial, mass, inertia)
    return ", ".join(reasons)


def _inertia_is_physical(values: Sequence[float]) -> bool:
    """The URDF tensor ``(ixx, ixy, ixz, iyy, iyz, izz)`` [kg m^2] is one MuJoCo accepts."""
    if not all(np.isfinite(values)):
        return False
    ixx, ixy, ixz, iyy, iyz, izz = values
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    a, b, c = np.linalg.eigvalsh(tensor)  # ascending, so c is the largest
    if a <= _MIN_PRINCIPAL_INERTIA:
        return False
    return bool(a + b >= c * (1.0 + _TRIANGLE_MARGIN))


def _mujoco_can_read(path: Path) -> bool:
    """MuJoCo decodes the file natively: OBJ, MSH, or a *binary* STL."""
    return path.suffix.lower() in (".obj", ".msh") or is_binary_stl(path)
