"""The collision shapes of a check: a model's meshes, their convex hulls, or capsules that contain them.

Hulls contain the meshes and capsules contain the vertices, so both approximations are conservative: a
pair that collides with meshes collides with hulls and with capsules (see :mod:`kinretarget.collision`).
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Sequence
from typing import NamedTuple

import coal
import numpy as np
import pinocchio as pin

from kinretarget.clearance import shape_points
from kinretarget.errors import InvalidInputError
from kinretarget.robots import rotation_onto_z

__all__ = ["Capsule", "Shapes", "capsule_object", "convert_objects", "convex_hull", "finer_or_equal", "fit_capsule"]

_CONTAIN_EPS = 1e-6  # [m] fitted capsules are grown by this much so that no vertex sits on the surface


class Shapes(enum.Enum):
    """The collision shapes a :class:`SelfCollision` checks, chosen once at build time.

    Attributes:
        MESH: the model's exact collision geometry (triangle meshes and URDF primitives).
        CONVEX: the convex hull of every mesh (computed with qhull); primitives stay as they are.
        CAPSULE: one capsule per geometry containing all its vertices (axis along a principal direction
            of the points, radius the largest distance from the axis, length from the extent).
    """

    MESH = "mesh"
    CONVEX = "convex"
    CAPSULE = "capsule"


def finer_or_equal(candidate: Shapes, shapes: Shapes) -> bool:
    """Whether ``candidate`` is ``shapes`` or finer (MESH finer than CONVEX finer than CAPSULE)."""
    rank = {Shapes.CAPSULE: 0, Shapes.CONVEX: 1, Shapes.MESH: 2}
    return rank[candidate] >= rank[shapes]


def _capsule_along(points: np.ndarray, axis: np.ndarray) -> tuple[float, float, np.ndarray]:
    """The smallest capsule with axis direction ``axis`` and radius the points' largest axis distance.

    Returns:
        ``(radius, length, centre)``: radius [m], segment length [m], centre of the segment [m].
    """
    u = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(axis, u)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    P2 = np.stack([points @ e1, points @ e2], axis=1)
    c2 = 0.5 * (P2.min(axis=0) + P2.max(axis=0))  # axis through the middle of the 2-D bounding box
    d = np.linalg.norm(P2 - c2, axis=1)
    # the caps are sized for the tight radius, then the capsule grows by the margin: it keeps every point
    # at least _CONTAIN_EPS inside, along the axis as well as radially
    tight = float(d.max())
    radius = tight + _CONTAIN_EPS
    t = points @ axis
    s = np.sqrt(np.maximum(tight**2 - d**2, 0.0))
    # every point is inside the capsule iff the segment [t_lo, t_hi] reaches t_i - s_i and t_i + s_i
    t_hi = float(np.max(t - s))
    t_lo = float(np.min(t + s))
    if t_hi >= t_lo:
        length, t_mid = t_hi - t_lo, 0.5 * (t_hi + t_lo)
    else:  # a sphere of that radius already contains every point
        length, t_mid = 0.0, 0.5 * (t_hi + t_lo)
    centre = c2[0] * e1 + c2[1] * e2 + t_mid * axis
    return radius, length, centre


class Capsule(NamedTuple):
    """A fitted capsule (:func:`fit_capsule`): ``coal.Capsule(radius, length)`` at ``placement``."""

    radius: float
    """[m]"""
    length: float
    """The segment's length [m]."""
    placement: pin.SE3
    """The capsule's placement in the points' frame (its z axis is the capsule axis)."""


def fit_capsule(points: np.ndarray) -> Capsule:
    """A capsule containing every point: the smallest over the three principal directions as axis.

    Args:
        points: ``(n, 3)`` points [m], ``n >= 1``.

    Returns:
        The capsule's radius [m], segment length [m] and placement in the points' frame (:class:`Capsule`).
    """
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    if P.shape[0] == 0 or not np.all(np.isfinite(P)):
        raise InvalidInputError("fit_capsule needs at least one finite point")
    mean = P.mean(axis=0)
    _, _, Vt = np.linalg.svd(P - mean, full_matrices=False)
    if Vt.shape[0] < 3:  # fewer than three points: complete the basis
        Vt = np.linalg.svd(np.vstack([P - mean, np.zeros((3, 3))]), full_matrices=False)[2]
    best: tuple[float, float, float, np.ndarray, np.ndarray] | None = None
    for axis in Vt:
        radius, length, centre = _capsule_along(P, axis)
        volume = np.pi * radius**2 * length + 4.0 / 3.0 * np.pi * radius**3
        if best is None or volume < best[0]:
            best = (volume, radius, length, centre, axis)
    assert best is not None
    _, radius, length, centre, axis = best
    return Capsule(radius, length, pin.SE3(rotation_onto_z(axis), centre))


def convex_hull(geometry: coal.CollisionGeometry) -> coal.CollisionGeometry | None:
    """The convex hull of a mesh (``None`` if qhull cannot build it); other shapes are returned as is."""
    if not isinstance(geometry, coal.BVHModelBase):
        return geometry
    mesh = geometry.clone()
    for command in ("Qt", "Qt QJ"):  # QJ joggles flat inputs by ~1e-11 relative
        try:
            mesh.buildConvexHull(True, command)
        except (RuntimeError, ValueError):
            continue
        if mesh.convex is not None:
            return mesh.convex
    return None


def capsule_object(obj: pin.GeometryObject) -> tuple[coal.CollisionGeometry, pin.SE3] | None:
    """The capsule containing ``obj`` and its placement in the parent joint; spheres and capsules as is."""
    geometry = obj.geometry
    if isinstance(geometry, (coal.Sphere, coal.Capsule)):
        return geometry, obj.placement
    points = shape_points(geometry)
    if points is None or points.shape[0] == 0:
        return None
    radius, length, placement = fit_capsule(points)
    return coal.Capsule(radius, length), obj.placement * placement


def convert_objects(
    objects: Sequence[pin.GeometryObject], indices: Iterable[int], shapes: Shapes, notes: list[str]
) -> dict[int, pin.GeometryObject]:
    """The geometry objects ``indices`` in ``shapes`` form (missing where no such form exists)."""
    out: dict[int, pin.GeometryObject] = {}
    failed: list[str] = []
    for k in indices:
        obj = objects[k]
        if shapes is Shapes.CONVEX:
            hull = convex_hull(obj.geometry)
            if hull is None:
                failed.append(obj.name)
                continue
            geometry, placement = hull, obj.placement
        else:
            fitted = capsule_object(obj)
            if fitted is None:
                failed.append(obj.name)
                continue
            geometry, placement = fitted
        out[k] = pin.GeometryObject(f"{obj.name}_{shapes.value}", obj.parentJoint, obj.parentFrame, placement, geometry)
    if failed:
        notes.append(f"no {shapes.name} form for {', '.join(failed)}: checked with a finer shape")
    return out
