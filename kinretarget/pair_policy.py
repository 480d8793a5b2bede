"""Which link pairs self-collision skips: the one policy of the checker (coal) and the simulator (PyBullet).

A pair of links is never checked when

1. they are **adjacent**: one is the other's nearest ancestor that carries collision geometry, so links
   joined through geometry-less links (a 2- or 3-dof joint's massless middle links) count as adjacent
   (:func:`nearest_carrying_ancestor`; PyBullet's own parent/child rule is the case without such links);
2. the robot's **SRDF** disables them (``disable_collisions``; :func:`srdf_pairs`);
3. they are **in contact at the neutral posture** (overlapping meshes of the model, not collisions of a
   motion), measured by each engine on the shapes it checks: :meth:`kinretarget.collision.SelfCollision.build`
   on coal's, :class:`kinretarget.sim.Simulation` on PyBullet's (closer than ``touching_distance``).

The checker also skips pairs its arms cannot move relative to each other (it checks the arms only); the
simulator checks every other pair.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Callable, Collection, Sequence
from typing import TYPE_CHECKING, NamedTuple, TypeVar

import pinocchio as pin

from kinretarget.errors import RobotModelError

if TYPE_CHECKING:
    from kinretarget.robots import Robot

__all__ = ["SrdfPairs", "nearest_carrying_ancestor", "read_srdf_pairs", "srdf_pairs"]

K = TypeVar("K")


def nearest_carrying_ancestor(node: K, parent: Callable[[K], K], carrying: Collection[K], root: K) -> K | None:
    """The nearest proper ancestor of ``node`` that carries geometry (rule 1), or None.

    Args:
        node: a link (or the joint that carries it).
        parent: its parent.
        carrying: the nodes with collision geometry.
        root: the top of the tree; the walk stops there (it is returned only if it carries geometry).
    """
    if node == root:
        return None
    j = parent(node)
    while j != root and j not in carrying:
        j = parent(j)
    return j if j in carrying else None


class SrdfPairs(NamedTuple):
    """The ``disable_collisions`` entries of an SRDF, as :func:`read_srdf_pairs` reads them."""

    pairs: set[frozenset[str]]
    """Link-name pairs whose two links are in the model."""
    entries: int
    """Number of entries read."""
    missing: list[str]
    """Link names the model lacks."""
    commented: list[str]
    """Link names of entries that are commented out."""


def read_srdf_pairs(path: str, model: pin.Model) -> SrdfPairs:
    """The SRDF's ``disable_collisions`` pairs whose two links are in ``model``.

    Returns:
        The pairs, the number of entries read, the link names the model lacks and those of commented-out
        entries (:class:`SrdfPairs`).

    Raises:
        RobotModelError: the file is missing or is not well-formed XML.
    """
    try:
        parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
        root = ET.parse(path, parser=parser).getroot()
    except FileNotFoundError as exc:
        raise RobotModelError(f"SRDF file {path} does not exist") from exc
    except ET.ParseError as exc:
        raise RobotModelError(f"SRDF file {path} is not well-formed XML: {exc}") from exc
    pairs: set[frozenset[str]] = set()
    missing: set[str] = set()
    commented: set[str] = set()
    n = 0
    for element in root.iter():
        if element.tag is ET.Comment:
            for entry in re.findall(r"<disable_collisions[^>]*>", element.text or ""):
                commented.update(re.findall(r'link[12]="([^"]+)"', entry))
            continue
        if element.tag != "disable_collisions":
            continue
        n += 1
        a, b = element.get("link1", ""), element.get("link2", "")
        absent = [name for name in (a, b) if not model.existFrame(name)]
        missing.update(absent)
        if not absent:
            pairs.add(frozenset((a, b)))
    return SrdfPairs(pairs, n, sorted(missing), sorted(commented))


def srdf_pairs(robot: Robot, notes: list[str]) -> set[frozenset[str]]:
    """The link pairs the robot's SRDF disables (none without one); what was ignored goes to ``notes``."""
    if not robot.spec.collision.srdf:
        return set()
    model = robot.model
    srdf = str(robot.spec.resolve(robot.spec.collision.srdf))
    disabled, n_entries, missing, commented = read_srdf_pairs(srdf, model)
    if missing:
        notes.append(
            f"SRDF {srdf}: {len(missing)} link names the model lacks ({_names(missing)}); the "
            f"disable_collisions entries naming them were ignored"
        )
    if not disabled:
        why = (
            f"its {n_entries} disable_collisions entries name links the model lacks"
            if n_entries
            else ("it has no disable_collisions entry")
        )
        if commented:
            lacking = [c for c in commented if not model.existFrame(c)]
            why += f"; the ones in comments name {_names(commented)}"
            if len(lacking) == len(commented):
                why += ", links the model lacks (another robot's)"
            elif lacking:
                why += f" ({len(lacking)} of them links the model lacks)"
        notes.append(f"SRDF {srdf} removed nothing: {why}")
    return disabled


def _names(names: Sequence[str], limit: int = 6) -> str:
    return ", ".join(names[:limit]) + (", ..." if len(names) > limit else "")
