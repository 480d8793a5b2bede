"""Robot specs: the metadata kinretarget needs beside a URDF, as frozen dataclasses.

One TOML file per bundled robot lives in ``robots/``. A spec names each arm's joints (three shoulder
rotations, then the elbow) and its wrist frame, the base type, the neutral posture, the rotation that
brings the model into the kinretarget world convention (z up, x forward, y left) and collision settings.
Specs are checked against their Pinocchio model when the robot is built (:mod:`kinretarget.robots`).
"""

from __future__ import annotations

import importlib.metadata
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any, cast

from kinretarget.errors import RobotModelError, RobotSpecError, UnknownNameError
from kinretarget.options import BASES, SIDES, Base, Side

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

ERD_PREFIX = "example-robot-data:"


@cache
def example_robot_data_share() -> Path:
    """The ``share`` folder of example-robot-data's wheel, used as Pinocchio's package dir."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:  # pragma: no cover - a dependency
        raise RobotModelError(
            "example-robot-data is not installed; install it with `pip install example-robot-data`"
        ) from exc
    return Path(str(dist.locate_file("cmeel.prefix/share")))


def shipped_dir(name: str) -> Path:
    """A data folder the library ships (``robots``, ``grids``, ``recognition``).

    In a wheel the folders live in ``kinretarget/_shipped``; in a source tree or an editable install
    they are the top-level folders beside the package.
    """
    package = Path(__file__).resolve().parent
    for candidate in (package / "_shipped" / name, package.parent / name):
        if candidate.is_dir():
            return candidate
    raise RobotModelError(f"the shipped data folder {name!r} is missing next to {package}; reinstall kinretarget")


@dataclass(frozen=True)
class ArmSpec:
    """One arm: three shoulder rotations and the elbow, in chain order, plus the wrist frame.

    Attributes:
        side: ``"left"`` or ``"right"``.
        joints: four revolute joint names; the first three axes should meet at the shoulder centre
            (the third may be an upper-arm roll placed down the arm, as on HOAP or Romeo).
        wrist_frame: the frame whose origin the IK places [any Pinocchio frame after the elbow].
    """

    side: Side
    joints: tuple[str, str, str, str]
    wrist_frame: str

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise RobotSpecError(f"arm side {self.side!r} is not one of {SIDES}")
        if len(self.joints) != 4 or len(set(self.joints)) != 4:
            raise RobotSpecError(
                f"the {self.side} arm needs four distinct joints (three shoulder rotations, then the elbow); "
                f"got {list(self.joints)}"
            )


@dataclass(frozen=True)
class LegSpec:
    """One leg: three hip rotations and the knee, in chain order, the ankle point, and the foot.

    A leg has the structure of an arm (a three-axis hip is a shoulder, the knee an elbow): the IK places
    the ankle on the knee circle, with the same machinery (:meth:`chain`).

    Attributes:
        side: ``"left"`` or ``"right"``.
        joints: four revolute joint names: three hip rotations, then the knee.
        ankle_frame: the frame whose origin the IK places (the ankle centre) [a frame after the knee].
        ankle_joints: the foot's joints after the knee (usually ankle pitch then roll), in chain order.
        foot_frame: the link that carries the sole (the last link of the ankle).
    """

    side: Side
    joints: tuple[str, str, str, str]
    ankle_frame: str
    ankle_joints: tuple[str, ...]
    foot_frame: str

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise RobotSpecError(f"leg side {self.side!r} is not one of {SIDES}")
        if len(self.joints) != 4 or len(set(self.joints)) != 4:
            raise RobotSpecError(
                f"the {self.side} leg needs four distinct joints (three hip rotations, then the knee); "
                f"got {list(self.joints)}"
            )
        if set(self.ankle_joints) & set(self.joints) or len(set(self.ankle_joints)) != len(self.ankle_joints):
            raise RobotSpecError(
                f"the {self.side} leg's ankle joints {list(self.ankle_joints)} must be distinct and not among its "
                f"hip and knee joints {list(self.joints)}"
            )

    @property
    def chain(self) -> ArmSpec:
        """The hip-knee chain as an arm's spec: the ankle is its wrist."""
        return ArmSpec(side=self.side, joints=self.joints, wrist_frame=self.ankle_frame)


@dataclass(frozen=True)
class CapsuleSpec:
    """A capsule of collision geometry for a model that has none (the ``human`` demonstrator).

    The capsule's axis runs from the origin of ``link`` to the origin of frame ``to`` at the neutral
    posture, so it is sized from the model's own links.

    Attributes:
        link: the link (Pinocchio body frame) the capsule is attached to.
        to: a frame whose origin ends the capsule's axis [m].
        radius: capsule radius [m].
    """

    link: str
    to: str
    radius: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius) and self.radius > 0.0):
            raise RobotSpecError(
                f"capsule on {self.link!r}: radius must be a positive number of metres, got {self.radius}"
            )


@dataclass(frozen=True)
class CollisionSpec:
    """Collision settings of a robot.

    Attributes:
        srdf: SRDF file whose ``disable_collisions`` pairs are removed, or ``None``.
        capsules: capsules to add to the collision model (for models without collision geometry).
        margin: safety distance used by collision checks [m].
        near_share: a pair closer than ``margin`` at the neutral posture (but not touching) keeps this share
            of its neutral distance as its own margin, in (0, 1) (default 0.5).
        turn_y_up: whether Collada collision meshes that declare ``<up_axis>Y_UP`` are turned z-up
            (+90 deg about x): ``True`` (iCub's meshes are y-up), ``False`` (TIAGo's declare y-up but are
            z-up already), ``None`` (default) to decide from the geometry (see
            :attr:`kinretarget.Robot.turns_y_up`).
    """

    srdf: str | None = None
    capsules: tuple[CapsuleSpec, ...] = ()
    margin: float = 0.0
    near_share: float = 0.5
    turn_y_up: bool | None = None


@dataclass(frozen=True)
class RobotSpec:
    """Everything kinretarget knows about a robot beside its URDF.

    Attributes:
        name: registry name.
        description: one line for tables.
        urdf: URDF path; ``example-robot-data:...`` is relative to example-robot-data's robots folder,
            a relative path is relative to the spec file.
        base: ``"fixed"`` or ``"free"`` (a free-flyer root joint is added).
        rpy_world_model: roll, pitch, yaw [rad] of the model's root frame in the kinretarget world
            (z up, x forward, y left); e.g. ``(pi/2, 0, 0)`` for a y-up model.
        neutral: joint values [rad] of the neutral posture; joints not named are at Pinocchio's neutral.
        arms: the arm specs, by side.
        collision: collision settings.
        legs: the leg specs, by side (none: an upper-body robot, retargeted arms only).
        torso: the torso joints (yaw, pitch, roll ones in chain order), empty if none.
        head: the head joints, in chain order, empty if none.
        source: the spec file, for messages.
    """

    name: str
    description: str
    urdf: str
    base: Base
    arms: Mapping[str, ArmSpec]
    rpy_world_model: tuple[float, float, float] = (0.0, 0.0, 0.0)
    neutral: Mapping[str, float] = field(default_factory=dict)
    collision: CollisionSpec = CollisionSpec()
    source: str = ""
    legs: Mapping[str, LegSpec] = field(default_factory=dict)
    torso: tuple[str, ...] = ()
    head: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for side, leg in self.legs.items():
            if side != leg.side:
                raise RobotSpecError(f"robot {self.name!r}: leg keyed {side!r} says it is {leg.side!r}")
        if self.base not in BASES:
            raise RobotSpecError(f"robot {self.name!r}: base must be one of {BASES}, got {self.base!r}")
        if not self.arms:
            raise RobotSpecError(f"robot {self.name!r}: the spec names no arm")
        for side, arm in self.arms.items():
            if side != arm.side:
                raise RobotSpecError(f"robot {self.name!r}: arm keyed {side!r} says it is {arm.side!r}")
        try:
            finite = len(self.rpy_world_model) == 3 and all(math.isfinite(float(v)) for v in self.rpy_world_model)
        except (TypeError, ValueError):
            finite = False
        if not finite:
            raise RobotSpecError(
                f"robot {self.name!r}: rpy_world_model must be three finite angles [rad], got {self.rpy_world_model!r}"
            )

    def resolve(self, path: str) -> Path:
        """Turn a spec path (``example-robot-data:...`` or relative to the spec file) into a real path."""
        if path.startswith(ERD_PREFIX):
            return example_robot_data_share() / "example-robot-data" / "robots" / path[len(ERD_PREFIX) :]
        p = Path(path)
        if not p.is_absolute() and self.source:
            p = Path(self.source).parent / p
        return p


def _require(table: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in table:
        raise RobotSpecError(f"{where}: missing required key {key!r}")
    return table[key]


def _optional_bool(value: Any, where: str) -> bool | None:
    if value is None or isinstance(value, bool):
        return value
    raise RobotSpecError(f"{where} must be true or false (or left out to decide from the meshes), got {value!r}")


def _share(value: Any, where: str) -> float:
    if isinstance(value, (int, float)) and not isinstance(value, bool) and 0.0 < float(value) < 1.0:
        return float(value)
    raise RobotSpecError(f"{where} must be a share of the neutral distance between 0 and 1 (e.g. 0.5), got {value!r}")


def parse_spec(table: Mapping[str, Any], source: str = "") -> RobotSpec:
    """Build a :class:`RobotSpec` from a parsed TOML table.

    Raises:
        RobotSpecError: a key is missing or has the wrong type.
    """
    where = source or "robot spec"
    try:
        arms_table = _require(table, "arms", where)
        arms = {
            side: ArmSpec(
                side=cast(Side, side),  # checked by ArmSpec, which raises a RobotSpecError
                joints=tuple(_require(a, "joints", f"{where} [arms.{side}]")),
                wrist_frame=str(_require(a, "wrist_frame", f"{where} [arms.{side}]")),
            )
            for side, a in arms_table.items()
        }
        legs = {
            side: LegSpec(
                side=cast(Side, side),  # checked by LegSpec
                joints=tuple(_require(leg, "joints", f"{where} [legs.{side}]")),
                ankle_frame=str(_require(leg, "ankle_frame", f"{where} [legs.{side}]")),
                ankle_joints=tuple(str(j) for j in leg.get("ankle_joints", ())),
                foot_frame=str(_require(leg, "foot_frame", f"{where} [legs.{side}]")),
            )
            for side, leg in table.get("legs", {}).items()
        }
        col = table.get("collision", {})
        collision = CollisionSpec(
            srdf=col.get("srdf"),
            capsules=tuple(
                CapsuleSpec(link=str(c["link"]), to=str(c["to"]), radius=float(c["radius"]))
                for c in col.get("capsules", ())
            ),
            margin=float(col.get("margin", 0.0)),
            near_share=_share(col.get("near_share", 0.5), f"{where} [collision] near_share"),
            turn_y_up=_optional_bool(col.get("turn_y_up"), f"{where} [collision] turn_y_up"),
        )
        rpy = tuple(float(v) for v in table.get("rpy_world_model", (0.0, 0.0, 0.0)))
        if len(rpy) != 3:
            raise RobotSpecError(f"{where}: rpy_world_model needs three angles [rad], got {list(rpy)}")
        return RobotSpec(
            name=str(_require(table, "name", where)),
            description=str(table.get("description", "")),
            urdf=str(_require(table, "urdf", where)),
            base=cast(Base, str(_require(table, "base", where))),  # checked by __post_init__
            arms=arms,
            rpy_world_model=rpy,
            neutral={str(k): float(v) for k, v in table.get("neutral", {}).items()},
            collision=collision,
            source=source,
            legs=legs,
            torso=tuple(str(j) for j in table.get("torso", ())),
            head=tuple(str(j) for j in table.get("head", ())),
        )
    except (TypeError, ValueError, KeyError) as exc:
        if isinstance(exc, RobotSpecError):
            raise
        raise RobotSpecError(f"{where}: malformed spec ({exc})") from exc


def load_spec_file(path: Path) -> RobotSpec:
    """Read and parse one spec TOML file."""
    try:
        with open(path, "rb") as f:
            table = tomllib.load(f)
    except FileNotFoundError as exc:
        raise RobotModelError(f"robot spec file {path} does not exist") from exc
    except tomllib.TOMLDecodeError as exc:
        raise RobotSpecError(f"robot spec file {path} is not valid TOML: {exc}") from exc
    return parse_spec(table, source=str(path))


@cache
def bundled_specs() -> dict[str, RobotSpec]:
    """All specs shipped in ``robots/``, by name, sorted."""
    specs = {}
    for path in sorted(shipped_dir("robots").glob("*.toml")):
        spec = load_spec_file(path)
        if spec.name != path.stem:
            raise RobotSpecError(f"{path}: spec name {spec.name!r} must match the file name {path.stem!r}")
        specs[spec.name] = spec
    return dict(sorted(specs.items()))


def get_spec(name: str) -> RobotSpec:
    """The bundled spec called ``name``.

    Raises:
        UnknownNameError: no bundled robot has that name (the message lists them).
    """
    specs = bundled_specs()
    if name not in specs:
        raise UnknownNameError("robot", name, specs, hint="Use Robot.from_urdf(...) for a robot of your own")
    return specs[name]
