"""Recognition across performing styles (issue 15): every behaviour learner and baseline, the same protocols.

The harness is :mod:`kinretarget.recognition.benchmark` (P1: one exemplar per gesture; P2: leave one style out;
P3: online, at 25/50/75/100 % of each performance; novelty: each gesture withheld in turn), on the 14 Bandai-Namco
gestures of ``../shared/data/mocap/bandai`` (read-only, CC BY-NC: only counts, accuracies and confusion
matrices are written), retargeted once per robot (cached in the kinretarget cache, not in the repository).

Learners: the library's :class:`~kinretarget.recognition.Recognizer` (defaults: StyleFeatures, DTW normalised by
both lengths, SpreadRule novelty). With ``--sequences``, also seed 000's
:class:`~kinretarget.sequences.MovementSequences` on the robot's joint values of the same retargeting (every
protocol: it is online and has a novelty rule; settings chosen on the dev part, :func:`movement_sequences`).
With ``--baselines``, on the same features (``StyleFeatures(reach).transform``,
``(T, 12)``) and the same P1/P2 splits (they are batch classifiers: no online or novelty figures):

- 1-NN DTW (tslearn ``KNeighborsTimeSeriesClassifier(metric="dtw")``);
- MiniRocket (aeon ``MiniRocketClassifier``, each sequence resampled to 150 frames);
- a Gaussian HMM per gesture (hmmlearn; 6 left-right states, diagonal covariances, transitions fixed at 0.8 stay
  / 0.2 advance, means and covariances learnt; the highest log-likelihood per frame wins).

A baseline whose library is missing is reported as not installed (``pip install kinretarget[bench]``). With
``--strength S ...``, the Recognizer also with ``CrossPerformerDiscriminant(S)`` for each ``S`` (and
``--nearest``: with ``NearestExemplar()``), the sweep that chose the default strength on the dev part. Run::

    python benchmarks/bench_recognition_styles.py [--robots hoap talos] [--part eval [dev]] [--baselines] [--sequences]
        [--strength S ...] [--nearest] [--out docs/figures/recognition_benchmark] [--data DIR] [--cache DIR]

Writes ``results_<part>.json`` and ``.md`` (every figure; Recognizer / baseline ratios of the same run) and one
PNG of confusion matrices per robot, part and learner into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, cast

import numpy as np
from bench_ik import machine

from kinretarget.atomic import atomic_write_text
from kinretarget.errors import InvalidInputError
from kinretarget.learner import BehaviourLearner
from kinretarget.recognition import Recognizer, Repertoire, StyleFeatures
from kinretarget.recognition.benchmark import (
    BenchmarkResult,
    bandai_performances,
    evaluate,
    markdown_table,
    plot_confusions,
)
from kinretarget.recognition.discriminant import CrossPerformerDiscriminant, GestureRule, NearestExemplar
from kinretarget.robots import load_robot
from kinretarget.sequences import HierarchyParams, LearnerParams, MovementSequences, PrimitiveParams, arm_primitives

ROOT = Path(__file__).resolve().parents[1]
BANDAI = ROOT.parent / "shared" / "data" / "mocap" / "bandai"
MISSING = "not installed (pip install kinretarget[bench])"
FRAMES = 150  # MiniRocket needs one length: the median Bandai clip has ~130 frames at 30 Hz
HMM_STATES = 6

Predict = Callable[[list[np.ndarray]], list[str]]
Maker = Callable[[list[np.ndarray], list[str]], Predict]  # fit on (T, F) features and labels


def _tslearn_dtw(X: list[np.ndarray], y: list[str]) -> Predict:
    from tslearn.neighbors import KNeighborsTimeSeriesClassifier
    from tslearn.utils import to_time_series_dataset

    model = KNeighborsTimeSeriesClassifier(n_neighbors=1, metric="dtw").fit(to_time_series_dataset(X), y)
    return lambda xs: [str(a) for a in model.predict(to_time_series_dataset(xs))]


def _resampled(x: np.ndarray) -> np.ndarray:
    """``(F, FRAMES)``: each feature linearly resampled."""
    t = np.linspace(0, len(x) - 1, FRAMES)
    return np.stack([np.interp(t, np.arange(len(x)), x[:, f]) for f in range(x.shape[1])])


def _minirocket(X: list[np.ndarray], y: list[str]) -> Predict:
    from aeon.classification.convolution_based import MiniRocketClassifier

    model = MiniRocketClassifier(random_state=0).fit(np.stack([_resampled(x) for x in X]), np.array(y))
    return lambda xs: [str(a) for a in model.predict(np.stack([_resampled(x) for x in xs]))]


def _hmm(X: list[np.ndarray], y: list[str]) -> Predict:
    from hmmlearn.hmm import GaussianHMM

    models = {}
    for g in sorted(set(y)):
        own = [x for x, label in zip(X, y, strict=True) if label == g]
        # left-right, transitions fixed (0.8 stay, 0.2 advance): only the means and covariances are learnt
        m = GaussianHMM(HMM_STATES, "diag", min_covar=1e-3, n_iter=30, random_state=0, params="mc", init_params="mc")
        m.startprob_ = np.eye(HMM_STATES)[0]
        m.transmat_ = 0.8 * np.eye(HMM_STATES) + 0.2 * np.eye(HMM_STATES, k=1)
        m.transmat_[-1, -1] = 1.0
        models[g] = m.fit(np.concatenate(own), [len(x) for x in own])

    def predict(xs: list[np.ndarray]) -> list[str]:
        return [max(models, key=lambda g: float(models[g].score(x)) / len(x)) for x in xs]

    return predict


BASELINES: dict[str, tuple[str, Maker]] = {
    "1-NN DTW (tslearn)": ("tslearn", _tslearn_dtw),
    "MiniRocket (aeon)": ("aeon", _minirocket),
    "HMM per gesture (hmmlearn)": ("hmmlearn", _hmm),
}


@dataclass(frozen=True)
class _Answer:
    """A baseline's verdict: its class, never novel (the :class:`~kinretarget.learner.Verdict` fields)."""

    names: tuple[str, ...]
    confidences: np.ndarray
    best: str | None
    novel: bool = False
    complete: bool = True

    @property
    def recognised(self) -> str | None:
        return self.best


class BaselineLearner:
    """A batch classifier on the library's StyleFeatures, as a behaviour learner for P1 and P2 only."""

    input_kind = "paths"

    def __init__(self, repertoire: Repertoire, maker: Maker) -> None:
        self.features = StyleFeatures(reach=repertoire.reach or 0.5)
        self.names: tuple[str, ...] = ()
        self._maker = maker
        self._predict: Predict | None = None

    def _x(self, sequence: np.ndarray) -> np.ndarray:
        f = self.features.transform(sequence).sequence
        return np.ascontiguousarray(f.reshape(len(f), -1))

    def fit(
        self,
        performances: Sequence[Any],
        names: Sequence[str] | None = None,
        *,
        performers: Sequence[str] | None = None,
    ) -> tuple[str, ...]:
        """Learn a classifier of the labelled performances (``performers`` unused: no novelty rule)."""
        if names is None:
            raise InvalidInputError("a baseline learns from labelled performances only: give names")
        self._predict = self._maker([self._x(p) for p in performances], [str(n) for n in names])
        self.names = tuple(sorted(set(names)))
        return tuple(names)

    def recognize(self, performance: Any) -> _Answer:
        if self._predict is None:
            raise InvalidInputError("fit the baseline before recognising a performance")
        best = self._predict([self._x(performance)])[0]
        return _Answer(self.names, np.array([float(n == best) for n in self.names]), best)

    def _offline(self, *args: Any, **kwargs: Any) -> Any:
        raise InvalidInputError("a batch baseline has no online protocol: evaluate it with online=False, novelty=False")

    reset = update = result = learn = _offline


def movement_sequences(template: Repertoire) -> MovementSequences:
    """Seed 000's hierarchy on the robot's joint values (30 Hz), with the settings chosen on the dev part:
    shoulder + elbow primitives, ``min_travel`` 0.1 rad (the gestures' smaller movements), 16 HMMs."""
    robot = load_robot(template.robot)
    params = HierarchyParams(primitive=PrimitiveParams(min_travel=0.1), learner=LearnerParams(n_learners=16))
    return MovementSequences.for_robot(
        robot, rng=np.random.default_rng(0), rate=30.0, params=params, primitives=arm_primitives(robot)
    )


def installed(module: str) -> bool:
    try:
        __import__(module)
    except ImportError:
        return False
    return True


def rules(args: argparse.Namespace) -> dict[str, GestureRule]:
    """The Recognizer's other gesture rules asked for (``--strength``, ``--nearest``), by result name."""
    out: dict[str, GestureRule] = {f"Recognizer, strength {s:g}": CrossPerformerDiscriminant(s) for s in args.strength}
    return out | ({"Recognizer, nearest exemplar": NearestExemplar()} if args.nearest else {})


def run(robot: str, parts: Sequence[str], args: argparse.Namespace) -> tuple[list[BenchmarkResult], dict[str, str]]:
    """Every learner on ``robot`` for each part; the baselines not installed, with why."""
    start = time.perf_counter()
    performances, template = bandai_performances(args.data, robot, args.cache)
    seconds = time.perf_counter() - start
    print(f"{robot}: {len(performances)} performances (retargeted or read from the cache in {seconds:.0f} s)")
    results, missing = [], {}
    joints = bandai_performances(args.data, robot, args.cache, kind="joints")[0] if args.sequences else []
    for part in parts:
        start = time.perf_counter()
        results.append(evaluate(performances, template, part))
        print(f"  {part}: Recognizer in {time.perf_counter() - start:.0f} s", flush=True)
        for name, rule in rules(args).items():
            start = time.perf_counter()

            def with_rule(rep: Repertoire, rule: GestureRule = rule) -> BehaviourLearner:
                return Recognizer(rep, gesture_rule=rule)

            results.append(evaluate(performances, template, part, with_rule, name))
            print(f"  {part}: {name} in {time.perf_counter() - start:.0f} s", flush=True)
        if args.sequences:
            start = time.perf_counter()
            results.append(evaluate(joints, template, part, movement_sequences, "MovementSequences"))
            print(f"  {part}: MovementSequences (joints) in {time.perf_counter() - start:.0f} s", flush=True)
        for name, (module, maker) in BASELINES.items() if args.baselines else ():
            if not installed(module):
                missing[name] = MISSING
                continue
            start = time.perf_counter()

            def factory(rep: Repertoire, maker: Maker = maker) -> BehaviourLearner:
                return cast(BehaviourLearner, BaselineLearner(rep, maker))

            results.append(evaluate(performances, template, part, factory, name, online=False, novelty=False))
            print(f"  {part}: {name} in {time.perf_counter() - start:.0f} s", flush=True)
    return results, missing


def ratios(results: Sequence[BenchmarkResult]) -> list[str]:
    """Markdown rows: the Recognizer's accuracies and times over each baseline's, same robot and part."""
    rows = ["| robot | part | Recognizer / | P1 all | P1 d2 | P2 all | P2 d2 | learn time | recognise time |"]
    rows.append("|---|---|---|---|---|---|---|---|---|")
    for r in results:
        ours = next(o for o in results if o.learner == "Recognizer" and (o.robot, o.part) == (r.robot, r.part))
        if r.learner.startswith("Recognizer"):  # ours, and ours with another rule
            continue
        cells = [ours.figures[k] / v if (v := r.figures[k]) else None for k in ("P1", "P1 d2", "P2", "P2 d2")]  # type: ignore[operator]
        cells += [(ours.seconds[k] or 0) / (r.seconds[k] or 1) for k in ("learn", "recognise")]
        rows.append(
            f"| {r.robot} | {r.part} | {r.learner} | "
            + " | ".join("n/a" if c is None else f"{c:.2f}" for c in cells)
            + " |"
        )
    return rows


def write(out: Path, part: str, results: list[BenchmarkResult], missing: dict[str, dict[str, str]], argv: str) -> None:
    """``results_<part>.json`` and ``.md``, and the confusion matrices' PNGs."""
    mine = [r for r in results if r.part == part]
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [f"# Recognition across styles: {part} part", "", f"`{argv}` ({stamp}; {machine()})", ""]
    lines += [
        markdown_table(mine),
        "Ratios, the Recognizer's figure over the baseline's (accuracy > 1, time < 1: the Recognizer does better):",
        "",
        *ratios(mine),
        "",
    ]
    lines += [f"- {robot}: {name}: {why}" for robot, m in missing.items() for name, why in m.items()]
    lines += ["", "P2 per style held out (Recognizer):", ""]
    lines += [
        f"- {r.robot}: " + ", ".join(f"{s} {100 * a:.0f} %" for s, a in r.p2_styles)
        for r in mine
        if r.learner == "Recognizer"
    ]
    atomic_write_text(out / f"results_{part}.md", "\n".join(lines) + "\n")
    data = {
        "command": argv,
        "date": stamp,
        "machine": machine(),
        "missing": missing,
        "results": [json.loads(r.to_json()) for r in mine],
    }
    atomic_write_text(out / f"results_{part}.json", json.dumps(data, indent=1) + "\n")
    for r in mine:
        plot_confusions(r, out)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["hoap", "talos"], help="bundled robots (default: hoap talos)")
    parser.add_argument("--part", nargs="+", choices=["dev", "eval"], default=["eval"], help="the parts tested")
    parser.add_argument("--baselines", action="store_true", help="also the tslearn, aeon and hmmlearn baselines")
    parser.add_argument("--sequences", action="store_true", help="also seed 000's MovementSequences (joint space)")
    parser.add_argument("--strength", nargs="*", type=float, default=[], help="also these gesture-rule strengths")
    parser.add_argument("--nearest", action="store_true", help="also the nearest-exemplar gesture rule")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "figures" / "recognition_benchmark")
    parser.add_argument("--data", type=Path, default=BANDAI, help="the Bandai folder (dataset-1/, dataset-2/)")
    parser.add_argument("--cache", type=Path, default=None, help="cache root (default: the kinretarget cache)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="    %(message)s")
    # what the baselines say of themselves, not of the results: an EM step that loses a rounding error of
    # log-likelihood, a still arm's constant channels, tslearn without h5py
    logging.getLogger("hmmlearn").setLevel(logging.ERROR)
    warnings.filterwarnings("ignore", category=UserWarning, module="aeon|tslearn")
    print(f"machine: {machine()}")
    results, missing = [], {}
    for robot in args.robots:
        got, missing[robot] = run(robot, args.part, args)
        results += got
    print(markdown_table(results))
    print("\n".join(ratios(results)))
    for robot, m in missing.items():
        for name, why in m.items():
            print(f"{robot}: {name}: {why}")
    command = "python benchmarks/bench_recognition_styles.py " + " ".join(sys.argv[1:] if argv is None else argv)
    for part in args.part:
        write(args.out, part, results, missing, command)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
