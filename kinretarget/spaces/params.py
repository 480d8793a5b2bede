"""The parameters of a gestural language (:class:`LanguageParams`) and a chain's joint limits."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.spaces.cluster import Clusterer, NearestPairs, clusterer_from_dict
from kinretarget.spaces.encode import check_n_via
from kinretarget.spaces.segment import Segmenter, ZeroVelocity, segmenter_from_dict
from kinretarget.trajectory import robot_joints

if TYPE_CHECKING:
    from kinretarget.robots import Robot

__all__ = ["LanguageParams", "as_limits", "chain_limits"]


def _number(value: object, what: str, unit: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidInputError(f"{what} must be a number [{unit}], got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < 0.0 or (positive and v == 0.0):
        raise InvalidInputError(
            f"{what} must be a {'positive' if positive else 'non-negative'} finite number [{unit}], got {value!r}"
        )
    return v


@dataclass(frozen=True)
class LanguageParams:
    """How a language is built.

    Attributes:
        epsilon: clustering threshold ε per dimension [rad]; a space of dimension d clusters at ε̂ = ε · d.
        zeta: reconstruction threshold ζ per dimension [rad]; ζ̂ = ζ · d.
        n_via: via points per joint (004: 3 to 5).
        segmenter: the stroke criterion (:mod:`~kinretarget.spaces.segment`).
        clusterer: :class:`~kinretarget.spaces.cluster.NearestPairs` (Fig. 3-6) or
            :class:`~kinretarget.spaces.cluster.Upgma`.
        min_duration: shorter strokes are dropped [s].
        max_duration: longer strokes are dropped [s].
        continuity_tol: joint tolerance for consecutive strokes to be continuous [rad].
    """

    epsilon: float = 0.02
    zeta: float = 0.02
    n_via: int = 5
    segmenter: Segmenter = field(default_factory=ZeroVelocity)
    clusterer: Clusterer = field(default_factory=NearestPairs)
    min_duration: float = 0.2
    max_duration: float = 4.0
    continuity_tol: float = 0.05

    def __post_init__(self) -> None:
        _number(self.epsilon, "epsilon", "rad")
        _number(self.zeta, "zeta", "rad")
        check_n_via(self.n_via)
        if not isinstance(self.segmenter, Segmenter):
            raise InvalidInputError(f"segmenter must be a Segmenter (ZeroVelocity, ...), got {self.segmenter!r}")
        if not isinstance(self.clusterer, Clusterer):
            raise InvalidInputError(f"clusterer must be a Clusterer (NearestPairs, Upgma), got {self.clusterer!r}")
        lo = _number(self.min_duration, "min_duration", "s", positive=True)
        hi = _number(self.max_duration, "max_duration", "s", positive=True)
        if lo >= hi:
            raise InvalidInputError(f"min_duration ({lo:g} s) must be below max_duration ({hi:g} s)")
        _number(self.continuity_tol, "continuity_tol", "rad")

    def to_dict(self) -> dict[str, Any]:
        """Plain values for JSON."""
        return {
            "epsilon": self.epsilon,
            "zeta": self.zeta,
            "n_via": self.n_via,
            "segmenter": self.segmenter.to_dict(),
            "clusterer": self.clusterer.to_dict(),
            "min_duration": self.min_duration,
            "max_duration": self.max_duration,
            "continuity_tol": self.continuity_tol,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> LanguageParams:
        """The parameters :meth:`to_dict` described."""
        return cls(
            epsilon=d["epsilon"],
            zeta=d["zeta"],
            n_via=d["n_via"],
            segmenter=segmenter_from_dict(d["segmenter"]),
            clusterer=clusterer_from_dict(d["clusterer"]),
            min_duration=d["min_duration"],
            max_duration=d["max_duration"],
            continuity_tol=d["continuity_tol"],
        )


def chain_limits(robot: Robot, chain: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper position limits ``(J,)`` [rad] of the chain's joints of ``robot``.

    A continuous (unbounded revolute) joint gets ``(-inf, inf)``.

    Raises:
        UnknownNameError: a chain joint the robot does not have.
    """
    joints = {name: (i, n) for name, i, n in robot_joints(robot)}
    lower, upper = np.empty(len(chain)), np.empty(len(chain))
    for k, name in enumerate(chain):
        if name not in joints:
            raise UnknownNameError("joint", name, joints, hint=f"robot {robot.name!r}")
        i, n = joints[name]
        if n == 2:
            lower[k], upper[k] = -np.inf, np.inf
        else:
            lower[k], upper[k] = robot.model.lowerPositionLimit[i], robot.model.upperPositionLimit[i]
    return lower, upper


def as_limits(limits: object, chain: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``limits`` (a robot, a ``(lower, upper)`` pair of ``(J,)`` arrays [rad], or None) as two arrays for ``chain``.

    Raises:
        InvalidInputError: arrays of the wrong shape or order.
    """
    J = len(chain)
    if limits is None:
        return np.full(J, -np.inf), np.full(J, np.inf)
    if hasattr(limits, "model") and hasattr(limits, "name"):
        return chain_limits(limits, chain)  # type: ignore[arg-type]
    try:
        lower, upper = (np.asarray(a, dtype=float) for a in limits)  # type: ignore[attr-defined]
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"limits must be a Robot, a pair (lower (J,), upper (J,)) [rad] or None: {exc}"
        ) from exc
    if lower.shape != (J,) or upper.shape != (J,):
        raise InvalidInputError(
            f"limits must have shape ({J},) each for the chain's {J} joints, got {lower.shape}, {upper.shape}"
        )
    if np.isnan(lower).any() or np.isnan(upper).any() or (lower > upper).any():
        bad = [chain[k] for k in np.flatnonzero(~(lower <= upper))]
        raise InvalidInputError(f"limits need lower <= upper (no NaN); not so for {', '.join(bad)}")
    return lower, upper
