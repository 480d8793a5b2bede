"""``kinretarget retarget --body whole``: the whole body of a clip onto a robot with legs."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

from kinretarget.outputs import OutputSet

if TYPE_CHECKING:
    from kinretarget.body.report import WholeBodyReport
    from kinretarget.demonstration import Demonstration
    from kinretarget.options import MappingName
    from kinretarget.robots import Robot
    from kinretarget.trajectory import JointTrajectory

__all__ = ["WHOLE_BODY_SUFFIXES", "retarget_whole_body", "simulate_whole_body", "write_whole_body"]

#: The files of a whole-body clip: trajectory (format 2, with the base), report, joints and balance plots.
WHOLE_BODY_SUFFIXES = (".npz", ".csv", "_report.json", "_joints.png", "_balance.png")


def _joint_groups(robot: Robot) -> dict[str, list[str]]:
    """The plot's panels: each leg (hip, knee, ankle joints), then each arm."""
    groups = {f"{side} leg": [*leg.joints, *leg.ankle_joints] for side, leg in robot.spec.legs.items()}
    groups.update({f"{side} arm": list(arm.joints) for side, arm in robot.spec.arms.items()})
    return groups


def write_whole_body(
    trajectory: JointTrajectory, report: WholeBodyReport, robot: Robot, out: Path, stem: str
) -> OutputSet:
    """The files of :data:`WHOLE_BODY_SUFFIXES`, written as one set."""
    from kinretarget.viz import plot_balance, plot_joints

    with OutputSet(out, stem) as files:
        trajectory.save(files.path(".npz"))
        trajectory.save(files.path(".csv"))
        report.save_json(files.path("_report.json"))
        plot_joints(trajectory, robot, files.path("_joints.png"), _joint_groups(robot))
        if report.balance is not None:
            plot_balance(report.balance, files.path("_balance.png"), time=trajectory.time, title=stem)
    return files


def _summary_lines(report: WholeBodyReport) -> list[str]:
    s = report.summary()
    skate = ", ".join(f"{side} {v:.2f}" for side, v in s["skating_mm_per_stance_frame"].items())
    stance = ", ".join(f"{side} {v:.0%}" for side, v in s["stance_share"].items())
    lines = [
        f"whole body in {report.seconds:.2f} s ({report.frames_per_second:,.0f} frames/s): scale {s['scale']:.3f}, "
        f"stance {stance}; frames in self-collision {s['invalid_frames']}, held {s['held_frames']}",
        f"feet: skating {skate} mm per stance frame, deepest below the floor {s['penetration_mm']:.1f} mm; pelvis "
        f"lowered in {s['pelvis_lowered_mm']['share']:.0%} of frames (at most {s['pelvis_lowered_mm']['max']:.0f} mm)",
        f"legs: alternatives on the knee circle {s['leg_share_alternative']:.1%}, held {s['leg_share_held']:.1%}",
    ]
    if "balance" in s:
        b = s["balance"]
        lines.append(
            f"balance: centre of mass over the support polygon in {b['inside']:.0%} of supported frames "
            f"(median margin {1000 * b['median_margin']:.0f} mm, least {1000 * b['min_margin']:.0f} mm)"
        )
    return lines


def simulate_whole_body(trajectory: JointTrajectory, robot: Robot, stem: Path) -> bool:
    """Execute with the base driven along the plan, then with a free base; print both summaries and write
    them (``<stem>_execution.json``). Returns whether the kinematic-base execution is feasible."""
    import json

    from kinretarget.atomic import atomic_write_text
    from kinretarget.sim import execute_whole_body

    results = {}
    for base in ("kinematic", "free"):
        execution = execute_whole_body(robot, trajectory, base=base, repair_inertia=True)
        print(f"PyBullet, {base} base:")
        print(execution.summary())
        results[base] = {"feasible": execution.feasible, "failures": list(execution.failures())}
    path = atomic_write_text(Path(f"{stem}_execution.json"), json.dumps(results, indent=1))
    print(f"  wrote {path}")
    return bool(results["kinematic"]["feasible"])


def retarget_whole_body(
    demo: Demonstration, source: Path, robot: Robot, out: Path, *, mapping: MappingName, snap: bool, progress: bool
) -> tuple[JointTrajectory, Path]:
    """Retarget the whole body of ``demo`` onto ``robot``, write the files, print what was done.

    Raises:
        InvalidInputError: the robot has no legs or a fixed base, or the clip has no leg keypoints.
    """
    from kinretarget.body.retarget import WholeBodyRetargeter
    from kinretarget.retarget import Retargeter

    print(f"building (or loading) the reachable grids of human -> {robot.name} ...", flush=True)
    t0 = time.perf_counter()
    retargeter = WholeBodyRetargeter(Retargeter(robot, mapping=mapping, snap=snap, progress=progress))
    print(f"retargeter ready in {time.perf_counter() - t0:.1f} s; kernels in {retargeter.arms.warm_up():.1f} s")
    trajectory, report = retargeter.retarget(demo)
    for line in _summary_lines(report):
        print(line)
    stem = f"{source.stem}_{robot.name}_whole"
    files = write_whole_body(trajectory, report, robot, out, stem)
    for suffix in WHOLE_BODY_SUFFIXES:
        if files.final(suffix).exists():
            print(f"  wrote {files.final(suffix)}")
    return trajectory, out / stem
