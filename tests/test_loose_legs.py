"""kinretarget.body.loose_legs without a robot: edges cut for the soles' check, and the base put back."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from kinretarget.body.loose_legs import densified, with_base

NQ = 7 + 5  # a free base and five joints
finite = st.floats(-3.0, 3.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(
    joints=arrays(np.float64, st.tuples(st.integers(2, 5), st.just(NQ - 7)), elements=finite),
    step=st.floats(0.01, 0.5),
)
def test_densified_edges_keep_the_waypoints_and_no_joint_step_exceeds_the_step(joints: np.ndarray, step: float) -> None:
    K = joints.shape[0]
    path = np.zeros((K, 1 + NQ))
    path[:, 0] = np.linspace(0.0, 1.0, K)
    path[:, 4] = 1.0  # the base at the origin: unit quaternion x y z w
    path[:, 8:] = joints
    dense = densified(path, step)
    # the waypoints are kept, in order, first and last included
    kept = [int(np.flatnonzero((dense == row).all(axis=1))[0]) for row in path]
    assert kept[0] == 0 and kept[-1] == len(dense) - 1 and kept == sorted(kept)
    # no joint moves by more than the step between consecutive rows; the base columns never move
    assert np.abs(np.diff(dense[:, 8:], axis=0)).max(initial=0.0) <= step * (1 + 1e-9)
    np.testing.assert_array_equal(dense[:, 1:8], path[:1, 1:8].repeat(len(dense), axis=0))
    # every row lies on its edge: the share and the joints move together
    for a, b in itertools.pairwise(kept):
        rows = dense[a : b + 1]
        share = (rows[:, 0] - rows[0, 0]) / max(rows[-1, 0] - rows[0, 0], 1e-300)
        np.testing.assert_allclose(rows[:, 8:], rows[0, 8:] + share[:, None] * (rows[-1, 8:] - rows[0, 8:]), atol=1e-9)


def test_with_base_puts_the_base_at_each_share_of_its_move() -> None:
    path = np.zeros((3, 1 + NQ))
    path[:, 0] = [0.0, 0.25, 1.0]
    path[:, 8:] = np.arange(5.0)
    a = np.array([0.0, 0.0, 0.8, 0.0, 0.0, 0.0, 1.0])
    b = np.array([1.0, 0.0, 0.6, 0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)])  # 90 deg about z
    Q = with_base(path, a, b)
    np.testing.assert_allclose(Q[:, :3], [[0.0, 0.0, 0.8], [0.25, 0.0, 0.75], [1.0, 0.0, 0.6]], atol=1e-12)
    np.testing.assert_allclose(Q[1, 3:7], [0.0, 0.0, np.sin(np.pi / 16), np.cos(np.pi / 16)], atol=1e-12)
    np.testing.assert_array_equal(Q[:, 7:], path[:, 8:])
