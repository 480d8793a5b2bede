"""The push scene in PyBullet (issue 17 §1): the box moves where and as far as it was pushed."""

from __future__ import annotations

import json
import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest

import kinretarget as kr
from kinretarget.actions import ActionLearner, ObjectDemo
from kinretarget.actions.files import read_object_demo, write_object_demo
from kinretarget.actions.plots import plot_covered_paths, plot_primitive_graph
from kinretarget.actions.scene import (
    PushRecord,
    PushSetup,
    direction_error,
    learner_params,
    plan_push,
    push_setup,
    run_push,
)
from kinretarget.actions.synthetic import push_set
from kinretarget.cli import main
from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.poses import PoseSelector
from kinretarget.status import PoseStatus


@cache
def _hoap() -> tuple[kr.Robot, PushSetup, PoseSelector]:
    robot = kr.load_robot("hoap")
    return robot, push_setup(robot), PoseSelector(robot)


@cache
def _pushed(direction: str, share: float) -> PushRecord:
    robot, setup, selector = _hoap()
    return run_push(setup, robot, direction, share * setup.reach, selector)


def test_the_scene_is_sized_to_the_arm_and_every_planned_frame_is_valid() -> None:
    robot, setup, selector = _hoap()
    assert setup.directions == ("forward", "left", "right")
    assert setup.box_half == pytest.approx(0.125 * robot.arms["right"].reach[1])
    assert setup.max_distance == pytest.approx(0.25 * setup.reach)
    for direction in setup.directions:
        trajectory = plan_push(setup, robot, direction, setup.max_distance, selector)
        bad = PoseStatus.HELD | PoseStatus.CLAMPED
        assert not np.any(trajectory.status & int(bad)), direction  # valid poses all along
        assert trajectory.steps(robot).ratio.max() <= 1.0 + 1e-9  # retimed into the velocity limits


@pytest.mark.parametrize(("direction", "share"), [("forward", 0.2), ("left", 0.2), ("right", 0.25)])
def test_the_box_moves_the_way_and_about_as_far_as_it_was_pushed(direction: str, share: float) -> None:
    _, setup, _ = _hoap()
    record = _pushed(direction, share)
    wanted = share * setup.reach
    along = float(record.moved @ setup.direction(direction))
    assert abs(along - wanted) <= 0.25 * wanted, (along, wanted)  # [m] within a quarter of the request
    assert direction_error(record, setup) < math.radians(10.0)
    assert record.clearance > -0.006 and record.feasible  # at most grazing before the push; no self-collision
    n = record.time.size
    assert record.p_world_box.shape == record.v_world_box.shape == record.p_world_hand.shape == (n, 3)
    assert np.all(np.diff(record.time) > 0)
    rest = record.p_world_box[0]
    np.testing.assert_allclose(rest[:2], setup.p_world_box[direction][:2], atol=1e-3)  # resting where placed
    assert abs(record.p_world_box[:, 2] - rest[2]).max() < 0.2 * setup.box_half  # it slides, it does not jump
    assert float(np.linalg.norm(record.v_world_box[-1])) < 0.01  # at rest at the end [m/s]


def test_pushes_in_the_scene_are_learnt_as_one_class_per_direction(tmp_path: Path) -> None:
    learner = ActionLearner(learner_params(_hoap()[1]))
    labels = {}
    for direction, share in (("forward", 0.2), ("left", 0.2), ("right", 0.25)):
        record = _pushed(direction, share)
        labels[direction] = learner.present(ObjectDemo(record.p_world_box, record.time)).label
    assert len(set(labels.values())) == 3  # three directions, three classes
    for png in (plot_covered_paths(learner, tmp_path / "fig2.png"), plot_primitive_graph(learner, tmp_path / "f3.png")):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(InvalidInputError, match="learnt no demonstration"):
        plot_covered_paths(ActionLearner(), tmp_path / "empty.png")


def test_bad_pushes_are_refused_with_the_valid_values() -> None:
    robot, setup, selector = _hoap()
    with pytest.raises(UnknownNameError, match="forward"):
        plan_push(setup, robot, "back", 0.02, selector)
    with pytest.raises(InvalidInputError, match=r"push distance must be in \(0, 0\.05"):
        plan_push(setup, robot, "forward", setup.max_distance * 2, selector)
    with pytest.raises(InvalidInputError, match="push distance"):
        plan_push(setup, robot, "forward", -0.01, selector)


def test_the_actions_command_pushes_learns_and_makes_the_requested_push(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["actions", "demo", "--robot", "hoap", "--push", "forward:0.03", "--out", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "hoap_actions.json").read_text())
    assert len(report["classes"]) == 3 and len(report["pushes"]) == 12
    assert abs(report["request"]["moved"] - 0.03) < 0.25 * 0.03 and report["request"]["direction_error_deg"] < 10
    assert (tmp_path / "hoap_actions_paths.png").read_bytes()[:4] == b"\x89PNG"
    assert "asked: class" in capsys.readouterr().out
    assert main(["actions", "demo", "--push", "up:0.02", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "forward" in err and err.count("\n") == 1


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_recorded_pushes_round_trip_through_files_and_are_learnt_from_them(
    suffix: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rng = np.random.default_rng(3)
    pushes = push_set(rng, [0.1, 0.3], directions=("forward", "left"), noise=0.001)
    paths = []
    for k, push in enumerate(pushes):
        path = write_object_demo(tmp_path / f"push{k}{suffix}", push.demo)
        again = read_object_demo(path)
        np.testing.assert_allclose(again.positions, push.demo.positions, atol=1e-8)  # 9 digits in a CSV [m]
        np.testing.assert_allclose(again.times, push.demo.times, atol=1e-8)
        assert again.hand is not None and push.demo.hand is not None
        np.testing.assert_allclose(again.hand, push.demo.hand, atol=1e-8)
        paths.append(str(path))
    assert main(["actions", "learn", *paths, "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "4 demonstrations -> 2 classes" in out, out
    assert (tmp_path / "actions_graph.png").is_file()
    bad = tmp_path / f"bad{suffix}"
    if suffix == ".npz":
        np.savez(bad, positions=np.zeros((5, 3)))
    else:
        bad.write_text("t,x,y,z\n0,0,0,0\n")
    with pytest.raises(MotionFileError, match="object"):
        read_object_demo(bad)
    assert main(["actions", "learn", str(bad)]) == 2
