"""The ``kinretarget`` command.

- ``kinretarget robots``: the arm table of every bundled robot;
- ``kinretarget ik ROBOT SIDE X Y Z``: one wrist target through the elbow-circle IK;
- ``kinretarget retarget INPUT --robot NAME``: a motion-capture file to a joint trajectory, a report and
  a plot of the hand paths (``--simulate``: then executed in PyBullet);
- ``kinretarget simulate TRAJECTORY.npz``: a trajectory executed in PyBullet, with its report and plot;
- ``kinretarget demo``: what ``make demo`` runs (the bundled CMU clip, retargeted and executed).

Errors are one line (``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from kinretarget.errors import KinRetargetError
from kinretarget.robots import Robot, list_robots, load_robot
from kinretarget.trajectory import JointTrajectory


def arm_table(robots: Sequence[Robot]) -> str:
    """One line per arm: joints, wrist frame, lengths [m], offsets, reach [m]."""
    header = (
        "robot",
        "arm",
        "joints (3 shoulder + elbow)",
        "wrist frame",
        "upper",
        "fore",
        "elbow off",
        "shoulder",
        "reach",
    )
    rows = []
    for robot in robots:
        for side, arm in robot.arms.items():
            rows.append(
                (
                    robot.name,
                    side,
                    ", ".join(arm.joint_names),
                    arm.wrist_frame,
                    f"{arm.upper_arm_length:.3f}",
                    f"{arm.forearm_length:.3f}",
                    f"{arm.elbow_offset * 1000:.1f} mm",
                    "spherical" if arm.spherical else f"{arm.shoulder_offset * 1000:.1f} mm",
                    f"{arm.reach[1]:.3f}",
                )
            )
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    right = {4, 5, 6, 7, 8}

    def line(cells: Sequence[str]) -> str:
        return "  ".join(
            c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        )

    return "\n".join([line(header), "-" * (sum(widths) + 2 * (len(widths) - 1)), *(line(r) for r in rows)])


def _cmd_robots(args: argparse.Namespace) -> int:
    print(arm_table([load_robot(n) for n in (args.names or list_robots())]))
    return 0


def _cmd_ik(args: argparse.Namespace) -> int:
    arm = load_robot(args.robot).arm(args.side)
    sol = arm.solve(np.array([args.x, args.y, args.z]), swivel=args.swivel)
    names = sol.status_names() or ["OK"]
    print(f"q = {np.array2string(sol.q, precision=6)} rad  ({', '.join(arm.joint_names)})")
    print(f"elbow = {np.array2string(sol.elbow, precision=4)} m, swivel = {float(sol.swivel):.4f} rad")
    print(f"status: {', '.join(names)}; refinement iterations: {int(sol.iterations)}")
    return 0


def _retarget_files(
    input_path: str | None, robot_name: str, mapping: str, snap: bool, out: Path, skeleton: str | None, progress: bool
) -> tuple[JointTrajectory, Path]:
    """Read, retarget, save (trajectory npz + csv, report json, hand-path plot); print what was written."""
    from kinretarget.io import bundled_clip, read_demonstration
    from kinretarget.retarget import Retargeter
    from kinretarget.viz import plot_hand_paths

    source = bundled_clip() if input_path is None else Path(input_path)
    demo = read_demonstration(source, skeleton)
    if input_path is None:
        demo = demo.slice(1).face_forward()  # frame 0 of the CMU clip is a T-pose
    print(f"read {source.name}: {demo.n_frames} frames at {demo.frame_rate:.0f} fps ({demo.skeleton} skeleton)")
    robot = load_robot(robot_name)
    print(f"building (or loading) the reachable grids of human -> {robot.name} ...", flush=True)
    retargeter = Retargeter(robot, mapping=mapping, snap=snap, progress=progress)
    trajectory, report = retargeter.retarget(demo)
    out.mkdir(parents=True, exist_ok=True)
    stem = out / f"{source.stem}_{robot.name}"
    trajectory.save(stem.with_suffix(".npz"))
    trajectory.save(stem.with_suffix(".csv"))
    report.save_json(stem.parent / f"{stem.name}_report.json")
    plot_hand_paths(report, stem.parent / f"{stem.name}_hands.png")
    print(
        f"retargeted onto {robot.name} with {mapping.upper()}: {report.frames_per_second:,.0f} frames/s, "
        f"inside the reachable space {report.share('inside'):.1%}, alternatives {report.share('alternative'):.1%}, "
        f"held {report.share('held'):.1%}, max joint speed {report.max_joint_speed:.1f} rad/s"
    )
    for suffix in (".npz", ".csv", "_report.json", "_hands.png"):
        print(f"  wrote {stem.parent / (stem.name + suffix)}")
    return trajectory, stem


def _simulate(trajectory: JointTrajectory, robot: Robot, mode: str, gui: bool, stem: Path, slow: bool) -> bool:
    """Execute in PyBullet, write the execution report and plot; print the feasibility summary."""
    from kinretarget.sim import PositionControl, Simulation, SpringDamperControl, execute

    if slow:
        before = float(trajectory.time[-1] - trajectory.time[0])
        trajectory = trajectory.retimed_to_limits(robot)
        after = float(trajectory.time[-1] - trajectory.time[0])
        if after > before:
            print(f"retimed {before:.1f} s -> {after:.1f} s: the steps too fast for a joint's velocity limit slowed")
    with Simulation(robot, base="fixed", self_collision=True, gui=gui) as sim:
        controller = PositionControl() if mode == "position" else SpringDamperControl.from_frequency(sim, 6.0)
        execution = execute(sim, trajectory, controller)
    execution.save_json(stem.parent / f"{stem.name}_execution.json")
    execution.plot(stem.parent / f"{stem.name}_execution.png")
    print(execution.summary())
    print(f"  wrote {stem.parent / (stem.name + '_execution.json')}")
    print(f"  wrote {stem.parent / (stem.name + '_execution.png')}")
    return bool(execution.feasible)


def _cmd_retarget(args: argparse.Namespace) -> int:
    out = Path(args.out)
    trajectory, stem = _retarget_files(
        args.input, args.robot, args.mapping, args.snap, out, args.skeleton, not args.quiet
    )
    if args.simulate:
        _simulate(trajectory, load_robot(args.robot), args.mode, args.gui, stem, args.slow)
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    trajectory = JointTrajectory.load(args.trajectory)
    robot = load_robot(args.robot or trajectory.robot)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    stem = Path(args.out) / Path(args.trajectory).stem
    _simulate(trajectory, robot, args.mode, args.gui, stem, args.slow)
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    print("kinretarget demo: the bundled CMU clip 13_26 ('direct traffic, wave', 120 fps) retargeted onto")
    print(f"{args.robot} with the non-uniform scale mapping, then executed in PyBullet.\n")
    out = Path(args.out)
    trajectory, stem = _retarget_files(None, args.robot, "nusm", False, out, None, True)
    print()
    _simulate(trajectory, load_robot(args.robot), "position", False, stem, True)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="kinretarget", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("robots", help="print the arm table of the bundled robots")
    p.add_argument("names", nargs="*", help="robot names (default: all)")
    p.set_defaults(func=_cmd_robots)
    p = sub.add_parser("ik", help="solve one wrist target with the elbow-circle IK")
    p.add_argument("robot")
    p.add_argument("side")
    p.add_argument("x", type=float, help="wrist target, world frame [m]")
    p.add_argument("y", type=float)
    p.add_argument("z", type=float)
    p.add_argument("--swivel", type=float, default=None, help="swivel angle [rad]; 0 = lowest elbow")
    p.set_defaults(func=_cmd_ik)
    p = sub.add_parser("retarget", help="retarget a motion-capture file (BVH, C3D, npz, csv) onto a robot")
    p.add_argument("input", help="the demonstration file")
    p.add_argument("--robot", default="hoap", help="the imitator (default: hoap)")
    p.add_argument("--mapping", choices=["nusm", "usm"], default="nusm", help="grid mapping (default: nusm)")
    p.add_argument("--snap", action="store_true", help="snap targets to grid cell centres (003's look-up tables)")
    p.add_argument("--skeleton", default=None, help="skeleton preset (default: detected from the joint names)")
    p.add_argument("--out", default="out", help="output folder (default: out)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    _simulation_options(p)
    p.add_argument("--simulate", action="store_true", help="then execute the trajectory in PyBullet")
    p.set_defaults(func=_cmd_retarget)
    p = sub.add_parser("simulate", help="execute a joint trajectory (.npz) in PyBullet")
    p.add_argument("trajectory", help="a trajectory written by `kinretarget retarget` (.npz or .csv)")
    p.add_argument("--robot", default=None, help="the robot (default: the one the trajectory names)")
    p.add_argument("--out", default="out", help="output folder (default: out)")
    _simulation_options(p)
    p.set_defaults(func=_cmd_simulate)
    p = sub.add_parser("demo", help="what `make demo` runs: the bundled clip retargeted and executed")
    p.add_argument("--robot", default="hoap", help="the imitator (default: hoap)")
    p.add_argument("--out", default="out", help="output folder (default: out)")
    p.set_defaults(func=_cmd_demo)
    return parser


def _simulation_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mode", choices=["position", "pd"], default="position", help="joint control in PyBullet")
    p.add_argument("--gui", action="store_true", help="show PyBullet's window")
    p.add_argument(
        "--slow",
        action="store_true",
        help="slow the steps that exceed a joint's velocity limit (the others keep their timing)",
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``kinretarget`` command."""
    args = build_parser().parse_args(argv)
    try:
        code: int = args.func(args)
    except (KinRetargetError, OSError) as exc:
        if args.debug:
            raise
        print(f"kinretarget: error: {exc}", file=sys.stderr)
        return 2
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
