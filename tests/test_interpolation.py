"""The curve a trajectory is played on between its frames (kinretarget.interpolation): through every frame,
never past either frame of a step, C1, at rest at both ends, and rates that match the curve itself."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from kinretarget.errors import InvalidInputError
from kinretarget.interpolation import base_between, frame_velocities, play, rates, steps_within_speeds

SAMPLES = 128  # per step, for the checks against the curve itself


@st.composite
def motions(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    T = draw(st.integers(3, 12))
    n = draw(st.integers(1, 3))
    steps = draw(arrays(float, T - 1, elements=st.floats(0.005, 0.2)))
    P = draw(arrays(float, (T, n), elements=st.floats(-3.0, 3.0)))
    held = draw(arrays(bool, T - 1))  # repeated frames: a joint at rest between two of them
    for k in np.flatnonzero(held):
        P[k + 1] = P[k]
    return np.concatenate([[0.0], np.cumsum(steps)]), P


def _dense(time: np.ndarray) -> np.ndarray:
    """``SAMPLES`` times in each step, both its frames included."""
    return np.concatenate([np.linspace(a, b, SAMPLES) for a, b in itertools.pairwise(time)])


@settings(max_examples=60, deadline=None)
@given(motions())
def test_the_curve_goes_through_every_frame_and_never_past_a_step(motion: tuple[np.ndarray, np.ndarray]) -> None:
    time, P = motion
    q, v = play(time, P, time)
    np.testing.assert_allclose(q, P, atol=1e-12)
    assert np.all(v[[0, -1]] == 0.0)  # at rest at both ends
    t = _dense(time)
    q, _ = play(time, P, t)
    k = np.repeat(np.arange(len(time) - 1), SAMPLES)
    lo, hi = np.minimum(P[k], P[k + 1]), np.maximum(P[k], P[k + 1])
    assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)  # monotone: a step passes no limit both frames keep


@settings(max_examples=60, deadline=None)
@given(motions())
def test_the_velocity_is_continuous_and_the_rates_are_the_curves(motion: tuple[np.ndarray, np.ndarray]) -> None:
    time, P = motion
    eps = 1e-7
    _, v_left = play(time, P, time[1:-1] - eps)
    _, v_right = play(time, P, time[1:-1] + eps)
    r = rates(time, P)
    atol = 2 * eps * np.abs(r.acceleration).max() + 1e-9  # the velocity moves by at most eps |a| off a frame
    np.testing.assert_allclose(v_left, r.velocity[1:-1], atol=atol)
    np.testing.assert_allclose(v_right, r.velocity[1:-1], atol=atol)
    # the acceleration is linear inside a step: its one-sided values at the frames bound it
    t = _dense(time)
    _, v = play(time, P, t)
    inside = np.diff(t) > 0.0
    a_dense = np.abs(np.diff(v, axis=0)[inside] / np.diff(t)[inside, None])
    a_bound = np.abs(r.acceleration).max(axis=0)
    assert np.all(a_dense.max(axis=0) <= a_bound * (1 + 1e-6) + 1e-6)
    # the peak speed of each step is the curve's largest speed in it (to the sampling)
    speed = np.abs(v).reshape(len(time) - 1, SAMPLES, -1).max(axis=1)
    assert np.all(speed <= r.peak_speed + 1e-9)
    np.testing.assert_allclose(speed, r.peak_speed, rtol=1e-2, atol=1e-9)


def test_a_step_between_two_rests_peaks_at_one_and_a_half_times_its_mean_speed() -> None:
    time = np.array([0.0, 0.1, 0.2, 0.3])
    P = np.array([[0.0], [0.0], [0.6], [0.6]])
    r = rates(time, P)
    np.testing.assert_allclose(frame_velocities(time, P), 0.0)
    assert abs(r.peak_speed[1, 0] - 1.5 * 0.6 / 0.1) < 1e-9
    np.testing.assert_allclose(r.acceleration[1:3, 0], [6 * 0.6 / 0.01, -6 * 0.6 / 0.01])
    _, v = play(time, P, np.array([0.15]))
    assert abs(v[0, 0] - 9.0) < 1e-9


def test_one_or_two_frames_are_played_as_a_rest_or_a_single_step() -> None:
    q, v = play(np.array([0.0]), np.array([[1.0, 2.0]]), np.array([0.0, 1.0]))
    np.testing.assert_array_equal(q, [[1.0, 2.0], [1.0, 2.0]])
    np.testing.assert_array_equal(v, 0.0)
    r = rates(np.array([0.0, 0.5]), np.array([[0.0], [1.0]]))
    np.testing.assert_allclose(r.velocity, 0.0)
    np.testing.assert_allclose(r.peak_speed, [[3.0]])  # 1.5 x 2 rad/s


@settings(max_examples=60, deadline=None)
@given(motions(), st.floats(0.5, 20.0))
def test_stretched_steps_keep_every_peak_speed_inside_the_bound(
    motion: tuple[np.ndarray, np.ndarray], limit: float
) -> None:
    time, P = motion
    speed = np.full(P.shape[1], limit)
    h = steps_within_speeds(time, P, speed)
    assert np.all(h >= np.diff(time) * (1 - 1e-12))  # no step is made shorter
    peak = rates(np.concatenate([[0.0], np.cumsum(h)]), P).peak_speed
    assert peak.max(initial=0.0) <= limit * (1 + 1e-6)


@pytest.mark.parametrize(
    ("time", "P", "match"),
    [
        (np.array([0.0, 0.1, 0.1]), np.zeros((3, 1)), "frames"),  # a stamp not after the one before
        (np.array([0.0, np.nan, 0.2]), np.zeros((3, 1)), "NaN"),
        (np.array([0.0, 0.1, 0.2]), np.zeros((2, 1)), r"shape \(3, n\)"),
        (np.array([0.0, 0.1, 0.2]), np.array([[0.0], [np.nan], [1.0]]), "finite"),
    ],
)
def test_bad_frames_are_refused_with_what_is_wrong(time: np.ndarray, P: np.ndarray, match: str) -> None:
    for call in (lambda: rates(time, P), lambda: play(time, P, np.array([0.05])), lambda: frame_velocities(time, P)):
        with pytest.raises(InvalidInputError, match=match):
            call()


def _angle(qa: np.ndarray, qb: np.ndarray) -> float:
    return 2.0 * float(np.arccos(min(1.0, abs(float(qa @ qb)))))


unit_quaternions = arrays(float, 4, elements=st.floats(-1.0, 1.0)).filter(lambda q: float(np.linalg.norm(q)) > 0.1)


@settings(max_examples=100, deadline=None)
@given(unit_quaternions, unit_quaternions, arrays(float, 3, elements=st.floats(-2.0, 2.0)), st.floats(0.0, 1.0))
def test_the_base_is_played_linearly_and_by_slerp(qa: np.ndarray, qb: np.ndarray, p: np.ndarray, s: float) -> None:
    a = np.concatenate([np.zeros(3), qa / np.linalg.norm(qa)])
    b = np.concatenate([p, qb / np.linalg.norm(qb)])
    out = base_between(a, b, np.array([0.0, s, 1.0]))
    np.testing.assert_allclose(out[:, :3], [a[:3], s * b[:3], b[:3]], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(out[:, 3:], axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(out[0, 3:], a[3:], atol=1e-9)
    assert _angle(out[2, 3:], b[3:]) < 1e-6  # b itself or -b: the same rotation
    # on the shorter arc, in proportion to s
    total = _angle(a[3:], b[3:])
    assert _angle(a[3:], out[1, 3:]) == pytest.approx(s * total, abs=1e-6)
    assert _angle(out[1, 3:], b[3:]) == pytest.approx((1.0 - s) * total, abs=1e-6)
