"""The recognition experiment of issue 6 §3: 003 Table 1's protocol on the Bandai-Namco gestures.

Protocol (``docs/recognition_experiment.md`` has the results and their discussion):

- the 14 upper-body gestures: dataset-1 ``bow``, ``bye``, ``byebye``, ``guide``, ``call``, ``respond``,
  ``punch``, ``slash``; dataset-2 ``wave-left-hand``, ``wave-right-hand``, ``wave-both-hands``,
  ``raise-up-left-hand``, ``raise-up-right-hand``, ``raise-up-both-hands``;
- per imitator (``hoap``, ``talos``) one :class:`~kinretarget.retarget.Retargeter` (NUSM, continuous),
  every clip retargeted once and encoded both ways by :class:`~kinretarget.recognition.FrontEnd`
  (``cells``, ``paths``);
- the repertoire: the ``normal`` style, take 001, of each gesture; every other style and take is a new
  demonstrator, recognised as a whole (:meth:`Recognizer.recognize`, full DTW) by 003's recognizer as the
  paper has it (:data:`SEED_003`: raw points, DTW by path length, the confidence rule);
- reported: the confidence matrix (stored behaviours x performed gestures, mean confidence, like 003
  Table 1), recognition per gesture and overall (correct / novel / wrong, and the nearest behaviour alone,
  without the novelty rule), per style, the most frequent confusions;
- novelty: each gesture in turn is withheld from the repertoire; its performances should be novel. Then
  its ``normal`` take 001 is shown frame by frame (:meth:`Recognizer.update`), found novel or not, learnt
  (:meth:`Recognizer.learn`, 003 Fig. 9), and the later performances of it are recognised again;
- figures: confidence over time for one clip (003 Fig. 8), and a withheld gesture before and after
  learning (003 Fig. 9).

The data stay in ``../shared`` (read-only, CC BY-NC 4.0): nothing derived from them but the figures of
confidences and the tables is written, into ``--out``. Run (a few minutes on 2 cores)::

    python benchmarks/recognition_experiment.py [--out out/recognition_experiment] [--figures DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from kinretarget.recognition import (
    ConfidenceRule,
    FrontEnd,
    Observation,
    RawFeatures,
    Recognition,
    Recognizer,
    Repertoire,
)
from kinretarget.recognition.plots import draw_confidences
from kinretarget.retarget import Retargeter
from kinretarget.robots import load_robot
from kinretarget.viz import save_figure

# this experiment measures 003's recognizer as the paper describes it (the library's default before issue
# 15): points compared as they are, DTW divided by the path length, "no confidence stands out" for novelty.
# The cross-style default is measured by benchmarks/bench_recognition_styles.py.
SEED_003: dict[str, Any] = {"features": RawFeatures(), "normalisation": "path", "novelty": ConfidenceRule()}

ROOT = Path(__file__).resolve().parents[1]
BANDAI = ROOT.parent / "shared" / "data" / "mocap" / "bandai"
GESTURES: tuple[tuple[int, str], ...] = (
    (1, "bow"),
    (1, "bye"),
    (1, "byebye"),
    (1, "guide"),
    (1, "call"),
    (1, "respond"),
    (1, "punch"),
    (1, "slash"),
    (2, "wave-left-hand"),
    (2, "wave-right-hand"),
    (2, "wave-both-hands"),
    (2, "raise-up-left-hand"),
    (2, "raise-up-right-hand"),
    (2, "raise-up-both-hands"),
)
SHORT = {
    "bow": "bow",
    "bye": "bye",
    "byebye": "byby",
    "guide": "guid",
    "call": "call",
    "respond": "resp",
    "punch": "pnch",
    "slash": "slsh",
    "wave-left-hand": "wvL",
    "wave-right-hand": "wvR",
    "wave-both-hands": "wvB",
    "raise-up-left-hand": "rsL",
    "raise-up-right-hand": "rsR",
    "raise-up-both-hands": "rsB",
}
TRAIN_STYLE, TRAIN_TAKE = "normal", "001"
ENCODINGS = ("cells", "paths")


@dataclass(frozen=True)
class Clip:
    """One Bandai file: its gesture, style and take."""

    path: Path
    gesture: str
    style: str
    take: str

    @property
    def label(self) -> str:
        return f"{self.gesture}/{self.style}_{self.take}"

    @property
    def training(self) -> bool:
        return self.style == TRAIN_STYLE and self.take == TRAIN_TAKE


def find_clips(data: Path) -> list[Clip]:
    """Every clip of the 14 gestures, parsed from ``dataset-N_{content}_{style}_{take}.bvh``."""
    clips = []
    for dataset, gesture in GESTURES:
        prefix = f"dataset-{dataset}_{gesture}_"
        for path in sorted((data / f"dataset-{dataset}").glob(f"{prefix}*.bvh")):
            style, take = path.stem.removeprefix(prefix).rsplit("_", 1)
            clips.append(Clip(path, gesture, style, take))
    return clips


def write_png(fig: plt.Figure, path: Path, dpi: int = 90) -> None:
    """Save atomically (a temporary file, then a rename)."""
    save_figure(fig, path, dpi=dpi)


# ------------------------------------------------------------------------------------------ the protocol


def observe_all(robot: str, clips: list[Clip]) -> tuple[dict[str, dict[str, Observation]], dict[str, float]]:
    """Every clip retargeted once onto ``robot`` and encoded both ways: ``{encoding: {label: Observation}}``."""
    t0 = time.perf_counter()
    retargeter = Retargeter(load_robot(robot))
    build = time.perf_counter() - t0
    fronts = {enc: FrontEnd(retargeter, enc) for enc in ENCODINGS}
    out: dict[str, dict[str, Observation]] = {enc: {} for enc in ENCODINGS}
    frames = 0
    seconds = 0.0
    t_all = time.perf_counter()
    for clip in clips:
        first = fronts[ENCODINGS[0]].observe(clip.path, clip.gesture)
        out[ENCODINGS[0]][clip.label] = first
        for enc in ENCODINGS[1:]:
            out[enc][clip.label] = fronts[enc].from_report(first.report, clip.gesture)
        frames += first.report.n_frames
        seconds += first.report.seconds
    timing = {
        "build_s": build,
        "frames": frames,
        "retarget_s": seconds,
        "frames_per_s": frames / seconds,
        "read_retarget_encode_s": time.perf_counter() - t_all,
    }
    return out, timing


def repertoire_of(observed: dict[str, Observation], clips: list[Clip], without: str | None = None) -> Repertoire:
    """The training takes of every gesture but ``without``."""
    b = next(iter(observed.values())).behaviour
    rep = Repertoire(b.robot, b.encoding, b.arms, b.grid, b.resolution)
    for clip in clips:
        if clip.training and clip.gesture != without:
            rep.add(observed[clip.label].behaviour)
    return rep


def evaluate(observed: dict[str, Observation], clips: list[Clip]) -> dict[str, Any]:
    """Recognition with the full repertoire, and novelty/learning with each gesture withheld."""
    full = repertoire_of(observed, clips)
    recognizer = Recognizer(full, **SEED_003)
    names = recognizer.names
    tests = [c for c in clips if not c.training]
    verdicts: dict[str, Recognition] = {c.label: recognizer.recognize(observed[c.label].behaviour) for c in tests}

    performed = [g for _, g in GESTURES if any(c.gesture == g for c in tests)]
    matrix = np.full((len(names), len(performed)), np.nan)
    for j, g in enumerate(performed):
        conf = np.stack([verdicts[c.label].confidences for c in tests if c.gesture == g])
        matrix[:, j] = conf.mean(axis=0)
    per_gesture: dict[str, dict[str, Any]] = {}
    for g in performed:
        vs = [verdicts[c.label] for c in tests if c.gesture == g]
        wrong = Counter(v.recognised for v in vs if v.recognised not in (None, g))
        per_gesture[g] = {
            "n": len(vs),
            "correct": sum(v.recognised == g for v in vs),
            "novel": sum(v.novel for v in vs),
            "wrong": sum(v.recognised not in (None, g) for v in vs),
            "nearest": sum(v.best == g for v in vs),
            "confused_with": dict(wrong.most_common()),
            "nearest_instead": dict(Counter(v.best for v in vs if v.best != g).most_common()),
        }
    per_style: dict[str, list[int]] = defaultdict(lambda: [0, 0, 0, 0])  # n, correct, novel, nearest
    for c in tests:
        v = verdicts[c.label]
        row = per_style[c.style]
        row[0] += 1
        row[1] += v.recognised == c.gesture
        row[2] += v.novel
        row[3] += v.best == c.gesture

    # novelty: each gesture withheld, then learnt online from its training take (003 Fig. 9)
    novelty: dict[str, dict[str, Any]] = {}
    withheld_conf: dict[str, list[tuple[np.ndarray, tuple[str, ...]]]] = {}
    for g in names:
        rep = repertoire_of(observed, clips, without=g)
        rec = Recognizer(rep, **SEED_003)
        own = [c for c in tests if c.gesture == g]
        vs = [rec.recognize(observed[c.label].behaviour) for c in own]
        train = next(c for c in clips if c.training and c.gesture == g)
        rec.reset()
        for frame in observed[train.label].behaviour.sequence:
            rec.update(frame)
        shown = rec.result()
        learnt = rec.learn(g, source=f"learnt online from {train.path.name}", force=not shown.novel)
        after = [rec.recognize(observed[c.label].behaviour) for c in own]
        withheld_conf[g] = [(np.asarray(v.confidences), v.names) for v in vs]
        novelty[g] = {
            "n": len(own),
            "novel": sum(v.novel for v in vs),
            "called": dict(Counter(v.recognised for v in vs if not v.novel).most_common()),
            "training_take_novel": bool(shown.novel),
            "training_take_best": shown.best,
            "learnt_elements": learnt.n_frames,
            "recognised_after_learning": sum(v.recognised == g for v in after),
        }
    # the novelty rule's two parameters, swept on the same confidences
    sweep = []
    for c_min, margin in RULES:
        known = [judge(verdicts[c.label].confidences, names, c_min, margin) for c in tests]
        unknown = [judge(conf, nm, c_min, margin) for vs in withheld_conf.values() for conf, nm in vs]
        sweep.append(
            {
                "min_confidence": c_min,
                "margin": margin,
                "correct": sum(k == c.gesture for k, c in zip(known, tests, strict=True)),
                "novel": sum(k is None for k in known),
                "withheld_novel": sum(k is None for k in unknown),
                "withheld_n": len(unknown),
            }
        )
    # distances in units of tau: to the performed gesture's memorised take, and to the nearest other one
    d_own = {c.label: float(verdicts[c.label].distances[names.index(c.gesture)]) / recognizer.tau for c in tests}
    d_other = {
        c.label: float(np.min(np.delete(verdicts[c.label].distances, names.index(c.gesture)))) / recognizer.tau
        for c in tests
    }
    same_style = [c.label for c in tests if c.style == TRAIN_STYLE]
    new_style = [c.label for c in tests if c.style != TRAIN_STYLE]
    scale = {
        "own_normal": float(np.median([d_own[k] for k in same_style])),
        "own_other_styles": float(np.median([d_own[k] for k in new_style])),
        "nearest_other_normal": float(np.median([d_other[k] for k in same_style])),
        "nearest_other_other_styles": float(np.median([d_other[k] for k in new_style])),
        "own_beyond_nearest_other": int(sum(d_own[k] > d_other[k] for k in d_own)),
    }
    n = len(tests)
    return {
        "distance_over_tau": scale,
        "clips": [
            {
                "clip": c.label,
                "best": verdicts[c.label].best,
                "recognised": verdicts[c.label].recognised,
                "own_over_tau": d_own[c.label],
                "nearest_other_over_tau": d_other[c.label],
            }
            for c in tests
        ],
        "incremental": incremental(observed, clips),
        "sweep": sweep,
        "names": list(names),
        "tau_m": recognizer.tau,
        "performed": performed,
        "matrix": matrix.tolist(),
        "per_gesture": per_gesture,
        "per_style": {s: dict(zip(("n", "correct", "novel", "nearest"), r, strict=True)) for s, r in per_style.items()},
        "overall": {
            "n": n,
            "correct": sum(v.recognised == c.gesture for c, v in zip(tests, verdicts.values(), strict=True)),
            "novel": sum(v.novel for v in verdicts.values()),
            "nearest": sum(v.best == c.gesture for c, v in zip(tests, verdicts.values(), strict=True)),
        },
        "novelty": novelty,
        "elements": {
            "median_training": float(np.median([observed[c.label].behaviour.n_frames for c in clips if c.training])),
            "median_test": float(np.median([observed[c.label].behaviour.n_frames for c in tests])),
        },
    }


def incremental(observed: dict[str, Observation], clips: list[Clip]) -> dict[str, Any]:
    """003's own course (Table 1, [Help]): every performance found novel is memorised again, under its label.

    The new demonstrators come one after the other (ordered by take, style, gesture: every style's first
    take before any second take); a novel performance is learnt as ``gesture~style_take`` (a teacher
    names it), a recognised one counts as right when the behaviour it matched is of the same gesture.
    """
    rep = repertoire_of(observed, clips)
    rec = Recognizer(rep, **SEED_003)
    order = sorted((c for c in clips if not c.training), key=lambda c: (c.take, c.style, c.gesture))
    outcome = []
    for c in order:
        b = observed[c.label].behaviour
        v = rec.recognize(b)
        if v.novel:
            rep.add(b.renamed(f"{c.gesture}~{c.style}_{c.take}"))
            outcome.append("novel")
        else:
            outcome.append("right" if str(v.recognised).split("~")[0] == c.gesture else "wrong")
    half = len(outcome) // 2
    return {
        "n": len(outcome),
        "right": outcome.count("right"),
        "novel": outcome.count("novel"),
        "wrong": outcome.count("wrong"),
        "second_half": {k: outcome[half:].count(k) for k in ("right", "novel", "wrong")},
        "second_half_n": len(outcome) - half,
        "final_size": len(rep),
    }


# (min_confidence, margin) pairs of the novelty rule tried; the first is the library's default
RULES = ((0.25, 0.05), (0.0, 0.0), (0.25, 0.0), (0.25, 0.1), (0.25, 0.2), (0.15, 0.05), (0.4, 0.05))


def judge(confidences: np.ndarray, names: tuple[str, ...], min_confidence: float, margin: float) -> str | None:
    """The recogniser's rule (``docs/recognition.md``): the best name, or ``None`` (novel)."""
    order = np.argsort(-confidences, kind="stable")
    c1 = float(confidences[order[0]])
    c2 = float(confidences[order[1]]) if confidences.size > 1 else 0.0
    return names[int(order[0])] if c1 >= min_confidence and c1 - c2 >= margin else None


# --------------------------------------------------------------------------------------------- figures


def plot_over_time(ax: plt.Axes, recognizer: Recognizer, obs: Observation, truth: str, title: str) -> None:
    """003 Fig. 8: every memorised behaviour's open-end confidence after each observed element."""
    verdict = recognizer.recognize(obs.behaviour)
    word = "novel" if verdict.novel else f"recognised: {verdict.best}"
    trace = recognizer.confidence_trace(obs.behaviour)
    draw_confidences(ax, obs.times, trace, recognizer.names, truth, f"{title}\n{word} (margin {verdict.margin:.2f})")


def figures(
    results: dict[str, dict[str, dict[str, Observation]]],
    clips: list[Clip],
    figdir: Path,
    clip_label: str,
    withheld: str,
    withheld_on: tuple[str, str],
) -> list[Path]:
    """The Fig. 8 and Fig. 9 plots; returns the files written."""
    written = []
    robots = list(results)
    fig, axes = plt.subplots(
        len(robots), len(ENCODINGS), figsize=(5.2 * len(ENCODINGS), 3.6 * len(robots)), squeeze=False
    )
    gesture = clip_label.split("/")[0]
    for r, robot in enumerate(robots):
        for e, enc in enumerate(ENCODINGS):
            observed = results[robot][enc]
            rec = Recognizer(repertoire_of(observed, clips), **SEED_003)
            plot_over_time(axes[r, e], rec, observed[clip_label], gesture, f"{robot}, {enc}: {clip_label}")
    fig.suptitle("Confidence of the 14 memorised behaviours while a gesture unfolds (cf. 003 Fig. 8)", fontsize=10)
    fig.tight_layout()
    path = figdir / "recognition_confidence_over_time.png"
    write_png(fig, path)
    written.append(path)

    # 003 Fig. 9: a withheld gesture, novel; learnt from its training take; a later performance recognised
    robot, enc = withheld_on
    observed = results[robot][enc]
    g = withheld
    rec = Recognizer(repertoire_of(observed, clips, without=g), **SEED_003)
    train = next(c for c in clips if c.training and c.gesture == g)
    fig, axes = plt.subplots(1, 2, figsize=(10.4, 3.8))
    plot_over_time(axes[0], rec, observed[train.label], g, f"{robot}, {enc}: {train.label}, '{g}' not memorised")
    for frame in observed[train.label].behaviour.sequence:
        rec.update(frame)
    rec.learn(g, force=True)
    later = [c for c in clips if c.gesture == g and c.style != TRAIN_STYLE]
    # the first later performance that is recognised, so the figure shows 003 Fig. 9d (the tables say how often)
    shown = next((c for c in later if rec.recognize(observed[c.label].behaviour).recognised == g), later[0])
    plot_over_time(axes[1], rec, observed[shown.label], g, f"after learning it: {shown.label}")
    fig.suptitle("Novelty, learning, recognition (cf. 003 Fig. 9)", fontsize=10)
    fig.tight_layout()
    path = figdir / "recognition_novelty_learning.png"
    write_png(fig, path)
    written.append(path)
    return written


# ---------------------------------------------------------------------------------------------- tables


def pct(k: int, n: int) -> str:
    return f"{k}/{n} ({100.0 * k / n:.0f} %)" if n else "-"


def tables(robot: str, enc: str, res: dict[str, Any], timing: dict[str, float]) -> str:
    """The Markdown tables of one robot and encoding."""
    names: list[str] = res["names"]
    performed: list[str] = res["performed"]
    M = np.asarray(res["matrix"])
    lines = [f"### {robot}, {enc}", ""]
    o = res["overall"]
    wrong_all = o["n"] - o["correct"] - o["novel"]
    lines.append(
        f"{o['n']} performances; recognised correctly {pct(o['correct'], o['n'])}, novel {pct(o['novel'], o['n'])}, "
        f"wrong {pct(wrong_all, o['n'])}; nearest behaviour right {pct(o['nearest'], o['n'])}. "
        f"tau = {res['tau_m']:.3f} m; median elements: training {res['elements']['median_training']:.0f}, "
        f"performances {res['elements']['median_test']:.0f}."
    )
    lines += ["", "Mean confidence, stored behaviour (row) x performed gesture (column):", ""]
    lines.append("| stored \\ performed | " + " | ".join(SHORT[g] for g in performed) + " |")
    lines.append("|---|" + "---:|" * len(performed))
    for i, name in enumerate(names):
        cells = []
        for j, g in enumerate(performed):
            col = M[:, j]
            v = f"{M[i, j]:.2f}"
            if name == g:
                v = f"**{v}**"
            elif g in names and M[i, j] >= col[names.index(g)]:
                v = f"_{v}_"  # a wrong behaviour at least as confident as the right one, on average
            cells.append(v)
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "| gesture | n | correct | novel | wrong (as) | nearest right | withheld: novel | "
        "withheld: called | training take novel | after learning |",
        "|---|---:|---:|---:|---|---:|---:|---|---|---:|",
    ]
    for g in performed:
        p = res["per_gesture"][g]
        nv = res["novelty"].get(g)
        wrong = ", ".join(f"{SHORT[k]} {v}" for k, v in p["confused_with"].items()) or "-"
        called = ", ".join(f"{SHORT[k]} {v}" for k, v in nv["called"].items()) if nv else "-"
        lines.append(
            f"| {g} | {p['n']} | {p['correct']} | {p['novel']} | {p['wrong']} ({wrong}) | {p['nearest']} | "
            f"{nv['novel'] if nv else '-'} | {called or '-'} | "
            f"{('yes' if nv['training_take_novel'] else 'no: ' + SHORT[nv['training_take_best']]) if nv else '-'} | "
            f"{nv['recognised_after_learning'] if nv else '-'} |"
        )
    nov = res["novelty"]
    n_w = sum(v["n"] for v in nov.values())
    k_w = sum(v["novel"] for v in nov.values())
    k_t = sum(v["training_take_novel"] for v in nov.values())
    k_a = sum(v["recognised_after_learning"] for v in nov.values())
    lines += [
        "",
        f"Withheld gestures called novel: {pct(k_w, n_w)} of their performances; training takes found "
        f"novel before learning {k_t}/{len(nov)}; after learning, recognised {pct(k_a, n_w)}.",
        "",
    ]
    sc = res["distance_over_tau"]
    lines.append(
        f"Median normalised DTW distance in units of tau, to the performed gesture's memorised take / to the "
        f"nearest other memorised gesture: normal style {sc['own_normal']:.2f} / {sc['nearest_other_normal']:.2f}, "
        f"other styles {sc['own_other_styles']:.2f} / {sc['nearest_other_other_styles']:.2f}; "
        f"{sc['own_beyond_nearest_other']}/{o['n']} performances are nearer to another gesture than to their own."
    )
    lines.append("")
    inc = res["incremental"]
    h = inc["second_half"]
    lines.append(
        f"Learning every novel performance (003's course): of {inc['n']} performances {pct(inc['right'], inc['n'])} "
        f"right, {pct(inc['novel'], inc['n'])} novel and learnt, {pct(inc['wrong'], inc['n'])} wrong; in the "
        f"second half {pct(h['right'], inc['second_half_n'])} right, {pct(h['novel'], inc['second_half_n'])} "
        f"novel, {pct(h['wrong'], inc['second_half_n'])} wrong; {inc['final_size']} behaviours at the end."
    )
    lines.append("")
    lines.append("| rule: min confidence, margin | correct | novel | wrong | withheld called novel |")
    lines.append("|---|---:|---:|---:|---:|")
    for row in res["sweep"]:
        wrong = o["n"] - row["correct"] - row["novel"]
        lines.append(
            f"| {row['min_confidence']:.2f}, {row['margin']:.2f} | {pct(row['correct'], o['n'])} | "
            f"{pct(row['novel'], o['n'])} | {pct(wrong, o['n'])} | {pct(row['withheld_novel'], row['withheld_n'])} |"
        )
    lines.append("")
    lines.append("| style | n | correct | novel | nearest right |")
    lines.append("|---|---:|---:|---:|---:|")
    for s, r in sorted(res["per_style"].items(), key=lambda kv: -kv[1]["correct"] / kv[1]["n"]):
        lines.append(f"| {s} | {r['n']} | {pct(r['correct'], r['n'])} | {r['novel']} | {pct(r['nearest'], r['n'])} |")
    lines.append("")
    lines.append(
        f"Retargeting onto {robot}: {timing['frames']} frames in {timing['retarget_s']:.1f} s "
        f"({timing['frames_per_s']:,.0f} frames/s, both arms); building the Retargeter {timing['build_s']:.1f} s; "
        f"reading, retargeting and encoding {timing['read_retarget_encode_s']:.1f} s; the recognition of this "
        f"table {timing[f'recognition_{enc}_s']:.1f} s."
    )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=BANDAI, help="the Bandai-Namco folder (dataset-1, dataset-2)")
    parser.add_argument("--robots", nargs="+", default=["hoap", "talos"])
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "recognition_experiment")
    parser.add_argument("--figures", type=Path, default=None, help="where the PNGs go (default: --out)")
    parser.add_argument("--clip", default="wave-left-hand/youthful_002", help="the clip of the Fig. 8 plot")
    parser.add_argument("--withheld", default="bow", help="the gesture of the Fig. 9 plot")
    args = parser.parse_args(argv)
    if not args.data.is_dir():
        print(f"recognition_experiment: the Bandai-Namco data are not at {args.data}", file=sys.stderr)
        return 2
    clips = find_clips(args.data)
    print(f"{len(clips)} clips of {len(GESTURES)} gestures; training: {sum(c.training for c in clips)}")
    t_start = time.perf_counter()
    observed: dict[str, dict[str, dict[str, Observation]]] = {}
    summary: dict[str, Any] = {}
    report_md = []
    for robot in args.robots:
        observed[robot], timing = observe_all(robot, clips)
        print(f"{robot}: {timing['frames']} frames retargeted at {timing['frames_per_s']:,.0f} frames/s", flush=True)
        for enc in ENCODINGS:
            t0 = time.perf_counter()
            res = evaluate(observed[robot][enc], clips)
            timing = {**timing, f"recognition_{enc}_s": time.perf_counter() - t0}
            summary[f"{robot}/{enc}"] = {**res, "timing": timing}
            text = tables(robot, enc, res, timing)
            report_md.append(text)
            o = res["overall"]
            print(f"  {enc}: correct {pct(o['correct'], o['n'])}, novel {o['novel']}, nearest {o['nearest']}")
    args.out.mkdir(parents=True, exist_ok=True)
    figdir = args.figures or args.out
    written = figures(observed, clips, figdir, args.clip, args.withheld, (args.robots[0], "paths"))
    (args.out / "results.json").write_text(json.dumps(summary, indent=1))
    (args.out / "results.md").write_text("\n".join(report_md))
    print("\n".join(report_md))
    print(
        f"total {time.perf_counter() - t_start:.0f} s; wrote {args.out / 'results.json'}, {args.out / 'results.md'}, "
        + ", ".join(str(p) for p in written)
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
