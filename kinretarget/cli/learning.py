"""The commands of the learning layers: ``learn``, ``recognize``, ``language``, ``mimic``."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.cli.common import robot_from_arg
from kinretarget.errors import InvalidInputError
from kinretarget.options import SIDES

if TYPE_CHECKING:
    from kinretarget.recognition import Recognizer
    from kinretarget.recognition.frontend import FrontEnd

__all__ = ["add_commands"]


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
    encoding = args.encoding or (existing.encoding.value if existing is not None else "paths")
    labels = [args.name] * len(args.inputs) if args.name is not None else [Path(i).stem for i in args.inputs]
    front = _repertoire_pipeline(args.robot, encoding)
    if existing is not None:
        _check_grid(path, existing.grid, front)
    repertoire = existing if existing is not None else front.repertoire()
    if args.replace:
        for label in sorted(set(labels) & set(repertoire.labels)):
            for old in repertoire.exemplars(label):
                repertoire.remove(old.name)
    for source, label in zip(args.inputs, labels, strict=True):
        obs = front.observe(source, label, args.skeleton)
        behaviour = dataclasses.replace(
            obs.behaviour, name=repertoire.free_name(label), label=label, performer=args.performer or ""
        )
        repertoire.add(behaviour)
        print(
            f"learnt {behaviour.name!r} (gesture {label!r}) from {Path(source).name}: {obs.report.n_frames} frames "
            f"-> {behaviour.n_frames} {encoding} elements on {front.robot}"
        )
    repertoire.save(path)
    print(
        f"wrote {path}: {len(repertoire)} behaviours of {front.robot} ({encoding}), {len(repertoire.labels)} "
        f"gestures: {', '.join(repertoire.labels)}"
    )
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
    if args.online:
        _print_online(recognizer, obs.behaviour.sequence, obs.times)
    verdict = recognizer.recognize(obs.behaviour)
    print(
        f"{Path(args.input).name}: {obs.report.n_frames} frames -> {obs.behaviour.n_frames} "
        f"{repertoire.encoding.value} elements on {repertoire.robot}; {len(repertoire.labels)} gestures "
        f"({len(repertoire)} exemplars; tau {verdict.tau:.3f}; gesture rule: {_rule(recognizer)})"
    )
    width = max(len("gesture"), *(len(n) for n in verdict.names))
    print(f"  {'gesture'.ljust(width)}  confidence  distance")
    for i in np.argsort(-verdict.confidences, kind="stable"):
        print(f"  {verdict.names[i].ljust(width)}  {verdict.confidences[i]:10.3f}  {verdict.distances[i]:8.4f}")
    why = recognizer.why(verdict)
    if verdict.novel:
        print(f"novel: {why}")
    else:
        print(f"recognised {verdict.best!r} (confidence {verdict.confidences.max():.2f}; {why})")
    if args.plot:
        print(f"  wrote {plot_confidences(recognizer, obs, args.plot)}")
    return 0


def _rule(recognizer: Recognizer) -> str:
    """How the gesture is chosen: the learnt correction (confidences from corrected distances) or the nearest."""
    if recognizer.correction.is_identity:
        return "nearest exemplar"
    return "learnt across performers"


def _print_online(recognizer: Recognizer, sequence: np.ndarray, times: np.ndarray) -> None:
    """The verdict as the performance unfolds: at each change, and at 25, 50, 75 and 100 % of it."""
    T = len(sequence)
    marks = {max(0, int(np.ceil(f * T)) - 1) for f in (0.25, 0.5, 0.75, 1.0)}
    recognizer.reset()
    shown = None
    print("online (open end: the best-matching start of each gesture):")
    for t, frame in enumerate(sequence):
        recognizer.update(frame)
        verdict = recognizer.result(complete=False)
        now = verdict.recognised or "novel"
        # the first frame ties every gesture (nothing has moved yet): the verdict starts from the second
        if t > 0 and (now != shown or t in marks):
            best = f"best {verdict.best!r} {verdict.confidences.max():.2f}" if verdict.best else "nothing known"
            print(f"  {times[t]:6.2f} s  {100 * (t + 1) / T:5.1f} %  {now:<24} ({best})")
            shown = now
    recognizer.reset()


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


def add_commands(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """The commands of the learning layers: learn, recognize, language, mimic."""
    p = sub.add_parser("learn", help="retarget demonstrations and memorise them in a repertoire file")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="demonstration files (BVH, C3D, npz, csv)")
    p.add_argument("--robot", required=True, help="the imitator")
    p.add_argument("--repertoire", required=True, help="the repertoire file (.npz), created if missing")
    p.add_argument(
        "--encoding",
        choices=["cells", "paths"],
        default=None,
        help="behaviour encoding (default: the file's, or paths)",
    )
    p.add_argument(
        "--name",
        default=None,
        help="the gesture every INPUT is an exemplar of (default: each file's stem); a known one gets more exemplars",
    )
    p.add_argument("--replace", action="store_true", help="forget the gesture's earlier exemplars first")
    p.add_argument(
        "--performer",
        default=None,
        help="who performed the INPUTs (a person or a style): novelty is calibrated across performers",
    )
    p.add_argument("--skeleton", default=None, help="skeleton preset (default: detected from the joint names)")
    p.set_defaults(func=_cmd_learn)
    p = sub.add_parser("recognize", help="recognise a demonstration against a repertoire file")
    p.add_argument("input", help="the demonstration file (BVH, C3D, npz, csv)")
    p.add_argument("--repertoire", required=True, help="a repertoire written by `kinretarget learn`")
    p.add_argument("--plot", default=None, metavar="PNG", help="write the confidences over time (003 Fig. 8)")
    p.add_argument("--online", action="store_true", help="print the verdict as the performance unfolds")
    p.add_argument("--skeleton", default=None, help="skeleton preset (default: detected from the joint names)")
    p.set_defaults(func=_cmd_recognize)
    _add_language(sub)
    _add_mimic(sub)


def _add_language(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("language", help="gestural languages (004): `language build` learns one from motion files")
    p.add_argument("action", choices=["build"], help="build: motion files to a language file")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="motion files (BVH, C3D, ...) or trajectories (.npz)")
    p.add_argument("--robot", default="cog", help="the robot (default: cog; needs cog's torso-arm chain)")
    p.add_argument("--out", required=True, help="the language file (.npz)")
    p.add_argument("--side", choices=SIDES, default="right", help="the arm of the chain")
    p.add_argument("--epsilon", type=float, default=0.02, help="clustering threshold per dimension [rad]")
    p.add_argument("--zeta", type=float, default=0.02, help="reconstruction threshold per dimension [rad]")
    p.add_argument("--n-via", type=int, default=5, help="via points per joint")
    p.add_argument("--stroke", type=float, default=1.0, help="zero-acceleration stroke peak speed [rad/s]")
    p.set_defaults(func=_cmd_language)


def _add_mimic(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("mimic", help="answer a 2-D hand path with a primitive of a gestural language")
    p.add_argument("input", help="a 2-D path (.csv/.npy: y, z or t, y, z) or a motion file (its wrist's path)")
    p.add_argument(
        "--language",
        default=None,
        help="a language written by `kinretarget language build` (default: the bundled CMU clip's, built once)",
    )
    p.add_argument("--robot", default=None, help="the robot (default: the language's; cog for the bundled one)")
    p.add_argument("--hand", choices=SIDES, default="right", help="the wrist of a motion file")
    p.add_argument("--out", default="out", help="output folder for the trajectory .npz (default: out)")
    p.add_argument("--simulate", action="store_true", help="execute the response in PyBullet and report F")
    p.add_argument(
        "--sequence", action="store_true", help="cut the path where the hand slows and answer each piece in turn"
    )
    p.add_argument(
        "--margin", type=float, default=0.0, help="self-collision margin of the answers [m] (default 0: no contact)"
    )
    p.set_defaults(func=_cmd_mimic)
