"""``kinretarget retarget --body whole``: the whole body of a clip onto a robot with legs."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

from kinretarget.outputs import OutputSet

if TYPE_CHECKING:
    from kinretarget.body.executable import WholeBodyExecutable
    from kinretarget.body.report import WholeBodyReport
    from kinretarget.demonstration import Demonstration
    from kinretarget.options import MappingName
    from kinretarget.robots import Robot
    from kinretarget.trajectory import JointTrajectory

__all__ = ["WHOLE_BODY_SUFFIXES", "retarget_whole_body", "simulate_whole_body", "write_whole_body"]

#: The files of a whole-body clip: trajectory (format 2, with the base), report, joints and balance plots, and
#: what making it executable did (when it was made executable).
WHOLE_BODY_SUFFIXES = (".npz", ".csv", "_report.json", "_joints.png", "_balance.png", "_executable.json")


def _joint_groups(robot: Robot) -> dict[str, list[str]]:
    """The plot's panels: each leg (hip, knee, ankle joints), then each arm."""
    groups = {f"{side} leg": [*leg.joints, *leg.ankle_joints] for side, leg in robot.spec.legs.items()}
    groups.update({f"{side} arm": list(arm.joints) for side, arm in robot.spec.arms.items()})
    return groups


def write_whole_body(
    trajectory: JointTrajectory,
    report: WholeBodyReport,
    robot: Robot,
    out: Path,
    stem: str,
    done: WholeBodyExecutable | None = None,
) -> OutputSet:
    """The files of :data:`WHOLE_BODY_SUFFIXES`, written as one set (``_executable.json`` when ``done``)."""
    import json

    from kinretarget.atomic import atomic_write_text
    from kinretarget.viz import plot_balance, plot_joints

    with OutputSet(out, stem) as files:
        trajectory.save(files.path(".npz"))
        trajectory.save(files.path(".csv"))
        report.save_json(files.path("_report.json"))
        plot_joints(trajectory, robot, files.path("_joints.png"), _joint_groups(robot))
        if report.balance is not None:
            # the balance is per retargeted frame, at the demonstration's time stamps
            plot_balance(report.balance, files.path("_balance.png"), time=report.targets.time, title=stem)
        if done is not None:
            atomic_write_text(files.path("_executable.json"), json.dumps(done.summary(), indent=1))
    if done is None:  # a previous run's would describe another trajectory
        files.final("_executable.json").unlink(missing_ok=True)
    return files


def _summary_lines(report: WholeBodyReport) -> list[str]:
    s = report.summary()
    skate = ", ".join(f"{side} {v:.2f}" for side, v in s["skating_mm_per_stance_frame"].items())
    stance = ", ".join(f"{side} {v:.0%}" for side, v in s["stance_share"].items())
    raised = s["base_raised_mm"]
    floating = ", ".join(f"{side} {v}" for side, v in s["stance_floating"]["frames"].items())
    dragged = ", ".join(f"{side} {v:.0f}" for side, v in s["dragged_mm"].items())
    lines = [
        f"whole body in {report.seconds:.2f} s ({report.frames_per_second:,.0f} frames/s): scale {s['scale']:.3f}, "
        f"stance {stance}; frames in self-collision {s['invalid_frames']}, held {s['held_frames']}",
        f"feet: skating {skate} mm per stance frame, deepest below the floor {s['penetration_mm']:.1f} mm; pelvis "
        f"lowered in {s['pelvis_lowered_mm']['share']:.0%} of frames (at most {s['pelvis_lowered_mm']['max']:.0f} mm)",
        f"floor: base raised by over 1 mm in {raised['frames_over_1_mm']} frames (at most {raised['max']:.0f} mm) "
        f"so that no foot goes in; stance frames with the foot over {s['stance_floating']['above_mm']:.0f} mm up: "
        f"{floating}; soles slid on the floor outside stance: {dragged} mm",
        f"legs: alternatives on the knee circle {s['leg_share_alternative']:.1%}, held {s['leg_share_held']:.1%}",
    ]
    if "balance" in s:
        b = s["balance"]
        lines.append(
            f"balance: centre of mass over the support polygon in {b['inside']:.0%} of supported frames "
            f"(median margin {1000 * b['median_margin']:.0f} mm, least {1000 * b['min_margin']:.0f} mm)"
        )
    return lines


def _executable_lines(done: WholeBodyExecutable) -> list[str]:
    """What :func:`~kinretarget.body.executable.make_whole_body_executable` did, as printed lines."""
    m, before, after = done.moves, done.before, done.after
    limbs = sorted({side for v in m.repaired.values() for side in v})
    lines = [
        f"moves between frames: {len(m.colliding)} of {m.moves} collided, {len(m.repaired)} replaced by "
        f"collision-free detours ({', '.join(limbs) or 'no limb'}; {m.inserted} frames inserted"
        + (f"; {len(m.stance_kept)} with the stance legs kept on their moves)" if m.stance_kept else ")")
    ]
    if m.stance_detours:
        lines.append(
            f"  {len(m.stance_detours)} of them by a standing leg the frames do not hold still (lifting off, "
            "touching down or its sole moved), its sole kept above the floor and the lower end"
        )
    if m.into_floor:
        fixed = sum(1 for k in m.into_floor if k in m.repaired)
        lines.append(
            f"  {len(m.into_floor)} move(s) whose leg jumps through the floor on its straight move; {fixed} "
            "replaced by a detour that keeps the foot up"
        )
    if m.failed:
        left = "; ".join(f"move {k}: {', '.join(v)}" for k, v in list(m.failed.items())[:5])
        lines.append(
            f"warning: {len(m.failed)} move(s) still collide or go into the floor ({len(m.leg_only)} where only legs "
            "in stance do, "
            f"which move only where the frames move their feet): {left}" + (" ..." if len(m.failed) > 5 else "")
        )
    speed, turn = done.caps
    lines.append(
        f"steps above a joint's velocity limit: {before.steps_over} -> {after.steps_over} (at most "
        f"{before.velocity_ratio:.2f} -> {after.velocity_ratio:.2f} x a limit); base steps above {speed:g} m/s or "
        f"{turn:g} rad/s: {before.base_steps_over} -> {after.base_steps_over}"
    )
    timing = done.retiming
    if timing is not None:
        lines.append(
            f"retimed {before.duration:.2f} s -> {after.duration:.2f} s: {timing.steps_slowed} steps slowed to the "
            f"velocity limits, the base caps and the effort limits' share (the motion needed up to "
            f"{timing.effort_ratio[0]:.2f} x {timing.effort_joint}'s effort limit, now {timing.effort_ratio[1]:.2f})"
        )
    else:
        lines.append(f"time stamps kept ({after.duration:.2f} s): the steps above a limit are not slowed")
    played = done.played
    if played.grazing:
        left = f"; {len(played.left)} NOT (their straight move collides too)" if played.left else ""
        lines.append(
            f"moves as played between frames: {len(played.grazing)} grazed the body, split onto their straight "
            f"moves ({played.inserted} frames inserted, {played.rounds} rounds){left}"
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
    demo: Demonstration,
    source: Path,
    robot: Robot,
    out: Path,
    *,
    mapping: MappingName,
    snap: bool,
    progress: bool,
    keep_time: bool = False,
    executable: bool = True,
) -> tuple[JointTrajectory, Path]:
    """Retarget the whole body of ``demo`` onto ``robot``, make it executable
    (:func:`~kinretarget.body.executable.make_whole_body_executable`: collision-free moves, retimed unless
    ``keep_time``; skipped unless ``executable``), write the files, print what was done.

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
    done = None
    if executable:
        from kinretarget.body.executable import BodyChecker, make_whole_body_executable

        checker = BodyChecker(robot, leg_margin=retargeter.leg_margin)  # the frames' own checks
        trajectory, done = make_whole_body_executable(
            trajectory, robot, checker, stance=report.targets.stance, keep_time=keep_time
        )
        for line in _executable_lines(done):
            print(line)
    stem = f"{source.stem}_{robot.name}_whole"
    files = write_whole_body(trajectory, report, robot, out, stem, done)
    for suffix in WHOLE_BODY_SUFFIXES:
        if files.final(suffix).exists():
            print(f"  wrote {files.final(suffix)}")
    return trajectory, out / stem
