"""The ``mpma`` command: paired inverse/forward models learn the YMCA (002) or Bandai gestures, then dance them
in PyBullet."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from kinretarget.errors import InvalidInputError

__all__ = ["add_commands"]

DATA_SETS = ("ymca", "bandai")


def _split(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def _joints(text: str) -> list[str] | str | None:
    """``--joints``: empty (the four), ``four``, ``full``, or comma-separated names."""
    if not text.strip():
        return None
    return text.strip() if text.strip() in ("four", "full") else _split(text)


def _dance(args: argparse.Namespace, robot: Any, dt: float) -> Any:
    """The demonstration ``--data`` names, on ``robot``'s ``--joints``."""
    from kinretarget.mpma import DEFAULT_GESTURES, DEV_TAKES, bandai, ymca
    from kinretarget.options import choice

    data = choice("data set", args.data, DATA_SETS)
    if data == "ymca":
        return ymca(robot, _joints(args.joints))
    gestures = _split(args.gestures) if args.gestures else list(DEFAULT_GESTURES)
    takes = _split(args.takes) if args.takes else list(DEV_TAKES)
    root = args.bandai_root or None
    return bandai(robot, root, gestures=gestures, style=args.style, takes=takes, joints=_joints(args.joints), dt=dt)


def _cmd_train(args: argparse.Namespace) -> int:
    import numpy as np

    from kinretarget.cli.common import robot_from_arg
    from kinretarget.mpma import BulletPlant, KinematicPlant, Mpma, MpmaParams, Plant, train, write_model
    from kinretarget.options import choice

    plant_kind = choice("plant", args.plant, ("kinematic", "pybullet"))
    if args.max_epochs < 1:
        raise InvalidInputError(f"--max-epochs must be >= 1, got {args.max_epochs}")
    robot = robot_from_arg(args.robot)
    params = MpmaParams(max_epochs=args.max_epochs)
    dance = _dance(args, robot, params.dt)
    rng = np.random.default_rng(args.seed)
    mpma = Mpma(params, len(dance.scale.names), dance.context.shape[1], rng)
    plant: Plant = (
        BulletPlant(robot, dance.scale.names, params.dt)
        if plant_kind == "pybullet"
        else KinematicPlant(len(dance.scale.names), params.dt)
    )
    start = time.perf_counter()
    ends: list[float] = []  # each epoch's end: the epochs' time without condition 2's pre-training
    try:
        training = train(
            mpma, plant, dance, rng, condition=args.condition, on_epoch=lambda k, e: ends.append(time.perf_counter())
        )
    finally:
        plant.close()
    seconds = time.perf_counter() - start
    per_epoch = (ends[-1] - ends[0]) / (len(ends) - 1) if len(ends) > 1 else seconds
    print(f"{args.data}: {dance.n_steps} time steps, {len(dance.letters)} context columns {', '.join(dance.letters)}")
    print(f"{robot.name} {', '.join(dance.scale.names)}: {training.report(params.stop_threshold)}")
    print(
        f"{training.epochs} epochs in {seconds:.1f} s ({1000 * per_epoch:.1f} ms/epoch after the first, {plant_kind})"
    )
    info = {
        "data": args.data,
        "condition": args.condition,
        "plant": plant_kind,
        "seed": args.seed,
        "epochs": training.epochs,
        "converged": training.converged,
        "pe": float(training.pe[-1]),
        "feedback_ratio": training.last.feedback_ratio,
    }
    print(f"wrote {write_model(args.out, mpma, dance, info)}")
    return 0


def _cmd_play(args: argparse.Namespace) -> int:
    from kinretarget.atomic import atomic_write_text
    from kinretarget.mpma import BulletPlant, execution_report, play, plot_responsibilities, read_model
    from kinretarget.robots import load_robot

    model = read_model(args.model)
    robot = load_robot(model.dance.scale.robot)
    plant = BulletPlant(robot, model.dance.scale.names, model.mpma.params.dt)
    try:
        epoch = play(model.mpma, model.dance, plant)
    finally:
        plant.close()
    played = execution_report(epoch, model.dance)
    report: dict[str, Any] = {"model": str(args.model), "trained": model.info, "plant": "pybullet (DIRECT)", **played}
    out = Path(args.out)
    stem = Path(args.model).stem
    title = (
        f"{robot.name}: {report['transitions']} transitions, pe {report['pe']:.1f}, "
        f"u_fb/u {report['feedback_ratio']:.2f}"
    )
    files = [
        plot_responsibilities(epoch, model.dance, out / f"{stem}_lambda.png", title),
        atomic_write_text(out / f"{stem}_execution.json", json.dumps(report, indent=1) + "\n"),
    ]
    print(
        f"played in PyBullet: pe {report['pe']:.2f}, u_fb/u {report['feedback_ratio']:.3f}, "
        f"{report['transitions']} transitions, {report['unique_modules']} modules in control"
    )
    for name, letter in played["letters"].items():
        print(f"  {name}: module {letter['module_in_control']} ({100 * letter['share']:.0f} % of its steps)")
    for f in files:
        print(f"wrote {f}")
    return 0


def add_commands(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """The ``mpma`` command and its ``train`` and ``play`` actions."""
    p = sub.add_parser("mpma", help="paired inverse/forward models learn the YMCA (002) or Bandai gestures")
    actions = p.add_subparsers(dest="mpma_action", required=True)
    t = actions.add_parser("train", help="train on a demonstration until the stopping rule (or --max-epochs)")
    t.add_argument("--robot", default="hoap", help="a bundled robot or a spec file (default hoap)")
    t.add_argument("--data", default="ymca", help="ymca (key postures, Fig. 2) or bandai (real gestures); default ymca")
    t.add_argument("--out", required=True, help="the model file to write (.npz)")
    t.add_argument("--plant", default="kinematic", help="kinematic (fast) or pybullet (default kinematic)")
    t.add_argument("--condition", default="self", help="self (self-organised) or context (predictors pre-trained)")
    t.add_argument(
        "--joints",
        default="",
        help="four (default: one shoulder joint and the elbow per arm), full (every joint of both arms), or "
        "comma-separated names (4 for the ymca: left shoulder, left elbow, right shoulder, right elbow)",
    )
    t.add_argument(
        "--gestures",
        default="",
        help="bandai: comma-separated dataset-2 gestures (default wave-left-hand,wave-right-hand,wave-both-hands,"
        "raise-up-both-hands)",
    )
    t.add_argument("--style", default="normal", help="bandai: the performing style (default normal)")
    t.add_argument(
        "--takes", default="", help="bandai: comma-separated takes (default 001,002: the development part; 003 refused)"
    )
    t.add_argument(
        "--bandai-root",
        default="",
        help="bandai: the folder of dataset-2/ (default $KINRETARGET_BANDAI, else ../shared/data/mocap/bandai)",
    )
    t.add_argument("--seed", type=int, default=0, help="the seed of the weights and the noise (default 0)")
    t.add_argument("--max-epochs", type=int, default=3000, help="end an unconverged training here (default 3000)")
    t.set_defaults(func=_cmd_train)
    q = actions.add_parser("play", help="dance a trained model in PyBullet (DIRECT): the λ plot and a report")
    q.add_argument("model", help="a model file written by mpma train")
    q.add_argument("--out", default="out", help="the folder of the plot and the report (default out/)")
    q.set_defaults(func=_cmd_play)
