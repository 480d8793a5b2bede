"""The one exception tree of kinretarget.

Every failure a user can cause raises a subclass of :class:`KinRetargetError`. Messages say what was
wrong and how to fix it: the valid names, or the offending value and the accepted range.
"""

from __future__ import annotations

from collections.abc import Iterable


class KinRetargetError(Exception):
    """Base class of every error kinretarget raises on purpose."""


class UnknownNameError(KinRetargetError, KeyError):
    """A robot, arm, joint or frame name that does not exist. The message lists the valid names."""

    def __init__(self, kind: str, name: str, valid: Iterable[str], hint: str = "") -> None:
        self.kind = kind
        self.name = name
        self.valid = sorted(valid)
        shown = ", ".join(repr(v) for v in self.valid[:60])
        more = f" (and {len(self.valid) - 60} more)" if len(self.valid) > 60 else ""
        message = f"unknown {kind} {name!r}; valid {kind}s: {shown}{more}"
        if hint:
            message += f". {hint}"
        super().__init__(message)

    def __str__(self) -> str:  # KeyError would otherwise quote the whole message
        return str(self.args[0])


class InvalidInputError(KinRetargetError, ValueError):
    """An argument of the wrong shape, type or value (NaN, infinite, out of range)."""


class RobotModelError(KinRetargetError):
    """A robot description (URDF, SRDF, mesh, spec file) that is missing or cannot be read."""


class RobotSpecError(KinRetargetError):
    """A robot spec that does not fit its model (a joint the model lacks, a wrong joint type)."""


class ArmStructureError(RobotSpecError):
    """An arm whose joints cannot form a shoulder + elbow chain for the elbow-circle IK."""


class FileWriteError(KinRetargetError):
    """An output file that cannot be written (missing folder, no permission, full disk)."""


class MotionFileError(KinRetargetError):
    """A motion file (BVH, C3D, arrays) that is missing or malformed."""
