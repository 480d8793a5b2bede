"""Hypothesis property tests of the closed form, with targets placed at its singular places on purpose:
full stretch, the shoulder itself, straight up or down (where "lowest elbow" is undefined) and along
the previous elbow axis (where 003's projection rule has nothing to project)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import swivel_of
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

import kinretarget as kr

# spherical arms of four structures: unaligned axes (human), elbow offset + yawed base (icub),
# 2 + 2 with an upper-arm roll (romeo, hoap)
ARMS = [("human", "left"), ("icub", "right"), ("romeo", "left"), ("hoap", "right")]
EXACT = 1e-9

unit = st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False)] * 3).filter(lambda v: np.linalg.norm(v) > 1e-3)
special_dirs = st.sampled_from([(0.0, 0.0, 1.0), (0.0, 0.0, -1.0), (1.0, 0.0, 0.0), (0.0, 1e-13, -1.0)])
fraction = st.one_of(
    st.floats(0.0, 1.6, allow_nan=False),
    st.sampled_from([0.0, 1e-13, 1e-7, 1.0 - 1e-12, 1.0, 1.0 + 1e-12, 1.2]),
)


@pytest.fixture(scope="module")
def arms() -> dict[tuple[str, str], kr.Arm]:
    return {(name, side): kr.load_robot(name).arms[side] for name, side in ARMS}


def _check(arm: kr.Arm, target: np.ndarray, sol: kr.ArmSolution) -> None:
    assert np.isfinite(sol.q).all() and np.isfinite(sol.elbow).all() and np.isfinite(sol.swivel)
    wrist, elbow = arm.forward(sol.q)
    np.testing.assert_allclose(wrist, sol.wrist, atol=EXACT)
    # with the arm folded to within a few centimetres of the shoulder the elbow angle is ill-conditioned
    # (d(q4)/dd grows without bound as sin(alpha) -> 0), so the reported elbow agrees to 1e-7 m there
    folded = np.linalg.norm(sol.wrist - arm.shoulder) < 0.05
    np.testing.assert_allclose(elbow, sol.elbow, atol=1e-7 if folded else EXACT)
    assert np.linalg.norm(elbow - arm.shoulder) == pytest.approx(arm.upper_arm_length, abs=EXACT)
    assert np.linalg.norm(wrist - elbow) == pytest.approx(arm.forearm_length, abs=EXACT)
    d = np.linalg.norm(target - arm.shoulder)
    lo, hi = arm.reach
    if lo * (1 + 1e-9) < d < hi * (1 - 1e-9):
        assert bool(sol.reached)
        np.testing.assert_allclose(wrist, target, atol=EXACT)
    elif not lo * (1 - 1e-9) <= d <= hi * (1 + 1e-9):
        assert not bool(sol.reached)
        assert int(sol.status) & int(kr.Status.CLAMPED)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    case=st.sampled_from(ARMS),
    direction=st.one_of(unit, special_dirs),
    frac=fraction,
    swivel=st.one_of(st.none(), st.floats(-np.pi, np.pi, allow_nan=False)),
)
# within 1e-12 of full stretch, nearly lateral: the snapped elbow once left the shoulder's frame 1e-12
# too long and the wrist 3.4e-8 m off the target
@example(case=("human", "left"), direction=(0.0, 1.0, 5.960464477539063e-08), frac=0.999999999999, swivel=None)
def test_closed_form_invariants(
    arms: dict[tuple[str, str], kr.Arm],
    case: tuple[str, str],
    direction: tuple[float, float, float],
    frac: float,
    swivel: float | None,
) -> None:
    arm = arms[case]
    n = np.asarray(direction) / np.linalg.norm(direction)
    target = arm.shoulder + n * frac * arm.reach[1]
    sol = arm.solve(target, swivel=swivel)
    _check(arm, target, sol)
    elbow_off_axis = np.linalg.norm(np.cross(sol.elbow - arm.shoulder, sol.wrist - arm.shoulder)) > 1e-6
    if swivel is not None and elbow_off_axis:
        measured = swivel_of(arm, sol.wrist, sol.elbow)
        assert abs((measured - swivel + np.pi) % (2 * np.pi) - np.pi) < 1e-7
    # the batch path gives the same answer as the single call
    batch = arm.solve(target[None], swivel=None if swivel is None else [swivel])
    np.testing.assert_allclose(batch.q[0], sol.q, atol=1e-12)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    case=st.sampled_from(ARMS),
    u=st.tuples(*[st.floats(0.0, 1.0)] * 4),
    frac=st.floats(0.05, 0.999),
    along_axis=st.booleans(),
    direction=unit,
)
def test_previous_is_respected_even_along_its_elbow_axis(
    arms: dict[tuple[str, str], kr.Arm],
    case: tuple[str, str],
    u: tuple[float, float, float, float],
    frac: float,
    along_axis: bool,
    direction: tuple[float, float, float],
) -> None:
    arm = arms[case]
    q_prev = arm.lower + np.asarray(u) * (arm.upper - arm.lower)
    if along_axis:
        # the target straight along the previous elbow axis: nothing to project, must not break
        model = arm.model
        data = model.createData()
        pin.computeJointJacobians(model, data, arm.configuration(q_prev))
        J = pin.getJointJacobian(model, data, arm.joint_ids[3], pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        n = np.asarray(J[3:, arm.v_index[3]])
    else:
        n = np.asarray(direction) / np.linalg.norm(direction)
    target = arm.shoulder + n * frac * arm.reach[1]
    sol = arm.solve(target, previous=q_prev)
    _check(arm, target, sol)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=st.sampled_from(ARMS), u=st.tuples(*[st.floats(0.01, 0.99)] * 4))
def test_configuration_round_trip(
    arms: dict[tuple[str, str], kr.Arm], case: tuple[str, str], u: tuple[float, float, float, float]
) -> None:
    # a configuration inside the limits, seen through its wrist and swivel, is found again (exactly
    # that pose: same wrist and elbow, whichever equivalent joint values the branch choice takes); 1 % of
    # each range away from the limits, since a joint on its limit near a gimbal lock moves by far more
    # than the rounding of the swivel read back from the elbow
    arm = arms[case]
    q = arm.lower + np.asarray(u) * (arm.upper - arm.lower)
    wrist, elbow = arm.forward(q)
    # at full stretch the elbow is on the shoulder-wrist line and its position tells no swivel
    assume(np.linalg.norm(np.cross(elbow - arm.shoulder, wrist - arm.shoulder)) > 1e-6)
    sol = arm.solve(wrist, swivel=float(swivel_of(arm, wrist, elbow)))
    assert bool(sol.within_limits)
    w2, e2 = arm.forward(sol.q)
    np.testing.assert_allclose(w2, wrist, atol=EXACT)
    np.testing.assert_allclose(e2, elbow, atol=1e-7)


@pytest.mark.parametrize("case", ARMS, ids=[f"{n}-{s}" for n, s in ARMS])
def test_a_fully_stretched_arm_reaches_its_target_exactly(arms: dict[tuple[str, str], kr.Arm], case) -> None:
    """At exactly the reach the elbow's cosine is 1: acos of a rounded 1 - 1e-16 left the wrist 6e-9 m off."""
    arm = arms[case]
    rng = np.random.default_rng(7)
    n = rng.normal(size=(64, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    for direction in n:
        target = arm.shoulder + direction * arm.reach[1]
        sol = arm.solve(target, swivel=0.3)
        wrist, _ = arm.forward(sol.q)
        np.testing.assert_allclose(wrist, target, atol=EXACT)
