"""Status flags, the ground floor every layer reads them from.

Two flag sets, each an :class:`enum.IntFlag` whose bit values are part of the file formats (they are
written into trajectory files and reports), so a value never changes meaning:

- :class:`Status`: per IK sample (``ArmSolution.status``, ``uint8``).
- :class:`PoseStatus`: per frame and arm of a retargeted motion (``TrackResult.status``,
  ``JointTrajectory.status``, ``int32``). ``DETOUR``, ``PLANNED`` and ``GRAVITY`` are set by the motion
  layers above the pose selector (transitions, continuity, holding); they share the one set so that one
  column per arm says everything about a frame.

``OK`` (0) means no flag applies in both.
"""

from __future__ import annotations

import enum

__all__ = ["POSE_STATUS_BITS", "PoseStatus", "Status", "flag_names"]


class Status(enum.IntFlag):
    """Per-sample status flags of an IK solution; ``OK`` (0) means none applies."""

    OK = 0
    CLAMPED = 1  #: the target was out of reach and was moved onto the reachable shell
    OUTSIDE_LIMITS = 2  #: some joint value is outside its limits (even after 2 pi shifts)
    NOT_CONVERGED = 4  #: numeric refinement did not reach the tolerance
    SWIVEL_MOVED = 8  #: (offset shoulders) the requested swivel could not be held; ``swivel`` is the one reached


class PoseStatus(enum.IntFlag):
    """Per frame and arm; ``OK`` (0) means the IK pose (or its lowered neighbour) was valid."""

    OK = 0
    ALTERNATIVE = 1  #: the IK pose was invalid; an alternative swivel was used (see ``offset``)
    HELD = 2  #: no alternative was valid: the arm holds its last valid pose
    CLAMPED = 4  #: the target was out of reach and was moved onto the reachable shell
    LOWERED = 8  #: the pose was valid and the elbow moved to the lower neighbouring swivel
    JUMPED = 16  #: the swivel had to change by more than ``max_swivel_step`` since the previous frame
    DETOUR = 32  #: an inserted frame: a detour (:mod:`kinretarget.transitions`), a bridged jump or a split move
    PLANNED = 64  #: the pose comes from the lookahead plan of :mod:`kinretarget.continuity`, not frame by frame
    GRAVITY = 128  #: the pose could not be held against gravity within the effort limits: :mod:`kinretarget.holding`


#: Every :class:`PoseStatus` bit or-ed together: a stored value outside it is not a pose status.
POSE_STATUS_BITS = sum(int(f) for f in PoseStatus)


def flag_names(flags: type[enum.IntFlag], value: int) -> list[str]:
    """The names of the flags set in ``value`` (``["OK"]`` when none is)."""
    return [str(f.name) for f in flags if f and value & f] or ["OK"]
