"""Speed of physical execution: simulated seconds per wall-clock second (the real-time factor).

TALOS (``--robot`` to change), fixed base, 240 Hz, position control with the URDF's limits, gravity on,
playing a wrist circle in front of the chest (both arms, from ``PoseSelector.track``, slowed to the
velocity limits) with its approach, hold and return to neutral. Measured with and without self-collision
(contacts read every step), best of ``--repeats`` runs:

- the physics loop alone (``Execution.real_time_factor``: command, step, read the state, read contacts);
- the whole :func:`kinretarget.sim.execute` call (also the trajectory set-up and the report: forward
  kinematics, events), and the cost of one bare ``pybullet.stepSimulation`` for reference.

Goals: >= 5x real time without self-collision, >= 2x with it. Loading the model is timed apart.

Run: ``python benchmarks/bench_sim.py [--robot talos] [--seconds 10] [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import pybullet as pb

import kinretarget as kr
from kinretarget.poses import PoseSelector
from kinretarget.sim import PositionControl, Simulation, execute
from kinretarget.trajectory import JointTrajectory

GOALS = {False: 5.0, True: 2.0}  # real-time factor, by self-collision


def circle(robot: kr.Robot, seconds: float) -> JointTrajectory:
    """Both wrists circling in front of the chest for about ``seconds`` (30 fps), within the velocity limits."""
    frames = max(2, round(30 * seconds))
    t = np.arange(frames) / 30.0
    angle = 2.0 * np.pi * t / t[-1]
    paths = {}
    for side, arm in robot.arms.items():
        reach, sign = arm.reach[1], (1.0 if side == "left" else -1.0)
        centre = arm.shoulder + reach * np.array([0.5, -0.1 * sign, -0.35])
        paths[side] = centre + 0.1 * reach * np.stack([np.zeros(frames), sign * np.cos(angle), np.sin(angle)], 1)
    track = PoseSelector(robot).track(paths, robot.q_neutral)
    traj = JointTrajectory.from_configurations(robot, t, track.q, track.status)
    limits = np.array(
        [robot.model.velocityLimit[robot.model.joints[robot.joint_id(n)].idx_v] for n in traj.joint_names]
    )
    speed = np.abs(np.diff(traj.positions, axis=0)) / np.diff(t)[:, None]
    scale = max(1.0, float((speed / limits).max()))
    return JointTrajectory(t * scale, traj.joint_names, traj.positions, traj.robot, traj.arms, traj.status)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robot", default="talos")
    parser.add_argument("--seconds", type=float, default=10.0, help="trajectory length before slowing [s]")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    robot = kr.load_robot(args.robot)
    traj = circle(robot, args.seconds)
    print(
        f"{args.robot}: fixed base, 240 Hz, position control, gravity on; trajectory {traj.time[-1]:.1f} s "
        f"({traj.n_frames} frames, {len(traj.joint_names)} joints) + 1.25 s approach/hold + 1 s return"
    )
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()}")
    for self_collision in (False, True):
        t0 = time.perf_counter()
        sim = Simulation(robot, base="fixed", self_collision=self_collision)
        load = time.perf_counter() - t0
        loop, whole, sim_time, feasible = 0.0, np.inf, 0.0, True
        try:
            for _ in range(args.repeats):
                sim.reset()
                t0 = time.perf_counter()
                report = execute(sim, traj, PositionControl())
                elapsed = time.perf_counter() - t0
                whole = min(whole, elapsed)
                loop = max(loop, report.real_time_factor)
                sim_time = report.simulated_time
                feasible = feasible and report.feasible
            n = 480
            t0 = time.perf_counter()
            for _ in range(n):
                pb.stepSimulation(physicsClientId=sim.client)
            step_us = (time.perf_counter() - t0) / n * 1e6
        finally:
            sim.close()
        goal = GOALS[self_collision]
        rtf_whole = sim_time / whole
        print(
            f"self-collision {'on ' if self_collision else 'off'}: load {load:.2f} s; physics loop {loop:.1f}x real "
            f"time, whole execute {rtf_whole:.1f}x ({sim_time:.1f} s simulated in {whole:.2f} s); bare step "
            f"{step_us:.0f} us; goal >= {goal:g}x: ratio {rtf_whole / goal:.2f} "
            f"({'met' if rtf_whole >= goal else 'NOT met'}){'' if feasible else ' [report: not feasible]'}"
        )


if __name__ == "__main__":
    main()
