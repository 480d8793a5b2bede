"""The Retargeter end to end on real motion capture: valid poses, mapped targets reached, reports that add up."""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED

import kinretarget as kr
from kinretarget.collision import SelfCollision
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.ik.refine import swivel_angles
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter
from kinretarget.status import PoseStatus
from kinretarget.trajectory import Demonstration, JointTrajectory

BANDAI = SHARED / "data" / "mocap" / "bandai"


@cache
def _clip() -> Demonstration:
    # frame 0 of the CMU clip is a T-pose (the reader drops it); 12 s at 30 fps keeps the suite quick and
    # visits all its gestures
    return read_demonstration(bundled_clip()).slice(0, 1440, 4)


@cache
def _retargeter(name: str, mapping: str = "nusm", snap: bool = False) -> Retargeter:
    return Retargeter(kr.load_robot(name), mapping=mapping, snap=snap)


@cache
def _exact(name: str) -> SelfCollision:
    return SelfCollision.exact(kr.load_robot(name))


@pytest.mark.parametrize("name", ["hoap", "talos"])
def test_every_pose_is_valid_and_reaches_its_mapped_target(name: str) -> None:
    rt = _retargeter(name)
    robot = rt.imitator
    traj, report = rt.retarget(_clip())
    Q = traj.configurations(robot)
    exact = _exact(name)
    for q in Q:
        for arm in robot.arms.values():
            qa = q[arm.q_index]
            assert np.all((qa >= arm.lower - 1e-7) & (qa <= arm.upper + 1e-7))
        assert not exact.in_collision(q), exact.colliding_pairs(q)
    for side in report.arms:
        reached = report.status[side] & (PoseStatus.HELD | PoseStatus.CLAMPED) == 0
        # where the arm neither held nor was clamped, the wrist is exactly on the mapped target
        err = np.linalg.norm(report.p_robot[side] - report.p_target[side], axis=1)
        assert np.all(err[reached] < 1e-6), err[reached].max()
        assert reached.mean() > 0.95
    # NUSM keeps the motion inside the robot's reachable space (issue 4: at least 99 %)
    assert report.share("inside") >= 0.99
    assert report.share("held") < 0.05


def test_trajectory_and_report_add_up(tmp_path: Path) -> None:
    rt = _retargeter("hoap")
    demo = _clip()
    traj, report = rt.retarget(demo)
    np.testing.assert_array_equal(traj.time, demo.time)
    assert traj.robot == "hoap" and traj.arms == report.arms == ("left", "right")
    assert traj.positions.shape == (demo.n_frames, len(traj.joint_names))
    np.testing.assert_array_equal(traj.status, np.stack([report.status["left"], report.status["right"]], axis=1))
    assert report.max_joint_speed == pytest.approx(float(np.abs(traj.velocities()).max()))
    assert report.frames_per_second > 0
    summary = json.loads(report.to_json())
    assert summary["frames"] == demo.n_frames
    assert summary["share_inside"] == pytest.approx(report.share("inside"))
    assert len(summary["per_frame"]["left"]["imitator_cell"]) == demo.n_frames
    # every imitator cell is a reachable cell of the imitator's grid
    for side in report.arms:
        _, imit = rt.grids(side)
        assert imit.is_reachable(report.imitator_cells[side]).all()
    # files: the trajectory round-trips, the report is written whole
    out = traj.save(tmp_path / "clip.npz")
    back = JointTrajectory.load(out)
    np.testing.assert_array_equal(back.positions, traj.positions)
    report.save_json(tmp_path / "report.json")
    assert json.loads((tmp_path / "report.json").read_text())["robot"] == "hoap"


def test_the_robot_elbow_follows_the_demonstrator_elbow() -> None:
    rt = _retargeter("hoap")
    demo = _clip()
    traj, report = rt.retarget(demo)
    _, wanted = rt.demonstrator_paths(demo)
    robot = rt.imitator
    Q = traj.configurations(robot)
    for side in report.arms:
        arm = robot.arms[side]
        wrist, elbow = arm.forward_fast(Q[:, arm.q_index])
        got = swivel_angles(np.broadcast_to(arm.shoulder, wrist.shape), elbow, wrist)
        ok = report.status[side] == 0
        diff = np.abs((got - wanted[side] + np.pi) % (2 * np.pi) - np.pi)
        # where nothing had to be changed the robot's swivel is the demonstrator's, up to the speed cap
        assert np.median(diff[ok]) < 1e-6
        assert ok.mean() > 0.6


def test_nusm_keeps_more_inside_than_usm_on_icub() -> None:
    """iCub cannot reach behind its frontal plane: USM loses frames there, NUSM does not."""
    demo = _clip()
    usm = _retargeter("icub", "usm")._maps["left"].map(_retargeter("icub", "usm").demonstrator_paths(demo)[0]["left"])
    nusm = _retargeter("icub", "nusm")._maps["left"].map(_retargeter("icub").demonstrator_paths(demo)[0]["left"])
    assert nusm.inside_share >= 0.99
    assert usm.inside_share < nusm.inside_share - 0.05


def test_snapped_targets_are_cell_centres() -> None:
    rt = _retargeter("hoap", snap=True)
    _, report = rt.retarget(_clip().slice(0, 60))
    for side in report.arms:
        _, imit = rt.grids(side)
        np.testing.assert_allclose(report.p_target[side], imit.centre_of(report.imitator_cells[side]), atol=1e-12)


def test_fitting_to_the_demonstrator_model_keeps_it_inside_its_own_grid() -> None:
    rt = Retargeter(kr.load_robot("hoap"), fit_demonstrator=True)
    demo = _clip().slice(0, 120)
    _, report = rt.retarget(demo)
    for side in report.arms:
        demo_grid, _ = rt.grids(side)
        # fitted wrists are poses of the human model: all inside (or on the edge of) its reachable cells
        cells = demo_grid.cell_of(report.p_demonstrator[side])
        assert demo_grid.is_reachable(cells).mean() > 0.98


@pytest.mark.skipif(not BANDAI.is_dir(), reason="../shared/data (the Bandai gestures) is not beside this checkout")
def test_bandai_gestures_on_talos() -> None:
    rt = _retargeter("talos")
    exact = _exact("talos")
    for f in ["dataset-1/dataset-1_bow_normal_001.bvh", "dataset-2/dataset-2_wave-left-hand_normal_001.bvh"]:
        traj, report = rt.retarget(read_demonstration(BANDAI / f).slice(0, None, 2))
        assert report.share("inside") >= 0.99
        for q in traj.configurations(rt.imitator):
            assert not exact.in_collision(q)


def test_bad_input() -> None:
    robot = kr.load_robot("hoap")
    with pytest.raises(UnknownNameError, match="usm"):
        Retargeter(robot, mapping="affine")
    with pytest.raises(InvalidInputError, match="max_swivel_speed"):
        Retargeter(robot, max_swivel_speed=0.0)
    rt = _retargeter("hoap")
    with pytest.raises(UnknownNameError, match="'left'"):
        rt.grids("middle")
    _, report = rt.retarget(_clip().slice(0, 10))
    with pytest.raises(UnknownNameError, match="inside"):
        report.share("bogus")
