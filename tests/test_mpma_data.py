"""The Bandai gestures as a demonstration of the paired models (seed 002, issue 18 §3): real motion, retargeted."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED

import kinretarget as kr
from kinretarget.cli import main
from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.mpma import DEFAULT_GESTURES, KinematicPlant, Mpma, MpmaParams, bandai, read_model, train
from kinretarget.mpma.bandai import bandai_clips, join_segments, resample

BANDAI = SHARED / "data" / "mocap" / "bandai"
needs_bandai = pytest.mark.skipif(
    not (BANDAI / "dataset-2").is_dir(), reason="../shared/data (the Bandai gestures) is not beside this checkout"
)


@pytest.fixture(scope="module")
def hoap() -> kr.Robot:
    return kr.load_robot("hoap")


def _frames(path: Path) -> int:
    match = re.search(r"Frames:\s*(\d+)", path.read_text()[:20000])
    assert match is not None
    return int(match.group(1))


# -- without the data ------------------------------------------------------------------------------------------
def test_resampling_and_joining_keep_the_motion(tmp_path: Path) -> None:
    t = np.arange(31) / 30.0  # 1 s at 30 Hz
    q = np.stack([np.sin(t), t], axis=1)
    r = resample(t, q, 0.1)
    assert r.shape == (11, 2) and np.allclose(r[:, 1], np.arange(11) * 0.1, atol=1e-12)
    assert np.allclose(r[:, 0], np.sin(np.arange(11) * 0.1), atol=2e-4)  # linear between 30 Hz samples
    a, b = np.full((4, 2), 0.2), np.full((3, 2), 0.8)
    states, context, names, starts = join_segments([a, b, b], ["x", "y", "y"], blend_steps=2)
    assert names == ("x", "y") and starts == (0, 3)
    assert states.shape == (1 + 3 + (2 + 2) * 2 + 2, 2) and context.shape == (states.shape[0] - 1, 2)
    assert np.allclose(states[0], states[-1]) and (context.sum(axis=1) == 1).all()
    assert np.abs(np.diff(states, axis=0)).max() <= 0.6 * 0.6 + 1e-12  # min-jerk blends: no step above 0.6 of the gap
    with pytest.raises(InvalidInputError, match="follow each other"):
        join_segments([a, b, a], ["x", "y", "x"])
    with pytest.raises(MotionFileError, match="dataset-2"):
        bandai_clips(tmp_path)
    with pytest.raises(UnknownNameError, match="wave-left-hand"):
        bandai_clips(tmp_path, ["wave"])


# -- with the data ---------------------------------------------------------------------------------------------
@needs_bandai
def test_the_gestures_are_retargeted_valid_poses_at_the_training_rate(hoap: kr.Robot) -> None:
    dance = bandai(hoap, BANDAI)
    assert dance.letters == DEFAULT_GESTURES and dance.scale.names == ymca_joints(hoap)
    # one contiguous span per gesture: takes 001 and 002, 30 fps resampled at 10 Hz, 5 blend steps before each
    # clip after the first and back to the start at the end
    expected = []
    for g in DEFAULT_GESTURES:
        n = sum((_frames(BANDAI / "dataset-2" / f"dataset-2_{g}_normal_{t}.bvh") - 1) // 3 for t in ("001", "002"))
        expected.append(n + 5 * 2 if g != DEFAULT_GESTURES[0] else n + 5)
    expected[-1] += 5
    spans = np.diff([*dance.starts, dance.n_steps])
    assert np.abs(spans - np.array(expected)).max() <= 2, (spans, expected)
    owner = np.argmax(dance.context, axis=1)
    assert (np.diff(owner) >= 0).all() and (dance.context.sum(axis=1) == 1).all()
    q = dance.scale.angles(dance.states)
    assert (q >= dance.scale.lower - 1e-9).all() and (q <= dance.scale.upper + 1e-9).all()
    assert np.allclose(dance.states[0], dance.states[-1])  # it repeats
    bounds = [*dance.starts, dance.n_steps]
    travel = {
        g: np.ptp(dance.states[a : b + 1], axis=0)
        for g, a, b in zip(dance.letters, bounds[:-1], bounds[1:], strict=True)
    }
    # the waving arm moves its shoulder far more than the other: the left one for the left hand, and back
    assert travel["wave-left-hand"][0] > 2 * travel["wave-left-hand"][2]
    assert travel["wave-right-hand"][2] > 2 * travel["wave-right-hand"][0]
    assert min(travel["wave-both-hands"][[0, 2]]) > 0.2  # both


def ymca_joints(robot: kr.Robot) -> tuple[str, ...]:
    from kinretarget.mpma import default_joints

    return default_joints(robot)


@needs_bandai
def test_the_full_arm_of_talos_takes_the_chosen_gestures_and_style() -> None:
    talos = kr.load_robot("talos")
    dance = bandai(
        talos, BANDAI, gestures=["raise-up-left-hand", "raise-up-right-hand"], style="elderly", joints="full"
    )
    assert dance.letters == ("raise-up-left-hand", "raise-up-right-hand") and len(dance.scale.names) == 8
    assert dance.context.shape == (dance.n_steps, 2)
    left = dance.states[: dance.starts[1] + 1]
    assert np.ptp(left[:, :4], axis=0).max() > 2 * np.ptp(left[:, 4:], axis=0).max()  # the left arm rises
    with pytest.raises(InvalidInputError, match="evaluation part"):
        bandai(talos, BANDAI, takes=["003"])


@needs_bandai
def test_a_short_training_on_the_gestures_tracks_better(hoap: kr.Robot, tmp_path: Path) -> None:
    dance = bandai(hoap, BANDAI, gestures=["wave-left-hand", "raise-up-both-hands"], takes=["001"])
    params = MpmaParams(max_epochs=80)
    rng = np.random.default_rng(0)
    training = train(Mpma(params, 4, 2, rng), KinematicPlant(4, params.dt), dance, rng, condition="context")
    assert training.pe[-5:].mean() < 0.7 * training.pe[:3].mean(), training.pe[[0, -1]]
    out = tmp_path / "bandai.npz"
    args = ["mpma", "train", "--data", "bandai", "--bandai-root", str(BANDAI), "--gestures", "wave-right-hand"]
    assert main([*args, "--takes", "002", "--joints", "full", "--out", str(out), "--max-epochs", "2"]) == 0
    model = read_model(out)
    assert model.dance.letters == ("wave-right-hand",) and len(model.dance.scale.names) == 8
    assert model.info["data"] == "bandai"
