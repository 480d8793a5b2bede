"""The whole body's kinematics on real robots: the ankles' rotation pair (Paden-Kahan 2) and the sole normal,
the legs as chains (chain frame, the model left alone, the legs' view without the arms' geometry, whole-body
self-collision with coal), stance detection on a synthetic demonstration, and the base and ankle targets on
the bundled CMU clip."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import kinretarget as kr
from kinretarget.body.ankles import AnkleChain, ankle_geometry, foot_placements, rotation_pair, solve_ankles
from kinretarget.body.feet import robot_feet
from kinretarget.body.limbs import (
    R_CHAIN_WORLD,
    body_limbs,
    leg_chains,
    legs_view,
    track_batched,
    whole_body_collision,
)
from kinretarget.body.retarget import _quaternions
from kinretarget.body.stance import StanceParams, demonstrator_ground, detect_stance, phases, swing_lift
from kinretarget.body.targets import BodyTargets, body_targets, leg_length
from kinretarget.collision import SelfCollision
from kinretarget.demonstration import KEYPOINTS, LEG_KEYPOINTS, Demonstration
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.poses import PoseSelector
from kinretarget.retarget import elbow_swivel
from kinretarget.shapes import Shapes
from kinretarget.status import PoseStatus

LEGGED = ("g1", "talos", "romeo", "hoap")
SIDES = ("left", "right")
FPS = 100.0


@cache
def robot(name: str) -> kr.Robot:
    return kr.load_robot(name)


@cache
def chains(name: str) -> dict[str, AnkleChain]:
    r = robot(name)
    return {s: AnkleChain.build(r, r.spec.legs[s].ankle_joints, r.spec.legs[s].foot_frame) for s in SIDES}


@cache
def exact_body(name: str) -> SelfCollision:
    """The exact whole-body checker: collision meshes, no margin."""
    return whole_body_collision(robot(name), Shapes.MESH, margin=0.0)


@cache
def clip() -> Demonstration:
    """The bundled CMU clip's first 4 s (120 fps): both feet stand, step and turn."""
    return read_demonstration(bundled_clip()).slice(0, 480)


def _rot(w: np.ndarray, t: float) -> np.ndarray:
    return np.asarray(pin.exp3(np.asarray(w, dtype=float) * t))


def _wrap(a: np.ndarray | float) -> np.ndarray:
    return np.asarray((np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi)


def _sole_normal(r: kr.Robot, chain: AnkleChain, q: np.ndarray) -> np.ndarray:
    data = r.model.createData()
    pin.framesForwardKinematics(r.model, data, q)
    return np.asarray(data.oMf[chain.foot_frame_id].rotation @ chain.n_foot)


# -- ankles: Paden-Kahan subproblem 2 ------------------------------------------------------------------------
_vector = st.tuples(*[st.floats(-1.0, 1.0)] * 3)
_angle = st.floats(-math.pi, math.pi)


def _unit(v: tuple[float, float, float]) -> np.ndarray:
    a = np.array(v, dtype=float)
    norm = float(np.linalg.norm(a))
    assume(norm > 0.2)
    return a / norm


@settings(max_examples=300, deadline=None)
@given(_vector, _vector, _vector, _angle, _angle)
def test_rotation_pair_solutions_reproduce_the_normal(
    v1: tuple[float, float, float], v2: tuple[float, float, float], vp: tuple[float, float, float], t1: float, t2: float
) -> None:
    """exp(w1 t1) exp(w2 t2) p = n: both solutions turn p onto n, and one of them is (t1, t2) mod 2 pi."""
    w1, w2, p = _unit(v1), _unit(v2), _unit(vp)
    cross = np.cross(w1, w2)
    assume(np.linalg.norm(cross) > 0.1)  # not (nearly) parallel axes
    z = _rot(w2, t2) @ p
    # well-posed draws only: p off the w2 axis and z off the w1 axis (else an angle is free), and z off the
    # plane of the axes (there the two solutions meet and the square root loses half the digits)
    assume(np.linalg.norm(np.cross(p, w2)) > 0.1 and np.linalg.norm(np.cross(z, w1)) > 0.1)
    assume(abs(z @ cross) / np.linalg.norm(cross) > 1e-3)
    n = _rot(w1, t1) @ z
    (a1, a2), (b1, b2), exact = rotation_pair(w1[None], w2[None], p[None], n[None])
    assert exact.tolist() == [True]
    for s1, s2 in ((a1[0], a2[0]), (b1[0], b2[0])):
        np.testing.assert_allclose(_rot(w1, s1) @ _rot(w2, s2) @ p, n, atol=1e-9)
    errors = [np.abs(_wrap(np.array([s1[0] - t1, s2[0] - t2]))).max() for s1, s2 in ((a1, a2), (b1, b2))]
    assert min(errors) < 1e-9, errors


@settings(max_examples=100, deadline=None)
@given(_vector, _vector, st.floats(0.2, 1.2), st.floats(-math.pi, math.pi))
def test_rotation_pair_gives_the_nearest_direction_when_unreachable(
    v1: tuple[float, float, float], v2: tuple[float, float, float], alpha: float, phi: float
) -> None:
    """Perpendicular axes, p at angle alpha from w2: every reachable direction makes at most sin(alpha) with
    w1, so n = w1 is out of reach (exact False) and both answers reach the nearest direction (n . w1 = sin a)."""
    w1 = _unit(v1)
    w2 = _unit(v2)
    w2 = w2 - (w2 @ w1) * w1
    assume(np.linalg.norm(w2) > 0.2)
    w2 /= np.linalg.norm(w2)
    side = np.cross(w2, w1)
    p = math.cos(alpha) * w2 + math.sin(alpha) * (math.cos(phi) * w1 + math.sin(phi) * side)
    (a1, a2), (b1, b2), exact = rotation_pair(w1[None], w2[None], p[None], w1[None])
    assert exact.tolist() == [False]
    for s1, s2 in ((a1[0], a2[0]), (b1[0], b2[0])):
        got = _rot(w1, s1) @ _rot(w2, s2) @ p
        assert got @ w1 == pytest.approx(math.sin(alpha), abs=1e-9)


def test_rotation_pair_is_row_wise() -> None:
    """A batch gives each row's own answer (the rows do not mix)."""
    rng = np.random.default_rng(5)
    N = 50
    w1 = rng.normal(size=(N, 3))
    w2 = rng.normal(size=(N, 3))
    p = rng.normal(size=(N, 3))
    n = rng.normal(size=(N, 3))
    w1, w2, p, n = (v / np.linalg.norm(v, axis=1, keepdims=True) for v in (w1, w2, p, n))
    batch = rotation_pair(w1, w2, p, n)
    for i in range(N):
        one = rotation_pair(w1[i : i + 1], w2[i : i + 1], p[i : i + 1], n[i : i + 1])
        for k in range(2):
            for j in range(2):
                assert batch[k][j][i] == pytest.approx(one[k][j][0], abs=1e-12)
        assert batch[2][i] == one[2][0]


# -- ankles: the sole normal on the robots ---------------------------------------------------------------------
def _random_legs(r: kr.Robot, side: str, T: int, rng: np.random.Generator) -> np.ndarray:
    """``T`` configurations: the leg's hip and knee at random within their limits (and +-1 rad), the base
    turned at random (the wanted normal is a world direction)."""
    Q = np.tile(r.q_neutral, (T, 1))
    leg = r.legs[side]
    Q[:, leg.q_index] = rng.uniform(np.maximum(leg.lower, -1.0), np.minimum(leg.upper, 1.0), (T, 4))
    quat = rng.normal(size=(T, 4))
    Q[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    return Q


@pytest.mark.parametrize("name", LEGGED)
@pytest.mark.parametrize("side", SIDES)
def test_solve_ankles_meets_a_reachable_normal(name: str, side: str) -> None:
    """A normal made by ankle angles within the limits: the solution puts the sole's normal (Pinocchio FK)
    on it, with the ankles within their limits (it finds the very angles that made it)."""
    r, chain = robot(name), chains(name)[side]
    rng = np.random.default_rng(11)
    T = 60
    Q = _random_legs(r, side, T, rng)
    made = rng.uniform(chain.lower, chain.upper, (T, 2))
    wanted = np.empty((T, 3))
    for t in range(T):
        q = Q[t].copy()
        q[chain.q_index] = made[t]
        wanted[t] = _sole_normal(r, chain, q)
    Q[:, chain.q_index] = 0.7  # ignored: taken as 0
    solution = solve_ankles(r, chain, Q, 2.5 * wanted)  # the length of the wanted normal does not matter
    assert solution.q.shape == (T, 2) and solution.error.shape == (T,)
    assert ((solution.q >= chain.lower) & (solution.q <= chain.upper)).all()
    for t in range(T):
        q = Q[t].copy()
        q[chain.q_index] = solution.q[t]
        np.testing.assert_allclose(_sole_normal(r, chain, q), wanted[t], atol=1e-9)
    np.testing.assert_allclose(solution.q, made, atol=1e-9)
    # the reported error is an arccos: its floor near 0 is about sqrt(machine epsilon) = 1.5e-8 rad
    assert solution.error.max() < 1e-7


@pytest.mark.parametrize("name", LEGGED)
def test_a_standing_robot_keeps_its_ankles_at_zero(name: str) -> None:
    """At the neutral posture the soles are flat: asking for an upright normal gives the neutral ankles, for
    any turn of the base about z (the normal is a world direction, the base's yaw leaves up alone)."""
    r = robot(name)
    Q = np.tile(r.q_neutral, (8, 1))
    for t, yaw in enumerate(np.linspace(-3.0, 3.0, 8)):
        Q[t, 3:7] = pin.Quaternion(_rot(np.array([0.0, 0.0, 1.0]), yaw)).coeffs()
    for side, chain in chains(name).items():
        solution = solve_ankles(r, chain, Q, np.tile([0.0, 0.0, 1.0], (8, 1)))
        np.testing.assert_allclose(solution.q, 0.0, atol=1e-9, err_msg=side)
        assert chain.joint_ids == tuple(r.joint_id(j) for j in r.spec.legs[side].ankle_joints)


@pytest.mark.parametrize("name", LEGGED)
@pytest.mark.parametrize("joint", [0, 1])
@pytest.mark.parametrize("beyond", [0.3, -0.3])
def test_solve_ankles_clips_an_unreachable_normal_to_the_limits(name: str, joint: int, beyond: float) -> None:
    """The sole turned about one ankle axis 0.3 rad beyond that joint's limit: the angle stops on the limit,
    the other stays 0, and the error (what FK measures) is the 0.3 rad the limit left."""
    r, chain = robot(name), chains(name)["left"]
    data = r.model.createData()
    pin.framesForwardKinematics(r.model, data, r.q_neutral)
    axis = data.oMi[chain.joint_ids[joint]].rotation @ chain.axes[joint]  # the joint's axis in the world
    limit = chain.upper[joint] if beyond > 0 else chain.lower[joint]
    wanted = _rot(axis, limit + beyond) @ np.array([0.0, 0.0, 1.0])
    solution = solve_ankles(r, chain, r.q_neutral[None], wanted[None])
    expected = np.zeros(2)
    expected[joint] = limit
    np.testing.assert_allclose(solution.q[0], expected, atol=1e-9)
    q = r.q_neutral.copy()
    q[chain.q_index] = solution.q[0]
    got = _sole_normal(r, chain, q)
    assert solution.error[0] == pytest.approx(math.acos(float(np.clip(got @ wanted, -1.0, 1.0))), abs=1e-9)
    assert solution.error[0] == pytest.approx(abs(beyond), abs=1e-9)


def test_solve_ankles_and_its_chain_refuse_bad_input() -> None:
    r, chain = robot("hoap"), chains("hoap")["left"]
    Q = np.tile(r.q_neutral, (3, 1))
    up = np.tile([0.0, 0.0, 1.0], (3, 1))
    with pytest.raises(InvalidInputError, match="solve_ankles takes Q"):
        solve_ankles(r, chain, Q[:, :-1], up)
    with pytest.raises(InvalidInputError, match="solve_ankles takes Q"):
        solve_ankles(r, chain, Q, up[:2])
    for bad in (np.zeros(3), np.array([np.nan, 0.0, 1.0])):
        with pytest.raises(InvalidInputError, match="finite, non-zero"):
            solve_ankles(r, chain, Q, np.vstack([up[:2], bad]))
    with pytest.raises(InvalidInputError, match="two ankle joints"):
        AnkleChain.build(r, ["left_ankle_pitch"], "left_foot")
    with pytest.raises(UnknownNameError, match="no_such_joint"):
        AnkleChain.build(r, ["left_ankle_pitch", "no_such_joint"], "left_foot")


# -- the legs as chains ------------------------------------------------------------------------------------
def _placements(model: pin.Model) -> list[np.ndarray]:
    joints = [np.array(M.homogeneous) for M in model.jointPlacements]
    return joints + [np.array(f.placement.homogeneous) for f in model.frames]


@pytest.mark.parametrize("name", LEGGED)
def test_leg_chains_are_the_legs_turned_into_the_chain_frame(name: str) -> None:
    """For random leg angles the chain's ankle and knee are R_CHAIN_WORLD times the world's (Pinocchio FK on
    the robot's own model); the robot's model is not changed by building the chains."""
    r = robot(name)
    before = _placements(r.model)
    legs = leg_chains(r)
    assert set(legs) == set(SIDES)
    assert all(np.array_equal(a, b) for a, b in zip(before, _placements(r.model), strict=True))
    data = r.model.createData()
    rng = np.random.default_rng(3)
    for side, chain in legs.items():
        leg = r.legs[side]
        assert chain.joint_names == leg.joint_names and (chain.q_index == leg.q_index).all()
        assert chain.upper_arm_length == pytest.approx(leg.upper_arm_length, abs=1e-9)
        assert chain.forearm_length == pytest.approx(leg.forearm_length, abs=1e-9)
        np.testing.assert_allclose(chain.shoulder, R_CHAIN_WORLD @ leg.shoulder, atol=1e-9)
        qs = rng.uniform(leg.lower, leg.upper, (40, 4))
        ankle, knee = chain.forward_fast(qs)
        for k, qa in enumerate(qs):
            q = r.q_neutral.copy()
            q[leg.q_index] = qa
            pin.framesForwardKinematics(r.model, data, q)
            p_ankle = data.oMf[r.frame_id(r.spec.legs[side].ankle_frame)].translation
            p_knee = data.oMi[leg.elbow_parent].act(leg.p_parent_elbow)
            np.testing.assert_allclose(ankle[k], R_CHAIN_WORLD @ p_ankle, atol=1e-9)
            np.testing.assert_allclose(knee[k], R_CHAIN_WORLD @ p_knee, atol=1e-9)
        # a standing leg points along the chain frame's -x (where swivel zero is defined)
        down, _ = chain.forward_fast(r.q_neutral[leg.q_index][None])
        d = down[0] - chain.shoulder
        assert d @ np.array([-1.0, 0.0, 0.0]) > 0.95 * np.linalg.norm(d)
    # the robot's own legs still measure the world: as a freshly loaded robot's
    np.testing.assert_allclose(kr.load_robot(name).legs["left"].shoulder, r.legs["left"].shoulder, atol=0.0)
    assert np.allclose(R_CHAIN_WORLD @ R_CHAIN_WORLD.T, np.eye(3)) and np.linalg.det(R_CHAIN_WORLD) == pytest.approx(1)
    np.testing.assert_allclose(R_CHAIN_WORLD @ [1.0, 0, 0], [0, 0, -1.0])  # forward -> -z
    np.testing.assert_allclose(R_CHAIN_WORLD @ [0, 0, -1.0], [-1.0, 0, 0])  # down -> -x


@pytest.mark.parametrize("name", LEGGED)
def test_the_knee_swivel_points_the_knee_where_wanted(name: str) -> None:
    """In the chain frame, the swivel elbow_swivel gives for a knee direction puts the solved knee (FK) on the
    side of the hip-ankle line that direction points to, with the ankle on its target."""
    r = robot(name)
    rng = np.random.default_rng(4)
    for side, chain in leg_chains(r).items():
        length = chain.upper_arm_length + chain.forearm_length
        for _ in range(20):
            down = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.1), -1.0])
            p_world = r.legs[side].shoulder + 0.85 * length * down / np.linalg.norm(down)
            knee_world = np.array([1.0, rng.uniform(-0.5, 0.5), rng.uniform(-0.2, 0.2)])  # forward-ish
            target, wanted = R_CHAIN_WORLD @ p_world, R_CHAIN_WORLD @ knee_world
            swivel = elbow_swivel(wanted[None], (target - chain.shoulder)[None])
            ankle, knee = chain.forward_fast(chain.solve(target[None], swivel=swivel).q)
            np.testing.assert_allclose(ankle[0], target, atol=1e-9)
            line = (ankle[0] - chain.shoulder) / np.linalg.norm(ankle[0] - chain.shoulder)
            got = knee[0] - chain.shoulder
            got -= (got @ line) * line
            want = wanted - (wanted @ line) * line
            assert got @ want > 0.9999 * np.linalg.norm(got) * np.linalg.norm(want)


def test_track_with_a_rest_keeps_the_other_joints_of_each_frame() -> None:
    """The legs' selector with the arms' poses per frame as the rest: each frame carries that frame's arms,
    and the legs reach their targets."""
    r = robot("hoap")
    view = legs_view(r)
    selector = PoseSelector(view, SelfCollision.build(view, margin=0.005), lower_elbow=False)
    T = 30
    rest = np.tile(r.q_neutral, (T, 1))
    arm_index = np.concatenate([a.q_index for a in r.arms.values()])
    rest[:, r.arms["left"].q_index[0]] = np.linspace(-0.5, 0.5, T)  # the left arm swings forward
    rest[:, r.arms["right"].q_index[3]] = np.linspace(-0.3, -1.0, T)  # the right elbow bends
    paths = {}
    for side, leg in view.arms.items():
        ankle, _ = leg.forward_fast(r.q_neutral[leg.q_index][None])
        paths[side] = ankle + np.linspace(0.0, 0.02, T)[:, None] * np.array([1.0, 0.0, 0.0])  # crouch 2 cm
    track = selector.track(paths, r.q_neutral, rest=rest)
    assert np.array_equal(track.q[:, arm_index], rest[:, arm_index])
    for side, leg in view.arms.items():
        assert (track.status[side] & int(PoseStatus.HELD) == 0).all()
        ankle, _ = leg.forward_fast(track.q[:, leg.q_index])
        np.testing.assert_allclose(ankle, paths[side], atol=1e-6)
    with pytest.raises(InvalidInputError, match="rest must be 30 finite configurations"):
        selector.track(paths, r.q_neutral, rest=rest[:-1])
    with pytest.raises(InvalidInputError, match="rest must be"):
        selector.track(paths, r.q_neutral, rest=np.where(np.arange(r.model.nq) == 9, np.nan, rest))


def _moved_by(r: kr.Robot, first_joint: int) -> set[int]:
    return {j for j in range(r.model.njoints) if first_joint in list(r.model.supports[j])}


@pytest.mark.parametrize("name", LEGGED)
def test_legs_view_has_the_legs_as_limbs_and_no_arm_geometry(name: str) -> None:
    r = robot(name)
    n_before = len(r.collision_model.geometryObjects)
    view = legs_view(r)
    assert view.name == f"{name}[legs]"
    assert set(view.arms) == set(SIDES)
    for side in SIDES:
        assert view.arms[side].joint_names == tuple(r.spec.legs[side].joints)
    arm_joints = set().union(*(_moved_by(r, arm.joint_ids[0]) for arm in r.arms.values()))
    leg_joints = set().union(*(_moved_by(r, leg.joint_ids[0]) for leg in r.legs.values()))
    parents = [g.parentJoint for g in view.collision_model.geometryObjects]
    assert not set(parents) & arm_joints
    # everything else is kept: the legs' and the trunk's geometry
    kept = [g.name for g in r.collision_model.geometryObjects if g.parentJoint not in arm_joints]
    assert [g.name for g in view.collision_model.geometryObjects] == kept
    assert set(parents) & leg_joints and any(p not in leg_joints for p in parents)
    # the robot itself keeps its arms' geometry
    assert len(r.collision_model.geometryObjects) == n_before
    assert {g.parentJoint for g in r.collision_model.geometryObjects} & arm_joints
    assert view.model is r.model


def _feet_together(r: kr.Robot) -> np.ndarray:
    """The neutral posture with each hip rolled inward until its ankle is on the midline (y = 0): the two
    feet on one spot, the legs pressed into each other."""
    from scipy.optimize import brentq

    q = r.q_neutral.copy()
    for side in SIDES:
        leg = r.legs[side]
        k = next(i for i, n in enumerate(leg.joint_names) if "roll" in n.lower() or n.endswith("_2_joint"))

        def y(angle: float, leg: kr.Arm = leg, k: int = k) -> float:
            qa = q[leg.q_index].copy()
            qa[k] = angle
            return float(leg.forward(qa)[0][1])

        inward = leg.lower[k] if side == "left" else leg.upper[k]
        assert y(inward) * y(q[leg.q_index[k]]) < 0.0  # the limit lets the ankle pass the midline
        q[leg.q_index[k]] = brentq(y, q[leg.q_index[k]], inward, xtol=1e-12)
    return q


@pytest.mark.parametrize("name", LEGGED)
def test_whole_body_collision_finds_legs_pressed_together(name: str) -> None:
    r = robot(name)
    checker = whole_body_collision(r)  # convex hulls, the spec's margin
    exact = exact_body(name)
    assert checker.sides == ("left_arm", "right_arm", "left_leg", "right_leg")
    assert not checker.in_collision(r.q_neutral) and not exact.in_collision(r.q_neutral)
    q = _feet_together(r)
    assert checker.in_collision(q) and exact.in_collision(q)
    left, right = (_moved_by(r, r.legs[s].joint_ids[0]) for s in SIDES)

    def joint(link: str) -> int:
        return int(r.model.frames[r.frame_id(link)].parentJoint)

    pairs = exact.colliding_pairs(q)
    assert any((joint(a) in left and joint(b) in right) or (joint(a) in right and joint(b) in left) for a, b in pairs)
    # the arms' own checker has no leg-leg pair: only the whole-body one sees it
    assert not SelfCollision.build(r, Shapes.MESH, margin=0.0).in_collision(q)


def test_limbs_of_a_robot_without_legs_are_refused() -> None:
    for name in ("cog", "icub"):
        r = robot(name)
        assert r.legs == {}
        for build in (body_limbs, leg_chains, legs_view, whole_body_collision):
            with pytest.raises(InvalidInputError, match="has no legs"):
                build(r)
    with pytest.raises(InvalidInputError, match="at least one limb"):
        robot("hoap").with_limbs({}, "legs")


# -- stance ------------------------------------------------------------------------------------------------
LIFT = (100, 150)  # frames of the left foot's 0.5 s lift at 100 fps


def _standing_keypoints(T: int) -> dict[str, np.ndarray]:
    """A person standing still, facing +x, feet flat (ankles 8 cm, toes 2 cm up), ``T`` frames."""
    points = {
        "pelvis": (0.0, 0.0, 0.95),
        "torso": (0.0, 0.0, 1.15),
        "neck": (0.0, 0.0, 1.45),
        "head": (0.0, 0.0, 1.6),
    }
    for side, y in (("left", 1.0), ("right", -1.0)):
        points |= {
            f"{side}_shoulder": (0.0, 0.18 * y, 1.4),
            f"{side}_elbow": (0.0, 0.2 * y, 1.12),
            f"{side}_wrist": (0.05, 0.2 * y, 0.88),
            f"{side}_hip": (0.0, 0.09 * y, 0.92),
            f"{side}_knee": (0.03, 0.09 * y, 0.5),
            f"{side}_ankle": (0.0, 0.09 * y, 0.08),
            f"{side}_toe": (0.15, 0.09 * y, 0.02),
        }
    assert set(points) == set(KEYPOINTS) | set(LEG_KEYPOINTS)
    return {k: np.tile(np.array(v), (T, 1)) for k, v in points.items()}


def _lifting_demo(T: int = 300, blips: bool = True) -> Demonstration:
    """3 s at 100 fps: the left foot lifts 10 cm for 0.5 s (frames 100-150, 3-frame ramps) and steps 20 cm
    forward meanwhile; with ``blips``, the right foot jerks up 10 cm for 2 frames (frame 220), the left foot
    touches down for 8 frames (80 ms) in the middle of its lift, and the right foot starts lifted for 4 frames (a
    first phase, kept however short)."""
    k = _standing_keypoints(T)
    a, b = LIFT
    ramp = 3
    lift = np.zeros(T)
    lift[a : a + ramp] = np.linspace(0.1 / ramp, 0.1, ramp)
    lift[a + ramp : b - ramp] = 0.1
    lift[b - ramp : b] = np.linspace(0.1, 0.1 / ramp, ramp)
    s = np.clip((np.arange(T) - a) / (b - a), 0.0, 1.0)
    forward = 0.2 * s * s * (3.0 - 2.0 * s)
    if blips:
        lift[121:129] = 0.0
        forward[121:129] = forward[121]
        forward[129:] += forward[121] - forward[129]  # no jump: the step resumes where it stopped
    for part in ("ankle", "toe", "knee"):
        k[f"left_{part}"] = k[f"left_{part}"] + np.column_stack([forward, np.zeros(T), lift])
    if blips:
        for part in ("ankle", "toe"):
            k[f"right_{part}"][220:222, 2] += 0.1
            k[f"right_{part}"][:4, 2] += 0.1
    return Demonstration.from_arrays(np.arange(T) / FPS, k, source="lift")


def test_stance_is_false_exactly_during_the_lift() -> None:
    stance = detect_stance(_lifting_demo(blips=False))
    assert set(stance) == set(SIDES)
    assert stance["right"].all()
    runs = phases(stance["left"])
    assert [on for *_, on in runs] == [True, False, True]
    window = round(0.05 * FPS)  # the speed's smoothing
    (_, (a, b, _), _) = runs
    assert abs(a - LIFT[0]) <= window and abs(b - LIFT[1]) <= window, (a, b)


def test_stance_absorbs_short_blips_but_keeps_the_clip_s_first_phase() -> None:
    stance = detect_stance(_lifting_demo(blips=True))
    left = phases(stance["left"])
    assert [on for *_, on in left] == [True, False, True]  # the 80 ms touch-down is swing
    assert abs(left[1][0] - LIFT[0]) <= 5 and abs(left[1][1] - LIFT[1]) <= 5
    right = phases(stance["right"])
    assert right == [(0, 4, False), (4, 300, True)]  # the 2-frame jerk is stance; the first phase stays
    # a longer minimum phase absorbs the whole lift of the left foot; a shorter one keeps the blips
    assert detect_stance(_lifting_demo(), StanceParams(min_phase=0.8))["left"].all()
    short = detect_stance(_lifting_demo(), StanceParams(min_phase=0.01))
    assert not short["right"][220:222].any() and short["left"][124:126].all()


def test_stance_thresholds_decide() -> None:
    demo = _lifting_demo(blips=False)
    # 15 cm of height counts the lifted foot as low: only its speed (the step forward) makes it swing
    high = detect_stance(demo, StanceParams(height=0.15))["left"]
    assert high[LIFT[0] - 5 :].sum() > detect_stance(demo)["left"][LIFT[0] - 5 :].sum()
    assert not high[(LIFT[0] + LIFT[1]) // 2]
    # and at a speed nothing reaches the step is a stance too
    assert detect_stance(demo, StanceParams(height=0.15, speed=100.0))["left"].all()
    assert demonstrator_ground(demo) == pytest.approx({"ankle": 0.08, "toe": 0.02})


@settings(max_examples=25, deadline=None)
@given(
    st.tuples(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0), st.floats(-1.0, 3.0)),
    st.floats(-math.pi, math.pi),
)
def test_stance_does_not_depend_on_where_the_clip_stands(shift: tuple[float, float, float], yaw: float) -> None:
    """Turned about z and moved (the floor higher or lower too): the same stance."""
    demo = _lifting_demo()
    R = _rot(np.array([0.0, 0.0, 1.0]), yaw)
    moved = Demonstration.from_arrays(demo.time, {k: v @ R.T + np.array(shift) for k, v in demo.keypoints.items()})
    a, b = detect_stance(demo), detect_stance(moved)
    for side in SIDES:
        assert (a[side] == b[side]).all()


@given(st.lists(st.booleans(), min_size=1, max_size=80), st.floats(0.0, 0.05), st.integers(1, 12))
def test_swing_lift_is_a_smooth_plateau_in_each_swing_and_nothing_in_stance(
    values: list[bool], height: float, rise: int
) -> None:
    """0 in stance; in each swing phase of n frames within [0, height], symmetric, at height from ``rise``
    frames after its start to ``rise`` before its end, its top at least height s((n/2) / r) (s the
    smoothstep, r = min(rise, (n + 1) / 2): the top reached by a short phase), every step at most
    1.5 height / r (the smoothstep's steepest slope) including those off and onto the floor; and nothing at
    all for a foot with no stance."""
    stance = np.array(values, dtype=bool)
    lift = swing_lift(stance, height, rise)
    assert lift.shape == stance.shape and np.isfinite(lift).all()
    if not stance.any():
        assert (lift == 0.0).all()
        return
    assert (lift[stance] == 0.0).all()
    for a, b, on in phases(stance):
        if on:
            continue
        n, bump = b - a, lift[a:b]
        r = min(rise, (n + 1) / 2)
        assert (bump >= 0.0).all() and (bump <= height + 1e-15).all()
        np.testing.assert_allclose(bump, bump[::-1], atol=1e-15)
        np.testing.assert_allclose(bump[rise - 1 : n - rise + 1], height, rtol=1e-12)
        x = min(1.0, (n // 2 + n % 2) / r)
        assert bump.max() >= height * x * x * (3.0 - 2.0 * x) - 1e-15
        edges = np.concatenate([[0.0], bump, [0.0]])
        assert np.abs(np.diff(edges)).max() <= 1.5 * height / r + 1e-15


def test_swing_lift_refuses_a_negative_height_or_no_rise() -> None:
    stance = np.array([True, False, False, True])
    for bad in (-0.01, math.nan, math.inf):
        with pytest.raises(InvalidInputError, match="swing clearance must be a height >= 0"):
            swing_lift(stance, bad, 3)
    with pytest.raises(InvalidInputError, match="at least 1 frame"):
        swing_lift(stance, 0.02, 0)


@given(st.lists(st.booleans(), max_size=60))
def test_phases_are_the_runs_of_the_mask(values: list[bool]) -> None:
    mask = np.array(values, dtype=bool)
    runs = phases(mask)
    assert sum(b - a for a, b, _ in runs) == mask.size
    assert (runs[0][0] if runs else 0) == 0
    for k, (a, b, on) in enumerate(runs):
        assert a < b and (mask[a:b] == on).all()
        if k + 1 < len(runs):
            assert runs[k + 1][0] == b and runs[k + 1][2] != on


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("height", 0.0),
        ("height", -0.05),
        ("height", math.nan),
        ("speed", 0.0),
        ("speed", math.inf),
        ("min_phase", -0.1),
        ("min_phase", math.nan),
        ("ground_percentile", -1.0),
        ("ground_percentile", 50.0),
        ("ground_percentile", math.nan),
    ],
)
def test_stance_params_refuse_bad_values(field: str, value: float) -> None:
    with pytest.raises(InvalidInputError, match=f"StanceParams.{field}"):
        StanceParams(**{field: value})


def test_stance_needs_the_feet() -> None:
    keypoints = {k: v for k, v in _standing_keypoints(20).items() if k not in ("left_toe", "right_ankle")}
    demo = Demonstration.from_arrays(np.arange(20) / FPS, keypoints, source="no feet")
    with pytest.raises(InvalidInputError, match="has no left_toe, right_ankle"):
        detect_stance(demo)


# -- targets on the bundled clip -------------------------------------------------------------------------------
@cache
def soles(name: str) -> dict[str, np.ndarray]:
    """Per foot, the sole's corners relative to the ankle point, world axes, at the neutral posture."""
    r = robot(name)
    data = r.model.createData()
    pin.framesForwardKinematics(r.model, data, r.q_neutral)
    out = {}
    for side, foot in robot_feet(r).items():
        corners = foot.p_world_sole(data.oMf[foot.frame_id])
        out[side] = corners - data.oMf[foot.ankle_frame_id].translation
    return out


@cache
def targets(name: str) -> BodyTargets:
    return body_targets(clip(), robot(name), soles(name))


@pytest.mark.parametrize("name", LEGGED)
def test_targets_turn_about_z_and_keep_stance_feet_locked_on_the_floor(name: str) -> None:
    r, demo, tg = robot(name), clip(), targets(name)
    T = demo.n_frames
    R = tg.R_world_base
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), (T, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(R[:, :, 2], np.tile([0.0, 0.0, 1.0], (T, 1)), atol=1e-12)  # upright
    assert tg.scale == pytest.approx(
        np.mean([r.legs[s].upper_arm_length + r.legs[s].forearm_length for s in SIDES]) / leg_length(demo)
    )
    stance = detect_stance(demo)
    assert all((tg.stance[s] == stance[s]).all() for s in SIDES)
    assert all(tg.stance[s].any() and not tg.stance[s].all() for s in SIDES)  # the clip steps
    for side in SIDES:
        height = -soles(name)[side][:, 2].min()
        p = tg.p_world_ankle[side]
        assert (p[:, 2] >= height - 1e-12).all()  # never below a flat sole on the floor
        for a, b, on in phases(tg.stance[side]):
            if on:
                np.testing.assert_allclose(p[a:b], np.tile([*p[a, :2], height], (b - a, 1)), atol=1e-12)
        np.testing.assert_allclose(tg.p_base_ankle(side), np.einsum("tji,tj->ti", R, p - tg.p_world_base))
        # the wanted sole normal is a unit vector, up in stance
        n = tg.n_world_sole[side]
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(n[tg.stance[side]], np.tile([0.0, 0.0, 1.0], (int(tg.stance[side].sum()), 1)))
        np.testing.assert_allclose(tg.n_base_sole(side)[:, 2], n[:, 2], atol=1e-12)  # a turn about z


@pytest.mark.parametrize("name", LEGGED)
def test_targets_scale_the_hips_and_lower_the_pelvis_only_to_reach(name: str) -> None:
    r, demo, tg = robot(name), clip(), targets(name)
    hips = 0.5 * (demo["left_hip"] + demo["right_hip"])
    hip_centre = 0.5 * (r.legs["left"].shoulder + r.legs["right"].shoulder)
    robot_hips = tg.p_world_base + np.einsum("tij,j->ti", tg.R_world_base, hip_centre)
    z_ankle = float(np.mean([-soles(name)[s][:, 2].min() for s in SIDES]))
    ground = demonstrator_ground(demo)["ankle"]
    # origin: the floor under the first frame's hips; heights: above the ankle heights, scaled
    np.testing.assert_allclose(robot_hips[:, :2], tg.scale * (hips[:, :2] - hips[0, :2]), atol=1e-12)
    np.testing.assert_allclose(robot_hips[:, 2] + tg.lowered, z_ankle + tg.scale * (hips[:, 2] - ground), atol=1e-12)
    assert (tg.lowered >= 0.0).all() and tg.lowered.max() < 0.05
    for side in SIDES:
        leg = r.legs[side]
        hip = tg.p_world_base + np.einsum("tij,j->ti", tg.R_world_base, leg.shoulder)
        d = np.linalg.norm(tg.p_world_ankle[side] - hip, axis=1)
        # every ankle target is within the leg's reach (the knee within its limits): its IK has a solution
        knee = np.linspace(leg.lower[3], leg.upper[3], 721)
        q = np.zeros((knee.size, 4))
        q[:, 3] = knee
        ankle, _ = leg.forward_fast(q)
        reach = np.linalg.norm(ankle - leg.shoulder, axis=1)
        assert (d <= reach.max() + 1e-9).all() and (d >= reach.min() - 1e-9).all()
        assert not tg.out_of_reach[side].any()  # the clip's steps are not wider than any robot's legs


def test_targets_do_not_depend_on_where_the_clip_stands() -> None:
    demo = clip()
    moved = Demonstration.from_arrays(demo.time, {k: v + np.array([3.0, -2.0, 0.4]) for k, v in demo.keypoints.items()})
    a, b = targets("hoap"), body_targets(moved, robot("hoap"), soles("hoap"))
    np.testing.assert_allclose(b.p_world_base, a.p_world_base, atol=1e-9)
    for side in SIDES:
        np.testing.assert_allclose(b.p_world_ankle[side], a.p_world_ankle[side], atol=1e-9)
        np.testing.assert_allclose(b.p_base_knee[side], a.p_base_knee[side], atol=1e-9)


def test_targets_need_legs() -> None:
    demo = clip()
    arms_only = Demonstration.from_arrays(demo.time, {k: v for k, v in demo.keypoints.items() if k in KEYPOINTS})
    with pytest.raises(InvalidInputError, match=", ".join(LEG_KEYPOINTS)):
        body_targets(arms_only, robot("hoap"), soles("hoap"))
    with pytest.raises(InvalidInputError, match="has no legs"):
        body_targets(demo, robot("icub"), soles("hoap"))


# -- the batched first pass ----------------------------------------------------------------------------------
def _leg_paths(name: str) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The legs' ankle targets (chain frame) and wanted swivels of :func:`clip`, as the whole body makes them."""
    r = robot(name)
    data = r.model.createData()
    pin.framesForwardKinematics(r.model, data, r.q_neutral)
    soles = {}
    for side, foot in robot_feet(r).items():
        M = data.oMf[foot.frame_id]
        soles[side] = foot.p_foot_sole @ M.rotation.T + M.translation - data.oMf[foot.ankle_frame_id].translation
    targets = body_targets(clip(), r, soles)
    legs = legs_view(r).arms
    paths = {side: targets.p_base_ankle(side) @ R_CHAIN_WORLD.T for side in SIDES}
    wanted = {
        side: elbow_swivel(targets.p_base_knee[side] @ R_CHAIN_WORLD.T, paths[side] - legs[side].shoulder)
        for side in SIDES
    }
    return paths, wanted


@pytest.mark.parametrize("name", ["g1", "talos", "hoap"])
@pytest.mark.parametrize("step", [0.05, 0.01])
def test_track_batched_is_the_selectors_track(name: str, step: float) -> None:
    """The batched first pass picks what the selector picks frame by frame: the same statuses, swivels and
    offsets, the same poses (g1's offset legs: within their refinement's tolerance), with the swivel cap at
    the whole body's rate and at a tight one (most frames capped)."""
    r = robot(name)
    view = legs_view(r)
    selector = PoseSelector(view, SelfCollision.build(view, margin=0.005), lower_elbow=False, max_swivel_step=step)
    paths, wanted = _leg_paths(name)
    T = next(iter(paths.values())).shape[0]
    rest = np.tile(r.q_neutral, (T, 1))
    rest[:, r.arms["left"].q_index[0]] = np.linspace(-0.5, 0.5, T)  # the rest is carried frame by frame
    expected = selector.track(paths, r.q_neutral, swivels=wanted, rest=rest)
    got = track_batched(selector, paths, r.q_neutral, wanted, rest)
    np.testing.assert_allclose(got.q, expected.q, atol=1e-9)
    for side in SIDES:
        np.testing.assert_array_equal(got.status[side], expected.status[side], err_msg=side)
        np.testing.assert_allclose(got.swivel[side], expected.swivel[side], atol=1e-9, err_msg=side)
        np.testing.assert_allclose(got.offset[side], expected.offset[side], atol=1e-9, err_msg=side)


@pytest.mark.parametrize("name", LEGGED)
def test_foot_placements_are_pinocchios(name: str) -> None:
    """The feet at any ankle angles from the geometry of one pass with the ankles at 0 (products of
    exponentials, vectorised) are where Pinocchio puts them, for random legs and bases."""
    r = robot(name)
    rng = np.random.default_rng(5)
    T = 40
    Q = _random_legs(r, "left", T, rng)
    Q[:, r.legs["right"].q_index] = rng.uniform(-0.5, 0.5, (T, 4))
    Q[:, :3] = rng.normal(size=(T, 3))
    geometry = ankle_geometry(r, chains(name), Q)
    data = r.model.createData()
    for side, chain in chains(name).items():
        q_ankle = rng.uniform(chain.lower, chain.upper, (T, 2))
        R, p = foot_placements(geometry[side], q_ankle)
        for t in range(T):
            q = Q[t].copy()
            q[chain.q_index] = q_ankle[t]
            pin.framesForwardKinematics(r.model, data, q)
            np.testing.assert_allclose(R[t], data.oMf[chain.foot_frame_id].rotation, atol=1e-12)
            np.testing.assert_allclose(p[t], data.oMf[chain.foot_frame_id].translation, atol=1e-12)


def test_base_quaternions_are_pinocchios_and_continuous() -> None:
    """The base's quaternions are ``pin.Quaternion``'s up to the sign, and the sign never flips between frames."""
    rng = np.random.default_rng(2)
    yaw = np.cumsum(rng.normal(0.0, 0.5, 500))
    R = np.stack([_rot(np.array([0.0, 0.0, 1.0]), a) for a in yaw])
    axes = rng.normal(size=(300, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    R = np.concatenate([R, np.stack([_rot(w, a) for w, a in zip(axes, rng.uniform(-3.0, 3.0, 300), strict=True)])])
    q = _quaternions(R)
    for t in range(R.shape[0]):
        ref = pin.Quaternion(R[t]).coeffs()
        assert min(np.abs(q[t] - ref).max(), np.abs(q[t] + ref).max()) < 1e-15
    assert (np.einsum("ti,ti->t", q[1:], q[:-1]) >= 0.0).all()
