"""The ``kinretarget`` command.

- ``kinretarget robots``: the arm table of every bundled robot;
- ``kinretarget ik ROBOT SIDE X Y Z``: one wrist target through the elbow-circle IK;
- ``kinretarget retarget INPUT --robot NAME``: a motion-capture file to a joint trajectory, a report and
  a plot of the hand paths (``--simulate``: then executed in PyBullet);
- ``kinretarget simulate TRAJECTORY.npz``: a trajectory executed in PyBullet, with its report and plot;
- ``kinretarget demo``: what ``make demo`` runs (the bundled CMU clip, retargeted and executed);
- ``kinretarget learn INPUT... --robot NAME --repertoire FILE``: demonstrations retargeted and memorised as
  behaviours (003 §5.4);
- ``kinretarget recognize INPUT --repertoire FILE``: a demonstration compared with the memorised
  behaviours: confidences and verdict (003 §5.3), ``--plot`` their evolution over time;
- ``kinretarget language build INPUT... --robot cog --out FILE``: a gestural language (004) learnt from
  motion files;
- ``kinretarget mimic INPUT [--language FILE]``: a 2-D hand path answered by the primitive that mimics it
  best (``--sequence``: a sequence of primitives, one per piece of the path; ``--simulate``: executed in
  PyBullet).

Errors are one line (``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.errors import InvalidInputError, KinRetargetError
from kinretarget.outputs import OutputSet
from kinretarget.robots import Robot, list_robots, load_robot
from kinretarget.status import PoseStatus
from kinretarget.trajectory import JointTrajectory

if TYPE_CHECKING:
    from kinretarget.recognition.frontend import FrontEnd
    from kinretarget.retarget import RetargetReport
    from kinretarget.timing import Retiming


def robot_from_arg(name_or_spec: str) -> Robot:
    """A bundled robot by name, or a robot of the user's from its spec file (``.toml``, like ``robots/hoap.toml``:
    the URDF and which joints are the arms).

    Raises:
        UnknownNameError: no bundled robot has that name (the message lists them).
        InvalidInputError: a URDF without a spec (it does not say which joints are the arms).
        RobotSpecError, RobotModelError: the spec file or its URDF is wrong.
    """
    path = Path(name_or_spec)
    if path.suffix.lower() == ".toml":
        from kinretarget.specs import load_spec_file

        return Robot.from_spec(load_spec_file(path))
    if path.suffix.lower() == ".urdf":
        raise InvalidInputError(
            f"--robot {path}: a URDF alone does not say which joints are the arms; write a spec file beside it "
            "(see robots/hoap.toml: urdf, base, [arms.left] joints and wrist_frame, ...) and pass that, or "
            "build it in Python with kr.propose_arms and Robot.from_urdf"
        )
    return load_robot(name_or_spec)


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


def _retarget_files(
    input_path: str | None,
    robot_name: str,
    out: Path,
    *,
    mapping: str,
    snap: bool,
    skeleton: str | None,
    progress: bool,
    retime: bool = True,
) -> tuple[JointTrajectory, Path]:
    """Read, retarget, make executable (:func:`kinretarget.executable.make_executable`; retimed unless
    ``retime`` is false), save (trajectory npz + csv, report json, hand-path and joint plots); print what was
    done and written."""
    from kinretarget.executable import make_executable
    from kinretarget.io import bundled_clip, drop_calibration, read_demonstration
    from kinretarget.retarget import Retargeter
    from kinretarget.viz import plot_hand_paths, plot_joints

    source = bundled_clip() if input_path is None else Path(input_path)
    # a leading T-pose is dropped the same way whether the clip is given by name or by path
    demo, dropped = drop_calibration(read_demonstration(source, skeleton, calibration="keep"))
    note = f"; {dropped} calibration frame(s) at the start dropped" if dropped else ""
    print(f"read {source.name}: {demo.n_frames} frames at {demo.frame_rate:.0f} fps ({demo.skeleton} skeleton){note}")
    robot = robot_from_arg(robot_name)
    print(f"building (or loading) the reachable grids of human -> {robot.name} ...", flush=True)
    t0 = time.perf_counter()
    retargeter = Retargeter(robot, mapping=mapping, snap=snap, progress=progress)
    grids = time.perf_counter() - t0
    print(f"grids ready in {grids:.1f} s; loading the compiled kernels ...", flush=True)
    print(f"kernels ready in {retargeter.warm_up():.1f} s", flush=True)
    trajectory, report = retargeter.retarget(demo)
    # jumps left bridged, a margin kept from the limits, grazing moves detoured, retimed to the joints' limits
    trajectory, done = make_executable(trajectory, robot, keep_time=not retime)
    bridges, off, moves = done.bridges, done.off_limits, done.moves
    print(
        f"retargeted onto {robot.name} with {mapping.upper()} in {report.seconds:.2f} s "
        f"({report.frames_per_second:,.0f} frames/s, kernels warm), "
        f"inside the reachable space {report.share('inside'):.1%}, alternatives {report.share('alternative'):.1%}, "
        f"held {report.share('held'):.1%}, max joint speed {report.max_joint_speed:.1f} rad/s "
        "at the demonstration's pace"
    )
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
    print(
        f"trajectory written: {trajectory.n_frames} frames over {trajectory.time[-1] - trajectory.time[0]:.2f} s, "
        f"the fastest step at {trajectory.speed_ratio(robot):.2f} x a joint's velocity limit"
    )
    # the five files are one set: staged, put in place together, a manifest written last
    with OutputSet(out, f"{source.stem}_{robot.name}") as files:
        trajectory.save(files.path(".npz"))
        trajectory.save(files.path(".csv"))
        report.save_json(files.path("_report.json"))
        plot_hand_paths(report, files.path("_hands.png"))
        plot_joints(trajectory, robot, files.path("_joints.png"))
    for suffix in (".npz", ".csv", "_report.json", "_hands.png", "_joints.png"):
        print(f"  wrote {files.final(suffix)}")
    return trajectory, out / files.stem


def _retiming_line(timing: Retiming) -> str:
    static = f"; {len(timing.static_frames)} frames need more for gravity alone" if timing.static_frames else ""
    return (
        f"retimed {timing.duration_before:.2f} s -> {timing.duration_after:.2f} s: {timing.steps_slowed} steps slowed "
        f"to the velocity limits and half the effort limits (the motion needed up to {timing.effort_ratio[0]:.2f} x "
        f"{timing.effort_joint}'s effort, now {timing.effort_ratio[1]:.2f}){static}"
    )


def _simulate(trajectory: JointTrajectory, robot: Robot, stem: Path, *, mode: str, gui: bool, slow: bool) -> bool:
    """Execute in PyBullet, write the execution report and plot; print the feasibility summary."""
    from kinretarget.sim import PositionControl, Simulation, SpringDamperControl, execute, plot_execution

    if slow:
        from kinretarget.timing import retime

        trajectory, timing = retime(trajectory, robot)
        if timing.steps_slowed:
            print(_retiming_line(timing))
    with Simulation(robot, base="fixed", self_collision=True, gui=gui) as sim:
        controller = PositionControl() if mode == "position" else SpringDamperControl.from_frequency(sim, 6.0)
        execution = execute(sim, trajectory, controller)
    with OutputSet(stem.parent, f"{stem.name}_execution") as files:
        execution.save_json(files.path(".json"))
        plot_execution(execution, files.path(".png"))
    print(execution.summary())
    print(f"  wrote {files.final('.json')}")
    print(f"  wrote {files.final('.png')}")
    return bool(execution.feasible)


def _cmd_retarget(args: argparse.Namespace) -> int:
    out = Path(args.out)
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
        _simulate(trajectory, robot_from_arg(args.robot), stem, mode=args.mode, gui=args.gui, slow=args.slow)
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    trajectory = JointTrajectory.load(args.trajectory)
    robot = robot_from_arg(args.robot or trajectory.robot)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    stem = Path(args.out) / Path(args.trajectory).stem
    _simulate(trajectory, robot, stem, mode=args.mode, gui=args.gui, slow=args.slow)
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    print("kinretarget demo: the bundled CMU clip 13_26 ('direct traffic, wave', 120 fps) retargeted onto")
    print(f"{args.robot} with the non-uniform scale mapping, then executed in PyBullet.\n")
    out = Path(args.out)
    trajectory, stem = _retarget_files(None, args.robot, out, mapping="nusm", snap=False, skeleton=None, progress=True)
    print()
    robot = robot_from_arg(args.robot)
    _simulate(trajectory, robot, stem, mode="position", gui=False, slow=False)  # retimed already
    return 0


def _repertoire_pipeline(robot_name: str, encoding: str) -> FrontEnd:
    """The imitator's front end (builds or loads its grids)."""
    from kinretarget.recognition.frontend import FrontEnd
    from kinretarget.retarget import Retargeter

    return FrontEnd(Retargeter(robot_from_arg(robot_name)), encoding)


def _check_grid(path: Path, recorded: str, front: FrontEnd) -> None:
    if recorded != front.grid:
        raise InvalidInputError(
            f"{path} was recorded on other imitator grids of {front.robot!r} ({recorded}) than the current ones "
            f"({front.grid}): the grids were rebuilt with another spec; learn the behaviours again into a new file"
        )


def _cmd_learn(args: argparse.Namespace) -> int:
    from kinretarget.recognition import Repertoire

    path = Path(args.repertoire)
    if args.name is not None and len(args.inputs) > 1:
        raise InvalidInputError(
            f"--name names one behaviour but {len(args.inputs)} inputs were given: learn them "
            "one at a time, or let each take its file's name"
        )
    existing = Repertoire.load(path) if path.exists() else None
    if existing is not None:
        if existing.robot != args.robot:
            raise InvalidInputError(
                f"{path} is the repertoire of robot {existing.robot!r} ({len(existing)} behaviours), not of "
                f"{args.robot!r}: use --robot {existing.robot} or another file"
            )
        if args.encoding is not None and existing.encoding.value != args.encoding:
            raise InvalidInputError(
                f"{path} holds {existing.encoding.value} behaviours, not {args.encoding}: drop --encoding or use "
                "another file"
            )
    encoding = args.encoding or (existing.encoding.value if existing is not None else "cells")
    names = [args.name] if args.name is not None else [Path(i).stem for i in args.inputs]
    taken = sorted(
        {n for n in names if existing is not None and n in existing} | {n for n in names if names.count(n) > 1}
    )
    if taken and not args.replace:
        raise InvalidInputError(
            f"behaviour name(s) {', '.join(map(repr, taken))} already taken in {path} or given twice: pass "
            "--name, rename the file, or --replace"
        )
    front = _repertoire_pipeline(args.robot, encoding)
    if existing is not None:
        _check_grid(path, existing.grid, front)
    repertoire = existing if existing is not None else front.repertoire()
    for source, name in zip(args.inputs, names, strict=True):
        obs = front.observe(source, name, args.skeleton)
        repertoire.add(obs.behaviour, replace=args.replace)
        print(
            f"learnt {name!r} from {Path(source).name}: {obs.report.n_frames} frames -> "
            f"{obs.behaviour.n_frames} {encoding} elements on {front.robot}"
        )
    repertoire.save(path)
    print(f"wrote {path}: {len(repertoire)} behaviours of {front.robot} ({encoding}): {', '.join(repertoire.names)}")
    return 0


def _cmd_recognize(args: argparse.Namespace) -> int:
    from kinretarget.recognition import Recognizer, Repertoire
    from kinretarget.recognition.plots import plot_confidences

    path = Path(args.repertoire)
    repertoire = Repertoire.load(path)
    if len(repertoire) == 0:
        raise InvalidInputError(f"{path} holds no behaviour: `kinretarget learn` some first")
    front = _repertoire_pipeline(repertoire.robot, repertoire.encoding.value)
    _check_grid(path, repertoire.grid, front)
    obs = front.observe(args.input, skeleton=args.skeleton)
    recognizer = Recognizer(repertoire)
    verdict = recognizer.recognize(obs.behaviour)
    print(
        f"{Path(args.input).name}: {obs.report.n_frames} frames -> {obs.behaviour.n_frames} "
        f"{repertoire.encoding.value} elements on {repertoire.robot}; {len(repertoire)} memorised behaviours "
        f"(tau {verdict.tau:.3f} m)"
    )
    width = max(len("behaviour"), *(len(n) for n in verdict.names))
    print(f"  {'behaviour'.ljust(width)}  confidence  distance [m]")
    for i in np.argsort(-verdict.confidences, kind="stable"):
        print(f"  {verdict.names[i].ljust(width)}  {verdict.confidences[i]:10.3f}  {verdict.distances[i]:12.4f}")
    if verdict.novel:
        print(
            f"novel: no behaviour stands out (best {verdict.best!r} at {verdict.confidences.max():.2f}, margin "
            f"{verdict.margin:.2f}; recognising needs >= {recognizer.min_confidence:.2f} and a margin >= "
            f"{recognizer.margin:.2f})"
        )
    else:
        print(f"recognised {verdict.best!r} (confidence {verdict.confidences.max():.2f}, margin {verdict.margin:.2f})")
    if args.plot:
        print(f"  wrote {plot_confidences(recognizer, obs, args.plot)}")
    return 0


def _cmd_language(args: argparse.Namespace) -> int:
    from kinretarget.spaces import GesturalLanguage, LanguageParams, ZeroAcceleration
    from kinretarget.spaces.data import file_trajectories, robot_chain

    robot = robot_from_arg(args.robot)
    trajectories = file_trajectories([Path(p) for p in args.inputs], robot)
    chain, grouping = robot_chain(robot, args.side)
    params = LanguageParams(
        epsilon=args.epsilon, zeta=args.zeta, n_via=args.n_via, segmenter=ZeroAcceleration(epsilon=args.stroke)
    )
    language = GesturalLanguage.build(trajectories, chain, grouping=grouping, params=params, limits=robot)
    rejected = f"{language.n_rejected} outside the joint limits"
    print(f"{language.n_strokes} strokes ({rejected}) from {len(trajectories)} trajectories")
    for row in language.summary():
        print(f"  {row['space']:7} d = {row['dimension']:2}  {row['roots']:5} roots  {row['links']:5} links")
    print(f"wrote {language.save(Path(args.out))}")
    return 0


def _cmd_mimic(args: argparse.Namespace) -> int:
    from kinretarget.collision import SelfCollision
    from kinretarget.errors import MotionFileError
    from kinretarget.spaces import GesturalLanguage
    from kinretarget.spaces.data import bundled_language, read_path
    from kinretarget.spaces.search import FeatureSearch

    if args.language is None:
        robot = robot_from_arg(args.robot or "cog")
        print(f"the language of the bundled CMU clip on {robot.name} (built once, then cached)")
        language = bundled_language(robot)
    else:
        language = GesturalLanguage.load(Path(args.language))
        robot_name = args.robot or (language.robots[0] if language.robots else None)
        if robot_name is None:
            raise MotionFileError(f"{args.language} names no robot: give --robot")
        robot = robot_from_arg(robot_name)
    path, time = read_path(Path(args.input), args.hand)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # convex hulls contain the meshes: with no margin, an answer that passes never touches itself
    searcher = FeatureSearch(language, robot, collision=SelfCollision.build(robot, margin=args.margin))
    if args.sequence:
        from kinretarget.spaces.sequence import mimic_sequence

        answer = mimic_sequence(searcher, path, robot.q_neutral, time=time)
        for k, (m, (a, b)) in enumerate(zip(answer.steps, answer.pieces, strict=True)):
            print(f"piece {k} (samples {a}..{b}): {m.space} {m.kind} {m.index} on the {m.side} arm, F = {m.F:.3f}")
        print(f"sequence of {len(answer.steps)} primitives: F over the whole path = {answer.F:.3f}")
        trajectory, side = answer.trajectory, answer.steps[0].side
    else:
        response = searcher.mimic(path, robot.q_neutral, time=time)
        best = response.best
        print(f"best primitive: {best.space} {best.kind} {best.index} on the {best.side} arm, F = {best.F:.3f}")
        if response.skipped:
            print(f"  ({response.skipped} better-ranked primitives passed over: their motion collides)")
        trajectory, side = response.trajectory, best.side
    print(f"wrote {trajectory.save(out / f'{Path(args.input).stem}-mimic.npz')}")
    if args.simulate:
        from kinretarget.sim import PositionControl, Simulation, execute

        with Simulation(robot, base="fixed") as sim:
            report = execute(sim, trajectory, PositionControl(), return_to_neutral=False)
        if args.sequence:
            realised = answer.evaluate(report.planned.time, report.hand_realised)
        else:
            realised = response.evaluate(report.planned.time, report.hand_realised[side])
        print(f"executed in PyBullet: F = {realised:.3f} ({'feasible' if report.feasible else 'NOT feasible'})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="kinretarget", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", required=True)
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
    p = sub.add_parser("retarget", help="retarget a motion-capture file (BVH, C3D, npz, csv) onto a robot")
    p.add_argument("input", help="the demonstration file")
    p.add_argument(
        "--robot", default="hoap", help="the imitator: a bundled robot or a spec file (.toml) (default: hoap)"
    )
    p.add_argument("--mapping", choices=["nusm", "usm"], default="nusm", help="grid mapping (default: nusm)")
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
    p = sub.add_parser("learn", help="retarget demonstrations and memorise them in a repertoire file")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="demonstration files (BVH, C3D, npz, csv)")
    p.add_argument("--robot", required=True, help="the imitator")
    p.add_argument("--repertoire", required=True, help="the repertoire file (.npz), created if missing")
    p.add_argument(
        "--encoding",
        choices=["cells", "paths"],
        default=None,
        help="behaviour encoding (default: the file's, or cells)",
    )
    p.add_argument("--name", default=None, help="the behaviour's name (one INPUT; default: the file's stem)")
    p.add_argument("--replace", action="store_true", help="overwrite behaviours of the same name")
    p.add_argument("--skeleton", default=None, help="skeleton preset (default: detected from the joint names)")
    p.set_defaults(func=_cmd_learn)
    p = sub.add_parser("recognize", help="recognise a demonstration against a repertoire file")
    p.add_argument("input", help="the demonstration file (BVH, C3D, npz, csv)")
    p.add_argument("--repertoire", required=True, help="a repertoire written by `kinretarget learn`")
    p.add_argument("--plot", default=None, metavar="PNG", help="write the confidences over time (003 Fig. 8)")
    p.add_argument("--skeleton", default=None, help="skeleton preset (default: detected from the joint names)")
    p.set_defaults(func=_cmd_recognize)
    p = sub.add_parser("language", help="gestural languages (004): `language build` learns one from motion files")
    p.add_argument("action", choices=["build"], help="build: motion files to a language file")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="motion files (BVH, C3D, ...) or trajectories (.npz)")
    p.add_argument("--robot", default="cog", help="the robot (default: cog; needs cog's torso-arm chain)")
    p.add_argument("--out", required=True, help="the language file (.npz)")
    p.add_argument("--side", choices=["left", "right"], default="right", help="the arm of the chain")
    p.add_argument("--epsilon", type=float, default=0.02, help="clustering threshold per dimension [rad]")
    p.add_argument("--zeta", type=float, default=0.02, help="reconstruction threshold per dimension [rad]")
    p.add_argument("--n-via", type=int, default=5, help="via points per joint")
    p.add_argument("--stroke", type=float, default=1.0, help="zero-acceleration stroke peak speed [rad/s]")
    p.set_defaults(func=_cmd_language)
    p = sub.add_parser("mimic", help="answer a 2-D hand path with a primitive of a gestural language")
    p.add_argument("input", help="a 2-D path (.csv/.npy: y, z or t, y, z) or a motion file (its wrist's path)")
    p.add_argument(
        "--language",
        default=None,
        help="a language written by `kinretarget language build` (default: the bundled CMU clip's, built once)",
    )
    p.add_argument("--robot", default=None, help="the robot (default: the language's; cog for the bundled one)")
    p.add_argument("--hand", choices=["left", "right"], default="right", help="the wrist of a motion file")
    p.add_argument("--out", default="out", help="output folder for the trajectory .npz (default: out)")
    p.add_argument("--simulate", action="store_true", help="execute the response in PyBullet and report F")
    p.add_argument(
        "--sequence", action="store_true", help="cut the path where the hand slows and answer each piece in turn"
    )
    p.add_argument(
        "--margin", type=float, default=0.0, help="self-collision margin of the answers [m] (default 0: no contact)"
    )
    p.set_defaults(func=_cmd_mimic)
    return parser


def _simulation_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mode", choices=["position", "pd"], default="position", help="joint control in PyBullet")
    p.add_argument("--gui", action="store_true", help="show PyBullet's window")
    p.add_argument(
        "--slow",
        action="store_true",
        help="slow the steps too fast or too forceful for a joint (velocity, half the effort limits)",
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
    except (Exception, MemoryError) as exc:  # a fault of ours, not of the input: still one clear line
        if args.debug:
            raise
        print(
            f"kinretarget: internal error ({type(exc).__name__}: {exc}); run `kinretarget --debug ...` for the "
            "traceback and report it",
            file=sys.stderr,
        )
        return 3
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
