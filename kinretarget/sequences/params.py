"""The parameters of the movement-sequence hierarchy (seed 000 §3), one frozen dataclass per layer.

Each class checks its values when it is made and turns into plain JSON values (``to_dict``) and back
(``from_dict``), so that a model file records how it was learnt.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any, Literal, TypeVar, get_args

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.options import choice

__all__ = ["TOPOLOGIES", "HierarchyParams", "LearnerParams", "PrimitiveParams", "SpecializerParams", "Topology"]

#: How the states of a sequence learner's HMM may follow each other.
Topology = Literal["left-right", "ergodic"]
TOPOLOGIES: tuple[Topology, ...] = get_args(Topology)

_P = TypeVar("_P", "PrimitiveParams", "SpecializerParams", "LearnerParams", "HierarchyParams")


def _number(
    what: str, value: object, unit: str, *, low: float = 0.0, high: float = math.inf, open_low: bool = True
) -> float:
    ok = not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
    v = float(value) if ok else math.nan  # type: ignore[arg-type]
    inside = not math.isnan(v) and (v > low if open_low else v >= low) and v <= high
    if not inside:
        bracket = "(" if open_low else "["
        raise InvalidInputError(f"{what} must be a number in {bracket}{low:g}, {high:g}] [{unit}], got {value!r}")
    return v


def _integer(what: str, value: object, low: int, high: int = 10**6) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= int(value) <= high:
        raise InvalidInputError(f"{what} must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


def _from_dict(cls: type[_P], d: Mapping[str, Any]) -> _P:
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise InvalidInputError(f"{cls.__name__} has no fields {unknown}; its fields: {sorted(names)}")
    return cls(**{k: d[k] for k in d})


@dataclass(frozen=True)
class PrimitiveParams:
    """How a base primitive cuts a movement into locally linear velocity models (000 §3.1).

    Attributes:
        error_bound: the largest root-mean-square distance [rad] between the observed configurations
            of a segment and those its linear velocity model integrates to; a segment grows while its
            fit stays within it. Smaller: more, shorter segments, a closer reconstruction, more symbols.
        end_bound: the largest distance [rad] between a segment's newest frame and its model; farther, the
            segment closes too. The fit error is a mean, so a movement that starts after a long hold barely
            raises it and ends up split across segments; this catches it at once. ``inf`` (default): the fit
            error alone, as 000. 0.25 rad aligns segments with the movements (played-back sequences resemble
            their demonstrations more closely) at a cost in recognition under noise (docs/sequences.md).
        min_frames: a segment is not tested before it has this many frames (a quadratic path needs 3);
            guards against a new segment at every noisy frame.
        min_travel: a segment whose configuration changes by less than this [rad] (Euclidean, initial to
            final) is a hold: the primitive's joints are not "involved" and no specializer is activated.
        slope_weight: the factor [s²] that turns the model's velocity slopes [rad/s²] into the angles
            [rad] of the parameter vector, so that one distance [rad] compares all its parts.
    """

    error_bound: float = 0.12
    end_bound: float = math.inf
    min_frames: int = 5
    min_travel: float = 0.25
    slope_weight: float = 0.01

    def __post_init__(self) -> None:
        _number("PrimitiveParams.error_bound", self.error_bound, "rad")
        _number("PrimitiveParams.end_bound", self.end_bound, "rad")
        _integer("PrimitiveParams.min_frames", self.min_frames, 3)
        _number("PrimitiveParams.min_travel", self.min_travel, "rad", open_low=False)
        _number("PrimitiveParams.slope_weight", self.slope_weight, "s²", open_low=False)

    def to_dict(self) -> dict[str, Any]:
        """Plain values for JSON."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> PrimitiveParams:
        """The parameters :meth:`to_dict` described."""
        return _from_dict(cls, d)


@dataclass(frozen=True)
class SpecializerParams:
    """The pool of movement specializers of each primitive (000 §3.2).

    Attributes:
        pool_size: specializers per primitive (000 §4.3: 30 split equally between two primitives).
        d_thresh: a parameter vector nearer than this [rad] to an assigned specializer activates it;
            farther, a free one is assigned. Smaller: finer movement categories, a pool that fills sooner.
        alpha: the learning factor of ``s <- s + alpha (Phi - s)`` in ``(0, 1]``; larger: a specializer
            follows its latest movement more closely and forgets its first.
    """

    pool_size: int = 15
    d_thresh: float = 0.6
    alpha: float = 0.1

    def __post_init__(self) -> None:
        _integer("SpecializerParams.pool_size", self.pool_size, 1, 10_000)
        _number("SpecializerParams.d_thresh", self.d_thresh, "rad")
        _number("SpecializerParams.alpha", self.alpha, "1", high=1.0)

    def to_dict(self) -> dict[str, Any]:
        """Plain values for JSON."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SpecializerParams:
        """The parameters :meth:`to_dict` described."""
        return _from_dict(cls, d)


@dataclass(frozen=True)
class LearnerParams:
    """The sequence learners: HMMs over the specializers in winner-takes-all competition (000 §3.3).

    Attributes:
        n_learners: HMMs (000 §4.3: 10); at most this many sequences can be told apart.
        n_states: hidden states per HMM; about the number of movements of a sequence.
        prior: Dirichlet pseudo-counts per row of each distribution (start, each transition row, each
            emission row), spread unevenly at random so that states and HMMs start apart; the floor
            probability of what an HMM has not seen. Larger: softer models, slower specialisation.
        memory: what is kept of an HMM's expected counts when it wins again, in ``(0, 1]`` (1: every
            presentation counts the same; 0.9: about the last ten count).
        iterations: Baum-Welch re-estimations of the winner on the presentation it won (each an E-step
            of the new sequence against the kept counts). More: sharper models that tell sequences apart
            sooner, and miss more noisy variants of them.
        topology: ``"left-right"`` (Rabiner's Bakis models: start in the first state, move only forward,
            by at most ``max_jump`` states: an order of movements) or ``"ergodic"`` (any state to any).
        max_jump: the farthest forward move of a left-right model, in states (0 self-loop, 1 next, ...).
    """

    n_learners: int = 10
    n_states: int = 10
    prior: float = 0.02
    memory: float = 0.95
    iterations: int = 10
    topology: Topology = "left-right"
    max_jump: int = 2

    def __post_init__(self) -> None:
        _integer("LearnerParams.n_learners", self.n_learners, 1, 1000)
        _integer("LearnerParams.n_states", self.n_states, 1, 1000)
        _number("LearnerParams.prior", self.prior, "pseudo-counts")
        _number("LearnerParams.memory", self.memory, "1", high=1.0)
        _integer("LearnerParams.iterations", self.iterations, 1, 100)
        choice("HMM topology", self.topology, TOPOLOGIES, hint="LearnerParams.topology")
        _integer("LearnerParams.max_jump", self.max_jump, 0, 1000)

    def to_dict(self) -> dict[str, Any]:
        """Plain values for JSON."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> LearnerParams:
        """The parameters :meth:`to_dict` described."""
        return _from_dict(cls, d)


@dataclass(frozen=True)
class HierarchyParams:
    """The three layers' parameters and the novelty rule.

    Attributes:
        primitive: the base primitives' (:class:`PrimitiveParams`).
        specializer: the specializer pools' (:class:`SpecializerParams`).
        learner: the sequence learners' (:class:`LearnerParams`).
        simultaneity: segments of different primitives that end within this [s] of each other are one
            group, ordered by primitive (:mod:`~kinretarget.sequences.ordering`), so that noise does not
            swap the symbols of movements made together; online, a symbol waits this long. 0: plain order.
        novelty_margin: a performance is novel when the best behaviour's log-probability per symbol is
            less than this [nats] above ``log(1 / M)``, what an HMM that knows nothing gives each of the
            ``M`` symbols: when no learnt sequence explains it clearly better than ignorance.
    """

    primitive: PrimitiveParams = PrimitiveParams()
    specializer: SpecializerParams = SpecializerParams()
    learner: LearnerParams = LearnerParams()
    simultaneity: float = 0.2
    novelty_margin: float = 1.0

    def __post_init__(self) -> None:
        for name, kind in (
            ("primitive", PrimitiveParams),
            ("specializer", SpecializerParams),
            ("learner", LearnerParams),
        ):
            if not isinstance(getattr(self, name), kind):
                raise InvalidInputError(
                    f"HierarchyParams.{name} must be a {kind.__name__}, got {getattr(self, name)!r}"
                )
        _number("HierarchyParams.simultaneity", self.simultaneity, "s", high=10.0, open_low=False)
        _number("HierarchyParams.novelty_margin", self.novelty_margin, "nats", low=-math.inf)

    def to_dict(self) -> dict[str, Any]:
        """Plain values for JSON."""
        return {
            "primitive": self.primitive.to_dict(),
            "specializer": self.specializer.to_dict(),
            "learner": self.learner.to_dict(),
            "simultaneity": self.simultaneity,
            "novelty_margin": self.novelty_margin,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> HierarchyParams:
        """The parameters :meth:`to_dict` described."""
        return cls(
            primitive=PrimitiveParams.from_dict(d["primitive"]),
            specializer=SpecializerParams.from_dict(d["specializer"]),
            learner=LearnerParams.from_dict(d["learner"]),
            simultaneity=d["simultaneity"],
            novelty_margin=d["novelty_margin"],
        )
