"""How much of the effort limits a motion may use: feasibility in PyBullet against the time it takes.

Every clip (the bundled CMU clip and the Bandai gestures in ``../shared/data``) is retargeted once with the
default planner, then made executable (:func:`kinretarget.executable.make_executable`) with each setting
of ``effort_fraction`` (the share of the URDF effort limits the retimed motion may need),
``bridge_fraction`` (the peak speed of a bridged jump, as a share of the velocity limits) and
``hold_fraction`` (the share of the effort limits gravity alone may take; ``none``: poses not checked
against gravity), and executed
in PyBullet (fixed base, position control, self-collision). The baseline is the motion retimed to the
velocity limits only (jumps bridged and moves repaired, but no torque bound and no margin from the position
limits), measured in the same run.
Printed per robot and setting: clips feasible, contacts, limit violations, worst joint RMS (median, max)
and largest joint error [rad], and how long the motions last against the demonstrations; then each clip
that failed, with its first contact or limit violation.

Run: ``python benchmarks/bench_executable.py [--robots hoap g1] [--efforts 0.25 0.5 0.75 1.0]
[--bridges 0.5 1.0] [--holds 0.8 none] [--split all|eval|dev] [--clips N] [--no-baseline]``.
"""

from __future__ import annotations

import argparse

import numpy as np
from bench_continuity import clips
from bench_ik import machine

import kinretarget as kr
from kinretarget.bridges import bridge_jumps
from kinretarget.errors import RobotModelError
from kinretarget.executable import make_executable
from kinretarget.retarget import Retargeter
from kinretarget.sim import Execution, PositionControl, Simulation, execute
from kinretarget.transitions import repair_transitions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["hoap", "g1"])
    parser.add_argument("--efforts", nargs="+", type=float, default=[0.25, 0.5, 0.75, 1.0])
    parser.add_argument("--bridges", nargs="+", type=float, default=[0.5])
    parser.add_argument("--holds", nargs="+", default=["0.8"], help="hold_fraction values, or none")
    parser.add_argument("--no-baseline", action="store_true", help="skip the velocity-only baseline")
    parser.add_argument("--split", choices=["all", "eval", "dev"], default="all")
    parser.add_argument("--clips", type=int, default=None, help="only the first N clips (a quick check)")
    args = parser.parse_args()
    print(f"machine: {machine()}")
    demos = clips(args.split)[: args.clips]
    print(f"{len(demos)} clips, split {args.split}\n")
    for name in args.robots:
        robot = kr.load_robot(name)
        retargeter = Retargeter(robot)
        plans = [retargeter.retarget(d)[0] for d in demos]
        demo_time = sum(float(d.time[-1] - d.time[0]) for d in demos)
        try:
            sim = Simulation(robot, base="fixed", self_collision=True)
        except RobotModelError:  # massless moving links (icub, the human model)
            sim = Simulation(robot, base="fixed", self_collision=True, repair_inertia=True)
        holds = [None if h == "none" else float(h) for h in args.holds]
        settings: list[tuple[str, float | None, float, float | None]] = []
        if not args.no_baseline:
            settings.append(("velocity only", None, 0.5, None))
        settings += [
            (f"effort {e:g}, bridge {b:g}, hold {h if h is not None else 'none'}", e, b, h)
            for h in holds
            for b in args.bridges
            for e in args.efforts
        ]
        with sim:
            checker, control = sim.collision_checker(), PositionControl()
            for label, effort, bridge, hold in settings:
                feasible = contacts = violations = 0
                rms, worst, motion_time = [], [], 0.0
                failures: list[str] = []
                for demo, plan in zip(demos, plans, strict=True):
                    if effort is None:
                        traj = bridge_jumps(plan, robot, checker)[0]
                        traj = repair_transitions(traj, robot, checker)[0].retimed_to_limits(robot)
                    else:
                        traj = make_executable(
                            plan, robot, checker, effort_fraction=effort, bridge_fraction=bridge, hold_fraction=hold
                        )[0]
                    motion_time += float(traj.time[-1] - traj.time[0])
                    sim.reset()
                    ex = execute(sim, traj, control)
                    feasible += bool(ex.feasible)
                    contacts += len(ex.contacts)
                    violations += len(ex.limit_violations)
                    rms.append(float(ex.joint_rms.max()))
                    worst.append(float(ex.joint_max.max()))
                    if not ex.feasible:
                        failures.append(_failure(demo.source, ex))
                print(
                    f"{name:6} {label:36} {feasible:4d} / {len(plans)} feasible, {contacts:4d} contacts, "
                    f"{violations:4d} limit violations; worst joint RMS median {np.median(rms):.4f} max "
                    f"{max(rms):.4f} rad; largest error {max(worst):.3f} rad; motion {motion_time / demo_time:.2f} x "
                    "the demonstrations",
                    flush=True,
                )
                for line in failures:
                    print(f"         {line}")
        print()


def _failure(source: str, ex: Execution) -> str:
    """One line for a clip that failed: its name and its first contact or limit violation."""
    clip = source.rsplit("/", 1)[-1]
    if ex.contacts:
        c = ex.contacts[0]
        what = f"{len(ex.contacts)} contacts, first {c.link_a}/{c.link_b} {c.penetration * 1e3:.3f} mm in the {c.phase}"
    elif ex.limit_violations:
        v = ex.limit_violations[0]
        what = f"{len(ex.limit_violations)} limit violations, first {v.joint} {v.value - v.limit:+.3f} rad"
    else:
        what = "a fall"
    return f"{clip}: {what}"


if __name__ == "__main__":
    main()
