"""A URDF read with yourdfpy, edited in place, and written back without losing what yourdfpy does not model.

:meth:`UrdfDocument.load` parses the file with a strict, safe XML parser (:func:`parse_urdf`) and builds
the yourdfpy model of it (links, joints, inertials, visual and collision geometry, materials), which the
preparations edit: :mod:`kinretarget.urdf.inertia` the mass properties, :mod:`kinretarget.urdf.meshes` the
mesh paths. :meth:`UrdfDocument.write_xml` writes the model back with yourdfpy and carries over from the
file what yourdfpy 0.0.60 drops or rounds (:func:`carry_over`).
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from lxml import etree

from kinretarget.errors import RobotModelError

if TYPE_CHECKING:
    import yourdfpy

__all__ = ["UrdfDocument", "carry_over", "parse_urdf"]

# What yourdfpy writes of each element; any other child in the file is copied over as it is (carry_over):
# the robot's <gazebo>, <transmission>, <sensor> and <mujoco> blocks (yourdfpy does not parse them), a
# joint's <mimic> (MuJoCo makes it an equality constraint; yourdfpy parses it but its writer drops it, as
# <calibration> and <safety_controller>), a link's <contact> (PyBullet reads its friction), and any
# attribute yourdfpy does not write (a collision's concave="yes", a joint's dont_collapse).
_WRITTEN: dict[str, frozenset[str]] = {
    "robot": frozenset({"link", "joint", "material"}),
    "link": frozenset({"inertial", "visual", "collision"}),
    "joint": frozenset({"parent", "child", "origin", "axis", "limit", "dynamics"}),
    "inertial": frozenset({"origin", "mass", "inertia"}),
    "visual": frozenset({"origin", "geometry", "material"}),
    "collision": frozenset({"origin", "geometry"}),
    "geometry": frozenset({"box", "cylinder", "sphere", "mesh"}),
}
# The written children that are matched with the file's to carry over what they lost in turn.
_MATCHED: dict[str, tuple[str, ...]] = {
    "robot": ("link", "joint"),
    "link": ("inertial", "visual", "collision"),
    "visual": ("geometry",),
    "collision": ("geometry",),
}


def parse_urdf(urdf_path: Path, error: type[RobotModelError] = RobotModelError) -> etree._Element:
    """The ``<robot>`` element of a URDF file (comments removed).

    Raises:
        error: the file is missing, not well-formed XML, or its root is not ``<robot>``.
    """
    if not urdf_path.is_file():
        raise error(f"URDF file not found: {urdf_path}")
    # No entity expansion or network access: a URDF is plain XML. (yourdfpy's own loader expands
    # entities and, on a syntax error, silently "recovers" a broken file.)
    parser = etree.XMLParser(resolve_entities=False, no_network=True, remove_comments=True, remove_pis=True)
    try:
        tree = etree.parse(str(urdf_path), parser)
    except (etree.XMLSyntaxError, OSError) as exc:
        raise error(f"malformed URDF {urdf_path}: {exc}") from exc
    robot = tree.getroot()
    if robot.tag != "robot":
        raise error(f"malformed URDF {urdf_path}: the root element is <{robot.tag}>, not <robot>")
    return robot


@dataclass
class UrdfDocument:
    """A URDF file as a yourdfpy model to edit, and the file's XML to carry over what yourdfpy drops.

    Attributes:
        path: the URDF file.
        robot: the yourdfpy model (``yourdfpy.Robot``), edited in place by the preparations.
        source: the file's ``<robot>`` element, not edited.
        error: the exception class raised for this file.
    """

    path: Path
    robot: yourdfpy.Robot
    source: etree._Element
    error: type[RobotModelError] = RobotModelError

    @classmethod
    def load(cls, urdf_path: Path, error: type[RobotModelError] = RobotModelError) -> UrdfDocument:
        """Read a URDF file.

        Raises:
            error: the file is missing or malformed (not XML, or a link, joint or value yourdfpy cannot read).
        """
        import yourdfpy

        urdf_path = Path(urdf_path)
        source = parse_urdf(urdf_path, error)
        try:
            # the parser yourdfpy's URDF.load calls, on the element read safely above
            robot = yourdfpy.URDF._parse_robot(xml_element=source)
        except Exception as exc:  # yourdfpy raises KeyError, AttributeError, ValueError, ... on a bad file
            raise error(f"malformed URDF {urdf_path}: {type(exc).__name__}: {exc}") from exc
        return cls(path=urdf_path, robot=robot, source=source, error=error)

    def root_link(self) -> str:
        """The one link that is no joint's child.

        Raises:
            error: there are none or several.
        """
        children = {joint.child for joint in self.robot.joints}
        roots = [link.name for link in self.robot.links if link.name not in children]
        if len(roots) != 1:
            raise self.error(f"malformed URDF {self.path}: expected one root link, found {roots}")
        return str(roots[0])

    def moving_links(self, *, free_root: str | None) -> set[str]:
        """Links that move with a joint: children of non-fixed joints, plus ``free_root`` (a free base) if given."""
        moving = {str(joint.child) for joint in self.robot.joints if joint.type != "fixed"}
        if free_root is not None:
            moving.add(free_root)
        return moving

    def write_xml(self) -> etree._Element:
        """The ``<robot>`` element of the edited model: yourdfpy's writing, with :func:`carry_over` applied."""
        import yourdfpy

        _drop_empty_textures(self.robot)
        urdf = yourdfpy.URDF(
            robot=self.robot,
            build_scene_graph=False,
            load_meshes=False,
            filename_handler=yourdfpy.filename_handler_null,  # mesh paths are written as they are set
        )
        try:
            written = urdf.write_xml().getroot()
        except (TypeError, ValueError) as exc:  # a value yourdfpy read but cannot write (a joint without type)
            raise self.error(f"malformed URDF {self.path}: yourdfpy cannot write it back: {exc}") from exc
        carry_over(self.source, written)
        etree.indent(written, space="  ")
        return written

    def to_bytes(self) -> bytes:
        """:meth:`write_xml` as a UTF-8 file with an XML declaration."""
        return etree.tostring(self.write_xml(), encoding="utf-8", xml_declaration=True)


def _drop_empty_textures(robot: yourdfpy.Robot) -> None:
    """Drop each ``<texture>`` without a file (meaningless): yourdfpy reads it, but its writer fails on it."""
    materials = [*robot.materials, *(visual.material for link in robot.links for visual in link.visuals)]
    for material in materials:
        if material is not None and material.texture is not None and material.texture.filename is None:
            material.texture = None


def carry_over(source: etree._Element, written: etree._Element) -> None:
    """Copy into ``written`` (what yourdfpy wrote for the file's element ``source``) what yourdfpy lost of it.

    That is the attributes it does not write, the children it does not model (``_WRITTEN``), recursively
    through links, joints, inertials, visuals, collisions and geometries; and every ``<origin>`` as the
    file has it: yourdfpy keeps an origin as a 4x4 matrix and writes it back through an Euler
    decomposition, which changes the numbers of about one origin in ten of the bundled robots (by 1e-16,
    or to an equivalent rpy), whereas no preparation moves a frame.
    """
    for key, value in source.attrib.items():
        if key not in written.attrib:
            written.set(key, value)
    modelled = _WRITTEN.get(str(source.tag), frozenset())
    for child in source:
        if not isinstance(child.tag, str):
            continue
        if child.tag not in modelled:
            written.append(copy.deepcopy(child))
        elif child.tag == "origin":
            old = written.find("origin")
            if old is not None:
                written.replace(old, copy.deepcopy(child))
    for source_child, written_child in _matched(source, written):
        carry_over(source_child, written_child)


def _matched(source: etree._Element, written: etree._Element) -> Iterator[tuple[etree._Element, etree._Element]]:
    """Pairs of a child of ``source`` and what yourdfpy wrote for it: links and joints by name, the other
    children by position, when the edit kept all of them (dropped visuals are not matched)."""
    for tag in _MATCHED.get(str(source.tag), ()):
        ours, theirs = source.findall(tag), written.findall(tag)
        if tag in ("link", "joint"):
            by_name = {element.get("name"): element for element in theirs}
            yield from ((element, by_name[element.get("name")]) for element in ours if element.get("name") in by_name)
        elif len(ours) == len(theirs):
            yield from zip(ours, theirs, strict=True)
