"""The ``view`` command: a browser viewer of a demonstration retargeted on the fly, or of saved trajectories."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from kinretarget.errors import InvalidInputError, KinRetargetError
from kinretarget.options import BODIES, MAPPINGS, MappingName
from kinretarget.trajectory import JointTrajectory

if TYPE_CHECKING:
    from kinretarget.demonstration import Demonstration
    from kinretarget.robots import Robot
    from kinretarget.viewer import Viewer

# what a saved trajectory does not need (retargeting, the batch pipeline, the clip readers) is imported in
# the functions that need it: `kinretarget view TRAJ.npz` starts sooner

__all__ = ["add_commands"]

DEMONSTRATION_SUFFIXES = (".bvh", ".c3d")
EITHER_SUFFIXES = (".npz", ".csv")  # a demonstration or a trajectory: the file's fields tell


def _read_input(path: Path, skeleton: str | None, frames: tuple[int, int | None] | None) -> JointTrajectory | Path:
    """A saved trajectory, loaded, or the path of a demonstration (read later by the retargeting)."""
    suffix = path.suffix.lower()
    if suffix in DEMONSTRATION_SUFFIXES:
        return path
    if suffix not in EITHER_SUFFIXES:
        raise InvalidInputError(
            f"{path}: the viewer reads a demonstration ({', '.join(DEMONSTRATION_SUFFIXES + EITHER_SUFFIXES)}) or a "
            f"joint trajectory written by `kinretarget retarget` (.npz, .csv), not a {suffix or 'suffix-less'} file"
        )
    try:
        return JointTrajectory.load(path)
    except KinRetargetError as as_trajectory:
        try:
            from kinretarget.batch.pipeline import read_clip

            read_clip(path, skeleton, frames)
        except KinRetargetError as as_demo:
            raise InvalidInputError(
                f"{path} is neither a joint trajectory ({as_trajectory}) nor a demonstration ({as_demo})"
            ) from as_demo
        return path


def _retargeted(
    path: Path, args: argparse.Namespace, mappings: list[MappingName]
) -> tuple[list[tuple[JointTrajectory, Robot]], list[str], Demonstration]:
    """The demonstration retargeted onto every robot with every mapping, the way ``kinretarget retarget``
    does it (read, retarget, made executable; ``--body whole``: the whole body, as ``--body whole`` there)."""
    from kinretarget.batch.pipeline import read_clip, retarget_demo
    from kinretarget.cli.common import robot_from_arg
    from kinretarget.cli.motion import _print_retargeted, _read_clip, _retargeter

    if args.frames is not None:
        demo, _ = read_clip(path, args.skeleton, tuple(args.frames))
        print(f"read {path.name}: frames {args.frames[0]}:{args.frames[1]}, {demo.n_frames} frames")
    else:
        demo, _ = _read_clip(str(path), args.skeleton)
    pairs, labels = [], []
    for name in args.robot or ["hoap"]:
        robot = robot_from_arg(name)
        for mapping in mappings:
            retargeter = _retargeter(robot, mapping, snap=False, progress=False)
            if args.body == "whole":
                pairs.append((_whole_body(retargeter, demo), robot))
            else:
                clip = retarget_demo(retargeter, demo)
                _print_retargeted(clip.report, robot, mapping)
                pairs.append((clip.trajectory, robot))
            labels.append(f"{robot.name} {mapping}" if len(mappings) > 1 else robot.name)
    return pairs, labels, demo


def _whole_body(retargeter: Any, demo: Demonstration) -> JointTrajectory:
    """``demo``'s whole body retargeted (legs, floating base, torso, arms), its summary printed."""
    from kinretarget.body.retarget import WholeBodyRetargeter
    from kinretarget.cli.body import _summary_lines

    trajectory, report = WholeBodyRetargeter(retargeter).retarget(demo)
    for line in _summary_lines(report):
        print(line)
    return trajectory


def _saved(trajectories: list[JointTrajectory], names: list[str] | None) -> list[tuple[JointTrajectory, Robot]]:
    """Saved trajectories on their robots; ``--robot`` must name the robot each was made for."""
    from kinretarget.cli.common import robot_from_arg

    if names and len(names) not in (1, len(trajectories)):
        raise InvalidInputError(f"{len(names)} --robot for {len(trajectories)} trajectories: give one, or one each")
    pairs = []
    for k, trajectory in enumerate(trajectories):
        name = (names[k] if len(names) > 1 else names[0]) if names else trajectory.robot
        if name != trajectory.robot:
            raise InvalidInputError(
                f"trajectory {k + 1} is for robot {trajectory.robot!r}, not {name!r}: give --robot {trajectory.robot} "
                f"(or retarget the demonstration again onto {name})"
            )
        pairs.append((trajectory, robot_from_arg(name)))
    return pairs


def _start(args: argparse.Namespace) -> Viewer:
    from kinretarget.viewer import Viewer, ViewerSettings, build_scene, require_viser

    require_viser()  # say a missing extra before anything is read or retargeted
    paths = [Path(p) for p in args.input]
    frames = tuple(args.frames) if args.frames is not None else None
    read = [_read_input(p, args.skeleton, frames) for p in paths]
    demos = [r for r in read if isinstance(r, Path)]
    mappings: list[MappingName] = args.mapping or ["nusm"]
    labels: list[str] | None
    demo: Demonstration | None
    if demos:
        if len(read) > 1:
            raise InvalidInputError("give one demonstration, or saved trajectories only (each .npz of its own)")
        pairs, labels, demo = _retargeted(demos[0], args, mappings)
    else:
        if args.mapping or args.frames is not None or args.body is not None:
            raise InvalidInputError(
                "--mapping, --frames and --body are for a demonstration; a saved trajectory is shown as it was "
                "saved (a whole-body one with its base moving)"
            )
        pairs = _saved([r for r in read if isinstance(r, JointTrajectory)], args.robot)
        labels = [p.stem for p in paths] if len(paths) > 1 else None
        demo = None
        if args.demo is not None:
            from kinretarget.cli.motion import _read_clip

            demo = _read_clip(args.demo, args.skeleton)[0]
    executed = None
    if args.simulate:
        from kinretarget.viewer import executed_motion

        print("executing in PyBullet ...", flush=True)
        executed = [executed_motion(t, r) for t, r in pairs]
    viewer = Viewer(build_scene(pairs, demo, labels, executed=executed), ViewerSettings(host=args.host, port=args.port))
    if viewer.note:
        print(f"note: {viewer.note}")
    return viewer


def _cmd_view(args: argparse.Namespace) -> int:
    from kinretarget.viewer import export_html

    t0 = time.perf_counter()
    viewer = _start(args)
    try:
        scene = viewer.scene
        print(
            f"viewer ready in {time.perf_counter() - t0:.1f} s: {len(scene.tracks)} trajectories, "
            f"{scene.n_frames} frames at {scene.frame_rate:.0f} fps"
        )
        print(f"open {viewer.url} in a browser")
        if args.export is not None:
            print(f"  wrote {export_html(viewer, args.export)} (plays offline in a browser, no Python needed)")
        if not args.no_block:
            print("press Ctrl+C to stop")
            while True:
                time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
    return 0


def add_commands(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """The view command."""
    p = sub.add_parser("view", help="watch a demonstration beside the robot in a browser (needs the view extra)")
    p.add_argument(
        "input",
        nargs="+",
        help="a demonstration (BVH, C3D, npz, csv: retargeted on the fly) or saved trajectories (.npz, side by side)",
    )
    p.add_argument("--robot", action="append", default=None, help="the robot; repeat it for several side by side")
    p.add_argument("--mapping", action="append", choices=MAPPINGS, default=None, help="repeat it to compare mappings")
    p.add_argument("--skeleton", default=None, help="skeleton preset (default: detected from the joint names)")
    p.add_argument(
        "--body",
        choices=BODIES,
        default=None,
        help="for a demonstration: retarget the arms (default) or the whole body (legs, floating base)",
    )
    p.add_argument("--frames", nargs=2, type=int, default=None, metavar=("START", "STOP"), help="a slice of the clip")
    p.add_argument("--demo", default=None, help="with saved trajectories: the demonstration to show beside them")
    p.add_argument("--host", default="127.0.0.1", help="the address to serve on (default: this machine only)")
    p.add_argument("--port", type=int, default=8080, help="the port (the next free one when it is in use)")
    p.add_argument("--export", default=None, help="also write the scene as one HTML file that plays offline")
    p.add_argument("--simulate", action="store_true", help="execute in PyBullet and draw what the robot did over it")
    p.add_argument("--no-block", action="store_true", help="start, print the address, export if asked, then stop")
    p.set_defaults(func=_cmd_view)
