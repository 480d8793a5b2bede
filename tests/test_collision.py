"""The self-collision checker (003 App. B): pair selection, exactness, conservative shapes, margin, speed.

Real models throughout, no mocks: every bundled robot, its URDF collision geometry (or its spec's capsules)
and its SRDF. ``simple_humanoid``'s URDF has collision geometry only on its base: without the capsules of
its spec the checker refuses it (if the spec ever lacks them, the tests give it capsules of their own).
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from collections.abc import Callable

import coal
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import kinretarget as kr
from kinretarget.collision import (
    CollisionPair,
    SelfCollision,
    Shapes,
    fit_capsule,
    sample_configurations,
    shape_points,
)
from kinretarget.errors import InvalidInputError, RobotModelError, UnknownNameError
from kinretarget.specs import CapsuleSpec

SIMPLE_CAPSULES = (
    CapsuleSpec(link="WAIST_LINK2", to="torso", radius=0.12),
    CapsuleSpec(link="LARM_LINK2", to="LARM_LINK3", radius=0.04),
    CapsuleSpec(link="LARM_LINK4", to="LARM_LINK5", radius=0.035),
    CapsuleSpec(link="RARM_LINK2", to="RARM_LINK3", radius=0.04),
    CapsuleSpec(link="RARM_LINK4", to="RARM_LINK5", radius=0.035),
)
CHECKED = kr.list_robots()
N_RANDOM = 200


# -- fixtures ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def robot_of(robots: dict[str, kr.Robot]) -> Callable[[str], kr.Robot]:
    cache = dict(robots)
    spec = robots["simple_humanoid"].spec
    if not spec.collision.capsules:
        spec = dataclasses.replace(spec, collision=dataclasses.replace(spec.collision, capsules=SIMPLE_CAPSULES))
        cache["simple_humanoid"] = kr.Robot.from_spec(spec)
    return cache.__getitem__


@pytest.fixture(scope="module")
def checker(robot_of: Callable[[str], kr.Robot]) -> Callable[..., SelfCollision]:
    cache: dict[tuple[str, Shapes, float | None], SelfCollision] = {}

    def get(name: str, shapes: Shapes = Shapes.MESH, margin: float | None = 0.0) -> SelfCollision:
        key = (name, shapes, margin)
        if key not in cache:
            cache[key] = SelfCollision.build(robot_of(name), shapes, margin=margin)
        return cache[key]

    return get


def arm_links(robot: kr.Robot, side: str) -> set[str]:
    """Names of the frames moved by the arm's first shoulder joint (computed here independently)."""
    first = robot.arms[side].joint_ids[0]
    model = robot.model
    return {f.name for f in model.frames if first in list(model.supports[f.parentJoint])}


def srdf_disabled(robot: kr.Robot) -> set[frozenset[str]]:
    if not robot.spec.collision.srdf:
        return set()
    root = ET.parse(robot.spec.resolve(robot.spec.collision.srdf)).getroot()
    return {frozenset((e.get("link1", ""), e.get("link2", ""))) for e in root.iter("disable_collisions")}


def hand_in_torso(robot: kr.Robot, checker: SelfCollision) -> tuple[np.ndarray, list[tuple[str, str]]]:
    """A configuration whose left wrist is driven (by the IK) into the torso, and its left-arm contacts.

    Targets: the point midway between the shoulders, slightly forward, lowered by a fraction of the reach.
    In-limit solutions are preferred; the forward kinematics must reach the target.
    """
    left, right = robot.arms["left"], robot.arms["right"]
    mid = 0.5 * (left.shoulder + right.shoulder)
    reach = left.upper_arm_length + left.forearm_length
    links = arm_links(robot, "left")
    found: list[tuple[bool, np.ndarray, list[tuple[str, str]]]] = []
    for down in (0.35, 0.25, 0.0):
        target = mid + np.array([0.05 * reach, 0.0, -down * reach])
        sol = left.solve(target)
        wrist, _ = left.forward(sol.q)
        assert np.linalg.norm(wrist - target) < 1e-6  # FK of the IK answer reaches the target
        q = left.configuration(sol.q)
        contacts = [p for p in checker.colliding_pairs(q, "left") if p[0] in links and p[1] not in links]
        if contacts:
            found.append((bool(sol.within_limits), q, contacts))
    assert found, f"{robot.name}: no IK target inside the torso makes the left arm collide"
    found.sort(key=lambda f: not f[0])  # in-limit first
    return found[0][1], found[0][2]


# -- building ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", CHECKED)
@pytest.mark.parametrize("shapes", list(Shapes))
def test_neutral_posture_is_collision_free(
    name: str, shapes: Shapes, robot_of: Callable[[str], kr.Robot], checker: Callable[..., SelfCollision]
) -> None:
    robot = robot_of(name)
    for margin in (0.0, None):  # zero and the spec's margin
        c = checker(name, shapes, margin)
        q0 = robot.q_neutral
        assert not c.in_collision(q0)
        assert all(not c.arm_in_collision(side, q0) for side in robot.arms)
        assert c.colliding_pairs(q0) == []
        assert c.clearance(q0) >= -1e-6  # every pair beyond its margin (pairs near at neutral: their own)
        assert c.min_distance(q0) >= min([c.margin, *c.pair_margins.values()]) - 1e-6
        assert c.pairs(), f"{name}: no pair to check"


def test_an_arm_without_collision_geometry_needs_capsules(robots: dict[str, kr.Robot]) -> None:
    spec = robots["simple_humanoid"].spec
    robot = kr.Robot.from_spec(dataclasses.replace(spec, collision=dataclasses.replace(spec.collision, capsules=())))
    # the URDF's only collision geometry is on the base
    assert {robot.model.names[o.parentJoint] for o in robot.collision_model.geometryObjects} == {"root_joint"}
    with pytest.raises(RobotModelError, match="capsules"):
        SelfCollision.build(robot)


def test_human_capsules_detect_a_hand_in_torso(checker: Callable[..., SelfCollision]) -> None:
    c = checker("human", Shapes.MESH, None)
    geometry = c.robot.collision_model.geometryObjects
    assert len(geometry) == len(c.robot.spec.collision.capsules) == 14
    assert all(isinstance(o.geometry, coal.Capsule) for o in geometry)
    q, contacts = hand_in_torso(c.robot, c)
    torso = {"middle_pelvis", "middle_abdomen", "middle_thorax"}
    assert any(a in {"left_hand", "left_lowerarm"} and b in torso for a, b in contacts)
    assert c.arm_in_collision("left", q) and c.in_collision(q)


@pytest.mark.parametrize("name", CHECKED)
def test_hand_driven_into_the_torso_collides(
    name: str, robot_of: Callable[[str], kr.Robot], checker: Callable[..., SelfCollision]
) -> None:
    robot = robot_of(name)
    exact = checker(name, Shapes.MESH, 0.0)
    q, contacts = hand_in_torso(robot, exact)
    assert exact.in_collision(q) and exact.arm_in_collision("left", q)
    assert exact.min_distance(q, "left") <= 1e-9
    # the contacts name a left-arm link against the body, not another left-arm link
    assert all(a in arm_links(robot, "left") for a, _ in contacts)
    for shapes in (Shapes.CONVEX, Shapes.CAPSULE):  # the approximations see it too
        assert checker(name, shapes, 0.0).arm_in_collision("left", q)


# -- pair selection ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", CHECKED)
def test_pairs_join_an_arm_to_a_non_adjacent_link(
    name: str, robot_of: Callable[[str], kr.Robot], checker: Callable[..., SelfCollision]
) -> None:
    robot = robot_of(name)
    model = robot.model
    objects = robot.collision_model.geometryObjects
    c = checker(name, Shapes.MESH, None)
    links = {side: arm_links(robot, side) for side in robot.arms}
    disabled = srdf_disabled(robot)
    every = set(c.pairs())
    assert len(every) == len(c.pairs())  # no duplicate
    assert every == set().union(*(set(c.pairs(side)) for side in robot.arms))
    for side in robot.arms:
        for p in c.pairs(side):
            assert isinstance(p, CollisionPair)
            a, b = objects[p.geom_a], objects[p.geom_b]
            assert model.frames[a.parentFrame].name == p.link_a and model.frames[b.parentFrame].name == p.link_b
            assert p.link_a in links[side] or p.link_b in links[side]  # the pair involves this arm
            ja, jb = a.parentJoint, b.parentJoint
            assert ja != jb and model.parents[ja] != jb and model.parents[jb] != ja  # not adjacent
            assert frozenset((p.link_a, p.link_b)) not in disabled  # not SRDF-disabled
            if p.link_a in links[side] and p.link_b in links[side]:
                # same-arm pairs only across the arm's joints (the hand against the upper arm)
                path = set(model.supports[ja]) ^ set(model.supports[jb])
                assert path & set(robot.arms[side].joint_ids)
    # the pairs with the other arm are in both arms' checks
    if len(robot.arms) == 2:
        cross = {p for p in c.pairs("left") if {p.link_a, p.link_b} & links["right"]}
        assert cross and cross <= set(c.pairs("right"))
    # the same pairs in every mode
    for shapes in (Shapes.CONVEX, Shapes.CAPSULE):
        assert checker(name, shapes, None).pairs() == c.pairs()


@pytest.mark.parametrize("name", CHECKED)
def test_pairs_are_a_subset_of_pinocchios_srdf_filtered_pairs(
    name: str, robot_of: Callable[[str], kr.Robot], checker: Callable[..., SelfCollision]
) -> None:
    robot = robot_of(name)
    geom = robot.collision_model.copy()
    geom.addAllCollisionPairs()
    if robot.spec.collision.srdf:
        pin.removeCollisionPairs(robot.model, geom, str(robot.spec.resolve(robot.spec.collision.srdf)))
    allowed = {frozenset((cp.first, cp.second)) for cp in geom.collisionPairs}
    pairs = checker(name, Shapes.MESH, None).pairs()
    assert {frozenset((p.geom_a, p.geom_b)) for p in pairs} <= allowed
    print(f"\n{name}: {len(pairs)} arm pairs of {len(allowed)} SRDF-filtered pairs of the model")


def test_talos_srdf_disabled_pair_is_absent(robots: dict[str, kr.Robot]) -> None:
    robot = robots["talos"]
    known = frozenset(("arm_left_1_link", "head_1_link"))  # <disable_collisions ... reason="Never"/>
    assert known in srdf_disabled(robot)
    c = SelfCollision.build(robot, Shapes.MESH)
    assert c.removed["srdf"] > 0
    assert known not in {frozenset((p.link_a, p.link_b)) for p in c.pairs()}
    # without the SRDF the pair is checked: it is the SRDF that removes it
    spec = dataclasses.replace(robot.spec, collision=dataclasses.replace(robot.spec.collision, srdf=None))
    bare = SelfCollision.build(kr.Robot.from_spec(spec), Shapes.MESH)
    assert known in {frozenset((p.link_a, p.link_b)) for p in bare.pairs()}
    assert len(bare.pairs()) > len(c.pairs())


def test_icub_notes_say_its_srdf_removed_nothing(checker: Callable[..., SelfCollision]) -> None:
    c = checker("icub", Shapes.MESH, None)
    assert c.removed["srdf"] == 0
    note = [n for n in c.notes if "SRDF" in n]
    assert len(note) == 1 and "removed nothing" in note[0] and "lf_hipassembly" in note[0]


def test_neutral_contacts_are_removed_and_noted(robot_of: Callable[[str], kr.Robot]) -> None:
    # simple_humanoid's arm links overlap its body at the neutral posture: permanent contacts of the model
    robot = robot_of("simple_humanoid")
    c = SelfCollision.build(robot, Shapes.MESH, margin=0.0)
    assert c.removed["neutral"] == 12 and not c.pair_margins
    assert any("permanent contacts" in n for n in c.notes)
    assert not c.in_collision(robot.q_neutral)


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_pairs_near_at_neutral_keep_a_share_of_their_distance_as_margin(
    name: str, robot_of: Callable[[str], kr.Robot]
) -> None:
    # a margin larger than some neutral gaps (G1's shoulders 9-14 mm from its torso) keeps those pairs,
    # each with its spec's share of its gap (half by default), instead of dropping them from the check
    robot = robot_of(name)
    small = SelfCollision.build(robot, Shapes.CONVEX, margin=0.0)
    big = SelfCollision.build(robot, Shapes.CONVEX, margin=0.05)
    assert big.pairs() == small.pairs() and big.removed["neutral"] == small.removed["neutral"] == 0
    assert big.pair_margins, f"{name}: no pair within 5 cm at the neutral posture"
    gaps = dict(SelfCollision.build(robot, Shapes.MESH, margin=0.0).pair_distances(robot.q_neutral))
    for pair, m in big.pair_margins.items():
        assert 0.0 <= m < 0.05 and m == pytest.approx(gaps[pair] * robot.spec.collision.near_share, abs=1e-9)
    assert not big.in_collision(robot.q_neutral) and big.clearance(robot.q_neutral) > 0.0
    # every other pair keeps the full margin: the clearance is the distance beyond it
    far = [(p, d) for p, d in big.pair_distances(robot.q_neutral) if p not in big.pair_margins]
    assert min(d for _, d in far) >= 0.05


# -- conservative approximations ------------------------------------------------------------------------
@pytest.mark.parametrize("name", CHECKED)
def test_convex_and_capsule_are_conservative(
    name: str, robot_of: Callable[[str], kr.Robot], checker: Callable[..., SelfCollision]
) -> None:
    """Every MESH collision is a CONVEX and a CAPSULE collision, configuration by configuration and pair by pair."""
    robot = robot_of(name)
    Q = sample_configurations(robot, N_RANDOM, seed=3)
    exact = checker(name, Shapes.MESH, 0.0)
    convex = checker(name, Shapes.CONVEX, 0.0)
    capsule = checker(name, Shapes.CAPSULE, 0.0)
    e = exact.in_collision_batch(Q)
    v = convex.in_collision_batch(Q)
    c = capsule.in_collision_batch(Q)
    assert not np.any(e & ~v), f"{name}: {np.sum(e & ~v)} MESH collisions missed by CONVEX"
    assert not np.any(e & ~c), f"{name}: {np.sum(e & ~c)} MESH collisions missed by CAPSULE"
    for q in Q[e]:
        hits = set(exact.colliding_pairs(q))
        assert hits <= set(convex.colliding_pairs(q))
        assert hits <= set(capsule.colliding_pairs(q))
    print(f"\n{name}: of {N_RANDOM} random configurations MESH {e.sum()}, CONVEX {v.sum()}, CAPSULE {c.sum()} collide")


@pytest.mark.parametrize("name", CHECKED)
def test_fitted_capsules_contain_every_vertex(name: str, robot_of: Callable[[str], kr.Robot]) -> None:
    for obj in robot_of(name).collision_model.geometryObjects:
        points = shape_points(obj.geometry)
        if points is None:
            continue
        radius, length, placement = fit_capsule(points)
        local = (points - placement.translation) @ placement.rotation  # into the capsule frame
        h = 0.5 * length
        nearest = np.stack([np.zeros(len(local)), np.zeros(len(local)), np.clip(local[:, 2], -h, h)], axis=1)
        assert np.linalg.norm(local - nearest, axis=1).max() <= radius + 1e-12, obj.name


def test_fit_capsule_of_a_segment_and_a_box() -> None:
    radius, length, _ = fit_capsule(np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.3]]))
    assert radius == pytest.approx(0.0, abs=1e-5) and length == pytest.approx(2.0, abs=1e-5)
    box = shape_points(coal.Box(0.1, 0.1, 0.6))
    assert box is not None
    radius, length, placement = fit_capsule(box)
    assert abs(placement.rotation[:, 2] @ [0.0, 0.0, 1.0]) == pytest.approx(1.0)  # along the long side
    assert radius == pytest.approx(np.hypot(0.05, 0.05), abs=1e-5)
    with pytest.raises(InvalidInputError):
        fit_capsule(np.zeros((0, 3)))


# -- margin -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", CHECKED)
def test_margin_counts_near_misses_as_collisions(
    name: str, robot_of: Callable[[str], kr.Robot], checker: Callable[..., SelfCollision]
) -> None:
    robot = robot_of(name)
    margin = 0.01
    for shapes in (Shapes.MESH, Shapes.CAPSULE):
        wide = checker(name, shapes, margin)
        zero = checker(name, shapes, 0.0)
        q_in, _ = hand_in_torso(robot, checker(name, Shapes.MESH, 0.0))
        q_out = robot.q_neutral
        assert wide.clearance(q_out) >= -1e-6 and wide.in_collision(q_in)

        def d(t: float, wide: SelfCollision = wide, q_in: np.ndarray = q_in, q_out: np.ndarray = q_out) -> float:
            return wide.clearance(q_out + t * (q_in - q_out)) + margin

        lo, hi = 0.0, 1.0  # d(lo) >= margin, d(hi) <= 0: bisect to a distance inside (0, margin)
        for _ in range(60):
            t = 0.5 * (lo + hi)
            dt = d(t)
            if 0.2 * margin < dt < 0.8 * margin:
                break
            lo, hi = (t, hi) if dt >= 0.8 * margin else (lo, t)
        assert 0.2 * margin < dt < 0.8 * margin, f"{name}: no configuration at a distance inside the margin"
        q = q_out + t * (q_in - q_out)
        assert wide.in_collision(q), f"{name} {shapes.name}: {dt:.4f} m < margin {margin} m is not a collision"
        # the pairs reported are exactly those closer than their margin
        distances = [(p, dist - wide.pair_margins.get(p, margin)) for p, dist in wide.pair_distances(q)]
        hits = set(wide.colliding_pairs(q))
        assert {(p.link_a, p.link_b) for p, slack in distances if slack < -1e-6} <= hits
        assert hits <= {(p.link_a, p.link_b) for p, slack in distances if slack < 1e-6}
        if shapes is Shapes.MESH:
            # with margin 0 none of these pairs collides (the margin-0 checker may check a few more pairs:
            # fewer near-contacts at neutral are removed)
            assert not set(zero.colliding_pairs(q)) & {(p.link_a, p.link_b) for p in wide.pairs()}
            if zero.pairs() == wide.pairs():
                assert not zero.in_collision(q)


# -- queries ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", CHECKED)
@pytest.mark.parametrize("shapes", list(Shapes))
def test_batch_equals_single_calls(
    name: str, shapes: Shapes, robot_of: Callable[[str], kr.Robot], checker: Callable[..., SelfCollision]
) -> None:
    robot = robot_of(name)
    c = checker(name, shapes, None)
    Q = sample_configurations(robot, 60, seed=11)
    single = np.array([c.in_collision(q) for q in Q])
    for threads in (1, 2):
        assert np.array_equal(c.in_collision_batch(Q, threads=threads), single)
    any_arm = np.zeros(len(Q), dtype=bool)
    for side in robot.arms:
        arm = np.array([c.arm_in_collision(side, q) for q in Q])
        assert np.array_equal(c.in_collision_batch(Q, side=side), arm)
        # the unchecked hot-loop queries give the same answers, one row or many
        one, many = c.arm_query(side), c.arm_query_batch(side)
        assert np.array_equal(np.array([one(np.ascontiguousarray(q)) for q in Q]), arm)
        assert np.array_equal(many(np.ascontiguousarray(Q)), arm)
        # an arm collides iff it has a colliding pair; the robot iff an arm does
        assert np.array_equal(arm, np.array([bool(c.colliding_pairs(q, side)) for q in Q]))
        any_arm |= arm
    assert np.array_equal(single, any_arm)


def test_exact_mesh_pairs_are_checked_last_with_the_same_answers(
    robot_of: Callable[[str], kr.Robot], checker: Callable[..., SelfCollision]
) -> None:
    # iCub's hull checker keeps 5 pairs as exact meshes (their hulls touch at neutral): yes/no checks test
    # them only where the hulls found nothing, and must answer as if every pair were tested
    robot, c = robot_of("icub"), checker("icub", Shapes.CONVEX, None)
    mesh = {(p.link_a, p.link_b) for p, shapes in c.fallback.items() if shapes is Shapes.MESH}
    assert len(mesh) == 5
    Q = sample_configurations(robot, 600, seed=5)
    hits = [set(c.colliding_pairs(q)) for q in Q]  # every pair tested, no stages
    decided_by_meshes = [i for i, h in enumerate(hits) if h and h <= mesh]
    assert len(decided_by_meshes) >= 10, "the sample must exercise the second stage"
    expected = np.array([bool(h) for h in hits])
    assert np.array_equal(c.in_collision_batch(Q), expected)
    assert np.array_equal(c.in_collision_batch(Q, threads=1), expected)
    assert np.array_equal(np.array([c.in_collision(q) for q in Q]), expected)


def test_invalid_inputs_are_refused(checker: Callable[..., SelfCollision]) -> None:
    c = checker("hoap", Shapes.CAPSULE, None)
    nq = c.robot.model.nq
    for bad in (np.zeros(nq - 1), np.zeros((2, nq)), [0.0] * (nq + 1), "q"):
        with pytest.raises(InvalidInputError):
            c.in_collision(bad)  # type: ignore[arg-type]
    q = c.robot.q_neutral.copy()
    q[-1] = np.nan
    with pytest.raises(InvalidInputError, match="NaN"):
        c.arm_in_collision("left", q)
    with pytest.raises(InvalidInputError):
        c.in_collision_batch(np.zeros(nq))
    with pytest.raises(InvalidInputError):
        c.in_collision_batch(np.zeros((3, nq + 2)))
    with pytest.raises(UnknownNameError):
        c.arm_in_collision("middle", c.robot.q_neutral)
    with pytest.raises(InvalidInputError):
        SelfCollision.build(c.robot, Shapes.MESH, margin=-0.01)
    with pytest.raises(InvalidInputError):
        SelfCollision.build(c.robot, "mesh")  # type: ignore[arg-type]
    assert c.in_collision(list(c.robot.q_neutral)) is False  # a list is fine


def test_exact_is_meshes_with_zero_margin(robots: dict[str, kr.Robot]) -> None:
    c = SelfCollision.exact(robots["hoap"])
    assert c.shapes is Shapes.MESH and c.margin == 0.0 and not c.fallback
    assert SelfCollision.build(robots["hoap"]).margin == robots["hoap"].spec.collision.margin


@settings(max_examples=200, deadline=None)
@given(axis=st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda v: float(np.linalg.norm(v)) > 1e-3))
def test_rotation_onto_z_is_exact_along_any_axis(axis: tuple[float, float, float]) -> None:
    from kinretarget.robots import rotation_onto_z

    a = np.asarray(axis)
    R = rotation_onto_z(a)
    np.testing.assert_allclose(R[:, 2], a / np.linalg.norm(a), rtol=0, atol=4e-16)
    np.testing.assert_allclose(R.T @ R, np.eye(3), rtol=0, atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)


def test_rotation_onto_z_near_minus_z() -> None:
    """Where Quaternion.FromTwoVectors lost 2e-7 rad (the icub capsule that let a vertex out)."""
    from kinretarget.robots import rotation_onto_z

    a = np.array([1e-9, -2e-9, -1.0])
    np.testing.assert_allclose(rotation_onto_z(a)[:, 2], a / np.linalg.norm(a), rtol=0, atol=4e-16)


def test_batch_checks_take_their_threads_from_omp_num_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    import os

    from kinretarget.collision import default_threads

    monkeypatch.setenv("OMP_NUM_THREADS", "1")  # what a Dask worker of retarget-batch sets
    assert default_threads() == 1
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert default_threads() == 3
    for unset in ("", "0", "two"):
        monkeypatch.setenv("OMP_NUM_THREADS", unset)
        assert default_threads() == len(os.sched_getaffinity(0))


@pytest.mark.parametrize("name", ["g1", "talos"])
def test_a_query_of_the_pairs_a_joint_moves(name: str, robot_of: Callable[[str], kr.Robot]) -> None:
    # the wrist's query (body/hands.py): exactly the colliding pairs with a geometry the wrist joint moves
    from kinretarget.body.wrists import wrist_chain

    robot = robot_of(name)
    c = SelfCollision.build(robot)
    chain = wrist_chain(robot, "left")
    assert chain is not None
    joint = robot.model.getJointId(chain.names[0])
    moved = {
        str(robot.model.frames[o.parentFrame].name)
        for o in robot.collision_model.geometryObjects
        if joint in list(robot.model.supports[o.parentJoint])
    }
    Q = sample_configurations(robot, 200, seed=5)
    got = c.arm_query_batch("left", moved_by=joint)(np.ascontiguousarray(Q))
    want = np.array([any(a in moved or b in moved for a, b in c.colliding_pairs(q, "left")) for q in Q])
    full = np.array([c.arm_in_collision("left", q) for q in Q])
    assert np.array_equal(got, want)
    assert want.any() and (full & ~want).any()  # some hits are the wrist's, some are not
    assert np.array_equal(c.arm_query_batch("left", moved_by=joint)(np.ascontiguousarray(Q)), got)  # kept
    elbow = c.arm_query_batch("left", moved_by=chain.elbow)(np.ascontiguousarray(Q))
    assert np.all(elbow >= got) and (elbow & ~got).any()  # kept by joint: the elbow moves the forearm too
