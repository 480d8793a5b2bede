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
from kinretarget.actions.push import PushRecord, calibrate, direction_error, run_push
from kinretarget.actions.scene import (
    PLACEMENTS,
    ROBOT_PLACEMENTS,
    PushSetup,
    learner_params,
    plan_push,
    push_setup,
    push_simulation,
)
from kinretarget.actions.synthetic import push_set
from kinretarget.cli import main
from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.poses import PoseSelector
from kinretarget.sim.world import Simulation
from kinretarget.status import PoseStatus


@cache
def _hoap() -> tuple[kr.Robot, PushSetup, PoseSelector]:
    robot = kr.load_robot("hoap")
    return robot, push_setup(robot), PoseSelector(robot)


@cache
def _sim() -> Simulation:
    return push_simulation(_hoap()[0])  # one simulation for the module's pushes, as a scene has


@cache
def _pushed(direction: str, share: float) -> PushRecord:
    robot, setup, selector = _hoap()
    return run_push(setup, robot, direction, share * setup.reach, selector, _sim())


def test_a_push_in_a_shared_simulation_is_a_push_in_its_own() -> None:
    robot, setup, selector = _hoap()
    _pushed("left", 0.2)  # the shared simulation has pushed before
    shared = _pushed("forward", 0.1)
    own = run_push(setup, robot, "forward", 0.1 * setup.reach, selector)
    # the same physics to a few hundredths of a millimetre (a removed body leaves its ids used: contacts are
    # solved in another order; measured 12 micrometres on a 10 cm push)
    np.testing.assert_allclose(shared.p_world_box, own.p_world_box, atol=5e-5)
    np.testing.assert_allclose(shared.p_world_hand, own.p_world_hand, atol=5e-5)
    with Simulation(robot, base="fixed") as sim, pytest.raises(InvalidInputError, match="self-collision on"):
        run_push(setup, robot, "forward", 0.1 * setup.reach, selector, sim)


def test_the_scene_is_sized_to_the_arm_and_every_planned_frame_is_valid() -> None:
    robot, setup, selector = _hoap()
    assert setup.directions == ("forward", "back", "left", "right")
    assert setup.box_half == pytest.approx(0.125 * robot.arms["right"].reach[1])
    assert setup.max_distance == pytest.approx(0.25 * setup.reach)
    for direction in setup.directions:
        trajectory = plan_push(setup, robot, direction, setup.max_distance, selector)
        bad = PoseStatus.HELD | PoseStatus.CLAMPED
        assert not np.any(trajectory.status & int(bad)), direction  # valid poses all along
        assert trajectory.steps(robot).ratio.max() <= 1.0 + 1e-9  # retimed into the velocity limits


PUSHES = (("forward", 0.2), ("back", 0.2), ("left", 0.2), ("right", 0.25))  # [share of the reach]


@pytest.mark.parametrize(("direction", "share"), PUSHES)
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


def test_the_left_arm_pushes_in_the_mirror_image_of_the_right_arms_scene() -> None:
    robot, right, selector = _hoap()
    left = push_setup(robot, "left", selector)
    for direction, outward in (("left", "right"), ("back", "back")):
        mirrored = left.p_world_box[direction] - np.asarray(robot.arms["left"].shoulder)
        expected = (right.p_world_box[outward] - np.asarray(robot.arms["right"].shoulder)) * [1.0, -1.0, 1.0]
        np.testing.assert_allclose(mirrored, expected, atol=1e-12)
        record = run_push(left, robot, direction, 0.2 * left.reach, selector, _sim())
        along = float(record.moved @ left.direction(direction))
        assert record.feasible and abs(along / (0.2 * left.reach) - 1.0) < 0.25, (direction, along)
        assert direction_error(record, left) < math.radians(10.0)


@pytest.mark.parametrize("name", ["hoap", "talos"])
def test_a_calibrated_push_moves_the_box_as_far_as_asked(name: str) -> None:
    # the direction each robot's geometry leaves farthest off: hoap's back (-9 %), talos' right (-17 %)
    direction = {"hoap": "back", "talos": "right"}[name]
    robot = _hoap()[0] if name == "hoap" else kr.load_robot(name)
    selector = _hoap()[2] if name == "hoap" else PoseSelector(robot)
    placement = ROBOT_PLACEMENTS.get(name, PLACEMENTS)[direction]
    setup = push_setup(robot, "right", selector, {direction: placement})
    with push_simulation(robot) as sim:
        calibrated = calibrate(setup, robot, selector, sim)
        u, v = calibrated.calibration[direction]
        assert abs(u) < 0.25 * setup.max_distance and 0.7 < v < 1.3  # a correction, not a new push [m, -]
        wanted = 0.7 * setup.max_distance  # between the two calibration pushes (0.4 and 1.0)
        record = run_push(calibrated, robot, direction, wanted, selector, sim)
    along = float(record.moved @ setup.direction(direction))
    assert record.feasible and abs(along / wanted - 1.0) < 0.05, along / wanted
    assert direction_error(record, setup) < math.radians(10.0)


def test_pushes_in_the_scene_are_learnt_as_one_class_per_direction(tmp_path: Path) -> None:
    learner = ActionLearner(learner_params(_hoap()[1]))
    labels = {}
    for direction, share in PUSHES:
        record = _pushed(direction, share)
        labels[direction] = learner.present(ObjectDemo(record.p_world_box, record.time)).label
    assert len(set(labels.values())) == 4  # four directions, four classes
    for png in (plot_covered_paths(learner, tmp_path / "fig2.png"), plot_primitive_graph(learner, tmp_path / "f3.png")):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(InvalidInputError, match="learnt no demonstration"):
        plot_covered_paths(ActionLearner(), tmp_path / "empty.png")


def test_bad_pushes_are_refused_with_the_valid_values() -> None:
    robot, setup, selector = _hoap()
    with pytest.raises(UnknownNameError, match="'back', 'forward', 'left', 'right'"):
        plan_push(setup, robot, "up", 0.02, selector)
    with pytest.raises(UnknownNameError, match="push direction"):
        push_setup(robot, placements={"up": PLACEMENTS["forward"]})
    with pytest.raises(InvalidInputError, match=r"push distance must be in \(0, 0\.05"):
        plan_push(setup, robot, "forward", setup.max_distance * 2, selector)
    with pytest.raises(InvalidInputError, match="push distance"):
        plan_push(setup, robot, "forward", -0.01, selector)


def test_the_actions_command_pushes_learns_and_makes_the_requested_push(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["actions", "demo", "--robot", "hoap", "--push", "forward:0.03", "--no-calibrate", "--out", str(tmp_path)]
    assert main(args) == 0  # (the calibration has its own test)
    report = json.loads((tmp_path / "hoap_actions.json").read_text())
    assert len(report["classes"]) == 4 and len(report["pushes"]) == 16
    assert abs(report["request"]["moved"] - 0.03) < 0.25 * 0.03 and report["request"]["direction_error_deg"] < 10
    assert report["calibration"] == {d: [0.0, 1.0] for d in ("forward", "back", "left", "right")}  # not calibrated
    # from the neutral posture, but for the back pushes whose table reaches under hoap's hanging arm (> 0.19 R)
    assert report["start"] == "neutral" and report["from_ready_pose"] == ["back 40.0 mm", "back 50.0 mm"]
    assert (tmp_path / "hoap_actions_paths.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "hoap_actions_request_joints.png").read_bytes()[:4] == b"\x89PNG"  # the request's joints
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


def _push_c3d(path: Path, demo: ObjectDemo, gap: slice | None = None) -> Path:
    """A Vicon-like capture of ``demo`` (rate 100 Hz): four markers on the box's top corners (5 cm apart),
    one on the hand, in millimetres; ``gap``: frames where the first box marker was not seen."""
    import ezc3d

    corners = 0.025 * np.array([[1, 1, 1], [1, -1, 1], [-1, -1, 1], [-1, 1, 1]], dtype=float)
    assert demo.hand is not None
    points_m = np.stack([demo.positions + c for c in corners] + [demo.hand], axis=1)  # (F, 5, 3) [m]
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = ("BOX1", "BOX2", "BOX3", "BOX4", "RFIN")
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    points = np.ones((4, 5, points_m.shape[0]))
    points[:3] = np.transpose(1000.0 * points_m, (2, 1, 0))
    c3d["data"]["points"] = points
    residuals = np.zeros((1, 5, points_m.shape[0]))
    if gap is not None:
        residuals[0, 0, gap] = -1.0
    c3d["data"]["meta_points"] = {"residuals": residuals, "camera_masks": np.zeros((7, 5, points_m.shape[0]), bool)}
    c3d.write(str(path))
    return path


def test_a_c3d_capture_of_markers_on_the_box_is_learnt_like_its_trajectory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from kinretarget.actions.files import C3dObjectMarkers

    rng = np.random.default_rng(4)
    pushes = push_set(rng, [0.1, 0.3], directions=("forward", "right"), noise=0.001)
    markers = C3dObjectMarkers(("BOX1", "BOX2", "BOX3", "BOX4"), ("RFIN",))
    paths = []
    for k, push in enumerate(pushes):
        demo = ObjectDemo.at_rate(push.demo.positions, 100.0, push.demo.hand)
        path = _push_c3d(tmp_path / f"push{k}.c3d", demo)
        again = read_object_demo(path, markers)
        top = np.array([0.0, 0.0, 0.025])  # the markers' mean: the top face's centre [m]
        np.testing.assert_allclose(again.positions, demo.positions + top, atol=1e-6)  # float32 [mm]
        assert again.hand is not None and demo.hand is not None
        np.testing.assert_allclose(again.hand, demo.hand, atol=1e-6)
        np.testing.assert_allclose(again.times, demo.times, atol=1e-9)
        paths.append(str(path))
    args = ["actions", "learn", *paths, "--object-markers", "BOX1", "BOX2", "BOX3", "BOX4", "--out", str(tmp_path)]
    assert main(args) == 0
    assert "4 demonstrations -> 2 classes" in capsys.readouterr().out
    # the marker that was not seen for 20 frames: refused by name, or filled on request
    holey = _push_c3d(tmp_path / "gap.c3d", ObjectDemo.at_rate(pushes[0].demo.positions, 100.0, pushes[0].demo.hand),
                      gap=slice(60, 80))  # fmt: skip
    with pytest.raises(MotionFileError, match=r"BOX1: 20 frames \(first 60\)"):
        read_object_demo(holey, markers)
    filled = read_object_demo(holey, C3dObjectMarkers(markers.object, fill_gaps=True))
    whole = read_object_demo(paths[0], markers).positions
    seen = np.r_[0:60, 80 : whole.shape[0]]
    np.testing.assert_allclose(filled.positions[seen], whole[seen], atol=1e-6)
    np.testing.assert_allclose(filled.positions[60:80], whole[60:80], atol=5e-3)  # a straight line over 0.2 s [m]
    assert np.abs(filled.positions[60:80] - whole[60:80]).max() > 1e-5  # ... where the box was moving
    with pytest.raises(MotionFileError, match="no marker BOX9; its markers: BOX1, BOX2, BOX3, BOX4, RFIN"):
        read_object_demo(holey, C3dObjectMarkers(("BOX9",)))
    with pytest.raises(InvalidInputError, match="marker labels"):
        read_object_demo(holey)
    with pytest.raises(InvalidInputError, match="tuple of marker labels"):
        C3dObjectMarkers("BOX1")  # type: ignore[arg-type]
