"""The recognition benchmark harness (issue 15): the study's split on the real file names, the protocols on a
synthetic set whose answers are known, a learner that always answers one gesture, files and the clip cache."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import SHARED

from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.files import read_versioned_npz
from kinretarget.learner import BehaviourLearner
from kinretarget.recognition import Recognizer, Repertoire
from kinretarget.recognition.benchmark import (
    EVAL_D1_STYLES,
    FIGURES,
    BenchmarkResult,
    GesturePerformance,
    bandai_performances,
    evaluate,
    find_bandai_clips,
    markdown_table,
    p1_case,
    p2_cases,
    plot_confusions,
)
from kinretarget.recognition.frontend import FrontEnd
from kinretarget.robots import load_robot
from kinretarget.trajectory import robot_joints

BANDAI = SHARED / "data" / "mocap" / "bandai"
needs_bandai = pytest.mark.skipif(
    not BANDAI.is_dir(), reason=f"Bandai-Namco motion data not found at {BANDAI} (read-only shared data, CC BY-NC)"
)

# --------------------------------------------------------------------------------------------- synthetic set
# 3 gestures x 3 styles x 3 takes: a style changes the size and the speed, a take adds noise. circle and wave
# are dataset-2 gestures (take 003 is eval), push a dataset-1 one (style angry is eval): 9 eval tests
STYLES = {"normal": (1.0, 60), "angry": (1.3, 45), "old": (0.7, 90)}  # amplitude factor, frames
DATASET = {"circle": 2, "wave": 2, "push": 1}


def _path(gesture: str, amplitude: float, frames: int, seed: int) -> np.ndarray:
    """``(T, 2, 3)`` wrist paths [m]: the right wrist circles or waves, or both wrists push forward twice."""
    phase = 2 * np.pi * np.linspace(0, 1, frames)
    p = np.tile(np.array([0.05, 0.0, -0.25]), (frames, 2, 1))
    a = 0.12 * amplitude
    if gesture == "circle":
        p[:, 1, 1] += a * np.cos(phase)
        p[:, 1, 2] += a * np.sin(phase)
    elif gesture == "wave":
        p[:, 1, 1] += a * np.sin(3 * phase)
        p[:, 1, 2] += 0.2
    else:
        p[:, :, 0] += (a * np.sin(2 * phase))[:, None]
    return p + np.random.default_rng(seed).normal(0.0, 0.003, p.shape)


def _synthetic() -> list[GesturePerformance]:
    out: list[GesturePerformance] = []
    for g, dataset in DATASET.items():
        for s, (amplitude, frames) in STYLES.items():
            for k in (1, 2, 3):
                out.append(GesturePerformance(g, s, f"00{k}", dataset, _path(g, amplitude, frames + 3 * k, len(out))))
    return out


TEMPLATE = Repertoire("synthetic", "paths", reach=0.5)


@pytest.fixture(scope="module")
def recognizer_result() -> BenchmarkResult:
    return evaluate(_synthetic(), TEMPLATE, "eval")


@dataclass(frozen=True)
class _Verdict:
    names: tuple[str, ...]
    confidences: np.ndarray
    best: str | None
    novel: bool
    complete: bool

    @property
    def recognised(self) -> str | None:
        return None if self.novel else self.best


class _OneAnswer:
    """A wrong learner: whatever it sees, the first gesture it was taught (never novel)."""

    input_kind = "paths"

    def __init__(self, repertoire: Repertoire) -> None:
        self.names: tuple[str, ...] = ()

    def fit(
        self,
        performances: Sequence[Any],
        names: Sequence[str] | None = None,
        *,
        performers: Sequence[str] | None = None,
    ) -> tuple[str, ...]:
        assert names is not None, "the harness fits labelled performances"
        self.names = tuple(sorted(set(names)))
        return tuple(names)

    def reset(self) -> None:
        pass

    def update(self, frame: Any) -> np.ndarray:
        return np.eye(len(self.names))[0]

    def result(self, *, complete: bool = True) -> _Verdict:
        return _Verdict(self.names, np.eye(len(self.names))[0], self.names[0], False, complete)

    def recognize(self, performance: Any) -> _Verdict:
        return self.result()

    def learn(self, name: str, source: str = "", *, force: bool = False) -> object:
        raise NotImplementedError


class _Refitted:
    """A Recognizer that hides its repertoire, so the harness fits a new one for each withheld gesture."""

    def __init__(self, repertoire: Repertoire) -> None:
        self._inner = Recognizer(repertoire)

    def __getattr__(self, name: str) -> Any:
        if name == "repertoire":
            raise AttributeError(name)
        return getattr(self._inner, name)


def test_a_correct_harness_recognises_every_synthetic_gesture(recognizer_result: BenchmarkResult) -> None:
    r = recognizer_result
    assert r.counts == {"P1": 9, "P2": 9, "withheld": 9, "known": 9, "frames": r.counts["frames"]}
    # every eval test is streamed to its end: its frames are 45..99 (3 styles, takes add 3 to 9 frames)
    assert 9 * 48 <= r.counts["frames"] <= 9 * 99
    for key in ("P1", "P1 d2", "P2", "P2 d2", "P3 100 %", "P3 final", "P3 50 %/final"):
        assert r.figures[key] == pytest.approx(1.0), key
    assert [s for s, _ in r.p2_styles] == ["angry", "normal", "old"]
    assert all(a == 1.0 for _, a in r.p2_styles)
    assert r.labels == ("circle", "push", "wave")  # not Bandai gestures: by name
    assert np.array_equal(r.confusions["P2"], np.diag([3, 3, 3])) and np.array_equal(
        r.confusions["P1"], np.diag([3, 3, 3])
    )
    # withheld, a gesture unlike the others is novel
    assert r.figures["novelty hit"] == 1.0 and np.array(r.confusions["novelty"])[:, -1].tolist() == [3, 3, 3]
    assert 0.0 <= r.figures["novelty false alarm"] <= 1 / 3  # type: ignore[operator]
    assert r.seconds["frame"] is not None and 0 < r.seconds["frame"] <= r.seconds["frame p99"]  # type: ignore[operator]


def test_withholding_in_place_gives_what_fitting_again_gives(recognizer_result: BenchmarkResult) -> None:
    # the Recognizer forgets the gesture and gets its Behaviour objects back; a learner without a shared
    # repertoire is fitted again without it: the same answers
    again = evaluate(_synthetic(), TEMPLATE, "eval", _Refitted, "refitted")
    assert again.confusions == recognizer_result.confusions
    assert again.figures == recognizer_result.figures


def test_a_learner_with_one_answer_scores_the_chance_figures() -> None:
    r = evaluate(_synthetic(), TEMPLATE, "eval", lambda rep: _OneAnswer(rep), "one answer")  # type: ignore[arg-type,return-value]
    # it says circle: 3 of the 9 tests; 6 are dataset-2 ones (circle and wave). P2 per style held out:
    # angry (2 dataset-2 tests + 3 push) 1/5, normal 1/2, old 1/2
    assert r.figures["P1"] == pytest.approx(3 / 9) and r.figures["P1 d2"] == pytest.approx(3 / 6)
    assert r.p2_styles == (("angry", pytest.approx(1 / 5)), ("normal", 0.5), ("old", 0.5))
    assert r.figures["P2"] == pytest.approx((1 / 5 + 1 / 2 + 1 / 2) / 3) and r.figures["P2 d2"] == pytest.approx(0.5)
    for key in FIGURES[4:9]:
        assert r.figures[key] == pytest.approx(r.figures["P2"]), key
    assert r.figures["P3 50 %/final"] == pytest.approx(1.0)
    assert r.figures["novelty hit"] == 0.0 and r.figures["novelty false alarm"] == 0.0
    p1 = np.array(r.confusions["P1"])
    assert p1[:, 0].tolist() == [3, 3, 3] and p1[:, 1:].sum() == 0
    # circle withheld, it says push
    assert np.array(r.confusions["novelty"]).tolist() == [[0, 3, 0, 0], [3, 0, 0, 0], [3, 0, 0, 0]]


class _NovelWithoutWave(_OneAnswer):
    """Novel exactly when it was not taught ``wave``: which gestures each novelty test withholds shows."""

    def result(self, *, complete: bool = True) -> _Verdict:
        return _Verdict(self.names, np.eye(len(self.names))[0], self.names[0], "wave" not in self.names, complete)


def test_look_alikes_are_withheld_together() -> None:
    r = evaluate(_synthetic(), TEMPLATE, "eval", _NovelWithoutWave, "probe", look_alikes=[("circle", "wave")])  # type: ignore[arg-type]
    # alone: only wave's own 3 eval tests (of 9) lack wave; with circle and wave a pair, circle's 3 too
    assert r.figures["novelty hit"] == pytest.approx(3 / 9)
    assert r.figures["novelty hit, look-alikes out"] == pytest.approx(6 / 9)
    # rows circle, push, wave (labels sorted); push is answered circle, the first name taught; last column novel
    assert np.array(r.confusions["novelty, look-alikes out"]).tolist() == [[0, 0, 0, 3], [3, 0, 0, 0], [0, 0, 0, 3]]
    assert evaluate(_synthetic(), TEMPLATE, "eval", look_alikes=()).figures["novelty hit, look-alikes out"] is None
    with pytest.raises(InvalidInputError, match="pairs of two gestures"):
        evaluate(_synthetic(), TEMPLATE, "eval", look_alikes=[("circle", "circle")])


def test_a_learner_without_the_online_protocols_gets_none() -> None:
    r = evaluate(_synthetic(), TEMPLATE, "dev", online=False, novelty=False)
    assert r.part == "dev" and r.counts["P1"] == 27 - 9 - 3  # neither eval nor the exemplars
    assert all(r.figures[k] is None for k in (*FIGURES[4:], "novelty hit"))
    assert set(r.confusions) == {"P1", "P2"} and r.seconds["frame"] is None
    assert "| synthetic | dev | Recognizer |" in r.to_markdown() and "n/a" in r.to_markdown()


def test_results_round_trip_through_json_and_tabulate(recognizer_result: BenchmarkResult, tmp_path: Path) -> None:
    r = recognizer_result
    back = BenchmarkResult.from_json(r.to_json())
    assert back == r and isinstance(back.confusions["P1"], tuple)
    table = markdown_table([r, back]).splitlines()
    assert len(table) == 4 and table[1].startswith("|---|")
    assert table[2] == table[3] and "| Recognizer | 100.0 / 100.0 | 100.0 / 100.0 |" in table[2]
    assert table[0].count("|") == table[2].count("|")
    with pytest.raises(InvalidInputError, match="to_json"):
        BenchmarkResult.from_json('{"learner": "x"}')
    png = plot_confusions(r, tmp_path / "figures")
    assert png == tmp_path / "figures" / "synthetic-eval-recognizer.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
    assert [p.name for p in png.parent.iterdir()] == [png.name]  # no temporary file left


def test_bad_input_is_refused_with_what_to_do(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="'dev' or 'eval'"):
        evaluate(_synthetic(), TEMPLATE, "test")
    with pytest.raises(InvalidInputError, match="empty Repertoire"):
        evaluate(
            _synthetic(), Repertoire("synthetic", "paths", behaviours=[TEMPLATE.behaviour("a", np.zeros((3, 2, 3)))])
        )
    with pytest.raises(InvalidInputError, match="finite"):
        GesturePerformance("wave", "normal", "001", 2, np.full((5, 2, 3), np.nan))
    with pytest.raises(InvalidInputError, match="dataset 1 or 2"):
        GesturePerformance("wave", "normal", "001", 3, np.zeros((5, 2, 3)))
    with pytest.raises(MotionFileError, match="dataset-1/ and dataset-2/"):
        find_bandai_clips(tmp_path)


def test_look_alikes_pair_a_gesture_of_each_dataset() -> None:
    from kinretarget.recognition.bandai import D2_GESTURES, GESTURES, LOOK_ALIKES

    assert LOOK_ALIKES and all(a in GESTURES and b in D2_GESTURES and a not in D2_GESTURES for a, b in LOOK_ALIKES)
    assert len(set(LOOK_ALIKES)) == len(LOOK_ALIKES)


# ------------------------------------------------------------------------------------------- the real clips


@needs_bandai
def test_the_study_split_on_the_real_file_names() -> None:
    assert EVAL_D1_STYLES == ("angry", "childish", "feminine", "masculinity", "sad")
    still = np.zeros((2, 2, 3))
    clips = find_bandai_clips(BANDAI)
    perfs = [GesturePerformance(g, s, t, d, still) for _, g, s, t, d in clips]
    assert len(perfs) == 193 and sum(p.exemplar for p in perfs) == 14
    parts = {part: [p for p in perfs if p.part == part] for part in ("dev", "eval")}
    assert len(parts["dev"]) == 128 and len(parts["eval"]) == 65
    assert sum(p.dataset == 2 for p in parts["eval"]) == 42  # take 003 of 6 gestures x 7 styles
    assert sorted(p.gesture for p in parts["eval"] if p.style == "normal" and p.dataset == 1) == [
        "call",
        "punch",
        "slash",
    ]
    assert len(p1_case(perfs, "dev").tests) == 114 and len(p1_case(perfs, "eval").tests) == 65
    cases = {c.style: c for c in p2_cases(perfs, "eval")}
    assert len(cases) == 11 and sum(len(c.tests) for c in cases.values()) == 65
    assert len(cases["angry"].training) == 128  # no dev performance is angry
    assert len(cases["feminine"].training) == 128 - 12  # dataset-2 feminine 001, 002 of 6 gestures
    # normal held out: the 14 exemplars and 6 normal 002 go; call, punch, slash, respond keep their exemplar
    assert len(cases["normal"].training) == 128 - 20 + 4
    assert {p.gesture for p in cases["normal"].training if p.exemplar} == {"call", "punch", "slash", "respond"}
    assert len(p2_cases(perfs, "dev")) == 15
    with pytest.raises(UnknownNameError, match="bow"):
        find_bandai_clips(BANDAI, ["dance"])


@needs_bandai
def test_real_clips_are_retargeted_once_and_cached(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    perfs, template = bandai_performances(BANDAI, "hoap", tmp_path, gestures=["call", "respond"])
    assert [(p.gesture, p.style, p.take) for p in perfs] == [
        ("call", "normal", "001"),
        ("call", "normal", "002"),
        ("respond", "normal", "001"),
    ]
    assert template.robot == "hoap" and len(template) == 0 and template.reach == pytest.approx(0.2, abs=0.05)
    for p in perfs:
        assert p.sequence.ndim == 3 and p.sequence.shape[1:] == (2, 3) and p.sequence.shape[0] > 30
        assert np.abs(p.sequence).max() <= 0.2 + 1e-6  # the wrist stays within the hoap's reach [m]
    files = list((tmp_path / "recognition-benchmark").glob("hoap-*.npz"))
    assert len(files) == 1 and files[0].name.startswith("hoap-left-")

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("retargeted again instead of read from the cache")

    with monkeypatch.context() as m:
        m.setattr(FrontEnd, "observe", refuse)
        cached, _ = bandai_performances(BANDAI, "hoap", tmp_path, gestures=["call", "respond"])
        assert all(np.array_equal(a.sequence, b.sequence) for a, b in zip(perfs, cached, strict=True))
        one, _ = bandai_performances(BANDAI, "hoap", tmp_path, gestures=["call"], limit=1)  # a subset, cached too
        assert len(one) == 1 and np.array_equal(one[0].sequence, perfs[0].sequence)
    files[0].write_bytes(b"PK\x03\x04 not a zip")  # a damaged cache is rebuilt, never trusted
    rebuilt, _ = bandai_performances(BANDAI, "hoap", tmp_path, gestures=["call", "respond"])
    assert all(np.array_equal(a.sequence, b.sequence) for a, b in zip(perfs, rebuilt, strict=True))
    meta, _ = read_versioned_npz(files[0], "kinretarget-recognition-benchmark", 2, "cache")
    assert [c["file"] for c in meta["clips"]] == sorted(
        f"dataset-1_{n}.bvh" for n in ("call_normal_001", "call_normal_002", "respond_normal_001")
    )
    # the same pass kept the joint values: the joint-space learners' performances, every frame, hoap's joints
    with monkeypatch.context() as m:
        m.setattr(FrontEnd, "observe", refuse)
        joints, template_q = bandai_performances(BANDAI, "hoap", tmp_path, gestures=["call", "respond"], kind="joints")
    hoap = load_robot("hoap")
    names = [n for n, _, _ in robot_joints(hoap)]
    assert template_q.robot == "hoap" and meta["joints"] == names
    for p, q in zip(perfs, joints, strict=True):
        assert (q.gesture, q.style, q.take) == (p.gesture, p.style, p.take)
        assert q.sequence.shape[1] == len(names) and q.sequence.shape[0] >= p.sequence.shape[0]
        low = np.array([hoap.model.lowerPositionLimit[i] for _, i, _ in robot_joints(hoap)])
        high = np.array([hoap.model.upperPositionLimit[i] for _, i, _ in robot_joints(hoap)])
        assert (q.sequence >= low - 1e-9).all() and (q.sequence <= high + 1e-9).all()  # valid poses: within limits
    with pytest.raises(UnknownNameError, match="paths"):
        bandai_performances(BANDAI, "hoap", tmp_path, gestures=["call"], kind="cells")  # type: ignore[arg-type]


def test_the_recognizer_plugs_in_as_a_behaviour_learner() -> None:
    assert isinstance(_OneAnswer(TEMPLATE), BehaviourLearner) and isinstance(Recognizer(TEMPLATE), BehaviourLearner)
