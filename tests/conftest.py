"""Shared fixtures: every bundled robot, loaded once per test session."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

SHARED = Path(__file__).resolve().parents[2] / "shared"
ROOT = Path(__file__).resolve().parents[1]
# grids and compiled kernels built by the tests (and the tutorials they start) stay in the checkout, not
# in the user's cache: set before kinretarget is imported (its kernels find their cache folder then)
os.environ.setdefault("KINRETARGET_CACHE", str(ROOT / ".cache"))

import kinretarget as kr  # noqa: E402

# every clone draws the same examples: a property test fails for a reason, not for a new draw (examples
# found by a developer's run belong in @example)
settings.register_profile("kinretarget", derandomize=True, database=None, print_blob=True)
settings.load_profile("kinretarget")


@pytest.fixture(scope="session")
def robots() -> dict[str, kr.Robot]:
    return {name: kr.load_robot(name) for name in kr.list_robots()}


def arm_cases() -> list[tuple[str, str]]:
    return [(name, side) for name in kr.list_robots() for side in ("left", "right")]


def random_arm_q(arm: kr.Arm, n: int, seed: int) -> np.ndarray:
    """Random arm configurations inside the joint limits."""
    rng = np.random.default_rng(seed)
    return rng.uniform(arm.lower, arm.upper, size=(n, 4))


def swivel_of(arm: kr.Arm, p_wrist: np.ndarray, p_elbow: np.ndarray) -> np.ndarray:
    """The swivel angle of an elbow about the shoulder->wrist line, by the documented convention."""
    n = p_wrist - arm.shoulder
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    down = np.array([0.0, 0.0, -1.0])
    e1 = down - (n @ down)[..., None] * n
    # straight up or down, "lowest" is undefined: the convention points the elbow backward (-x)
    back = np.array([-1.0, 0.0, 0.0])
    vertical = np.linalg.norm(e1, axis=-1, keepdims=True) < 1e-9
    e1 = np.where(vertical, back - (n @ back)[..., None] * n, e1)
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    e2 = np.cross(n, e1)
    rel = p_elbow - arm.shoulder
    return np.arctan2(np.einsum("...i,...i", rel, e2), np.einsum("...i,...i", rel, e1))
