"""kinretarget: human demonstrations to humanoid-robot motion.

The foundation: robots from Pinocchio models (:func:`load_robot`, :meth:`Robot.from_urdf`), each arm
described once (:class:`Arm`), and the analytic elbow-circle IK of seed 003 (:meth:`Arm.solve`).

The names below are loaded when first used, so that importing a light module (``kinretarget.errors``,
``kinretarget.io``) does not load Pinocchio and numba; ``kr.<submodule>`` imports that submodule.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from kinretarget.arms import Arm
    from kinretarget.errors import KinRetargetError
    from kinretarget.ik.solution import ArmSolution
    from kinretarget.leg_proposal import LegProposal, propose_legs
    from kinretarget.proposal import ArmProposal, propose_arms
    from kinretarget.robots import Robot, list_robots, load_robot
    from kinretarget.specs import ArmSpec, RobotSpec
    from kinretarget.status import Status

__all__ = [
    "Arm",
    "ArmProposal",
    "ArmSolution",
    "ArmSpec",
    "KinRetargetError",
    "LegProposal",
    "Robot",
    "RobotSpec",
    "Status",
    "list_robots",
    "load_robot",
    "propose_arms",
    "propose_legs",
]
__version__ = "0.1.0"

# the module each public name lives in
_HOMES = {
    "Arm": "kinretarget.arms",
    "ArmProposal": "kinretarget.proposal",
    "ArmSolution": "kinretarget.ik.solution",
    "ArmSpec": "kinretarget.specs",
    "KinRetargetError": "kinretarget.errors",
    "LegProposal": "kinretarget.leg_proposal",
    "Robot": "kinretarget.robots",
    "RobotSpec": "kinretarget.specs",
    "Status": "kinretarget.status",
    "list_robots": "kinretarget.robots",
    "load_robot": "kinretarget.robots",
    "propose_arms": "kinretarget.proposal",
    "propose_legs": "kinretarget.leg_proposal",
}


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is not None:
        value = getattr(importlib.import_module(home), name)
        globals()[name] = value  # looked up once
        return value
    try:
        return importlib.import_module(f"{__name__}.{name}")
    except ModuleNotFoundError as exc:
        if exc.name != f"{__name__}.{name}":
            raise
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
