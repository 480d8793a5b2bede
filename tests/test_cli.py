"""The kinretarget command: its tables, its IK and its error messages."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import kinretarget as kr
from kinretarget.cli import main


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


def test_errors_are_clear_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ik", "tallos", "left", "0", "0", "0"]) == 2
    err = capsys.readouterr().err
    assert "unknown robot 'tallos'" in err and "'talos'" in err
    assert main(["ik", "talos", "middle", "0", "0", "0"]) == 2
    assert "valid arms: 'left', 'right'" in capsys.readouterr().err
    assert main(["ik", "talos", "left", "nan", "0", "0"]) == 2
    assert "NaN" in capsys.readouterr().err


def test_demo_runs_as_a_command() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "kinretarget.cli", "demo"], capture_output=True, text=True, timeout=300, check=False
    )
    assert result.returncode == 0, result.stderr
    assert "talos left arm" in result.stdout and "hoap right arm" in result.stdout
    assert "max FK error" in result.stdout
