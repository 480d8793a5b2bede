"""The robot in a PyBullet world: its body loaded from the prepared URDF, names resolved once, pairs filtered.

:class:`RobotBody` is what :class:`~kinretarget.sim.world.Simulation` loads into its physics client: the
PyBullet body placed so that PyBullet's world *is* the kinretarget world (``robot.T_world_model`` as the
base orientation), its links and joints by name (:class:`JointMap`: the 1-dof joints matched to Pinocchio's),
where each Pinocchio frame sits on a PyBullet link, and, with self-collision, the link pairs the policy of
:mod:`kinretarget.pair_policy` skips. The world (gravity, steps, ground) is the simulation's, the state the
body is in (positions, velocities, base pose, contacts) a :class:`~kinretarget.sim.state.RobotState`'s.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pybullet as pb

from kinretarget.errors import InvalidInputError, RobotModelError, UnknownNameError
from kinretarget.pair_policy import nearest_carrying_ancestor, read_srdf_pairs
from kinretarget.robots import Robot
from kinretarget.sim.model import PreparedUrdf

__all__ = ["JointMap", "RobotBody", "pose_of", "quat_matrices", "se3"]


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


def se3(position: tuple[float, ...] | np.ndarray, quaternion_xyzw: tuple[float, ...] | np.ndarray) -> pin.SE3:
    x, y, z, w = quaternion_xyzw
    return pin.SE3(pin.Quaternion(w, x, y, z).normalized().matrix(), np.asarray(position, dtype=float))


def quat_matrices(q_xyzw: np.ndarray) -> np.ndarray:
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


def pose_of(T: pin.SE3) -> tuple[list[float], list[float]]:
    """Position and ``xyzw`` quaternion of a transform, as PyBullet takes them."""
    return T.translation.tolist(), pin.Quaternion(T.rotation).coeffs().tolist()


class RobotBody:
    """One robot loaded into a PyBullet physics client (see the module docstring).

    Attributes:
        client: the physics client.
        robot: the kinretarget robot.
        id: the PyBullet body id.
        fixed_base: whether the root link is bolted to the world (else it is free, on a free-flyer model).
        link_names: PyBullet link ``j``'s URDF name at ``j``; ``base_link`` the root link's.
        joints: the 1-dof joints, matched by name (:class:`JointMap`).
        T_base_inertial: the root link's inertial frame in its URDF frame (PyBullet's base pose is the former).
        wrists: per arm, the PyBullet link of its wrist frame and the frame's placement in it.
        notes: what a user should know about the model and the pair filtering.
        excluded_pairs: link pairs whose self-collision is ignored because they touch at the neutral posture.
    """

    def __init__(
        self, client: int, robot: Robot, model: PreparedUrdf, *, fixed_base: bool, self_collision: bool
    ) -> None:
        """Load ``model`` (the prepared URDF of ``robot``) into ``client``.

        Raises:
            RobotModelError: PyBullet cannot load it, or its movable joints are not Pinocchio's.
        """
        self.client, self.robot, self.fixed_base = client, robot, fixed_base
        flags = pb.URDF_USE_INERTIA_FROM_FILE | pb.URDF_USE_IMPLICIT_CYLINDER
        if self_collision:
            flags |= pb.URDF_USE_SELF_COLLISION  # parent/child pairs stay excluded (PyBullet's default)
        position, orientation = pose_of(robot.T_world_model)
        try:
            self.id = int(
                pb.loadURDF(
                    str(model.path), position, orientation, useFixedBase=fixed_base, flags=flags, physicsClientId=client
                )
            )
        except pb.error as exc:
            raise RobotModelError(f"PyBullet cannot load {model.path} (from {robot.urdf_path}): {exc}") from exc
        c = client
        n = pb.getNumJoints(self.id, physicsClientId=c)
        infos = [pb.getJointInfo(self.id, j, physicsClientId=c) for j in range(n)]
        self.link_names: tuple[str, ...] = tuple(info[12].decode() for info in infos)
        self.base_link = pb.getBodyInfo(self.id, physicsClientId=c)[0].decode()
        self._link_index = {name: j for j, name in enumerate(self.link_names)}
        self._link_index[self.base_link] = -1
        self._parent_link = [int(info[16]) for info in infos]
        self._joint_type = [int(info[2]) for info in infos]
        self._joint_index = {info[1].decode(): j for j, info in enumerate(infos)}
        self.joints = self._match_joints({info[1].decode(): (j, int(info[2])) for j, info in enumerate(infos)}, model)
        dyn = pb.getDynamicsInfo(self.id, -1, physicsClientId=c)
        self.T_base_inertial = se3(dyn[3], dyn[4])
        self.wrists = {side: self.frame_link(arm.wrist_frame_id) for side, arm in robot.arms.items()}
        self.notes: list[str] = []
        self.excluded_pairs: tuple[tuple[str, str], ...] = ()
        if model.zero_inertials:
            self.notes.append(
                f"{len(model.zero_inertials)} welded links without <inertial> were given an explicit zero one "
                f"(PyBullet would make each a 1 kg body): {', '.join(model.zero_inertials)}"
            )
        if model.repaired_inertias:
            self.notes.append(
                f"the mass properties of {len(model.repaired_inertias)} links were repaired "
                f"(repair_inertia=True): {'; '.join(model.repaired_inertias)}"
            )
        if model.converted_meshes:
            self.notes.append(f"{len(model.converted_meshes)} meshes were converted to binary STL for PyBullet")
        # PyBullet applies a URDF joint <dynamics damping> as an explicit torque, which diverges on light
        # links under torque control (talos' grippers: 1 N m s/rad on ~1e-5 kg m^2); the controllers
        # bring their own damping, so it is switched off, and said so.
        damped = [info[1].decode() for info in infos if info[6] > 0.0]
        for j, info in enumerate(infos):
            if info[6] > 0.0:
                pb.changeDynamics(self.id, j, jointDamping=0.0, physicsClientId=c)
        if damped:
            self.notes.append(
                f"URDF joint damping on {len(damped)} joints set to 0 (PyBullet would apply it explicitly, "
                "unstable on light links); the control mode provides the damping"
            )

    def _match_joints(self, bullet_joints: dict[str, tuple[int, int]], prepared: PreparedUrdf) -> JointMap:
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
                    f"{', '.join(sorted(movable))}); the URDF it loaded is {prepared.path}"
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

    def frame_link(self, frame_id: int) -> tuple[int, pin.SE3]:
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

    def release_motors(self) -> None:
        """Switch PyBullet's default velocity motors off (zero force), so joints move only by what is applied."""
        idx = self.joints.bullet.tolist()
        pb.setJointMotorControlArray(
            self.id, idx, pb.VELOCITY_CONTROL, forces=[0.0] * len(idx), physicsClientId=self.client
        )

    def collision_links(self) -> set[int]:
        links = {-1, *range(len(self.link_names))}
        return {j for j in links if pb.getCollisionShapeData(self.id, j, physicsClientId=self.client)}

    def filter_pairs(self, touching_distance: float) -> None:
        """Disable self-collision for adjacent, SRDF-disabled and neutral-touching link pairs."""
        c, body = self.client, self.id
        carrying = self.collision_links()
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

    def set_friction(self, links: Iterable[int], coefficient: float) -> None:
        """Give PyBullet links ``links`` (-1: the base link) the lateral friction ``coefficient`` (>= 0).

        PyBullet's friction between two bodies is the product of their coefficients (the links' are 0.5
        unless their URDF ``<contact>`` says otherwise).

        Raises:
            InvalidInputError: a coefficient that is not finite and >= 0.
        """
        if not (isinstance(coefficient, (int, float)) and math.isfinite(coefficient) and coefficient >= 0.0):
            raise InvalidInputError(f"a friction coefficient must be finite and >= 0, got {coefficient!r}")
        for link in links:
            pb.changeDynamics(self.id, int(link), lateralFriction=float(coefficient), physicsClientId=self.client)

    def welded_below(self, links: Iterable[int]) -> dict[int, int]:
        """Every PyBullet link rigidly attached below one of ``links`` (through fixed joints), with that link;
        each of ``links`` maps to itself."""
        out = {int(link): int(link) for link in links}
        for j, parent in enumerate(self._parent_link):  # a parent link comes before its children
            if self._joint_type[j] == pb.JOINT_FIXED and parent in out:
                out[j] = out[parent]
        return out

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
