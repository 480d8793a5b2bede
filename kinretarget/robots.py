"""Robots: a Pinocchio model in the kinretarget world convention, its arms and its collision geometry.

``load_robot(name)`` builds a bundled robot from its spec in ``robots/``; ``Robot.from_urdf`` builds a
user's robot. Either way the model is re-oriented once, at load, so that Pinocchio's world frame *is* the
kinretarget world (z up, x forward, y left, base at the origin): every layer above works in one frame.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from functools import cached_property
from pathlib import Path

import numpy as np
import pinocchio as pin

from kinretarget.arms import Arm
from kinretarget.errors import InvalidInputError, RobotModelError, RobotSpecError, UnknownNameError
from kinretarget.model_checks import check_model as _check_model
from kinretarget.model_checks import check_rpy as _check_rpy
from kinretarget.model_checks import check_urdf as _check_urdf
from kinretarget.specs import (
    ArmSpec,
    Base,
    CapsuleSpec,
    CollisionSpec,
    LegSpec,
    RobotSpec,
    bundled_specs,
    example_robot_data_share,
    get_spec,
)
from kinretarget.y_up import YUpVote, is_y_up, turn_y_up, y_up_votes

__all__ = ["DEFAULT_VELOCITY_LIMIT", "Robot", "YUpVote", "list_robots", "load_robot", "y_up_votes"]

# [rad/s] the velocity limit of a joint whose URDF has none: a typical servo's speed (hoap's URDF
# gives 6 rad/s; talos' shoulders 2.7-4.6), so that a missing limit never lets a joint jump
DEFAULT_VELOCITY_LIMIT = 6.0


class _Arms(dict[str, Arm]):
    """A robot's arms (or legs) by side: an unknown side raises :class:`UnknownNameError` (a ``KeyError``)
    that lists the sides, not a bare ``KeyError``."""

    def __init__(self, robot: str, arms: Mapping[str, Arm], kind: str = "arm") -> None:
        super().__init__(arms)
        self.robot = robot
        self.kind = kind

    def __missing__(self, side: str) -> Arm:
        raise UnknownNameError(self.kind, side, self, hint=f"robot {self.robot!r}")


def rotation_onto_z(axis: np.ndarray) -> np.ndarray:
    """A rotation ``(3, 3)`` whose z column is the unit vector along ``axis`` exactly (to rounding).

    Built from cross products with the world axis least aligned with ``axis``: a quaternion between the two
    vectors (``Quaternion.FromTwoVectors``) loses about 1e-7 rad where ``axis`` is near -z.
    """
    z = np.asarray(axis, dtype=float) / float(np.linalg.norm(axis))
    u = np.eye(3)[int(np.argmin(np.abs(z)))]
    x = np.cross(z, u)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def list_robots() -> list[str]:
    """Names of the bundled robots, sorted."""
    return list(bundled_specs())


def load_robot(name: str) -> Robot:
    """Build a bundled robot by name (see :func:`list_robots`).

    Raises:
        UnknownNameError: no bundled robot has that name.
    """
    return Robot.from_spec(get_spec(name))


def _reorient(model: pin.Model, T_world_model: pin.SE3) -> None:
    """Pre-multiply everything attached to the universe by ``T_world_model`` (in place)."""
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = T_world_model * model.jointPlacements[j]
    for f in model.frames:
        if f.parentJoint == 0 and f.name != "universe":
            f.placement = T_world_model * f.placement


def _reorient_geometry(geom: pin.GeometryModel, T_world_model: pin.SE3) -> None:
    for g in geom.geometryObjects:
        if g.parentJoint == 0:
            g.placement = T_world_model * g.placement


# the turn that brings a y-up Collada mesh into URDF's z-up frame: +90 deg about x (y -> z, z -> -y)
_Y_UP_DECISIONS: dict[tuple[str, int, tuple[str, ...], str, tuple[float, ...]], bool] = {}


class Robot:
    """A robot model: Pinocchio model and data in the kinretarget world, its arms, its collision model.

    Attributes:
        name: registry or user-given name.
        spec: the metadata it was built from.
        urdf_path: the URDF file.
        package_dirs: folders where ``package://`` paths resolve.
        model: Pinocchio model (world = kinretarget world at the neutral base pose).
        data: Pinocchio data for ``model`` (scratch space of this Robot; not thread-safe).
        q_neutral: neutral configuration, ``(nq,)``.
        arms: the arms by side, built at the neutral posture.
        legs: the legs by side (hip and knee chains, the ankle as their wrist), built at the neutral
            posture; empty for a robot whose spec names none.
    """

    def __init__(self, spec: RobotSpec, package_dirs: Sequence[Path] | None = None) -> None:
        self.spec = spec
        self.name = spec.name
        self.urdf_path = spec.resolve(spec.urdf)
        self.package_dirs = [Path(p) for p in package_dirs] if package_dirs else [example_robot_data_share()]
        _check_urdf(self.urdf_path)
        try:
            if spec.base == "free":
                model = pin.buildModelFromUrdf(str(self.urdf_path), pin.JointModelFreeFlyer())
            else:
                model = pin.buildModelFromUrdf(str(self.urdf_path))
        except (RuntimeError, ValueError) as exc:
            raise RobotModelError(f"Pinocchio cannot read URDF {self.urdf_path}: {exc}") from exc
        _check_model(model, self.urdf_path)
        self.T_world_model = pin.SE3(pin.rpy.rpyToMatrix(*spec.rpy_world_model), np.zeros(3))
        _reorient(model, self.T_world_model)
        self.model = model
        self.data = model.createData()
        self._turns_y_up = False  # set when the collision model is built (see turns_y_up)
        self.q_neutral = self._neutral(spec.neutral)
        self.arms: dict[str, Arm] = _Arms(
            self.name,
            {
                side: Arm.build(self.model, arm_spec, self.q_neutral, robot_name=self.name)
                for side, arm_spec in spec.arms.items()
            },
        )
        self.legs: dict[str, Arm] = _Arms(
            self.name,
            {
                side: Arm.build(self.model, leg.chain, self.q_neutral, robot_name=self.name)
                for side, leg in spec.legs.items()
            },
            kind="leg",
        )

    # -- construction ---------------------------------------------------------------------------------
    @classmethod
    def from_spec(cls, spec: RobotSpec, package_dirs: Sequence[Path] | None = None) -> Robot:
        """Build a robot from a :class:`RobotSpec`."""
        return cls(spec, package_dirs)

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        arms: Mapping[str, ArmSpec | Mapping[str, object]],
        *,
        srdf: str | Path | None = None,
        package_dirs: Sequence[str | Path] | None = None,
        base: Base = "free",
        rpy_world_model: tuple[float, float, float] = (0.0, 0.0, 0.0),
        neutral: Mapping[str, float] | None = None,
        name: str | None = None,
        capsules: Sequence[CapsuleSpec] = (),
        margin: float = 0.0,
        turn_y_up: bool | None = None,
        legs: Mapping[str, LegSpec] | None = None,
        torso: Sequence[str] = (),
    ) -> Robot:
        """Build a user's robot from a URDF.

        Args:
            path: URDF file.
            arms: per side, an :class:`ArmSpec` or a mapping with ``joints`` (four names: three shoulder
                rotations then the elbow) and ``wrist_frame``. :func:`kinretarget.propose_arms` proposes one.
            srdf: SRDF whose disabled collision pairs are removed.
            package_dirs: folders for ``package://`` paths (default: example-robot-data's share folder).
            base: ``"free"`` (a free-flyer root joint is added) or ``"fixed"``.
            rpy_world_model: orientation [rad] of the model's root in the kinretarget world (z up, x forward).
            neutral: joint values [rad] of the neutral posture.
            name: the robot's name (default: the URDF's file stem).
            capsules: extra capsule collision geometry.
            margin: collision safety distance [m].
            turn_y_up: turn Collada collision meshes that declare ``<up_axis>Y_UP`` z-up (``True``), keep them
                as the loader reads them (``False``), or decide from the geometry (``None``, see
                :attr:`turns_y_up`).
            legs: per side, a :class:`LegSpec` for whole-body retargeting (:func:`kinretarget.propose_legs`
                proposes them); none: arms only.
            torso: the torso joints (a vertical-axis one takes the shoulders' twist in whole-body use).

        Raises:
            InvalidInputError: ``rpy_world_model`` is not three finite angles.
            RobotModelError: the URDF is missing or malformed, or a joint has its lower limit above its upper
                one or a zero axis.
            RobotSpecError, UnknownNameError, ArmStructureError: the arms do not fit the model.
        """
        rpy = _check_rpy(rpy_world_model, "rpy_world_model")
        arm_specs: dict[str, ArmSpec] = {}
        for side, a in arms.items():
            if isinstance(a, ArmSpec):
                arm_specs[side] = a
            else:
                try:
                    joints = tuple(str(j) for j in a["joints"])  # type: ignore[attr-defined]
                    wrist = str(a["wrist_frame"])
                except (KeyError, TypeError) as exc:
                    raise RobotSpecError(
                        f"arm {side!r}: give an ArmSpec or a mapping with 'joints' (4 names) and 'wrist_frame'"
                    ) from exc
                arm_specs[side] = ArmSpec(side=side, joints=joints, wrist_frame=wrist)  # type: ignore[arg-type]
        p = Path(path).resolve()
        spec = RobotSpec(
            name=name or p.stem,
            description=f"user robot from {p.name}",
            urdf=str(p),
            base=base,
            arms=arm_specs,
            rpy_world_model=rpy,
            neutral=dict(neutral or {}),
            collision=CollisionSpec(
                srdf=str(Path(srdf).resolve()) if srdf else None,
                capsules=tuple(capsules),
                margin=margin,
                turn_y_up=turn_y_up,
            ),
            legs=dict(legs or {}),
            torso=tuple(torso),
        )
        return cls(spec, [Path(d) for d in package_dirs] if package_dirs else None)

    def _neutral(self, values: Mapping[str, float]) -> np.ndarray:
        q = pin.neutral(self.model)
        for joint, value in values.items():
            jid = self.joint_id(joint)
            jmodel = self.model.joints[jid]
            if jmodel.nq != 1:
                raise RobotSpecError(f"robot {self.name!r}: neutral value for {joint!r}, which is not a 1-dof joint")
            lo = self.model.lowerPositionLimit[jmodel.idx_q]
            hi = self.model.upperPositionLimit[jmodel.idx_q]
            if not (math.isfinite(value) and lo <= value <= hi):
                raise RobotSpecError(
                    f"robot {self.name!r}: neutral value {value} for {joint!r} is outside its limits "
                    f"[{lo:.4g}, {hi:.4g}]"
                )
            q[jmodel.idx_q] = value
        return q

    # -- names ----------------------------------------------------------------------------------------
    @cached_property
    def joint_names(self) -> list[str]:
        """Names of the model's joints (without ``universe``), in Pinocchio order."""
        return [str(n) for n in self.model.names[1:]]

    def joint_id(self, name: str) -> int:
        """Pinocchio joint index of ``name``.

        Raises:
            UnknownNameError: the model has no such joint (the message lists them).
        """
        if not self.model.existJointName(name):
            raise UnknownNameError("joint", name, self.joint_names, hint=f"robot {self.name!r}")
        return int(self.model.getJointId(name))

    def velocity_limits(self, joints: Sequence[str]) -> np.ndarray:
        """The URDF velocity limit of each named 1-dof joint ``(n,)`` [rad/s].

        A joint whose URDF gives no usable limit (0, negative or not finite) gets
        :data:`DEFAULT_VELOCITY_LIMIT`, so that every step of a trajectory is bounded.

        Raises:
            UnknownNameError: the model has no such joint.
        """
        model = self.model
        v = np.array([float(model.velocityLimit[model.joints[self.joint_id(n)].idx_v]) for n in joints])
        return np.where(np.isfinite(v) & (v > 0.0), v, DEFAULT_VELOCITY_LIMIT)

    def frame_id(self, name: str) -> int:
        """Pinocchio frame index of ``name``.

        Raises:
            UnknownNameError: the model has no such frame (the message lists them).
        """
        if not self.model.existFrame(name):
            raise UnknownNameError("frame", name, [f.name for f in self.model.frames], hint=f"robot {self.name!r}")
        return int(self.model.getFrameId(name))

    def arm(self, side: str) -> Arm:
        """The arm on ``side``.

        Raises:
            UnknownNameError: the robot has no such arm.
        """
        if side not in self.arms:
            raise UnknownNameError("arm", side, self.arms, hint=f"robot {self.name!r}")
        return self.arms[side]

    def with_limbs(self, limbs: Mapping[str, Arm], label: str) -> Robot:
        """This robot with ``limbs`` in the place of its arms: the view through which the pose selector and
        the self-collision checker, which work on ``robot.arms``, solve and check other four-joint chains
        (the legs: ``robot.with_limbs(robot.legs, "legs")``).

        The view shares the model, its data and the collision model with this robot; its name carries the
        label (``"g1[legs]"``) so that its messages say which chains they mean.

        Raises:
            InvalidInputError: ``limbs`` is empty.
        """
        if not limbs:
            raise InvalidInputError(f"robot {self.name!r}: with_limbs needs at least one limb, got none")
        _ = self.collision_model  # loaded once, shared by the view
        view = copy.copy(self)
        view.name = f"{self.name}[{label}]"
        view.arms = _Arms(view.name, dict(limbs), kind=label.rstrip("s") or "limb")
        return view

    # -- geometry -------------------------------------------------------------------------------------
    @cached_property
    def collision_model(self) -> pin.GeometryModel:
        """Pinocchio collision model, re-oriented like the model, with the spec's capsules added.

        Collada meshes that declare ``<up_axis>Y_UP`` are turned z-up where :attr:`turns_y_up` says so (the
        mesh loader ignores the declaration). Built on first use (meshes take time to load). Pair filtering
        is the collision checker's job.
        """
        geom = self._load_geometry(pin.GeometryType.COLLISION)
        if self._decide_y_up(geom):
            turn_y_up(geom)
        for capsule in self.spec.collision.capsules:
            geom.addGeometryObject(self._capsule(capsule))
        return geom

    @property
    def turns_y_up(self) -> bool:
        """Whether the collision model's Collada meshes that declare ``<up_axis>Y_UP`` are turned z-up.

        ``spec.collision.turn_y_up`` where the spec sets it; else measured (:func:`y_up_votes`): turned
        unless more of those meshes agree with the robot's visual geometry or joints as they are than
        turned (iCub: turned; TIAGo: kept, its meshes declare y-up but are z-up). ``False`` where no
        collision mesh declares y-up. Loads the collision model if it is not yet.
        """
        self.collision_model  # noqa: B018 - decides on first use
        return self._turns_y_up

    @cached_property
    def y_up_votes(self) -> list[YUpVote]:
        """The measured votes behind :attr:`turns_y_up` (empty where no collision mesh declares y-up; loads
        the visual geometry)."""
        geom = self._load_geometry(pin.GeometryType.COLLISION)
        if not any(is_y_up(g) for g in geom.geometryObjects):
            return []
        return y_up_votes(self.model, geom, self._load_geometry(pin.GeometryType.VISUAL))

    def _load_geometry(self, kind: pin.GeometryType) -> pin.GeometryModel:
        """The URDF's collision or visual geometry, re-oriented like the model, meshes as the loader reads them."""
        try:
            geom = pin.buildGeomFromUrdf(
                self.model, str(self.urdf_path), kind, package_dirs=[str(d) for d in self.package_dirs]
            )
        except (RuntimeError, ValueError) as exc:
            what = "collision" if kind == pin.GeometryType.COLLISION else "visual"
            raise RobotModelError(f"cannot load the {what} geometry of {self.urdf_path}: {exc}") from exc
        _reorient_geometry(geom, self.T_world_model)
        return geom

    def _decide_y_up(self, geom: pin.GeometryModel) -> bool:
        """Whether to turn ``geom``'s y-up Collada meshes (sets :attr:`turns_y_up`)."""
        flag = self.spec.collision.turn_y_up
        if not any(is_y_up(g) for g in geom.geometryObjects):
            self._turns_y_up = False
        elif flag is not None:
            self._turns_y_up = bool(flag)
        else:
            key = (
                str(self.urdf_path),
                self.urdf_path.stat().st_mtime_ns,
                tuple(map(str, self.package_dirs)),
                self.spec.base,
                tuple(float(v) for v in self.spec.rpy_world_model),
            )
            if key not in _Y_UP_DECISIONS:
                votes = [v.vote for v in self.y_up_votes]
                _Y_UP_DECISIONS[key] = votes.count("keep") <= votes.count("turn")  # a tie honours the file
            self._turns_y_up = _Y_UP_DECISIONS[key]
        return self._turns_y_up

    def _capsule(self, c: CapsuleSpec) -> pin.GeometryObject:
        """A capsule on ``c.link`` whose axis runs to frame ``c.to`` at the neutral posture."""
        import coal

        link_id = self.frame_id(c.link)
        to_id = self.frame_id(c.to)
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, self.q_neutral)
        frame = self.model.frames[link_id]
        T_world_joint = data.oMi[frame.parentJoint]
        p_joint_start = (T_world_joint.inverse() * data.oMf[link_id]).translation
        p_joint_end = T_world_joint.inverse().act(data.oMf[to_id].translation)
        axis = p_joint_end - p_joint_start
        length = float(np.linalg.norm(axis))
        R = np.eye(3)
        if length > 1e-9:
            z = axis / length
            R = rotation_onto_z(z)  # any rotation will do: the capsule is symmetric about its axis
        placement = pin.SE3(R, 0.5 * (p_joint_start + p_joint_end))
        return pin.GeometryObject(
            f"{c.link}_capsule", frame.parentJoint, link_id, placement, coal.Capsule(c.radius, length)
        )

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, nq={self.model.nq}, arms={list(self.arms)})"
