"""Time a joint trajectory so that the robot's joints can follow it: velocity and effort limits.

`JointTrajectory.retimed_to_limits` bounds each joint's speed. A motion at the velocity limits can still be
one no actuator can produce: a G1 arm may turn at 37 rad/s by its URDF, but not start or stop doing so within
a frame on 25 N m, and the torso that holds it is pushed off its own posture by the reaction. :func:`retime`
bounds the joint torques the motion needs as well.

The torques are those of the fixed-base robot following the trajectory as the executor plays it (the
curve of :mod:`kinretarget.interpolation`: C1, monotone between frames, at rest before the first frame and
after the last): at frame ``k`` the curve's velocity and the larger of its one-sided accelerations, and

    tau_k = RNEA(q_k, v_k, a_k) = M(q_k) a_k + C(q_k, v_k) v_k + g(q_k)

(Pinocchio's recursive Newton-Euler algorithm), for every 1-dof joint of the robot, the joints the trajectory
does not move included (they hold the reaction). Slowing a stretch of motion by a factor ``s`` divides
velocities by ``s`` and accelerations by ``s**2``, so its dynamic torque ``tau - g`` by ``s**2``: the time
around frame ``k`` is stretched by

    s_k = sqrt(max_j |tau_kj - g_kj| / (fraction * effort_j - |g_kj|))

where that exceeds 1, spread over a few steps on both sides so that the stretch itself does not accelerate
the joints, and the torques computed again until every frame is inside the bound. A step in which the
curve is faster than the velocity bound (it can reach 1.5 times the step's mean speed, between two frames
at rest) is stretched by the ratio in the same passes. Gravity does not change
with timing: a pose whose gravity torque alone needs more than :data:`STATIC_SHARE` of the bound is reported,
and its motion is bounded by the rest of the full effort limit instead (at least a tenth of the bound).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from kinretarget.errors import InvalidInputError
from kinretarget.interpolation import rates, stamps
from kinretarget.robots import Robot
from kinretarget.trajectory import JointTrajectory

__all__ = [
    "DEFAULT_EFFORT_FRACTION",
    "STATIC_SHARE",
    "Retimer",
    "Retiming",
    "effort_limited_joints",
    "joint_torques",
    "min_jerk",
    "retime",
]

#: The share of each effort limit a retimed motion may need; the rest is left to the controller to correct
#: errors. Chosen on the development clips once the executor played the curve the retiming bounds
#: (:mod:`kinretarget.interpolation`): at 0.75 G1 and iCub were as feasible in PyBullet as at 0.5 (96 of 96
#: and 94 of 96 clips) and G1's motions 12 % shorter; at 1.0 iCub's wrists overshot their limits.
DEFAULT_EFFORT_FRACTION = 0.75

#: A frame is *static* where a joint's gravity torque alone needs more than this share of the effort bound:
#: there timing is not what makes the motion infeasible, and the motion's own torque is bounded by the rest
#: of the full effort limit (at least a tenth of the bound) instead.
STATIC_SHARE = 0.9


@dataclass(frozen=True)
class Retiming:
    """What :func:`retime` did.

    Attributes:
        duration_before, duration_after: the trajectory's duration [s] before and after.
        steps_slowed: steps made longer.
        velocity_ratio: the largest share of a velocity limit, before and after.
        effort_ratio: the largest share of an effort limit the motion needs, before and after.
        effort_joint: the joint of the largest share, before.
        static_frames: frames where a joint's gravity torque alone needs more than :data:`STATIC_SHARE` of
            the effort bound (timing cannot lower it).
        iterations: local stretching passes (then, if the bound was not met, one uniform slowing).
    """

    duration_before: float
    duration_after: float
    steps_slowed: int
    velocity_ratio: tuple[float, float]
    effort_ratio: tuple[float, float]
    effort_joint: str
    static_frames: tuple[int, ...]
    iterations: int

    def then(self, last: Retiming) -> Retiming:
        """One report of this retiming followed by ``last`` (made on its output): from this one's input to
        ``last``'s output (a trajectory retimed again after frames were inserted)."""
        if last is self:
            return self
        return replace(
            last,
            duration_before=self.duration_before,
            steps_slowed=self.steps_slowed,
            velocity_ratio=(self.velocity_ratio[0], last.velocity_ratio[1]),
            effort_ratio=(self.effort_ratio[0], last.effort_ratio[1]),
            effort_joint=self.effort_joint,
            iterations=self.iterations + last.iterations,
        )

    def summary(self) -> dict[str, object]:
        """The figures as plain numbers (for the JSON report)."""
        return {
            "duration_before_s": round(self.duration_before, 4),
            "duration_after_s": round(self.duration_after, 4),
            "steps_slowed": self.steps_slowed,
            "velocity_ratio_before": round(self.velocity_ratio[0], 4),
            "velocity_ratio_after": round(self.velocity_ratio[1], 4),
            "effort_ratio_before": round(self.effort_ratio[0], 4),
            "effort_ratio_after": round(self.effort_ratio[1], 4),
            "effort_joint": self.effort_joint,
            "static_frames": len(self.static_frames),
            "iterations": self.iterations,
        }


def effort_limited_joints(model: pin.Model) -> list[tuple[str, int]]:
    """The 1-dof joints of ``model`` with a finite, positive effort limit: ``(name, velocity index)``, in
    Pinocchio order."""
    return [
        (str(model.names[j]), int(model.joints[j].idx_v))
        for j in range(1, model.njoints)
        if model.joints[j].nv == 1
        and math.isfinite(model.effortLimit[model.joints[j].idx_v])
        and model.effortLimit[model.joints[j].idx_v] > 0.0
    ]


class _Dynamics:
    """The robot's 1-dof joints with an effort limit, and the torques of a trajectory."""

    def __init__(self, robot: Robot, trajectory: JointTrajectory) -> None:
        model = robot.model
        self.robot = robot
        self.data = model.createData()
        ids = [model.getJointId(n) for n in trajectory.joint_names]
        self.v_cols = np.array([model.joints[j].idx_v for j in ids], dtype=np.intp)
        limited = effort_limited_joints(model)
        self.names = tuple(n for n, _ in limited)
        self.rows = np.array([i for _, i in limited], dtype=np.intp)
        self.effort = np.array([model.effortLimit[i] for i in self.rows])
        self.Q = trajectory.configurations(robot)
        self.P = trajectory.positions
        # gravity does not depend on the timing: once, not on every pass of the retiming
        self.gravity = np.array(
            [pin.computeGeneralizedGravity(model, self.data, q)[self.rows] for q in self.Q]
        ).reshape(self.Q.shape[0], self.rows.size)

    def torques(self, time: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per frame, the torque ``(T, m)`` and its gravity part ``(T, m)`` [N m] of the limited joints, and
        per step the peak speed of each joint of the trajectory ``(T-1, n)`` [rad/s]."""
        T = time.size
        played = rates(time, self.P)
        V, A = played.velocity, played.acceleration
        model, data, nv = self.robot.model, self.data, self.robot.model.nv
        tau = np.empty((T, self.rows.size))
        v, a = np.zeros(nv), np.zeros(nv)
        for k in range(T):
            v[self.v_cols] = V[k]
            a[self.v_cols] = A[k]
            tau[k] = pin.rnea(model, data, self.Q[k], v, a)[self.rows]
        return tau, self.gravity, played.peak_speed


def joint_torques(trajectory: JointTrajectory, robot: Robot) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """The joint torques a trajectory needs on the fixed-base robot (see the module docstring).

    Returns:
        The names of the robot's joints with an effort limit, the torque per frame ``(T, m)`` [N m] and each
        torque as a share of its joint's effort limit ``(T, m)``.

    Raises:
        InvalidInputError: the trajectory is for another robot or does not fit its joints.
    """
    dyn = _Dynamics(robot, trajectory)
    tau = dyn.torques(trajectory.time)[0]
    return dyn.names, tau, np.abs(tau) / dyn.effort


def retime(
    trajectory: JointTrajectory,
    robot: Robot,
    *,
    velocity_fraction: float = 1.0,
    effort_fraction: float = DEFAULT_EFFORT_FRACTION,
    spread: int = 3,
    max_iterations: int = 30,
) -> tuple[JointTrajectory, Retiming]:
    """The same poses, with each step made as long as it must be for the robot to follow it.

    No joint moves faster than ``velocity_fraction`` of its velocity limit
    (:meth:`~kinretarget.robots.Robot.velocity_limits`) and no joint with an effort limit needs more than
    ``effort_fraction`` of it (the rest is left to the controller to correct errors). Where gravity alone needs
    nearly all of that (``static_frames``, see :data:`STATIC_SHARE`: the pose, not its timing, is the
    problem) the motion's own torque may use the rest of the full effort limit, and at least a tenth of the
    share.
    Steps that already respect both keep their duration.

    Args:
        trajectory: the motion.
        robot: its robot (the URDF's effort limits and inertias).
        velocity_fraction: share of the velocity limits, in (0, 1].
        effort_fraction: share of the effort limits, in (0, 1].
        spread: a stretch is spread over this many steps on each side of the frame that needs it.
        max_iterations: passes before the rest is met by slowing the whole motion uniformly.

    Returns:
        The retimed trajectory (same poses and status) and the :class:`Retiming` report.

    Raises:
        InvalidInputError: a fraction outside (0, 1], a bad ``spread`` or ``max_iterations``, or a
            trajectory for another robot.
    """
    _check_settings(velocity_fraction, effort_fraction, spread, max_iterations)
    steps = trajectory.steps(robot)  # also checks the robot
    T = trajectory.n_frames
    duration = float(trajectory.time[-1] - trajectory.time[0])
    if T < 2:
        ratio = (0.0, 0.0)
        return trajectory, Retiming(duration, duration, 0, ratio, ratio, "", (), 0)
    dyn = _Dynamics(robot, trajectory)
    h0 = np.diff(trajectory.time)
    h = h0 * np.maximum(1.0, steps.ratio / velocity_fraction)
    bound = effort_fraction * dyn.effort
    speed = velocity_fraction * robot.velocity_limits(trajectory.joint_names)
    tau, grav, _ = dyn.torques(trajectory.time)
    effort_before, joint_before = _largest_share(tau, dyn)
    static = (np.abs(grav) > STATIC_SHARE * bound).any(axis=1)
    h, tau, iterations = _stretch_steps(dyn, trajectory.time[0], h, (bound, speed), spread, max_iterations)
    retimed = JointTrajectory(
        stamps(trajectory.time[0], h),
        trajectory.joint_names,
        trajectory.positions,
        trajectory.robot,
        trajectory.arms,
        trajectory.status,
        trajectory.base,
    )
    after = float((np.abs(tau) / dyn.effort).max()) if dyn.effort.size else 0.0
    return retimed, Retiming(
        duration_before=duration,
        duration_after=float(retimed.time[-1] - retimed.time[0]),
        steps_slowed=int((h > h0 * (1.0 + 1e-9)).sum()),
        velocity_ratio=(float(steps.ratio.max()), float(retimed.steps(robot).ratio.max())),
        effort_ratio=(effort_before, after),
        effort_joint=joint_before,
        static_frames=tuple(int(k) for k in np.flatnonzero(static)),
        iterations=iterations,
    )


class Retimer:
    """:func:`retime` as one step that may run several times (again after frames were inserted), keeping one
    report: ``Retimer(robot, effort_fraction)(trajectory)``; :attr:`report` covers every call.

    Args:
        robot: the robot the trajectories are retimed for.
        effort_fraction: as :func:`retime`.
        prepare: applied to each trajectory before it is retimed (e.g. a cap of the base's speed).
    """

    def __init__(
        self,
        robot: Robot,
        effort_fraction: float = DEFAULT_EFFORT_FRACTION,
        prepare: Callable[[JointTrajectory], JointTrajectory] | None = None,
    ) -> None:
        self.robot = robot
        self.effort_fraction = effort_fraction
        self.prepare = prepare
        self._made: list[Retiming] = []

    def __call__(self, trajectory: JointTrajectory) -> JointTrajectory:
        """``trajectory`` retimed (after ``prepare``)."""
        if self.prepare is not None:
            trajectory = self.prepare(trajectory)
        out, timing = retime(trajectory, self.robot, effort_fraction=self.effort_fraction)
        self._made.append(timing)
        return out

    @property
    def report(self) -> Retiming | None:
        """The retimings made, as one (:meth:`Retiming.then`); None before any."""
        return self._made[0].then(self._made[-1]) if self._made else None


def _check_settings(velocity_fraction: float, effort_fraction: float, spread: int, max_iterations: int) -> None:
    """Refuse the settings of :func:`retime` out of range (``InvalidInputError``)."""
    for label, value in (("velocity_fraction", velocity_fraction), ("effort_fraction", effort_fraction)):
        if not (isinstance(value, int | float) and math.isfinite(value) and 0.0 < value <= 1.0):
            raise InvalidInputError(f"{label} must be in (0, 1], got {value!r}")
    for label, count in (("spread", spread), ("max_iterations", max_iterations)):
        if isinstance(count, bool) or not isinstance(count, int) or count < (0 if label == "spread" else 1):
            raise InvalidInputError(f"{label} must be a {'non-negative' if label == 'spread' else 'positive'} integer")


def _largest_share(tau: np.ndarray, dyn: _Dynamics) -> tuple[float, str]:
    """The largest share of an effort limit that the torques ``tau (T, m)`` [N m] need, and its joint
    (``0.0, ""`` without effort-limited joints)."""
    if not dyn.effort.size:
        return 0.0, ""
    share = np.abs(tau) / dyn.effort
    k, j = np.unravel_index(int(np.argmax(share)), share.shape)
    return float(share[k, j]), dyn.names[j]


def _stretch_steps(
    dyn: _Dynamics,
    t0: float,
    h: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray],
    spread: int,
    max_iterations: int,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Step durations ``h (T-1,)`` [s] stretched until every frame's torque is inside the effort bound ``(m,)``
    [N m] and every step's peak speed inside the speed bound ``(n,)`` [rad/s] of ``bounds`` (module
    docstring): local stretches spread over ``spread`` steps on each side, at most ``max_iterations``
    passes, then the rest by slowing everything uniformly. Returns the durations, the torques ``(T, m)``
    [N m] at them and the passes made."""
    bound, speed = bounds
    settled = False
    iterations = 0
    while True:
        tau, grav, peak = dyn.torques(stamps(t0, h))
        s = _stretch(tau, grav, bound, dyn.effort)
        fast = (peak / speed).max(axis=1) if peak.size else np.ones(0)
        if s.max() <= 1.0 + 1e-3 and (fast.size == 0 or fast.max() <= 1.0 + 1e-3):
            settled = True
        if settled or iterations == max_iterations:
            break
        iterations += 1
        seg = np.maximum(s[:-1], s[1:])  # a step carries the stretch of both its frames
        # a speed is the step's own: stretching it is enough, unlike a torque, which its neighbours share
        h = h * np.maximum(_running_max(seg, spread) if spread else seg, fast)
    if not settled:
        # The local stretches did not settle: slowing everything by the rest divides every dynamic torque
        # by its square and every speed by it, which meets both bounds.
        h = h * max(float(s.max()), float(fast.max()) if fast.size else 1.0, 1.0)
        tau = dyn.torques(stamps(t0, h))[0]
    return h, tau, iterations


def _stretch(tau: np.ndarray, grav: np.ndarray, bound: np.ndarray, effort: np.ndarray) -> np.ndarray:
    """Per frame ``(T,)``: the factor its surrounding time must be stretched by (>= 1)."""
    if bound.size == 0:
        return np.ones(tau.shape[0])
    # Where gravity alone takes (nearly) all of the bound, the pose itself is the problem, not its timing:
    # the motion may use the rest of the full effort limit there, and at least a tenth of the bound.
    g = np.abs(grav)
    heavy = g > STATIC_SHARE * bound
    room = np.where(heavy, np.maximum(effort - g, 0.1 * bound), bound - g)
    need = np.abs(tau - grav) / room
    return np.sqrt(np.maximum(need.max(axis=1), 1.0))


def _running_max(x: np.ndarray, width: int) -> np.ndarray:
    """The maximum of ``x`` over ``width`` neighbours on each side."""
    padded = np.pad(x, width, mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * width + 1)
    return windows.max(axis=1)


def min_jerk(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-jerk profile ``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`` and its derivative ``ds/dτ`` at ``τ`` in [0, 1]."""
    t = np.clip(tau, 0.0, 1.0)
    s = t**3 * (10.0 + t * (-15.0 + 6.0 * t))
    ds = 30.0 * t**2 * (1.0 - t) ** 2
    return s, ds
