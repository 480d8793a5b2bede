"""Whole-body retargeting: the arms as before, then the legs on the same machinery, the feet, the base.

:class:`WholeBodyRetargeter` runs, per demonstration:

1. the targets of the base and the ankles (:func:`~kinretarget.body.targets.body_targets`: scaled by
   leg length, feet locked in stance, pelvis lowered where a leg would not reach);
2. the legs: a :class:`~kinretarget.poses.PoseSelector` of the robot seen with its legs as the limbs
   (:func:`~kinretarget.body.limbs.legs_view`): the ankle on the knee circle, the swivel pointing the
   knee where the demonstrator's points (in stance: along its foot), alternatives on the knee circle where
   a pose breaks a limit or collides with the other leg or the trunk, held where none is valid; with a
   batched first pass (:func:`~kinretarget.body.limbs.track_batched`: the same poses, the per-frame
   selection only where a pose is invalid);
3. the ankles (:func:`~kinretarget.body.ankles.solve_ankles`): the sole flat in stance, the
   demonstrator's foot pitch in swing; a frame whose ankles made it collide takes the ankles of its
   nearest valid neighbour (flagged); one forward-kinematics pass of the legs
   (:func:`~kinretarget.body.ankles.ankle_geometry`) gives the ankles, the soles' floor test, the lifts
   and the feet's paths of the report; where a sole is still in the floor the base goes up, and a leg
   that would leave the floor reaches down (:mod:`kinretarget.body.floor`);
4. the arms: :class:`~kinretarget.retarget.Retargeter` (grids, pose selection on the elbow circle,
   continuity) with the legs' final poses as the rest of the body, so that the arms are checked against
   the legs (with the arms' margin);
5. a last check of every frame with both checkers (the arms' and the legs'); a frame that fails takes the
   previous valid frame's joints (flagged ``held``): none on the bundled clip. An arm that the first
   frame's legs put in collision (romeo's hanging hand in its thigh on some Bandai clips) starts from the
   smallest single-joint move that clears it; where a leg has no valid pose, the legs and the base hold
   the last frame where both legs had one (:mod:`kinretarget.body.holds`). Whatever sole these steps
   left in the floor raises the base once more, the joints unchanged
   (:func:`~kinretarget.body.floor.floor_raise`): no point of a foot is below the floor in any frame.

The legs are selected frame by frame: the lookahead plan of the arms (``continuity``) can be given, but
on the legs it chose knee-backward branches on g1 (hip yaw to 2.4 rad) that the frame-by-frame selection
does not, so it is off by default.

The legs' pairs are checked with their own margin (``leg_margin``): the spec's margin is the arms',
sized for arms that lag behind their plan in PyBullet, and on g1 its 25 mm keep the convex hull of the hip
roll link off the pelvis' for any roll beyond 0.1 rad (their meshes are far apart).

The torso's yaw takes the shoulders' twist, its pitch and roll (where the robot has them) the spine's lean
(:mod:`kinretarget.body.torso`), and the head the demonstrator's nod and tilt; they are the rest of the
body the legs and the arms are checked against, and the arms are read in the frame that leans as the
robot's chest does.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from kinretarget.body.ankles import AnkleChain, AnkleGeometry, ankle_geometry, ankles_for, foot_placements
from kinretarget.body.balance import balance
from kinretarget.body.feet import Foot, robot_feet
from kinretarget.body.floor import FLOOR_TOLERANCE, SoleFloor, raised_further
from kinretarget.body.hands import retarget_wrists
from kinretarget.body.holds import arms_clear, hold_invalid, hold_lower_body
from kinretarget.body.limbs import R_CHAIN_WORLD, legs_view, track_batched
from kinretarget.body.report import FootPaths, WholeBodyReport, sole_paths
from kinretarget.body.stance import SWING_CLEARANCE, StanceParams, swing_lift
from kinretarget.body.targets import BodyTargets, body_targets
from kinretarget.body.wrists import WristChain, wrist_chain
from kinretarget.collision import SelfCollision
from kinretarget.continuity import ContinuityPlanner, PlanReport
from kinretarget.demonstration import Demonstration, unit_rows
from kinretarget.errors import InvalidInputError
from kinretarget.poses import PoseSelector, TrackResult
from kinretarget.retarget import Retargeter, elbow_swivel
from kinretarget.robots import Robot
from kinretarget.status import PoseStatus
from kinretarget.trajectory import JointTrajectory

__all__ = ["WholeBodyRetargeter"]

_SIDES = ("left", "right")
_UP = np.array([0.0, 0.0, 1.0])


@dataclass
class WholeBodyRetargeter:
    """Demonstration -> whole-body joint trajectory with a floating base (see the module's steps).

    Attributes:
        arms: the arms' retargeter (its ``imitator`` is the robot); build it as for arms-only use.
        stance: the stance detection's thresholds.
        alternatives: ``N`` of 003 eq. 9 on the knee circle.
        leg_margin: the safety distance of the pairs a leg moves [m].
        max_swivel_speed: the knee swivel's largest change per second unless it must change more [rad/s].
        continuity: the lookahead plan of the legs (``None``: frame by frame).
        swing_clearance: the least height of a swinging sole above the floor (once it has risen, over
            :data:`~kinretarget.body.stance.SWING_RISE`), in the demonstrator's metres, scaled with the legs
            (:func:`~kinretarget.body.stance.swing_lift`; 0: none) [m].
    """

    arms: Retargeter
    stance: StanceParams = field(default_factory=StanceParams)
    swing_clearance: float = SWING_CLEARANCE
    alternatives: int = 20
    leg_margin: float = 0.005
    max_swivel_speed: float = 6.0
    continuity: ContinuityPlanner | None = None
    _robot: Robot = field(init=False, repr=False)
    _selector: PoseSelector = field(init=False, repr=False)
    _checkers: tuple[SelfCollision | None, SelfCollision] = field(init=False, repr=False)
    _feet: dict[str, Foot] = field(init=False, repr=False)
    _ankles: dict[str, AnkleChain] = field(init=False, repr=False)
    _soles: dict[str, np.ndarray] = field(init=False, repr=False)
    _data: pin.Data = field(init=False, repr=False)
    _floor: SoleFloor = field(init=False, repr=False)
    _wrists: dict[str, WristChain | None] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.arms, Retargeter):
            raise InvalidInputError(
                "WholeBodyRetargeter takes the arms' Retargeter, e.g. "
                f"WholeBodyRetargeter(Retargeter(load_robot('g1'))), got {self.arms!r}"
            )
        robot = self.arms.imitator
        swing_lift(np.zeros(0, dtype=bool), self.swing_clearance, 1)  # its check, before anything is built
        if robot.spec.base != "free":
            raise InvalidInputError(
                f"robot {robot.name!r} has a fixed base: whole-body retargeting moves a floating base; retarget "
                "its arms only"
            )
        self._robot = robot
        legs = legs_view(robot)  # raises the no-legs error
        checker = SelfCollision.build(legs, margin=self.leg_margin)
        self._selector = PoseSelector(legs, checker, alternatives=self.alternatives, lower_elbow=False)
        self._checkers = (self.arms.selector.checker, checker)
        self._feet = robot_feet(robot)
        self._soles = _soles(robot, self._feet)
        self._ankles = {
            side: AnkleChain.build(robot, robot.spec.legs[side].ankle_joints, robot.spec.legs[side].foot_frame)
            for side in _SIDES
        }
        self._data = robot.model.createData()
        self._floor = SoleFloor(robot, legs, self._ankles, self._feet, checker, self._data)
        self._wrists = {side: wrist_chain(robot, side) for side in robot.arms}

    @property
    def robot(self) -> Robot:
        """The imitator."""
        return self._robot

    def in_collision(self, Q: np.ndarray) -> np.ndarray:
        """Per configuration of ``Q (N, nq)``, whether the arms' or the legs' checker finds a collision."""
        out = np.zeros(Q.shape[0], dtype=bool)
        for checker in self._checkers:
            if checker is not None:
                out |= checker.in_collision_batch(Q)
        return out

    def targets(self, demo: Demonstration) -> BodyTargets:
        """The base and ankle targets of ``demo`` (step 2)."""
        return body_targets(demo, self._robot, self._soles, stance_params=self.stance, clearance=self.swing_clearance)

    def retarget(self, demo: Demonstration) -> tuple[JointTrajectory, WholeBodyReport]:
        """Retarget the whole body of one demonstration.

        Returns:
            The trajectory (with its ``base``) and the report.

        Raises:
            InvalidInputError: the demonstration has no leg keypoints.
        """
        t0 = _time.perf_counter()
        targets = self.targets(demo)  # first: its checks say what a demonstration lacks
        robot = self._robot
        T = demo.n_frames
        rest = np.tile(robot.q_neutral, (T, 1))
        for joint, angle in (targets.torso | targets.head).items():
            rest[:, robot.model.joints[robot.joint_id(joint)].idx_q] = angle
        legs, plan = self._legs(targets, rest)
        # a held leg holds the base and the other leg with it (report.leg_status says where)
        targets, Q_selected, _ = hold_lower_body(targets, legs, robot)
        Q_legs, ankle_error, lifted, geometry = self._soles_on_floor(targets, Q_selected)
        reverted, legs_invalid = self._keep_valid(Q_legs, Q_selected)
        # a sole still in the floor raises the base, and a leg it would lift off reaches down (body.floor)
        normals = {side: unit_rows(targets.n_base_sole(side)) for side in _SIDES}
        raised = self._floor.reach_down(Q_legs, geometry, targets.p_world_base[:, 2], normals, targets.time)
        targets = replace(targets, p_world_base=targets.p_world_base + raised[:, None] * _UP)
        # the arms last, checked against the legs' final poses (arm-leg pairs at the arms' margin)
        q_start = arms_clear(self._checkers[0], Q_legs[0])
        lean = targets.lean  # a leaning chest: the arms are read in the frame that leans as the robot's does
        frames = lean.R_world_arms if lean is not None else None
        arm_trajectory, arm_report = self.arms.retarget(demo, q_start, rest=Q_legs, arm_frames=frames)
        Q = arm_trajectory.configurations(robot)
        hands = retarget_wrists(demo, robot, Q, self._checkers[0], self._wrists)  # arms kept valid
        # each pose was checked when it was chosen; a held arm (its last valid pose) meets legs that moved on
        arm_held = np.zeros(T, dtype=bool)
        for side in arm_trajectory.arms:
            arm_held |= arm_trajectory.arm_status(side) & int(PoseStatus.HELD) != 0
        invalid = legs_invalid.copy()
        if arm_held.any() and self._checkers[0] is not None:
            invalid[arm_held] |= self._checkers[0].in_collision_batch(Q[arm_held])
            self._clear_held(Q, invalid & arm_held & ~legs_invalid, invalid)
        held = hold_invalid(Q, invalid, robot.q_neutral)
        # what the arms and the held frames left in the floor raises the base alone: the frames stay as valid
        targets, feet, raised = raised_further(targets, self._foot_paths(Q, Q_legs, geometry, targets), raised)
        Q[:, :3] = targets.p_world_base
        Q[:, 3:7] = _quaternions(targets.R_world_base)
        seconds = _time.perf_counter() - t0
        status = {side: arm_trajectory.arm_status(side) for side in arm_trajectory.arms}
        trajectory = JointTrajectory.from_configurations(
            self._robot, demo.time, Q, status, arms=arm_trajectory.arms, with_base=True
        )
        report = WholeBodyReport(
            arms=arm_report,
            targets=targets,
            leg_status={side: legs.status[side].copy() for side in _SIDES},
            leg_plan=plan,
            ankle_error=ankle_error,
            ankles_reverted=reverted,
            lifted=lifted,
            held=held,
            invalid=invalid & ~held,
            feet=feet,
            raised=raised,
            seconds=seconds,
            balance=balance(self._robot, Q, targets.stance, self._feet),
            hands=hands,
        )
        return trajectory, report

    def _clear_held(self, Q: np.ndarray, frames: np.ndarray, invalid: np.ndarray) -> None:
        """The held arms of ``frames`` ``(T,)`` (their last valid pose, which the legs have since met) moved
        clear of the legs (:func:`~kinretarget.body.holds.arms_clear`), in place; ``invalid`` is updated. A
        run of such frames keeps the previous frame's cleared arms while they stay valid (no flicker)."""
        arms = np.concatenate([arm.q_index for arm in self._robot.arms.values()])
        previous: np.ndarray | None = None
        for t in np.flatnonzero(frames):
            if previous is not None and frames[t - 1]:
                kept = Q[t].copy()
                kept[arms] = previous[arms]
                if not self.in_collision(kept[None])[0]:
                    Q[t], invalid[t], previous = kept, False, kept
                    continue
            Q[t] = arms_clear(self._checkers[0], Q[t])
            invalid[t] = bool(self.in_collision(Q[t : t + 1])[0])
            previous = Q[t].copy()

    def _legs(self, targets: BodyTargets, Q_arms: np.ndarray) -> tuple[TrackResult, PlanReport | None]:
        """The legs' valid poses (step 3) with the arms' configurations ``Q_arms (T, nq)`` as the rest."""
        selector = self._selector
        stamps = targets.time
        if stamps.size > 1:
            selector = replace(selector, max_swivel_step=self.max_swivel_speed * float(np.median(np.diff(stamps))))
        legs = selector.robot.arms  # in the chain frame
        paths = {side: targets.p_base_ankle(side) @ R_CHAIN_WORLD.T for side in _SIDES}
        wanted = {
            side: elbow_swivel(targets.p_base_knee[side] @ R_CHAIN_WORLD.T, paths[side] - legs[side].shoulder)
            for side in _SIDES
        }
        q0 = _start(selector, paths, wanted, Q_arms[0])
        track = track_batched(selector, paths, q0, wanted, Q_arms)
        if self.continuity is None:
            return track, None
        return self.continuity.plan(selector, paths, track, stamps, q0, wanted)

    def _soles_on_floor(
        self, targets: BodyTargets, Q: np.ndarray
    ) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray, dict[str, AnkleGeometry]]:
        """The ankles of the legs' poses ``Q (T, nq)`` (step 3), and the frames lifted because a sole went
        into the floor (an ankle limit left it tilted; a swing foot turned otherwise than the demonstrator's).

        Returns:
            The configurations with the ankles, per foot the normal's error ``(T,)`` [rad], the ``(T,)``
            frames lifted, and per foot the ankles' geometry of the returned poses (base frame).
        """
        Q = Q.copy()
        error = {}
        lifted = np.zeros(Q.shape[0], dtype=bool)
        base_z = targets.p_world_base[:, 2]
        geometry = ankle_geometry(self._robot, self._ankles, Q, self._data)  # the one FK pass of both legs
        for side, chain in self._ankles.items():
            normals = unit_rows(targets.n_base_sole(side))
            solution = ankles_for(chain, geometry[side], normals)
            Q[:, chain.q_index] = solution.q
            error[side] = solution.error
            tilted = np.flatnonzero(self._floor.lowest(side, geometry[side], solution.q) + base_z < -FLOOR_TOLERANCE)
            if tilted.size:
                lifted[tilted] |= self._floor.lift(side, Q, tilted, base_z, normals, geometry[side])
                error[side][tilted] = ankles_for(chain, geometry[side].rows(tilted), normals[tilted]).error
        return Q, error, lifted, geometry

    def _foot_paths(
        self, Q: np.ndarray, Q_legs: np.ndarray, geometry: dict[str, AnkleGeometry], targets: BodyTargets
    ) -> FootPaths:
        """The soles along the final ``Q (T, nq)`` from the legs' ``geometry`` (of the poses ``Q_legs``; frames
        whose legs changed since, the held ones, are measured again), turned and moved with the base."""
        idx = np.concatenate([self._selector.robot.arms[side].q_index for side in _SIDES])
        stale = np.flatnonzero((Q[:, idx] != Q_legs[:, idx]).any(axis=1))
        if stale.size:
            Q_base = Q[stale].copy()
            Q_base[:, :7] = self._robot.q_neutral[:7]  # the base frame, as for the legs
            for side, g in ankle_geometry(self._robot, self._ankles, Q_base, self._data).items():
                geometry[side].put(stale, g)
        R_world_base, p_world_base = targets.R_world_base, targets.p_world_base
        R, p = {}, {}
        for side, chain in self._ankles.items():
            R_base, p_base = foot_placements(geometry[side], Q[:, chain.q_index])
            R[side] = R_world_base @ R_base
            p[side] = np.einsum("tij,tj->ti", R_world_base, p_base) + p_world_base
        return sole_paths(self._feet, R, p)

    def _keep_valid(self, Q: np.ndarray, Q_flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Frames of ``Q`` the ankles made collide (legs' checker) take the ankle angles of the nearest valid
        frame, else those of ``Q_flat`` (the legs' own valid poses), in place.

        Returns:
            The ``(T,)`` frames changed, and the ``(T,)`` frames still in collision (legs held by the
            selector whose pose meets the other leg; none expected).
        """
        legs = self._checkers[1]
        bad = legs.in_collision_batch(Q)
        if not bad.any():
            return bad, bad
        idx = np.concatenate([c.q_index for c in self._ankles.values()])
        good = np.flatnonzero(~bad)
        still = np.zeros_like(bad)
        for t in np.flatnonzero(bad):
            if good.size:
                k = good[np.argmin(np.abs(good - t))]
                Q[t, idx] = Q[k, idx]
            if legs.in_collision(Q[t]):
                Q[t, idx] = Q_flat[t, idx]
                still[t] = legs.in_collision(Q[t])
        return bad, still


def _start(
    selector: PoseSelector, paths: dict[str, np.ndarray], wanted: dict[str, np.ndarray], q: np.ndarray
) -> np.ndarray:
    """The configuration before the first frame: ``q`` with each leg at its first frame's IK pose when that
    is valid. A standing leg's neutral pose is straight, where the knee's sign is undecided: refining
    from it can land on the branch with the knee bent backwards and the hip turned half a turn."""
    out = q.copy()
    for side, leg in selector.robot.arms.items():
        swivel = wanted[side][:1] if np.isfinite(wanted[side][0]) else None
        solution = leg.solve(paths[side][:1], swivel=swivel)
        if int(solution.status[0]) == 0:
            candidate = out.copy()
            candidate[leg.q_index] = solution.q[0]
            if selector.checker is not None and not selector.checker.arm_in_collision(side, candidate):
                out = candidate
    return out


def _soles(robot: Robot, feet: dict[str, Foot]) -> dict[str, np.ndarray]:
    """Per foot, its sole's corners ``(k, 3)`` relative to its ankle point, world axes, at the neutral posture."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q_neutral)
    out = {}
    for side, foot in feet.items():
        M = data.oMf[foot.frame_id]
        out[side] = foot.p_foot_sole @ M.rotation.T + M.translation - data.oMf[foot.ankle_frame_id].translation
    return out


def _quaternions(R: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(T, 4)`` (x, y, z, w) of rotations ``R (T, 3, 3)``, sign-continuous (Eigen's rule,
    as ``pin.Quaternion(R)``, vectorised)."""
    T = R.shape[0]
    out = np.empty((T, 4))
    trace = np.trace(R, axis1=1, axis2=2)
    pos = trace > 0.0
    t = np.sqrt(np.where(pos, trace, 0.0) + 1.0)
    out[:, 3] = 0.5 * t
    h = 0.5 / t
    out[:, 0], out[:, 1], out[:, 2] = ((R[:, 2, 1] - R[:, 1, 2]) * h, (R[:, 0, 2] - R[:, 2, 0]) * h,
                                       (R[:, 1, 0] - R[:, 0, 1]) * h)  # fmt: skip
    d = np.diagonal(R, axis1=1, axis2=2)
    i_all = np.where(d[:, 1] > d[:, 0], 1, 0)
    i_all = np.where(d[:, 2] > d[np.arange(T), i_all], 2, i_all)
    for i in range(3):  # the largest diagonal entry's axis first where the trace is not positive
        rows = np.flatnonzero(~pos & (i_all == i))
        if not rows.size:
            continue
        j, k = (i + 1) % 3, (i + 2) % 3
        M = R[rows]
        t = np.sqrt(M[:, i, i] - M[:, j, j] - M[:, k, k] + 1.0)
        h = 0.5 / t
        out[rows, i] = 0.5 * t
        out[rows, 3] = (M[:, k, j] - M[:, j, k]) * h
        out[rows, j] = (M[:, j, i] + M[:, i, j]) * h
        out[rows, k] = (M[:, k, i] + M[:, i, k]) * h
    # a frame's sign flips where the signs of the dot products with the previous frames flipped an odd
    # number of times (the loop's rule: flip where the dot with the previous, flipped, frame is negative)
    flips = np.concatenate([[0], np.cumsum(np.einsum("ti,ti->t", out[1:], out[:-1]) < 0.0)]) % 2
    out[flips == 1] *= -1.0
    return out
