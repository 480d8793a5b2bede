"""Whole-body trajectories made executable (kinretarget.body.executable) on real robots and slices of the
bundled CMU clip: every move between frames free of self-collision, every step within the joints' velocity
limits and the base's caps, the input frames and base kept at new times, a stance leg kept on its move, the
report's figures, bad input, and ``kinretarget retarget --body whole``.

The slices are those where retargeted moves collide: an arm grazes the body (talos near frame 2045 of the
clip, romeo near 422), talos' legs touch (near 1301, the right foot lifting off: that leg detours, its sole
kept up) and its left leg in swing does (near 1010)."""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
from conftest import SHARED

import kinretarget as kr
from kinretarget.body.executable import BodyChecker, WholeBodyExecutable, base_speeds, make_whole_body_executable
from kinretarget.body.limbs import whole_body_collision
from kinretarget.body.loose_legs import BELOW, FOOT_STILL, SoleCheck
from kinretarget.body.retarget import WholeBodyRetargeter
from kinretarget.cli import main
from kinretarget.cli.body import _executable_lines, retarget_whole_body
from kinretarget.errors import InvalidInputError
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.played_moves import colliding_played_moves
from kinretarget.retarget import Retargeter
from kinretarget.shapes import Shapes
from kinretarget.status import PoseStatus
from kinretarget.trajectory import JointTrajectory
from kinretarget.transitions import colliding_segments

TOL = 1e-6  # relative tolerance of the velocity limits and the base's caps
STEP = 0.02  # [rad] the moves' check resolution
SLICES = {"g1": (0, 300), "hoap": (0, 300), "talos": (1250, 1400), "romeo": (300, 560)}
LEGS = ("talos", 950, 1400)  # the slice with a swing leg's detour and a lifting-off leg's
BANDAI = SHARED / "data" / "mocap" / "bandai"


class Run(NamedTuple):
    robot: kr.Robot
    before: JointTrajectory
    stance: dict[str, np.ndarray]
    after: JointTrajectory
    done: WholeBodyExecutable


@cache
def robot(name: str) -> kr.Robot:
    return kr.load_robot(name)


@cache
def retargeted(name: str, start: int, stop: int) -> tuple[JointTrajectory, dict[str, np.ndarray]]:
    demo = read_demonstration(bundled_clip()).slice(start, stop)
    trajectory, report = WholeBodyRetargeter(Retargeter(robot(name), progress=False)).retarget(demo)
    return trajectory, dict(report.targets.stance)


@cache
def checker(name: str) -> BodyChecker:
    return BodyChecker(robot(name))


@cache
def run(name: str, start: int, stop: int) -> Run:
    before, stance = retargeted(name, start, stop)
    after, done = make_whole_body_executable(before, robot(name), checker(name), stance=stance)
    return Run(robot(name), before, stance, after, done)


def colliding(trajectory: JointTrajectory, robot: kr.Robot, check: object) -> np.ndarray:
    """The moves of ``trajectory`` that collide under ``check`` (self-collision does not depend on the base)."""
    Q = trajectory.configurations(robot)
    Q[:, :7] = robot.q_neutral[:7]
    return np.flatnonzero(colliding_segments(check, Q, STEP))  # type: ignore[arg-type]


def originals(trajectory: JointTrajectory) -> np.ndarray:
    """The frames of a result that are not inserted waypoints."""
    return np.flatnonzero((trajectory.status & int(PoseStatus.DETOUR)).max(axis=1) == 0)


@pytest.mark.parametrize("name", list(SLICES))
def test_moves_free_steps_within_limits_frames_kept(name: str) -> None:
    r = run(name, *SLICES[name])
    after, before = r.after, r.before
    assert np.all(np.diff(after.time) > 0.0)
    # every joint within its velocity limit over every step, the base within its caps
    limits = r.robot.velocity_limits(after.joint_names)
    h = np.diff(after.time)[:, None]
    assert np.all(np.abs(np.diff(after.positions, axis=0)) <= limits * h * (1.0 + TOL))
    assert after.base is not None and before.base is not None
    linear, angular = base_speeds(after.time, after.base)
    assert linear.max() <= r.done.caps[0] * (1.0 + TOL) and angular.max() <= r.done.caps[1] * (1.0 + TOL)
    # no move collides under the checker the frames were selected with
    assert colliding(after, r.robot, checker(name)).size == 0
    # the input frames, their joints and their base, at new (later or equal) times
    keep = originals(after)
    assert keep.size == before.n_frames
    assert after.n_frames == before.n_frames + r.done.moves.inserted + r.done.played.inserted
    # and no move as the executor plays it (the joints' curve, not the straight segment)
    assert not colliding_played_moves(checker(name), after).any() and r.done.played.ok
    cols = [after.joint_names.index(n) for n in before.joint_names]
    np.testing.assert_array_equal(after.positions[keep][:, cols], before.positions)
    np.testing.assert_array_equal(after.base[keep], before.base)
    assert np.all(np.diff(after.time[keep]) >= np.diff(before.time) * (1.0 - 1e-12))
    # the report says what the result is
    d = r.done
    assert d.after.steps_over == 0 and d.after.base_steps_over == 0 and d.ok
    assert d.after.velocity_ratio <= 1.0 + TOL and d.after.duration == pytest.approx(np.ptp(after.time))
    assert d.before.duration == pytest.approx(np.ptp(before.time)) and d.after.duration >= d.before.duration
    assert d.before.steps_over == int((before.steps(r.robot).ratio > 1.0 + 1e-9).sum())
    assert set(d.moves.colliding) == set(colliding(before, r.robot, checker(name)).tolist())


@pytest.mark.parametrize("name", ["romeo"])  # talos' leaning chest keeps its arms off its body on the clip
def test_an_arm_grazing_the_body_detours_with_the_feet_on_their_moves(name: str) -> None:
    r = run(name, *SLICES[name])
    moves = r.done.moves
    assert r.done.before.steps_over > 0 and moves.colliding and not moves.failed
    assert set(moves.repaired) == set(moves.colliding)
    # also free under the exact meshes (the checker's convex hulls with margin are conservative)
    exact = whole_body_collision(r.robot, Shapes.MESH, 0.0)
    assert colliding(r.before, r.robot, exact).size >= 1
    assert colliding(r.after, r.robot, exact).size == 0
    keep, Q = originals(r.after), r.after.configurations(r.robot)
    arm_moves = [k for k, limbs in moves.repaired.items() if all(side.endswith("_arm") for side in limbs)]
    assert arm_moves and set(arm_moves) <= set(moves.stance_kept)
    for move in arm_moves:
        # the waypoints: the legs, the torso and the base on their straight move, at one share of it
        a, b = keep[move], keep[move + 1]
        assert b - a >= 2
        arms = np.concatenate([_limb_columns(r.robot, side) for side in moves.repaired[move]])
        rest = np.setdiff1d(np.arange(7, r.robot.model.nq), arms)
        d = Q[b] - Q[a]
        lead = rest[np.argmax(np.abs(d[rest]))]
        s = (Q[a + 1 : b, lead] - Q[a, lead]) / d[lead]
        assert np.all(np.diff(np.r_[0.0, s, 1.0]) > 0.0)
        np.testing.assert_allclose(Q[a + 1 : b][:, rest], Q[a, rest] + s[:, None] * d[rest], atol=1e-9)
        np.testing.assert_allclose(Q[a + 1 : b, :3], Q[a, :3] + s[:, None] * d[:3], atol=1e-9)
        turn = [_angle(Q[a, 3:7], Q[w, 3:7]) for w in (*range(a + 1, b), b)]  # slerp: in proportion to s
        np.testing.assert_allclose(turn[:-1], s * turn[-1], atol=1e-9)
        # the detour moved the arm: some waypoint is off the straight move
        assert np.abs(Q[a + 1 : b][:, arms] - (Q[a, arms] + s[:, None] * d[arms])).max() > 1e-3


def _angle(qa: np.ndarray, qb: np.ndarray) -> float:
    """The rotation angle between two unit quaternions [rad]."""
    return float(base_speeds(np.arange(2.0), np.stack([np.r_[0, 0, 0, qa], np.r_[0, 0, 0, qb]]))[1][0])


def _limb_columns(robot: kr.Robot, side: str) -> np.ndarray:
    limb = robot.legs[side[:-4]] if side.endswith("_leg") else robot.arms[side[:-4]]
    model = robot.model
    return np.array(
        [model.joints[j].idx_q for j in range(1, model.njoints) if limb.joint_ids[0] in list(model.supports[j])]
    )


def _leg_states(r: Run, k: int, stance: dict[str, np.ndarray]) -> dict[str, str]:
    """Each leg's state in input move ``k`` of ``r`` under ``stance`` flags (``SoleCheck.states``)."""
    Q = r.before.configurations(r.robot)
    return SoleCheck(r.robot).states(Q[k], Q[k + 1], {side: (bool(f[k]), bool(f[k + 1])) for side, f in stance.items()})


def test_a_standing_leg_detours_only_where_the_frames_move_its_foot_and_keeps_its_sole_up() -> None:
    r = run(*LEGS)
    moves, soles = r.done.moves, SoleCheck(r.robot)
    assert moves.stance_known and not moves.failed and r.done.ok
    # near 1301 the legs touch: the right foot lifts off, so that leg is loose and detours (the left stands still)
    assert moves.stance_detours and set(moves.stance_detours) <= set(moves.repaired)
    assert any(
        line.startswith(f"  {len(moves.stance_detours)} of them by a standing leg")
        for line in _executable_lines(r.done)
    )
    keep, Q = originals(r.after), r.after.configurations(r.robot)
    for k, limbs in moves.repaired.items():
        states = _leg_states(r, k, r.stance)
        assert all(states[side] != "still" for side in limbs if side.endswith("_leg")), (k, states)
        loose = tuple(side for side in limbs if states.get(side) == "loose")
        assert bool(loose) == (k in moves.stance_detours)
        # along the detour (the result's waypoints, the base included) a leg that moves keeps its foot up
        for side in (side[:-4] for side in limbs if side.endswith("_leg")):
            z = np.stack([soles.heights(q, (side,))[side] for q in Q[keep[k] : keep[k + 1] + 1]])
            assert np.all(z[1:-1] >= np.minimum(np.minimum(z[0], z[-1]), 0.0) - BELOW - 1e-4)
    # a swing leg detours too
    assert any(_leg_states(r, k, r.stance)[side] == "swing" for k, limbs in moves.repaired.items() for side in limbs)
    # without stance flags every leg counts as standing: a leg detours only where the frames move its foot
    _, blind = make_whole_body_executable(r.before, r.robot, checker(LEGS[0]), keep_time=True)
    standing = {side: np.ones(r.before.n_frames, dtype=bool) for side in r.stance}
    assert not blind.moves.stance_known and blind.moves.repaired
    for k, limbs in blind.moves.repaired.items():
        assert all(_leg_states(r, k, standing)[side] == "loose" for side in limbs if side.endswith("_leg"))
    for k in blind.moves.leg_only:  # what is reported: only legs that stand collide
        assert all(side.endswith("_leg") for side in blind.moves.failed[k])


def test_sole_check_tells_still_loose_and_swing_legs_and_a_detour_into_the_floor() -> None:
    rob = robot("talos")
    soles, q = SoleCheck(rob), rob.q_neutral.copy()
    lift = q.copy()
    lift[2] += 2 * FOOT_STILL  # the whole body 1 cm up: both soles move
    assert soles.states(q, q, {"left": (True, True), "right": (False, False)}) == {
        "left_leg": "still",
        "right_leg": "swing",
    }
    assert soles.states(q, q, {"left": (True, False), "right": (True, True)})["left_leg"] == "loose"
    assert soles.states(q, lift, {"left": (True, True), "right": (True, True)}) == {
        "left_leg": "loose",
        "right_leg": "loose",
    }
    # the base's pose moves the corners: 1 cm up is 1 cm up
    up = soles.corners(lift, "left") - soles.corners(q, "left")
    np.testing.assert_allclose(up, np.tile([0.0, 0.0, 2 * FOOT_STILL], (len(up), 1)), atol=1e-12)
    # on a detour of the move q -> lift a foot may go down to the lower end, less BELOW, not to the floor's;
    # its points are its whole geometry's, the lowest of them as low as the sole's lowest corner
    bounds = soles.bounds(q, lift, ("left_leg",))
    z = soles.heights(q, ("left",))["left"]
    assert z.size > len(soles.corners(q, "left"))
    assert z.min() == pytest.approx(soles.corners(q, "left")[:, 2].min(), abs=1e-9)
    np.testing.assert_allclose(bounds["left"], np.minimum(z, 0.0) - BELOW, atol=1e-12)
    sink, dip = q.copy(), q.copy()
    sink[2] -= 2 * BELOW  # a waypoint 2 mm lower than both ends
    dip[2] -= BELOW / 2
    assert soles.above(np.stack([q, lift, dip]), bounds) and not soles.above(np.stack([q, sink]), bounds)


def test_a_leg_swung_through_the_floor_on_its_straight_move_is_found_and_detoured_above_it() -> None:
    rob = robot("talos")
    soles, leg = SoleCheck(rob), rob.legs["left"]
    q = rob.q_neutral.copy()
    q[:7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    q[rob.legs["right"].q_index[2]] = -1.2  # the right leg held up and forward throughout (its hip pitch)
    base = np.tile(q[:7], (2, 1))
    ends = np.stack([q, q])
    ends[0, leg.q_index[2]], ends[1, leg.q_index[2]] = -0.9, 0.6  # the left leg swung from front to back
    straight = soles.heights(q, ("left",))["left"].min()  # its foot with the leg straight down, base at 0
    low_end = min(soles.heights(e, ("left",))["left"].min() for e in ends)
    base[:, 2] = -0.5 * (straight + low_end)  # the ends above the floor, the leg straight down below it
    ends[:, :7] = rob.q_neutral[:7]
    found = soles.dipping(ends, base, 0.02)
    assert found == {0: ("left_leg",)}, found
    # the same swing with the base high enough: nothing is found
    base[:, 2] = -straight + 0.01
    assert soles.dipping(ends, base, 0.02) == {}


def test_moves_whose_played_curve_grazes_are_split_onto_their_straight_move() -> None:
    r = run(*LEGS)
    played, check = r.done.played, checker(LEGS[0])
    assert played.grazing and played.rounds >= 1 and played.inserted >= 2
    # what still grazes as played is a move whose straight segment collides too (the legs in stance), reported
    still = set(np.flatnonzero(colliding_played_moves(check, r.after)).tolist())
    assert still == set(played.left) and still <= set(colliding(r.after, r.robot, check).tolist())
    # the inserted frames carry the base at their share of its move: the base's path as played is unchanged
    assert r.after.base is not None
    split = np.flatnonzero((r.after.status & int(PoseStatus.DETOUR)).max(axis=1) > 0)
    for k in split[(split > 0) & (split < r.after.n_frames - 1)][:8]:
        a, b = r.after.base[k - 1], r.after.base[k + 1]
        if np.abs(b[:3] - a[:3]).max() > 1e-6:
            s = (r.after.base[k, :3] - a[:3]) @ (b[:3] - a[:3]) / float((b[:3] - a[:3]) @ (b[:3] - a[:3]))
            np.testing.assert_allclose(r.after.base[k, :3], a[:3] + s * (b[:3] - a[:3]), atol=1e-9)
    lines = _executable_lines(r.done)
    assert any(line.startswith(f"moves as played between frames: {len(played.grazing)} grazed") for line in lines)


@pytest.mark.skipif(not BANDAI.is_dir(), reason=f"Bandai-Namco motion data not found at {BANDAI} (read-only, CC BY-NC)")
def test_a_grazing_move_near_contact_is_split_whatever_the_base() -> None:
    # g1's punch_normal_002: a move whose straight segment is free only just; checked with the base where it
    # stood, it read as colliding and was left unsplit. Self-collision does not depend on the base.
    demo = read_demonstration(BANDAI / "dataset-1" / "dataset-1_punch_normal_002.bvh")
    trajectory, report = WholeBodyRetargeter(Retargeter(robot("g1"), progress=False)).retarget(demo)
    after, done = make_whole_body_executable(trajectory, robot("g1"), checker("g1"), stance=report.targets.stance)
    assert done.played.grazing and not done.played.left and done.ok
    assert not colliding_played_moves(checker("g1"), after).any()
    # its legs jump through the floor on some straight moves: each is replaced by a detour with the feet up
    into = done.moves.into_floor
    assert into and set(into) <= set(done.moves.repaired)
    soles, Q = SoleCheck(robot("g1")), after.configurations(robot("g1"))
    assert min(float(h.min()) for q in Q for h in soles.heights(q, ("left", "right")).values()) > -BELOW - 5e-4
    assert any(
        line.startswith(f"  {len(into)} move(s) whose leg jumps through the floor") for line in _executable_lines(done)
    )


def test_the_base_caps_bind() -> None:
    name, caps = "g1", (0.3, 0.6)  # [m/s], [rad/s]: below the demonstrator's pace
    before, stance = retargeted(name, *SLICES[name])
    after, done = make_whole_body_executable(
        before, robot(name), checker(name), stance=stance, max_base_speed=caps[0], max_base_turn=caps[1]
    )
    assert done.before.base_steps_over > 0 and done.after.base_steps_over == 0 and done.caps == caps
    assert after.base is not None
    linear, angular = base_speeds(after.time, after.base)
    assert linear.max() <= caps[0] * (1.0 + TOL) and angular.max() <= caps[1] * (1.0 + TOL)
    assert max(linear.max() / caps[0], angular.max() / caps[1]) >= 1.0 - TOL  # the steps slowed for the base
    assert done.after.duration > run(name, *SLICES[name]).done.after.duration


def test_keep_time_repairs_in_the_same_intervals() -> None:
    name = "talos"
    before, stance = retargeted(name, *SLICES[name])
    after, done = make_whole_body_executable(before, robot(name), checker(name), stance=stance, keep_time=True)
    assert done.retiming is None and done.moves.inserted > 0
    np.testing.assert_array_equal(after.time[originals(after)], before.time)
    assert done.after.duration == pytest.approx(done.before.duration) and done.after.steps_over > 0
    assert colliding(after, robot(name), checker(name)).size == 0


def test_bad_input_is_refused() -> None:
    g1, hoap = robot("g1"), robot("hoap")
    trajectory, stance = retargeted("g1", *SLICES["g1"])
    short = JointTrajectory(
        trajectory.time[:20], trajectory.joint_names, trajectory.positions[:20], "g1", trajectory.arms,
        trajectory.status[:20], trajectory.base[:20] if trajectory.base is not None else None,
    )  # fmt: skip
    with pytest.raises(InvalidInputError, match="for robot 'g1', not 'hoap'"):
        make_whole_body_executable(short, hoap)
    no_base = JointTrajectory(short.time, short.joint_names, short.positions, "g1", short.arms, short.status)
    with pytest.raises(InvalidInputError, match="no base pose"):
        make_whole_body_executable(no_base, g1, checker("g1"))
    for caps in ({"max_base_speed": -1.5}, {"max_base_turn": 0.0}, {"max_base_speed": float("nan")}):
        with pytest.raises(InvalidInputError, match="max_base_"):
            make_whole_body_executable(short, g1, checker("g1"), **caps)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="effort_fraction"):
        make_whole_body_executable(short, g1, checker("g1"), effort_fraction=1.5)
    with pytest.raises(InvalidInputError, match="one flag per frame"):
        make_whole_body_executable(short, g1, checker("g1"), stance=stance)  # the whole slice's flags
    with pytest.raises(InvalidInputError, match="no flags for the right leg"):
        make_whole_body_executable(short, g1, checker("g1"), stance={"left": np.ones(20, dtype=bool)})
    with pytest.raises(InvalidInputError, match="checker is for robot"):
        make_whole_body_executable(short, g1, checker("hoap"))


def test_cli_retargets_the_whole_body_executable(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    clip = read_demonstration(bundled_clip()).slice(0, 240, 2).save(tmp_path / "clip.npz")
    assert main(["retarget", str(clip), "--robot", "g1", "--body", "whole", "--out", str(tmp_path), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "moves between frames:" in out and "retimed" in out
    traj = JointTrajectory.load(tmp_path / "clip_g1_whole.npz")
    assert traj.robot == "g1" and traj.base is not None and traj.n_frames >= 120
    assert traj.speed_ratio(robot("g1")) <= 1.0 + TOL
    assert (tmp_path / "clip_g1_whole_executable.json").stat().st_size > 0
    # the keep-time path: the detours, at the demonstration's time stamps
    demo = read_demonstration(clip)
    kept, _ = retarget_whole_body(
        demo, clip, robot("g1"), tmp_path / "kept", mapping="nusm", snap=False, progress=False, keep_time=True
    )
    np.testing.assert_array_equal(kept.time[originals(kept)], demo.time)
    assert "time stamps kept" in capsys.readouterr().out
