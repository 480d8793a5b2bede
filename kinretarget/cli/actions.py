"""The ``actions`` command: the 001 push scene in PyBullet, learnt and asked for a push."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.errors import InvalidInputError

if TYPE_CHECKING:
    from kinretarget.actions import ActionLearner
    from kinretarget.actions.push import PushRecord

__all__ = ["add_commands"]

SHARES = (0.1, 0.15, 0.2, 0.25)  # the scene's push distances [share of the arm's reach]


def _request(text: str) -> tuple[str, float]:
    """``"forward:0.04"`` -> ``("forward", 0.04)`` [m]."""
    direction, _, distance = text.partition(":")
    try:
        return direction, float(distance)
    except ValueError:
        raise InvalidInputError(f"--push takes DIRECTION:DISTANCE, e.g. forward:0.04 [m], got {text!r}") from None


def _learn_scene(
    learner: ActionLearner, records: list[PushRecord], seed: int, direction: str
) -> tuple[list[dict[str, object]], int]:
    """Show the recorded pushes to ``learner`` in a seeded order; what each did, and ``direction``'s class."""
    from kinretarget.actions import ObjectDemo

    shown: list[dict[str, object]] = []
    for k in np.random.default_rng(seed).permutation(len(records)):  # demonstrations come in any order
        record = records[k]
        verdict = learner.present(ObjectDemo(record.p_world_box, record.time))
        moved = float(np.linalg.norm(record.moved[:2]))
        shown.append({"direction": record.direction, "requested": record.distance, "moved": moved})
        print(
            f"{record.direction:8s} {1000 * record.distance:5.1f} mm -> moved {1000 * moved:5.1f} mm, "
            f"class {verdict.label} when shown"
        )
    for entry, final in zip(shown, learner.labels, strict=True):
        entry["label"] = final  # the classes as they are after every push (a later push can join two)
    labels = {final for entry, final in zip(shown, learner.labels, strict=True) if entry["direction"] == direction}
    label = labels.pop() if len(labels) == 1 else None
    if label is None:
        raise InvalidInputError(f"the {direction} pushes were not learnt as one class ({labels}): nothing to perform")
    return shown, label


def _cmd_demo(args: argparse.Namespace) -> int:
    from kinretarget.actions import ActionLearner
    from kinretarget.actions.approach import approachable, plan_reach_and_push
    from kinretarget.actions.plots import plot_covered_paths, plot_primitive_graph
    from kinretarget.actions.push import PushPlanner, calibrate, direction_error, run_push
    from kinretarget.actions.scene import learner_params, plan_push, push_setup, push_simulation
    from kinretarget.atomic import atomic_write_text
    from kinretarget.cli.common import robot_from_arg
    from kinretarget.poses import PoseSelector
    from kinretarget.viz import plot_joints

    if args.inputs:
        raise InvalidInputError("actions demo takes no INPUT files (actions learn does)")
    robot = robot_from_arg(args.robot)
    setup = push_setup(robot, args.side)
    direction, wanted = _request(args.push)
    setup.direction(direction)  # an unknown direction is refused before anything runs
    selector = PoseSelector(robot)
    learner = ActionLearner(learner_params(setup))
    ready: list[str] = []  # the pushes asked from neutral that start from the ready pose

    def planner(d: str, distance: float) -> PushPlanner:
        """From the neutral posture where asked and the scene allows it (a long back push's table reaches
        under the hanging arm: that push starts from its ready pose, and is reported)."""
        if args.start == "neutral" and approachable(setup, robot, d, distance, selector):
            return plan_reach_and_push
        if args.start == "neutral":
            ready.append(f"{d} {1000 * distance:.1f} mm")
        return plan_push

    with push_simulation(robot) as sim:  # one simulation for the whole scene
        records = [
            run_push(setup, robot, d, s * setup.reach, selector, sim, planner(d, s * setup.reach))
            for d in setup.directions
            for s in SHARES
        ]
        shown, label = _learn_scene(learner, records, args.seed, direction)
        if args.calibrate:  # two pushes per direction: what the box really does for a planned distance
            setup = calibrate(setup, robot, selector, sim)  # of the push itself, from its ready pose
        plan = planner(direction, wanted)
        record = run_push(setup, robot, direction, wanted, selector, sim, plan)
    requested = plan(setup, robot, direction, wanted, selector)  # the same plan again (seeded), to draw its joints
    if ready:
        print(f"from the ready pose (their table reaches under the neutral arm): {', '.join(ready)}")
    along = float(record.moved @ setup.direction(direction))
    error = math.degrees(direction_error(record, setup))
    print(
        f"asked: class {label} ({direction}), {1000 * wanted:.1f} mm -> the box moved {1000 * along:.1f} mm "
        f"({100 * (along - wanted) / wanted:+.0f} %), {error:.1f} deg off"
    )
    out = Path(args.out)
    request = {"direction": direction, "distance": wanted, "moved": along, "direction_error_deg": error}
    report: dict[str, object] = {"robot": robot.name, "side": setup.side, "classes": list(learner.classes)}
    report |= {"start": args.start, "from_ready_pose": ready}
    report |= {"pushes": shown, "request": request, "class": label, "calibration": setup.calibration}
    files = [
        plot_covered_paths(learner, out / f"{robot.name}_actions_paths.png"),
        plot_primitive_graph(learner, out / f"{robot.name}_actions_graph.png"),
        plot_joints(
            requested,
            robot,
            out / f"{robot.name}_actions_request_joints.png",
            {setup.side: robot.arms[setup.side].joint_names},
        ),
        atomic_write_text(out / f"{robot.name}_actions.json", json.dumps(report, indent=1) + "\n"),
    ]
    for f in files:
        print(f"wrote {f}")
    return 0


def _cmd_learn(args: argparse.Namespace) -> int:
    """Learn recorded object demonstrations in the order given; print each one's class and parameter."""
    from kinretarget.actions import ActionLearner
    from kinretarget.actions.files import C3dObjectMarkers, read_object_demo
    from kinretarget.actions.plots import plot_covered_paths, plot_primitive_graph

    if not args.inputs:
        raise InvalidInputError(
            "actions learn needs INPUT files: recorded object (and hand) trajectories, .npz/.csv/.c3d"
        )
    markers = None
    if args.object_markers:
        markers = C3dObjectMarkers(
            tuple(args.object_markers), tuple(args.hand_markers or ()), args.c3d_scale, args.fill_gaps
        )
    demos = [read_object_demo(Path(p), markers) for p in args.inputs]  # every file read before anything is learnt
    learner = ActionLearner()
    for path, demo in zip(args.inputs, demos, strict=True):
        verdict = learner.present(demo)
        print(f"{Path(path).name}: class {verdict.label} when shown, moved {1000 * verdict.parameter:.1f} mm")
    print(f"{len(demos)} demonstrations -> {len(learner.classes)} classes, {learner.model.n_states} states")
    for label in learner.classes:
        names = ", ".join(Path(args.inputs[i]).name for i in learner.members(label))
        print(f"  class {label}: {names}")
    out = Path(args.out)
    for png in (
        plot_covered_paths(learner, out / "actions_paths.png"),
        plot_primitive_graph(learner, out / "actions_graph.png"),
    ):
        print(f"wrote {png}")
    return 0


def _cmd_actions(args: argparse.Namespace) -> int:
    return _cmd_demo(args) if args.action == "demo" else _cmd_learn(args)


def add_commands(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """The ``actions`` command."""
    p = sub.add_parser("actions", help="parametric actions (001): the robot pushes a box in PyBullet, learns, pushes")
    p.add_argument(
        "action", choices=["demo", "learn"], help="demo: push, learn, make a requested push; learn: from INPUT files"
    )
    p.add_argument("inputs", nargs="*", metavar="INPUT", help="learn: object trajectories (.npz/.csv/.c3d, see docs)")
    p.add_argument("--object-markers", nargs="+", metavar="LABEL", help="learn, C3D: the object's marker labels")
    p.add_argument("--hand-markers", nargs="+", metavar="LABEL", help="learn, C3D: the hand's marker labels")
    p.add_argument("--c3d-scale", type=float, help="learn, C3D: file units -> metres (default: POINT:UNITS)")
    p.add_argument("--fill-gaps", action="store_true", help="learn, C3D: interpolate the markers across gaps")
    p.add_argument("--robot", default="hoap", help="a bundled robot (default hoap)")
    p.add_argument("--side", default="right", help="the pushing arm (default right)")
    p.add_argument("--push", default="forward:0.04", help="the requested push DIRECTION:DISTANCE [m]")
    p.add_argument("--seed", type=int, default=0, help="the order the pushes are shown in (default 0)")
    p.add_argument(
        "--calibrate",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="demo: calibrate the push distances in the simulation before the request (two pushes per direction)",
    )
    p.add_argument(
        "--start",
        choices=("neutral", "ready"),
        default="neutral",
        help="demo: each push starts at the neutral posture, the hand planned to the box around the table "
        "(default), or with the robot put at its ready pose behind the box",
    )
    p.add_argument("--out", default="out", help="the folder of the plots and the report (default out/)")
    p.set_defaults(func=_cmd_actions)
