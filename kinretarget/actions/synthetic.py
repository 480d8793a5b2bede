"""Synthetic pushes of a box on a table (001 §III's four actions) for the tests and the experiment.

A push: the box rests, is pushed in one of four directions (forward +x, back -x, left +y, right -y) by a
minimum-jerk displacement of the given distance, and rests again. The box starts at a random place on the
table; the hand approaches it from behind during the first rest, pushes with it, and withdraws during
the second. Every coordinate of both gets zero-mean Gaussian noise (marker noise).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from kinretarget.actions.demo import ObjectDemo
from kinretarget.checks import positive
from kinretarget.errors import InvalidInputError
from kinretarget.options import choice

__all__ = ["DIRECTIONS", "DIRECTION_NAMES", "Direction", "SyntheticPush", "min_jerk", "push_duration", "push_set",
           "synthetic_push"]  # fmt: skip

#: The four pushes of 001 §III.
Direction = Literal["forward", "back", "left", "right"]
DIRECTION_NAMES: tuple[Direction, ...] = get_args(Direction)
#: Each push's unit direction in the world frame (x forward, y left, z up).
DIRECTIONS: dict[Direction, tuple[float, float, float]] = {
    "forward": (1.0, 0.0, 0.0),
    "back": (-1.0, 0.0, 0.0),
    "left": (0.0, 1.0, 0.0),
    "right": (0.0, -1.0, 0.0),
}
#: [m] where a box may start: x and y ranges on the table, and the table's height.
TABLE = ((0.3, 0.6), (-0.3, 0.3), 0.75)
CONTACT = 0.05  # [m] the hand's centre behind the box's centre while it pushes
APPROACH = np.array([-0.2, 0.0, 0.12])  # [m] where the hand starts (and ends), from the contact, pointing back


def min_jerk(s: np.ndarray) -> np.ndarray:
    """The minimum-jerk profile ``10 s³ - 15 s⁴ + 6 s⁵`` of ``s`` clipped to ``[0, 1]`` (at rest at both ends)."""
    s = np.clip(s, 0.0, 1.0)
    out: np.ndarray = s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
    return out


def push_duration(distance: float) -> float:
    """How long [s] a push of ``distance`` [m] lasts: 0.6 s plus 2 s per metre (a 20 cm push: 1 s)."""
    return 0.6 + 2.0 * distance


@dataclass(frozen=True)
class SyntheticPush:
    """A synthetic push and its truth.

    Attributes:
        demo: the demonstration (noisy box and hand positions).
        direction: which of :data:`DIRECTIONS`.
        distance: how far the box moved [m].
        t_start: when the box starts to move [s].
        t_stop: when it stops [s].
        start: ``(3,)`` where the box rested before [m].
    """

    demo: ObjectDemo
    direction: Direction
    distance: float
    t_start: float
    t_stop: float
    start: np.ndarray


def _hand(
    times: np.ndarray, box: np.ndarray, unit: np.ndarray, t_start: float, t_stop: float, rest: float
) -> np.ndarray:
    """``(T, 3)`` the hand: approach during the first rest, push with the box, withdraw during the second."""
    # the approach offset is given for a forward push: turn it with the push
    side = np.array([-unit[1], unit[0], 0.0])
    back = APPROACH[0] * unit + APPROACH[1] * side + np.array([0.0, 0.0, APPROACH[2]])
    contact = box - CONTACT * unit
    approach = min_jerk((times - (t_start - 0.8 * rest)) / (0.8 * rest))[:, None]
    withdraw = min_jerk((times - t_stop) / (0.8 * rest))[:, None]
    away = 1.0 - approach + withdraw
    out: np.ndarray = contact + away * back
    return out


def synthetic_push(
    direction: Direction,
    distance: float,
    rng: np.random.Generator,
    *,
    noise: float = 0.002,
    rate: float = 100.0,
    rest: float = 0.5,
) -> SyntheticPush:
    """One push of the box by ``distance`` [m] in ``direction``, starting at a random place on the table.

    Args:
        direction: ``"forward"``, ``"back"``, ``"left"`` or ``"right"``.
        distance: how far the box moves [m].
        rng: the random generator (start place, noise).
        noise: the standard deviation [m] of the Gaussian noise on each coordinate (0: none).
        rate: frames per second [Hz].
        rest: how long [s] the box rests before and after.

    Raises:
        UnknownNameError: another direction.
        InvalidInputError: a distance, rate or rest that is not positive, a negative noise, or no generator.
    """
    name: Direction = choice("push direction", direction, DIRECTION_NAMES)
    d = positive("synthetic_push: distance", distance, "m")
    r = positive("synthetic_push: rate", rate, "Hz")
    rest = positive("synthetic_push: rest", rest, "s")
    if isinstance(noise, bool) or not isinstance(noise, (int, float)) or not 0.0 <= float(noise) < 1.0:
        raise InvalidInputError(f"synthetic_push: noise must be a standard deviation in [0, 1) [m], got {noise!r}")
    if not isinstance(rng, np.random.Generator):
        raise InvalidInputError(f"rng must be a numpy.random.Generator (np.random.default_rng(seed)), got {rng!r}")
    (x0, x1), (y0, y1), z = TABLE
    start = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1), z])
    duration = push_duration(d)
    times = np.arange(round((2.0 * rest + duration) * r) + 1) / r
    unit = np.array(DIRECTIONS[name])
    box = start + d * min_jerk((times - rest) / duration)[:, None] * unit
    hand = _hand(times, box, unit, rest, rest + duration, rest)
    box = box + rng.normal(0.0, float(noise), box.shape)
    hand = hand + rng.normal(0.0, float(noise), hand.shape)
    return SyntheticPush(ObjectDemo(box, times, hand), name, d, rest, rest + duration, start)


def push_set(
    rng: np.random.Generator,
    distances: Sequence[float],
    *,
    directions: Sequence[Direction] = DIRECTION_NAMES,
    noise: float = 0.002,
    rate: float = 100.0,
    shuffle: bool = True,
) -> list[SyntheticPush]:
    """Every direction pushed every distance [m], in a random order (``shuffle``) or direction by direction."""
    pushes = [synthetic_push(k, d, rng, noise=noise, rate=rate) for k in directions for d in distances]
    if shuffle:
        order = rng.permutation(len(pushes))
        pushes = [pushes[i] for i in order]
    return pushes
