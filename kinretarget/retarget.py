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

import json
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from kinretarget.atomic import atomic_write_text
from kinretarget.continuity import ContinuityPlanner, PlanReport
from kinretarget.demonstration import Demonstration
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.grids import (
    GridMapping,
    GridSpec,
    NusmParams,
    PairSpec,
    ReachGrid,
    list_mappings,
    load_pair,
    mapping,
    reach_grid,
)
from kinretarget.ik.refine import swivel_angles
from kinretarget.poses import PoseSelector
from kinretarget.robots import Robot, list_robots, load_robot
from kinretarget.status import PoseStatus
from kinretarget.trajectory import JointSteps, JointTrajectory

__all__ = ["RetargetReport", "Retargeter", "Share"]

#: What :meth:`RetargetReport.share` counts.
Share = Literal["inside", "alternative", "held", "clamped"]

_ALTERNATIVE, _HELD, _CLAMPED = int(PoseStatus.ALTERNATIVE), int(PoseStatus.HELD), int(PoseStatus.CLAMPED)


def _percentiles(x: np.ndarray) -> dict[str, float] | None:
    """Median and p95 of the finite values (None if there are none)."""
    x = x[np.isfinite(x)]
    return None if x.size == 0 else {"median": float(np.median(x)), "p95": float(np.percentile(x, 95))}


def _elbow_swivel(p_shoulder_elbow: np.ndarray, p_shoulder_wrist: np.ndarray) -> np.ndarray:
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


@dataclass(frozen=True)
class RetargetReport:
    """What happened to each frame of one retargeted demonstration.

    Attributes:
        robot: the imitator; ``demonstrator``: the model whose grid the demonstration was mapped from.
        mapping: ``"usm"`` or ``"nusm"``; ``snap``: whether targets were snapped to cell centres.
        source: the demonstration's source.
        time: time stamps ``(T,)`` [s].
        arms: the arms retargeted.
        demonstrator_cells: per arm, the demonstrator grid cell of each frame ``(T, 3)``.
        imitator_cells: per arm, the imitator grid cell of each frame ``(T, 3)``.
        inside: per arm, whether the mapped target fell inside the imitator's reachable cells ``(T,)``.
        status: per arm, :class:`~kinretarget.status.PoseStatus` flags ``(T,)``.
        p_demonstrator: per arm, the demonstrator's wrist relative to its shoulder, scaled to the
            ``human`` model (and fitted, if asked) ``(T, 3)`` [m], body frame.
        p_target: per arm, the mapped wrist target relative to the imitator's shoulder ``(T, 3)`` [m].
        p_robot: per arm, the wrist the robot's poses reach, relative to its shoulder ``(T, 3)`` [m].
        seconds: retargeting time (reading the file excluded) [s].
        max_joint_speed: largest joint speed of the trajectory [rad/s].
        steps: the trajectory's joint steps against the robot's velocity limits.
        swivel: per arm, the robot's swivel per frame ``(T,)`` [rad].
        swivel_wanted: per arm, the demonstrator's elbow direction as a swivel on the robot's elbow circle
            ``(T,)`` [rad] (empty when the elbow is not followed; NaN where the demonstration has no elbow).
        plan: what the continuity plan did (``None`` without one).
    """

    robot: str
    demonstrator: str
    mapping: str
    snap: bool
    source: str
    time: np.ndarray
    arms: tuple[str, ...]
    demonstrator_cells: dict[str, np.ndarray]
    imitator_cells: dict[str, np.ndarray]
    inside: dict[str, np.ndarray]
    status: dict[str, np.ndarray]
    p_demonstrator: dict[str, np.ndarray]
    p_target: dict[str, np.ndarray]
    p_robot: dict[str, np.ndarray]
    seconds: float
    max_joint_speed: float
    steps: JointSteps
    swivel: dict[str, np.ndarray]
    swivel_wanted: dict[str, np.ndarray]
    plan: PlanReport | None

    @property
    def n_frames(self) -> int:
        return int(self.time.shape[0])

    def share(self, what: Share) -> float:
        """Share of arm-frames that are ``"inside"`` the reachable space, or took an ``"alternative"``,
        were ``"held"`` or ``"clamped"``.

        Raises:
            UnknownNameError: another name (the message lists the four).
        """
        if what == "inside":
            return float(np.mean(np.concatenate([self.inside[s] for s in self.arms])))
        flags = {"alternative": _ALTERNATIVE, "held": _HELD, "clamped": _CLAMPED}
        if what not in flags:
            raise UnknownNameError("share", what, ["inside", *flags])
        status = np.concatenate([self.status[s] for s in self.arms])
        return float(np.mean(status & flags[what] != 0))

    @property
    def frames_per_second(self) -> float:
        """Frames retargeted per second of computation (both arms)."""
        return self.n_frames / self.seconds if self.seconds > 0 else math.inf

    def fidelity(self, side: str) -> float:
        """Shape fidelity of one hand path: Procrustes disparity between the demonstrator's and the robot's
        wrist paths (each centred and scaled to unit size; 0 = the same shape, 1 = unrelated) ``[0, 1]``."""
        from scipy.spatial import procrustes

        a, b = self.p_demonstrator[side], self.p_robot[side]
        if np.ptp(a, axis=0).max() < 1e-9 or np.ptp(b, axis=0).max() < 1e-9:
            return 0.0 if np.ptp(a, axis=0).max() < 1e-9 and np.ptp(b, axis=0).max() < 1e-9 else 1.0
        return float(procrustes(a, b)[2])

    def summary(self) -> dict[str, Any]:
        """The report's figures as plain numbers (what ``to_json`` writes besides the per-frame data)."""
        return {
            "robot": self.robot,
            "demonstrator": self.demonstrator,
            "mapping": self.mapping,
            "snap": self.snap,
            "source": self.source,
            "frames": self.n_frames,
            "duration_s": float(self.time[-1] - self.time[0]) if self.n_frames else 0.0,
            "share_inside": self.share("inside"),
            "share_alternative": self.share("alternative"),
            "share_held": self.share("held"),
            "share_clamped": self.share("clamped"),
            "max_joint_speed_rad_s": self.max_joint_speed,
            "frames_per_second": self.frames_per_second,
            "fidelity": {side: self.fidelity(side) for side in self.arms},
            "joint_steps": self.steps.summary(),
            "swivel_deviation_deg": {
                side: _percentiles(np.degrees(np.abs(d))) for side, d in self.swivel_deviation().items()
            },
            "continuity": self.plan.summary() if self.plan is not None else None,
        }

    def swivel_deviation(self) -> dict[str, np.ndarray]:
        """Per arm followed, the robot's swivel minus the demonstrator's elbow direction ``(T,)`` [rad],
        wrapped to ``[-pi, pi)`` (NaN where either is undefined)."""
        return {
            side: (self.swivel[side] - wanted + np.pi) % (2.0 * np.pi) - np.pi
            for side, wanted in self.swivel_wanted.items()
        }

    def to_json(self) -> str:
        """Summary plus per-frame cells and status, as JSON."""
        data = self.summary()
        data["per_frame"] = {
            side: {
                "demonstrator_cell": self.demonstrator_cells[side].tolist(),
                "imitator_cell": self.imitator_cells[side].tolist(),
                "inside": self.inside[side].tolist(),
                "status": [int(s) for s in self.status[side]],
            }
            for side in self.arms
        }
        return json.dumps(data, indent=1)

    def save_json(self, path: str | Path) -> Path:
        """Write :meth:`to_json` atomically (a temporary file in the same folder, then a rename)."""
        return atomic_write_text(path, self.to_json())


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
    mapping: str = "nusm"
    snap: bool = False
    follow_elbow: bool = True
    fit_demonstrator: bool = False
    lower_elbow: bool | None = None
    alternatives: int = 20
    max_swivel_speed: float = 6.0
    progress: bool = True
    pair: PairSpec | None = None
    continuity: ContinuityPlanner | None = field(default_factory=ContinuityPlanner)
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
        if self.mapping not in list_mappings():
            raise UnknownNameError("mapping", self.mapping, list_mappings())
        sides = [s for s in self.imitator.arms if s in self.demonstrator.arms]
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
    def arms(self) -> tuple[str, ...]:
        """The arms retargeted (those both bodies have)."""
        return tuple(self._grids)

    def grids(self, side: str) -> tuple[ReachGrid, ReachGrid]:
        """The demonstrator's and the imitator's reachable grids of one arm."""
        if side not in self._grids:
            raise UnknownNameError("arm", side, self._grids)
        return self._grids[side]

    # -- the pipeline ----------------------------------------------------------------------------------
    def demonstrator_paths(self, demo: Demonstration) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """The demonstrator's wrists relative to its shoulders, in its body frame, scaled to the model.

        Returns:
            Per arm, ``p_shoulder_wrist (T, 3)`` [m] and the elbow's swivel ``(T,)`` [rad] about that
            wrist (NaN where the demonstration has no elbow).
        """
        paths, elbows = self._body_arms(demo)
        return paths, {side: _elbow_swivel(elbows[side], p) for side, p in paths.items()}

    def _body_arms(self, demo: Demonstration) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Per arm, the scaled ``p_shoulder_wrist (T, 3)`` [m] and the elbow ``p_shoulder_elbow (T, 3)``
        (unscaled; NaN where the demonstration has no elbow), body frame."""
        assert isinstance(self.demonstrator, Robot)  # set in __post_init__
        R_world_body, _ = demo.body_frames()
        paths: dict[str, np.ndarray] = {}
        elbows: dict[str, np.ndarray] = {}
        for side in self.arms:
            shoulder = demo[f"{side}_shoulder"]
            wrist = demo[f"{side}_wrist"]
            # body axes: a person who turns or leans keeps its arms where they are relative to itself
            p_body = np.einsum("tji,tj->ti", R_world_body, wrist - shoulder)
            upper, fore = demo.arm_lengths(side)
            arm = self.demonstrator.arms[side]
            paths[side] = p_body * ((arm.upper_arm_length + arm.forearm_length) / (upper + fore))
            if f"{side}_elbow" in demo.names:
                elbows[side] = np.einsum("tji,tj->ti", R_world_body, demo[f"{side}_elbow"] - shoulder)
            else:
                elbows[side] = np.full(p_body.shape, np.nan)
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
        self, demo: Demonstration, q_start: np.ndarray | None = None
    ) -> tuple[JointTrajectory, RetargetReport]:
        """Retarget one demonstration.

        Args:
            demo: the demonstration (world frame, metres).
            q_start: the robot's configuration before the first frame (default: its neutral posture).

        Returns:
            The joint trajectory (at the demonstration's time stamps) and the report.
        """
        t0 = time.perf_counter()
        paths, elbows = self._body_arms(demo)
        if self._fitter is not None:
            paths = self._fit(paths, {side: _elbow_swivel(elbows[side], p) for side, p in paths.items()})
        robot = self.imitator
        targets: dict[str, np.ndarray] = {}
        demo_cells: dict[str, np.ndarray] = {}
        imit_cells: dict[str, np.ndarray] = {}
        inside: dict[str, np.ndarray] = {}
        p_target: dict[str, np.ndarray] = {}
        for side, p in paths.items():
            mapped = self._maps[side].map(p, snap=self.snap)
            p_target[side] = mapped.p_shoulder
            inside[side] = mapped.inside
            demo_cells[side] = mapped.demo_cell
            imit_cells[side] = mapped.imit_cell
            targets[side] = robot.arms[side].shoulder + mapped.p_shoulder
        q0 = robot.q_neutral if q_start is None else q_start
        selector = self._selector
        if demo.n_frames > 1:
            step = self.max_swivel_speed * float(np.median(np.diff(demo.time)))
            selector = replace(selector, max_swivel_step=step)  # the same checker: nothing is rebuilt
        # the demonstrator's elbow direction on the robot's own elbow circle (not its swivel angle: where
        # an arm points up, the circles' reference directions of two slightly different wrists differ a lot)
        wanted = {side: _elbow_swivel(elbows[side], p_target[side]) for side in paths} if self.follow_elbow else None
        track = selector.track(targets, q0, swivels=wanted)
        plan = None
        if self.continuity is not None:
            track, plan = self.continuity.plan(selector, targets, track, demo.time, q0, wanted)
        seconds = time.perf_counter() - t0
        status = np.stack([track.status[s] for s in self.arms], axis=1).astype(np.int32)
        trajectory = JointTrajectory.from_configurations(robot, demo.time, track.q, status, arms=self.arms)
        p_robot = {}
        for side in self.arms:
            arm = robot.arms[side]
            wrist, _ = arm.forward_fast(track.q[:, arm.q_index])
            p_robot[side] = wrist - arm.shoulder
        report = RetargetReport(
            robot=robot.name,
            demonstrator=self.demonstrator.name if isinstance(self.demonstrator, Robot) else "",
            mapping=self.mapping,
            snap=self.snap,
            source=demo.source,
            time=np.asarray(demo.time, dtype=float),
            arms=self.arms,
            demonstrator_cells=demo_cells,
            imitator_cells=imit_cells,
            inside=inside,
            status={side: track.status[side].copy() for side in self.arms},
            p_demonstrator=paths,
            p_target=p_target,
            p_robot=p_robot,
            seconds=seconds,
            max_joint_speed=trajectory.max_speed() if len(demo.time) > 1 else 0.0,
            steps=trajectory.steps(robot),
            swivel=dict(track.swivel),
            swivel_wanted=dict(wanted) if wanted is not None else {},
            plan=plan,
        )
        return trajectory, report
