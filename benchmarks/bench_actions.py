"""Seed 001's experiment (§III) on synthetic pushes: four directions, any distance, learnt without labels.

Per seed, noise level and number of demonstrations: pushes of the box in the four directions (as many
of each), distances drawn uniformly in ``[0.05, 0.4]`` m, shown in a random order to an
:class:`~kinretarget.actions.ActionLearner` (default parameters). Measured:

- classification accuracy: the classes are unnamed, so each class is matched to one direction by the
  assignment that agrees with most demonstrations (Hungarian); a demonstration is right when its class is
  its direction's; also the number of classes (the paper: 4);
- parameter error: ``|parameter / distance - 1|`` for the parameter (the segment's arc length) and for
  001's "arc length of the final state" (``final_arc_length``);
- online accuracy: 8 new pushes (2 per direction) classified, without learning, from the frames seen up
  to 25, 50, 75 and 100 % of the box's motion (by time, from its true start to its true stop);
- the online update time per frame (``ActionLearner.update``: segmentation of the frames so far and
  the Viterbi lattice grown by the new frame), goal at most 5 ms at the 95th percentile, on a learner of
  the largest set; against classifying each prefix from scratch on the same frames (the baseline).

Run: ``python benchmarks/bench_actions.py [--seeds 10] [--quick] [--online-only]``; prints markdown tables.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_ik import machine

from kinretarget.actions import (
    DIRECTION_NAMES,
    ActionBehaviours,
    ActionLearner,
    ObjectDemo,
    SyntheticPush,
    synthetic_push,
)

FRACTIONS = (0.25, 0.5, 0.75, 1.0)
FRAME_GOAL = 5.0  # [ms] per online frame


@dataclass(frozen=True)
class Run:
    """One seed's figures."""

    accuracy: float  # [%]
    n_classes: int
    parameter_error: float  # mean relative error of the parameter
    final_error: float  # mean relative error of the final state's arc length
    online: tuple[float, ...]  # [%] at each of FRACTIONS
    learn_time: float  # [s] all presentations


def _pushes(rng: np.random.Generator, per_direction: int, noise: float) -> list[SyntheticPush]:
    pushes = [
        synthetic_push(k, float(rng.uniform(0.05, 0.4)), rng, noise=noise)
        for k in DIRECTION_NAMES
        for _ in range(per_direction)
    ]
    return [pushes[i] for i in rng.permutation(len(pushes))]


def _assignment(labels: list[int | None], directions: list[str]) -> dict[int, str]:
    """Class label -> direction, the one-to-one assignment agreeing with most demonstrations."""
    classes = sorted({k for k in labels if k is not None})
    table = np.zeros((len(classes), len(DIRECTION_NAMES)))
    for k, d in zip(labels, directions, strict=True):
        if k is not None:
            table[classes.index(k), DIRECTION_NAMES.index(d)] += 1  # type: ignore[arg-type]
    rows, cols = linear_sum_assignment(-table)
    return {classes[r]: DIRECTION_NAMES[c] for r, c in zip(rows, cols, strict=True)}


def experiment(seed: int, noise: float, per_direction: int) -> Run:
    """Learn ``4 * per_direction`` pushes with ``noise`` [m], then classify 8 new ones online."""
    rng = np.random.default_rng(seed)
    pushes = _pushes(rng, per_direction, noise)
    learner = ActionLearner()
    start = time.perf_counter()
    for p in pushes:
        learner.present(p.demo)
    learn_time = time.perf_counter() - start
    directions = [p.direction for p in pushes]
    mapping = _assignment(learner.labels, directions)
    right = sum(mapping.get(k, "") == d for k, d in zip(learner.labels, directions, strict=True))  # type: ignore[arg-type]
    truth = np.array([p.distance for p in pushes])
    parameter = np.array([s.arc_length for s in learner.segments])
    final = np.array([learner.model.reaches[s[-1]] for s in learner.strings])
    online = []
    tests = _pushes(rng, 2, noise)
    for f in FRACTIONS:
        hits = 0
        for p in tests:
            seen = p.demo if f == 1.0 else p.demo.until(p.t_start + f * (p.t_stop - p.t_start))
            try:
                label = learner.classify(seen).label
            except ValueError:  # the box has not moved enough to be seen moving
                label = None
            hits += label is not None and mapping.get(label) == p.direction
        online.append(100.0 * hits / len(tests))
    return Run(
        accuracy=100.0 * right / len(pushes),
        n_classes=len(learner.classes),
        parameter_error=float(np.mean(np.abs(parameter / truth - 1.0))),
        final_error=float(np.mean(np.abs(final / truth - 1.0))),
        online=tuple(online),
        learn_time=learn_time,
    )


def novelty(seed: int, noise: float, per_direction: int = 4) -> tuple[float, float, float]:
    """Through the learner interface (:class:`ActionBehaviours`, labelled by direction): one direction left
    out of the learning; new pushes of the known directions recognised right and called novel [%], and
    those of the left-out direction called novel [%], over each direction left out in turn."""
    right = false_alarm = hit = known = unknown = 0
    for left_out in DIRECTION_NAMES:
        rng = np.random.default_rng(seed)
        pushes = [p for p in _pushes(rng, per_direction, noise) if p.direction != left_out]
        behaviours = ActionBehaviours(100.0)
        behaviours.fit([p.demo for p in pushes], [p.direction for p in pushes])
        for p in _pushes(rng, 2, noise):
            verdict = behaviours.recognize(p.demo)
            if p.direction == left_out:
                unknown += 1
                hit += verdict.novel
            else:
                known += 1
                right += verdict.recognised == p.direction
                false_alarm += verdict.novel
    return 100.0 * right / known, 100.0 * false_alarm / known, 100.0 * hit / unknown


def novelty_table(seeds: int, noises: list[float]) -> None:
    """Print the novelty figures (the actions' own table beside the recognition harness's)."""
    print("\nthrough the learner interface, one direction left out in turn (4 pushes per known direction, 8 "
          f"new pushes; {seeds} seeds):")  # fmt: skip
    print("| noise [mm] | known recognised [%] | known called novel [%] | left-out called novel [%] |")
    print("|---:|---:|---:|---:|")
    for noise in noises:
        rows = np.array([novelty(seed, noise / 1000.0) for seed in range(seeds)])
        print(f"| {noise:g} | " + " | ".join(f"{v:.1f}" for v in rows.mean(axis=0)) + " |", flush=True)


def frame_times(seed: int, per_direction: int, noise: float) -> tuple[np.ndarray, np.ndarray]:
    """[ms] the time of each online update while 8 new pushes are watched, after learning, and of the
    baseline measured on the same frames: classifying the frames seen so far from scratch (``classify``:
    segmentation and hmmlearn's Viterbi over the whole prefix)."""
    rng = np.random.default_rng(seed)
    learner = ActionLearner()
    learner.fit([p.demo for p in _pushes(rng, per_direction, noise)])
    online, scratch = [], []
    for p in _pushes(rng, 2, noise):
        learner.reset()
        for n, (x, t) in enumerate(zip(p.demo.positions, p.demo.times, strict=True), start=1):
            start = time.perf_counter()
            verdict = learner.update(x, t)
            online.append(1e3 * (time.perf_counter() - start))
            if verdict is not None:
                start = time.perf_counter()
                learner.classify(ObjectDemo(p.demo.positions[:n], p.demo.times[:n]))
                scratch.append(1e3 * (time.perf_counter() - start))
    return np.array(online), np.array(scratch)


def online_figures(per_direction: int) -> None:
    """Print the online update's time per frame against classifying each prefix from scratch."""
    times = [frame_times(seed, per_direction, 0.002) for seed in range(2)]
    ms = np.concatenate([t[0] for t in times])
    base = np.concatenate([t[1] for t in times])
    verdict = "meets" if np.quantile(ms, 0.95) <= FRAME_GOAL else "misses"
    print(f"\nonline update per frame ({4 * per_direction} pushes learnt, 2 mm noise, {ms.size} frames): median "
          f"{np.median(ms):.2f} ms, 95th percentile {np.quantile(ms, 0.95):.2f} ms, max {ms.max():.2f} ms "
          f"({verdict} the {FRAME_GOAL:g} ms goal at the 95th percentile)")  # fmt: skip
    print(f"baseline, each prefix classified from scratch ({base.size} frames): median {np.median(base):.2f} ms, "
          f"95th percentile {np.quantile(base, 0.95):.2f} ms; ratio of medians {np.median(base) / np.median(ms):.1f}x, "
          f"of 95th percentiles {np.quantile(base, 0.95) / np.quantile(ms, 0.95):.1f}x")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 1.0, 2.0, 3.0, 4.0], help="[mm]")
    parser.add_argument("--per-direction", type=int, nargs="+", default=[2, 4, 8])
    parser.add_argument("--quick", action="store_true", help="3 seeds, two noise levels, two sizes")
    parser.add_argument("--online-only", action="store_true", help="only the online update's time per frame")
    parser.add_argument("--novelty-only", action="store_true", help="only the learner interface's novelty table")
    args = parser.parse_args()
    if args.online_only:
        online_figures(max(args.per_direction))
        return
    if args.novelty_only:
        novelty_table(args.seeds, args.noise)
        return
    if args.quick:
        args.seeds, args.noise, args.per_direction = 3, [0.0, 2.0], [2, 4]
    print(f"machine: {machine()}; {args.seeds} seeds per row\n")
    print("| noise [mm] | demos | accuracy [%] | classes | parameter error [%] | final-state error [%] | "
          + " | ".join(f"online {int(100 * f)} % [%]" for f in FRACTIONS) + " | learning [s] |")  # fmt: skip
    print("|" + "---:|" * (7 + len(FRACTIONS)))
    for noise in args.noise:
        for n in args.per_direction:
            runs = [experiment(seed, noise / 1000.0, n) for seed in range(args.seeds)]
            acc = np.array([r.accuracy for r in runs])
            classes = np.array([r.n_classes for r in runs])
            online = np.array([r.online for r in runs]).mean(axis=0)
            cells = [
                f"{noise:g}",
                f"{4 * n}",
                f"{acc.mean():.1f} (min {acc.min():.0f})",
                f"{classes.mean():.1f} ({classes.min()}-{classes.max()})",
                f"{100 * np.mean([r.parameter_error for r in runs]):.1f}",
                f"{100 * np.mean([r.final_error for r in runs]):.1f}",
                *[f"{v:.0f}" for v in online],
                f"{np.mean([r.learn_time for r in runs]):.2f}",
            ]
            print("| " + " | ".join(cells) + " |", flush=True)
    online_figures(max(args.per_direction))
    novelty_table(args.seeds, args.noise)


if __name__ == "__main__":
    main()
