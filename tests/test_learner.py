"""The behaviour-learner protocol, and the 003 recognizer as its first implementation (real CMU wrist paths)."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from kinretarget.errors import InvalidInputError
from kinretarget.io import bundled_clip
from kinretarget.io.bvh import read_bvh
from kinretarget.learner import INPUT_KINDS, BehaviourLearner, Verdict, unlabelled_name
from kinretarget.recognition import Recognizer, Repertoire, SpreadRule, shoulder_frame_paths


@cache
def _paths() -> np.ndarray:
    """Both wrists of the bundled CMU clip in the shoulder frame [m], 30 fps ``(758, 2, 3)``."""
    bvh = read_bvh(bundled_clip())
    P = bvh.positions()
    S = P[:, [bvh.index("LeftArm"), bvh.index("RightArm")]]
    W = P[:, [bvh.index("LeftHand"), bvh.index("RightHand")]]
    return shoulder_frame_paths(S, W, up=(0.0, 1.0, 0.0), scale=0.056)[::4]


# three distinct stretches of the clip: standing, directing traffic, waving
PIECES = {"stand": (0, 60), "direct": (200, 290), "wave": (430, 520)}


def _piece(name: str, offset: float = 0.0) -> np.ndarray:
    a, b = PIECES[name]
    return _paths()[a:b] + offset


def test_the_recognizer_is_a_behaviour_learner() -> None:
    learner = Recognizer(Repertoire("human", "paths"))
    assert isinstance(learner, BehaviourLearner)
    assert learner.input_kind == "paths" and learner.input_kind in INPUT_KINDS
    assert Recognizer(Repertoire("human", "cells", grid="left:0,right:0", resolution=0.02)).input_kind == "cells"
    assert INPUT_KINDS == ("cells", "paths", "joints", "objects")


def test_labelled_demonstrations_are_learnt_and_recognised_online() -> None:
    learner: BehaviourLearner = Recognizer(Repertoire("human", "paths"))
    assert learner.fit([_piece(n) for n in PIECES], list(PIECES)) == tuple(PIECES)
    assert set(learner.names) == set(PIECES)
    for name in PIECES:
        learner.reset()
        for frame in _piece(name, 0.01):  # another take: 1 cm away
            confidences = learner.update(frame)
        assert confidences.shape == (3,) and np.all((confidences >= 0) & (confidences <= 1))
        verdict = learner.result(complete=True)
        assert isinstance(verdict, Verdict) and verdict.complete
        assert verdict.recognised == name == learner.names[int(np.argmax(verdict.confidences))]
        assert learner.recognize(_piece(name, 0.01)).recognised == name  # the same, offline


# one performer, one exemplar per gesture: a stricter threshold than the default's, which is calibrated to
# accept other performers' styles of a known gesture (docs/recognition_experiment.md)
ONE_PERFORMER = SpreadRule(alpha_single=0.5)


def test_unlabelled_demonstrations_keep_what_is_new() -> None:
    learner = Recognizer(Repertoire("human", "paths"), novelty=ONE_PERFORMER)
    shown = [_piece("stand"), _piece("direct"), _piece("stand", 0.005), _piece("wave")]
    learnt = learner.fit(shown)
    # the second take of "stand" is recognised, so it adds nothing
    assert learnt == (unlabelled_name(0), unlabelled_name(1), unlabelled_name(2))
    assert learner.recognize(_piece("wave", 0.01)).recognised == unlabelled_name(2)
    assert learner.recognize(_piece("direct", 0.01)).recognised == unlabelled_name(1)


def test_a_novel_performance_is_learnt_online() -> None:
    learner = Recognizer(Repertoire("human", "paths"), novelty=ONE_PERFORMER)
    learner.fit([_piece("stand"), _piece("direct")], ["stand", "direct"])
    learner.reset()
    for frame in _piece("wave"):
        learner.update(frame)
    assert learner.result().novel
    learner.learn("wave")
    assert "wave" in learner.names and learner.recognize(_piece("wave", 0.01)).recognised == "wave"


@pytest.mark.parametrize(
    ("names", "match"),
    [(["a"], "1 names for 2 performances"), (["", "b"], "non-empty name")],
)
def test_bad_labels_are_refused_and_nothing_is_learnt(names: list[str], match: str) -> None:
    learner = Recognizer(Repertoire("human", "paths"))
    with pytest.raises(InvalidInputError, match=match):
        learner.fit([_piece("stand"), _piece("wave")], names)
    assert learner.names == ()


def test_a_learner_that_knows_nothing_refuses_to_recognise() -> None:
    learner = Recognizer(Repertoire("human", "paths"))
    with pytest.raises(InvalidInputError, match="knows no behaviour yet"):
        learner.recognize(_piece("wave"))
    learner.update(_piece("wave")[0])  # online, an empty memory calls everything novel (003 learns from it)
    assert learner.result(complete=False).novel


def test_a_bad_sequence_is_refused_before_anything_is_learnt() -> None:
    learner = Recognizer(Repertoire("human", "paths"))
    bad = _piece("wave").copy()
    bad[3, 0, 1] = np.nan
    with pytest.raises(InvalidInputError, match=r"NaN|finite"):
        learner.fit([_piece("stand"), bad], ["stand", "wave"])
    assert learner.names == ()


def test_a_name_given_twice_is_one_gesture_with_two_exemplars() -> None:
    learner = Recognizer(Repertoire("human", "paths"))
    learnt = learner.fit([_piece("stand"), _piece("wave"), _piece("wave", 0.02)], ["stand", "wave", "wave"])
    assert learnt == ("stand", "wave", "wave") and learner.names == ("stand", "wave")
    rep = learner.repertoire
    assert rep.names == ("stand", "wave", "wave#2") and [b.label for b in rep.exemplars("wave")] == ["wave"] * 2
    # the gesture's distance is its nearest exemplar's: a copy of the second exemplar is at 0
    verdict = learner.recognize(_piece("wave", 0.02))
    assert verdict.recognised == "wave" and verdict.distances[learner.names.index("wave")] == pytest.approx(0, abs=1e-9)
    # learning a known name online adds an exemplar, not a gesture
    learner.reset()
    for frame in _piece("wave", 0.04):
        learner.update(frame)
    assert learner.learn("wave", force=True).name == "wave#3" and learner.names == ("stand", "wave")


def test_a_performance_of_one_frame_is_refused() -> None:
    learner = Recognizer(Repertoire("human", "paths"))
    with pytest.raises(InvalidInputError, match="1 frame"):
        learner.fit([_piece("stand")[:1]], ["stand"])
    learner.fit([_piece("stand"), _piece("wave")], ["stand", "wave"])
    with pytest.raises(InvalidInputError, match="at least 2"):
        learner.recognize(_piece("wave")[:1])
