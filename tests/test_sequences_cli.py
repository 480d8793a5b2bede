"""``kinretarget sequences``: aerobic sequences on hoap written as joint trajectories, learnt, recognised."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import kinretarget as kr
from kinretarget.cli import main
from kinretarget.cli.sequences import frames_at
from kinretarget.errors import InvalidInputError
from kinretarget.robots import load_robot
from kinretarget.sequences import AEROBIC_SEQUENCES, MovementSequences, perform, performance_trajectory
from kinretarget.trajectory import JointTrajectory


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[Path]]:
    """Two sequences, three noisy performances each, as .npz joint trajectories of hoap at 100 Hz."""
    robot = load_robot("hoap")
    rng = np.random.default_rng(7)
    folder = tmp_path_factory.mktemp("aerobic")
    out: dict[str, list[Path]] = {}
    for seq in AEROBIC_SEQUENCES[:2]:
        out[seq.name] = []
        for k in range(3):
            frames = perform(robot, seq, noise=np.radians(1.0), rng=rng)
            out[seq.name].append(performance_trajectory(robot, frames).save(folder / f"{seq.name}-{k}.npz"))
    return out


def _lines(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return capsys.readouterr().out.splitlines()


def test_learn_then_recognise_from_files(
    files: dict[str, list[Path]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = tmp_path / "m.npz"
    names = sorted(files)
    assert len(names) == 2
    for name in names:
        assert main(["sequences", "learn", *map(str, files[name][:2]), "--model", str(model), "--name", name]) == 0
    out = _lines(capsys)
    assert out[-1].startswith(f"wrote {model}") and "2 behaviours of hoap" in out[-1], out
    assert MovementSequences.load(model).names == tuple(names)
    for name in names:  # the third performance of each, not learnt, is recognised as its sequence
        assert main(["sequences", "recognize", str(files[name][2]), "--model", str(model), "--online"]) == 0
        out = _lines(capsys)
        assert out[-1].startswith(f"{name}-2.npz: recognised as {name!r}"), out
        quarters = [line for line in out if "% of" in line]
        assert len(quarters) == 4 and quarters[-1].strip().startswith("100% of"), quarters


def test_a_learnt_behaviour_is_played_back_written_and_executed(
    files: dict[str, list[Path]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model, out = tmp_path / "m.npz", tmp_path / "played"
    name = sorted(files)[0]
    assert main(["sequences", "learn", *map(str, files[name]), "--model", str(model), "--name", name]) == 0
    capsys.readouterr()
    assert main(["sequences", "play", name, "--model", str(model), "--out", str(out), "--simulate"]) == 0
    text = capsys.readouterr().out
    assert f"{name}: " in text and "movements" in text and ": feasible" in text, text
    played = JointTrajectory.load(out / f"{name}_played.npz")
    robot = kr.load_robot("hoap")
    assert played.robot == "hoap" and played.steps(robot).ratio.max() <= 1.0 + 1e-9  # executable: within limits
    assert (out / f"{name}_played.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / f"{name}_played_execution.json").is_file()
    assert main(["sequences", "play", "moonwalk", "--model", str(model), "--out", str(out)]) == 2
    assert "moonwalk" in capsys.readouterr().err


def test_a_retimed_trajectory_is_resampled_to_the_model_rate() -> None:
    # uneven steps (as retiming leaves them): the frames come back every 1/rate s, values interpolated
    time = np.array([0.0, 0.01, 0.03, 0.04, 0.07])
    traj = JointTrajectory(time, ["a", "b"], np.stack([time, 2 * time], axis=1), "r")
    frames = frames_at(traj, ("b", "a"), 100.0)
    np.testing.assert_allclose(frames[:, 1], [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07], atol=1e-12)
    np.testing.assert_allclose(frames[:, 0], 2 * frames[:, 1], atol=1e-12)
    with pytest.raises(InvalidInputError, match="no values for joints c"):
        frames_at(traj, ("a", "c"), 100.0)


def test_errors_are_one_line_and_write_nothing(
    files: dict[str, list[Path]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = tmp_path / "m.npz"
    some = str(files[sorted(files)[0]][0])
    assert main(["sequences", "recognize", some, "--model", str(tmp_path / "none.npz")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["sequences", "learn", some, str(tmp_path / "missing.npz"), "--model", str(model)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "missing.npz" in err, err
    assert not model.exists()  # one bad input: nothing learnt, nothing written
