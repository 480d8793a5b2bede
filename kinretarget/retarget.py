"""The Retargeter: a human demonstration in, a valid joint trajectory of the robot out (seed 003 §4.4).

Per frame and arm (003 Fig. 5):

1. the demonstrator's wrist, elbow and shoulder are expressed in its own body frame (x forward, y left,
   z up, from its shoulders: a person who turns keeps the arms where they are relative to the body);
2. the wrist relative to the shoulder is scaled to the ``human`` model's arm (whose reachable grid is the
   demonstrator's), and optionally fitted to that model with its own elbow-circle IK, limits and
   collisions (003 §4.3: noisy postures are filtered);
3. the mapping (USM or NUSM, :mod:`kinretarget.grids`) carries it into the imitator's reachable grid,
   snapped to a reachable cell centre or continuous;
4. the robot's pose comes from :class:`~kinretarget.poses.PoseSelector`: the swivel is the
   demonstrator's elbow direction when the demonstration has elbows, else the one nearest the previous
   pose; invalid poses take alternatives on the elbow circle or hold.

Build a :class:`Retargeter` once per demonstrator -> imitator pair (it builds or loads the grids and the
collision checkers), then call :meth:`Retargeter.retarget` per demonstration.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from kinretarget.continuity import ContinuityPlanner, PlanReport
from kinretarget.demonstration import Demonstration
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.grids import (
    GridMapping,
    GridSpec,
    NusmParams,
    PairSpec,
    ReachGrid,
    load_pair,
    mapping,
    reach_grid,
)
from kinretarget.ik.refine import swivel_angles
from kinretarget.options import MAPPINGS, MappingName, Side, choice
from kinretarget.poses import PoseSelector, TrackResult
from kinretarget.retarget_report import RetargetReport, Share
from kinretarget.robots import Robot, list_robots, load_robot
from kinretarget.trajectory import JointTrajectory

__all__ = ["DemonstratorPaths", "RetargetReport", "Retargeter", "Share", "elbow_swivel"]


class DemonstratorPaths(NamedTuple):
    """The demonstrator's arms as the retargeter reads them (:meth:`Retargeter.demonstrator_paths`)."""

    paths: dict[str, np.ndarray]
    """Per arm, ``p_shoulder_wrist (T, 3)`` [m] in the body frame, scaled to the demonstrator model."""
    swivels: dict[str, np.ndarray]
    """Per arm, the elbow's swivel ``(T,)`` [rad] about that wrist (NaN where there is no elbow)."""


def elbow_swivel(p_shoulder_elbow: np.ndarray, p_shoulder_wrist: np.ndarray) -> np.ndarray:
    """The swivel [rad] that points an elbow circle about ``p_shoulder_wrist (T, 3)`` towards the elbow
    direction ``p_shoulder_elbow (T, 3)`` (NaN where the elbow is NaN)."""
    out = np.full(p_shoulder_wrist.shape[0], np.nan)
    ok = np.isfinite(p_shoulder_elbow).all(axis=1)
    if ok.any():
        out[ok] = swivel_angles(np.zeros((int(ok.sum()), 3)), p_shoulder_elbow[ok], p_shoulder_wrist[ok])
    return out


def _as_demonstrator(demonstrator: object) -> Robot:
    """The demonstrator's model: a Robot as it is, a bundled robot by name, ``None`` the ``human`` model.

    Raises:
        UnknownNameError: a name that is no bundled robot (the message lists them).
        InvalidInputError: neither a Robot, a name nor ``None``.
    """
    if demonstrator is None:
        return load_robot("human")
    if isinstance(demonstrator, Robot):
        return demonstrator
    if isinstance(demonstrator, str):
        if demonstrator not in list_robots():
            raise UnknownNameError(
                "demonstrator",
                demonstrator,
                list_robots(),
                hint="the usual one is 'human'; a body model of your own: pass its Robot (Robot.from_urdf)",
            )
        return load_robot(demonstrator)
    raise InvalidInputError(
        f"the demonstrator must be a Robot, a bundled robot's name (e.g. 'human') or None, got {demonstrator!r}"
    )


@dataclass
class Retargeter:
    """Demonstrator -> imitator retargeting through reachable grids and pose selection (003 §4.4).

    Building it loads or builds (and caches) the four reachable grids and the collision checkers; it is
    then reused for any number of demonstrations.

    Attributes:
        imitator: the robot that imitates (a :class:`~kinretarget.robots.Robot`, e.g. ``load_robot("hoap")``).
        demonstrator: the body model of the demonstrator: a :class:`~kinretarget.robots.Robot` or a bundled
            robot's name (default: the ``human`` model); after construction always a ``Robot``.
        mapping: ``"nusm"`` (default) or ``"usm"``.
        snap: snap targets to reachable cell centres (003's look-up tables). Off by default: the
            continuous mode keeps the mapped point itself where it is reachable, and the cell-sized steps of
            snapping make joints jitter (CMU clip on hoap: median joint speed 7.1 rad/s snapped, 4.6
            continuous). The report gives the cells either way.
        follow_elbow: the robot's elbow takes the demonstrator's elbow direction (swivel); ``False``: the
            swivel nearest the previous pose (003).
        fit_demonstrator: fit each frame to the demonstrator model first (its IK, limits, collisions).
        lower_elbow: the selector's lower-elbow move (003); off by default when the elbow is followed.
        alternatives: ``N`` of 003 eq. 9.
        max_swivel_speed: the swivel's largest change per second unless it must change more [rad/s]
            (the selector's per-frame cap at the demonstration's frame rate).
        progress: show progress bars on stderr while grids are built (the first use of a robot pair: minutes;
            on by default, like ``reach_grid``'s).
        pair: the grids and NUSM parameters; default: the pair's ``grids/<demonstrator>_to_<imitator>.toml``,
            or default grids for a robot without one.
        continuity: the lookahead plan that repairs joint jumps between valid frames
            (:mod:`kinretarget.continuity`); ``None``: frame-by-frame selection only.
    """

    imitator: Robot
    demonstrator: Robot | str | None = None
    mapping: MappingName = "nusm"
    snap: bool = False
    follow_elbow: bool = True
    fit_demonstrator: bool = False
    lower_elbow: bool | None = None
    alternatives: int = 20
    max_swivel_speed: float = 6.0
    progress: bool = True
    pair: PairSpec | None = None
    continuity: ContinuityPlanner | None = field(default_factory=ContinuityPlanner)
    _sides: tuple[Side, ...] = field(init=False, repr=False)
    _grids: dict[str, tuple[ReachGrid, ReachGrid]] = field(init=False, repr=False)
    _maps: dict[str, GridMapping] = field(init=False, repr=False)
    _selector: PoseSelector = field(init=False, repr=False)
    _fitter: PoseSelector | None = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.imitator, Robot):
            hint = f"kr.load_robot({self.imitator!r})" if isinstance(self.imitator, str) else "kr.load_robot('hoap')"
            raise InvalidInputError(
                f"the imitator must be a Robot, e.g. {hint} or Robot.from_urdf(...), got {self.imitator!r}"
            )
        self.demonstrator = _as_demonstrator(self.demonstrator)
        if not (math.isfinite(self.max_swivel_speed) and self.max_swivel_speed > 0.0):
            raise InvalidInputError(f"max_swivel_speed must be a positive speed [rad/s], got {self.max_swivel_speed}")
        self.mapping = choice("mapping", self.mapping, MAPPINGS)  # the one check of a name given at run time
        sides = [arm.side for s, arm in self.imitator.arms.items() if s in self.demonstrator.arms]
        if not sides:
            raise InvalidInputError(
                f"robot {self.imitator.name!r} has no arm ({sorted(self.imitator.arms)}) that the demonstrator "
                f"{self.demonstrator.name!r} has ({sorted(self.demonstrator.arms)})"
            )
        if self.pair is None:
            try:
                self.pair = load_pair(self.demonstrator.name, self.imitator.name)
            except UnknownNameError:  # a robot of the user's: default grids
                self.pair = None
        demo_spec = GridSpec() if self.pair is None else self.pair.demonstrator_grid
        imit_spec = GridSpec() if self.pair is None else self.pair.imitator_grid
        nusm = NusmParams() if self.pair is None else self.pair.nusm
        self._sides = tuple(sides)
        self._grids = {
            side: (
                reach_grid(self.demonstrator, side, demo_spec, progress=self.progress),
                reach_grid(self.imitator, side, imit_spec, progress=self.progress),
            )
            for side in sides
        }
        params = nusm if self.mapping == "nusm" else None
        self._maps = {side: mapping(self.mapping, *grids, params) for side, grids in self._grids.items()}
        lower = (not self.follow_elbow) if self.lower_elbow is None else self.lower_elbow
        self._selector = PoseSelector(self.imitator, alternatives=self.alternatives, lower_elbow=lower)
        self._fitter = (
            PoseSelector(self.demonstrator, alternatives=self.alternatives, lower_elbow=False)
            if self.fit_demonstrator
            else None
        )

    @property
    def arms(self) -> tuple[Side, ...]:
        """The arms retargeted (those both bodies have)."""
        return self._sides

    @property
    def selector(self) -> PoseSelector:
        """The pose selector of the imitator's arms (its checker is the arms' self-collision check)."""
        return self._selector

    def grids(self, side: str) -> tuple[ReachGrid, ReachGrid]:
        """The demonstrator's and the imitator's reachable grids of one arm."""
        if side not in self._grids:
            raise UnknownNameError("arm", side, self._grids)
        return self._grids[side]

    # -- the pipeline ----------------------------------------------------------------------------------
    def demonstrator_paths(self, demo: Demonstration) -> DemonstratorPaths:
        """The demonstrator's wrists relative to its shoulders, in its body frame, scaled to the model.

        Returns:
            Per arm, ``p_shoulder_wrist (T, 3)`` [m] and the elbow's swivel ``(T,)`` [rad] about that
            wrist (NaN where the demonstration has no elbow): :class:`DemonstratorPaths`.
        """
        paths, elbows = self._body_arms(demo)
        return DemonstratorPaths(paths, {side: elbow_swivel(elbows[side], p) for side, p in paths.items()})

    def _body_arms(
        self, demo: Demonstration, arm_frames: np.ndarray | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Per arm, the scaled ``p_shoulder_wrist (T, 3)`` [m] and the elbow ``p_shoulder_elbow (T, 3)``
        (unscaled; NaN where the demonstration has no elbow), in the body frame or in ``arm_frames``."""
        assert isinstance(self.demonstrator, Robot)  # set in __post_init__
        R_world_body = demo.body_frames()[0] if arm_frames is None else arm_frames
        paths: dict[str, np.ndarray] = {}
        elbows: dict[str, np.ndarray] = {}
        for side in self.arms:
            arm = self.demonstrator.arms[side]
            # body axes: a person who turns or leans keeps its arms where they are relative to itself
            paths[side] = demo.arm_path(side, R_world_body, arm_length=arm.upper_arm_length + arm.forearm_length)
            if f"{side}_elbow" in demo.names:
                elbows[side] = demo.in_frames(f"{side}_elbow", R_world_body, origin=f"{side}_shoulder")
            else:
                elbows[side] = np.full(paths[side].shape, np.nan)
        return paths, elbows

    def _fit(self, paths: dict[str, np.ndarray], swivels: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """003 §4.3: the demonstrator model's own valid poses; its wrists replace the measured ones."""
        assert self._fitter is not None and isinstance(self.demonstrator, Robot)
        human = self.demonstrator
        targets = {side: human.arms[side].shoulder + p for side, p in paths.items()}
        track = self._fitter.track(targets, human.q_neutral, swivels=swivels)
        fitted = {}
        for side in paths:
            arm = human.arms[side]
            wrist, _ = arm.forward_fast(track.q[:, arm.q_index])
            fitted[side] = wrist - arm.shoulder
        return fitted

    def warm_up(self) -> float:
        """Load (or, the first time on a machine, compile) the compiled kernels the retargeting uses, with a
        few frames of a synthetic wave, so that the first real clip is timed warm. Returns the time it took
        [s]."""
        t0 = time.perf_counter()
        T = 8
        t = np.arange(T) / 30.0
        keypoints = {}
        for side, sign in (("left", 1.0), ("right", -1.0)):
            shoulder = np.array([0.0, 0.18 * sign, 1.4])
            wave = 0.1 * np.sin(2.0 * np.pi * t)[:, None] * np.array([0.0, 0.0, 1.0])
            keypoints[f"{side}_shoulder"] = np.tile(shoulder, (T, 1))
            keypoints[f"{side}_elbow"] = shoulder + np.array([0.1, 0.1 * sign, -0.25]) + wave * 0.5
            keypoints[f"{side}_wrist"] = shoulder + np.array([0.3, 0.1 * sign, -0.3]) + wave
        keypoints["pelvis"] = np.tile([0.0, 0.0, 0.95], (T, 1))
        keypoints["neck"] = np.tile([0.0, 0.0, 1.45], (T, 1))
        demo = Demonstration(t, keypoints, source="warm-up")
        self.retarget(demo)
        # the paths a smooth wave does not take: batched solves, and the swivel intervals of 003 eq. 9's
        # alternatives (taken where a pose breaks a limit or collides)
        from kinretarget.ik.intervals import swivel_intervals

        for arm in self.imitator.arms.values():
            target = arm.shoulder + np.array([0.0, 0.0, -0.5]) * arm.reach[1]
            arm.solve(np.stack([target, target]))
            swivel_intervals(arm, target)
        if self.continuity is not None:  # its kernels run only where a clip jumps: run one window anyway
            paths, _ = self._body_arms(demo)
            targets = {
                side: self.imitator.arms[side].shoulder + self._maps[side].map(p).p_shoulder
                for side, p in paths.items()
            }
            track = self._selector.track(targets, self.imitator.q_neutral)
            self.continuity.warm_up(self._selector, targets, track, t)
        return time.perf_counter() - t0

    def retarget(
        self,
        demo: Demonstration,
        q_start: np.ndarray | None = None,
        *,
        rest: np.ndarray | None = None,
        arm_frames: np.ndarray | None = None,
    ) -> tuple[JointTrajectory, RetargetReport]:
        """Retarget one demonstration.

        Args:
            demo: the demonstration (world frame, metres).
            q_start: the robot's configuration before the first frame (default: its neutral posture).
            rest: ``(T, nq)`` the other joints per frame (the legs of a whole-body retargeting), which the
                arms are checked against and the trajectory carries; default: those of ``q_start``.
            arm_frames: ``(T, 3, 3)`` the frames ``R_world_frame`` the demonstrator's arms are read in, for a
                robot whose chest leans (:mod:`kinretarget.body.torso`); default: the demonstrator's upright
                body frames (:meth:`~kinretarget.demonstration.Demonstration.body_frames`).

        Returns:
            The joint trajectory (at the demonstration's time stamps) and the report.

        Raises:
            InvalidInputError: ``arm_frames`` is not ``(T, 3, 3)``.
        """
        t0 = time.perf_counter()
        if arm_frames is not None and np.shape(arm_frames) != (demo.n_frames, 3, 3):
            raise InvalidInputError(f"arm_frames must be ({demo.n_frames}, 3, 3), got {np.shape(arm_frames)}")
        paths, elbows = self._body_arms(demo, arm_frames)
        if self._fitter is not None:
            paths = self._fit(paths, {side: elbow_swivel(elbows[side], p) for side, p in paths.items()})
        mapped = {side: self._maps[side].map(p, snap=self.snap) for side, p in paths.items()}
        targets = {side: self.imitator.arms[side].shoulder + m.p_shoulder for side, m in mapped.items()}
        q0 = self.imitator.q_neutral if q_start is None else q_start
        # the demonstrator's elbow direction on the robot's own elbow circle (not its swivel angle: where
        # an arm points up, the circles' reference directions of two slightly different wrists differ a lot)
        wanted = (
            {side: elbow_swivel(elbows[side], mapped[side].p_shoulder) for side in paths} if self.follow_elbow else None
        )
        track, plan = self._track(demo.time, targets, q0, wanted, rest)
        seconds = time.perf_counter() - t0
        trajectory = self._trajectory(demo.time, track)
        report = RetargetReport(
            robot=self.imitator.name,
            demonstrator=self.demonstrator.name if isinstance(self.demonstrator, Robot) else "",
            mapping=self.mapping,
            snap=self.snap,
            source=demo.source,
            time=np.asarray(demo.time, dtype=float),
            arms=self.arms,
            demonstrator_cells={side: m.demo_cell for side, m in mapped.items()},
            imitator_cells={side: m.imit_cell for side, m in mapped.items()},
            inside={side: m.inside for side, m in mapped.items()},
            status={side: track.status[side].copy() for side in self.arms},
            p_demonstrator=paths,
            p_target={side: m.p_shoulder for side, m in mapped.items()},
            p_robot=self._robot_wrists(track),
            seconds=seconds,
            max_joint_speed=trajectory.max_speed() if len(demo.time) > 1 else 0.0,
            steps=trajectory.steps(self.imitator),
            swivel=dict(track.swivel),
            swivel_wanted=dict(wanted) if wanted is not None else {},
            plan=plan,
        )
        return trajectory, report

    def _track(
        self,
        stamps: np.ndarray,
        targets: dict[str, np.ndarray],
        q0: np.ndarray,
        wanted: dict[str, np.ndarray] | None,
        rest: np.ndarray | None = None,
    ) -> tuple[TrackResult, PlanReport | None]:
        """The robot's valid poses for wrist ``targets (T, 3)`` [m] at ``stamps (T,)`` [s] from ``q0``: frame
        by frame, with the swivel capped at the clip's rate, then planned for continuity (if asked)."""
        selector = self._selector
        if stamps.size > 1:
            step = self.max_swivel_speed * float(np.median(np.diff(stamps)))
            selector = replace(selector, max_swivel_step=step)  # the same checker: nothing is rebuilt
        track = selector.track(targets, q0, swivels=wanted, rest=rest)
        if self.continuity is None:
            return track, None
        return self.continuity.plan(selector, targets, track, stamps, q0, wanted)

    def _trajectory(self, stamps: np.ndarray, track: TrackResult) -> JointTrajectory:
        """The track as a joint trajectory at ``stamps (T,)`` [s], its arms' status as the status columns."""
        status = np.stack([track.status[s] for s in self.arms], axis=1).astype(np.int32)
        return JointTrajectory.from_configurations(self.imitator, stamps, track.q, status, arms=self.arms)

    def _robot_wrists(self, track: TrackResult) -> dict[str, np.ndarray]:
        """Per arm, the wrist the track's poses reach, relative to the shoulder ``(T, 3)`` [m]."""
        out: dict[str, np.ndarray] = {}
        for side in self.arms:
            arm = self.imitator.arms[side]
            wrist, _ = arm.forward_fast(track.q[:, arm.q_index])
            out[side] = wrist - arm.shoulder
        return out
