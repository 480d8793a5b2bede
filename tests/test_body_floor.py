"""The floor as a hard bound: :func:`~kinretarget.body.floor.floor_raise` (the smallest slope-limited raise
that covers what each frame needs) as a property, its bad input, and on a real lunge whose sole went 62 mm
into the floor on romeo (Bandai ``slash_normal_002``, read from ``../shared``)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SHARED
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import kinretarget as kr
from kinretarget.body.feet import robot_feet
from kinretarget.body.floor import RAISE_SPEED, floor_raise
from kinretarget.body.limbs import whole_body_collision
from kinretarget.body.report import FLOAT_HEIGHT, foot_paths
from kinretarget.body.retarget import WholeBodyRetargeter
from kinretarget.errors import InvalidInputError
from kinretarget.io import read_demonstration
from kinretarget.retarget import Retargeter
from kinretarget.shapes import Shapes

LUNGE = SHARED / "data" / "mocap" / "bandai" / "dataset-1" / "dataset-1_slash_normal_002.bvh"
heights = arrays(float, st.integers(2, 60), elements=st.floats(-0.1, 0.1))


@settings(max_examples=200, deadline=None)
@given(left=heights, speed=st.floats(0.05, 2.0), seed=st.integers(0, 2**16))
def test_the_raise_covers_every_frame_s_need_within_its_speed_and_no_more(
    left: np.ndarray, speed: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    right = rng.uniform(-0.1, 0.1, left.size)
    time = np.cumsum(rng.uniform(1 / 240, 1 / 20, left.size))
    raised = floor_raise({"left": left, "right": right}, time, speed)
    need = np.maximum(0.0, -np.minimum(left, right))
    assert raised.shape == left.shape and (raised >= need).all()  # no corner stays under
    np.testing.assert_array_less(np.abs(np.diff(raised)), speed * np.diff(time) * (1 + 1e-9) + 1e-12)
    # the smallest such raise: each frame is limited by the need of some frame, at the speed's distance
    bound = np.max(need[None, :] - speed * np.abs(time[:, None] - time[None, :]), axis=1)
    np.testing.assert_allclose(raised, np.maximum(bound, 0.0), atol=1e-12)


def test_nothing_is_raised_where_every_sole_is_on_or_above_the_floor() -> None:
    time = np.arange(5) / 30.0
    raised = floor_raise({"left": np.zeros(5), "right": np.full(5, 0.02)}, time)
    assert np.array_equal(raised, np.zeros(5))


def test_a_single_deep_frame_ramps_up_and_down_at_the_raise_speed() -> None:
    time = np.arange(9) / 10.0
    left = np.zeros(9)
    left[4] = -0.2
    raised = floor_raise({"left": left}, time, max_speed=RAISE_SPEED)
    np.testing.assert_allclose(raised, [0, 0.05, 0.1, 0.15, 0.2, 0.15, 0.1, 0.05, 0], atol=1e-12)


@pytest.mark.parametrize(
    ("lowest", "time", "speed", "what"),
    [
        ({"left": np.zeros(3)}, np.array([0.0, 0.1, 0.1]), 0.5, "increasing"),
        ({"left": np.zeros(3)}, np.array([0.0, 0.1, np.nan]), 0.5, "increasing"),
        ({"left": np.zeros(2)}, np.array([0.0, 0.1, 0.2]), 0.5, "shape"),
        ({"left": np.array([0.0, np.nan, 0.0])}, np.array([0.0, 0.1, 0.2]), 0.5, "finite heights"),
        ({}, np.array([0.0, 0.1]), 0.5, "per sole"),
        ({"left": np.zeros(2)}, np.array([0.0, 0.1]), 0.0, "positive"),
    ],
)
def test_bad_input_is_refused_with_what_is_wrong(lowest: dict, time: np.ndarray, speed: float, what: str) -> None:
    with pytest.raises(InvalidInputError, match=what):
        floor_raise(lowest, time, speed)


@pytest.mark.skipif(not LUNGE.is_file(), reason=f"Bandai-Namco motion data not found at {LUNGE} (CC BY-NC)")
def test_a_deep_lunge_keeps_every_sole_out_of_the_floor_and_every_frame_valid() -> None:
    robot = kr.load_robot("romeo")
    demo = read_demonstration(LUNGE)
    trajectory, report = WholeBodyRetargeter(Retargeter(robot, progress=False)).retarget(demo)
    Q = trajectory.configurations(robot)
    soles = foot_paths(robot, robot_feet(robot), Q)  # forward kinematics of the trajectory, base included
    lowest = np.minimum(soles.lowest["left"], soles.lowest["right"])
    assert lowest.min() > -1e-9 and report.penetration() < 1e-9
    assert report.raised.max() > 0.04  # the lunge needed it: 62 mm under before the raise
    # the raise is the whole difference: where it is largest, a sole touches the floor (not raised too far)
    peak = int(np.argmax(report.raised))
    assert abs(lowest[peak]) < 1e-9
    steps = np.abs(np.diff(report.raised)) / np.diff(trajectory.time)
    assert steps.max() <= RAISE_SPEED * (1 + 1e-9)
    # the joints did not change, so the raised frames are as free as any (exact meshes, no margin)
    frames = np.flatnonzero(report.raised > 0)[::7]
    assert not whole_body_collision(robot, Shapes.MESH, 0.0).in_collision_batch(Q[frames]).any()
    summary = report.summary()
    assert summary["base_raised_mm"]["frames_over_1_mm"] == int((report.raised > 1e-3).sum()) > 0
    floating = {s: int((report.targets.stance[s] & (soles.lowest[s] > FLOAT_HEIGHT)).sum()) for s in ("left", "right")}
    assert summary["stance_floating"]["frames"] == floating
