"""The kinretarget command: its tables, its IK and its error messages."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import kinretarget as kr
from kinretarget.cli import main
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.trajectory import JointTrajectory


def test_robots_table_lists_every_arm(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    for name in kr.list_robots():
        assert sum(line.startswith(f"{name} ") for line in lines) == 2
    # the numbers printed are the arm's own
    talos = kr.load_robot("talos").arms["left"]
    assert f"{talos.upper_arm_length:.3f}" in out and "136.6 mm" in out
    assert out.count("spherical") == 2 * 6  # six spherical robots, two arms each


def test_ik_command_solves_a_target(capsys: pytest.CaptureFixture[str]) -> None:
    arm = kr.load_robot("icub").arms["left"]
    target, _ = arm.forward(0.5 * (arm.lower + arm.upper))  # a pose inside the limits
    assert main(["ik", "icub", "left", *map(repr, target.tolist())]) == 0
    out = capsys.readouterr().out
    q = np.array([float(v) for v in out.split("[", 1)[1].split("]", 1)[0].split()])
    wrist, _ = arm.forward(q)
    np.testing.assert_allclose(wrist, target, atol=1e-5)  # printed with 6 decimals
    assert "status: " in out and "CLAMPED" not in out
    assert f"shoulder centre = {np.array2string(arm.shoulder, precision=4)} m" in out


def test_errors_are_clear_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ik", "tallos", "left", "0", "0", "0"]) == 2
    err = capsys.readouterr().err
    assert "unknown robot 'tallos'" in err and "'talos'" in err
    assert main(["ik", "talos", "middle", "0", "0", "0"]) == 2
    assert "valid arms: 'left', 'right'" in capsys.readouterr().err
    assert main(["ik", "talos", "left", "nan", "0", "0"]) == 2
    assert "NaN" in capsys.readouterr().err


def test_demo_runs_as_a_command(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "kinretarget.cli", "demo", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=1800,  # a guard against a hang, not a speed goal
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert "retargeted onto hoap with NUSM" in result.stdout and "execution on 'hoap'" in result.stdout
    for suffix in (".npz", ".csv", "_report.json", "_hands.png", "_execution.json", "_execution.png"):
        assert (tmp_path / f"cmu_13_26_hoap{suffix}").stat().st_size > 0
    report = json.loads((tmp_path / "cmu_13_26_hoap_report.json").read_text())
    assert report["frames"] == 3028 and report["share_inside"] >= 0.99
    execution = json.loads((tmp_path / "cmu_13_26_hoap_execution.json").read_text())
    assert execution["feasible"] is True
    from kinretarget.outputs import verify_output_set

    # each command's files are one complete set (a manifest written last), nothing staged is left
    assert verify_output_set(tmp_path, "cmu_13_26_hoap") == []
    assert verify_output_set(tmp_path, "cmu_13_26_hoap_execution") == []
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_retarget_and_simulate_commands(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # a short clip of the bundled demonstration, written as arrays: the command reads any supported file
    demo = read_demonstration(bundled_clip()).slice(0, 120, 2)  # the reader drops the T-pose frame 0
    clip = demo.save(tmp_path / "clip.npz")
    assert main(["retarget", str(clip), "--robot", "talos", "--mapping", "usm", "--out", str(tmp_path), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "retargeted onto talos with USM" in out
    traj = JointTrajectory.load(tmp_path / "clip_talos.npz")
    assert traj.robot == "talos" and traj.n_frames == 60
    assert main(["simulate", str(tmp_path / "clip_talos.npz"), "--out", str(tmp_path), "--slow"]) == 0
    out = capsys.readouterr().out
    assert "execution on 'talos'" in out
    assert json.loads((tmp_path / "clip_talos_execution.json").read_text())["robot"] == "talos"
    # a trajectory for another robot fails with one clear line
    assert main(["simulate", str(tmp_path / "clip_talos.npz"), "--robot", "hoap", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("kinretarget: error:") and "talos" in err and err.count("\n") == 1
    assert main(["retarget", str(tmp_path / "missing.bvh"), "--out", str(tmp_path)]) == 2
    assert "missing.bvh" in capsys.readouterr().err


def test_simulate_refuses_a_massless_link_and_repairs_it_when_asked(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The human model's shoulders are three joints on links without <inertial>: PyBullet would make each a
    1 kg body, so the command refuses it and names the option; with it, the trajectory is executed."""
    demo = read_demonstration(bundled_clip()).slice(0, 60, 2)
    clip = demo.save(tmp_path / "clip.npz")
    assert main(["retarget", str(clip), "--robot", "human", "--out", str(tmp_path), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["simulate", str(tmp_path / "clip_human.npz"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "left_upperarm_virtual (no <inertial>)" in err and "--repair-inertia" in err and err.count("\n") == 1
    assert main(["simulate", str(tmp_path / "clip_human.npz"), "--out", str(tmp_path), "--repair-inertia"]) == 0
    assert json.loads((tmp_path / "clip_human_execution.json").read_text())["feasible"] is True


def test_an_internal_fault_is_one_clear_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Not only our own errors: a fault of ours in a command ends in one line and exit code 3, the
    traceback only with --debug."""
    from kinretarget import cli

    def broken(args: object) -> int:
        raise ZeroDivisionError("a fault")

    monkeypatch.setattr(cli.motion, "_cmd_robots", broken)
    assert cli.main(["robots"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "internal error (ZeroDivisionError: a fault)" in err[0] and "--debug" in err[0]
    with pytest.raises(ZeroDivisionError):
        cli.main(["--debug", "robots"])


def test_an_unknown_arm_names_the_arms(robots: dict) -> None:
    from kinretarget.errors import UnknownNameError

    with pytest.raises(UnknownNameError, match="unknown arm 'middle'; valid arms: 'left', 'right'"):
        robots["hoap"].arms["middle"]
    with pytest.raises(KeyError):  # still a KeyError for code that catches one
        robots["hoap"].arms["middle"]


def test_a_robot_of_the_users_is_given_by_its_spec_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`--robot my_robot.toml`: the spec (URDF, arms) of a robot the project does not ship; here hoap's own
    spec copied elsewhere, so that the result must be the bundled hoap's."""
    root = Path(__file__).resolve().parents[1] / "robots"
    text = (root / "hoap.toml").read_text().replace('urdf = "hoap.urdf"', f'urdf = "{root / "hoap.urdf"}"')
    spec = tmp_path / "specs" / "my_hoap.toml"
    spec.parent.mkdir()
    spec.write_text(text)
    assert main(["robots", str(spec)]) == 0
    assert "left_shoulder_pitch" in capsys.readouterr().out
    arm = kr.load_robot("hoap").arms["left"]
    target, _ = arm.forward(0.5 * (arm.lower + arm.upper))
    assert main(["ik", str(spec), "left", *map(repr, target.tolist())]) == 0
    assert "status: OK" in capsys.readouterr().out
    demo = read_demonstration(bundled_clip()).slice(0, 120, 2)
    clip = demo.save(tmp_path / "clip.npz")
    for robot, out in ((str(spec), tmp_path / "user"), ("hoap", tmp_path / "bundled")):
        assert main(["retarget", str(clip), "--robot", robot, "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    mine, bundled = (JointTrajectory.load(tmp_path / d / "clip_hoap.npz") for d in ("user", "bundled"))
    np.testing.assert_array_equal(mine.positions, bundled.positions)
    # a URDF alone is refused with what to write instead
    assert main(["ik", str(root / "hoap.urdf"), "left", "0", "0", "0"]) == 2
    assert "spec file" in capsys.readouterr().err
