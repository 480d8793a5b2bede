"""The GMR-style mink whole-body baseline (``benchmarks/_mink_whole_body.py``) and the whole-body metrics
(``benchmarks/_whole_body_metrics.py``), on real robots and the first 200 frames of the bundled CMU clip."""

from __future__ import annotations

import importlib
import sys
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import qpsolvers

import kinretarget as kr
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.shapes import Shapes

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
N_FRAMES = 200


def _module(name: str) -> ModuleType:
    """A helper module of ``benchmarks/`` (they import each other by bare name, as the benchmarks do)."""
    if str(BENCHMARKS) not in sys.path:
        sys.path.insert(0, str(BENCHMARKS))
    return importlib.import_module(name)


def _whole_body_collision(robot: kr.Robot) -> Any:
    """The exact whole-body checker (meshes, no margin), wherever the package keeps its builder."""
    try:
        from kinretarget.body.limbs import whole_body_collision
    except ImportError:  # pragma: no cover - the module's earlier name
        from kinretarget.body.collision import whole_body_collision  # type: ignore[no-redef]
    return whole_body_collision(robot, Shapes.MESH, margin=0.0)


baseline = _module("_mink_whole_body")
metrics = _module("_whole_body_metrics")


@cache
def robot(name: str) -> kr.Robot:
    return kr.load_robot(name)


@cache
def checker(name: str) -> Any:
    return _whole_body_collision(robot(name))


@cache
def feet(name: str) -> tuple[Any, ...]:
    r = robot(name)
    return tuple(metrics.foot_geometry(r, r.spec.legs[side].foot_frame) for side in ("left", "right"))


@cache
def demo() -> kr.Demonstration:
    return read_demonstration(bundled_clip()).slice(0, N_FRAMES)


@cache
def ik_of(name: str) -> Any:
    """The baseline IK of a robot (built once; only :func:`solved` solves with it)."""
    return baseline.MinkWholeBody(robot(name))


@cache
def solved(name: str) -> tuple[Any, Any, np.ndarray]:
    """The baseline's targets, IK and solution on the clip's first frames."""
    targets = baseline.human_targets(demo(), robot(name))
    ik = ik_of(name)
    return targets, ik, ik.solve(targets)


def _standing(name: str, drop: float = 0.0) -> np.ndarray:
    """The neutral posture with the soles on the ground, lowered by ``drop`` [m]."""
    r = robot(name)
    q = r.q_neutral.copy()
    q[2] = -metrics.lowest_foot_points(r, q[None], feet(name)).min() - drop
    return q


def _set(name: str, q: np.ndarray, values: dict[str, float]) -> np.ndarray:
    r = robot(name)
    q = q.copy()
    for joint, value in values.items():
        q[r.model.joints[r.joint_id(joint)].idx_q] = value
    return q


# -- configurations: Pinocchio <-> MuJoCo ---------------------------------------------------------------


@pytest.mark.parametrize("name", ["g1", "romeo"])
def test_qpos_map_matches_pinocchio_kinematics(name: str) -> None:
    """A random configuration, base included, converted to MuJoCo puts every link where Pinocchio does."""
    r = robot(name)
    ik = ik_of(name)
    rng = np.random.default_rng(3)
    model = r.model
    q = pin.randomConfiguration(
        model, np.maximum(model.lowerPositionLimit, -2.0), np.minimum(model.upperPositionLimit, 2.0)
    )
    q[0:3] = rng.uniform(-1.0, 1.0, 3)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    mj_data = mujoco.MjData(ik.mj_model)
    mj_data.qpos[:] = ik.qmap.to_mujoco(q)
    mujoco.mj_kinematics(ik.mj_model, mj_data)
    links = [f for f in model.frames if f.type == pin.FrameType.BODY]
    assert len(links) > 20
    for frame in links:
        body = ik.mj_model.body(str(frame.name)).id
        M = data.oMf[model.getFrameId(frame.name)]
        np.testing.assert_allclose(mj_data.xpos[body], M.translation, atol=1e-9, err_msg=str(frame.name))
        np.testing.assert_allclose(mj_data.xmat[body].reshape(3, 3), M.rotation, atol=1e-9, err_msg=str(frame.name))
    back = ik.qmap.to_pinocchio(ik.qmap.to_mujoco(q))
    assert np.linalg.norm(pin.difference(model, q, back)) < 1e-9


def test_qpos_map_round_trip_with_a_turned_model() -> None:
    """The base conversion honours a model re-orientation (``T_world_model``), both ways, in batches."""
    r = robot("g1")
    ik = ik_of("g1")
    T = pin.SE3(pin.rpy.rpyToMatrix(np.pi / 2, 0.0, 0.3), np.array([0.1, -0.2, 0.3]))
    qmap = baseline.QposMap(r.model, ik.mj_model, T)
    Q = np.stack([pin.randomConfiguration(r.model, -np.ones(r.model.nq), np.ones(r.model.nq)) for _ in range(5)])
    qpos = qmap.to_mujoco(Q)
    for q, row in zip(Q, qpos, strict=True):
        M_pin = pin.XYZQUATToSE3(q[:7])
        M_mj = pin.SE3(pin.Quaternion(row[3], row[4], row[5], row[6]).toRotationMatrix(), row[:3])
        assert (T * M_pin).isApprox(M_mj, 1e-9)
    back = qmap.to_pinocchio(qpos)
    assert all(np.linalg.norm(pin.difference(r.model, a, b)) < 1e-9 for a, b in zip(Q, back, strict=True))


# -- the baseline ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["g1", "talos"])
def test_baseline_reaches_the_feet_and_pelvis_targets(name: str) -> None:
    """FK (Pinocchio) of the returned ``Q`` puts the pelvis and feet within a few cm of their targets,
    and reproduces what mink reached on the last frame exactly."""
    targets, ik, Q = solved(name)
    r = robot(name)
    assert Q.shape == (N_FRAMES, r.model.nq)
    np.testing.assert_allclose(np.linalg.norm(Q[:, 3:7], axis=1), 1.0, atol=1e-12)
    for role in ("pelvis", "left_foot", "right_foot"):
        target = targets.position_targets()[role]
        errors = metrics.position_errors(r, Q, target.frame, target.p_world_target, target.p_frame_point)
        assert errors.max() < 0.03, role
        assert errors.mean() < 0.005, role
    hands = [targets.position_targets()[f"{s}_hand"] for s in ("left", "right")]
    assert all(metrics.position_errors(r, Q, h.frame, h.p_world_target).mean() < 0.02 for h in hands)
    frames = ik.frames
    p_world = metrics.frame_points(
        r, Q[-1:], [frames[k].frame for k in frames], [frames[k].p_frame_point for k in frames]
    )
    mink_sites = np.array([ik.configuration.data.site_xpos[ik.site_ids[k]] for k in frames])
    np.testing.assert_allclose(p_world[0], mink_sites, atol=1e-9)
    assert ik.elapsed_s > 0.0 and ik.iterations.shape == (N_FRAMES,)
    assert ik.iterations[1:].max() <= ik.max_iters


def test_baseline_uses_an_installed_qp_solver() -> None:
    _, ik, _ = solved("g1")
    assert ik.solver in qpsolvers.available_solvers
    with pytest.raises(ValueError, match="not installed"):
        baseline.pick_solver("no-such-solver")


def test_human_targets_are_scaled_and_grounded() -> None:
    """The lowest ankle target is at the robot's sole height; orientations are rotations; arms are scaled."""
    targets, _, _ = solved("g1")
    r = robot("g1")
    assert 0.4 < targets.leg_scale < 1.0 and 0.4 < targets.arm_scale < 1.0  # G1 is smaller than the actor
    lowest = min(targets.p_world[f"{s}_foot"][:, 2].min() for s in ("left", "right"))
    full = baseline.human_targets(read_demonstration(bundled_clip()), r)
    lowest_full = min(full.p_world[f"{s}_foot"][:, 2].min() for s in ("left", "right"))
    assert lowest_full == pytest.approx(float(np.mean(metrics.sole_heights(r, feet("g1")))), abs=1e-12)
    assert lowest >= lowest_full - 1e-12
    for R in targets.R_world.values():
        np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-9)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
    assert targets.stance.shape == (N_FRAMES, 2) and targets.stance.any()
    with pytest.raises(ValueError, match="other robot frames"):
        ik_of("talos").solve(targets)


# -- the metrics ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["g1", "talos", "romeo"])
def test_penetration_is_zero_standing_and_the_drop_below(name: str) -> None:
    r = robot(name)
    assert metrics.ground_penetration(r, _standing(name)[None], feet(name))[0] == pytest.approx(0.0, abs=1e-12)
    low = metrics.ground_penetration(r, _standing(name, drop=0.02)[None], feet(name))
    assert low[0] == pytest.approx(0.02, abs=1e-9)
    assert np.all(metrics.sole_heights(r, feet(name)) > 0.0)


def test_skating_of_a_foot_sliding_one_cm_per_frame() -> None:
    """A robot gliding 1 cm per frame in stance skates 10 mm per stance frame; flags off, nothing counts."""
    r = robot("talos")
    Q = np.repeat(_standing("talos")[None], 6, axis=0)
    Q[:, 0] += 0.01 * np.arange(6)
    p_world_feet = metrics.frame_points(r, Q, [f.frame for f in feet("talos")])
    stance = np.ones((6, 2), dtype=bool)
    assert metrics.foot_skating(p_world_feet, stance) == pytest.approx(10.0, abs=1e-9)
    stance[:, 1] = False
    stance[3, 0] = False  # pairs (2, 3) and (3, 4) drop out
    assert metrics.foot_skating(p_world_feet, stance) == pytest.approx(10.0, abs=1e-9)
    assert metrics.foot_skating(p_world_feet, np.zeros((6, 2), dtype=bool)) == 0.0
    P = np.zeros((4, 1, 3))
    P[:, 0, 1] = [0.0, 0.003, 0.003, 0.007]
    P[:, 0, 2] = [0.0, 0.5, 0.0, 0.5]  # vertical motion is not skating
    assert metrics.foot_skating(P, np.ones((4, 1), dtype=bool)) == pytest.approx(7.0 / 3.0, abs=1e-9)


def test_floor_sliding_counts_only_a_foot_on_the_floor_outside_stance() -> None:
    """A robot gliding 1 cm per frame on the floor: every move of a foot not in stance counts 10 mm; stance
    moves, a lifted end or a bad shape do not."""
    r = robot("talos")
    Q = np.repeat(_standing("talos")[None], 6, axis=0)
    Q[:, 0] += 0.01 * np.arange(6)
    p_world_feet = metrics.frame_points(r, Q, [f.frame for f in feet("talos")])
    z_lowest = metrics.lowest_foot_points(r, Q, feet("talos"))
    stance = np.zeros((6, 2), dtype=bool)
    stance[:3, 0] = True  # the left foot's moves (0, 1), (1, 2) are stance; (2, 3) leaves it, so it counts
    np.testing.assert_allclose(metrics.floor_sliding(p_world_feet, z_lowest, stance), [30.0, 50.0], atol=1e-9)
    z_lowest[4, 1] = 0.01  # the right foot lifts at frame 4: moves (3, 4) and (4, 5) drop out
    np.testing.assert_allclose(metrics.floor_sliding(p_world_feet, z_lowest, stance), [30.0, 30.0], atol=1e-9)
    with pytest.raises(ValueError, match="shape"):
        metrics.floor_sliding(p_world_feet, z_lowest[:, :1], stance)


def test_stance_flags_from_height_and_speed() -> None:
    P = np.zeros((5, 1, 3))
    P[:, 0, 2] = [0.0, 0.0, 0.1, 0.0, 0.0]
    assert metrics.stance_flags(P, 0.1, height_tol=0.03).ravel().tolist() == [True, True, False, True, True]
    P[:, 0, 0] = np.arange(5.0)  # 10 m/s
    assert not metrics.stance_flags(P, 0.1).any()


def test_collision_shares() -> None:
    """0 at the neutral posture; 1 for crossed legs; a move through the other leg collides between free ends."""
    name = "talos"
    free = _standing(name)
    crossed = _set(name, free, {"leg_left_2_joint": -0.4})
    assert checker(name).colliding_pairs(crossed)
    assert metrics.collision_frame_share(checker(name), np.stack([free, free])) == 0.0
    assert metrics.collision_move_share(checker(name), np.stack([free, free, free])) == 0.0
    assert metrics.collision_frame_share(checker(name), np.stack([crossed, crossed])) == 1.0
    assert metrics.collision_move_share(checker(name), np.stack([crossed, crossed])) == 1.0
    mixed = np.stack([free, crossed, free, free])
    assert metrics.collision_frame_share(checker(name), mixed) == pytest.approx(0.25)
    assert metrics.collision_move_share(checker(name), mixed) == pytest.approx(2 / 3)
    front = _set(name, free, {"leg_left_2_joint": -0.3, "leg_left_3_joint": -0.7})
    back = _set(name, free, {"leg_left_2_joint": -0.3, "leg_left_3_joint": 0.7})
    swing = np.stack([front, back])
    assert metrics.collision_frame_share(checker(name), swing) == 0.0
    assert metrics.collision_move_share(checker(name), swing, steps=4) == 1.0
    assert metrics.collision_move_share(checker(name), swing, steps=0) == 0.0
    assert metrics.collision_frame_share(checker("g1"), _standing("g1")[None]) == 0.0


def test_joint_limits_and_speeds() -> None:
    r = robot("talos")
    joint = "arm_left_4_joint"
    i = r.model.joints[r.joint_id(joint)].idx_q
    q = _standing("talos")
    past = q.copy()
    past[i] = r.model.upperPositionLimit[i] + 0.1
    share, worst = metrics.joint_limit_violations(r, np.stack([q, past]))
    assert share == 0.5 and worst == pytest.approx(0.1)
    assert metrics.joint_limit_violations(r, q[None]) == (0.0, 0.0)
    dt = 0.01
    fast = q.copy()
    fast[i] += 2.0 * float(r.velocity_limits([joint])[0]) * dt
    ratios = metrics.joint_speed_ratios(r, np.stack([q, fast]), dt)
    assert ratios.max() == pytest.approx(2.0) and np.count_nonzero(ratios > 1e-12) == 1
    assert metrics.frames_per_second(300, 2.0) == 150.0


def test_summary_of_the_baseline() -> None:
    targets, ik, Q = solved("g1")
    r = robot("g1")
    out = metrics.summary(
        r,
        Q,
        checker=checker("g1"),
        feet=feet("g1"),
        stance=targets.stance,
        dt=targets.dt,
        targets=targets.position_targets(),
        elapsed_s=ik.elapsed_s,
    )
    assert out["frames"] == N_FRAMES and out["fps"] > 0.0
    assert 0.0 <= out["collision_frames_share"] <= out["collision_moves_share"] <= 1.0
    assert out["penetration_max_m"] < 0.02 and out["skating_mm_per_stance_frame"] < 5.0
    assert out["left_foot_error_mean_m"] < 0.005 and out["pelvis_error_max_m"] < 0.03
    assert out["limit_violation_max"] < 1e-3
    assert all(np.isfinite(v) for v in out.values())
