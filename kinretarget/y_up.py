"""Collada meshes that are y-up: measured by votes, so a robot's collision model can be turned once.

Collada files may declare ``<up_axis>Y_UP</up_axis>``; some exporters write it for meshes that are in fact
z-up. Each mesh of that kind votes by comparing its collision box, turned and kept, with a reference: the
visual mesh's box (overlap, IoU) or the joints near it (distance). :func:`y_up_votes` returns the votes;
:class:`kinretarget.robots.Robot` turns the meshes when the votes say so (or its spec's ``turn_y_up``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from kinretarget.urdf.meshes import collada_is_y_up

__all__ = ["R_ZUP_YUP", "YUpVote", "is_y_up", "turn_y_up", "y_up_votes"]

R_ZUP_YUP = pin.rpy.rpyToMatrix(np.pi / 2, 0.0, 0.0)
Y_UP_IOU_MARGIN = 0.1  # a visual vote needs the box overlaps (IoU) to differ by this much
Y_UP_DISTANCE_MARGIN = 0.01  # [m] a joints vote needs the mean distances to differ by this much


@dataclass(frozen=True)
class YUpVote:
    """What one y-up Collada collision mesh says about the turn, measured on its bounding box.

    Attributes:
        geometry: the collision object's name.
        reference: ``"visual"`` (the link's visual geometry that is not y-up Collada itself: the box
            overlap, intersection over union) or ``"joints"`` (the origins of the link's child joints: their
            mean distance from the box [m]).
        kept: the measure with the mesh as the loader reads it.
        turned: the measure with the mesh turned z-up.
        vote: ``"turn"``, ``"keep"`` or ``None`` (the two differ by less than the margin).
    """

    geometry: str
    reference: str
    kept: float
    turned: float
    vote: str | None


def _box(obj: pin.GeometryObject, turned: bool) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounding box ``(lo, hi)`` of ``obj`` in its parent joint's frame [m], its geometry
    turned y-up to z-up first where ``turned``."""
    geometry = obj.geometry
    geometry.computeLocalAABB()
    lo, hi = np.asarray(geometry.aabb_local.min_), np.asarray(geometry.aabb_local.max_)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    R = obj.placement.rotation @ R_ZUP_YUP if turned else obj.placement.rotation
    corners = corners @ R.T + obj.placement.translation
    return corners.min(axis=0), corners.max(axis=0)


def _iou(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> float:
    """Intersection over union of two axis-aligned boxes (1: the same box, 0: apart)."""
    inter = float(np.prod(np.clip(np.minimum(a[1], b[1]) - np.maximum(a[0], b[0]), 0.0, None)))
    union = float(np.prod(a[1] - a[0]) + np.prod(b[1] - b[0])) - inter
    return inter / union if union > 0.0 else 0.0


def _box_distance(box: tuple[np.ndarray, np.ndarray], points: np.ndarray) -> float:
    """Mean distance of ``points (n, 3)`` from the box [m] (0 inside)."""
    return float(np.mean(np.linalg.norm(np.clip(points, box[0], box[1]) - points, axis=1)))


@lru_cache(maxsize=4096)
def _y_up_file(path: str) -> bool:
    return collada_is_y_up(Path(path))


def is_y_up(obj: pin.GeometryObject) -> bool:
    """The object's mesh is a Collada file that declares ``<up_axis>Y_UP`` (its header read once)."""
    return bool(obj.meshPath) and _y_up_file(str(obj.meshPath))


def y_up_votes(model: pin.Model, collision: pin.GeometryModel, visual: pin.GeometryModel | None) -> list[YUpVote]:
    """Measure, for each collision mesh that is Collada and declares ``<up_axis>Y_UP``, whether it agrees with
    the rest of the robot as the loader reads it (which ignores the declaration) or turned z-up.

    The reference is the link's visual geometry where some of it is not y-up Collada itself (TIAGo: STL
    visuals); else the origins of the link's child joints, which a limb's mesh spans (iCub: every visual is
    y-up Collada too, so it cannot tell).

    Args:
        model: the Pinocchio model the geometry belongs to.
        collision: its collision geometry, as loaded (not yet turned).
        visual: its visual geometry, or ``None``.

    Returns:
        One vote per y-up Collada collision mesh that has a reference.
    """
    references: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
    for obj in visual.geometryObjects if visual is not None else ():
        if not is_y_up(obj):
            references.setdefault(int(obj.parentFrame), []).append(_box(obj, turned=False))
    votes = []
    for obj in collision.geometryObjects:
        if not is_y_up(obj):
            continue
        kept, turned = _box(obj, turned=False), _box(obj, turned=True)
        boxes = references.get(int(obj.parentFrame))
        if boxes:
            ref = (np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0))
            a, b = _iou(kept, ref), _iou(turned, ref)
            vote = "turn" if b > a + Y_UP_IOU_MARGIN else "keep" if a > b + Y_UP_IOU_MARGIN else None
            votes.append(YUpVote(str(obj.name), "visual", a, b, vote))
            continue
        # the link's child joints (and fixed joints), in the parent joint's frame like the box
        points = []
        for f in model.frames:
            if int(f.parentFrame) != int(obj.parentFrame):
                continue
            if f.type == pin.FrameType.JOINT and int(model.parents[int(f.parentJoint)]) == int(obj.parentJoint):
                points.append(model.jointPlacements[int(f.parentJoint)].translation)
            elif f.type == pin.FrameType.FIXED_JOINT and int(f.parentJoint) == int(obj.parentJoint):
                points.append(f.placement.translation)
        if points:
            p = np.array(points)
            a, b = _box_distance(kept, p), _box_distance(turned, p)
            vote = "turn" if a > b + Y_UP_DISTANCE_MARGIN else "keep" if b > a + Y_UP_DISTANCE_MARGIN else None
            votes.append(YUpVote(str(obj.name), "joints", a, b, vote))
    return votes


# measured decisions by (URDF, its mtime, package folders, base, rpy_world_model): loading the visual
# geometry they need takes about a second (TIAGo)


def turn_y_up(geom: pin.GeometryModel) -> None:
    """Turn the collision meshes that are Collada and declare ``<up_axis>Y_UP`` z-up (in place)."""
    R = pin.SE3(R_ZUP_YUP, np.zeros(3))
    for obj in geom.geometryObjects:
        if is_y_up(obj):
            obj.placement = obj.placement * R
