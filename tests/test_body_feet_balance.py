"""Feet (soles from the collision geometry) and static balance (CoM margin in the support polygon)."""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

import kinretarget as kr
from kinretarget.body.balance import (
    _hull_margins,
    balance,
    convex_hull_2d,
    polygon_margin,
    support_polygon,
)
from kinretarget.body.feet import Foot, robot_feet
from kinretarget.errors import InvalidInputError, RobotModelError, UnknownNameError
from kinretarget.viz import plot_balance

LEGGED = ("g1", "talos", "romeo", "hoap")


@pytest.fixture(scope="module")
def legged() -> dict[str, tuple[kr.Robot, dict[str, Foot]]]:
    out = {}
    for name in LEGGED:
        robot = kr.load_robot(name)
        out[name] = (robot, robot_feet(robot))
    return out


def _standing(robot: kr.Robot) -> np.ndarray:
    q = robot.q_neutral.copy()
    q[:7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    return q


def _area(V: np.ndarray) -> float:
    x, y = V[:, 0], V[:, 1]
    return 0.5 * float((x * np.roll(y, -1) - np.roll(x, -1) * y).sum())


def _brute_margin(p: tuple[float, float], polygon: np.ndarray) -> float:
    """Distance to the nearest edge (scalar arithmetic), signed by a ray cast: the reference margin."""
    px, py = p
    best = math.inf
    inside = False
    k = len(polygon)
    for i in range(k):
        (x0, y0), (x1, y1) = polygon[i], polygon[(i + 1) % k]
        ex, ey = x1 - x0, y1 - y0
        s = max(0.0, min(1.0, ((px - x0) * ex + (py - y0) * ey) / (ex * ex + ey * ey)))
        best = min(best, math.hypot(px - (x0 + s * ex), py - (y0 + s * ey)))
        if (y0 > py) != (y1 > py) and px < x0 + (py - y0) * ex / ey:
            inside = not inside
    return best if inside else -best


def _without_foot_geometry(robot: kr.Robot, side: str, extra: Sequence[pin.GeometryObject] = ()) -> kr.Robot:
    """The robot with its ``side`` foot's collision geometry replaced by ``extra`` (a real model, edited)."""
    joint = robot.model.frames[robot.frame_id(robot.spec.legs[side].foot_frame)].parentJoint
    geom = pin.GeometryModel()
    for g in robot.collision_model.geometryObjects:
        if g.parentJoint != joint:
            geom.addGeometryObject(g)
    for g in extra:
        geom.addGeometryObject(g)
    edited = copy.copy(robot)
    edited.__dict__["collision_model"] = geom
    return edited


# -- feet ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", LEGGED)
def test_soles_are_plausible(legged: dict, name: str) -> None:
    robot, feet = legged[name]
    assert set(feet) == {"left", "right"}
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, _standing(robot))
    z_sole = {}
    for side, foot in feet.items():
        length, width = foot.size
        assert 0.05 <= length <= 0.35, (side, length)
        assert 0.03 <= width <= 0.20, (side, width)
        assert 0.01 <= foot.ankle_height <= 0.15, (side, foot.ankle_height)
        assert len(foot.p_foot_sole) >= 3
        assert _area(foot.p_foot_sole[:, :2]) > 0.0  # counter-clockwise from above
        assert np.ptp(foot.p_foot_sole[:, 2]) < 1e-12  # in the sole plane
        assert polygon_margin(foot.p_foot_sole_centre[:2], foot.p_foot_sole[:, :2]) > 0.01
        p_world = foot.p_world_sole(data.oMf[foot.frame_id])
        z_sole[side] = float(p_world[:, 2].mean())
        assert data.oMf[foot.ankle_frame_id].translation[2] - z_sole[side] == pytest.approx(foot.ankle_height)
        assert np.sign(p_world[:, 1].mean()) == (1.0 if side == "left" else -1.0)
        assert (np.sign(p_world[:, 1]) == np.sign(p_world[:, 1].mean())).all()  # the feet do not cross
    assert abs(z_sole["left"] - z_sole["right"]) < 1e-3


def test_soles_match_the_urdf_geometry(legged: dict) -> None:
    # g1: four contact spheres (r 5 mm) at x -0.05 / 0.12, y +-0.025 / +-0.03, z -0.03: their lowest points
    g1 = legged["g1"][1]["left"].p_foot_sole
    expected = {(-0.05, 0.025), (-0.05, -0.025), (0.12, 0.03), (0.12, -0.03)}
    assert {(round(x, 6), round(y, 6)) for x, y, _ in g1} == expected
    assert np.allclose(g1[:, 2], -0.035)
    # hoap: a 10 x 6 x 1.2 cm box centred at (0.01, 0, -0.019): its bottom face
    hoap = legged["hoap"][1]["right"]
    assert {(round(x, 6), round(y, 6)) for x, y, _ in hoap.p_foot_sole} == {
        (-0.04, -0.03),
        (0.06, -0.03),
        (0.06, 0.03),
        (-0.04, 0.03),
    }
    assert np.allclose(hoap.p_foot_sole_centre, [0.01, 0.0, -0.025])
    # talos and romeo (meshes): the sole plane agrees with the URDF's own sole frames
    for name, side, sole_frame, slack in (
        ("talos", "left", "left_sole_link", 1e-3),
        ("romeo", "right", "r_sole", 1.5e-3),
    ):
        robot, feet = legged[name]
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, robot.q_neutral)
        z = feet[side].p_world_sole(data.oMf[feet[side].frame_id])[0, 2]
        assert abs(z - data.oMf[robot.frame_id(sole_frame)].translation[2]) < slack


@pytest.mark.parametrize("name", LEGGED)
def test_the_foot_s_lowest_point_is_its_geometry_s_however_it_turns(legged: dict, name: str) -> None:
    """Foot.lowest against the collision geometry placed by Pinocchio: every mesh vertex (talos, romeo),
    a sphere's centre less its radius (g1), a box's corners (hoap), over random turns of the foot."""
    robot, feet = legged[name]
    foot = feet["left"]
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, robot.q_neutral)
    T_world_foot = data.oMf[foot.frame_id]
    joint = model.frames[foot.frame_id].parentJoint
    objects = [o for o in robot.collision_model.geometryObjects if o.parentJoint == joint]
    rng = np.random.default_rng(7)
    R = np.stack([pin.exp3(rng.normal(scale=0.6, size=3)) for _ in range(40)])
    p = rng.normal(scale=0.1, size=(40, 3))
    lowest = foot.lowest(R, p)
    for t in range(40):
        T = pin.SE3(R[t], p[t]) * T_world_foot.inverse()  # moves the foot frame from neutral to (R, p)
        z = []
        for o in objects:
            M = T * data.oMi[o.parentJoint] * o.placement
            g = o.geometry
            if isinstance(g, coal.BVHModelBase):
                z.append(float((np.asarray(g.vertices()) @ M.rotation.T + M.translation)[:, 2].min()))
            elif isinstance(g, coal.Sphere):
                z.append(float(M.translation[2] - g.radius))
            elif isinstance(g, coal.Box):
                corners = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) * g.halfSide
                z.append(float((corners @ M.rotation.T + M.translation)[:, 2].min()))
        assert z, "the foot must carry a mesh, a sphere or a box for this to test anything"
        assert lowest[t] == pytest.approx(min(z), abs=1e-9), t


def _geometry(robot: kr.Robot, side: str, shape: coal.CollisionGeometry, placement: pin.SE3, k: int = 0):
    frame_id = robot.frame_id(robot.spec.legs[side].foot_frame)
    joint = robot.model.frames[frame_id].parentJoint
    return pin.GeometryObject(f"test_sole_{k}", joint, frame_id, placement, shape)


def test_every_shape_gives_its_lowest_points(legged: dict) -> None:
    robot = legged["hoap"][0]
    ankle = robot_feet(robot)["left"].ankle_height - 0.025  # hoap's box bottom is 2.5 cm below the foot frame
    below = pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.05]))
    # a standing cylinder stands on its disc (sampled rim): 8 cm across
    feet = robot_feet(
        _without_foot_geometry(robot, "left", [_geometry(robot, "left", coal.Cylinder(0.04, 0.02), below)])
    )
    assert feet["left"].size == pytest.approx((0.08, 0.08), abs=1e-3)
    assert feet["left"].ankle_height == pytest.approx(ankle + 0.06)
    # two capsules lying along x, 6 cm apart: a rectangle of their lowest lines
    lying = pin.SE3(pin.utils.rotate("y", np.pi / 2), np.zeros(3))
    caps = [
        _geometry(robot, "left", coal.Capsule(0.01, 0.1), pin.SE3(lying.rotation, np.array([0.0, y, -0.03])), k)
        for k, y in enumerate((-0.03, 0.03))
    ]
    feet = robot_feet(_without_foot_geometry(robot, "left", caps))
    assert feet["left"].size == pytest.approx((0.1, 0.06))
    assert feet["left"].ankle_height == pytest.approx(ankle + 0.04)
    # a convex hull of box corners and a cone standing on its base
    mesh = coal.BVHModelOBBRSS()
    corners = np.array([[x, y, z] for x in (-0.06, 0.08) for y in (-0.02, 0.03) for z in (-0.05, -0.01)])
    mesh.beginModel(0, 8)
    mesh.addVertices(corners)
    mesh.endModel()
    mesh.buildConvexHull(False, "Qt")
    convex = _geometry(robot, "left", mesh.convex, pin.SE3.Identity())
    assert robot_feet(_without_foot_geometry(robot, "left", [convex]))["left"].size == pytest.approx((0.14, 0.05))
    cone = _geometry(robot, "left", coal.Cone(0.03, 0.04), below)
    assert robot_feet(_without_foot_geometry(robot, "left", [cone]))["left"].size == pytest.approx(
        (0.06, 0.06), abs=1e-3
    )
    # two lying cylinders (their rims' lowest points) and three ellipsoids (their lowest points)
    rolls = [
        _geometry(robot, "left", coal.Cylinder(0.01, 0.1), pin.SE3(lying.rotation, np.array([0.0, y, -0.03])), k)
        for k, y in enumerate((-0.03, 0.03))
    ]
    assert robot_feet(_without_foot_geometry(robot, "left", rolls))["left"].size == pytest.approx((0.1, 0.06))
    eggs = [
        _geometry(robot, "left", coal.Ellipsoid(0.02, 0.01, 0.03), pin.SE3(np.eye(3), np.array([x, y, -0.04])), k)
        for k, (x, y) in enumerate(((0.1, 0.0), (-0.05, 0.04), (-0.05, -0.04)))
    ]
    feet = robot_feet(_without_foot_geometry(robot, "left", eggs))
    assert feet["left"].size == pytest.approx((0.15, 0.08))
    assert feet["left"].ankle_height == pytest.approx(ankle + 0.07)
    # one sphere, one lying capsule: a point and a line contact have no sole polygon
    for shape, placement in ((coal.Sphere(0.02), below), (coal.Capsule(0.01, 0.1), lying)):
        edited = _without_foot_geometry(robot, "left", [_geometry(robot, "left", shape, placement)])
        with pytest.raises(RobotModelError, match="do not span a polygon"):
            robot_feet(edited)


def test_feet_without_geometry_or_legs_are_refused(legged: dict) -> None:
    with pytest.raises(RobotModelError, match="no collision geometry on the foot link"):
        robot_feet(_without_foot_geometry(legged["hoap"][0], "right"))
    with pytest.raises(InvalidInputError, match="has no legs"):
        robot_feet(kr.load_robot("icub"))
    for bad in (0.0, -0.001, float("nan"), 0.5):
        with pytest.raises(InvalidInputError, match="tolerance"):
            robot_feet(legged["hoap"][0], tolerance=bad)


# -- polygons and margins ------------------------------------------------------------------------------
def test_margin_of_a_square() -> None:
    square = np.array([[0.0, 0.0], [0.2, 0.0], [0.2, 0.2], [0.0, 0.2]])
    assert polygon_margin(np.array([0.05, 0.12]), square) == pytest.approx(0.05)  # nearest: the edge x = 0
    assert polygon_margin(np.array([0.1, 0.1]), square) == pytest.approx(0.1)
    assert polygon_margin(np.array([0.5, 0.1]), square) == pytest.approx(-0.3)  # beyond the edge x = 0.2
    assert polygon_margin(np.array([0.5, 0.6]), square) == pytest.approx(-0.5)  # beyond the corner (0.2, 0.2)
    assert polygon_margin(np.array([0.2, 0.1]), square) == 0.0
    assert polygon_margin(np.array([0.5, 0.5]), square[:1]) == pytest.approx(-math.hypot(0.5, 0.5))  # a point
    assert np.array_equal(convex_hull_2d(square[[2, 0, 3, 1, 0]]), square)  # sorted, repeats dropped
    assert convex_hull_2d(np.zeros((0, 2))).shape == (0, 2)
    assert np.array_equal(convex_hull_2d(np.ones((3, 2))), np.ones((1, 2)))
    assert np.array_equal(convex_hull_2d(np.array([[2.0, 2.0], [0.0, 0.0], [1.0, 1.0]])), [[0.0, 0.0], [2.0, 2.0]])
    assert polygon_margin(np.array([1.0, 0.0]), np.array([[0.0, 0.0], [2.0, 2.0]])) == pytest.approx(-math.sqrt(0.5))


@given(
    st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=3, max_size=12),
    st.tuples(st.floats(-2, 2), st.floats(-2, 2)),
)
def test_margin_equals_the_brute_force_distance(points: list, p: tuple[float, float]) -> None:
    polygon = convex_hull_2d(np.array(points))
    assume(len(polygon) >= 3 and _area(polygon) > 1e-6)
    assert _area(polygon) > 0.0
    expected = _brute_margin(p, polygon)
    margin = polygon_margin(np.array(p), polygon)
    if abs(expected) < 1e-9:
        assert abs(margin) < 1e-9
    else:
        assert margin == pytest.approx(expected, abs=1e-12)
    for q in points:  # the hull holds every point
        assert polygon_margin(np.array(q), polygon) >= -1e-12


@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=3, max_size=20, unique=True))
def test_hull_matches_qhull(points: list) -> None:
    P = np.array(points)
    assume(np.linalg.matrix_rank(P[1:] - P[0], tol=1e-6) == 2)
    ours = convex_hull_2d(P)
    qhull = P[ConvexHull(P).vertices]
    assert _area(ours) == pytest.approx(ConvexHull(P).volume, rel=1e-9)
    for v in qhull:  # qhull's vertices are ours (ours may drop a nearly collinear one)
        assert np.abs(ours - v).sum(axis=1).min() < 1e-9 or abs(polygon_margin(v, ours)) < 1e-9


_polygon_points = st.lists(st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)), min_size=3, max_size=8)


@given(_polygon_points, _polygon_points, st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)), st.booleans())
def test_two_sole_margins_equal_those_of_the_hull(a: list, b: list, p: tuple[float, float], shifted: bool) -> None:
    """The batched margin in the hull of two polygons (no hull built) equals the margin in the built hull,
    for overlapping, nested and apart polygons."""
    A, B = convex_hull_2d(np.array(a)), convex_hull_2d(np.array(b)) + (0.4 if shifted else 0.0)
    assume(len(A) >= 3 and len(B) >= 3 and _area(A) > 1e-6 and _area(B) > 1e-6)
    expected = polygon_margin(np.array(p), convex_hull_2d(np.concatenate([A, B])))
    got = _hull_margins(np.array([p]), [A[None], B[None]])[0]
    assert got == pytest.approx(expected, abs=1e-9)
    assert _hull_margins(np.array([p]), [A[None]])[0] == pytest.approx(polygon_margin(np.array(p), A), abs=1e-12)


# -- balance -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", LEGGED)
def test_standing_com_is_inside_the_double_support(legged: dict, name: str) -> None:
    robot, feet = legged[name]
    q = _standing(robot)
    both = {"left": np.array([True]), "right": np.array([True])}
    b = balance(robot, q[None], both, feet)
    assert b.supported.tolist() == [True] and b.support_feet.tolist() == [[True, True]]
    polygon = support_polygon(robot, q, feet, {"left": True, "right": True})
    assert _area(polygon) > 0.0
    assert b.margin[0] > 0.01
    assert b.margin[0] == pytest.approx(polygon_margin(b.p_world_com[0, :2], polygon), abs=1e-12)
    assert np.allclose(b.polygon(0), polygon)
    assert b.p_world_com[0] == pytest.approx(pin.centerOfMass(robot.model, robot.model.createData(), q))


@pytest.mark.parametrize("name", ["g1", "hoap"])  # soles with straight toes and heels across x
def test_a_base_shifted_off_the_feet_has_the_right_negative_margin(legged: dict, name: str) -> None:
    robot, feet = legged[name]
    q = _standing(robot)
    polygon = support_polygon(robot, q, feet, {"left": True, "right": True})
    com = pin.centerOfMass(robot.model, robot.model.createData(), q)
    front, back = polygon[:, 0].max(), polygon[:, 0].min()
    for dx, expected in ((0.4, front - (com[0] + 0.4)), (-0.3, (com[0] - 0.3) - back)):
        shifted = q.copy()
        shifted[0] += dx  # the body moves, the feet stay where the polygon was made
        p = pin.centerOfMass(robot.model, robot.model.createData(), shifted)[:2]
        edge = polygon[np.abs(polygon[:, 0] - (front if dx > 0 else back)) < 1e-12]
        assert edge[:, 1].min() < p[1] < edge[:, 1].max()  # the nearest boundary is that edge
        assert polygon_margin(p, polygon) == pytest.approx(expected, abs=1e-9)
        assert expected < -0.2


def test_balance_frame_by_frame(legged: dict) -> None:
    robot, feet = legged["talos"]
    q = _standing(robot)
    moved = q.copy()
    moved[:3] = [1.5, -0.7, 0.0]
    moved[3:7] = pin.Quaternion(pin.utils.rotate("z", 0.9)).coeffs()
    Q = np.stack([q, q, q, moved, q])
    stance = {"left": np.array([1, 1, 0, 1, 0]), "right": np.array([True, False, False, True, True])}
    b = balance(robot, Q, stance, feet)
    assert b.supported.tolist() == [True, True, False, True, True]
    assert b.support_feet.tolist() == [[True, True], [True, False], [False, False], [True, True], [False, True]]
    assert b.margin[2] == 0.0 and b.polygon(2).shape == (0, 2)
    assert b.margin[3] == pytest.approx(b.margin[0], abs=1e-9)  # a turned and moved robot: the same balance
    left_only = support_polygon(robot, q, feet, {"left": True})
    assert b.margin[1] == pytest.approx(polygon_margin(b.p_world_com[1, :2], left_only), abs=1e-12)
    assert b.margin[1] < 0.0 and b.margin[4] < 0.0  # the CoM is between the feet
    assert np.isfinite(b.margin).all()
    s = b.summary()
    assert s["supported"] == 0.8 and s["inside"] == 0.5
    assert s["min_margin"] == pytest.approx(min(b.margin[1], b.margin[4])) and s["median_margin"] == pytest.approx(
        np.median(b.margin[[0, 1, 3, 4]])
    )
    none = balance(robot, Q[:2], {"left": np.zeros(2, bool)}, feet)
    assert none.summary() == {"frames": 2.0, "supported": 0.0, "inside": 0.0, "min_margin": 0.0, "median_margin": 0.0}


@pytest.mark.parametrize("name", ["g1", "romeo"])
def test_balance_of_random_postures_matches_the_built_hulls(legged: dict, name: str) -> None:
    """Random joints and base orientations (feet turned over too): the batched margins equal the margins in
    hulls built frame by frame."""
    robot, feet = legged[name]
    rng = np.random.default_rng(7)
    lower = np.clip(robot.model.lowerPositionLimit, -np.pi, np.pi)
    upper = np.clip(robot.model.upperPositionLimit, -np.pi, np.pi)
    Q = rng.uniform(lower, upper, (60, robot.model.nq))
    Q[:, :3] = rng.uniform(-0.5, 0.5, (60, 3))
    Q[:, 3:7] = rng.normal(size=(60, 4))
    Q[:, 3:7] /= np.linalg.norm(Q[:, 3:7], axis=1, keepdims=True)
    Q[:20, 3:7] = [0.0, 0.0, 0.0, 1.0]  # upright bases
    stance = {"left": rng.random(60) < 0.7, "right": rng.random(60) < 0.7}
    b = balance(robot, Q, stance, feet)
    for t in range(60):
        on = {s: bool(stance[s][t]) for s in stance}
        polygon = support_polygon(robot, Q[t], feet, on)
        expected = polygon_margin(b.p_world_com[t, :2], polygon) if len(polygon) else 0.0
        assert b.margin[t] == pytest.approx(expected, abs=1e-9), t


def test_bad_balance_inputs_are_refused(legged: dict) -> None:
    robot, feet = legged["hoap"]
    q = _standing(robot)
    Q = np.tile(q, (4, 1))
    on = np.ones(4, bool)
    nq = robot.model.nq
    cases = [
        (q, {"left": on}, rf"Q must be \(T, {nq}\)"),
        (Q[:, :-1], {"left": on}, rf"Q must be \(T, {nq}\)"),
        (Q[:0], {"left": on[:0]}, "no frame"),
        (np.where(np.arange(nq) == 9, np.nan, Q), {"left": on}, "NaN"),
        (np.where(np.arange(nq) == 6, 0.0, Q), {"left": on}, "unit base quaternions"),
        (Q, {"left": on[:3]}, r"stance\['left'\] must be \(4,\)"),
        (Q, {"left": np.full(4, 0.5)}, "booleans"),
    ]
    for bad_Q, stance, message in cases:
        with pytest.raises(InvalidInputError, match=message):
            balance(robot, bad_Q, stance, feet)
    with pytest.raises(UnknownNameError, match="unknown foot side 'middle'; valid foot sides: 'left', 'right'"):
        balance(robot, Q, {"middle": on}, feet)
    with pytest.raises(InvalidInputError, match="frame id"):
        balance(robot, Q, {"left": on}, {"left": Foot("left", "x", 10**6, 0, np.zeros((3, 3)), 0.1, np.zeros(3))})
    with pytest.raises(InvalidInputError, match="frame id"):
        balance(robot, Q, {"left": on}, legged["talos"][1])  # another robot's feet
    with pytest.raises(InvalidInputError, match="must be a Foot"):
        balance(robot, Q, {"left": on}, {"left": "left_foot"})  # type: ignore[dict-item]
    assert balance(robot, Q, {"left": on}).margin == pytest.approx(balance(robot, Q, {"left": on}, feet).margin)
    with pytest.raises(InvalidInputError, match=rf"q must be one \({nq},\)"):
        support_polygon(robot, Q, feet, {"left": True})
    with pytest.raises(UnknownNameError):
        support_polygon(robot, q, feet, {"Left": True})
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    for p, polygon, message in (
        (np.zeros(3), square, "p_xy"),
        (np.zeros(2), square[:, :1], "polygon must be"),
        (np.zeros(2), square[:0], "polygon must be"),
        (np.zeros(2), square[::-1], "clockwise"),
    ):
        with pytest.raises(InvalidInputError, match=message):
            polygon_margin(p, polygon)
    b = balance(robot, Q, {"left": on}, feet)
    with pytest.raises(InvalidInputError, match="out of range"):
        b.polygon(4)


def test_balance_plot(legged: dict, tmp_path: Path) -> None:
    robot, feet = legged["g1"]
    T = 120
    Q = np.tile(_standing(robot), (T, 1))
    Q[:, 1] = 0.15 * np.sin(np.linspace(0.0, 2.0 * np.pi, T))  # the body sways over feet that move with it
    left = np.arange(T) % 40 < 25
    right = np.arange(T) % 40 > 15
    left[60:64] = right[60:64] = False
    b = balance(robot, Q, {"left": left, "right": right}, feet)
    png = plot_balance(b, tmp_path / "plots" / "balance.png", time=np.arange(T) / 30.0, title="g1 sways")
    assert png.exists() and png.stat().st_size > 20_000
    assert plot_balance(b, tmp_path / "frames.png").stat().st_size > 20_000
    with pytest.raises(InvalidInputError, match=r"time must be \(120,\)"):
        plot_balance(b, tmp_path / "bad.png", time=np.arange(T - 1.0))
    with pytest.raises(InvalidInputError, match="non-decreasing"):
        plot_balance(b, tmp_path / "bad.png", time=-np.arange(T, dtype=float))
