"""From valid frames to a motion a robot can execute: the steps after retargeting, in order.

:meth:`kinretarget.retarget.Retargeter.retarget` returns valid frames, planned with lookahead where frame
by frame selection would jump. :func:`make_executable` then

0. replaces the arm poses that gravity alone would push past ``hold_fraction`` of an effort limit by
   holdable ones (:func:`kinretarget.holding.hold_against_gravity`; no timing can make such a pose
   holdable);
1. bridges each jump left by a smooth move from rest to rest (:func:`kinretarget.bridges.bridge_jumps`);
2. keeps the arm joints a margin inside their position limits (:func:`kinretarget.off_limits.keep_off_limits`);
3. replaces every straight move between frames that grazes the body by a collision-free detour
   (:func:`kinretarget.transitions.repair_transitions`);
4. slows the steps that are too fast or too forceful for a joint (:func:`kinretarget.timing.retime`);
5. splits every move whose played curve (not its straight segment) grazes the body, and retimes again
   (:func:`kinretarget.played_moves.free_played_moves`).

``kinretarget retarget`` runs exactly this; each step is also a function of its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from kinretarget.bridges import JumpBridges, bridge_jumps
from kinretarget.errors import InvalidInputError
from kinretarget.holding import Holding, hold_against_gravity
from kinretarget.off_limits import OffLimits, keep_off_limits
from kinretarget.played_moves import PlayedMoves, free_played_moves
from kinretarget.timing import DEFAULT_EFFORT_FRACTION, Retimer, Retiming
from kinretarget.transitions import TransitionRepair, repair_transitions

if TYPE_CHECKING:
    from kinretarget.collision import SelfCollision
    from kinretarget.robots import Robot
    from kinretarget.trajectory import JointTrajectory

__all__ = ["Executable", "make_executable"]


@dataclass(frozen=True)
class Executable:
    """What :func:`make_executable` did, step by step (``retiming`` is None when the time was kept,
    ``holding`` when ``hold_fraction`` was None; ``retiming`` covers the retiming after ``played`` too)."""

    holding: Holding | None
    bridges: JumpBridges
    off_limits: OffLimits
    moves: TransitionRepair
    retiming: Retiming | None
    played: PlayedMoves


def make_executable(
    trajectory: JointTrajectory,
    robot: Robot,
    checker: SelfCollision | None = None,
    *,
    margin: float = 0.03,
    effort_fraction: float = DEFAULT_EFFORT_FRACTION,
    bridge_fraction: float = 0.5,
    hold_fraction: float | None = 0.8,
    keep_time: bool = False,
) -> tuple[JointTrajectory, Executable]:
    """Hold against gravity, bridge the jumps left, keep off the limits, repair the moves and retime (see the
    module docstring).

    Args:
        trajectory: a retargeted trajectory of ``robot``.
        robot: its robot.
        checker: the collision checker (default: ``SelfCollision.build(robot)``, the pose selector's).
        margin: distance kept from the arm joints' position limits [rad].
        effort_fraction: share of the effort limits the motion may need, in (0, 1].
        bridge_fraction: peak speed of a bridged jump as a share of the velocity limits, in (0, 1]. Half by
            default: at the full limits (the retiming then slows a bridge that is too forceful) hoap's
            motions are 26 % shorter, but 2 more clips of 194 fail in PyBullet on hoap and on G1
            (``benchmarks/bench_executable.py``, ``benchmarks/bench_continuity.py``).
        hold_fraction: share of the effort limits gravity alone may take in an arm's chain, in (0, 1]
            (None: poses are not checked against gravity).
        keep_time: keep the time stamps (no retiming; bridges and detours still add their own time).

    Raises:
        InvalidInputError: a trajectory of another robot, or a setting out of range.
    """
    from kinretarget.collision import SelfCollision

    for label, value in (
        ("margin", margin),
        ("effort_fraction", effort_fraction),
        ("bridge_fraction", bridge_fraction),
        *([("hold_fraction", hold_fraction)] if hold_fraction is not None else []),
    ):
        if not (isinstance(value, int | float) and math.isfinite(value)):
            raise InvalidInputError(f"{label} must be a finite number, got {value!r}")
        if label != "margin" and not 0.0 < value <= 1.0:
            raise InvalidInputError(f"{label} must be in (0, 1], got {value!r}")
    checker = SelfCollision.build(robot) if checker is None else checker
    holding = None
    if hold_fraction is not None:
        trajectory, holding = hold_against_gravity(trajectory, robot, checker, fraction=hold_fraction)
    trajectory, bridges = bridge_jumps(
        trajectory, robot, checker, fraction=bridge_fraction, hold_fraction=hold_fraction
    )
    trajectory, off = keep_off_limits(trajectory, robot, checker, margin=margin)
    trajectory, moves = repair_transitions(trajectory, robot, checker)
    timed = Retimer(robot, effort_fraction)
    if not keep_time:
        trajectory = timed(trajectory)
    trajectory, played = free_played_moves(trajectory, robot, checker, retimer=None if keep_time else timed)
    return trajectory, Executable(holding, bridges, off, moves, timed.report, played)
