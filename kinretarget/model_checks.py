"""The checks a URDF and its Pinocchio model pass before a :class:`~kinretarget.robots.Robot` is built."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from kinretarget.errors import InvalidInputError, RobotModelError

__all__ = ["check_model", "check_rpy", "check_urdf"]


def check_urdf(path: Path) -> None:
    """Fail early and clearly on a URDF that is missing or not well-formed XML."""
    if not path.is_file():
        raise RobotModelError(f"URDF file {path} does not exist")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise RobotModelError(f"URDF file {path} is not well-formed XML: {exc}") from exc
    if root.tag != "robot":
        raise RobotModelError(f"URDF file {path} has root element <{root.tag}>, expected <robot>")


_UNALIGNED = {"JointModelRevoluteUnaligned", "JointModelRevoluteUnboundedUnaligned", "JointModelPrismaticUnaligned"}


def check_model(model: pin.Model, path: Path) -> None:
    """Refuse joints the URDF parser lets through but no kinematics can use.

    Raises:
        RobotModelError: a joint whose lower position limit is above its upper one, or whose axis is zero
            (the message names the joint and its values).
    """
    for jid in range(1, model.njoints):
        name = str(model.names[jid])
        joint = model.joints[jid]
        lo = model.lowerPositionLimit[joint.idx_q : joint.idx_q + joint.nq]
        hi = model.upperPositionLimit[joint.idx_q : joint.idx_q + joint.nq]
        for a, b in zip(lo.tolist(), hi.tolist(), strict=True):
            if a > b:
                raise RobotModelError(
                    f"URDF {path}: joint {name!r} has lower limit {a:g} above its upper limit {b:g}; "
                    "swap them in its <limit> element"
                )
        if joint.shortname() in _UNALIGNED:
            axis = np.asarray(joint.extract().axis, dtype=float)
            if not float(np.linalg.norm(axis)) > 1e-12:
                raise RobotModelError(
                    f"URDF {path}: joint {name!r} has a zero axis ({' '.join(f'{v:g}' for v in axis)}); give its "
                    '<axis xyz="..."/> a non-zero direction'
                )


def check_rpy(rpy: Any, where: str) -> tuple[float, float, float]:
    """``rpy`` as three finite angles [rad].

    Raises:
        InvalidInputError: not three finite numbers (``where`` names the argument in the message).
    """
    message = f"{where} must be three finite angles (roll, pitch, yaw) [rad], got {rpy!r}"
    if isinstance(rpy, (str, bytes)):
        raise InvalidInputError(message)
    try:
        values = tuple(float(v) for v in rpy)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(message) from exc
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise InvalidInputError(message)
    return values[0], values[1], values[2]
