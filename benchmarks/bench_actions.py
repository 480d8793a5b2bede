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
  Viterbi decoding), goal at most 5 ms, on a learner of the largest set.

Run: ``python benchmarks/bench_actions.py [--seeds 10] [--quick]``; prints markdown tables.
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

from kinretarget.actions import DIRECTION_NAMES, ActionLearner, SyntheticPush, synthetic_push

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


def frame_times(seed: int, per_direction: int, noise: float) -> np.ndarray:
    """[ms] the time of each online update while 8 new pushes are watched, after learning."""
    rng = np.random.default_rng(seed)
    learner = ActionLearner()
    learner.fit([p.demo for p in _pushes(rng, per_direction, noise)])
    out = []
    for p in _pushes(rng, 2, noise):
        learner.reset()
        for x, t in zip(p.demo.positions, p.demo.times, strict=True):
            start = time.perf_counter()
            learner.update(x, t)
            out.append(1e3 * (time.perf_counter() - start))
    return np.array(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 1.0, 2.0, 3.0, 4.0], help="[mm]")
    parser.add_argument("--per-direction", type=int, nargs="+", default=[2, 4, 8])
    parser.add_argument("--quick", action="store_true", help="3 seeds, two noise levels, two sizes")
    args = parser.parse_args()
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
    largest = max(args.per_direction)
    ms = np.concatenate([frame_times(seed, largest, 0.002) for seed in range(2)])
    verdict = "meets" if np.median(ms) <= FRAME_GOAL else "misses"
    print(f"\nonline update per frame ({4 * largest} pushes learnt, 2 mm noise, {ms.size} frames): median "
          f"{np.median(ms):.2f} ms, 95th percentile {np.quantile(ms, 0.95):.2f} ms, max {ms.max():.2f} ms "
          f"({verdict} the {FRAME_GOAL:g} ms goal)")  # fmt: skip


if __name__ == "__main__":
    main()
