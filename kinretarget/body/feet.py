"""The robot's feet: each sole as a convex polygon in its foot frame, read from the collision geometry.

The rule (:func:`robot_feet`): at the neutral posture, which is taken as standing with the soles flat on
level ground, gather the points of every collision geometry on the foot frame's link and on the links fixed
below it (talos' ``left_sole_link``, romeo's force-sensor frames), in the world. The lowest of them sets
the sole plane (horizontal); the points within :data:`SOLE_TOLERANCE` of it are the sole, and its 2-D
convex hull seen from above is the sole polygon. Points of each geometry type:

- meshes (coal ``BVHModel``): their vertices (pinocchio scales them when it loads them);
- convex hulls (``Convex``): their points; boxes: their eight corners;
- spheres and ellipsoids: their lowest point (a contact point: g1's feet are four 5 mm spheres);
- capsules: the lowest point of each end sphere (a line contact when the capsule lies flat);
- cylinders and cones: the lowest point of each rim circle, and the whole rim (sampled) where the circle
  is level within the tolerance (a standing cylinder stands on its disc).

Curved surfaces count their lowest points only, so that a rounded sole is not widened by the tolerance.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from kinretarget.clearance import object_points
from kinretarget.errors import InvalidInputError, RobotModelError
from kinretarget.robots import Robot

__all__ = ["SOLE_TOLERANCE", "Foot", "robot_feet"]

#: [m] Points of the foot's geometry at most this far above its lowest point form the sole (a few mm:
#: talos' and romeo's sole meshes are flat to about 1-3 mm).
SOLE_TOLERANCE = 0.003
#: Rim samples of a level cylinder or cone base.
_RIM_SAMPLES = 32
_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, eq=False)
class Foot:
    """One foot: its frame and its sole polygon.

    Attributes:
        side: ``"left"`` or ``"right"``.
        frame: the foot frame's name (``LegSpec.foot_frame``, the link that carries the sole).
        frame_id: its Pinocchio frame id.
        ankle_frame_id: the frame id of ``LegSpec.ankle_frame`` (the ankle centre).
        p_foot_sole: ``(k, 3)`` corners of the sole's convex polygon in the foot frame [m], counter-clockwise
            seen from above at the neutral posture; they lie in the sole plane.
        ankle_height: [m] height of the ankle frame's origin above the sole plane at the neutral posture.
        p_foot_sole_centre: ``(3,)`` the polygon's centroid (of its area) in the foot frame [m].
        p_foot_points: ``(m, 3)`` points of the foot's whole collision geometry in the foot frame [m] (each
            mesh's convex hull vertices, a box's corners, a sphere's or capsule's centres), which, each
            grown by its pad, contain that geometry: its lowest point, however the foot turns, is that of
            :meth:`lowest`.
        pads: ``(m,)`` each point's pad [m] (a sphere's or capsule's radius, else 0).
    """

    side: str
    frame: str
    frame_id: int
    ankle_frame_id: int
    p_foot_sole: np.ndarray
    ankle_height: float
    p_foot_sole_centre: np.ndarray
    p_foot_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    pads: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def size(self) -> tuple[float, float]:
        """The sole's extent along the foot frame's x (length) and y (width) [m]."""
        extent = self.p_foot_sole.max(axis=0) - self.p_foot_sole.min(axis=0)
        return float(extent[0]), float(extent[1])

    def lowest(self, R_world_foot: np.ndarray, p_world_foot: np.ndarray) -> np.ndarray:
        """Per placement of the foot frame (``R (T, 3, 3)``, ``p (T, 3)`` [m]), the height ``(T,)`` [m] of the
        lowest point of the foot's collision geometry (of its sole's corners for a foot built without
        :attr:`p_foot_points`: they lie in the sole plane, up to ``SOLE_TOLERANCE`` below the geometry)."""
        z_axis = R_world_foot[:, 2, :]  # each point's height is the frame's z row applied to it
        if len(self.pads):
            z = (np.einsum("tj,kj->tk", z_axis, self.p_foot_points) - self.pads).min(axis=1)
        else:
            z = np.einsum("tj,kj->tk", z_axis, self.p_foot_sole).min(axis=1)
        out: np.ndarray = z + p_world_foot[:, 2]
        return out

    def heights(self, T_world_foot: pin.SE3) -> np.ndarray:
        """The lowest height ``(m,)`` [m] of each piece of the foot's geometry (:attr:`p_foot_points` less its
        pad; the sole's corners for a foot without them) for the foot frame's placement ``T_world_foot``."""
        if not len(self.pads):
            return self.p_world_sole(T_world_foot)[:, 2]
        out: np.ndarray = self.p_foot_points @ T_world_foot.rotation[2] + T_world_foot.translation[2] - self.pads
        return out

    def p_world_sole(self, T_world_foot: pin.SE3) -> np.ndarray:
        """The sole's corners ``(k, 3)`` in the world [m] for the foot frame's placement ``T_world_foot``."""
        return self.p_foot_sole @ T_world_foot.rotation.T + T_world_foot.translation


def robot_feet(robot: Robot, tolerance: float = SOLE_TOLERANCE) -> dict[str, Foot]:
    """The robot's feet by side, their soles read from the collision geometry (the module's rule).

    Args:
        robot: a robot whose spec names legs (``[legs.left]``, ``[legs.right]``).
        tolerance: [m] how far above the lowest point a point still belongs to the sole.

    Raises:
        InvalidInputError: the robot has no legs, or ``tolerance`` is not a small positive length.
        RobotModelError: a foot link carries no collision geometry, a geometry type without a sole
            (a plane, an octree), or its lowest points do not span a polygon.
    """
    if not robot.spec.legs:
        raise InvalidInputError(
            f"robot {robot.name!r} has no legs in its spec, so it has no feet; add [legs.left] and [legs.right] "
            "(joints, ankle_frame, ankle_joints, foot_frame) to its spec"
        )
    if not (np.isfinite(tolerance) and 0.0 < tolerance <= 0.05):
        raise InvalidInputError(f"tolerance must be a length in (0, 0.05] m; got {tolerance!r}")
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q_neutral)
    return {
        side: _foot(robot, data, side, leg.foot_frame, leg.ankle_frame, tolerance)
        for side, leg in robot.spec.legs.items()
    }


def _foot(robot: Robot, data: pin.Data, side: str, frame: str, ankle_frame: str, tolerance: float) -> Foot:
    """One foot at the neutral posture (``data`` holds its frame placements)."""
    from scipy.spatial import ConvexHull, QhullError

    frame_id = robot.frame_id(frame)
    ankle_id = robot.frame_id(ankle_frame)
    geoms = _foot_geometry(robot, frame_id)
    where = f"robot {robot.name!r}, {side} foot {frame!r}"
    if not geoms:
        raise RobotModelError(
            f"{where}: no collision geometry on the foot link nor on the links fixed below it, so the sole is "
            "unknown; add a <collision> box or mesh to that link in the URDF, or name as foot_frame the link "
            "that carries the foot's collision geometry"
        )
    p_world = np.concatenate([_lowest_points(g, data.oMi[g.parentJoint] * g.placement, tolerance) for g in geoms])
    z_sole = float(p_world[:, 2].min())
    sole = p_world[p_world[:, 2] <= z_sole + tolerance, :2]
    try:
        hull = ConvexHull(sole)
    except (QhullError, ValueError) as exc:
        raise RobotModelError(
            f"{where}: the {len(sole)} lowest points of its collision geometry (within {tolerance * 1e3:.1f} mm of "
            "the lowest) do not span a polygon (a point or a line contact); give the foot link a flat-bottomed "
            "collision geometry"
        ) from exc
    corners = sole[hull.vertices]  # counter-clockwise for 2-D input
    T_world_foot = data.oMf[frame_id]
    R_foot_world = T_world_foot.rotation.T

    def in_foot(p_xy: np.ndarray) -> np.ndarray:
        p = np.column_stack([p_xy, np.full(len(p_xy), z_sole)])
        return (p - T_world_foot.translation) @ R_foot_world.T

    ankle_height = float(data.oMf[ankle_id].translation[2] - z_sole)
    if ankle_height <= 0.0:
        raise RobotModelError(
            f"{where}: the ankle frame {ankle_frame!r} is {-ankle_height * 1e3:.1f} mm below the sole at the neutral "
            "posture; check the spec's ankle_frame and foot_frame"
        )
    p_foot_sole = in_foot(corners)
    centre = in_foot(_centroid(corners)[None, :])[0]
    points, pads = _hull_points(geoms, data, T_world_foot)
    for a in (p_foot_sole, centre, points, pads):
        a.setflags(write=False)
    return Foot(side, frame, frame_id, ankle_id, p_foot_sole, ankle_height, centre, points, pads)


def _hull_points(
    geoms: list[pin.GeometryObject], data: pin.Data, T_world_foot: pin.SE3
) -> tuple[np.ndarray, np.ndarray]:
    """The foot frame's points ``(m, 3)`` and pads ``(m,)`` [m] of ``geoms`` (:attr:`Foot.p_foot_points`);
    a shape without a finite point set (a half-space) is left out: its sole points still bound it."""
    from scipy.spatial import ConvexHull, QhullError

    T_foot_world = T_world_foot.inverse()
    points, pads = [], []
    for g in geoms:
        found = object_points(g)
        if found is None:
            continue
        local, pad = found
        if len(local) > 16:  # a mesh: its lowest point is a vertex of its hull
            with contextlib.suppress(QhullError, ValueError):  # flat or degenerate: keep every point
                local = local[ConvexHull(local).vertices]
        T_foot_joint = T_foot_world * data.oMi[g.parentJoint]
        points.append(local @ T_foot_joint.rotation.T + T_foot_joint.translation)
        pads.append(np.full(len(local), pad))
    if not points:
        return np.zeros((0, 3)), np.zeros(0)
    return np.concatenate(points), np.concatenate(pads)


def _foot_geometry(robot: Robot, frame_id: int) -> list[pin.GeometryObject]:
    """The collision objects on the foot frame's link or on a link fixed below it."""
    model = robot.model
    joint = model.frames[frame_id].parentJoint

    def below(f: int) -> bool:
        for _ in range(len(model.frames)):  # a frame's parent chain is shorter than the frame list
            if f == frame_id:
                return True
            if not 0 <= f < len(model.frames):
                return False
            frame = model.frames[f]
            if frame.parentJoint != joint or frame.type == pin.FrameType.JOINT or f == frame.parentFrame:
                return False
            f = frame.parentFrame
        return False

    return [g for g in robot.collision_model.geometryObjects if g.parentJoint == joint and below(g.parentFrame)]


def _lowest_points(g: pin.GeometryObject, T_world_geom: pin.SE3, tolerance: float) -> np.ndarray:
    """The points ``(n, 3)`` of one geometry in the world [m] that may touch the ground (the module's rule)."""
    import coal

    geo = g.geometry
    R, t = T_world_geom.rotation, T_world_geom.translation
    z_local = R.T @ _Z  # the world's up in the geometry's frame
    if isinstance(geo, coal.BVHModelBase):
        local = np.asarray(geo.vertices(), dtype=float).reshape(-1, 3)
    elif isinstance(geo, coal.ConvexBase):
        local = np.asarray(geo.points(), dtype=float).reshape(-1, 3)
    elif isinstance(geo, coal.Box):
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
        local = signs * np.asarray(geo.halfSide, dtype=float)
    elif isinstance(geo, coal.Sphere):
        local = -geo.radius * z_local[None, :]
    elif isinstance(geo, coal.Ellipsoid):
        D2 = np.asarray(geo.radii, dtype=float) ** 2
        local = (-(D2 * z_local) / np.sqrt(z_local @ (D2 * z_local)))[None, :]
    elif isinstance(geo, coal.Capsule):
        ends = np.array([[0.0, 0.0, -geo.halfLength], [0.0, 0.0, geo.halfLength]])
        local = ends - geo.radius * z_local
    elif isinstance(geo, coal.Cylinder):
        local = np.concatenate(
            [
                _rim(geo.radius, -geo.halfLength, z_local, tolerance),
                _rim(geo.radius, geo.halfLength, z_local, tolerance),
            ]
        )
    elif isinstance(geo, coal.Cone):
        apex = np.array([[0.0, 0.0, geo.halfLength]])
        local = np.concatenate([apex, _rim(geo.radius, -geo.halfLength, z_local, tolerance)])
    else:
        raise RobotModelError(
            f"collision geometry {g.name!r} on a foot is a {type(geo).__name__}, which has no sole kinretarget "
            "can read; use a mesh, convex, box, sphere, ellipsoid, capsule, cylinder or cone"
        )
    if local.size == 0:
        raise RobotModelError(f"collision geometry {g.name!r} on a foot has no vertices; check its mesh file")
    return local @ R.T + t


def _rim(radius: float, z: float, z_local: np.ndarray, tolerance: float) -> np.ndarray:
    """Points of the circle of ``radius`` at height ``z`` on the local z axis that may touch the ground: its
    lowest point, and samples of the whole circle where it is level within ``tolerance``."""
    w = z_local - z_local[2] * np.array([0.0, 0.0, 1.0])  # the up direction within the circle's plane
    tilt = float(np.linalg.norm(w))
    points = []
    if tilt > 1e-12:
        points.append(np.array([0.0, 0.0, z]) - radius * w / tilt)
    if 2.0 * radius * tilt <= tolerance:
        a = np.linspace(0.0, 2.0 * np.pi, _RIM_SAMPLES, endpoint=False)
        points.extend(np.column_stack([radius * np.cos(a), radius * np.sin(a), np.full(a.size, z)]))
    return np.array(points).reshape(-1, 3)


def _centroid(polygon: np.ndarray) -> np.ndarray:
    """The area centroid ``(2,)`` of a counter-clockwise polygon ``(k, 2)``."""
    x, y = polygon[:, 0], polygon[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * float(cross.sum())
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * area)
