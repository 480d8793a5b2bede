"""The one rule for a link's mass properties, shared by the PyBullet and MuJoCo preparations.

Both simulators get a link's mass properties wrong, or refuse them, in the same cases:

* PyBullet makes a moving link without ``<inertial>`` a 1 kg body and a free base of zero mass static; it
  diagonalises the tensor and silently *zeroes* one with a negative principal moment or one that breaks
  the triangle inequality (the largest moment exceeds the sum of the other two).
* MuJoCo refuses to compile a moving body whose mass or smallest moment is below ``mjMINVAL`` (1e-15), a
  non-zero tensor without positive eigenvalues (its URDF importer reads a full inertia), and a tensor
  with ``A + B < C``, on any body.

Both check the triangle inequality on their own eigen-decomposition: measured on random rotated tensors,
both accept a relative slack of 1e-14 and refuse a quarter to a third of exactly-on-the-boundary ones (a flat
plate, a thin rod), so the rule keeps a margin, :data:`TRIANGLE_MARGIN`, well above that rounding.

The rule (:func:`inertial_defect`):

* a *moving* link (the child of a non-fixed joint, or a free base) has an ``<inertial>``, a finite mass of
  at least :data:`MIN_MASS`, and a finite tensor whose smallest principal moment exceeds
  :data:`MIN_PRINCIPAL_INERTIA`;
* a *welded* link has no ``<inertial>``, or a finite mass >= 0 and a tensor that is zero or positive
  definite as above;
* every non-zero tensor satisfies ``A + B >= (1 + TRIANGLE_MARGIN) C`` for its principal moments
  ``A <= B <= C``.

The repair (:func:`repair_inertial`), changing as little as possible and keeping the centre of mass:

* a moving link without ``<inertial>`` gets a mass and a tensor (on the diagonal, at the link's origin)
  of :data:`CARRIED_SHARE` of the link it carries (:func:`carried_inertials`: the nearest link below it
  whose mass properties follow the rule; the mass, and the smallest principal moment), and at least
  :data:`REPAIRED_MASS` and :data:`REPAIRED_INERTIA`;
* a bad mass becomes that mass on a moving link, 0 on a welded one;
* a tensor that is not finite or not positive definite becomes that tensor;
* a positive-definite tensor that only breaks the triangle inequality keeps its axes and largest moment,
  and its two smaller moments are raised by the same amount, just enough to satisfy it with a margin of
  ``1e-5 C``.

Why a share of the carried link: the links without mass properties are mostly the intermediate links of a
two- or three-axis joint (the human model's shoulders, icub's hips and wrists). With a near-zero inertia
there, the joint-space inertia matrix is singular where two of the joint's axes align (gimbal lock), and
PyBullet's motors then throw the middle joint round (measured: the human model's ``right_shoulder_Y``
swung to pi at ``right_shoulder_X`` = 1.51 rad, on 7 of 194 clips with 1e-5 kg and 1e-8 kg m^2; none with
1 % of the upper arm). A hundredth of the carried link keeps the matrix as well conditioned as a real
ball joint's and changes the robot's mass by about as much.

A welded link without ``<inertial>`` is no defect, but neither simulator reads it as Pinocchio does (massless):
:func:`zero_welded_inertials` gives it an explicit zero one.

PyBullet's preparation refuses a model with defects unless asked to repair it
(:func:`kinretarget.sim.model.prepare_urdf`); MuJoCo's always repairs
(:func:`kinretarget.mujoco_model.build_mujoco_model`). Both list what they repaired.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Set
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import yourdfpy

logger = logging.getLogger(__name__)

__all__ = [
    "CARRIED_SHARE",
    "MIN_MASS",
    "MIN_PRINCIPAL_INERTIA",
    "REPAIRED_INERTIA",
    "REPAIRED_MASS",
    "TRIANGLE_MARGIN",
    "carried_inertials",
    "inertia_defects",
    "inertial_defect",
    "repair_inertial",
    "repair_inertias",
    "zero_welded_inertials",
]

MIN_MASS = 1e-9
"""A moving link lighter than this [kg] counts as massless."""

MIN_PRINCIPAL_INERTIA = 1e-14
"""A tensor whose smallest principal moment is not above this [kg m^2] counts as not positive definite."""

TRIANGLE_MARGIN = 1e-12
"""Relative margin of the triangle inequality ``A + B >= (1 + margin) C``: a hundred times the rounding
of either simulator's own check."""

REPAIRED_MASS = 1e-5
"""The least mass given to a moving link whose mass is missing or too small [kg]."""

REPAIRED_INERTIA = 1e-8
"""The least principal moment given to a link whose inertia is missing or not physical [kg m^2]."""

CARRIED_SHARE = 0.01
"""The share of the carried link's mass and smallest principal moment a repaired link gets."""

_REPAIR_MARGIN = 1e-5  # the repaired triangle's slack, relative to C: far above any check's rounding


def _tensor(inertial: yourdfpy.Inertial | None) -> np.ndarray:
    """The 3x3 tensor of an inertial [kg m^2] (NaN where it has none)."""
    if inertial is None or inertial.inertia is None:
        return np.full((3, 3), np.nan)
    return np.asarray(inertial.inertia, dtype=float)


def _mass(inertial: yourdfpy.Inertial | None) -> float:
    """The mass of an inertial [kg] (NaN where it has none)."""
    return float("nan") if inertial is None or inertial.mass is None else float(inertial.mass)


def _shown(tensor: np.ndarray) -> str:
    values = (tensor[0, 0], tensor[0, 1], tensor[0, 2], tensor[1, 1], tensor[1, 2], tensor[2, 2])
    return "[" + ", ".join(f"{v:g}" for v in values) + "] kg m^2"


def _mass_is_bad(mass: float, moving: bool) -> bool:
    return not np.isfinite(mass) or mass < (MIN_MASS if moving else 0.0)


def _tensor_problem(tensor: np.ndarray, moving: bool) -> str | None:
    """What is wrong with a tensor under the rule, or None."""
    if not moving and np.all(tensor == 0.0):
        return None  # a welded link may be massless or inertia-free (sensor frames, tool points)
    if not np.all(np.isfinite(tensor)):
        return f"inertia {_shown(tensor)} missing or not finite"
    a, b, c = np.linalg.eigvalsh(tensor)  # ascending
    if a <= MIN_PRINCIPAL_INERTIA:
        return f"inertia {_shown(tensor)} not positive definite"
    if a + b < (1.0 + TRIANGLE_MARGIN) * c:
        return f"inertia {_shown(tensor)} breaks the triangle inequality (PyBullet would zero it, MuJoCo refuse it)"
    return None


def inertial_defect(link: yourdfpy.Link, *, moving: bool = True) -> str | None:
    """Why a link's mass properties break the rule (this module's docstring), or None.

    Args:
        link: the yourdfpy link.
        moving: the link moves with a joint (or is a free base).
    """
    inertial = link.inertial
    if inertial is None:
        return "no <inertial>" if moving else None
    reasons = []
    mass = _mass(inertial)
    if _mass_is_bad(mass, moving):
        reasons.append(f"mass {mass:g} kg")
    problem = _tensor_problem(_tensor(inertial), moving)
    if problem is not None:
        reasons.append(problem)
    return ", ".join(reasons) if reasons else None


def repair_inertial(link: yourdfpy.Link, *, moving: bool, carried: yourdfpy.Inertial | None = None) -> None:
    """Give a link mass properties that follow the rule, changing as little as possible (in place).

    See this module's docstring for what is changed; the inertial's origin is kept.

    Args:
        link: the yourdfpy link.
        moving: the link moves with a joint (or is a free base).
        carried: the mass properties of the link it carries (:func:`carried_inertials`), None if it
            carries none: the repair then gives :data:`REPAIRED_MASS` and :data:`REPAIRED_INERTIA`.
    """
    import yourdfpy

    mass, moment = REPAIRED_MASS, REPAIRED_INERTIA
    if carried is not None:
        mass = max(mass, CARRIED_SHARE * _mass(carried))
        moment = max(moment, CARRIED_SHARE * float(np.linalg.eigvalsh(_tensor(carried))[0]))
    inertial = link.inertial
    if inertial is None:
        inertial = link.inertial = yourdfpy.Inertial()
    if _mass_is_bad(_mass(inertial), moving):
        inertial.mass = mass if moving else 0.0
    tensor = _tensor(inertial)
    problem = _tensor_problem(tensor, moving)
    if problem is None:
        return
    if "triangle" not in problem:
        inertial.inertia = np.eye(3) * moment
        return
    moments, axes = np.linalg.eigh(tensor)
    deficit = (moments[2] - moments[0] - moments[1]) + _REPAIR_MARGIN * moments[2]
    moments[:2] += 0.5 * deficit
    inertial.inertia = axes @ np.diag(moments) @ axes.T


def carried_inertials(robot: yourdfpy.Robot, names: Set[str], moving: Set[str]) -> dict[str, yourdfpy.Inertial]:
    """``{link: inertial}`` for each link in ``names``: the nearest link below it whose mass properties follow
    the rule and are not zero (the heaviest where several are as near), if any."""
    children: dict[str, list[str]] = {}
    for joint in robot.joints:
        children.setdefault(joint.parent, []).append(joint.child)
    links = {link.name: link for link in robot.links}
    found = {}
    for name in names:
        level = children.get(name, [])
        while level:
            sound = [
                links[c].inertial
                for c in level
                if links[c].inertial is not None
                and inertial_defect(links[c], moving=c in moving) is None
                and _mass(links[c].inertial) > 0.0
                and np.any(_tensor(links[c].inertial) != 0.0)
            ]
            if sound:
                found[name] = max(sound, key=_mass)
                break
            level = [g for c in level for g in children.get(c, [])]
    return found


def inertia_defects(robot: yourdfpy.Robot, moving: Set[str]) -> dict[str, str]:
    """``{link: defect}`` for every link of ``robot`` whose mass properties break the rule."""
    defects = {}
    for link in robot.links:
        defect = inertial_defect(link, moving=link.name in moving)
        if defect is not None:
            defects[link.name] = defect
    return defects


def repair_inertias(
    robot: yourdfpy.Robot, defects: Mapping[str, str], moving: Set[str], urdf_path: Path
) -> tuple[str, ...]:
    """Repair the links named in ``defects`` (in place, :func:`repair_inertial` with what each carries).

    Returns:
        ``"<link>: <defect>"`` for each, in the file's order.
    """
    carried = carried_inertials(robot, set(defects), moving)
    repaired = []
    for link in robot.links:
        if link.name in defects:
            repair_inertial(link, moving=link.name in moving, carried=carried.get(link.name))
            repaired.append(f"{link.name}: {defects[link.name]}")
    if repaired:
        logger.info("%s: repaired the mass properties of %d links: %s", urdf_path, len(repaired), "; ".join(repaired))
    return tuple(repaired)


def zero_welded_inertials(robot: yourdfpy.Robot, moving: Set[str]) -> tuple[str, ...]:
    """Give every welded link without ``<inertial>`` an explicit zero one (in place): massless, as in Pinocchio.

    Not a defect, but neither simulator reads a missing ``<inertial>`` as Pinocchio does: PyBullet makes
    the link a 1 kg body, MuJoCo infers its mass from its collision geoms (at 1000 kg/m^3).

    Returns:
        The links given one, in the file's order.
    """
    import yourdfpy

    zeroed = []
    for link in robot.links:
        if link.name not in moving and link.inertial is None:
            link.inertial = yourdfpy.Inertial(mass=0.0, inertia=np.zeros((3, 3)))
            zeroed.append(link.name)
    return tuple(zeroed)
