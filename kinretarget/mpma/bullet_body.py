"""The robot in PyBullet with only a few joints movable: the other joints welded at their neutral values.

The MPMA plant moves four (or eight) arm joints and holds every other joint at neutral. A full
:class:`~kinretarget.sim.world.Simulation` solves all of the robot's joints (hoap 20, talos 32) and their
hold motors every physics step. :func:`reduced_urdf` writes the URDF PyBullet loads instead: every joint
but the named ones made fixed at its neutral value, and each group of links welded together merged into
one link with the exact composite mass, centre of mass and inertia tensor (PyBullet's own
``URDF_MERGE_FIXED_LINKS`` drops the rotation of the merged principal axes, so it is not used). The visual
and collision geometry is dropped: the plant never needed contacts (fixed base, no self-collision, no
ground), so there is nothing to collide. :class:`ReducedSimulation` is that body in its own physics client.

It is still the robot's rigid-body dynamics: a welded joint is the limit of a perfectly stiff hold, so the
named joints move the same inertias under the same gravity as in the full simulation (the tests compare
the mass matrix, the gravity torques and the link poses with Pinocchio's). The full simulation's holds are
servos that give a little (hoap's left shoulder pitch sags by about 0.2 rad under gravity); these do not.

:class:`ReducedSimulation` offers what :meth:`kinretarget.sim.control.PositionControl.bind` and
:meth:`~kinretarget.sim.control.SpringDamperControl.bind` read of a simulation (``robot``, ``client``,
``time_step``, ``base``, ``body.id``, ``body.joints``, ``body.release_motors``), so the project's
controllers drive it unchanged, on the named joints only.
"""

from __future__ import annotations

import contextlib
import math
import tempfile
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

import numpy as np
import pinocchio as pin
import pybullet as pb
from lxml import etree

from kinretarget.errors import InvalidInputError, RobotModelError, UnknownNameError
from kinretarget.options import choice
from kinretarget.robots import Robot
from kinretarget.sim.body import JointMap, pose_of, se3
from kinretarget.sim.model import prepare_urdf
from kinretarget.sim.state import JointState
from kinretarget.sim.world import GRAVITY
from kinretarget.urdf.document import parse_urdf

__all__ = ["SOLVERS", "ReducedBody", "ReducedSimulation", "ReducedUrdf", "Solver", "reduced_urdf"]

_MOVABLE = ("revolute", "continuous", "prismatic")

#: PyBullet's constraint solver: ``"dantzig"``, its exact MLCP solver (Dantzig's algorithm), or ``"si"``, its
#: default iterative sequential-impulse solver (``solver_iterations`` iterations at most).
Solver = Literal["dantzig", "si"]
SOLVERS: tuple[Solver, ...] = get_args(Solver)
_SOLVER_TYPES = {"dantzig": pb.CONSTRAINT_SOLVER_LCP_DANTZIG, "si": pb.CONSTRAINT_SOLVER_LCP_SI}


@dataclass(frozen=True)
class ReducedUrdf:
    """The URDF text of the reduced robot and where each original link went.

    Attributes:
        xml: the URDF (UTF-8 bytes).
        carriers: every original link -> ``(the link it was merged into, its placement in that link)``.
        fixed: the joints welded at their neutral value [rad or m], by name.
    """

    xml: bytes
    carriers: dict[str, tuple[str, pin.SE3]]
    fixed: dict[str, float]


def _vector(text: str | None) -> np.ndarray:
    return np.array([float(v) for v in text.split()]) if text else np.zeros(3)


def _origin(element: etree._Element) -> pin.SE3:
    """The ``<origin>`` child of ``element`` as a transform (identity when there is none)."""
    o = element.find("origin")
    if o is None:
        return pin.SE3.Identity()
    return pin.SE3(pin.rpy.rpyToMatrix(_vector(o.get("rpy"))), _vector(o.get("xyz")))


def _set_origin(element: etree._Element, T: pin.SE3) -> None:
    o = element.find("origin")
    if o is None:
        o = etree.SubElement(element, "origin")
    o.set("xyz", " ".join(repr(float(x)) for x in T.translation))
    o.set("rpy", " ".join(repr(float(x)) for x in pin.rpy.matrixToRpy(T.rotation)))


def _neutral(robot: Robot, name: str) -> float:
    """Joint ``name``'s neutral value in the robot's neutral configuration."""
    model = robot.model
    joint = model.joints[model.getJointId(name)]
    q = robot.q_neutral
    if joint.nq == 2:  # a continuous joint: cos, sin
        return math.atan2(float(q[joint.idx_q + 1]), float(q[joint.idx_q]))
    return float(q[joint.idx_q])


def _welded(joint: etree._Element, value: float) -> pin.SE3:
    """The fixed transform of a 1-dof joint at ``value``: its origin, then its motion along its axis."""
    axis_element = joint.find("axis")
    axis = _vector(axis_element.get("xyz")) if axis_element is not None else np.array([1.0, 0.0, 0.0])
    axis = axis / np.linalg.norm(axis)
    if joint.get("type") == "prismatic":
        motion = pin.SE3(np.eye(3), axis * value)
    else:
        motion = pin.SE3(pin.exp3(axis * value), np.zeros(3))
    return _origin(joint) * motion


def _inertial(link: etree._Element) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass [kg], centre of mass [m] and inertia tensor about it [kg m^2], in the link frame."""
    inertial = link.find("inertial")
    if inertial is None or inertial.find("mass") is None:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    mass = float(inertial.find("mass").get("value", "0"))
    i = inertial.find("inertia")
    get = (lambda k: float(i.get(k, "0"))) if i is not None else (lambda k: 0.0)
    tensor = np.array(
        [
            [get("ixx"), get("ixy"), get("ixz")],
            [get("ixy"), get("iyy"), get("iyz")],
            [get("ixz"), get("iyz"), get("izz")],
        ]
    )
    T = _origin(inertial)
    return mass, T.translation.copy(), T.rotation @ tensor @ T.rotation.T


def _composite(parts: list[tuple[pin.SE3, tuple[float, np.ndarray, np.ndarray]]]) -> etree._Element:
    """One ``<inertial>`` of rigidly joined parts, each ``(its placement in the link, its inertial)``."""
    mass = sum(m for _, (m, _, _) in parts)
    element = etree.Element("inertial")
    com = np.zeros(3)
    tensor = np.zeros((3, 3))
    if mass > 0.0:  # Pinocchio's spatial inertias: placed, then summed (the parallel axis theorem)
        total = pin.Inertia.Zero()
        for T, (m, c, inertia) in parts:
            total += T.act(pin.Inertia(m, c, inertia))
        com, tensor = total.lever, total.inertia
    etree.SubElement(element, "origin", xyz=" ".join(repr(float(x)) for x in com), rpy="0 0 0")
    etree.SubElement(element, "mass", value=repr(float(mass)))
    keys = {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2), "iyy": (1, 1), "iyz": (1, 2), "izz": (2, 2)}
    etree.SubElement(element, "inertia", {k: repr(float(tensor[a, b])) for k, (a, b) in keys.items()})
    return element


def reduced_urdf(robot: Robot, joints: Sequence[str], source: Path | None = None) -> ReducedUrdf:
    """The robot's URDF with only ``joints`` movable (see the module docstring).

    Args:
        robot: the robot.
        joints: the joints that stay movable (1-dof joints of the robot).
        source: the URDF to reduce; default the one :func:`~kinretarget.sim.model.prepare_urdf` writes for a
            fixed-base simulation (the same inertia checks as :class:`~kinretarget.sim.world.Simulation`).

    Raises:
        InvalidInputError: a name that is no movable joint of the URDF.
        RobotModelError: the URDF cannot be prepared or read.
    """
    if source is None:
        source = prepare_urdf(
            robot.urdf_path,
            list(robot.package_dirs),
            robot_name=robot.name,
            free_base=False,
            turn_y_up=robot.turns_y_up,
        ).path
    root = parse_urdf(Path(source))
    links = {link.get("name"): link for link in root.findall("link")}
    joint_elements = root.findall("joint")
    keep = set(joints)
    movable = {j.get("name") for j in joint_elements if j.get("type") in _MOVABLE}
    if not keep <= movable:
        raise InvalidInputError(f"robot {robot.name!r}: no movable URDF joint {sorted(keep - movable)}")
    by_child = {j.find("child").get("link"): j for j in joint_elements}
    carriers: dict[str, tuple[str, pin.SE3]] = {}
    fixed: dict[str, float] = {}

    def carrier(name: str) -> tuple[str, pin.SE3]:
        if name not in carriers:
            joint = by_child.get(name)
            if joint is None or joint.get("name") in keep:
                carriers[name] = (name, pin.SE3.Identity())  # the root, or the child of a movable joint
            else:
                if joint.get("type") in _MOVABLE:
                    fixed[str(joint.get("name"))] = _neutral(robot, str(joint.get("name")))
                    T = _welded(joint, fixed[str(joint.get("name"))])
                else:
                    T = _origin(joint)
                parent, T_parent = carrier(joint.find("parent").get("link"))
                carriers[name] = (parent, T_parent * T)
        return carriers[name]

    for name in links:
        carrier(str(name))
    out = etree.Element("robot", name=root.get("name", robot.name))
    for name in links:
        if carriers[str(name)][0] == name:
            merged = etree.SubElement(out, "link", name=str(name))
            parts = [(T, _inertial(links[other])) for other, (c, T) in carriers.items() if c == name]
            merged.append(_composite(parts))
    for joint in joint_elements:
        if joint.get("name") not in keep:
            continue
        kept = etree.SubElement(out, "joint", name=str(joint.get("name")), type=str(joint.get("type")))
        parent, T_parent = carriers[joint.find("parent").get("link")]
        _set_origin(kept, T_parent * _origin(joint))
        etree.SubElement(kept, "parent", link=parent)
        etree.SubElement(kept, "child", link=str(joint.find("child").get("link")))
        for tag in ("axis", "limit"):  # no <dynamics>: the controllers bring their own damping
            element = joint.find(tag)
            if element is not None:
                kept.append(etree.fromstring(etree.tostring(element)))
    etree.indent(out, space="  ")
    return ReducedUrdf(etree.tostring(out, encoding="utf-8", xml_declaration=True), carriers, fixed)


class ReducedBody:
    """The reduced robot loaded into a physics client (what the controllers read as ``sim.body``).

    Attributes:
        id: the PyBullet body id.
        client: the physics client.
        joints: the movable joints, in the order asked for (:class:`~kinretarget.sim.body.JointMap`; its
            Pinocchio indices are the full robot's).
        urdf: the reduced URDF and where each link went.
    """

    def __init__(self, client: int, robot: Robot, names: Sequence[str], urdf: ReducedUrdf) -> None:
        self.client, self.urdf = client, urdf
        with tempfile.TemporaryDirectory(prefix="kinretarget-mpma-") as folder:  # private (0700), gone after
            path = Path(folder) / "reduced.urdf"
            path.write_bytes(urdf.xml)
            position, orientation = pose_of(robot.T_world_model)
            try:
                self.id = int(
                    pb.loadURDF(
                        str(path),
                        position,
                        orientation,
                        useFixedBase=True,
                        flags=pb.URDF_USE_INERTIA_FROM_FILE,
                        physicsClientId=client,
                    )
                )
            except pb.error as exc:
                raise RobotModelError(f"PyBullet cannot load the reduced URDF of {robot.name!r}: {exc}") from exc
        infos = [
            pb.getJointInfo(self.id, j, physicsClientId=client)
            for j in range(pb.getNumJoints(self.id, physicsClientId=client))
        ]
        index = {info[1].decode(): j for j, info in enumerate(infos)}
        self._link_index = {info[12].decode(): j for j, info in enumerate(infos)}
        self._link_index[pb.getBodyInfo(self.id, physicsClientId=client)[0].decode()] = -1
        model = robot.model
        ids = [model.getJointId(n) for n in names]
        q_index = np.array([model.joints[j].idx_q for j in ids], dtype=np.intp)
        v_index = np.array([model.joints[j].idx_v for j in ids], dtype=np.intp)
        self.joints = JointMap(
            names=tuple(names),
            bullet=np.array([index[n] for n in names], dtype=np.intp),
            q_index=q_index,
            v_index=v_index,
            continuous=np.array([model.joints[j].nq == 2 for j in ids], dtype=bool),
            lower=model.lowerPositionLimit[q_index].copy(),
            upper=model.upperPositionLimit[q_index].copy(),
            effort=np.asarray(model.effortLimit[v_index], dtype=float),
            velocity=np.asarray(model.velocityLimit[v_index], dtype=float),
            q_neutral=np.array([_neutral(robot, n) for n in names]),
        )
        self._indices = self.joints.bullet.tolist()

    def release_motors(self) -> None:
        """Switch PyBullet's default velocity motors off (zero force), so joints move only by what is applied."""
        pb.setJointMotorControlArray(
            self.id, self._indices, pb.VELOCITY_CONTROL, forces=[0.0] * len(self._indices), physicsClientId=self.client
        )

    def joint_state(self) -> JointState:
        """The movable joints' positions [rad] and velocities [rad/s] ``(J,)``."""
        states = pb.getJointStates(self.id, self._indices, physicsClientId=self.client)
        arr = np.array([s[:2] for s in states], dtype=float).reshape(-1, 2)
        return JointState(arr[:, 0], arr[:, 1])

    def reset(self, values: np.ndarray) -> None:
        """Put the movable joints at ``values`` ``(J,)`` at rest."""
        for j, value in zip(self._indices, np.asarray(values, dtype=float).tolist(), strict=True):
            pb.resetJointState(self.id, j, value, 0.0, physicsClientId=self.client)

    def link_pose(self, name: str) -> pin.SE3:
        """``T_world_link`` of an original URDF link, merged or not, from PyBullet's link state.

        Raises:
            UnknownNameError: the URDF has no such link.
        """
        if name not in self.urdf.carriers:
            raise UnknownNameError("link", name, self.urdf.carriers, hint="a link of the robot's URDF")
        carrier, T_carrier_link = self.urdf.carriers[name]
        link = self._link_index[carrier]
        if link < 0:
            position, orientation = pb.getBasePositionAndOrientation(self.id, physicsClientId=self.client)
            dyn = pb.getDynamicsInfo(self.id, -1, physicsClientId=self.client)
            T = se3(position, orientation) * se3(dyn[3], dyn[4]).inverse()  # PyBullet gives the inertial frame
        else:
            state = pb.getLinkState(self.id, link, computeForwardKinematics=True, physicsClientId=self.client)
            T = se3(state[4], state[5])  # the URDF link frame, not the inertial one
        return T * T_carrier_link


class ReducedSimulation:
    """The reduced robot in its own physics client (DIRECT), fixed base, no geometry, no ground.

    Use it as a context manager, or call :meth:`close`; the client is also disconnected when the object is
    garbage-collected.

    Attributes:
        robot: the robot.
        client: the physics client this simulation owns.
        body: the reduced robot (:class:`ReducedBody`).
        base: ``"fixed"``.
        time_step: physics step [s].
        gravity: whether gravity acts.
        solver_iterations: PyBullet's constraint solver iterations a step.
    """

    base = "fixed"

    def __init__(
        self,
        robot: Robot,
        joints: Sequence[str],
        *,
        time_step: float = 1.0 / 60.0,
        gravity: bool = True,
        solver: Solver = "dantzig",
        solver_iterations: int = 50,
    ) -> None:
        """Load ``robot`` with only ``joints`` movable, at its neutral posture.

        Raises:
            InvalidInputError: a time step outside ``(0, 0.05]`` s, solver iterations below 1, or a name that
                is no movable joint.
            RobotModelError: the model cannot be prepared or loaded.
        """
        if not (math.isfinite(time_step) and 0.0 < time_step <= 0.05):
            raise InvalidInputError(f"time_step must be in (0, 0.05] s, got {time_step!r}")
        solver = choice("solver", solver, SOLVERS)
        if int(solver_iterations) < 1:
            raise InvalidInputError(f"solver_iterations must be >= 1, got {solver_iterations!r}")
        urdf = reduced_urdf(robot, joints)
        self.robot = robot
        self.time_step = float(time_step)
        self.gravity = bool(gravity)
        self.solver: Solver = solver
        self.solver_iterations = int(solver_iterations)
        self.client = int(pb.connect(pb.DIRECT))
        if self.client < 0:
            raise RobotModelError("PyBullet could not open a physics client")
        self._finalizer = weakref.finalize(self, _disconnect, self.client)
        try:
            c = self.client
            pb.setTimeStep(self.time_step, physicsClientId=c)
            pb.setGravity(0.0, 0.0, -GRAVITY if self.gravity else 0.0, physicsClientId=c)
            pb.setPhysicsEngineParameter(
                numSolverIterations=self.solver_iterations,
                constraintSolverType=_SOLVER_TYPES[solver],
                physicsClientId=c,
            )
            self.body = ReducedBody(c, robot, joints, urdf)
            self.body.release_motors()
            self.body.reset(self.body.joints.q_neutral)
        except BaseException:
            self.close()
            raise

    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` steps of :attr:`time_step`."""
        for _ in range(n):
            pb.stepSimulation(physicsClientId=self.client)

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        self._finalizer()

    def __enter__(self) -> ReducedSimulation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _disconnect(client: int) -> None:
    with contextlib.suppress(pb.error):  # already gone (the process is shutting down)
        pb.disconnect(physicsClientId=client)
