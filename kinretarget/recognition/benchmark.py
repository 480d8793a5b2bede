"""A benchmark of behaviour learners on real gestures across performing styles (issue 15's harness).

Any :class:`~kinretarget.learner.BehaviourLearner`, made by a factory ``Repertoire -> learner`` (default
:class:`~kinretarget.recognition.Recognizer`), on :class:`GesturePerformance` lists split into a dev and an
eval part (:attr:`GesturePerformance.part`); an answer is the most confident gesture (``verdict.best``):

- P1: fit one exemplar per gesture (normal/001), recognise every other performance of the part;
- P2: per style of the part, fit the dev performances of the other styles (and the exemplar of a gesture left
  with none), recognise that style's performances; mean over the styles, of all gestures and dataset-2 ones;
- P3: each P2 test streamed (``update``, ``result(complete=False)``): accuracy at 25/50/75/100 % of it, and
  at its end (``result(complete=True)``);
- novelty: per P2 case, each tested gesture withheld in turn: the share of its performances called novel
  (hit rate); the share of known performances called novel (false alarms); and the hit rate when each is
  withheld together with its look-alikes (``look_alikes``, default :data:`~kinretarget.recognition.bandai.LOOK_ALIKES`:
  gestures a rule that recognises a motion as what it looks like takes for each other).

The performances and the dev / eval split: :mod:`kinretarget.recognition.bandai` (re-exported here).
"""

from __future__ import annotations

import json
import math
import re
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.learner import BehaviourLearner
from kinretarget.recognition.bandai import (
    EVAL_D1_STYLES,
    GESTURES,
    LOOK_ALIKES,
    GesturePerformance,
    bandai_performances,
    find_bandai_clips,
)
from kinretarget.recognition.repertoire import Repertoire

__all__ = [
    "EVAL_D1_STYLES",
    "BenchmarkResult",
    "GesturePerformance",
    "bandai_performances",
    "evaluate",
    "find_bandai_clips",
    "markdown_table",
    "plot_confusions",
]

FRACTIONS = (0.25, 0.5, 0.75, 1.0)
#: The keys of :attr:`BenchmarkResult.figures`, in table order.
FIGURES = ("P1", "P1 d2", "P2", "P2 d2", *(f"P3 {100 * f:.0f} %" for f in FRACTIONS), "P3 final", "P3 50 %/final")
NOVELTY_FIGURES = ("novelty hit", "novelty false alarm", "novelty hit, look-alikes out")
FIGURES += NOVELTY_FIGURES
NOVEL = "novel"  # the answer column of the performances called novel

LearnerFactory = Callable[[Repertoire], BehaviourLearner]
Performances = Sequence[GesturePerformance]


@dataclass(frozen=True)
class Case:
    """One split: fit ``training``, test ``tests``; ``style`` is the style held out (``""`` for P1)."""

    style: str
    training: tuple[GesturePerformance, ...]
    tests: tuple[GesturePerformance, ...]


def p1_case(performances: Sequence[GesturePerformance], part: str) -> Case:
    """P1: the exemplars against every other performance of ``part``."""
    tests = tuple(p for p in performances if p.part == part and not p.exemplar)
    if part not in ("dev", "eval") or not tests:
        raise InvalidInputError(f"no {part!r} performance to test among {len(performances)}: part is 'dev' or 'eval'")
    return Case("", tuple(p for p in performances if p.exemplar), tests)


def p2_cases(performances: Sequence[GesturePerformance], part: str) -> list[Case]:
    """P2: per style of ``part`` (sorted), the dev performances of the other styles (and the exemplar of a
    gesture that would have none) against that style's performances of ``part``."""
    tests = p1_case(performances, part).tests
    cases = []
    for s in sorted({p.style for p in tests}):
        training = [p for p in performances if p.part == "dev" and p.style != s]
        training += [p for p in performances if p.exemplar and p.gesture not in {q.gesture for q in training}]
        cases.append(Case(s, tuple(training), tuple(p for p in tests if p.style == s)))
    return cases


@dataclass(frozen=True)
class BenchmarkResult:
    """Every figure of one ``learner`` on one ``robot``'s ``part``: ``figures`` (:data:`FIGURES` -> accuracy or
    rate in ``[0, 1]``, ``None`` if not measured; ``d2``: dataset-2 gestures only), ``counts`` (tests of ``P1``,
    ``P2``, ``withheld``, ``known``; ``frames`` streamed), ``seconds`` (``learn`` a P2 case, ``recognise`` a
    performance: means; an online update: ``frame`` median, ``frame p99``), ``p2_styles`` (each P2 case's
    accuracy), ``confusions`` (``P1``, ``P2``, ``P3 50 %``: true gesture x answer counts in ``labels`` order;
    ``novelty`` and ``novelty, look-alikes out``: the withheld gestures' performances, a last column
    ``novel``)."""

    learner: str
    robot: str
    part: str
    labels: tuple[str, ...]
    figures: Mapping[str, float | None]
    counts: Mapping[str, int]
    seconds: Mapping[str, float | None]
    p2_styles: tuple[tuple[str, float], ...]
    confusions: Mapping[str, tuple[tuple[int, ...], ...]]

    def to_json(self) -> str:
        """The result as JSON (:meth:`from_json` reads it back)."""
        return json.dumps(asdict(self), indent=1)

    @classmethod
    def from_json(cls, text: str) -> BenchmarkResult:
        """A result from :meth:`to_json`'s text (:class:`~kinretarget.errors.InvalidInputError` if it is not)."""
        try:
            d = json.loads(text)
            d |= {"labels": tuple(d["labels"]), "p2_styles": tuple(tuple(v) for v in d["p2_styles"])}
            d["confusions"] = {k: tuple(tuple(row) for row in m) for k, m in d["confusions"].items()}
            return cls(**d)
        except (json.JSONDecodeError, TypeError, KeyError, AttributeError) as exc:
            raise InvalidInputError(f"not a benchmark result's JSON ({exc!r}); write it with to_json()") from exc

    def to_markdown(self) -> str:
        """A markdown table of one row (:func:`markdown_table`)."""
        return markdown_table([self])


def markdown_table(results: Sequence[BenchmarkResult]) -> str:
    """One row per result: accuracies [%] (all / dataset 2), P3, novelty [%], timings [s, ms]."""

    def pct(r: BenchmarkResult, *keys: str) -> str:
        return " / ".join("n/a" if (v := r.figures.get(k)) is None else f"{100 * v:.1f}" for k in keys)

    head = "| robot | part | learner | P1 all / d2 | P2 all / d2 | P3 25 / 50 / 75 / 100 % | P3 final | 50 %/final "
    head += "| novelty hit / FA / hit, look-alikes out | learn [s] | recognise [ms] | frame [ms] (p99) |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in results:
        ratio, s = r.figures["P3 50 %/final"], r.seconds
        frame = "n/a" if s["frame"] is None else f"{1000 * s['frame']:.2f} ({1000 * (s['frame p99'] or 0):.2f})"
        cells = [r.robot, r.part, r.learner, pct(r, "P1", "P1 d2"), pct(r, "P2", "P2 d2"), pct(r, *FIGURES[4:8])]
        cells += [pct(r, "P3 final"), "n/a" if ratio is None else f"{ratio:.2f}", pct(r, *NOVELTY_FIGURES)]
        cells += [f"{s['learn'] or 0:.3f}", f"{1000 * (s['recognise'] or 0):.2f}", frame]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _confusion(pairs: Sequence[tuple[str, str]], labels: tuple[str, ...], novel: bool) -> tuple[tuple[int, ...], ...]:
    columns = (*labels, NOVEL) if novel else labels
    m = np.zeros((len(labels), len(columns)), dtype=int)
    for truth, answer in pairs:
        if answer in columns:  # an answer that is no gesture (the learner knew none) is wrong, in no column
            m[labels.index(truth), columns.index(answer)] += 1
    return tuple(tuple(int(v) for v in row) for row in m)


def _accuracy(cases: Sequence[Case], answers: Sequence[Sequence[str]]) -> tuple[float, float | None, list[float]]:
    """The mean over the cases of the share of right answers: all tests, the dataset-2 ones; and per case."""
    per, d2 = [], []
    for case, said in zip(cases, answers, strict=True):
        ok = np.array([a == p.gesture for p, a in zip(case.tests, said, strict=True)])
        per.append(float(ok.mean()))
        mask = np.array([p.dataset == 2 for p in case.tests])
        if mask.any():
            d2.append(float(ok[mask].mean()))
    return float(np.mean(per)), (float(np.mean(d2)) if d2 else None), per


def _fit(factory: LearnerFactory, template: Repertoire, training: Performances) -> tuple[BehaviourLearner, Repertoire]:
    """A learner fitted on ``training`` in a fresh repertoire like ``template``, told each performance's
    style as its performer (a Bandai style is one actor: the recognizer calibrates novelty across them)."""
    t = template
    repertoire = Repertoire(t.robot, t.encoding, t.arms, t.grid, t.resolution, reach=t.reach)
    learner = factory(repertoire)
    learner.fit([p.sequence for p in training], [p.gesture for p in training], performers=[p.style for p in training])
    return learner, repertoire


def _stream(learner: BehaviourLearner, tests: Performances, frame_times: list[float]) -> list[list[str]]:
    """Per fraction of :data:`FRACTIONS` (open end), then complete: the online answer of each test."""
    out = []
    for p in tests:
        marks = [max(0, math.ceil(f * len(p.sequence)) - 1) for f in FRACTIONS]  # the frame each fraction ends at
        said = [""] * len(FRACTIONS)
        learner.reset()
        for t, frame in enumerate(p.sequence):
            start = time.perf_counter()
            learner.update(frame)
            frame_times.append(time.perf_counter() - start)
            for i in (i for i, m in enumerate(marks) if m == t):
                said[i] = str(learner.result(complete=False).best)
        out.append([*said, str(learner.result(complete=True).best)])
    learner.reset()
    return [list(a) for a in zip(*out, strict=True)]


def _withheld(
    learner: BehaviourLearner, repertoire: Repertoire, refit: Callable[[Performances], BehaviourLearner], case: Case,
    together: Mapping[str, frozenset[str]] | None = None,
) -> list[tuple[str, str]]:  # fmt: skip
    """``(gesture, answer or novel)`` of each test with its gesture (and ``together[gesture]``) withheld from the
    training: a learner that keeps its exemplars in its ``repertoire`` (a Recognizer) forgets them and gets the
    same Behaviour objects back, so that it reuses the distances it knows; any other is fitted again."""
    out: list[tuple[str, str]] = []
    for g in dict.fromkeys(p.gesture for p in case.tests):
        tests = [p for p in case.tests if p.gesture == g]
        out_of = {g} | (together or {}).get(g, frozenset())
        rest = [p for p in case.training if p.gesture not in out_of]
        if not rest:
            continue  # nothing else is known: no verdict to give
        if getattr(learner, "repertoire", None) is repertoire:
            removed = [repertoire.remove(b.name) for b in list(repertoire) if b.label in out_of]
            try:
                learner.reset()
                verdicts = [learner.recognize(p.sequence) for p in tests]
            finally:
                for b in removed:
                    repertoire.add(b)
                learner.reset()
        else:
            verdicts = [refit(rest).recognize(p.sequence) for p in tests]
        out += [(g, NOVEL if v.novel else str(v.best)) for v in verdicts]
    return out


def partners(look_alikes: Sequence[tuple[str, str]]) -> dict[str, frozenset[str]]:
    """Each gesture of ``look_alikes`` (pairs) -> the gestures it is paired with."""
    out: dict[str, set[str]] = {}
    for pair in look_alikes:
        if len(pair) != 2 or pair[0] == pair[1]:
            raise InvalidInputError(f"look-alikes are pairs of two gestures, got {pair!r}")
        a, b = pair
        out.setdefault(a, set()).add(b)
        out.setdefault(b, set()).add(a)
    return {g: frozenset(v) for g, v in out.items()}


def evaluate(
    performances: Performances, template: Repertoire, part: str = "eval", factory: LearnerFactory | None = None,
    name: str | None = None, *, online: bool = True, novelty: bool = True,
    look_alikes: Sequence[tuple[str, str]] = LOOK_ALIKES,
) -> BenchmarkResult:  # fmt: skip
    """The protocols (module docstring) on ``performances`` of both parts (P2 fits dev ones) of the learners
    ``factory`` makes on empty repertoires like ``template`` (the robot, its arms and reach); ``part``: the one
    tested; ``name``: default the learner's class name; ``online``, ``novelty``: run P3, the novelty protocol;
    ``look_alikes``: pairs of gestures also withheld together (``()``: that figure is not measured).
    Raises InvalidInputError: a bad part, no test in it, a template that is not an empty repertoire, or a
    look-alike that is not a pair.
    """
    if not isinstance(template, Repertoire) or len(template):
        raise InvalidInputError(f"template must be an empty Repertoire (the robot's, reach set), got {template!r}")
    together = partners(look_alikes)
    if factory is None:
        from kinretarget.recognition.recognizer import Recognizer

        factory = Recognizer
    make: LearnerFactory = factory
    p1, cases = p1_case(performances, part), p2_cases(performances, part)
    said: dict[str, list[list[str]]] = {}
    withheld: list[tuple[str, str]] = []
    apart: list[tuple[str, str]] = []  # withheld with their look-alikes
    known: list[bool] = []
    times: dict[str, list[float]] = {"learn": [], "recognise": [], "frame": []}
    for case in (p1, *cases):
        start = time.perf_counter()
        learner, repertoire = _fit(make, template, case.training)
        fitted = time.perf_counter()
        verdicts = [learner.recognize(p.sequence) for p in case.tests]
        said.setdefault("P1" if case is p1 else "P2", []).append([str(v.best) for v in verdicts])
        if case is p1:
            continue
        times["learn"].append(fitted - start)
        times["recognise"].append((time.perf_counter() - fitted) / len(case.tests))
        known += [v.novel for v in verdicts]
        if online:
            for key, answers in zip(FIGURES[4:9], _stream(learner, case.tests, times["frame"]), strict=True):
                said.setdefault(key, []).append(answers)
        if novelty:
            refit: Callable[[Performances], BehaviourLearner] = lambda rest: _fit(make, template, rest)[0]  # noqa: E731
            withheld += _withheld(learner, repertoire, refit, case)
            if together:
                apart += _withheld(learner, repertoire, refit, case, together)
    who = (name or type(learner).__name__, template.robot, part)
    return _result(who, (p1, cases), said, (withheld, apart, known), times)


def _result(
    who: tuple[str, str, str], splits: tuple[Case, list[Case]], said: Mapping[str, list[list[str]]],
    novelty: tuple[list[tuple[str, str]], list[tuple[str, str]], list[bool]], times: Mapping[str, list[float]],
) -> BenchmarkResult:  # fmt: skip
    """The result of :func:`evaluate`'s answers ``{protocol: per case, per test}``."""
    (p1, cases), (withheld, apart, known), frame = splits, novelty, times["frame"]
    have = {p.gesture for c in (p1, *cases) for p in (*c.training, *c.tests)}
    labels = tuple(sorted(have, key=lambda g: (GESTURES.index(g) if g in GESTURES else len(GESTURES), g)))
    figures: dict[str, float | None] = dict.fromkeys(FIGURES)
    confusions, per = {}, []
    for key, answers in said.items():
        group = [p1] if key == "P1" else cases
        figures[key], d2, per_case = _accuracy(group, answers)
        if key in ("P1", "P2"):
            figures[f"{key} d2"], per = d2, per_case
        if key in ("P1", "P2", "P3 50 %"):
            truth = [p.gesture for c in group for p in c.tests]
            confusions[key] = _confusion(list(zip(truth, [a for s in answers for a in s], strict=True)), labels, False)
    half, final = figures["P3 50 %"], figures["P3 final"]
    figures["P3 50 %/final"] = half / final if half is not None and final else None
    if withheld:
        figures["novelty hit"] = sum(a == NOVEL for _, a in withheld) / len(withheld)
        figures["novelty false alarm"] = sum(known) / len(known)
        confusions["novelty"] = _confusion(withheld, labels, True)
    if apart:
        figures["novelty hit, look-alikes out"] = sum(a == NOVEL for _, a in apart) / len(apart)
        confusions["novelty, look-alikes out"] = _confusion(apart, labels, True)
    counts = {"P1": len(p1.tests), "P2": sum(len(c.tests) for c in cases), "withheld": len(withheld)}
    counts |= {"known": len(known) if withheld else 0, "frames": len(frame)}
    seconds: dict[str, float | None] = {k: float(np.mean(times[k])) for k in ("learn", "recognise")}
    seconds |= {"frame": float(np.median(frame)) if frame else None}
    seconds |= {"frame p99": float(np.percentile(frame, 99)) if frame else None}
    styles = tuple((c.style, a) for c, a in zip(cases, per, strict=True))
    return BenchmarkResult(*who, labels, figures, counts, seconds, styles, confusions)


def plot_confusions(result: BenchmarkResult, folder: str | Path) -> Path:
    """Write ``<folder>/<robot>-<part>-<learner>.png``, a panel per confusion matrix (counts, shaded by the row's
    share), atomically; returns its path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from kinretarget.viz import save_figure

    items, n = list(result.confusions.items()), len(result.labels)
    fig = Figure(figsize=(4.2 * len(items) + 0.5, 4.6), layout="constrained")
    FigureCanvasAgg(fig)
    for ax, (title, counts) in zip(np.atleast_1d(fig.subplots(1, len(items))), items, strict=True):
        m = np.array(counts, dtype=float).reshape(n, -1)
        ax.imshow(m / np.maximum(m.sum(axis=1, keepdims=True), 1), cmap="Blues", vmin=0, vmax=1)
        for (i, j), v in np.ndenumerate(m):
            if v:
                ax.text(j, i, f"{v:.0f}", ha="center", va="center", fontsize=6)
        names = [re.sub(r"-hands?$", "", c).replace("raise-up-", "raise-")[:12] for c in (*result.labels, NOVEL)]
        ax.set_xticks(range(m.shape[1]), names[: m.shape[1]], rotation=90, fontsize=6)  # short: 15 columns fit
        ax.set_yticks(range(n), names[:n], fontsize=6)
        ax.set_title(f"{title} ({m.sum():.0f} performances)", fontsize=8)
    fig.suptitle(f"{result.learner} on {result.robot} ({result.part}): performed (rows) x answer", fontsize=9)
    slug = re.sub(r"[^A-Za-z0-9]+", "-", f"{result.robot}-{result.part}-{result.learner}").strip("-").lower()
    return save_figure(fig, Path(folder) / f"{slug}.png")
