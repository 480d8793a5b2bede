"""A robot in its own PyBullet world, in the kinretarget world frame, its joints matched to Pinocchio's by name.

:class:`Simulation` owns one physics client (never PyBullet's global default one), loads the URDF written
by :func:`kinretarget.sim.model.prepare_urdf` with the base placed so that PyBullet's world *is* the
kinretarget world (z up, x forward; ``robot.T_world_model`` applied as the base orientation), and resolves
joint and link names to PyBullet indices once. A free-base robot stands on a ground plane put under its
lowest collision shape at the neutral posture, so the world frame stays where kinretarget puts it.
"""

from __future__ import annotations

import contextlib
import math
import weakref
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
import pybullet as pb

from kinretarget.errors import InvalidInputError, RobotModelError, UnknownNameError
from kinretarget.pair_policy import nearest_carrying_ancestor, read_srdf_pairs
from kinretarget.robots import Robot
from kinretarget.sim.model import PreparedUrdf, prepare_urdf

if TYPE_CHECKING:
    from kinretarget.collision import SelfCollision
    from kinretarget.specs import Base

__all__ = ["GRAVITY", "JointMap", "Simulation"]

GRAVITY = 9.81
"""Gravitational acceleration [m/s^2] when gravity is on."""

_GROUND_PROBE = 5.0  # [m] the ground is first put this far below the base, then raised to the lowest shape


@dataclass(frozen=True, eq=False)
class JointMap:
    """The robot's 1-dof joints, in Pinocchio order, with their indices in both libraries and their limits.

    Attributes:
        names: joint names.
        bullet: PyBullet joint indices ``(n,)``.
        q_index: indices into the Pinocchio configuration ``(n,)`` (the ``cos`` slot of a continuous joint).
        v_index: indices into the Pinocchio velocity ``(n,)``.
        continuous: unbounded revolute joints ``(n,)`` (Pinocchio stores them as ``cos, sin``).
        lower, upper: position limits ``(n,)`` [rad or m] (infinite for continuous joints).
        effort: effort limits ``(n,)`` [N m or N].
        velocity: velocity limits ``(n,)`` [rad/s or m/s].
        q_neutral: the robot's neutral joint values ``(n,)``.
    """

    names: tuple[str, ...]
    bullet: np.ndarray
    q_index: np.ndarray
    v_index: np.ndarray
    continuous: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    effort: np.ndarray
    velocity: np.ndarray
    q_neutral: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "_position", {n: i for i, n in enumerate(self.names)})

    def __len__(self) -> int:
        return len(self.names)

    def position(self, name: str) -> int:
        """The column of joint ``name`` in this map's arrays.

        Raises:
            UnknownNameError: not one of the robot's 1-dof joints.
        """
        found: dict[str, int] = self._position  # type: ignore[attr-defined]
        if name not in found:
            raise UnknownNameError("joint", name, self.names, hint="only the robot's 1-dof joints can be commanded")
        return found[name]

    def joints_from_configuration(self, q: np.ndarray) -> np.ndarray:
        """Joint values ``(..., n)`` of Pinocchio configurations ``(..., nq)``."""
        values = q[..., self.q_index].copy()
        if self.continuous.any():
            c = self.q_index[self.continuous]
            values[..., self.continuous] = np.arctan2(q[..., c + 1], q[..., c])
        return values

    def set_in_configuration(self, q: np.ndarray, values: np.ndarray) -> None:
        """Write joint values ``(..., n)`` into Pinocchio configurations ``(..., nq)`` (in place)."""
        plain = ~self.continuous
        q[..., self.q_index[plain]] = values[..., plain]
        if self.continuous.any():
            c = self.q_index[self.continuous]
            q[..., c] = np.cos(values[..., self.continuous])
            q[..., c + 1] = np.sin(values[..., self.continuous])


def _se3(position: tuple[float, ...] | np.ndarray, quaternion_xyzw: tuple[float, ...] | np.ndarray) -> pin.SE3:
    x, y, z, w = quaternion_xyzw
    return pin.SE3(pin.Quaternion(w, x, y, z).normalized().matrix(), np.asarray(position, dtype=float))


def _quat_matrices(q_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(N, 3, 3)`` of unit quaternions ``(N, 4)`` in ``x y z w`` order."""
    x, y, z, w = (q_xyzw / np.linalg.norm(q_xyzw, axis=1, keepdims=True)).T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=1,
    )


def _pose(T: pin.SE3) -> tuple[list[float], list[float]]:
    """Position and ``xyzw`` quaternion of a transform, as PyBullet takes them."""
    return T.translation.tolist(), pin.Quaternion(T.rotation).coeffs().tolist()


class Simulation:
    """One robot in one PyBullet physics client, in the kinretarget world frame.

    Use it as a context manager, or call :meth:`close`; the client is also disconnected when the object is
    garbage-collected.

    Attributes:
        robot: the kinretarget robot (its Pinocchio model gives the names, limits and forward kinematics).
        client: the PyBullet physics client id this simulation owns.
        body: the robot's PyBullet body id.
        base: ``"fixed"`` or ``"free"``.
        time_step: physics step [s].
        gravity: whether gravity acts.
        self_collision: whether self-collision is simulated (and reported).
        joints: the 1-dof joints, matched by name (:class:`JointMap`).
        model: the URDF that was loaded and what had to change in it (:class:`PreparedUrdf`).
        ground_height: height of the ground plane [m] (None: no ground).
        excluded_pairs: link pairs whose self-collision is ignored because they touch at the neutral
            posture (overlapping meshes of the model, not collisions of the motion).
        notes: what a user should know about the model and the pair filtering.
    """

    def __init__(
        self,
        robot: Robot,
        *,
        base: Base | None = None,
        gravity: bool = True,
        time_step: float = 1.0 / 240.0,
        self_collision: bool = False,
        gui: bool = False,
        repair_inertia: bool = False,
        ground: bool | None = None,
        touching_distance: float = 1e-3,
        cache_dir: str | Path | None = None,
    ) -> None:
        """Load ``robot`` into a new PyBullet physics client at its neutral posture.

        Args:
            robot: the robot.
            base: ``"fixed"`` or ``"free"``; default ``robot.spec.base``.
            gravity: gravity on (9.81 m/s^2 along -z) or off.
            time_step: physics step [s], > 0 and at most 0.05.
            self_collision: simulate self-collision: links collide with each other, except parent/child
                links (PyBullet's default), links joined through geometry-less links, the pairs the robot's
                SRDF disables, and pairs closer than ``touching_distance`` at the neutral posture.
            gui: open PyBullet's GUI instead of the headless (DIRECT) engine.
            repair_inertia: give moving links without mass or inertia a tiny one and make inertia tensors
                PyBullet would zero physical (see :func:`~kinretarget.sim.model.prepare_urdf`), instead of
                refusing the model.
            ground: add a ground plane under the robot's lowest collision shape at neutral; default: for a
                free base only.
            touching_distance: pairs closer than this at the neutral posture are excluded [m].
            cache_dir: folder for the rewritten URDF and converted meshes.

        Raises:
            InvalidInputError: a base other than ``"fixed"`` / ``"free"``, or a bad time step or distance.
            RobotModelError: the model cannot be loaded, or has links whose mass properties PyBullet would
                not simulate faithfully (and ``repair_inertia`` is False).
        """
        base = robot.spec.base if base is None else base
        if base not in ("fixed", "free"):
            raise InvalidInputError(f"base must be 'fixed' or 'free', got {base!r}")
        if not (isinstance(time_step, (int, float)) and math.isfinite(time_step) and 0.0 < time_step <= 0.05):
            raise InvalidInputError(f"time_step must be in (0, 0.05] s, got {time_step!r}")
        if not (math.isfinite(touching_distance) and touching_distance >= 0.0):
            raise InvalidInputError(f"touching_distance must be a finite distance >= 0 [m], got {touching_distance}")
        if base == "free" and robot.spec.base != "free":
            raise InvalidInputError(
                f"robot {robot.name!r} was built with a fixed base, so its Pinocchio model cannot follow a free one; "
                "build it with a free base (Robot.from_urdf(..., base='free')) or simulate it with base='fixed'"
            )
        self.robot = robot
        self.base = base
        self.time_step = float(time_step)
        self.gravity = bool(gravity)
        self.self_collision = bool(self_collision)
        self._checker: SelfCollision | None = None
        self.model: PreparedUrdf = prepare_urdf(
            robot.urdf_path,
            list(robot.package_dirs),
            robot_name=robot.name,
            free_base=base == "free",
            repair_inertia=repair_inertia,
            visuals=gui,
            cache_dir=Path(cache_dir) if cache_dir is not None else None,
            turn_y_up=robot.turns_y_up,
        )
        self.client = int(pb.connect(pb.GUI if gui else pb.DIRECT))
        if self.client < 0:
            raise RobotModelError("PyBullet could not open a physics client (only one GUI client per process)")
        self._finalizer = weakref.finalize(self, _disconnect, self.client)
        try:
            self._load(touching_distance, ground)
        except BaseException:
            self.close()
            raise

    # -- loading ----------------------------------------------------------------------------------------
    def _load(self, touching_distance: float, ground: bool | None) -> None:
        c = self.client
        pb.setTimeStep(self.time_step, physicsClientId=c)
        pb.setGravity(0.0, 0.0, -GRAVITY if self.gravity else 0.0, physicsClientId=c)
        flags = pb.URDF_USE_INERTIA_FROM_FILE | pb.URDF_USE_IMPLICIT_CYLINDER
        if self.self_collision:
            flags |= pb.URDF_USE_SELF_COLLISION  # parent/child pairs stay excluded (PyBullet's default)
        position, orientation = _pose(self.robot.T_world_model)
        try:
            self.body = int(
                pb.loadURDF(
                    str(self.model.path),
                    position,
                    orientation,
                    useFixedBase=self.base == "fixed",
                    flags=flags,
                    physicsClientId=c,
                )
            )
        except pb.error as exc:
            raise RobotModelError(
                f"PyBullet cannot load {self.model.path} (from {self.robot.urdf_path}): {exc}"
            ) from exc
        n = pb.getNumJoints(self.body, physicsClientId=c)
        infos = [pb.getJointInfo(self.body, j, physicsClientId=c) for j in range(n)]
        self.link_names: tuple[str, ...] = tuple(info[12].decode() for info in infos)
        self.base_link = pb.getBodyInfo(self.body, physicsClientId=c)[0].decode()
        self._link_index = {name: j for j, name in enumerate(self.link_names)}
        self._link_index[self.base_link] = -1
        self._parent_link = [int(info[16]) for info in infos]
        self._joint_index = {info[1].decode(): j for j, info in enumerate(infos)}
        self.joints = self._match_joints({info[1].decode(): (j, int(info[2])) for j, info in enumerate(infos)})
        dyn = pb.getDynamicsInfo(self.body, -1, physicsClientId=c)
        self._T_base_inertial = _se3(dyn[3], dyn[4])
        self._wrist = {side: self._frame_link(arm.wrist_frame_id) for side, arm in self.robot.arms.items()}
        self.notes: list[str] = []
        if self.model.zero_inertials:
            self.notes.append(
                f"{len(self.model.zero_inertials)} welded links without <inertial> were given an explicit zero one "
                f"(PyBullet would make each a 1 kg body): {', '.join(self.model.zero_inertials)}"
            )
        if self.model.repaired_inertias:
            self.notes.append(
                f"the mass properties of {len(self.model.repaired_inertias)} links were repaired "
                f"(repair_inertia=True): {'; '.join(self.model.repaired_inertias)}"
            )
        if self.model.converted_meshes:
            self.notes.append(f"{len(self.model.converted_meshes)} meshes were converted to binary STL for PyBullet")
        # PyBullet applies a URDF joint <dynamics damping> as an explicit torque, which diverges on light
        # links under torque control (talos' grippers: 1 N m s/rad on ~1e-5 kg m^2); the controllers
        # bring their own damping, so it is switched off, and said so.
        damped = [info[1].decode() for info in infos if info[6] > 0.0]
        for j, info in enumerate(infos):
            if info[6] > 0.0:
                pb.changeDynamics(self.body, j, jointDamping=0.0, physicsClientId=c)
        if damped:
            self.notes.append(
                f"URDF joint damping on {len(damped)} joints set to 0 (PyBullet would apply it explicitly, "
                "unstable on light links); the control mode provides the damping"
            )
        # The default velocity motors (PyBullet's joint friction emulation) would fight every controller;
        # a controller sets its own mode when it binds.
        self.release_motors()
        self.reset()
        self.excluded_pairs: tuple[tuple[str, str], ...] = ()
        if self.self_collision:
            self._filter_pairs(touching_distance)
        want_ground = self.base == "free" if ground is None else bool(ground)
        self.ground_height: float | None = self._add_ground() if want_ground else None

    def _match_joints(self, bullet_joints: dict[str, tuple[int, int]]) -> JointMap:
        """Pair every Pinocchio 1-dof joint with the PyBullet joint of the same name."""
        model = self.robot.model
        movable = {
            name: j for name, (j, kind) in bullet_joints.items() if kind in (pb.JOINT_REVOLUTE, pb.JOINT_PRISMATIC)
        }
        rows = []
        for jid in range(1, model.njoints):
            jm = model.joints[jid]
            if jm.nv != 1 or jm.nq not in (1, 2):
                continue
            name = str(model.names[jid])
            if name not in movable:
                raise RobotModelError(
                    f"robot {self.robot.name!r}: PyBullet has no movable joint {name!r} (its movable joints: "
                    f"{', '.join(sorted(movable))}); the URDF it loaded is {self.model.path}"
                )
            rows.append((name, movable.pop(name), jm.idx_q, jm.idx_v, jm.nq == 2))
        if movable:
            raise RobotModelError(
                f"robot {self.robot.name!r}: PyBullet moves joints Pinocchio does not: {', '.join(sorted(movable))}"
            )
        q_index = np.array([r[2] for r in rows], dtype=np.intp)
        v_index = np.array([r[3] for r in rows], dtype=np.intp)
        continuous = np.array([r[4] for r in rows], dtype=bool)
        lower = np.where(continuous, -np.inf, model.lowerPositionLimit[q_index])
        upper = np.where(continuous, np.inf, model.upperPositionLimit[q_index])
        jmap = JointMap(
            names=tuple(r[0] for r in rows),
            bullet=np.array([r[1] for r in rows], dtype=np.intp),
            q_index=q_index,
            v_index=v_index,
            continuous=continuous,
            lower=lower,
            upper=upper,
            effort=np.asarray(model.effortLimit[v_index], dtype=float),
            velocity=np.asarray(model.velocityLimit[v_index], dtype=float),
            q_neutral=np.zeros(len(rows)),
        )
        object.__setattr__(jmap, "q_neutral", jmap.joints_from_configuration(self.robot.q_neutral))
        for a in (jmap.bullet, jmap.q_index, jmap.v_index, jmap.continuous, jmap.lower, jmap.upper, jmap.effort):
            a.setflags(write=False)
        jmap.velocity.setflags(write=False)
        jmap.q_neutral.setflags(write=False)
        return jmap

    def _frame_link(self, frame_id: int) -> tuple[int, pin.SE3]:
        """The PyBullet link carrying Pinocchio frame ``frame_id`` and the frame's placement in that link."""
        model = self.robot.model
        frame = model.frames[frame_id]
        joint = int(frame.parentJoint)
        if joint == 0:  # on a fixed base: Pinocchio placed it in the world, with the re-orientation folded in
            return -1, self.robot.T_world_model.inverse() * frame.placement
        if model.joints[joint].nv == 6:  # the free flyer: its frame is the root link's
            return -1, frame.placement
        # A URDF joint's frame is its child link's frame, and a Pinocchio frame hangs off its parent joint.
        return self._joint_index[str(model.names[joint])], frame.placement

    def _collision_links(self) -> set[int]:
        links = {-1, *range(len(self.link_names))}
        return {j for j in links if pb.getCollisionShapeData(self.body, j, physicsClientId=self.client)}

    def _filter_pairs(self, touching_distance: float) -> None:
        """Disable self-collision for adjacent, SRDF-disabled and neutral-touching link pairs."""
        c, body = self.client, self.body
        carrying = self._collision_links()
        if len(carrying) < 2:
            self.notes.append(
                "self-collision: the model has collision geometry on fewer than two links, so nothing can collide "
                "(the capsules a robot spec adds for kinretarget's own checks are not simulated)"
            )
            return

        # the pair policy of kinretarget.pair_policy: adjacent (through geometry-less links), SRDF, neutral contacts
        disabled: set[tuple[int, int]] = set()
        for j in carrying:
            parent = nearest_carrying_ancestor(j, self._parent_link.__getitem__, carrying, -1)
            if parent is not None:
                disabled.add((min(j, parent), max(j, parent)))
        n_adjacent = len(disabled)
        n_srdf = 0
        srdf = self.robot.spec.collision.srdf
        if srdf:
            pairs, _, _, _ = read_srdf_pairs(str(self.robot.spec.resolve(srdf)), self.robot.model)
            for pair in pairs:
                ia, ib = (self._link_index.get(name) for name in pair)
                if ia is not None and ib is not None and ia in carrying and ib in carrying:
                    key = (min(ia, ib), max(ia, ib))
                    n_srdf += key not in disabled
                    disabled.add(key)
        for ia, ib in disabled:
            pb.setCollisionFilterPair(body, body, ia, ib, 0, physicsClientId=c)
        pb.performCollisionDetection(physicsClientId=c)
        touching: set[tuple[int, int]] = set()
        for cp in pb.getContactPoints(bodyA=body, bodyB=body, physicsClientId=c):
            if cp[8] < touching_distance:
                ia, ib = int(cp[3]), int(cp[4])
                touching.add((min(ia, ib), max(ia, ib)))
        for ia, ib in touching:
            pb.setCollisionFilterPair(body, body, ia, ib, 0, physicsClientId=c)
        named = (tuple(sorted((self.link_name(ia), self.link_name(ib)))) for ia, ib in touching)
        self.excluded_pairs = tuple(sorted((a, b) for a, b in named))
        self.notes.append(
            f"self-collision: {n_adjacent} adjacent pairs (through geometry-less links too) and {n_srdf} further "
            f"SRDF pairs disabled; {len(touching)} pairs closer than {touching_distance:g} m at the neutral posture "
            "excluded (the model's meshes overlap there)"
            + (": " + ", ".join(f"{a}-{b}" for a, b in self.excluded_pairs) if touching else "")
        )

    def _add_ground(self) -> float | None:
        """A static plane touching the lowest collision shape at the current (neutral) posture; its height [m]."""
        c = self.client
        shape = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        self.ground: int | None = int(
            pb.createMultiBody(0.0, shape, basePosition=[0.0, 0.0, -_GROUND_PROBE], physicsClientId=c)
        )
        points = pb.getClosestPoints(self.body, self.ground, 2.0 * _GROUND_PROBE, physicsClientId=c)
        if not points:
            pb.removeBody(self.ground, physicsClientId=c)
            self.ground = None
            self.notes.append("no ground: the robot has no collision geometry to stand on")
            return None
        height = -_GROUND_PROBE + min(float(cp[8]) for cp in points)
        pb.resetBasePositionAndOrientation(self.ground, [0.0, 0.0, height], [0.0, 0.0, 0.0, 1.0], physicsClientId=c)
        return height

    # -- names ------------------------------------------------------------------------------------------
    def link_name(self, index: int) -> str:
        """The URDF name of PyBullet link ``index`` (-1: the base link)."""
        return self.base_link if index < 0 else self.link_names[index]

    def link_index(self, name: str) -> int:
        """The PyBullet index of URDF link ``name`` (-1: the base link).

        Raises:
            UnknownNameError: no such link.
        """
        if name not in self._link_index:
            raise UnknownNameError("link", name, self._link_index, hint=f"robot {self.robot.name!r}")
        return self._link_index[name]

    # -- state ------------------------------------------------------------------------------------------
    def release_motors(self) -> None:
        """Switch PyBullet's default velocity motors off (zero force), so joints move only by what is applied."""
        idx = self.joints.bullet.tolist()
        pb.setJointMotorControlArray(
            self.body, idx, pb.VELOCITY_CONTROL, forces=[0.0] * len(idx), physicsClientId=self.client
        )

    def reset(self, q: np.ndarray | None = None) -> None:
        """Put the robot at Pinocchio configuration ``q`` ``(nq,)`` at rest (default: the neutral posture).

        The base pose of a free-base robot is taken from ``q`` too; a fixed base stays where it was loaded.

        Raises:
            InvalidInputError: ``q`` has the wrong shape or is not finite.
        """
        q = self.robot.q_neutral if q is None else np.asarray(q, dtype=float)
        if q.shape != (self.robot.model.nq,) or not np.isfinite(q).all():
            raise InvalidInputError(
                f"q must be {self.robot.model.nq} finite numbers (a configuration), got shape {q.shape}"
            )
        values = self.joints.joints_from_configuration(q)
        for j, value in zip(self.joints.bullet.tolist(), values.tolist(), strict=True):
            pb.resetJointState(self.body, j, value, 0.0, physicsClientId=self.client)
        if self.base == "free":
            T_model_root = pin.XYZQUATToSE3(q[:7])
            self.set_base_pose(self.robot.T_world_model * T_model_root)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions [rad] and velocities [rad/s] ``(n,)``, in :attr:`joints` order."""
        states = pb.getJointStates(self.body, self.joints.bullet.tolist(), physicsClientId=self.client)
        arr = np.array([s[:2] for s in states], dtype=float).reshape(-1, 2)
        return arr[:, 0], arr[:, 1]

    def base_pose(self) -> pin.SE3:
        """Pose of the root link's URDF frame in the world (not PyBullet's base centre of mass frame)."""
        position, orientation = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        return _se3(position, orientation) * self._T_base_inertial.inverse()

    def base_com_state(self) -> tuple[float, ...]:
        """PyBullet's raw base state: its centre-of-mass frame as ``x y z qx qy qz qw`` (cheap: for recording)."""
        position, orientation = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        return (*position, *orientation)

    def base_poses_from_com(self, com: np.ndarray) -> np.ndarray:
        """Root link URDF frame poses ``(N, 7)`` (``x y z qx qy qz qw``) from raw states of :meth:`base_com_state`."""
        p_com, q_com = com[:, :3], com[:, 3:]
        R_world_com = _quat_matrices(q_com)
        T_com_base = self._T_base_inertial.inverse()
        p = p_com + np.einsum("nij,j->ni", R_world_com, T_com_base.translation)
        R = R_world_com @ T_com_base.rotation
        out = np.empty_like(com)
        out[:, :3] = p
        out[:, 3:] = [pin.Quaternion(Ri).coeffs() for Ri in R]
        return out

    def set_base_pose(self, T_world_base: pin.SE3) -> None:
        """Move the root link's URDF frame to ``T_world_base`` (at rest)."""
        position, orientation = _pose(T_world_base * self._T_base_inertial)
        pb.resetBasePositionAndOrientation(self.body, position, orientation, physicsClientId=self.client)
        pb.resetBaseVelocity(self.body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=self.client)

    def configuration(self) -> np.ndarray:
        """The current state as a Pinocchio configuration ``(nq,)`` (base pose included for a free base)."""
        q = self.robot.q_neutral.copy()
        positions, _ = self.joint_state()
        self.joints.set_in_configuration(q, positions)
        if self.base == "free":
            q[:7] = pin.SE3ToXYZQUAT(self.robot.T_world_model.inverse() * self.base_pose())
        return q

    def frame_position(self, frame: str) -> np.ndarray:
        """World position [m] of Pinocchio frame ``frame``, from PyBullet's link state.

        Raises:
            UnknownNameError: the model has no such frame.
        """
        return self._link_point(*self._frame_link(self.robot.frame_id(frame)))

    def wrist_positions(self) -> dict[str, np.ndarray]:
        """World position [m] of each arm's wrist frame, from PyBullet's link state."""
        return {side: self._link_point(link, offset) for side, (link, offset) in self._wrist.items()}

    def _link_point(self, link: int, offset: pin.SE3) -> np.ndarray:
        if link < 0:
            T_world_link = self.base_pose()
        else:
            state = pb.getLinkState(self.body, link, computeForwardKinematics=True, physicsClientId=self.client)
            T_world_link = _se3(state[4], state[5])  # the URDF link frame, not the inertial one
        p: np.ndarray = (T_world_link * offset).translation.copy()
        return p

    def self_contacts(self, tolerance: float = 0.0) -> list[tuple[str, str, float]]:
        """Self-collision contacts after the last step, deeper than ``tolerance`` [m].

        Returns:
            ``(link_a, link_b, penetration [m])`` per contact point, link names sorted within a pair.
        """
        out = []
        for cp in pb.getContactPoints(bodyA=self.body, bodyB=self.body, physicsClientId=self.client):
            if -cp[8] > tolerance:
                a, b = sorted((self.link_name(int(cp[3])), self.link_name(int(cp[4]))))
                out.append((a, b, -float(cp[8])))
        return out

    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` steps of :attr:`time_step`."""
        for _ in range(n):
            pb.stepSimulation(physicsClientId=self.client)

    def collision_checker(self) -> SelfCollision:
        """The robot's self-collision checker (the pose selector's ``SelfCollision.build``), built on first use
        and kept: :func:`~kinretarget.sim.execute.execute` plans its approach and return moves with it."""
        if self._checker is None:
            from kinretarget.collision import SelfCollision

            self._checker = SelfCollision.build(self.robot)
        return self._checker

    # -- lifetime ---------------------------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        """Whether the physics client is still open."""
        return bool(self._finalizer.alive)

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        self._finalizer()

    def __enter__(self) -> Simulation:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        return (
            f"Simulation({self.robot.name!r}, base={self.base!r}, gravity={self.gravity}, "
            f"time_step={self.time_step:g}, self_collision={self.self_collision}, client={self.client})"
        )


def _disconnect(client: int) -> None:
    with contextlib.suppress(pb.error):  # already gone (the process is shutting down)
        pb.disconnect(physicsClientId=client)
