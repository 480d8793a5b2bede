"""Clearance tables (``kinretarget.clearance``): the bound they rest on, and the same answers as coal.

Real models: example-robot-data's PR2 (four exact-mesh pairs per arm under its hull checker, loaded as a
user would) and the bundled iCub (its exact-mesh fallback pairs).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import kinretarget as kr
from kinretarget.clearance import PairTable
from kinretarget.collision import SelfCollision, Shapes, sample_configurations
from kinretarget.specs import example_robot_data_share


@pytest.fixture(scope="module")
def pr2() -> tuple[kr.Robot, SelfCollision]:
    urdf = example_robot_data_share() / "example-robot-data/robots/pr2_description/urdf/pr2.urdf"
    proposals = kr.propose_arms(urdf)
    robot = kr.Robot.from_urdf(urdf, arms={side: p.spec for side, p in proposals.items()}, name="pr2")
    return robot, SelfCollision.build(robot)


@pytest.fixture(scope="module")
def icub(robots: dict[str, kr.Robot]) -> tuple[kr.Robot, SelfCollision]:
    return robots["icub"], SelfCollision.build(robots["icub"], Shapes.CONVEX)


def late_tables(checker: SelfCollision, side: str) -> list[PairTable]:
    stages = checker._checkers[side]._stages
    assert stages is not None, "the checker must keep exact-mesh pairs for last"
    return [t for t in stages[1].tables if t is not None]


def arm_configurations(robot: kr.Robot, side: str, n: int, seed: int) -> np.ndarray:
    """``n`` configurations with the arm's four joints uniform in their limits, the rest at neutral
    (what a grid build checks)."""
    Q = np.tile(robot.q_neutral, (n, 1))
    arm = robot.arms[side]
    Q[:, arm.q_index] = np.random.default_rng(seed).uniform(arm.lower, arm.upper, size=(n, 4))
    return Q


def exact_distance(table: PairTable, q: np.ndarray) -> float:
    data, geom_data = table.model.createData(), table.geom_model.createData()
    pin.updateGeometryPlacements(table.model, data, table.geom_model, geom_data, q)
    return float(pin.computeDistance(table.geom_model, geom_data, 0).min_distance)


def flat_answers(checker: SelfCollision, side: str, Q: np.ndarray) -> np.ndarray:
    """Every pair of the arm tested at each configuration (no stages, no tables)."""
    return np.array([bool(checker.colliding_pairs(q, side)) for q in Q])


def test_pr2_tables_every_exact_mesh_pair_on_two_joints(pr2: tuple[kr.Robot, SelfCollision]) -> None:
    _, checker = pr2
    for side in ("left", "right"):
        stages = checker._checkers[side]._stages
        assert stages is not None
        assert len(stages[1].pairs) == 4
        assert sum(t is not None for t in stages[1].tables) == 4
        tables = late_tables(checker, side)
        assert len(tables) == 4
        for t in tables:
            assert len(t.axes) in (1, 2), f"a table spans one or two joints, not {len(t.axes)}"
            assert min(a.rate for a in t.axes) > 0.0 and min(a.n for a in t.axes) >= 2
            # the finest table moves a point at most 2 mm per joint between a configuration and its node,
            # unless that took more nodes than a table may have
            nodes = math.prod(a.n for a in t.axes)
            slack = max(a.rate * a.step / 2.0 for a in t.axes)
            assert slack <= 2e-3 + 1e-12 or 4096 < nodes <= 8192, f"{nodes} nodes, {slack} m a half step"


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scale=st.floats(1e-4, 0.3))
def test_the_distance_moves_no_faster_than_the_rates(
    pr2: tuple[kr.Robot, SelfCollision], seed: int, scale: float
) -> None:
    # the bound every certificate rests on: between any two configurations, each pair's distance changes by
    # at most sum_j R_j |dq_j| (a wrong rate, axis or chain length breaks it for some pair)
    robot, checker = pr2
    rng = np.random.default_rng(seed)
    q = sample_configurations(robot, 1, seed=rng)[0]
    tables = late_tables(checker, "left") + late_tables(checker, "right")
    assert len(tables) == 8, "PR2's two arms table four exact-mesh pairs each"
    for table in tables:
        q2 = q.copy()
        moved = 0.0
        for a in table.axes:
            step = scale * rng.standard_normal()
            if a.continuous:
                angle = math.atan2(q[a.idx_q + 1], q[a.idx_q]) + step
                q2[a.idx_q], q2[a.idx_q + 1] = math.cos(angle), math.sin(angle)
            else:
                q2[a.idx_q] = q[a.idx_q] + step
            moved += a.rate * abs(step)
        change = abs(exact_distance(table, q2) - exact_distance(table, q))
        name = table.geom_model.geometryObjects[0].name
        assert change <= moved + 1e-9, f"{name}: the distance changed {change} m, the bound {moved} m"


def test_pr2_staged_tabled_checks_answer_as_every_pair_tested(pr2: tuple[kr.Robot, SelfCollision]) -> None:
    robot, checker = pr2
    for Q in (arm_configurations(robot, "left", 500, seed=2), sample_configurations(robot, 150, seed=3)):
        expected = flat_answers(checker, "left", Q)
        assert 0.2 < expected.mean() < 0.9, "the sample must hold free and colliding configurations"
        assert np.array_equal(checker.in_collision_batch(Q, side="left"), expected)
        assert np.array_equal(checker.in_collision_batch(Q, side="left", threads=1), expected)
        singles = np.array([checker.arm_in_collision("left", q) for q in Q[:100]])
        assert np.array_equal(singles, expected[:100])


@pytest.mark.parametrize("name", ["pr2", "g1"])
def test_hulls_never_hide_a_mesh_contact_and_spare_exact_checks_on_g1(
    name: str, pr2: tuple[kr.Robot, SelfCollision], robots: dict[str, kr.Robot]
) -> None:
    robot, checker = pr2 if name == "pr2" else (robots["g1"], SelfCollision.build(robots["g1"]))
    stages = checker._checkers["left"]._stages
    assert stages is not None, "the checker must keep exact-mesh pairs for last"
    late = stages[1]
    Q = arm_configurations(robot, "left", 1500, seed=6)
    contacts = 0
    for hull, exact in zip(late._hulls, late._exact, strict=True):
        assert hull is not None, f"every {name} mesh of a late pair has a hull"
        hull_hit = hull.in_collision_batch(Q, 1)
        mesh_hit = np.array([exact.in_collision(q) for q in Q])
        contacts += int(mesh_hit.sum())
        assert not (mesh_hit & ~hull_hit).any(), "the hulls contain the meshes: a mesh contact is a hull contact"
        assert np.array_equal([hull.in_collision(q) for q in Q[:50]], hull_hit[:50])
        if name == "g1":  # its shoulder roll link's hull is off the torso's in over half of the arm's range
            assert (~hull_hit).mean() > 0.5
    assert contacts >= 10, "the sample must hold mesh contacts for this to test anything"


def test_pr2_tables_prove_most_free_configurations_and_never_a_colliding_one(
    pr2: tuple[kr.Robot, SelfCollision],
) -> None:
    robot, checker = pr2
    Q = arm_configurations(robot, "left", 500, seed=4)
    tables = late_tables(checker, "left")
    assert len(tables) == 4, "PR2's left arm tables four exact-mesh pairs"
    for table in tables:
        proven = table.certified_free(Q)
        d = np.array([exact_distance(table, q) for q in Q])
        assert proven.sum() > 50, "the tables must prove configurations for this to test anything"
        assert d[proven].min() > table.margin, "a proven configuration is within the margin"
        # the pairs are 6-32 mm apart where their arm is free: the tables must spare most exact checks there
        far = d > table.margin + 5e-3
        assert far.sum() > 50, "the sample must hold configurations far from the pair"
        assert proven[far].mean() > 0.9, table.geom_model.geometryObjects[0].name
        assert table.computed < 0.5 * sum(math.prod(a.n for a in level.axes) for level in table.levels)


def test_icub_mesh_pairs_answer_as_every_pair_tested(icub: tuple[kr.Robot, SelfCollision]) -> None:
    robot, checker = icub
    tables = late_tables(checker, "left")
    assert tables, "iCub's hull checker keeps exact-mesh pairs on at most two joints"
    Q = np.concatenate([arm_configurations(robot, "left", 400, seed=6), sample_configurations(robot, 200, seed=7)])
    assert np.array_equal(checker.in_collision_batch(Q, side="left"), flat_answers(checker, "left", Q))


def test_a_pair_across_more_than_two_joints_gets_no_table(robots: dict[str, kr.Robot]) -> None:
    robot = robots["talos"]
    model, geom = robot.model, robot.collision_model
    objects = {str(model.frames[o.parentFrame].name): o for o in geom.geometryObjects}
    hand = next(o for name, o in objects.items() if name.startswith("arm_left_7"))
    torso = next(o for name, o in objects.items() if name.startswith("torso_2"))
    assert PairTable.build(model, hand, torso, 0.0) is None  # seven joints between them
    upper = next(o for name, o in objects.items() if name.startswith("arm_left_2"))
    table = PairTable.build(model, upper, torso, 0.0)  # arm_left_1 and arm_left_2
    assert table is not None and len(table.axes) == 2


def test_a_continuous_joint_wraps_at_half_a_turn(pr2: tuple[kr.Robot, SelfCollision]) -> None:
    # PR2's forearm roll is continuous (cos, sin in q): angles just either side of +-pi share a node
    robot, checker = pr2
    table = next(t for t in late_tables(checker, "left") if any(a.continuous for a in t.axes))
    axis = next(a for a in table.axes if a.continuous)
    level = table.levels[-1]
    Q = np.tile(robot.q_neutral, (2, 1))
    for row, angle in enumerate((math.pi - 1e-9, -math.pi + 1e-9)):
        Q[row, axis.idx_q], Q[row, axis.idx_q + 1] = math.cos(angle), math.sin(angle)
    flat, bound = level.nodes(Q)
    assert flat[0] == flat[1]
    assert abs(bound[0] - bound[1]) < 1e-6  # 2e-9 rad apart, on either side of the cut


def test_a_joint_locked_by_its_limits_gets_one_node_and_an_exact_bound() -> None:
    from kinretarget.clearance import _grid, _Level

    (axis,) = _grid([(0, False, False, 0.3, 0.3, 0.1)], [0.05])
    assert axis.n == 1
    flat, bound = _Level([axis]).nodes(np.array([[0.3], [0.5], [-0.1]]))
    assert np.array_equal(flat, [0, 0, 0])
    np.testing.assert_allclose(bound, [0.0, 0.02, 0.04], atol=1e-15)  # rate 0.1 m/rad times the offset
