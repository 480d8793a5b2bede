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

import hashlib
import logging
import os
import re
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import numpy.typing as npt
from lxml import etree

from kinretarget.errors import RobotModelError

logger = logging.getLogger(__name__)

FREE_JOINT_NAME = "root_joint"
"""Name of the free joint added for a free base (Pinocchio's free-flyer is called the same)."""

REPAIRED_MASS = 1e-5
"""Mass given to a link whose mass is missing, zero or negative [kg]."""

REPAIRED_INERTIA = 1e-8
"""Principal moment given to a link whose inertia is missing or not physical [kg m^2]."""

# Below these, MuJoCo either rejects a moving body (mjMINVAL = 1e-15) or the value is noise.
_MIN_MASS = 1e-12
_MIN_PRINCIPAL_INERTIA = 1e-14
# MuJoCo checks A + B >= C exactly on its own eigen-decomposition; keep a relative margin so a
# tensor on the boundary (thin ring, flat plate) cannot pass here and fail there through rounding.
_TRIANGLE_MARGIN = 1e-9

_CACHE_FORMAT_VERSION = "1"
_COLLADA_UNIT = re.compile(rb"<unit\b[^>]*\bmeter\s*=\s*[\"']([^\"']+)[\"']")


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
    """The folder converted meshes are written to when no ``cache_dir`` is given."""
    import platformdirs

    return Path(platformdirs.user_cache_dir("kinretarget")) / "mujoco_meshes"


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
    robot = _parse_urdf(urdf_path)
    root_link = _root_link(robot, urdf_path)
    if free_base and root_link == "world":
        raise MujocoModelError(
            f"{urdf_path}: the root link is 'world', i.e. the robot is fixed to the world; "
            "build it with free_base=False"
        )

    moving = _moving_links(robot, root_link if free_base else None)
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

    search_dirs = [urdf_path.resolve().parent, *(Path(d) for d in package_dirs)]
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    for element in [*robot.iterfind("link/visual"), *robot.iterfind("link/collision")]:
        is_visual = element.tag == "visual"
        for mesh in element.iter("mesh"):
            # Resolved even where the geometry is then dropped, so a broken URDF fails here and
            # not later in Pinocchio or a viewer.
            source = _resolve_mesh(mesh.get("filename"), search_dirs, urdf_path)
            if is_visual or not collision_meshes:
                continue
            if _mujoco_can_read(source):
                mesh.set("filename", str(source))
            else:
                converted = _convert_mesh(source, _mesh_scale(mesh, urdf_path), cache, urdf_path)
                mesh.set("filename", str(converted))
                # The scale is baked into the converted file.
                mesh.attrib.pop("scale", None)
                report.converted_meshes.append(source)
        # MuJoCo drops visuals anyway (discardvisual); removing them first also skips their meshes.
        if is_visual or not collision_meshes:
            parent = element.getparent()
            assert parent is not None
            parent.remove(element)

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

    xml = etree.tostring(robot, encoding="unicode")
    try:
        spec = mujoco.MjSpec.from_string(xml)
    except ValueError as exc:
        raise MujocoModelError(f"{urdf_path}: MuJoCo cannot import this URDF: {exc}") from exc

    if keep_joints is not None:
        _weld_joints(spec, set(keep_joints), urdf_path)

    if free_base:
        root_body = spec.body(root_link)
        if root_body is None:  # pragma: no cover - the importer always creates the root body
            raise MujocoModelError(f"{urdf_path}: MuJoCo created no body for the root link {root_link!r}")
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

    try:
        model = spec.compile()
    except ValueError as exc:
        hint = "; collision_meshes=False skips the meshes" if collision_meshes and spec.meshes else ""
        raise MujocoModelError(f"{urdf_path}: MuJoCo cannot compile the model: {exc}{hint}") from exc
    return model, report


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


def _parse_urdf(urdf_path: Path) -> etree._Element:
    """The ``<robot>`` element of a URDF file."""
    if not urdf_path.is_file():
        raise MujocoModelError(f"URDF file not found: {urdf_path}")
    # No entity expansion or network access: a URDF is plain XML.
    parser = etree.XMLParser(resolve_entities=False, no_network=True, remove_comments=True)
    try:
        tree = etree.parse(str(urdf_path), parser)
    except (etree.XMLSyntaxError, OSError) as exc:
        raise MujocoModelError(f"malformed URDF {urdf_path}: {exc}") from exc
    robot = tree.getroot()
    if robot.tag != "robot":
        raise MujocoModelError(f"malformed URDF {urdf_path}: the root element is <{robot.tag}>, not <robot>")
    return robot


def _root_link(robot: etree._Element, urdf_path: Path) -> str:
    """The one link that is no joint's child."""
    links = [link.get("name", "") for link in robot.iterfind("link")]
    children = {child.get("link") for child in robot.iterfind("joint/child")}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise MujocoModelError(f"malformed URDF {urdf_path}: expected one root link, found {roots}")
    return roots[0]


def _moving_links(robot: etree._Element, free_root: str | None) -> set[str]:
    """Links that carry a joint in MuJoCo: children of non-fixed joints, plus a free root."""
    moving = {
        child.get("link", "")
        for joint in robot.iterfind("joint")
        if joint.get("type") != "fixed"
        for child in joint.iterfind("child")
    }
    if free_root is not None:
        moving.add(free_root)
    return moving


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
        _write_inertial(inertial, REPAIRED_MASS, REPAIRED_INERTIA)
        return "no <inertial> on a moving link"

    mass_element = inertial.find("mass")
    mass = _float_or_nan(mass_element.get("value") if mass_element is not None else None)
    inertia_element = inertial.find("inertia")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    values = [_float_or_nan(inertia_element.get(k) if inertia_element is not None else None) for k in keys]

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
        _set_child(inertial, "mass", value=repr(mass))
    else:
        _write_inertial(inertial, mass, inertia)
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


def _write_inertial(inertial: etree._Element, mass: float, inertia: float) -> None:
    """Set the mass [kg] and a diagonal inertia [kg m^2], keeping ``<origin>``."""
    _set_child(inertial, "mass", value=repr(mass))
    d = repr(inertia)
    _set_child(inertial, "inertia", ixx=d, iyy=d, izz=d, ixy="0", ixz="0", iyz="0")


def _set_child(parent: etree._Element, tag: str, **attributes: str) -> None:
    child = parent.find(tag)
    if child is None:
        child = etree.SubElement(parent, tag)
    child.attrib.clear()
    child.attrib.update(attributes)


def _float_or_nan(text: str | None) -> float:
    try:
        return float(text) if text is not None else float("nan")
    except ValueError:
        return float("nan")


def _resolve_mesh(uri: str | None, search_dirs: Sequence[Path], urdf_path: Path) -> Path:
    """The existing file a URDF mesh URI points at.

    ``search_dirs[0]`` is the URDF's folder; the others are the package folders.
    """
    if not uri:
        raise MujocoModelError(f"{urdf_path}: a <mesh> has no filename")
    candidates: list[Path] = []
    if uri.startswith("package://"):
        package, _, rest = uri[len("package://") :].partition("/")
        for directory in search_dirs[1:]:
            candidates += [
                directory / package / rest,
                directory / "example-robot-data" / "robots" / package / rest,
            ]
            if directory.name == package:  # a package folder given directly
                candidates.append(directory / rest)
    else:
        path = Path(uri[len("file://") :] if uri.startswith("file://") else uri)
        candidates = [path] if path.is_absolute() else [directory / path for directory in search_dirs]
    for candidate in candidates:
        if candidate.is_file():
            return candidate.resolve()
    tried = ", ".join(str(c) for c in candidates) or "no package folder was given"
    raise MujocoModelError(f"{urdf_path}: mesh {uri!r} not found (tried {tried})")


def _mujoco_can_read(path: Path) -> bool:
    """MuJoCo decodes the file natively: OBJ, MSH, or a *binary* STL."""
    suffix = path.suffix.lower()
    if suffix in (".obj", ".msh"):
        return True
    if suffix != ".stl":
        return False
    # A binary STL is an 80-byte header, a face count, then 50 bytes per face. Its header may
    # well start with "solid", so that word does not tell ASCII apart; the size does.
    size = path.stat().st_size
    if size < 84:
        return False
    with path.open("rb") as handle:
        handle.seek(80)
        n_faces = int.from_bytes(handle.read(4), "little")
    return size == 84 + 50 * n_faces and n_faces > 0


def _mesh_scale(mesh: etree._Element, urdf_path: Path) -> tuple[float, float, float]:
    """The URDF ``scale`` attribute of a ``<mesh>`` (default 1 1 1)."""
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
        raise MujocoModelError(f"{urdf_path}: mesh {mesh.get('filename')!r} has an invalid scale {text!r}")
    return (values[0], values[1], values[2])


def _convert_mesh(source: Path, scale: tuple[float, float, float], cache_dir: Path, urdf_path: Path) -> Path:
    """Convert a mesh to a scaled binary STL in ``cache_dir``, once per (file, mtime, scale).

    Returns:
        The path of the binary STL.
    """
    import trimesh

    stat = source.stat()
    key = f"{_CACHE_FORMAT_VERSION}\0{source}\0{stat.st_mtime_ns}\0{stat.st_size}\0{scale!r}"
    digest = hashlib.sha256(key.encode()).hexdigest()[:20]
    target = cache_dir / f"{source.stem}-{digest}.stl"
    if target.is_file():
        return target

    try:
        mesh = trimesh.load(str(source), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many unrelated types for unreadable files
        raise MujocoModelError(f"{urdf_path}: cannot read mesh {source}: {exc}") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MujocoModelError(f"{urdf_path}: mesh {source} has no triangles")
    factor = np.array(scale, dtype=float) * _collada_unit(source)
    # A mirroring scale (negative determinant) also flips the winding, which trimesh does here.
    mesh.apply_transform(np.diag([*factor, 1.0]))

    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
        # Write then rename, so a concurrent build never reads a half-written file.
        fd, tmp_name = tempfile.mkstemp(dir=cache_dir, prefix=f".{source.stem}-", suffix=".stl.tmp")
        try:
            encoded = mesh.export(file_type="stl")
            assert isinstance(encoded, bytes)  # trimesh's "stl" is the binary writer
            with os.fdopen(fd, "wb") as handle:
                handle.write(encoded)
            os.replace(tmp_name, target)
        except BaseException:
            Path(tmp_name).unlink(missing_ok=True)
            raise
    except OSError as exc:
        raise MujocoModelError(
            f"{urdf_path}: cannot write the converted mesh of {source} to {cache_dir}: {exc}"
        ) from exc
    logger.info("converted mesh %s -> %s (scale %s)", source, target, scale)
    return target


def _collada_unit(source: Path) -> float:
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
