"""The ``sequences`` command: learn movement sequences from joint trajectories (000), recognise them, play
them back as executable trajectories."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.errors import InvalidInputError

if TYPE_CHECKING:
    from kinretarget.sequences import MovementSequences
    from kinretarget.trajectory import JointTrajectory

__all__ = ["add_commands", "frames_at"]

DEFAULT_RATE = 100.0  # [Hz] a new model's frame rate: 000 §4.3's aerobic sequences are at 100 Hz


def frames_at(trajectory: JointTrajectory, joint_names: tuple[str, ...], rate: float) -> np.ndarray:
    """``(T', n)`` the trajectory's values of ``joint_names`` [rad] resampled every ``1 / rate`` s.

    A retimed trajectory (``kinretarget retarget``) has uneven steps; the hierarchy reads frames at one rate.

    Raises:
        InvalidInputError: joints the trajectory lacks, or fewer than two frames.
    """
    missing = [j for j in joint_names if j not in trajectory.joint_names]
    if missing:
        raise InvalidInputError(
            f"the trajectory of {trajectory.robot!r} has no values for joints {', '.join(missing[:6])}: "
            "give a trajectory of the model's robot"
        )
    if trajectory.n_frames < 2:
        raise InvalidInputError(f"a trajectory of {trajectory.n_frames} frame(s) has no movement to learn")
    t = np.asarray(trajectory.time, dtype=float)
    t_new = np.arange(t[0], t[-1] + 0.5 / rate, 1.0 / rate)
    columns = [trajectory.joint_names.index(j) for j in joint_names]
    return np.stack([np.interp(t_new, t, trajectory.positions[:, c]) for c in columns], axis=1)


def _model(args: argparse.Namespace, first: JointTrajectory) -> MovementSequences:
    from kinretarget.robots import load_robot
    from kinretarget.sequences import MovementSequences

    path = Path(args.model)
    if path.exists():
        return MovementSequences.load(path, robot=first.robot)
    robot = load_robot(args.robot or first.robot)
    rate = DEFAULT_RATE if args.rate is None else float(args.rate)
    return MovementSequences.for_robot(robot, rng=np.random.default_rng(args.seed), rate=rate)


def _cmd_play(args: argparse.Namespace) -> int:
    """Each behaviour named in INPUT played back, made valid and executable, written; executed if asked."""
    from kinretarget.cli.motion import simulate_trajectory
    from kinretarget.executable import make_executable
    from kinretarget.outputs import OutputSet
    from kinretarget.robots import load_robot
    from kinretarget.sequences import MovementSequences, play, valid_motion
    from kinretarget.viz import plot_joints

    if not Path(args.model).exists():
        raise InvalidInputError(f"{args.model} does not exist: `kinretarget sequences learn ... --model` it first")
    model = MovementSequences.load(Path(args.model))
    robot = load_robot(model.layout.robot)
    missing = [name for name in args.inputs if name not in model.names]
    if missing:
        from kinretarget.errors import UnknownNameError

        raise UnknownNameError("behaviour", missing[0], model.names, hint=f"the behaviours {args.model} learnt")
    out = Path(args.out)
    for name in args.inputs:
        shown = play(model, name, robot)
        motion = valid_motion(shown, robot)
        trajectory, _ = make_executable(motion, robot)
        stem = out / f"{name}_played"
        with OutputSet(out, stem.name) as files:
            trajectory.save(files.path(".npz"))
            plot_joints(trajectory, robot, files.path(".png"))
        print(
            f"{name}: {len(shown.movements)} movements, {shown.trajectory.time[-1]:.2f} s played, "
            f"{trajectory.time[-1]:.2f} s executable; wrote {files.final('.npz')} and {files.final('.png')}"
        )
        if args.simulate:
            simulate_trajectory(trajectory, robot, stem, mode="position", gui=False, slow=False)
    return 0


def _cmd_sequences(args: argparse.Namespace) -> int:
    from kinretarget.io import read_joint_trajectory

    if args.action == "play":
        return _cmd_play(args)
    if args.action == "recognize" and not Path(args.model).exists():
        raise InvalidInputError(f"{args.model} does not exist: `kinretarget sequences learn ... --model` it first")
    trajectories = [read_joint_trajectory(p) for p in args.inputs]  # every input read before anything is learnt
    model = _model(args, trajectories[0])
    layout = model.layout
    performances = [frames_at(traj, layout.joint_names, layout.rate) for traj in trajectories]
    if args.action == "learn":
        for source, frames in zip(args.inputs, performances, strict=True):
            shown = model.present(frames, args.name, source=str(source))
            word = "new behaviour" if shown.new else "learnt by"
            print(f"{Path(source).name}: {len(shown.symbols)} movements -> {word} {shown.name!r} (HMM {shown.learner})")
        print(f"wrote {model.save(Path(args.model))}: {len(model.names)} behaviours of {layout.robot}")
        return 0
    if not model.names:
        raise InvalidInputError(f"{args.model} has learnt no behaviour: `kinretarget sequences learn` some first")
    for source, frames in zip(args.inputs, performances, strict=True):
        if args.online:
            model.reset()
            marks = {max(0, int(np.ceil(f * len(frames))) - 1): f for f in (0.25, 0.5, 0.75, 1.0)}
            for t, frame in enumerate(frames):
                model.update(frame)
                if t in marks:
                    now = model.result(complete=False)
                    print(f"  {marks[t]:4.0%} of {Path(source).name}: {now.recognised or 'novel'} (best {now.best!r})")
            model.reset()
        print(f"{Path(source).name}: {model.recognize(frames)}")
    return 0


def add_commands(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """The ``sequences`` command."""
    p = sub.add_parser(
        "sequences", help="movement sequences (000): learn them from joint trajectories without labels, recognise"
    )
    p.add_argument(
        "action", choices=["learn", "recognize", "play"], help="learn into --model, recognise with it, or play back"
    )
    p.add_argument(
        "inputs", nargs="+", metavar="INPUT", help="joint trajectories (.npz/.csv) of the model's robot; play: names"
    )
    p.add_argument("--model", required=True, help="the model .npz; learn creates it when missing, else learns on")
    p.add_argument("--robot", default=None, help="learn, new model: the robot (default: the first trajectory's)")
    p.add_argument("--name", default=None, help="learn: the behaviour every INPUT is (default: winner-takes-all)")
    p.add_argument(
        "--rate", type=float, default=None, help=f"learn, new model: frames per second (default {DEFAULT_RATE:g})"
    )
    p.add_argument("--seed", type=int, default=0, help="learn, new model: the random generator's seed (default 0)")
    p.add_argument("--online", action="store_true", help="recognize: the verdict at 25, 50, 75 and 100 %% of each")
    p.add_argument("--out", default="out", help="play: the folder of the trajectories and plots (default out/)")
    p.add_argument("--simulate", action="store_true", help="play: then execute each in PyBullet (headless)")
    p.set_defaults(func=_cmd_sequences)
