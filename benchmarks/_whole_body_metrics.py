"""Quality measures of a whole-body trajectory ``Q (T, nq)`` of a robot, whichever retargeter made it.

Every measure takes Pinocchio-order configurations (free-flyer base ``q[0:7]`` = position [m] and
quaternion ``x, y, z, w``) and the :class:`kinretarget.Robot` they belong to, so the whole-body
retargeter and the mink baseline (``_mink_whole_body.py``) are measured by the same code in the same run:

- :func:`collision_frame_share`: share of frames in self-collision (the exact-mesh checker);
- :func:`collision_move_share`: share of moves (frame ``t`` to ``t + 1``) in self-collision, each checked at
  its two ends and at ``steps`` interpolated configurations (``pin.interpolate``: the base moves on SE(3));
- :func:`foot_skating`: horizontal slip of the foot frames between consecutive stance frames [mm per frame];
- :func:`floor_sliding`: horizontal travel of a foot on the floor outside stance (a dragged sole) [mm];
- :func:`ground_penetration`: depth of the lowest point of the feet's collision geometry below ``z = 0`` [m];
- :func:`position_errors`: distance of frame points from their targets [m];
- :func:`joint_limit_violations`, :func:`joint_speed_ratios`: against the URDF's position and velocity limits;
- :func:`frames_per_second`; and :func:`summary`, which gathers them in one flat ``dict``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.spatial import ConvexHull, QhullError

from kinretarget.body.report import DRAG_HEIGHT, floor_travel
from kinretarget.clearance import shape_points
from kinretarget.collision import SelfCollision
from kinretarget.robots import Robot

__all__ = [
    "FootGeometry",
    "PositionTarget",
    "collision_frame_share",
    "collision_move_share",
    "floor_sliding",
    "foot_geometry",
    "foot_skating",
    "frame_points",
    "frames_per_second",
    "ground_penetration",
    "joint_limit_violations",
    "joint_speed_ratios",
    "lowest_foot_points",
    "position_errors",
    "sole_heights",
    "stance_flags",
    "summary",
]

_LIMIT_TOL = 1e-6  # [rad] or [m] a joint value this far past its limit is not counted as a violation
_PENETRATION_TOL = 1e-3  # [m] frames with a foot deeper than this count as penetrating in summary()


# -- configurations and frames ----------------------------------------------------------------------


def _configurations(robot: Robot, Q: npt.ArrayLike) -> np.ndarray:
    """``Q`` as a float ``(T, nq)`` array.

    Raises:
        ValueError: a wrong shape or a non-finite value.
    """
    A = np.asarray(Q, dtype=float)
    if A.ndim != 2 or A.shape[1] != robot.model.nq:
        raise ValueError(f"Q must have shape (T, {robot.model.nq}) for robot {robot.name!r}, got {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError("Q contains NaN or infinite values")
    return A


def frame_points(
    robot: Robot, Q: npt.ArrayLike, frames: Sequence[str], points: Sequence[npt.ArrayLike] | None = None
) -> np.ndarray:
    """World positions of points fixed in Pinocchio frames along a trajectory (forward kinematics).

    Args:
        robot: the robot.
        Q: configurations ``(T, nq)``.
        frames: frame names, ``k`` of them.
        points: per frame, the point in that frame [m] ``(3,)``; default the frame origins.

    Returns:
        ``p_world_point (T, k, 3)`` [m].
    """
    A = _configurations(robot, Q)
    model = robot.model
    data = model.createData()
    ids = [robot.frame_id(name) for name in frames]
    p_frame = np.zeros((len(ids), 3)) if points is None else np.asarray(points, dtype=float).reshape(len(ids), 3)
    out = np.empty((len(A), len(ids), 3))
    for t, q in enumerate(A):
        pin.forwardKinematics(model, data, q)
        for i, fid in enumerate(ids):
            out[t, i] = pin.updateFramePlacement(model, data, fid).act(p_frame[i])
    return out


# -- self-collision ---------------------------------------------------------------------------------


def collision_frame_share(checker: SelfCollision, Q: npt.ArrayLike) -> float:
    """Share of frames in self-collision, in [0, 1].

    Args:
        checker: e.g. ``whole_body_collision(robot, Shapes.MESH, margin=0.0)`` (every pair a limb moves).
        Q: configurations ``(T, nq)``.
    """
    A = _configurations(checker.robot, Q)
    return float(np.mean(checker.in_collision_batch(A)))


def interpolated_moves(model: pin.Model, Q: np.ndarray, steps: int) -> np.ndarray:
    """The configurations strictly inside each move ``Q[t] -> Q[t + 1]`` at ``s = i / (steps + 1)``.

    Returns:
        ``(T - 1, steps, nq)``; the base is interpolated on SE(3) by ``pin.interpolate``.
    """
    shares = np.arange(1, steps + 1) / (steps + 1)
    out = np.empty((len(Q) - 1, steps, model.nq))
    for t in range(len(Q) - 1):
        for i, s in enumerate(shares):
            out[t, i] = pin.interpolate(model, Q[t], Q[t + 1], float(s))
    return out


def collision_move_share(checker: SelfCollision, Q: npt.ArrayLike, steps: int = 4) -> float:
    """Share of moves in self-collision, in [0, 1]: a move collides when either end or one of ``steps``
    configurations evenly spread inside it does (a sampled, not a continuous, check).

    Args:
        checker: the self-collision checker.
        Q: configurations ``(T, nq)``, ``T >= 2``.
        steps: interior configurations checked per move.
    """
    A = _configurations(checker.robot, Q)
    if len(A) < 2:
        raise ValueError("a trajectory of fewer than 2 frames has no move")
    frames = checker.in_collision_batch(A)
    inside = interpolated_moves(checker.robot.model, A, steps)
    hit = checker.in_collision_batch(inside.reshape(-1, A.shape[1])).reshape(len(A) - 1, steps)
    moves = hit.any(axis=1) | frames[:-1] | frames[1:]
    return float(np.mean(moves))


# -- feet and ground --------------------------------------------------------------------------------


@dataclass(frozen=True)
class FootGeometry:
    """The collision geometry of one foot as points in its parent joint's frame.

    Attributes:
        frame: the foot frame.
        joint: Pinocchio index of the joint the foot geometry moves with.
        p_joint_points: points whose hull, grown by ``pads``, contains every foot geometry ``(n, 3)`` [m].
        pads: per point, the radius added around it [m] (a sphere's or capsule's radius, else 0) ``(n,)``.
    """

    frame: str
    joint: int
    p_joint_points: np.ndarray
    pads: np.ndarray


def _object_points(obj: pin.GeometryObject) -> tuple[np.ndarray, np.ndarray]:
    """Points and pads of one geometry object, in its parent joint's frame.

    Meshes, convexes and boxes give their vertices, cylinders a circumscribing polygon of each rim
    (:func:`kinretarget.clearance.shape_points`), spheres their centre and capsules their axis ends, padded by
    the radius. Meshes are reduced to their convex hull's vertices (the lowest point is one of them).

    Raises:
        ValueError: a shape with no finite point set (a half-space, ...).
    """
    geometry = obj.geometry
    if isinstance(geometry, coal.Sphere):
        local, pad = np.zeros((1, 3)), float(geometry.radius)
    elif isinstance(geometry, coal.Capsule):
        h = float(geometry.halfLength)
        local, pad = np.array([[0.0, 0.0, -h], [0.0, 0.0, h]]), float(geometry.radius)
    else:
        found = shape_points(geometry)
        if found is None:
            raise ValueError(f"foot geometry {obj.name!r} ({type(geometry).__name__}) has no point set")
        local, pad = found, 0.0
        if len(local) > 16:
            with contextlib.suppress(QhullError):  # flat or degenerate: keep every point
                local = local[ConvexHull(local).vertices]
    p_joint = np.asarray([obj.placement.act(p) for p in local], dtype=float).reshape(-1, 3)
    return p_joint, np.full(len(p_joint), pad)


def foot_geometry(robot: Robot, foot_frame: str) -> FootGeometry:
    """The collision geometry moving with ``foot_frame``'s parent joint (the foot link and whatever is welded
    to it), from ``robot.collision_model``.

    Raises:
        ValueError: no collision geometry moves with the foot.
    """
    joint = int(robot.model.frames[robot.frame_id(foot_frame)].parentJoint)
    objects = [o for o in robot.collision_model.geometryObjects if int(o.parentJoint) == joint]
    if not objects:
        raise ValueError(f"robot {robot.name!r}: no collision geometry moves with the foot frame {foot_frame!r}")
    pieces = [_object_points(o) for o in objects]
    return FootGeometry(
        foot_frame, joint, np.concatenate([p for p, _ in pieces]), np.concatenate([pad for _, pad in pieces])
    )


def lowest_foot_points(robot: Robot, Q: npt.ArrayLike, feet: Sequence[FootGeometry]) -> np.ndarray:
    """Height of the lowest point of each foot's collision geometry per frame [m].

    Equivalent to ``pin.updateGeometryPlacements`` and the geometries' vertices, but only the foot joints'
    placements are used: the points are fixed in them (:func:`foot_geometry`).

    Returns:
        ``z_world_lowest (T, len(feet))`` [m].
    """
    A = _configurations(robot, Q)
    model = robot.model
    data = model.createData()
    out = np.empty((len(A), len(feet)))
    for t, q in enumerate(A):
        pin.forwardKinematics(model, data, q)
        for i, foot in enumerate(feet):
            M = data.oMi[foot.joint]
            z = foot.p_joint_points @ M.rotation[2] + M.translation[2] - foot.pads
            out[t, i] = float(z.min())
    return out


def ground_penetration(robot: Robot, Q: npt.ArrayLike, feet: Sequence[FootGeometry]) -> np.ndarray:
    """Depth of the lowest foot point below the ground ``z = 0`` per frame, 0 when above [m] ``(T,)``."""
    return np.maximum(0.0, -lowest_foot_points(robot, Q, feet).min(axis=1))


def sole_heights(robot: Robot, feet: Sequence[FootGeometry], q: npt.ArrayLike | None = None) -> np.ndarray:
    """Height of each foot frame above its foot's lowest point at ``q`` (default the neutral posture) [m].

    Standing flat on the ground, the foot frame is this high: the sole height the targets are put at.

    Returns:
        ``(len(feet),)`` [m].
    """
    q0 = robot.q_neutral if q is None else np.asarray(q, dtype=float)
    z_frame = frame_points(robot, q0[None], [f.frame for f in feet])[0, :, 2]
    return z_frame - lowest_foot_points(robot, q0[None], feet)[0]


def stance_flags(
    p_world_foot: npt.ArrayLike, dt: float, *, height_tol: float = 0.03, speed_tol: float = 0.3
) -> np.ndarray:
    """Stance per frame and foot: the foot point is within ``height_tol`` of its lowest height in the clip
    and moves horizontally slower than ``speed_tol``.

    Args:
        p_world_foot: foot points (ankles) ``(T, n_feet, 3)`` [m].
        dt: frame period [s].
        height_tol: height above the foot's lowest height still in stance [m].
        speed_tol: horizontal speed still in stance (central differences) [m/s].

    Returns:
        ``(T, n_feet)`` booleans.
    """
    P = np.asarray(p_world_foot, dtype=float)
    low = P[:, :, 2] <= P[:, :, 2].min(axis=0) + height_tol
    speed = np.linalg.norm(np.gradient(P[:, :, :2], dt, axis=0), axis=2) if len(P) > 1 else np.zeros(P.shape[:2])
    return low & (speed < speed_tol)


def foot_skating(p_world_foot: npt.ArrayLike, stance: npt.ArrayLike) -> float:
    """Mean horizontal displacement of the feet between consecutive stance frames [mm per stance frame].

    Every pair ``(t - 1, t)`` where a foot is in stance at both counts once per foot; 0 when there is none.

    Args:
        p_world_foot: the robot's foot frame positions ``(T, n_feet, 3)`` [m] (see :func:`frame_points`).
        stance: ``(T, n_feet)`` booleans (e.g. the human's, :func:`stance_flags`).
    """
    P = np.asarray(p_world_foot, dtype=float)
    S = np.asarray(stance, dtype=bool)
    if S.shape != P.shape[:2]:
        raise ValueError(f"stance must have shape {P.shape[:2]}, got {S.shape}")
    both = S[1:] & S[:-1]
    if not both.any():
        return 0.0
    slip = np.linalg.norm(np.diff(P[:, :, :2], axis=0), axis=2)
    return float(slip[both].mean() * 1e3)


def floor_sliding(
    p_world_foot: npt.ArrayLike, z_world_lowest: npt.ArrayLike, stance: npt.ArrayLike, on_floor: float = DRAG_HEIGHT
) -> np.ndarray:
    """Horizontal travel of each foot frame over the moves ``(t - 1, t)`` in which the foot's lowest point is
    within ``on_floor`` of the floor at both ends and the foot is not in stance at both [mm] ``(n_feet,)``.

    :func:`foot_skating` measures the slip of a planted foot; this measures a sole dragged over the floor
    between plantings (a foot the demonstrator shuffles, that a retargeter does not lift), by the library's
    :func:`kinretarget.body.report.floor_travel` (as :meth:`WholeBodyReport.dragged`).

    Args:
        p_world_foot: the robot's foot frame positions ``(T, n_feet, 3)`` [m].
        z_world_lowest: ``(T, n_feet)`` heights of the feet's lowest points [m] (:func:`lowest_foot_points`).
        stance: ``(T, n_feet)`` booleans (the human's).
        on_floor: the height still touching the floor [m].
    """
    P = np.asarray(p_world_foot, dtype=float)
    z = np.asarray(z_world_lowest, dtype=float)
    S = np.asarray(stance, dtype=bool)
    if S.shape != P.shape[:2] or z.shape != P.shape[:2]:
        raise ValueError(f"stance and z_world_lowest must have shape {P.shape[:2]}, got {S.shape} and {z.shape}")
    out: np.ndarray = floor_travel(P, z, S, on_floor) * 1e3
    return out


# -- targets and limits -----------------------------------------------------------------------------


class PositionTarget(NamedTuple):
    """Where a point fixed in a robot frame should be along a trajectory."""

    frame: str
    """The Pinocchio frame."""
    p_world_target: np.ndarray
    """``(T, 3)`` target positions [m]."""
    p_frame_point: np.ndarray | None = None
    """The point in the frame [m] ``(3,)``; ``None``: the frame origin."""


def position_errors(
    robot: Robot, Q: npt.ArrayLike, frame: str, p_world_target: npt.ArrayLike, point: npt.ArrayLike | None = None
) -> np.ndarray:
    """Distance of a point fixed in ``frame`` from its target per frame [m] ``(T,)``."""
    P = frame_points(robot, Q, [frame], None if point is None else [point])[:, 0]
    return np.linalg.norm(P - np.asarray(p_world_target, dtype=float).reshape(P.shape), axis=1)


def _joint_indices(robot: Robot) -> tuple[list[str], np.ndarray]:
    """Names and ``q`` indices of the robot's 1-dof joints (the base left out)."""
    model = robot.model
    names = [n for n in robot.joint_names if model.joints[robot.joint_id(n)].nq == 1]
    return names, np.array([model.joints[robot.joint_id(n)].idx_q for n in names], dtype=int)


def joint_limit_violations(robot: Robot, Q: npt.ArrayLike) -> tuple[float, float]:
    """Joint values outside the URDF position limits (1-dof joints).

    Returns:
        The share of frames with a violation (beyond a 1e-6 tolerance), and the largest excess [rad or m].
    """
    A = _configurations(robot, Q)
    _, idx = _joint_indices(robot)
    values = A[:, idx]
    excess = np.maximum(robot.model.lowerPositionLimit[idx] - values, values - robot.model.upperPositionLimit[idx])
    excess = np.maximum(excess, 0.0)
    return float(np.mean((excess > _LIMIT_TOL).any(axis=1))), float(excess.max(initial=0.0))


def joint_speed_ratios(robot: Robot, Q: npt.ArrayLike, dt: float) -> np.ndarray:
    """Finite-difference joint speed over the URDF velocity limit, per move and 1-dof joint ``(T - 1, n)``.

    Args:
        robot: the robot (``robot.velocity_limits``: a joint without a usable limit gets the default).
        Q: configurations ``(T, nq)``.
        dt: frame period [s].
    """
    A = _configurations(robot, Q)
    names, idx = _joint_indices(robot)
    return np.abs(np.diff(A[:, idx], axis=0)) / dt / robot.velocity_limits(names)


def frames_per_second(n_frames: int, elapsed_s: float) -> float:
    """Frames retargeted per second of wall time [1/s]."""
    return float(n_frames) / elapsed_s if elapsed_s > 0.0 else float("inf")


# -- everything -------------------------------------------------------------------------------------


def summary(
    robot: Robot,
    Q: npt.ArrayLike,
    *,
    checker: SelfCollision,
    feet: Sequence[FootGeometry],
    stance: npt.ArrayLike,
    dt: float,
    targets: Mapping[str, PositionTarget] | None = None,
    elapsed_s: float | None = None,
    steps_per_move: int = 4,
) -> dict[str, float]:
    """Every measure of one trajectory, as one flat ``dict`` of floats (units in the keys).

    Args:
        robot: the robot.
        Q: configurations ``(T, nq)``.
        checker: the self-collision checker (exact meshes, no margin, for the guarantee).
        feet: the foot geometries, left then right (:func:`foot_geometry`); their frames are the skating points.
        stance: ``(T, len(feet))`` stance flags.
        dt: frame period [s].
        targets: label -> :class:`PositionTarget` for the position errors (e.g. ``left_hand``,
            ``left_foot``); each gives ``<label>_error_mean_m`` and ``<label>_error_max_m``.
        elapsed_s: wall time of the retargeting [s], for ``fps``.
        steps_per_move: interior configurations checked per move.
    """
    A = _configurations(robot, Q)
    out: dict[str, float] = {"frames": float(len(A))}
    if elapsed_s is not None:
        out["fps"] = frames_per_second(len(A), elapsed_s)
    out["collision_frames_share"] = collision_frame_share(checker, A)
    out["collision_moves_share"] = collision_move_share(checker, A, steps_per_move) if len(A) > 1 else 0.0
    p_world_feet = frame_points(robot, A, [f.frame for f in feet])
    out["skating_mm_per_stance_frame"] = foot_skating(p_world_feet, stance)
    z_lowest = lowest_foot_points(robot, A, feet)
    out["floor_sliding_mm"] = float(floor_sliding(p_world_feet, z_lowest, stance).sum())
    depth = np.maximum(0.0, -z_lowest.min(axis=1))
    out["penetration_max_m"] = float(depth.max())
    out["penetration_mean_m"] = float(depth.mean())
    out["penetration_frames_share"] = float(np.mean(depth > _PENETRATION_TOL))
    for label, target in (targets or {}).items():
        errors = position_errors(robot, A, target.frame, target.p_world_target, target.p_frame_point)
        out[f"{label}_error_mean_m"] = float(errors.mean())
        out[f"{label}_error_max_m"] = float(errors.max())
    out["limit_violation_frames_share"], out["limit_violation_max"] = joint_limit_violations(robot, A)
    if len(A) > 1:
        ratios = joint_speed_ratios(robot, A, dt)
        out["speed_ratio_max"] = float(ratios.max())
        out["speed_over_limit_moves_share"] = float(np.mean((ratios > 1.0).any(axis=1)))
    return out
