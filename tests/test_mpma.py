"""The multiple paired models of seed 002: networks, responsibilities, training, plants, files, command."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import kinretarget as kr
from kinretarget.cli import main
from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.mpma import (
    SWITCHES,
    BulletPlant,
    Dance,
    ElmanBank,
    KinematicPlant,
    Mpma,
    MpmaParams,
    play,
    read_model,
    responsibilities,
    train,
    write_model,
    ymca,
)
from kinretarget.mpma.networks import PARAMETERS


@pytest.fixture(scope="module")
def hoap() -> kr.Robot:
    return kr.load_robot("hoap")


# -- networks ----------------------------------------------------------------------------------------------
def _loss(bank: ElmanBank, shared: np.ndarray, own: np.ndarray, targets: np.ndarray) -> float:
    """Squared error (linear) or cross-entropy (sigmoid) of a fresh pass over the sequence."""
    bank.reset_state()
    total = 0.0
    for s, o, y_want in zip(shared, own, targets, strict=True):
        y = bank.step(s, o if bank.n_own else None, keep=False)
        if bank.output == "linear":
            total += 0.5 * float(((y - y_want) ** 2).sum())
        else:
            total -= float((y_want * np.log(y) + (1 - y_want) * np.log(1 - y)).sum())
    return total


@pytest.mark.parametrize(("output", "n_own"), [("linear", 2), ("sigmoid", 0)])
def test_bptt_gradients_match_finite_differences(output: str, n_own: int) -> None:
    rng = np.random.default_rng(3)
    M, S, H, n_out, T = 3, 3, 4, 2, 6
    bank = ElmanBank(M, S, n_own, H, n_out, output=output, rng=rng, init_scale=1.5)  # type: ignore[arg-type]
    bank.set_weights({k: v + rng.normal(0, 0.1, v.shape) for k, v in bank.weights("").items()}, "")  # biases too
    shared, own = rng.normal(size=(T, S)), rng.normal(size=(T, M, n_own))
    targets = rng.uniform(0.1, 0.9, (T, M, n_out))
    bank.reset_state()
    outputs = np.stack([bank.step(s, o if n_own else None) for s, o in zip(shared, own, strict=True)])
    grads = bank.gradients(outputs - targets)  # ∂L/∂z for both losses
    base = bank.weights("")
    eps = 1e-6
    for name in PARAMETERS:
        if base[name].size == 0:
            continue
        flat = base[name].ravel()
        for i in rng.choice(flat.size, size=min(6, flat.size), replace=False):
            values = []
            for sign in (1.0, -1.0):
                w = {k: v.copy() for k, v in base.items()}
                w[name].ravel()[i] += sign * eps
                bank.set_weights(w, "")
                values.append(_loss(bank, shared, own, targets))
            numeric = (values[0] - values[1]) / (2 * eps)
            assert grads[name].ravel()[i] == pytest.approx(numeric, rel=1e-5, abs=1e-7), (name, i)
    bank.set_weights(base, "")


def test_learning_lowers_the_loss_of_a_window() -> None:
    rng = np.random.default_rng(0)
    bank = ElmanBank(2, 2, 0, 5, 1, output="linear", rng=rng)
    shared = rng.normal(size=(8, 2))
    targets = np.sin(np.arange(8))[:, None, None] * np.ones((8, 2, 1))
    before = _loss(bank, shared, np.zeros((8, 2, 0)), targets)
    for _ in range(50):
        bank.reset_state()
        y = np.stack([bank.step(s) for s in shared])
        bank.learn(y - targets, rate=0.5)
        assert bank.kept == 0
    assert _loss(bank, shared, np.zeros((8, 2, 0)), targets) < 0.5 * before


# -- responsibilities --------------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(
    prior=st.lists(st.floats(0.01, 1.0), min_size=2, max_size=6),
    errors=st.lists(st.floats(0.0, 50.0), min_size=6, max_size=6),
    bias=st.floats(1.0, 3.0),
)
def test_responsibilities_sum_to_one_and_favour_the_winner(
    prior: list[float], errors: list[float], bias: float
) -> None:
    p = np.array(prior)
    sq = np.array(errors[: p.size])
    lam = responsibilities(p, sq, 0.25, bias)
    assert lam.sum() == pytest.approx(1.0, abs=1e-12)
    assert (lam >= 0).all()
    w = np.maximum(p, 1e-12) * np.exp(-(sq - sq.min()) / (2 * 0.25**2))
    plain = w / w.sum()
    k = int(np.argmax(plain))
    assert lam[k] >= plain[k] - 1e-12  # the winner never loses share
    others = [i for i in range(p.size) if i != k and plain[i] > 1e-9]
    for i in others:  # the others keep their ratios; the winner's ratio to them is multiplied by ep
        assert lam[k] / lam[i] == pytest.approx(bias * plain[k] / plain[i], rel=1e-6)


def test_responsibilities_follow_the_better_prediction() -> None:
    lam = responsibilities(np.full(3, 0.5), np.array([0.01, 0.5, 0.5]), 0.25, 1.0)
    assert lam[0] > 0.9 and lam[1] == pytest.approx(lam[2])
    far = responsibilities(np.full(2, 0.5), np.array([1e6, 1e6 + 1.0]), 0.25, 1.1)  # no 0/0
    assert np.isfinite(far).all() and far[0] > 0.999


# -- the YMCA --------------------------------------------------------------------------------------------------
def test_ymca_has_the_papers_timing_and_valid_poses(hoap: kr.Robot) -> None:
    dance = ymca(hoap)
    assert dance.n_steps == SWITCHES[-1] == 144
    switches = [int(s) + 1 for s in np.flatnonzero(np.diff(np.argmax(dance.context, axis=1)))]
    assert switches == [48, 60, 72]
    assert ((dance.context == 0) | (dance.context == 1)).all() and (dance.context.sum(axis=1) == 1).all()
    q = dance.scale.angles(dance.states)
    assert (q >= dance.scale.lower - 1e-12).all() and (q <= dance.scale.upper + 1e-12).all()
    assert np.allclose(dance.states[0], dance.states[-1])  # rest to rest: the dance repeats
    c, a = dance.states[60 + 8], dance.states[72 + 8]  # the C is the only asymmetric letter
    assert abs(c[0] - (1 - c[2])) > 0.3 and abs(a[0] - (1 - a[2])) < 1e-9
    assert np.abs(np.diff(dance.states, axis=0)).max() / 0.1 < 2.5  # [scaled units/s]: a smooth dance


# -- training --------------------------------------------------------------------------------------------------
def test_a_short_training_tracks_better_and_ends_with_a_report(hoap: kr.Robot) -> None:
    dance = ymca(hoap)
    params = MpmaParams(max_epochs=40)
    rng = np.random.default_rng(0)
    mpma = Mpma(params, 4, 4, rng)
    training = train(mpma, KinematicPlant(4, params.dt), dance, rng)
    assert not training.converged and training.epochs == 40
    assert "NOT converged" in training.report(params.stop_threshold)
    assert training.pe[-5:].mean() < 0.75 * training.pe[:3].mean()
    first = training.pe[0]
    assert training.last.feedback_ratio < 0.8 and first > training.pe[-1]
    assert training.last.lam.shape == (144, 4) and np.allclose(training.last.lam.sum(axis=1), 1.0)


def test_training_stops_at_the_first_epoch_that_meets_the_rule(hoap: kr.Robot) -> None:
    dance = ymca(hoap)
    params = MpmaParams(stop_threshold=0.05, max_epochs=300)  # a loose rule, met in a few dozen epochs
    rng = np.random.default_rng(0)
    training = train(Mpma(params, 4, 4, rng), KinematicPlant(4, params.dt), dance, rng)
    assert training.converged and training.epochs < 300
    assert training.mismatch[-1] < 0.05 and (training.mismatch[:-1] >= 0.05).all()
    assert np.isclose(training.mismatch[-1], training.last.mismatch.max())
    assert "stopping rule met after" in training.report(params.stop_threshold)


def test_the_context_condition_pretrains_the_predictors(hoap: kr.Robot) -> None:
    dance = ymca(hoap)
    mpma = Mpma(MpmaParams(), 4, 4, np.random.default_rng(1))
    error = mpma.pretrain_predictors(dance.context, 150)
    assert error < 0.05
    epoch = play(mpma, dance, KinematicPlant(4, 0.1))
    favoured = np.argmax(epoch.prior, axis=1)  # λ also weighs the untrained forward models; p is the context's
    modules = [int(np.argmax(np.bincount(favoured[a:b]))) for a, b in itertools.pairwise(SWITCHES)]
    assert modules == [0, 1, 2, 3]  # one module per letter before the system is trained


# -- plants ----------------------------------------------------------------------------------------------------
# the PyBullet plant's own tests: tests/test_mpma_plant.py


def test_bad_inputs_are_refused_with_clear_errors(hoap: kr.Robot) -> None:
    with pytest.raises(UnknownNameError, match="left_shoulder_roll"):  # the message lists the valid joints
        ymca(hoap, ["left_shoulder_roll", "left_elbow_pitch", "right_shoulder_roll", "no_such_joint"])
    dance = ymca(hoap)
    mpma = Mpma(MpmaParams(), 4, 4, np.random.default_rng(0))
    plant = KinematicPlant(4, 0.1)
    with pytest.raises(InvalidInputError, match="one row of 4 per time step"):
        mpma.run(plant, dance.states[1:], dance.context[:-1], dance.states[0])
    targets = dance.states[1:].copy()
    targets[5, 2] = np.nan
    with pytest.raises(InvalidInputError, match="finite"):
        mpma.run(plant, targets, dance.context, dance.states[0])
    with pytest.raises(InvalidInputError, match="sigma"):
        MpmaParams(sigma=-1.0)
    with pytest.raises(InvalidInputError, match="oscillate"):
        MpmaParams(feedback_gain=30.0)
    with pytest.raises(UnknownNameError, match="'context', 'self'"):
        train(mpma, plant, dance, np.random.default_rng(0), condition="supervised")  # type: ignore[arg-type]


# -- files and the command ------------------------------------------------------------------------------------------
def test_a_model_file_round_trips_and_bad_files_are_refused(hoap: kr.Robot, tmp_path: Path) -> None:
    dance = ymca(hoap)
    rng = np.random.default_rng(2)
    mpma = Mpma(MpmaParams(max_epochs=2), 4, 4, rng)
    train(mpma, KinematicPlant(4, 0.1), dance, rng)
    path = write_model(tmp_path / "m.npz", mpma, dance, {"condition": "self"})
    model = read_model(path)
    assert model.info == {"condition": "self"} and model.dance.scale.names == dance.scale.names
    a, b = play(mpma, dance, KinematicPlant(4, 0.1)), play(model.mpma, model.dance, KinematicPlant(4, 0.1))
    assert np.array_equal(a.lam, b.lam) and np.array_equal(a.states, b.states)
    np.savez(tmp_path / "other.npz", states=dance.states)
    with pytest.raises(MotionFileError, match="not a kinretarget MPMA model"):
        read_model(tmp_path / "other.npz")
    arrays = dict(np.load(path))
    arrays["inverse_A"] = arrays["inverse_A"][:, :2]
    np.savez(tmp_path / "cut.npz", **arrays)
    with pytest.raises(MotionFileError, match="inverse_A"):
        read_model(tmp_path / "cut.npz")
    with pytest.raises(InvalidInputError, match=r"\.npz"):
        write_model(tmp_path / "m.json", mpma, dance)


def test_the_command_trains_and_plays(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "ymca.npz"
    assert main(["mpma", "train", "--robot", "hoap", "--data", "ymca", "--out", str(model), "--max-epochs", "3"]) == 0
    assert "NOT converged: max_epochs=3" in capsys.readouterr().out
    assert main(["mpma", "play", str(model), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "played in PyBullet" in out and "Y: module" in out
    report = json.loads((tmp_path / "ymca_execution.json").read_text())
    assert report["time_steps"] == 144 and set(report["letters"]) == {"Y", "M", "C", "A"}
    assert report["trained"]["epochs"] == 3 and report["pe"] > 0
    assert (tmp_path / "ymca_lambda.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["mpma", "train", "--out", str(model), "--joints", "a,b,c,d"]) == 2
    assert "unknown joint 'a'" in capsys.readouterr().err
    assert main(["mpma", "train", "--out", str(model), "--plant", "mujoco"]) == 2
    capsys.readouterr()
    assert main(["mpma", "train", "--out", str(model), "--data", "bandai", "--bandai-root", str(tmp_path)]) == 2
    assert "no Bandai-Namco dataset-2" in capsys.readouterr().err
    assert main(["mpma", "train", "--out", str(model), "--data", "cmu"]) == 2
    assert "'bandai', 'ymca'" in capsys.readouterr().err
    assert (
        main(["mpma", "train", "--robot", "talos", "--joints", "full", "--out", str(model), "--max-epochs", "2"]) == 0
    )
    assert read_model(model).dance.scale.names[:4] == kr.load_robot("talos").arms["left"].joint_names


# -- talos, the full arm ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def talos() -> kr.Robot:
    return kr.load_robot("talos")


def test_the_ymca_on_talos_drives_its_sideways_shoulder_and_elbow(talos: kr.Robot) -> None:
    dance = ymca(talos)
    assert dance.scale.names == ("arm_left_2_joint", "arm_left_4_joint", "arm_right_2_joint", "arm_right_4_joint")
    q = dance.scale.angles(dance.states)
    assert (q >= dance.scale.lower - 1e-12).all() and (q <= dance.scale.upper + 1e-12).all()
    y = q[40]  # the Y held: both arms up in a V (2.4 rad of elevation), straight; mirrored across the body
    assert y == pytest.approx([2.4, -0.1, -2.4, -0.1], abs=1e-9)
    for side, column in (("left", 0), ("right", 2)):  # that shoulder joint raises the wrist above the shoulder
        arm = talos.arms[side]
        arm_q = np.zeros(4)
        arm_q[1], arm_q[3] = y[column], y[column + 1]
        wrist, _ = arm.forward_fast(arm_q[None])
        assert (wrist - arm.shoulder)[0, 2] > 0.3 * arm.reach[1], side


def test_the_full_arm_holds_the_other_joints_at_neutral(hoap: kr.Robot) -> None:
    four, full = ymca(hoap), ymca(hoap, "full")
    names = hoap.arms["left"].joint_names + hoap.arms["right"].joint_names
    assert full.scale.names == names and full.states.shape == (145, 8)
    key = [names.index(n) for n in four.scale.names]
    assert np.allclose(full.states[:, key], four.states, atol=1e-12)
    others = [k for k in range(8) if k not in key]
    q = full.scale.angles(full.states)[:, others]
    assert np.allclose(q, q[0], atol=1e-12) and np.allclose(q[0], 0.0, atol=1e-9)  # hoap's neutral: zero
    with pytest.raises(InvalidInputError, match="must include"):
        ymca(hoap, ["left_shoulder_pitch", "left_shoulder_roll", "left_elbow_pitch"])
    with pytest.raises(UnknownNameError, match="'four', 'full'"):
        ymca(hoap, "half")


@pytest.mark.parametrize(("robot", "joints"), [("hoap", "full"), ("talos", None)])
def test_a_short_training_on_talos_and_on_the_full_arm_tracks_better(robot: str, joints: str | None) -> None:
    dance = ymca(kr.load_robot(robot), joints)
    J = len(dance.scale.names)
    params = MpmaParams(max_epochs=80)
    rng = np.random.default_rng(0)
    training = train(Mpma(params, J, 4, rng), KinematicPlant(J, params.dt), dance, rng, condition="context")
    assert training.epochs == 80 and training.last.states.shape == (145, J)
    assert training.pe[-5:].mean() < 0.7 * training.pe[:3].mean(), training.pe[[0, -1]]
    assert training.last.feedback_ratio < 0.8


def test_talos_in_pybullet_follows_the_commanded_velocity_and_trains(talos: kr.Robot) -> None:
    dance = ymca(talos)
    u = np.array([0.4, -0.3, -0.4, 0.3])  # [scaled units/s]: the shoulders raise the arms, the elbows straighten
    plant = BulletPlant(talos, dance.scale.names, 0.1)
    try:
        x0 = plant.reset(np.array([0.2, 0.5, 0.8, 0.5]))  # the arms 35° out from the body
        for _ in range(4):
            x = plant.step(u)
        assert np.allclose(x - x0, 4 * 0.1 * u, rtol=0.1, atol=0.01), x - x0
        # straight arms held out sideways: gravity wants 27 N·m of arm_*_2_joint, its URDF effort limit is 22.3,
        # so the shoulders sag instead of rising (talos cannot lift its straight arms through the horizontal)
        x0 = plant.reset(np.array([0.5, 0.5, 0.5, 0.5]))
        for _ in range(4):
            x = plant.step(u)
        assert abs(x[2] - x0[2]) < 0.5 * 0.16 and abs(x[0] - x0[0]) < 0.6 * 0.16, x - x0
        params = MpmaParams(max_epochs=2)
        rng = np.random.default_rng(0)
        training = train(Mpma(params, 4, 4, rng), plant, dance, rng)
        assert training.epochs == 2 and np.isfinite(training.pe).all()
        assert training.pe[-1] / (dance.n_steps * 4) < 0.15  # the feedback controller alone: within 0.15 of the range
    finally:
        plant.close()


# -- the responsibilities as a recogniser ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def switching_run(hoap: kr.Robot) -> tuple[Mpma, Dance]:
    """Condition 2, seed 5, 150 epochs: a run where the modules switch (module 1 holds Y, M and A, module 3 the C)."""
    dance = ymca(hoap)
    rng = np.random.default_rng(5)
    mpma = Mpma(MpmaParams(max_epochs=150), 4, 4, rng)
    train(mpma, KinematicPlant(4, 0.1), dance, rng, condition="context")
    return mpma, dance


def test_each_letter_is_recognised_by_the_module_that_controlled_it(
    hoap: kr.Robot, switching_run: tuple[Mpma, Dance]
) -> None:
    from kinretarget.learner import BehaviourLearner
    from kinretarget.mpma import MpmaRecognizer, letter_owners

    mpma, dance = switching_run
    owners = letter_owners(mpma, dance)
    assert len(set(owners)) >= 2, owners  # the modules switched in this run
    recogniser = MpmaRecognizer.from_training(hoap, mpma, dance)
    assert isinstance(recogniser, BehaviourLearner) and recogniser.names == ("Y", "M", "C", "A")
    assert recogniser.owners == owners
    for k, (a, b) in enumerate(itertools.pairwise(SWITCHES)):
        frames = recogniser.frames_of(dance.states[a : b + 1])
        verdict = recogniser.recognize(frames)
        assert verdict.module == owners[k], (k, verdict.modules)
        assert verdict.modules[owners[k]] > 0.9 and not verdict.novel
        assert verdict.confidences[k] == pytest.approx(verdict.modules[owners[k]])
        recogniser.reset()
        for f in frames:  # online, frame by frame: the same verdict at the end
            recogniser.update(f)
        assert np.allclose(recogniser.result().modules, verdict.modules, atol=1e-12)
    recogniser.reset()
    with pytest.raises(InvalidInputError, match="frames"):
        recogniser.result()


def test_a_movement_unlike_the_dance_is_novel(hoap: kr.Robot, switching_run: tuple[Mpma, Dance]) -> None:
    from kinretarget.mpma import MpmaRecognizer

    mpma, dance = switching_run
    recogniser = MpmaRecognizer.from_training(hoap, mpma, dance)
    t = np.arange(60) * 0.1
    fast = 0.5 + 0.45 * np.sin(2 * np.pi * 1.5 * t)[:, None] * np.array([1.0, -1.0, -1.0, 1.0])  # 1.5 Hz, all joints
    verdict = recogniser.recognize(recogniser.frames_of(fast))
    assert verdict.novel and verdict.recognised is None and verdict.error > verdict.threshold


def test_the_recogniser_fits_labelled_performances(hoap: kr.Robot) -> None:
    from kinretarget.mpma import MpmaRecognizer

    dance = ymca(hoap)
    recogniser = MpmaRecognizer(hoap, params=MpmaParams(max_epochs=20, pretrain_epochs=50), seed=1)
    bounds = [*SWITCHES]
    segments = [recogniser.frames_of(dance.states[a : b + 1]) for a, b in itertools.pairwise(bounds)]
    again = segments[0] + 0.01  # a second, slightly different Y: a behaviour with two demonstrations
    assert recogniser.fit([segments[0], segments[1], again], ["Y", "M", "Y"]) == ("Y", "M")
    assert recogniser.mpma is not None and recogniser.dance is not None
    assert recogniser.dance.context.shape[1] == 2 and recogniser.recognize(segments[0]).names == ("Y", "M")
    y_steps = int(recogniser.dance.context[:, 0].sum())
    assert y_steps == 48 + (5 + 48)  # both Ys first (the second after a blend of 5 steps), then the M
    recogniser.reset()
    for f in segments[2]:  # the C, seen online, then learnt: the architecture is trained again on all three
        recogniser.update(f)
    recogniser.learn("C", force=True)
    assert recogniser.names == ("Y", "M", "C") and recogniser.dance.context.shape[1] == 3
    assert len(recogniser.owners) == 3 and np.isfinite(recogniser.threshold)
    with pytest.raises(InvalidInputError, match="labelled"):
        recogniser.fit(segments, None)
    with pytest.raises(InvalidInputError, match="finite frames"):
        recogniser.recognize(segments[0][:, :3])
    with pytest.raises(InvalidInputError, match="whole multiple"):
        MpmaRecognizer(hoap, frame_rate=25.0)
