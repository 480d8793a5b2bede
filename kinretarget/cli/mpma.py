"""The ``mpma`` command: paired inverse/forward models learn the YMCA (002), then dance it in PyBullet."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from kinretarget.errors import InvalidInputError

__all__ = ["add_commands"]

DATA_SETS = ("ymca",)


def _cmd_train(args: argparse.Namespace) -> int:
    import numpy as np

    from kinretarget.cli.common import robot_from_arg
    from kinretarget.mpma import BulletPlant, KinematicPlant, Mpma, MpmaParams, Plant, train, write_model, ymca
    from kinretarget.options import choice

    choice("data set", args.data, DATA_SETS, hint="the Bandai gestures are not a data set of mpma yet")
    plant_kind = choice("plant", args.plant, ("kinematic", "pybullet"))
    if args.max_epochs < 1:
        raise InvalidInputError(f"--max-epochs must be >= 1, got {args.max_epochs}")
    robot = robot_from_arg(args.robot)
    joints = [j.strip() for j in args.joints.split(",")] if args.joints else None
    dance = ymca(robot, joints)
    params = MpmaParams(max_epochs=args.max_epochs)
    rng = np.random.default_rng(args.seed)
    mpma = Mpma(params, len(dance.scale.names), dance.context.shape[1], rng)
    plant: Plant = (
        BulletPlant(robot, dance.scale.names, params.dt)
        if plant_kind == "pybullet"
        else KinematicPlant(len(dance.scale.names), params.dt)
    )
    start = time.perf_counter()
    try:
        training = train(mpma, plant, dance, rng, condition=args.condition)
    finally:
        plant.close()
    seconds = time.perf_counter() - start
    print(f"{robot.name} {', '.join(dance.scale.names)}: {training.report(params.stop_threshold)}")
    print(
        f"{training.epochs} epochs in {seconds:.1f} s ({1000 * seconds / training.epochs:.1f} ms/epoch, {plant_kind})"
    )
    info = {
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
    p = sub.add_parser("mpma", help="paired inverse/forward models learn the YMCA (002) and dance it in PyBullet")
    actions = p.add_subparsers(dest="mpma_action", required=True)
    t = actions.add_parser("train", help="train on a demonstration until the stopping rule (or --max-epochs)")
    t.add_argument("--robot", default="hoap", help="a bundled robot or a spec file (default hoap)")
    t.add_argument("--data", default="ymca", help="the demonstration (default ymca)")
    t.add_argument("--out", required=True, help="the model file to write (.npz)")
    t.add_argument("--plant", default="kinematic", help="kinematic (fast) or pybullet (default kinematic)")
    t.add_argument("--condition", default="self", help="self (self-organised) or context (predictors pre-trained)")
    t.add_argument("--joints", default="", help="4 joints: left shoulder, left elbow, right shoulder, right elbow")
    t.add_argument("--seed", type=int, default=0, help="the seed of the weights and the noise (default 0)")
    t.add_argument("--max-epochs", type=int, default=3000, help="end an unconverged training here (default 3000)")
    t.set_defaults(func=_cmd_train)
    q = actions.add_parser("play", help="dance a trained model in PyBullet (DIRECT): the λ plot and a report")
    q.add_argument("model", help="a model file written by mpma train")
    q.add_argument("--out", default="out", help="the folder of the plot and the report (default out/)")
    q.set_defaults(func=_cmd_play)
