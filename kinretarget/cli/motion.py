"""The commands of the robots and their motion: ``robots``, ``ik``, ``retarget``, ``simulate``, ``demo``."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from kinretarget.batch.pipeline import Retargeted
from kinretarget.cli.common import arm_table, robot_from_arg
from kinretarget.options import BODIES, MAPPINGS, MappingName
from kinretarget.robots import Robot, list_robots
from kinretarget.status import PoseStatus
from kinretarget.trajectory import JointTrajectory

if TYPE_CHECKING:
    from kinretarget.demonstration import Demonstration
    from kinretarget.executable import Executable
    from kinretarget.retarget import Retargeter, RetargetReport
    from kinretarget.sim.control import ControlMode
    from kinretarget.timing import Retiming

__all__ = ["add_commands", "simulate_trajectory"]


def _cmd_robots(args: argparse.Namespace) -> int:
    print(arm_table([robot_from_arg(n) for n in (args.names or list_robots())]))
    return 0


def _cmd_ik(args: argparse.Namespace) -> int:
    arm = robot_from_arg(args.robot).arm(args.side)
    sol = arm.solve(np.array([args.x, args.y, args.z]), swivel=args.swivel)
    names = sol.status_names() or ["OK"]
    print(f"q = {np.array2string(sol.q, precision=6)} rad  ({', '.join(arm.joint_names)})")
    print(f"elbow = {np.array2string(sol.elbow, precision=4)} m, swivel = {float(sol.swivel):.4f} rad")
    print(f"status: {', '.join(names)}; refinement iterations: {int(sol.iterations)}")
    lo, hi = arm.reach
    print(
        f"shoulder centre = {np.array2string(arm.shoulder, precision=4)} m (world frame); reach {lo:.3f}-{hi:.3f} m "
        f"from it; target at {float(np.linalg.norm(np.array([args.x, args.y, args.z]) - arm.shoulder)):.3f} m"
    )
    return 0


def _print_steps(report: RetargetReport) -> None:
    """The joint steps of a retargeted clip against the velocity limits, and what the continuity plan did;
    a warning where a jump is left."""

    steps = report.steps.summary()
    if not steps["steps"]:
        return
    above = ", ".join(f"{name} {n}" for name, n in sorted(steps["joints_above_limit"].items()))
    print(
        f"joint steps: median {steps['median_step_rad']:.3f} rad, max {steps['max_step_rad']:.3f} rad "
        f"({steps['max_ratio']:.2f} x the velocity limit of {steps['max_ratio_joint']}); "
        f"{steps['frames_above_limit']} of {steps['steps']} steps above a limit" + (f" ({above})" if above else "")
    )
    if report.plan is not None:
        before, after = report.plan.jumps_before, report.plan.jumps_after
        print(
            f"continuity plan: {sum(before.values())} jumps between valid frames, {sum(after.values())} left, "
            f"{sum(len(w) for w in report.plan.windows.values())} windows planned with lookahead"
        )
        for side, n in after.items():
            if n:
                frames = np.flatnonzero(report.status[side] & int(PoseStatus.JUMPED))
                shown = ", ".join(str(int(f)) for f in frames[:8]) + (" ..." if frames.size > 8 else "")
                print(
                    f"warning: {side} arm: {n} jumps no valid path avoids (frames {shown}, flagged JUMPED); "
                    "they are bridged by smooth moves checked for collision"
                )


def _read_clip(input_path: str | None, skeleton: str | None) -> tuple[Demonstration, Path]:
    """The demonstration (the bundled clip when no path is given), its leading T-pose dropped; printed."""
    from kinretarget.batch.pipeline import read_clip
    from kinretarget.io import bundled_clip

    source = bundled_clip() if input_path is None else Path(input_path)
    demo, dropped = read_clip(source, skeleton)  # the batch reads each clip with the same call
    note = f"; {dropped} calibration frame(s) at the start dropped" if dropped else ""
    print(f"read {source.name}: {demo.n_frames} frames at {demo.frame_rate:.0f} fps ({demo.skeleton} skeleton){note}")
    return demo, source


def _retargeter(robot: Robot, mapping: MappingName, *, snap: bool, progress: bool) -> Retargeter:
    """The robot's retargeter with its grids built or loaded and its kernels compiled or loaded; timed."""
    from kinretarget.retarget import Retargeter

    print(f"building (or loading) the reachable grids of human -> {robot.name} ...", flush=True)
    t0 = time.perf_counter()
    retargeter = Retargeter(robot, mapping=mapping, snap=snap, progress=progress)
    grids = time.perf_counter() - t0
    print(f"grids ready in {grids:.1f} s; loading the compiled kernels ...", flush=True)
    print(f"kernels ready in {retargeter.warm_up():.1f} s", flush=True)
    return retargeter


def _print_retargeted(report: RetargetReport, robot: Robot, mapping: MappingName) -> None:
    print(
        f"retargeted onto {robot.name} with {mapping.upper()} in {report.seconds:.2f} s "
        f"({report.frames_per_second:,.0f} frames/s, kernels warm), "
        f"inside the reachable space {report.share('inside'):.1%}, alternatives {report.share('alternative'):.1%}, "
        f"held {report.share('held'):.1%}, max joint speed {report.max_joint_speed:.1f} rad/s "
        "at the demonstration's pace"
    )


def _print_made_executable(report: RetargetReport, done: Executable) -> None:
    """What :func:`~kinretarget.executable.make_executable` did, step by step."""
    bridges, off, moves = done.bridges, done.off_limits, done.moves
    failed = f", {len(moves.failed)} NOT (no free path found)" if moves.failed else ""
    print(
        f"moves between frames: {len(moves.colliding)} of {moves.moves} collided, {len(moves.repaired)} replaced by "
        f"collision-free detours ({moves.inserted} frames inserted){failed}"
    )
    _print_steps(report)
    if bridges.bridged or bridges.failed:
        failed = f", {len(bridges.failed)} NOT (no free path found)" if bridges.failed else ""
        print(
            f"jumps left: {len(bridges.bridged)} made smooth moves from rest to rest at half the velocity limits "
            f"({len(bridges.planned)} around the body; {bridges.inserted} frames, {bridges.added_time:.2f} s "
            f"added){failed}"
        )
    holding = done.holding
    if holding is not None and (holding.swivelled or holding.moved or holding.unresolved):
        left = f"; {len(holding.unresolved)} frames found none and kept their pose" if holding.unresolved else ""
        print(
            f"held against gravity within {holding.fraction:.0%} of the effort limits: {holding.swivelled} arm poses "
            f"took another swivel, {holding.moved} moved the wrist by at most {holding.largest_shift:.3f} m{left}"
        )
    if off.moved or off.kept:
        kept = f" ({len(off.kept)} kept: the moved pose collided)" if off.kept else ""
        print(
            f"kept {off.margin:.2f} rad off the position limits: {len(off.moved)} frames moved by at most "
            f"{off.largest_shift:.3f} rad{kept}"
        )
    if done.retiming is not None and done.retiming.steps_slowed:
        print(_retiming_line(done.retiming))
    played = done.played
    if played.grazing:
        left = f"; {len(played.left)} NOT (their straight move collides too)" if played.left else ""
        print(
            f"moves as played between frames: {len(played.grazing)} grazed the body, split onto their straight "
            f"moves ({played.inserted} frames inserted, {played.rounds} rounds){left}"
        )


def _write_retargeted(
    trajectory: JointTrajectory, report: RetargetReport, done: Executable, robot: Robot, out: Path, stem: str
) -> Path:
    """The five files of a retargeted clip, written as one set; returns their common stem (a path)."""
    from kinretarget.batch.pipeline import RETARGET_SUFFIXES, write_retargeted

    files = write_retargeted(Retargeted(trajectory, report, done), robot, out, stem)
    for suffix in RETARGET_SUFFIXES:
        print(f"  wrote {files.final(suffix)}")
    return out / files.stem


def _retarget_files(
    input_path: str | None,
    robot_name: str,
    out: Path,
    *,
    mapping: MappingName,
    snap: bool,
    skeleton: str | None,
    progress: bool,
    retime: bool = True,
) -> tuple[JointTrajectory, Path]:
    """Read, retarget, make executable (:func:`kinretarget.executable.make_executable`; retimed unless
    ``retime`` is false), save (trajectory npz + csv, report json, hand-path and joint plots); print what was
    done and written."""
    from kinretarget.batch.pipeline import retarget_demo

    demo, source = _read_clip(input_path, skeleton)
    robot = robot_from_arg(robot_name)
    # the batch (kinretarget retarget-batch) runs each clip through the same call
    clip = retarget_demo(_retargeter(robot, mapping, snap=snap, progress=progress), demo, keep_time=not retime)
    trajectory, report, done = clip.trajectory, clip.report, clip.done
    _print_retargeted(report, robot, mapping)
    _print_made_executable(report, done)
    print(
        f"trajectory written: {trajectory.n_frames} frames over {trajectory.time[-1] - trajectory.time[0]:.2f} s, "
        f"the fastest step at {trajectory.speed_ratio(robot):.2f} x a joint's velocity limit"
    )
    return trajectory, _write_retargeted(trajectory, report, done, robot, out, f"{source.stem}_{robot.name}")


def _retiming_line(timing: Retiming) -> str:
    from kinretarget.timing import DEFAULT_EFFORT_FRACTION

    static = f"; {len(timing.static_frames)} frames need more for gravity alone" if timing.static_frames else ""
    return (
        f"retimed {timing.duration_before:.2f} s -> {timing.duration_after:.2f} s: {timing.steps_slowed} steps slowed "
        f"to the velocity limits and {DEFAULT_EFFORT_FRACTION:.0%} of the effort limits (the motion needed up to "
        f"{timing.effort_ratio[0]:.2f} x {timing.effort_joint}'s effort, now {timing.effort_ratio[1]:.2f}){static}"
    )


def simulate_trajectory(
    trajectory: JointTrajectory,
    robot: Robot,
    stem: Path,
    *,
    mode: ControlMode,
    gui: bool,
    slow: bool,
    repair_inertia: bool = False,
) -> bool:
    """Execute in PyBullet, write the execution report and plot; print the feasibility summary."""
    from kinretarget.batch.pipeline import execute_trajectory

    execution, timing, files = execute_trajectory(
        trajectory, robot, stem, mode=mode, gui=gui, slow=slow, repair_inertia=repair_inertia
    )
    if timing is not None and timing.steps_slowed:
        print(_retiming_line(timing))
    print(execution.summary())
    print(f"  wrote {files.final('.json')}")
    print(f"  wrote {files.final('.png')}")
    return bool(execution.feasible)


def _cmd_retarget(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if args.body == "whole":
        from kinretarget.cli.body import retarget_whole_body, simulate_whole_body

        demo, source = _read_clip(args.input, args.skeleton)
        robot = robot_from_arg(args.robot)
        whole, stem = retarget_whole_body(
            demo,
            source,
            robot,
            out,
            mapping=args.mapping,
            snap=args.snap,
            progress=not args.quiet,
            keep_time=args.keep_time,
        )
        if args.simulate:
            simulate_whole_body(whole, robot, stem)
        return 0
    trajectory, stem = _retarget_files(
        args.input,
        args.robot,
        out,
        mapping=args.mapping,
        snap=args.snap,
        skeleton=args.skeleton,
        progress=not args.quiet,
        retime=not args.keep_time,
    )
    if args.simulate:
        simulate_trajectory(trajectory, robot_from_arg(args.robot), stem, **_simulation_settings(args))
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    trajectory = JointTrajectory.load(args.trajectory)
    robot = robot_from_arg(args.robot or trajectory.robot)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    stem = Path(args.out) / Path(args.trajectory).stem
    simulate_trajectory(trajectory, robot, stem, **_simulation_settings(args))
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    print("kinretarget demo: the bundled CMU clip 13_26 ('direct traffic, wave', 120 fps) retargeted onto")
    print(f"{args.robot} with the non-uniform scale mapping, then executed in PyBullet.\n")
    out = Path(args.out)
    trajectory, stem = _retarget_files(None, args.robot, out, mapping="nusm", snap=False, skeleton=None, progress=True)
    print()
    robot = robot_from_arg(args.robot)
    simulate_trajectory(trajectory, robot, stem, mode="position", gui=False, slow=False)  # retimed already
    return 0


def add_commands(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """The commands of the robots and their motion: robots, ik, retarget, simulate, demo."""
    p = sub.add_parser("robots", help="print the arm table of the bundled robots")
    p.add_argument("names", nargs="*", help="robot names or spec files (.toml) (default: all bundled)")
    p.set_defaults(func=_cmd_robots)
    p = sub.add_parser("ik", help="solve one wrist target with the elbow-circle IK")
    p.add_argument("robot", help="a bundled robot (kinretarget robots lists them) or a robot spec file (.toml)")
    p.add_argument("side", help="the arm: left or right")
    p.add_argument("x", type=float, help="wrist target x, world frame (forward) [m]")
    p.add_argument("y", type=float, help="wrist target y (left) [m]")
    p.add_argument("z", type=float, help="wrist target z (up) [m]")
    p.add_argument("--swivel", type=float, default=None, help="swivel angle [rad]; 0 = lowest elbow")
    p.set_defaults(func=_cmd_ik)
    _add_retarget(sub)
    p = sub.add_parser("simulate", help="execute a joint trajectory (.npz) in PyBullet")
    p.add_argument("trajectory", help="a trajectory written by `kinretarget retarget` (.npz or .csv)")
    p.add_argument("--robot", default=None, help="the robot (default: the one the trajectory names)")
    p.add_argument("--out", default="out", help="output folder (default: out)")
    _simulation_options(p)
    p.set_defaults(func=_cmd_simulate)
    p = sub.add_parser("demo", help="what `make demo` runs: the bundled clip retargeted and executed")
    p.add_argument(
        "--robot", default="hoap", help="the imitator: a bundled robot or a spec file (.toml) (default: hoap)"
    )
    p.add_argument("--out", default="out", help="output folder (default: out)")
    p.set_defaults(func=_cmd_demo)


def _add_retarget(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("retarget", help="retarget a motion-capture file (BVH, C3D, npz, csv) onto a robot")
    p.add_argument("input", help="the demonstration file")
    p.add_argument(
        "--robot", default="hoap", help="the imitator: a bundled robot or a spec file (.toml) (default: hoap)"
    )
    p.add_argument("--mapping", choices=MAPPINGS, default="nusm", help="grid mapping (default: nusm)")
    p.add_argument(
        "--body",
        choices=BODIES,
        default="arms",
        help="arms: the two arms, the rest at the neutral posture (default); whole: legs, feet on the floor and "
        "the floating base too (robots whose spec has legs)",
    )
    p.add_argument("--snap", action="store_true", help="snap targets to grid cell centres (003's look-up tables)")
    p.add_argument("--skeleton", default=None, help="skeleton preset (default: detected from the joint names)")
    p.add_argument("--out", default="out", help="output folder (default: out)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument(
        "--keep-time",
        action="store_true",
        help="keep the demonstration's time stamps (default: steps too fast or too forceful for a joint are slowed)",
    )
    _simulation_options(p)
    p.add_argument("--simulate", action="store_true", help="then execute the trajectory in PyBullet")
    p.set_defaults(func=_cmd_retarget)


def _simulation_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of :func:`simulate_trajectory` from :func:`_simulation_options`' options."""
    return {"mode": args.mode, "gui": args.gui, "slow": args.slow, "repair_inertia": args.repair_inertia}


def _simulation_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mode", choices=["position", "pd"], default="position", help="joint control in PyBullet")
    p.add_argument("--gui", action="store_true", help="show PyBullet's window")
    p.add_argument(
        "--slow",
        action="store_true",
        help="slow the steps too fast or too forceful for a joint (velocity, three quarters of the effort limits)",
    )
    p.add_argument(
        "--repair-inertia",
        action="store_true",
        help="give links without mass properties a hundredth of the link they carry (the human model, romeo, "
        "icub) instead of refusing the robot",
    )
