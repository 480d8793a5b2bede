"""The closest link pairs of a robot's pose, for the viewer's chosen frame."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.errors import InvalidInputError

if TYPE_CHECKING:
    from kinretarget.collision import SelfCollision
    from kinretarget.robots import Robot

__all__ = ["ClosestPairs", "PairDistance"]


@dataclass(frozen=True)
class PairDistance:
    """One checked link pair and its distance at a pose."""

    link_a: str
    """The arm's link."""
    link_b: str
    distance: float
    """[m]; zero or negative in contact."""

    def text(self) -> str:
        """One line: ``link_a - link_b: 12.3 mm``."""
        return f"{self.link_a} - {self.link_b}: {1000.0 * self.distance:.1f} mm"


class ClosestPairs:
    """The self-collision pairs the pose selector checks, ranked by distance at a pose.

    The checker (convex hulls, the pose selector's default) is built on first use: a viewer that never
    asks for pairs does not pay for it.
    """

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self._checker: SelfCollision | None = None

    @property
    def checker(self) -> SelfCollision:
        """The robot's self-collision checker (built once)."""
        if self._checker is None:
            from kinretarget.collision import SelfCollision  # coal's models: only when pairs are asked for

            self._checker = SelfCollision.build(self.robot)
        return self._checker

    def at(self, q: np.ndarray, n: int = 3) -> list[PairDistance]:
        """The ``n`` closest link pairs at configuration ``q (nq,)``, closest first; a link pair whose
        several geometries are checked is listed once, at its smallest distance.

        Raises:
            InvalidInputError: ``n`` below 1.
        """
        if n < 1:
            raise InvalidInputError(f"ask for at least 1 closest pair, got n={n}")
        best: dict[tuple[str, str], float] = {}
        for pair, d in self.checker.pair_distances(q):
            key = (pair.link_a, pair.link_b)
            best[key] = min(d, best.get(key, np.inf))
        ranked = sorted(best.items(), key=lambda item: item[1])[:n]
        return [PairDistance(a, b, d) for (a, b), d in ranked]
