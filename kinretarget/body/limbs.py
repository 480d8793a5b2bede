"""The legs as limbs of the arms' machinery, and self-collision of the whole body.

The pose selector and the self-collision checker work on a robot's ``arms``; seen through
:meth:`~kinretarget.robots.Robot.with_limbs` they work on the legs (:func:`legs_view`) or on all four
limbs (:func:`whole_body_collision`: leg-leg, leg-arm, leg-torso and arm-torso pairs, one rule and one
checker class for two arms or four limbs).

The legs' chains are measured in a frame turned from the world (:data:`R_CHAIN_WORLD`): the IK's swivel
zero is the direction nearest ``-z`` on the elbow circle, which is undefined for a limb that points
straight down, as a standing leg does; in the turned frame a standing leg points along ``-x`` and
swivel zero is the knee pointing forward. Joint angles do not depend on the frame, so the chains' poses
are checked on the robot's own model.

:func:`track_batched` is the selector's tracking with a batched first pass: each limb's poses as the
selector would choose them where the poses it tries first are free (the IK batched for spherical limbs,
the swivel cap applied), checked for collision in one batch per limb; the selector's own per-frame
selection runs only where one of those poses is invalid, and until the limb is back on them.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, NamedTuple, cast

import numpy as np
import pinocchio as pin

from kinretarget.arms import Arm
from kinretarget.collision import SelfCollision
from kinretarget.errors import InvalidInputError
from kinretarget.ik.fast import solve_batch, solve_single
from kinretarget.poses import PoseSelector, TrackResult
from kinretarget.robots import Robot
from kinretarget.shapes import Shapes
from kinretarget.status import PoseStatus, Status

if TYPE_CHECKING:
    from kinretarget.options import Side

__all__ = ["R_CHAIN_WORLD", "body_limbs", "leg_chains", "legs_view", "track_batched", "whole_body_collision"]

_UNUSABLE = int(Status.OUTSIDE_LIMITS | Status.NOT_CONVERGED)  # the selector's: outside the limits, not refined
_MOVED, _CLAMPED, _OUTSIDE = int(Status.SWIVEL_MOVED), int(Status.CLAMPED), int(Status.OUTSIDE_LIMITS)
_F_CLAMPED = int(PoseStatus.CLAMPED)
_SYNC = 1e-9  # [rad] a limb chosen frame by frame whose pose is this near the batch's rejoins it

#: The legs' chain frame from the world: +90 deg about y (world forward -> chain -z, down -> chain -x).
R_CHAIN_WORLD = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


def body_limbs(robot: Robot) -> dict[str, Arm]:
    """The robot's four-joint chains by name: ``left_arm``, ``right_arm``, ``left_leg``, ``right_leg``.

    Raises:
        InvalidInputError: the robot has no legs (its spec names none).
    """
    if not robot.legs:
        raise InvalidInputError(
            f"robot {robot.name!r} has no legs in its spec, so it has no whole body to retarget or check; add "
            "[legs.left] and [legs.right] (joints, ankle_frame, ankle_joints, foot_frame) to its spec, or "
            "retarget its arms only"
        )
    limbs = {f"{side}_arm": arm for side, arm in robot.arms.items()}
    limbs.update({f"{side}_leg": leg for side, leg in robot.legs.items()})
    return limbs


def leg_chains(robot: Robot) -> dict[str, Arm]:
    """The legs measured in the chain frame (:data:`R_CHAIN_WORLD`): targets go in as ``R_CHAIN_WORLD @ p``.

    Raises:
        InvalidInputError: the robot has no legs.
    """
    body_limbs(robot)  # the check and its message
    model = copy.deepcopy(robot.model)
    T = pin.SE3(R_CHAIN_WORLD, np.zeros(3))
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = T * model.jointPlacements[j]
    return {
        side: Arm.build(model, leg.chain, robot.q_neutral, robot_name=robot.name)
        for side, leg in robot.spec.legs.items()
    }


def _without_arms(robot: Robot) -> pin.GeometryModel:
    """The robot's collision model without the geometry its arms carry."""
    model = robot.model
    moved: set[int] = set()
    for arm in robot.arms.values():
        first = arm.joint_ids[0]
        moved |= {j for j in range(model.njoints) if first in list(model.supports[j])}
    out = pin.GeometryModel()
    for obj in robot.collision_model.geometryObjects:
        if obj.parentJoint not in moved:
            out.addGeometryObject(obj)
    return out


def legs_view(robot: Robot) -> Robot:
    """The robot with its legs (:func:`leg_chains`, chain frame) as the limbs the pose selector solves
    (keys ``left``, ``right``), and without its arms' geometry: the legs are checked against each other
    and the trunk; the arms, retargeted after them, are checked against the legs' final poses (with the
    arms' margin).

    Raises:
        InvalidInputError: the robot has no legs.
    """
    view = robot.with_limbs(leg_chains(robot), "legs")
    view.__dict__["collision_model"] = _without_arms(robot)  # the view's own cached property
    return view


def whole_body_collision(robot: Robot, shapes: Shapes = Shapes.CONVEX, margin: float | None = None) -> SelfCollision:
    """A self-collision checker of every pair a limb moves (all four limbs), e.g. ``Shapes.MESH`` and
    ``margin=0`` for the exact check the guarantees are measured against.

    Raises:
        InvalidInputError: the robot has no legs.
    """
    return SelfCollision.build(robot.with_limbs(body_limbs(robot), "body"), shapes, margin)


class _Expected(NamedTuple):
    """One limb's pose per frame as the selector would choose it if every pose it tries first were free
    (each frame's previous pose the one before it), :func:`_expected`: all ``(T, ...)``."""

    q: np.ndarray
    """The pose ``(T, 4)`` [rad]: the first IK pose, or the capped one where the swivel step is too large."""
    psi: np.ndarray
    """Its swivel [rad]."""
    psi_first: np.ndarray
    """The first IK pose's swivel [rad] (the cap is decided on it)."""
    flags: np.ndarray
    """The :class:`PoseStatus` flags the frame gets if the pose is taken (``CLAMPED`` of the first pose)."""
    usable: np.ndarray
    """The pose is inside the limits (and refined): only its collision is left to check."""
    capped: np.ndarray
    """The swivel step was over the cap."""


class _First(NamedTuple):
    """A limb's first IK poses of every frame from batched solves, each from its predecessor's pose: joint
    values ``(T, 4)`` [rad], wrists ``(T, 3)`` [m], swivels ``(T,)`` [rad], status flags ``(T,)``, and how far
    [rad] a previous pose may be from its predecessor's for a frame's pose to be the selector's."""

    q: np.ndarray
    wrist: np.ndarray
    psi: np.ndarray
    status: np.ndarray
    tolerance: float


def _batched_first(arm: Arm, P: np.ndarray, wanted: np.ndarray, q0: np.ndarray) -> _First | None:
    """The first IK poses of targets ``P (T, 3)`` [m] at the ``wanted (T,)`` swivels [rad], each frame's from
    its predecessor's, in batched solves repeated until the predecessors settle; ``None`` where they do not,
    and for an offset limb.

    Spherical: the previous pose only picks the branch, so once no branch changes the results are exactly
    the frame-by-frame ones. Offset: the previous pose seeds the refinement; a batched refinement (the IK's
    batch path, with its restarts) took longer than the compiled tracking step frame by frame (g1's legs on
    the CMU clip: 0.37 s against 0.12 s), so an offset limb is solved frame by frame.
    """
    if not arm.spherical:
        return None
    ref = np.tile(q0, (P.shape[0], 1))
    for _ in range(8):  # the branch choices settle in two or three rounds
        cf = solve_batch(arm.constants, P, wanted, ref, ref_is_previous=True)
        if np.array_equal(ref[1:], cf.q[:-1]):
            status = np.where(cf.clamped, _CLAMPED, 0) | np.where(cf.inside, 0, _OUTSIDE)
            return _First(cf.q, cf.target, cf.psi, status, 0.0)
        ref = np.concatenate([q0[None], cf.q[:-1]])
    return None


def _expected(arm: Arm, P: np.ndarray, wanted: np.ndarray, q0: np.ndarray, step: float) -> _Expected:
    """The poses a :class:`PoseSelector` (``max_swivel_step`` ``step`` [rad]) chooses for targets ``P (T, 3)``
    [m] and wanted swivels ``(T,)`` [rad, NaN: none] where the poses it tries first are free (``_arm``: the
    first IK pose from the previous one, again without the wanted swivel where that cannot be held, the
    capped swivel where the step is too large and the capped pose usable). The first poses come from
    batched solves (:func:`_batched_first`) wherever the previous pose is the one they assumed."""
    T = P.shape[0]
    b = _batched_first(arm, P, wanted, q0)
    q, psi, psi_first = np.empty((T, 4)), np.empty(T), np.empty(T)
    flags, usable, capped = np.zeros(T, dtype=np.int32), np.zeros(T, dtype=bool), np.zeros(T, dtype=bool)
    previous, psi_previous, batched = q0, math.nan, b is not None
    jump = _batch_runs(b, step) if b is not None else None
    wants = wanted.tolist()
    t = 0
    while t < T:
        w = wants[t]
        if b is not None and jump is not None and batched and (t == 0 or psi_previous == _wrap(float(b.psi[t - 1]))):
            e = int(jump[t])  # the frames up to the next capped step are the batch's as they are
            if e > t:
                q[t:e], psi[t:e], psi_first[t:e] = b.q[t:e], b.psi[t:e], b.psi[t:e]
                flags[t:e] = np.where(b.status[t:e] & _CLAMPED, _F_CLAMPED, 0)
                usable[t:e] = b.status[t:e] & _UNUSABLE == 0
                previous, psi_previous, t = q[e - 1], _wrap(float(psi[e - 1])), e
                continue
        if not batched and b is not None and t:  # back on the batch once a pose of its own is left behind
            batched = bool(np.abs(previous - b.q[t - 1]).max() <= b.tolerance)
        if batched and not (b is None or b.status[t] & _MOVED):
            pose, wrist, swivel, status = b.q[t], b.wrist[t], float(b.psi[t]), int(b.status[t])
        else:
            first = solve_single(arm, P[t], w if math.isfinite(w) else None, previous)
            if first.status & _MOVED:
                first = solve_single(arm, P[t], None, previous)  # the selector's: the wanted swivel cannot be held
                batched = False
            pose, wrist, swivel, status = first.q, first.wrist, first.swivel, first.status
        flags[t], psi_first[t] = _F_CLAMPED if status & _CLAMPED else 0, swivel
        if math.isfinite(psi_previous) and abs(d := _wrap(swivel - psi_previous)) > step:
            alt = solve_single(arm, wrist, psi_previous + math.copysign(step, d), previous)
            if alt.status & (_UNUSABLE | _MOVED) == 0:
                pose, swivel, status, capped[t] = alt.q, alt.swivel, 0, True
                batched = False  # the next frame's previous pose is not the batch's reference
        q[t], psi[t], usable[t] = pose, swivel, status & _UNUSABLE == 0
        previous, psi_previous = q[t], _wrap(swivel)
        t += 1
    return _Expected(q, psi, psi_first, flags, usable, capped)


def _batch_runs(b: _First, step: float) -> np.ndarray:
    """Per frame ``t``, the first frame at or after ``t`` (``T`` if none) whose batched pose steps its swivel
    by more than ``step`` [rad] from its predecessor's, or needs a solve of its own (the selector's rule,
    in the same floating-point operations, so that the same frames are capped)."""
    psi = b.psi.tolist()
    T = len(psi)
    own = (b.status & _MOVED != 0).tolist()
    bad = [T] * T
    for t in range(T):
        if own[t] or (t and abs(_wrap(psi[t] - _wrap(psi[t - 1]))) > step):
            bad[t] = t
    out: np.ndarray = np.minimum.accumulate(np.array(bad)[::-1])[::-1]
    return out


def _free_expected(
    selector: PoseSelector, sides: list[str], expected: dict[str, _Expected], q0: np.ndarray, rest: np.ndarray
) -> dict[str, np.ndarray]:
    """Per limb ``(T,)``, whether its expected pose is free, checked in one batch as the sweep meets it: the
    limbs before it at this frame's expected poses, those after it at the previous frame's."""
    T = rest.shape[0]
    out = {}
    for k, side in enumerate(sides):
        Q = rest.copy()
        for j, other in enumerate(sides):
            index = selector.robot.arms[other].q_index
            Q[:, index] = expected[other].q if j <= k else np.concatenate([q0[index][None], expected[other].q[:-1]])
        usable = np.flatnonzero(expected[side].usable)
        out[side] = np.zeros(T, dtype=bool)
        if usable.size:
            hit = selector.checker.in_collision_batch(Q[usable], side=side) if selector.checker is not None else False
            out[side][usable] = ~hit
    return out


def track_batched(  # long: one sweep over frames and limbs, the batch's bookkeeping inline
    selector: PoseSelector,
    paths: Mapping[str, np.ndarray],
    q_start: np.ndarray,
    swivels: Mapping[str, np.ndarray],
    rest: np.ndarray,
) -> TrackResult:
    """:meth:`PoseSelector.track` (``rest`` given, no lower-elbow move) with a batched first pass.

    Each limb's poses are first found as if every pose tried first were free (:func:`_expected`: the IK
    batched where the limb is spherical, the swivel cap applied) and checked for collision in one batch;
    then one sweep takes each frame's expected pose where the selector would (free, the previous frame and
    the other limb as assumed) and runs the selector's own per-frame selection elsewhere (alternatives,
    held poses). A limb chosen frame by frame rejoins the batch where its pose matches the expected one
    again (within ``_SYNC``: an offset limb's refinement lands within its tolerance of the same pose).

    Args:
        selector: the selector (``lower_elbow`` off; its ``max_swivel_step`` is the cap).
        paths: per limb, targets ``(T, 3)`` [m].
        q_start: the configuration before the first frame ``(nq,)``.
        swivels: per limb the wanted swivel ``(T,)`` [rad] (NaN: none).
        rest: ``(T, nq)`` the joints the selector does not set, per frame.
    """
    if selector.lower_elbow:
        return selector.track(paths, q_start, swivels=swivels, rest=rest)
    P = selector.check_targets(paths)
    sides = list(P)
    limbs = {side: selector.robot.arms[side] for side in sides}
    T = rest.shape[0]
    own = np.concatenate([limbs[side].q_index for side in sides])
    q0 = np.asarray(q_start, dtype=float)
    wanted = {side: np.asarray(swivels.get(side, np.full(T, np.nan)), dtype=float) for side in sides}
    step = selector.max_swivel_step
    expected = {side: _expected(arm, P[side], wanted[side], q0[arm.q_index], step) for side, arm in limbs.items()}
    free = _free_expected(selector, sides, expected, q0, rest)
    out_q = np.empty((T, q0.size))
    status = {side: np.zeros(T, dtype=np.int32) for side in sides}
    swivel = {side: np.zeros(T) for side in sides}
    offset = {side: np.zeros(T) for side in sides}
    previous = dict.fromkeys(sides, math.nan)  # the last finite swivel taken [rad]
    synced = dict.fromkeys(sides, True)  # the limb's last pose is the expected one
    end = _runs(sides, expected, free, step)
    checker = selector.checker
    query = {side: (checker.arm_query(side) if checker is not None else _never) for side in sides}
    q = q0
    t = 0
    while t < T:
        e_run = int(end[t])
        if e_run > t + 1 and all(synced.values()) and all(_after(expected[s], t, previous[s]) for s in sides):
            # every limb takes its expected poses up to the run's end: in one assignment
            block = rest[t:e_run].copy()
            for side in sides:
                e = expected[side]
                block[:, limbs[side].q_index] = e.q[t:e_run]
                status[side][t:e_run] = e.flags[t:e_run]
                swivel[side][t:e_run] = [_wrap(x) for x in e.psi[t:e_run].tolist()]  # as the selector wraps
                previous[side] = float(swivel[side][e_run - 1])
            out_q[t:e_run] = block
            q, t = block[-1], e_run
            continue
        q_frame = rest[t].copy()
        q_frame[own] = q[own]
        for side in sides:
            e = expected[side]
            take = synced[side] and bool(e.usable[t])
            if take and math.isfinite(previous[side]):  # the cap as the selector decides it on this previous
                take = (abs(_wrap(float(e.psi_first[t]) - previous[side])) > step) == bool(e.capped[t])
            if take and all(synced[o] for o in sides if o != side):
                take = bool(free[side][t])  # the others where the batch checked against them
            elif take:  # the pose the selector tries first is the expected one: check it where the others are
                q_try = q_frame.copy()
                q_try[limbs[side].q_index] = e.q[t]
                take = not query[side](q_try)
            if take:
                q_frame[limbs[side].q_index] = e.q[t]
                flags, psi, off = int(e.flags[t]), _wrap(float(e.psi[t])), 0.0
            else:
                flags, psi, off = selector.select_arm(
                    cast("Side", side), P[side][t], q_frame, previous[side], float(wanted[side][t])
                )
                synced[side] = bool(np.abs(q_frame[limbs[side].q_index] - e.q[t]).max() <= _SYNC)
            status[side][t], swivel[side][t], offset[side][t] = flags, psi, off
            if math.isfinite(psi):
                previous[side] = psi
        q = q_frame
        out_q[t] = q
        t += 1
    return TrackResult(q=out_q, status=status, swivel=swivel, offset=offset)


def _runs(sides: list[str], expected: dict[str, _Expected], free: dict[str, np.ndarray], step: float) -> np.ndarray:
    """Per frame ``t``, the end (exclusive) of the run from ``t`` of frames in which every limb takes its
    expected pose once its previous one was taken: free, and capped exactly where the selector caps it (an
    uncapped step over the cap: the capped pose was unusable, the selector checks the first pose itself)."""
    ok = np.ones(next(iter(free.values())).size, dtype=bool)
    for side in sides:
        e = expected[side]
        step_taken = np.abs(np.remainder(e.psi_first[1:] - _wrap_all(e.psi[:-1]) + np.pi, 2.0 * np.pi) - np.pi)
        ok &= free[side] & np.concatenate([[True], (step_taken > step) == e.capped[1:]])
    T = ok.size
    bad = np.where(ok, T, np.arange(T))  # the first frame at or after each that is not ok
    out: np.ndarray = np.minimum.accumulate(bad[::-1])[::-1]
    return out


def _after(e: _Expected, t: int, previous: float) -> bool:
    """Whether a limb whose last swivel taken is ``previous`` [rad] is where its expected poses before frame
    ``t`` left it (the run's cap decisions assume so)."""
    return t == 0 if not math.isfinite(previous) else t > 0 and previous == _wrap(float(e.psi[t - 1]))


def _wrap_all(a: np.ndarray) -> np.ndarray:
    out: np.ndarray = np.remainder(a + np.pi, 2.0 * np.pi) - np.pi
    return out


def _never(q: np.ndarray) -> bool:
    """No collision (a selector without a checker)."""
    return False


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi
