"""Continuity on real motion capture: joint steps before and after the lookahead plan.

For each robot, over the bundled CMU clip and every Bandai clip in ``../shared/data``: the frame-by-frame
selection (``Retargeter(continuity=None)``, the baseline, measured in the same run) against the default
:class:`~kinretarget.continuity.ContinuityPlanner`:

- joint steps per frame (median, p99, max [rad]), steps larger than 1 rad, steps above a joint's velocity
  limit at the clip's rate, jumps (:func:`~kinretarget.continuity.arm_jumps`) and the clips that have any;
- after local retiming (``JointTrajectory.retimed_to_limits``): steps above a limit (must be 0);
- the swivel's deviation from the demonstrator's elbow direction (median, p95 [deg]);
- invalid frames under exact meshes at zero margin and the joint limits (must be 0);
- time: retargeting with the plan over retargeting without it (interleaved clip by clip, best of two).

Evaluation data: dataset-2 takes 003 and the dataset-1 styles other than ``normal`` are the held-out part
(the planner's settings were chosen on dataset-2 ``wave-both-hands`` takes 001-002 and the CMU clip); the
``--split eval`` option reports that part alone (``--split dev``: the rest, where settings are chosen).

With ``--simulate``, every clip is then made executable as ``kinretarget retarget`` makes it
(:func:`~kinretarget.executable.make_executable`: jumps left bridged, a margin kept from the position
limits, collision-free moves between frames, retimed to the velocity limits and three quarters of the effort limits;
the baseline without the plan: collision-free moves, retimed to the velocity limits) and executed in
PyBullet (fixed base, position control, self-collision on): clips feasible, the worst joint RMS and
largest joint error [rad], contacts and limit violations, and how much longer the motion is than the
demonstration.

Run: ``python benchmarks/bench_continuity.py [--robots hoap g1 talos icub romeo human] [--split all|eval|dev]
[--simulate | --simulate-only] [--clips N]``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from bench_ik import machine
from bench_quality import invalid_poses

import kinretarget as kr
from kinretarget.collision import SelfCollision
from kinretarget.continuity import ContinuityPlanner
from kinretarget.errors import InvalidInputError, RobotModelError
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter, RetargetReport
from kinretarget.trajectory import Demonstration, JointTrajectory

BANDAI = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap" / "bandai"


#: The frame-by-frame retargeting's speed when issue 12 was filed [frames/s]: the issue's "today's retargeting
#: time" (``docs/retargeting.md`` at 7918510~1, ``bench_quality.py``, NUSM, the CMU clip and the 193 Bandai clips).
FILED_FRAMES_PER_S = {"g1": 1785.0, "hoap": 6623.0, "icub": 2717.0, "talos": 1636.0}


def held_out(name: str) -> bool:
    """The evaluation part: dataset-2 take 003, and dataset-1 styles other than normal."""
    if name.startswith("dataset-2"):
        return name.endswith("_003")
    return "_normal_" not in name


def clips(split: str) -> list[Demonstration]:
    """The CMU clip and the Bandai clips of ``split``: ``all``, ``eval`` (:func:`held_out`, without the CMU
    clip) or ``dev`` (the rest: where settings are chosen)."""
    out = [] if split == "eval" else [read_demonstration(bundled_clip())]
    if BANDAI.is_dir():
        files = sorted(BANDAI.glob("dataset-*/*.bvh"))
        keep = {"all": lambda f: True, "eval": lambda f: held_out(f.stem), "dev": lambda f: not held_out(f.stem)}[split]
        out += [read_demonstration(f) for f in files if keep(f)]
    return out


def measure(robot: kr.Robot, rt: Retargeter, demos: list[Demonstration], exact: SelfCollision) -> dict[str, float]:
    rt.retarget(demos[0].slice(0, 40))  # compiled kernels loaded (or compiled) before timing
    steps, dev, seconds = [], [], 0.0
    big = above = above_retimed = jumps = jump_clips = bad = 0
    for demo in demos:
        t0 = time.perf_counter()
        traj, report = rt.retarget(demo)
        seconds += time.perf_counter() - t0
        s = report.steps
        steps.append(s.step)
        big += int((np.abs(np.diff(traj.positions, axis=0)) > 1.0).sum())
        above += int(s.above().size)
        above_retimed += int(traj.retimed_to_limits(robot).steps(robot).above().size)
        j = sum(report.plan.jumps_after.values()) if report.plan is not None else _jumps(robot, traj, report)
        jumps += j
        jump_clips += j > 0
        dev.extend(np.degrees(np.abs(d[np.isfinite(d)])) for d in report.swivel_deviation().values())
        bad += invalid_poses(robot, exact, traj.configurations(robot))
    st = np.concatenate(steps)
    dv = np.concatenate(dev) if dev else np.zeros(1)
    return {
        "median": float(np.median(st)),
        "p99": float(np.percentile(st, 99)),
        "max": float(st.max()),
        "big": big,
        "above": above,
        "retimed": above_retimed,
        "jumps": jumps,
        "jump_clips": jump_clips,
        "dev_median": float(np.median(dv)),
        "dev_p95": float(np.percentile(dv, 95)),
        "invalid": bad,
        "seconds": seconds,
    }


def timing(rts: dict[str, Retargeter], demos: list[Demonstration], repeats: int = 2) -> dict[str, float]:
    """Retargeting time over all clips per retargeter [s]: the retargeters interleaved clip by clip (so that
    the machine's other load falls on both alike), the best of ``repeats`` runs per clip."""
    for rt in rts.values():
        rt.retarget(demos[0].slice(0, 40))  # compiled kernels loaded (or compiled) before timing
    total = dict.fromkeys(rts, 0.0)
    for demo in demos:
        best = dict.fromkeys(rts, np.inf)
        for _ in range(repeats):
            for label, rt in rts.items():
                t0 = time.perf_counter()
                rt.retarget(demo)
                best[label] = min(best[label], time.perf_counter() - t0)
        for label in rts:
            total[label] += best[label]
    return total


def deviations(planned: Retargeter, baseline: Retargeter, demos: list[Demonstration]) -> dict[str, np.ndarray]:
    """The swivel's deviation from the demonstrator's [deg] on every frame and arm, without and with the plan,
    split by where the plan acted: ``inside`` the frames of its windows and ``outside`` them (there the
    plan changes a pose only where the selection resumed after a window)."""
    out: dict[str, list[np.ndarray]] = {f"{k}_{w}": [] for k in ("none", "plan") for w in ("inside", "outside")}
    for demo in demos:
        runs = {"none": baseline.retarget(demo)[1], "plan": planned.retarget(demo)[1]}
        plan = runs["plan"].plan
        for side in runs["plan"].swivel_wanted:
            inside = np.zeros(demo.n_frames, dtype=bool)
            for a, b in plan.windows.get(side, []) if plan is not None else []:
                inside[a:b] = True
            for label, report in runs.items():
                d = np.degrees(np.abs(report.swivel_deviation()[side]))
                for where, mask in (("inside", inside), ("outside", ~inside)):
                    out[f"{label}_{where}"].append(d[mask & np.isfinite(d)])
    return {k: np.concatenate(v) if v else np.zeros(0) for k, v in out.items()}


def _jumps(robot: kr.Robot, traj: JointTrajectory, report: RetargetReport) -> int:
    """Jumps of a trajectory made without a plan, by the planner's own definition."""
    from kinretarget.continuity import ContinuityPlanner, arm_jumps

    p = ContinuityPlanner()
    n = 0
    for side in report.arms:
        arm = robot.arms[side]
        Q = traj.configurations(robot)[:, arm.q_index]
        targets = arm.shoulder + report.p_target[side]
        limits = robot.velocity_limits(arm.joint_names)
        n += int(arm_jumps(arm, limits, Q, targets, traj.time, p.hand_factor, p.min_jump, p.max_step).sum())
    return n


def simulate(robot: kr.Robot, rt: Retargeter, demos: list[Demonstration], executable: bool) -> dict[str, Any]:
    """Every clip retargeted and executed in PyBullet (see the module docstring): made executable as
    ``kinretarget retarget`` does (``executable``), or, for the baseline, its moves repaired and retimed to
    the velocity limits only."""
    from kinretarget.executable import make_executable
    from kinretarget.sim import Controller, PositionControl, Simulation, execute
    from kinretarget.transitions import repair_transitions

    feasible = contacts = violations = 0
    rms, worst, seconds, demo_time, motion_time = [], [], 0.0, 0.0, 0.0
    try:
        sim = Simulation(robot, base="fixed", self_collision=True)
    except RobotModelError:  # icub's URDF has massless moving links (see docs/simulation.md)
        sim = Simulation(robot, base="fixed", self_collision=True, repair_inertia=True)
    with sim:
        try:
            control: Controller = PositionControl()
            control.bind(sim)
        except InvalidInputError as exc:  # romeo's fingers have no effort limit
            return {"error": str(exc).split(";")[0]}
        checker = sim.collision_checker()
        for demo in demos:
            traj, _ = rt.retarget(demo)
            if executable:
                traj, _ = make_executable(traj, robot, checker)
            else:
                traj = repair_transitions(traj, robot, checker)[0].retimed_to_limits(robot)
            demo_time += float(demo.time[-1] - demo.time[0])
            motion_time += float(traj.time[-1] - traj.time[0])
            sim.reset()
            t0 = time.perf_counter()
            ex = execute(sim, traj, control)
            seconds += time.perf_counter() - t0
            feasible += bool(ex.feasible)
            contacts += len(ex.contacts)
            violations += len(ex.limit_violations)
            rms.append(float(ex.joint_rms.max()))
            worst.append(float(ex.joint_max.max()))
    return {
        "feasible": feasible,
        "clips": len(demos),
        "contacts": contacts,
        "violations": violations,
        "rms_median": float(np.median(rms)),
        "rms_max": float(np.max(rms)),
        "max_error": float(np.max(worst)),
        "seconds": seconds,
        "slowdown": motion_time / demo_time,
        "control": type(control).__name__,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["hoap", "g1", "talos", "icub", "romeo", "human"])
    parser.add_argument("--split", choices=["all", "eval", "dev"], default="all")
    parser.add_argument("--simulate", action="store_true", help="also execute every planned clip in PyBullet")
    parser.add_argument("--clips", type=int, default=None, help="only the first N clips (a quick check)")
    parser.add_argument("--simulate-only", action="store_true", help="only the PyBullet part (implies --simulate)")
    parser.add_argument("--no-baseline", action="store_true", help="in PyBullet, only the planned clips")
    parser.add_argument("--cost-only", action="store_true", help="only the plan's cost (retargeting time)")
    parser.add_argument(
        "--deviation-only", action="store_true", help="only the swivel deviation, inside and outside the windows"
    )
    parser.add_argument("--max-step", type=float, default=None, help="the planner's max_step [rad]")
    parser.add_argument("--deviation-weight", type=float, default=None, help="the planner's deviation_weight")
    args = parser.parse_args()
    planner = {
        k: v for k, v in (("max_step", args.max_step), ("deviation_weight", args.deviation_weight)) if v is not None
    }
    print(f"machine: {machine()}; planner {ContinuityPlanner(**planner)}")
    demos = clips(args.split)[: args.clips]
    bandai = "" if BANDAI.is_dir() else " (../shared/data absent: CMU clip only)"
    print(f"{len(demos)} clips, {sum(d.n_frames for d in demos)} frames, split {args.split}{bandai}\n")
    header = (
        f"{'robot':6} {'plan':6} {'median':>7} {'p99':>6} {'max':>6} {'>1rad':>6} {'>limit':>7} {'retimed':>8} "
        f"{'jumps':>6} {'clips':>6} {'dev med':>8} {'dev p95':>8} {'invalid':>8} {'time [s]':>9}"
    )
    print(header)
    print("-" * len(header))
    for name in args.robots:
        robot = kr.load_robot(name)
        exact = SelfCollision.exact(robot)
        planned = Retargeter(robot, continuity=ContinuityPlanner(**planner))
        baseline = replace(planned, continuity=None)
        if args.cost_only:
            seconds = timing({"none": baseline, "plan": planned}, demos)
            frames = sum(d.n_frames for d in demos)
            per_frame = (seconds["plan"] - seconds["none"]) / frames
            filed = FILED_FRAMES_PER_S.get(name)
            against = "" if filed is None else f", {per_frame * filed:.0%} of the retargeting time when filed"
            print(
                f"{name:6} retargeting {seconds['none']:.2f} s without the plan ({frames / seconds['none']:,.0f} "
                f"frames/s), {seconds['plan']:.2f} s with it ({frames / seconds['plan']:,.0f} frames/s): the plan "
                f"costs {seconds['plan'] / seconds['none'] - 1.0:+.0%} of this run's frame-by-frame time, "
                f"{per_frame * 1e6:.0f} us per frame{against}",
                flush=True,
            )
            continue
        if args.deviation_only:
            dev = deviations(planned, baseline, demos)
            for where in ("inside", "outside"):
                cells = []
                for label in ("none", "plan"):
                    d = dev[f"{label}_{where}"]
                    cells.append(f"{np.median(d):.1f} / {np.percentile(d, 95):.1f}" if d.size else "-")
                n = dev[f"plan_{where}"].size
                print(
                    f"{name:6} deviation [deg] {where:7} the windows ({n:6d} arm-frames): median / p95 "
                    f"{cells[0]} without the plan, {cells[1]} with it",
                    flush=True,
                )
            continue
        if not args.simulate_only:
            rows = {"none": measure(robot, baseline, demos, exact), "plan": measure(robot, planned, demos, exact)}
            for label, seconds in timing({"none": baseline, "plan": planned}, demos).items():
                rows[label]["seconds"] = seconds
            for label, m in rows.items():
                print(
                    f"{name:6} {label:6} {m['median']:7.3f} {m['p99']:6.3f} {m['max']:6.2f} {m['big']:6d} "
                    f"{m['above']:7d} {m['retimed']:8d} {m['jumps']:6d} {m['jump_clips']:6d} "
                    f"{m['dev_median']:8.1f} {m['dev_p95']:8.1f} {m['invalid']:8d} {m['seconds']:9.1f}"
                )
            ratio = rows["plan"]["seconds"] / rows["none"]["seconds"] - 1.0
            print(f"{name:6} the plan costs {ratio:+.0%} of the frame-by-frame retargeting time", flush=True)
        if args.simulate or args.simulate_only:
            runs = (("none", replace(planned, continuity=None)), ("plan", planned))
            for label, rt in runs[1:] if args.no_baseline else runs:
                m = simulate(robot, rt, demos, executable=label == "plan")
                if "error" in m:
                    print(f"{name:6} PyBullet: not executed with position control: {m['error']}", flush=True)
                    break
                print(
                    f"{name:6} {label:4} PyBullet ({m['control']}): {m['feasible']} of {m['clips']} clips feasible, "
                    f"{m['contacts']} contacts, {m['violations']} limit violations; worst joint RMS median "
                    f"{m['rms_median']:.4f} rad, max {m['rms_max']:.4f} rad; largest joint error "
                    f"{m['max_error']:.3f} rad; the motion lasts {m['slowdown']:.2f} x the demonstrations "
                    f"({m['seconds']:.0f} s)",
                    flush=True,
                )
        print()


if __name__ == "__main__":
    main()
