"""The shared argument checks (kinretarget.checks) and the arguments that go through them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kinretarget.checks import MAX_COORDINATE, as_numbers, check_plausible, positive
from kinretarget.errors import InvalidInputError
from kinretarget.grids import GridSpec
from kinretarget.spaces import ZeroVelocity


@pytest.mark.parametrize("value", [0.02, 3, np.float32(0.5), np.int64(2), 1e-300])
def test_positive_numbers_pass_as_floats(value: object) -> None:
    out = positive("x", value, "m")
    assert type(out) is float and out == float(value)  # type: ignore[arg-type]


@pytest.mark.parametrize("value", [0, -1.0, math.nan, math.inf, -math.inf, True, False, "1", None, 1j, [1.0]])
def test_everything_else_is_refused_with_name_unit_and_value(value: object) -> None:
    with pytest.raises(InvalidInputError, match=r"^x must be a positive finite number \[m\], got "):
        positive("x", value, "m")


def test_a_bool_is_not_a_grid_resolution() -> None:
    # True is an int in Python: it used to pass as a 1 m grid
    with pytest.raises(InvalidInputError, match=r"GridSpec.resolution must be a positive finite number \[m\]"):
        GridSpec(resolution=True)
    with pytest.raises(InvalidInputError, match=r"zero-velocity epsilon must be a positive finite number"):
        ZeroVelocity(epsilon=-0.1)


def test_numbers_and_plausibility() -> None:
    assert as_numbers("q", [1, 2.5], "rad").tolist() == [1.0, 2.5]
    with pytest.raises(InvalidInputError, match=r"q must be numbers \[rad\], got \['a', 'b'\]"):
        as_numbers("q", ["a", "b"], "rad")
    check_plausible(np.array([[MAX_COORDINATE, -MAX_COORDINATE, 0.0]]), "targets")
    with pytest.raises(InvalidInputError, match=r"targets: a coordinate of 1001 m at batch index \[1\]"):
        check_plausible(np.array([[0.0, 0.0, 0.0], [0.0, 1001.0, 0.0]]), "targets")
