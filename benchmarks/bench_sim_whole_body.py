"""Whole-body execution in PyBullet: speed, feet on the ground, and whether a free base stays up.

Per robot (g1, talos, romeo, hoap; ``--robots`` to change), 240 Hz, position control with the URDF's limits,
self-collision on (``--no-self-collision``: off), friction 0.8, three trajectories at 30 frames per second:

- stand: the neutral posture held ``--seconds`` (1 s), the soles on ``z = 0``;
- squat: 0.5 s standing, 1 s down (minimum jerk), 0.5 s at the bottom, 1 s up, 0.5 s standing. Both legs bend
  symmetrically: the hip pitch by ``-α``, the knee by ``2 α``, the ankle pitch by ``-α`` about the world's y
  (``α = --depth`` rad, each joint's sign from its axis at the neutral posture), so the feet stay flat; the
  base is lowered and moved back so that the feet stay where they stood: per frame, Pinocchio's forward
  kinematics with the base at the origin gives the feet's placement, and the base is put where the soles'
  lowest corner (:func:`kinretarget.body.feet.robot_feet`) is on ``z = 0`` and the feet are at their
  standing x;
- lift: the left leg alone bent the same way in 0.5 s, held 1 s, put down in 0.5 s, the base kept where it
  stands: the left foot rises and nothing moves the weight over the right foot (a plan without balance).

With ``--clip`` (the bundled CMU clip 13/26, 3028 frames at 120 fps, or a BVH path; ``--frames A B`` to
keep frames ``A:B`` of the demonstration), a fourth motion, "clip": the demonstration retargeted with
:class:`~kinretarget.body.retarget.WholeBodyRetargeter`, at the demonstration's pace (``--motions`` with no
name leaves the synthetic three out). Printed for it besides the row: the retargeting time, the frames whose
planned joint speed exceeds a velocity limit of the URDF (position control cannot follow them), per foot the
stances (the simulation's, and the demonstrator's of ``report.targets.stance``) with their largest and
median slip and what the plan itself slides there (:attr:`~kinretarget.sim.whole_body_report.Stance.planned_slip`),
the self-contacts and limit violations; ``--summary`` prints each report's ``summary()``.

Each is executed with a kinematic base (driven along the plan) and a free one (only the joints driven).
Printed per run: the real-time factor of the physics loop, the deepest foot penetration and the largest
slip of a stance [mm], the largest joint error [rad], and for the free base whether and when it fell and
its drift from the planned base [mm].

Measured with ``--clip --motions`` (the whole bundled clip, 25.2 s simulated per run; 2 cores, load 1.2-1.7;
2026-12-25, with the swing clearance of :func:`~kinretarget.body.stance.swing_lift`), kinematic base / free
base; self-contacts: episodes; slip: the largest of a stance with the kinematic base (medians left/right),
and the largest the plan itself slides there:

| robot | RT factor     | penetr. | slip [mm] (planned) | joint error max        | self-contacts | free base    |
|-------|---------------|---------|---------------------|------------------------|---------------|--------------|
| g1    | 4.6x / 4.5x   | 1.2 mm  | 108 (42/44) (55)    | 2.71 rad (r. shoulder) | 1 / 92        | falls 1.44 s |
| talos | 3.9x / 4.1x   | 5.1 mm  | 294 (58/68) (184)   | 2.26 rad               | 12 / 16       | falls 0.81 s |
| romeo | 2.8x / 2.6x   | 6.9 mm  | 313 (98/98) (459)   | 4.02 rad               | 34 / 478      | falls 1.27 s |
| hoap  | 14.7x / 13.3x | 0.9 mm  | 104 (28/32) (77)    | 3.17 rad (l. shoulder) | 1 / 89        | falls 3.52 s |

None is feasible. Before the swing clearance (the same day) the largest slips were g1 288, talos 287, romeo
274, hoap 177 mm, most of it the plan's: a swing foot slid along the ground with the demonstrator's. What the
plan still slides is a stance foot turned about the vertical with the demonstrator's foot, and a sole rolling
on its toe or heel (talos' right foot, romeo). The largest joint errors are one-frame jumps of an arm in the
plan. No free base balances (nothing controls it): each falls within the first 3.6 s.

Run: ``python benchmarks/bench_sim_whole_body.py [--robots g1 talos romeo hoap] [--depth 0.5] [--no-self-collision]
[--clip [BVH]] [--frames A B] [--motions [stand squat lift]] [--summary]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import kinretarget as kr
import kinretarget.io as io
from kinretarget.body.feet import robot_feet
from kinretarget.body.retarget import WholeBodyRetargeter
from kinretarget.errors import RobotModelError
from kinretarget.retarget import Retargeter
from kinretarget.sim import BASE_MODES, Simulation, WholeBodyExecution, execute_whole_body
from kinretarget.sim.records import episodes
from kinretarget.timing import min_jerk
from kinretarget.trajectory import JointTrajectory

FPS = 30.0


def _y_axis_joints(robot: kr.Robot, names: tuple[str, ...]) -> list[tuple[str, float]]:
    """The joints of ``names`` turning about the world's y axis at the neutral posture, with the axis' sign."""
    model, data = robot.model, robot.model.createData()
    J = pin.computeJointJacobians(model, data, robot.q_neutral)
    out = []
    for name in names:
        axis_y = float(J[4, model.joints[model.getJointId(name)].idx_v])  # the angular velocity's y, per rad/s
        if abs(axis_y) > 0.9:
            out.append((name, float(np.sign(axis_y))))
    return out


def squat_joints(robot: kr.Robot, depth: float) -> dict[str, float]:
    """Joint values of the bottom of the squat: per leg, hip pitch ``-depth``, knee ``2 depth``, ankle pitch
    ``-depth`` about the world's y [rad] (clipped to the limits)."""
    model, out = robot.model, {}
    for leg in robot.spec.legs.values():
        hip = _y_axis_joints(robot, leg.joints[:3])[0]
        knee = (leg.joints[3], _y_axis_joints(robot, leg.joints[3:])[0][1])
        ankle = _y_axis_joints(robot, leg.ankle_joints)[0]
        for (name, sign), rotation in ((hip, -depth), (knee, 2.0 * depth), (ankle, -depth)):
            i = model.joints[model.getJointId(name)].idx_q
            out[name] = float(np.clip(sign * rotation, model.lowerPositionLimit[i], model.upperPositionLimit[i]))
    return out


def _feet_at_origin(robot: kr.Robot, q: np.ndarray) -> tuple[float, float]:
    """With the base at ``q``'s pose: the soles' lowest height [m] and the feet's mean x [m]."""
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, q)
    soles = [foot.p_world_sole(data.oMf[foot.frame_id]) for foot in robot_feet(robot).values()]
    return min(float(s[:, 2].min()) for s in soles), float(np.mean([s[:, 0].mean() for s in soles]))


def on_the_feet(robot: kr.Robot, time: np.ndarray, Q: np.ndarray) -> JointTrajectory:
    """Configurations ``Q (T, nq)`` with the base moved (not turned) so that the soles stay on ``z = 0`` where
    they stand in the first frame."""
    Q = Q.copy()
    Q[:, :3] = 0.0
    x0 = _feet_at_origin(robot, Q[0])[1]
    for q in Q:
        lowest, x = _feet_at_origin(robot, q)
        q[0], q[2] = x0 - x, -lowest
    return JointTrajectory.from_configurations(robot, time, Q, with_base=True)


def standing(robot: kr.Robot, seconds: float) -> JointTrajectory:
    T = round(seconds * FPS) + 1
    return on_the_feet(robot, np.arange(T) / FPS, np.tile(robot.q_neutral, (T, 1)))


def _bend(robot: kr.Robot, joints: dict[str, float], move: float, hold: float) -> tuple[np.ndarray, np.ndarray]:
    """Stamps and configurations: stand 0.5 s, move the joints to ``joints`` in ``move`` s (minimum jerk),
    hold ``hold`` s, move back in ``move`` s, stand 0.5 s."""
    t = np.arange(round((1.0 + 2.0 * move + hold) * FPS) + 1) / FPS
    s = np.interp(t, [0.5, 0.5 + move, 0.5 + move + hold, 0.5 + 2 * move + hold], [0.0, 1.0, 1.0, 0.0])
    going, back = (t >= 0.5) & (t <= 0.5 + move), (t >= 0.5 + move + hold) & (t <= 0.5 + 2 * move + hold)
    s[going] = min_jerk((t[going] - 0.5) / move)[0]
    s[back] = 1.0 - min_jerk((t[back] - 0.5 - move - hold) / move)[0]
    Q = np.tile(robot.q_neutral, (t.size, 1))
    for name, value in joints.items():
        i = robot.model.joints[robot.model.getJointId(name)].idx_q
        Q[:, i] = robot.q_neutral[i] + s * (value - robot.q_neutral[i])
    return t, Q


def squat(robot: kr.Robot, depth: float) -> JointTrajectory:
    """Stand 0.5 s, down 1 s, hold 0.5 s, up 1 s, stand 0.5 s, the feet kept on the ground."""
    return on_the_feet(robot, *_bend(robot, squat_joints(robot, depth), 1.0, 0.5))


def lift(robot: kr.Robot, depth: float) -> JointTrajectory:
    """The left leg bent as in the squat in 0.5 s, held 1 s, put down in 0.5 s; the base stays: the left foot
    rises, the weight does not move over the right one (no balance)."""
    t, Q = _bend(robot, {n: v for n, v in squat_joints(robot, depth).items() if n in _left_leg(robot)}, 0.5, 1.0)
    Q[:, :7] = standing(robot, 0.0).base[0]  # type: ignore[index]
    return JointTrajectory.from_configurations(robot, t, Q, with_base=True)


def _left_leg(robot: kr.Robot) -> set[str]:
    leg = robot.spec.legs["left"]
    return {*leg.joints, *leg.ankle_joints}


def _simulation(robot: kr.Robot, self_collision: bool) -> tuple[Simulation, str]:
    try:
        return Simulation(robot, base="free", self_collision=self_collision, ground_height=0.0), ""
    except RobotModelError:  # romeo: massless finger links
        sim = Simulation(robot, base="free", self_collision=self_collision, ground_height=0.0, repair_inertia=True)
        return sim, " (repair_inertia)"


def clip(robot: kr.Robot, path: Path, frames: tuple[int, int] | None) -> tuple[JointTrajectory, dict[str, np.ndarray]]:
    """The demonstration at ``path`` (its frames ``frames[0]:frames[1]``) retargeted onto ``robot`` with its
    legs and base, and the demonstrator's stance phases (side -> ``(T,)`` bool)."""
    demo = io.read_demonstration(path)
    if frames is not None:
        demo = demo.slice(*frames)
    trajectory, report = WholeBodyRetargeter(Retargeter(robot, progress=False)).retarget(demo)
    return trajectory, {side: np.asarray(mask, dtype=bool) for side, mask in report.targets.stance.items()}


def speeding(robot: kr.Robot, trajectory: JointTrajectory) -> tuple[int, dict[str, float]]:
    """The frames whose planned speed exceeds a joint's velocity limit, and per such joint its top speed [rad/s]."""
    model, t = robot.model, trajectory.time
    speed = np.abs(np.diff(trajectory.positions, axis=0)) / np.diff(t)[:, None]
    limits = np.array([model.velocityLimit[model.joints[model.getJointId(n)].idx_v] for n in trajectory.joint_names])
    over = speed > limits[None, :]
    joints = {n: float(speed[:, j].max()) for j, n in enumerate(trajectory.joint_names) if over[:, j].any()}
    return int(over.any(axis=1).sum()), joints


def _clip_lines(report: WholeBodyExecution, demo_stance: dict[str, np.ndarray]) -> list[str]:
    """Per foot, the stances and their slips [mm]; the self-contacts and limit violations, by link and joint."""
    out = []
    for side, foot in report.feet.items():
        slips = np.array([s.slip for s in foot.stances]) * 1000.0
        planned = np.array([s.planned_slip for s in foot.stances]) * 1000.0
        demo = len(episodes(demo_stance[side])) if side in demo_stance else 0
        out.append(
            f"{side} foot: {len(foot.stances)} stances (the demonstrator: {demo}), penetration "
            f"{1000 * foot.max_penetration:.1f} mm, slip max {slips.max(initial=0):.0f} median "
            f"{np.median(slips) if slips.size else 0:.0f} mm (planned max {planned.max(initial=0):.0f} median "
            f"{np.median(planned) if planned.size else 0:.0f} mm)"
        )
    pairs = sorted({f"{c.link_a}/{c.link_b}" for c in report.contacts})
    joints = sorted({v.joint for v in report.limit_violations})
    out.append(f"self-contacts: {len(report.contacts)} ({', '.join(pairs) or 'none'})")
    out.append(f"limit violations: {len(report.limit_violations)} ({', '.join(joints) or 'none'})")
    return out


def synthetic(robot: kr.Robot, motions: list[str], seconds: float, depth: float) -> dict[str, JointTrajectory]:
    """The synthetic motions named (``stand``, ``squat``, ``lift``)."""
    out = {}
    for motion in motions:
        out[motion] = (
            standing(robot, seconds) if motion == "stand" else (squat if motion == "squat" else lift)(robot, depth)
        )
    return out


def _row(robot: str, motion: str, report: WholeBodyExecution, wall: float) -> str:
    fell = "-"
    if report.base_mode == "free":
        fell = "stays up" if report.fall is None else f"FELL at {report.fall.time:.2f} s"
    return (
        f"{robot:6s} {motion:6s} {report.base_mode:9s} {report.real_time_factor:6.1f}x {wall:6.1f} s "
        f"{1000 * report.max_penetration:8.1f} {1000 * report.max_slip:8.1f} {report.max_joint_error:8.4f} "
        f"{1000 * report.base_drift:8.0f}  {fell:16s} {'feasible' if report.feasible else 'NOT feasible'}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", nargs="+", default=["g1", "talos", "romeo", "hoap"])
    parser.add_argument("--seconds", type=float, default=1.0, help="standing time [s]")
    parser.add_argument("--depth", type=float, default=0.5, help="squat depth: the hip pitch at the bottom [rad]")
    parser.add_argument("--self-collision", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--motions", nargs="*", default=["stand", "squat", "lift"], choices=["stand", "squat", "lift"])
    parser.add_argument("--clip", nargs="?", const=str(io.bundled_clip()), help="also the retargeted clip (a BVH)")
    parser.add_argument("--frames", nargs=2, type=int, metavar=("A", "B"), help="the clip's frames A:B")
    parser.add_argument("--summary", action="store_true", help="print every report's summary()")
    args = parser.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()}")
    print("robot  motion base      RT factor  wall  penetr.mm  slip mm  joint rad  drift mm  free base        verdict")
    for name in args.robots:
        robot = kr.load_robot(name)
        t0 = time.perf_counter()
        sim, note = _simulation(robot, args.self_collision)
        load = time.perf_counter() - t0
        motions = synthetic(robot, args.motions, args.seconds, args.depth)
        demo_stance: dict[str, np.ndarray] = {}
        if args.clip is not None:
            t0 = time.perf_counter()
            motions["clip"], demo_stance = clip(robot, Path(args.clip), args.frames)
            frames, fast = speeding(robot, motions["clip"])
            print(
                f"{'':24s}{name}: {Path(args.clip).name} retargeted in {time.perf_counter() - t0:.1f} s "
                f"({motions['clip'].n_frames} frames); {frames} frames over a velocity limit: "
                + ", ".join(f"{joint} {speed:.0f} rad/s" for joint, speed in sorted(fast.items()))
            )
        try:
            for motion, trajectory in motions.items():
                for mode in BASE_MODES:
                    t0 = time.perf_counter()
                    report = execute_whole_body(sim, trajectory, base=mode)
                    print(_row(name, motion, report, time.perf_counter() - t0))
                    lines = list(report.failures()) + (_clip_lines(report, demo_stance) if motion == "clip" else [])
                    for line in lines:
                        print(f"{'':24s}{line}")
                    if args.summary:
                        print(report.summary())
        finally:
            sim.close()
        squatting = motions.get("squat")
        drop = "" if squatting is None else f"; the squat lowers the base {1000 * np.ptp(squatting.base[:, 2]):.0f} mm"  # type: ignore[index]
        print(f"{'':24s}{name}: loaded in {load:.1f} s{note}{drop}")


if __name__ == "__main__":
    main()
