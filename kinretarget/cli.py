"""The ``kinretarget`` command.

``kinretarget robots`` prints the arm table of every bundled robot; ``kinretarget ik ROBOT SIDE X Y Z``
solves one wrist target; ``kinretarget demo`` is what ``make demo`` runs.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

import numpy as np

from kinretarget.errors import KinRetargetError
from kinretarget.ik.solution import Status
from kinretarget.robots import Robot, list_robots, load_robot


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


def wave_path(robot: Robot, side: str, n: int = 120) -> np.ndarray:
    """A waving wrist path in front of the shoulder, scaled to the arm: ``(n, 3)`` [m]."""
    arm = robot.arm(side)
    reach = arm.upper_arm_length + arm.forearm_length
    t = np.linspace(0.0, 2.0 * np.pi, n)
    sign = 1.0 if side == "left" else -1.0
    offset = np.stack(
        [
            0.45 * reach + 0.1 * reach * np.sin(2 * t),
            sign * (0.25 * reach + 0.2 * reach * np.sin(t)),
            0.15 * reach * np.cos(t) - 0.1 * reach,
        ],
        axis=1,
    )
    result: np.ndarray = arm.shoulder + offset
    return result


def solve_path(robot: Robot, side: str, path: np.ndarray) -> str:
    """Solve a path frame by frame with the previous solution, and summarise it."""
    arm = robot.arm(side)
    arm.solve(path[0], previous=arm.geometry.q_neutral)  # compile outside the clock (cached on disk)
    t0 = time.perf_counter()
    q_prev = None
    qs = []
    statuses = []
    for p in path:
        sol = arm.solve(p, previous=q_prev)
        q_prev = sol.q
        qs.append(sol.q)
        statuses.append(int(sol.status))
    dt = time.perf_counter() - t0
    q = np.array(qs)
    wrist, _ = arm.forward(q)
    err = np.linalg.norm(wrist - path, axis=1).max()
    jump = np.abs(np.diff(q, axis=0)).max()
    counts: dict[str, int] = {}
    for s in statuses:
        key = "|".join(f.name for f in Status if f and s & f and f.name) or "OK"
        counts[key] = counts.get(key, 0) + 1
    summary = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
    return (
        f"{robot.name} {side} arm: {len(path)} frames in {dt * 1e3:.1f} ms "
        f"({dt / len(path) * 1e6:.1f} us/frame), max FK error {err:.2e} m, "
        f"largest joint step {jump:.3f} rad; frames: {summary}"
    )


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


def _cmd_demo(args: argparse.Namespace) -> int:
    robots = [load_robot(n) for n in list_robots()]
    print("kinretarget demo: the arms of every bundled robot\n")
    print(arm_table(robots))
    print("\nA waving wrist path solved with the analytic elbow-circle IK (swivel from the previous frame;")
    print("the first run compiles the kernels with numba, some seconds, cached afterwards):")
    by_name = {r.name: r for r in robots}
    for name in ("talos", "hoap"):
        for side in ("left", "right"):
            print("  " + solve_path(by_name[name], side, wave_path(by_name[name], side)))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="kinretarget", description=__doc__)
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
    p = sub.add_parser("demo", help="what `make demo` runs")
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``kinretarget`` command."""
    args = build_parser().parse_args(argv)
    try:
        code: int = args.func(args)
    except KinRetargetError as exc:
        print(f"kinretarget: error: {exc}", file=sys.stderr)
        return 2
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
