"""Seed 000's experiment (§4.3, Table 1): 8 synthetic aerobic sequences on hoap, learnt without labels.

Per seed: a hierarchy of two base primitives (the 3 shoulder joints of each arm), 30 specializers (15 a
primitive) and 10 HMM sequence learners (:class:`~kinretarget.sequences.MovementSequences`, default
parameters) is shown 100 trials of the 8 sequences of :data:`~kinretarget.sequences.AEROBIC_SEQUENCES`,
each trial all 8 in a random order, each performance with fresh zero-mean Gaussian noise on the six
shoulder joints. Scored as in 000 §5: the learner that won a sequence most often over the 100 trials is
its learner; every other win counts as an error. That score cannot see two sequences sharing one
learner, so the number of sequences with a learner of their own is reported too.

Measured:

- Table 1 at each ``--noise`` level [deg] over ``--seeds`` seeds: per sequence the mean, spread (standard
  deviation) and range, beside the paper's column (88-100 %, mean 96 %; 000 does not give its noise);
- recognition as a function of the noise (``--curve`` levels, ``--curve-seeds`` seeds each), for each
  error bound of ``--bounds`` (the primitives' bound must grow with the noise);
- learning time: the 100 x 8 presentations (``MovementSequences.present``, segmentation to HMM update;
  the performances are made beforehand), goal at most 10 s;
- online recognition per frame (``update``), goal at most 1 ms, on 8 x 10 noisy performances.

Writes ``table1.md``, ``recognition.png`` and ``reconstruction.png`` (000 Fig. 4) into ``--out``
(default ``docs/figures/sequences``). Run: ``python benchmarks/bench_sequences.py [--quick]``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_ik import machine

import kinretarget as kr
from kinretarget.atomic import atomic_write_text
from kinretarget.sequences import (
    AEROBIC_SEQUENCES,
    HierarchyParams,
    MovementSequences,
    PrimitiveParams,
    perform,
    shoulder_primitives,
)
from kinretarget.sequences.plots import plot_reconstruction
from kinretarget.viz import save_figure

PAPER = (100, 93, 98, 99, 100, 98, 88, 92)  # 000 Table 1 [%] (the OCR prints the second row's "2" as "5")
LEARN_GOAL = 10.0  # [s] for 100 presentations of the 8 sequences
FRAME_GOAL = 1.0  # [ms] per online frame
OUT = Path(__file__).resolve().parents[1] / "docs" / "figures" / "sequences"


@dataclass(frozen=True)
class Run:
    """One seed's experiment."""

    wins: np.ndarray  # (8, H) wins of each learner per sequence
    learn_time: float  # [s] the presentations alone
    overflows: int  # vectors given to a full pool's nearest specializer

    @property
    def recognition(self) -> np.ndarray:
        """(8,) [%] 000's score: the share of wins of each sequence's most frequent learner."""
        out: np.ndarray = 100.0 * self.wins.max(axis=1) / self.wins.sum(axis=1)
        return out

    @property
    def own_learners(self) -> int:
        """Sequences whose most frequent learner is no other sequence's."""
        owner = self.wins.argmax(axis=1).tolist()
        return sum(owner.count(h) == 1 for h in owner)


def experiment(robot: kr.Robot, seed: int, noise_deg: float, trials: int, params: HierarchyParams | None = None) -> Run:
    """000 §4.3 with one seed: ``trials`` trials of the 8 sequences in random orders (default parameters)."""
    rng = np.random.default_rng(seed)
    shown = [
        (int(s), perform(robot, AEROBIC_SEQUENCES[s], noise=math.radians(noise_deg), rng=rng))
        for _ in range(trials)
        for s in rng.permutation(len(AEROBIC_SEQUENCES))
    ]
    hierarchy = MovementSequences.for_robot(robot, rng=np.random.default_rng(10_000 + seed), params=params)
    wins = np.zeros((len(AEROBIC_SEQUENCES), hierarchy.learners.n_learners), dtype=np.int64)
    start = time.perf_counter()
    for s, X in shown:
        wins[s, hierarchy.present(X).learner] += 1
    elapsed = time.perf_counter() - start
    return Run(wins, elapsed, sum(pool.overflows for pool in hierarchy.pools))


def online_frame_times(robot: kr.Robot, noise_deg: float) -> tuple[np.ndarray, float]:
    """Per-frame times [ms] of online recognition after 10 trials of learning, and the share recognised."""
    rng = np.random.default_rng(7)
    hierarchy = MovementSequences.for_robot(robot, rng=np.random.default_rng(17))
    owner: dict[int, str] = {}
    for _ in range(10):
        for s in rng.permutation(len(AEROBIC_SEQUENCES)):
            owner[int(s)] = hierarchy.present(
                perform(robot, AEROBIC_SEQUENCES[s], noise=math.radians(noise_deg), rng=rng)
            ).name
    times, right = [], 0
    for _ in range(10):
        for s, sequence in enumerate(AEROBIC_SEQUENCES):
            X = perform(robot, sequence, noise=math.radians(noise_deg), rng=rng)
            hierarchy.reset()
            for frame in X:
                t0 = time.perf_counter()
                hierarchy.update(frame)
                times.append(time.perf_counter() - t0)
            right += hierarchy.result().best == owner[s]
    return 1e3 * np.array(times), right / (10 * len(AEROBIC_SEQUENCES))


def table1(runs: list[Run], noise_deg: float, trials: int) -> list[str]:
    """Table 1 rows in Markdown, and printed."""
    R = np.stack([r.recognition for r in runs])  # (seeds, 8)
    shared = np.stack([[r.wins.argmax(axis=1).tolist().count(h) > 1 for h in r.wins.argmax(axis=1)] for r in runs])
    lines = [
        f"Table 1 at {noise_deg:g} deg of noise, {len(runs)} seeds x {trials} trials (000's score: the share of wins "
        "of each sequence's most frequent learner):",
        "",
        "| sequence | name | paper [%] | ours: mean ± std [%] | min–max [%] | learner shared in |",
        "|---|---|---|---|---|---|",
    ]
    for s, seq in enumerate(AEROBIC_SEQUENCES):
        lines.append(
            f"| {s + 1} | {seq.name} | {PAPER[s]} | {R[:, s].mean():.1f} ± {R[:, s].std():.1f} | "
            f"{R[:, s].min():.0f}–{R[:, s].max():.0f} | {int(shared[:, s].sum())} of {len(runs)} seeds |"
        )
    means = R.mean(axis=1)
    own = [r.own_learners for r in runs]
    lines += [
        f"| all | | {np.mean(PAPER):.0f} (88–100) | {means.mean():.1f} ± {means.std():.1f} | "
        f"{R.min():.0f}–{R.max():.0f} | own learner: {np.mean(own):.1f} of 8 (min {min(own)}) |",
    ]
    return lines


def curve(
    robot: kr.Robot, levels: list[float], seeds: int, trials: int, bound: float
) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """Per noise level [deg]: the mean recognition [%] per seed and the sequences with a learner of their own."""
    params = HierarchyParams(primitive=PrimitiveParams(error_bound=bound))
    out = []
    for level in levels:
        runs = [experiment(robot, 100 + s, level, trials, params) for s in range(seeds)]
        rec = np.array([r.recognition.mean() for r in runs])
        own = np.array([r.own_learners for r in runs], dtype=float)
        out.append((level, rec, own))
        print(
            f"  error bound {bound:g} rad, noise {level:4.1f} deg: recognition {rec.mean():5.1f} % (min "
            f"{rec.min():5.1f}), own learner {own.mean():.1f} of 8, overflows "
            f"{np.mean([r.overflows for r in runs]):.0f}",
            flush=True,
        )
    return out


Curve = list[tuple[float, np.ndarray, np.ndarray]]  # per noise level [deg]: recognition [%], own learners


def figure(tables: dict[float, list[Run]], curves: dict[float, Curve], path: Path) -> Path:
    """Table 1 beside the paper's at each noise level, and recognition against noise for each error bound."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4))
    FigureCanvasAgg(fig)
    left, right = fig.subplots(1, 2)
    x = np.arange(len(AEROBIC_SEQUENCES))
    width = 0.8 / (1 + len(tables))
    left.bar(x - 0.4 + width / 2, PAPER, width, color="0.6", label="000 Table 1")
    for j, ((noise, runs), colour) in enumerate(
        zip(tables.items(), ("tab:blue", "tab:orange", "tab:green"), strict=False)
    ):
        R = np.stack([r.recognition for r in runs])
        at = x - 0.4 + (j + 1.5) * width
        left.bar(at, R.mean(axis=0), width, yerr=R.std(axis=0), color=colour, capsize=2, label=f"ours, {noise:g} deg")
    left.set_xticks(x, [s.name for s in AEROBIC_SEQUENCES], rotation=35, ha="right", fontsize=7)
    left.set_ylim(0, 105)
    left.set_ylabel("recognition [%] (mean ± std over seeds)")
    left.set_title(f"Table 1: {len(next(iter(tables.values())))} seeds x 100 trials", fontsize=9)
    left.legend(fontsize=7, loc="lower left")
    for (bound, points), colour in zip(curves.items(), ("tab:blue", "tab:green", "tab:purple"), strict=False):
        levels = [p[0] for p in points]
        lo, hi = np.array([p[1].min() for p in points]), np.array([p[1].max() for p in points])
        right.plot(levels, [p[1].mean() for p in points], "o-", color=colour, label=f"recognition, bound {bound:g} rad")
        right.fill_between(levels, lo, hi, color=colour, alpha=0.15)
        own = [100 * p[2].mean() / 8 for p in points]
        right.plot(levels, own, "s--", color=colour, lw=0.8, label=f"own learner, bound {bound:g} rad")
    right.axhline(96, color="0.5", lw=0.8, ls=":", label="000: mean 96 %")
    right.set_xlabel("noise on the shoulder joints [deg]")
    right.set_ylabel("[%] (bands: min–max over seeds)")
    right.set_ylim(0, 105)
    right.set_title("recognition (000's score) and sequences with a learner of their own", fontsize=9)
    right.legend(fontsize=6, loc="lower left")
    for ax in (left, right):
        ax.grid(True, lw=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def timings(robot: kr.Robot, runs: list[Run], trials: int, noise_deg: float) -> list[str]:
    """The learning and online-recognition times against their goals."""
    learn = np.array([r.learn_time for r in runs]) * 100 / trials
    met = "met" if np.median(learn) <= LEARN_GOAL else "MISSED"
    out = [
        f"learning 100 x 8 presentations: median {np.median(learn):.2f} s (min {learn.min():.2f}, max "
        f"{learn.max():.2f}) over {len(runs)} seeds; goal <= {LEARN_GOAL:g} s: {met}"
    ]
    frames, right = online_frame_times(robot, noise_deg)
    met = "met" if np.percentile(frames, 99) <= FRAME_GOAL else "MISSED"
    out.append(
        f"online recognition per frame: median {np.median(frames):.3f} ms, p99 {np.percentile(frames, 99):.3f} ms, "
        f"max {frames.max():.2f} ms over {frames.size} frames; goal <= {FRAME_GOAL:g} ms: {met} (p99); online "
        f"verdicts right: {right:.0%}"
    )
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--noise", type=float, nargs="+", default=[2.0, 3.0], help="Table 1's noise levels [deg]")
    ap.add_argument("--curve", type=float, nargs="+", default=[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    ap.add_argument("--bounds", type=float, nargs="+", default=[0.12, 0.16], help="error bounds [rad] of the curves")
    ap.add_argument("--curve-seeds", type=int, default=4)
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--quick", action="store_true", help="3 seeds, 30 trials, a three-point curve")
    args = ap.parse_args()
    if args.quick:
        args.seeds, args.trials, args.curve, args.curve_seeds, args.bounds = 3, 30, [0.0, 2.0, 4.0], 2, [0.12]
        args.noise = args.noise[:1]
    robot = kr.load_robot("hoap")
    print(f"machine: {machine()}")
    tables: dict[float, list[Run]] = {}
    lines: list[str] = []
    for noise in args.noise:
        print(f"Table 1: {args.seeds} seeds x {args.trials} trials of the 8 sequences at {noise:g} deg", flush=True)
        tables[noise] = [experiment(robot, s, noise, args.trials) for s in range(args.seeds)]
        lines += [*table1(tables[noise], noise, args.trials), ""]
        print("\n".join(lines[-12:]))
    timing = timings(robot, tables[args.noise[0]], args.trials, args.noise[0])
    print("\n".join(timing))
    print("recognition against noise:", flush=True)
    curves = {bound: curve(robot, args.curve, args.curve_seeds, args.trials, bound) for bound in args.bounds}
    rows = [
        "| error bound [rad] | noise [deg] | recognition: mean [%] | min–max [%] | sequences with own learner (of 8) |",
        "|---|---|---|---|---|",
    ]
    for bound, points in curves.items():
        rows += [
            f"| {bound:g} | {lv:g} | {r.mean():.1f} | {r.min():.1f}–{r.max():.1f} | {o.mean():.1f} |"
            for lv, r, o in points
        ]
    args.out.mkdir(parents=True, exist_ok=True)
    png = figure(tables, curves, args.out / "recognition.png")
    left = shoulder_primitives(robot)[0]
    X = perform(robot, AEROBIC_SEQUENCES[0], noise=math.radians(args.noise[0]), rng=np.random.default_rng(3))
    h = MovementSequences.for_robot(robot, rng=np.random.default_rng(3))
    title = f"{AEROBIC_SEQUENCES[0].name}, {args.noise[0]:g} deg noise"
    fig4 = plot_reconstruction(
        left, left.configurations(X), h.segments(X)[0], args.out / "reconstruction.png", title=title
    )
    text = [
        "# Seed 000, Table 1: measured by benchmarks/bench_sequences.py",
        "",
        f"machine: {machine()}",
        "",
        *lines,
        f"Recognition against noise ({args.curve_seeds} seeds each, {args.trials} trials):",
        "",
        *rows,
        "",
        *[f"- {t}" for t in timing],
        "",
    ]
    md = atomic_write_text(args.out / "table1.md", "\n".join(text))
    print(f"wrote {md}, {png}, {fig4}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
