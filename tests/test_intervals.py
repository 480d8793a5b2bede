"""Closed-form swivel intervals against sweeps of the closed-form IK, and their use in pose selection."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import kinretarget as kr
from kinretarget.errors import InvalidInputError
from kinretarget.ik.intervals import nearest_inside, swivel_intervals
from kinretarget.poses import PoseSelector, alternative_offsets
from kinretarget.status import PoseStatus

SPHERICAL = [
    (name, side) for name in kr.list_robots() for side in ("left", "right") if kr.load_robot(name).arms[side].spherical
]
SWEEP = np.linspace(-np.pi, np.pi, 3601)  # 0.1 deg


def _in_arcs(arcs: np.ndarray, psi: np.ndarray) -> np.ndarray:
    inside = np.zeros(psi.shape, dtype=bool)
    for a, b in arcs:
        inside |= (psi - a) % (2 * np.pi) <= b - a
    return inside


def _near_ends(arcs: np.ndarray, psi: np.ndarray, tol: float) -> np.ndarray:
    near = np.zeros(psi.shape, dtype=bool)
    for end in arcs.ravel():
        near |= np.abs((psi - end + np.pi) % (2 * np.pi) - np.pi) < tol
    return near


def test_spherical_arms_exist() -> None:
    assert len(SPHERICAL) >= 10  # hoap, romeo, icub, human, simple_humanoid, cog: both arms


@settings(max_examples=60, deadline=None)
@given(
    case=st.sampled_from(SPHERICAL),
    u=st.tuples(*[st.floats(0.005, 0.995) for _ in range(4)]),
    noise=st.tuples(*[st.floats(-0.08, 0.08) for _ in range(3)]),
)
def test_arcs_are_exactly_where_every_joint_is_inside_its_limits(
    robots: dict[str, kr.Robot], case: tuple[str, str], u: tuple[float, ...], noise: tuple[float, ...]
) -> None:
    arm = robots[case[0]].arms[case[1]]
    q = arm.lower + np.array(u) * (arm.upper - arm.lower)
    target = arm.forward_fast(q)[0] + np.array(noise)
    arcs = swivel_intervals(arm, target)
    sweep = arm.solve(np.broadcast_to(target, (SWEEP.size, 3)), swivel=SWEEP)
    predicted = _in_arcs(arcs, SWEEP)
    # a sample within 1e-3 rad of an arc's end may fall either way (rounding of the sweep), and so may
    # one where a joint only touches its limit (within 1e-4 rad); no other may
    touching = np.min(np.minimum(np.abs(sweep.q - arm.lower), np.abs(sweep.q - arm.upper)), axis=1) < 1e-4
    away = ~_near_ends(arcs, SWEEP, 1e-3) & ~touching
    np.testing.assert_array_equal(predicted[away], sweep.within_limits[away])
    # the arcs are well formed: start in [-pi, pi), positive length, at most a full turn, disjoint
    assert np.all((arcs[:, 0] >= -np.pi) & (arcs[:, 0] < np.pi))
    assert np.all(arcs[:, 1] > arcs[:, 0]) and np.all(arcs[:, 1] - arcs[:, 0] <= 2 * np.pi + 1e-12)
    assert (arcs[:, 1] - arcs[:, 0]).sum() <= 2 * np.pi + 1e-9


@pytest.mark.parametrize(("name", "side"), [("hoap", "left"), ("icub", "right"), ("human", "left")])
def test_arc_ends_are_joint_limits(robots: dict[str, kr.Robot], name: str, side: str) -> None:
    """At a partial arc's end some joint sits on a limit: just inside is valid, just outside is not."""
    arm = robots[name].arms[side]
    rng = np.random.default_rng(7)
    ends = 0
    for _ in range(200):
        target = arm.forward_fast(rng.uniform(arm.lower, arm.upper))[0]
        arcs = swivel_intervals(arm, target)
        if arcs.shape[0] != 1 or arcs[0, 1] - arcs[0, 0] > 2 * np.pi - 0.01:  # a gap to step into
            continue
        a, b = arcs[0]
        psis = np.array([a + 1e-5, a - 1e-5, b - 1e-5, b + 1e-5])
        sol = arm.solve(np.broadcast_to(target, (4, 3)), swivel=psis)
        np.testing.assert_array_equal(sol.within_limits, [True, False, True, False])
        on_limit = np.minimum(np.abs(sol.q[[0, 2]] - arm.lower), np.abs(sol.q[[0, 2]] - arm.upper)).min(axis=1)
        assert np.all(on_limit < 1e-3)
        ends += 1
    assert ends >= 10


def test_no_arc_when_the_elbow_cannot_bend_that_far(robots: dict[str, kr.Robot]) -> None:
    arm = robots["hoap"].arms["left"]
    # right next to the shoulder the elbow would have to fold beyond its limit, whatever the swivel
    target = arm.shoulder + np.array([0.0, 0.0, -0.2 * arm.reach[0] - 1e-3])
    assert swivel_intervals(arm, target).shape == (0, 2)
    sweep = arm.solve(np.broadcast_to(target, (SWEEP.size, 3)), swivel=SWEEP)
    assert not sweep.within_limits.any()


def test_nearest_inside() -> None:
    arcs = np.array([[-0.5, 0.5], [2.0, 2.5]])
    np.testing.assert_allclose(nearest_inside(arcs, 0.1, inset=0.0), [0.1, 2.0])
    np.testing.assert_allclose(nearest_inside(arcs, 3.0, inset=0.01), [2.49, 0.49])  # 0.49: 2.51 away, -0.49: 2.79
    np.testing.assert_allclose(nearest_inside(arcs, -2.9, inset=0.0), [2.5, -0.5])  # across pi: 0.88 away
    np.testing.assert_allclose(nearest_inside(arcs, 1.9, inset=0.0), [2.0, 0.5])
    assert nearest_inside(np.zeros((0, 2)), 0.3).size == 0


def test_bad_input(robots: dict[str, kr.Robot]) -> None:
    arm = robots["hoap"].arms["left"]
    with pytest.raises(InvalidInputError, match="3 finite numbers"):
        swivel_intervals(arm, np.array([0.0, np.nan, 0.0]))
    with pytest.raises(InvalidInputError, match="3 finite numbers"):
        swivel_intervals(arm, np.zeros(2))


def test_selector_finds_a_narrow_arc_that_the_samples_step_over(robots: dict[str, kr.Robot]) -> None:
    """Where every eq. 9 sample breaks a limit but a narrow arc is inside them, the arc is used."""
    robot = robots["icub"]
    arm = robot.arms["left"]
    selector = PoseSelector(robot, lower_elbow=False)
    offsets = alternative_offsets(selector.alternatives)
    rng = np.random.default_rng(3)
    found = 0
    for _ in range(3000):
        target = arm.forward_fast(rng.uniform(arm.lower, arm.upper))[0]
        first = arm.solve(target, previous=robot.q_neutral[arm.q_index])
        if bool(first.within_limits):
            continue
        psis = float(first.swivel) + offsets
        samples = arm.solve(np.broadcast_to(first.wrist, (psis.size, 3)), swivel=psis)
        arcs = swivel_intervals(arm, first.wrist)
        if samples.within_limits.any() or arcs.shape[0] == 0:
            continue
        res = selector.solve({"left": target}, robot.q_neutral)
        status = res.status["left"]
        if status & PoseStatus.HELD:
            continue  # the arcs exist but collide
        assert status & PoseStatus.ALTERNATIVE
        q_arm = res.q[arm.q_index]
        assert np.all((q_arm >= arm.lower - 1e-9) & (q_arm <= arm.upper + 1e-9))
        np.testing.assert_allclose(arm.forward(q_arm)[0], first.wrist, atol=1e-9)
        assert _in_arcs(arcs, np.array([res.swivel["left"]]))[0]
        assert not selector.checker.arm_in_collision("left", res.q)  # type: ignore[union-attr]
        found += 1
        if found == 3:
            break
    assert found == 3, "no target whose only valid swivels lie between the samples of eq. 9"
