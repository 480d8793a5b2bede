r"""Movement specializers (000 §3.2): a pool of points in one primitive's parameter space.

Each specializer of a pool is free or *assigned* (it represents a movement). For every parameter vector
:math:`\Phi` the primitive hands over (:attr:`~kinretarget.sequences.segments.Segment.parameters`):

- the nearest assigned specializer :math:`s` (Euclidean distance :math:`d` [rad]) is found;
- if :math:`d \le d_{thresh}` it becomes *active* and learns: :math:`s \leftarrow s + \alpha (\Phi - s)`;
- otherwise a free specializer, picked at random (the caller's ``numpy.random.Generator``), is assigned
  :math:`\Phi` and becomes active;
- when none is free (the pool is full), the nearest assigned one becomes active and learns as if it
  were within the threshold, and the pool counts the *overflow*: the vocabulary stops growing and its
  words widen. 000 does not say; a full pool that refused movements would hide them from the sequence
  learners.

Recognition (:meth:`SpecializerPool.classify`) activates what learning would, without learning: a vector
that learning would give to a free specializer is *unknown* (``-1``).

Each specializer also keeps the duration [s] of the movements it represents, learnt by the same rule
(set when assigned, then :math:`D \leftarrow D + \alpha (d - D)`): the parameter vector holds where a
movement starts and ends and its velocity slopes, not how long it takes, which playing a learnt sequence
back needs (:mod:`~kinretarget.sequences.playback`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.sequences.params import SpecializerParams

__all__ = ["Activation", "SpecializerPool"]

#: What presenting a vector did: an assigned specializer matched, a free one assigned, or a full pool's
#: nearest one taken beyond the threshold.
Event = Literal["matched", "assigned", "overflow"]


@dataclass(frozen=True)
class Activation:
    """The specializer a parameter vector activated.

    Attributes:
        index: the specializer's index in its pool.
        distance: the vector's distance [rad] to the nearest specializer assigned before (``inf`` if none).
        event: what happened (:data:`Event`).
    """

    index: int
    distance: float
    event: Event


class SpecializerPool:
    """The specializers of one base primitive.

    Args:
        dimension: the length of the primitive's parameter vectors.
        params: pool size, threshold and learning factor.

    Attributes:
        centres: ``(size, dimension)`` the specializers [rad] (rows of free ones are zero).
        assigned: ``(size,)`` which represent a movement.
        activations: ``(size,)`` how often each has been active while learning.
        durations: ``(size,)`` the duration of the movements each represents [s] (0 for free ones).
        overflows: vectors a full pool gave to its nearest specializer beyond the threshold.
    """

    def __init__(self, dimension: int, params: SpecializerParams) -> None:
        self.dimension = dimension
        self.params = params
        self.centres = np.zeros((params.pool_size, dimension))
        self.assigned = np.zeros(params.pool_size, dtype=bool)
        self.activations = np.zeros(params.pool_size, dtype=np.int64)
        self.durations = np.zeros(params.pool_size)
        self.overflows = 0

    @property
    def size(self) -> int:
        """Specializers in the pool."""
        return int(self.params.pool_size)

    @property
    def n_assigned(self) -> int:
        """Specializers that represent a movement."""
        return int(self.assigned.sum())

    def _check(self, phi: np.ndarray) -> np.ndarray:
        x = np.asarray(phi, dtype=float)
        if x.shape != (self.dimension,) or not np.isfinite(x).all():
            raise InvalidInputError(
                f"a parameter vector of this pool must be {self.dimension} finite numbers [rad], got shape {x.shape}"
            )
        return x

    def nearest(self, phi: np.ndarray) -> tuple[int, float]:
        """The nearest assigned specializer and its distance [rad]; ``(-1, inf)`` when none is assigned."""
        x = self._check(phi)
        if not self.assigned.any():
            return -1, float("inf")
        d = np.linalg.norm(self.centres - x, axis=1)
        d[~self.assigned] = np.inf
        i = int(np.argmin(d))
        return i, float(d[i])

    def classify(self, phi: np.ndarray) -> int:
        """The specializer learning would activate for ``phi``, without learning; ``-1``: unknown (a free one)."""
        i, d = self.nearest(phi)
        if i >= 0 and (d <= self.params.d_thresh or self.n_assigned == self.size):
            return i
        return -1

    def present(self, phi: np.ndarray, rng: np.random.Generator, duration: float = 0.0) -> Activation:
        """Learn from ``phi`` and the movement's ``duration`` [s] (the module docstring's rule); returns the
        specializer activated."""
        x = self._check(phi)
        i, d = self.nearest(x)
        if i >= 0 and d <= self.params.d_thresh:
            event: Event = "matched"
        elif self.n_assigned < self.size:
            i = int(rng.choice(np.flatnonzero(~self.assigned)))
            self.centres[i] = x
            self.durations[i] = duration
            self.assigned[i] = True
            self.activations[i] += 1
            return Activation(i, d, "assigned")
        else:
            event = "overflow"
            self.overflows += 1
        self.centres[i] += self.params.alpha * (x - self.centres[i])
        self.durations[i] += self.params.alpha * (duration - self.durations[i])
        self.activations[i] += 1
        return Activation(i, d, event)

    @classmethod
    def from_arrays(
        cls,
        params: SpecializerParams,
        centres: np.ndarray,
        assigned: np.ndarray,
        activations: np.ndarray,
        overflows: int,
        durations: np.ndarray,
    ) -> SpecializerPool:
        """A pool in a saved state (what a model file holds).

        Raises:
            InvalidInputError: arrays that do not fit the pool size or each other, non-finite centres or
                durations that are not finite and >= 0.
        """
        centres = np.asarray(centres, dtype=float)
        durations = np.asarray(durations, dtype=float)
        n = (params.pool_size,)
        shape_ok = centres.ndim == 2 and centres.shape[0] == params.pool_size and durations.shape == n
        if not shape_ok or np.shape(assigned) != n or np.shape(activations) != n:
            raise InvalidInputError(
                f"a pool of {params.pool_size} specializers needs centres ({params.pool_size}, D), assigned, "
                f"activations and durations ({params.pool_size},); got {centres.shape}, {np.shape(assigned)}, "
                f"{np.shape(activations)}, {durations.shape}"
            )
        if not np.isfinite(centres).all() or not (np.isfinite(durations).all() and (durations >= 0).all()):
            raise InvalidInputError("specializer centres must be finite [rad], durations finite and >= 0 [s]")
        pool = cls(centres.shape[1], params)
        pool.centres = centres.copy()
        pool.assigned = np.asarray(assigned, dtype=bool).copy()
        pool.activations = np.asarray(activations, dtype=np.int64).copy()
        pool.durations = durations.copy()
        pool.overflows = int(overflows)
        return pool
