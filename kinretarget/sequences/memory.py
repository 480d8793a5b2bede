"""What a hierarchy remembers of its demonstrations' timing and start, for playing them back.

000's layers keep what a movement is (the specializers) and in which order movements come (the HMMs),
not when: :mod:`~kinretarget.sequences.playback` also needs where a behaviour starts and how movements
follow each other in time. :class:`PlaybackMemory` keeps, as running means over the demonstrations
learnt:

- per HMM, the first frame of its demonstrations (where a played motion starts);
- per pair of consecutive symbols ``(previous, symbol)`` (``previous`` may be the start), the *delay*
  [s] from the end of the previous movement (the start of the performance) to the end of this one:
  0 for movements made together, about the movement's duration for movements made one after the other.
  A pair, not a symbol: the same movement follows another at once in one sequence and after a pause in
  another.
"""

from __future__ import annotations

import numpy as np

from kinretarget.errors import InvalidInputError

__all__ = ["PlaybackMemory"]

_ARRAYS = ("first_frames", "first_counts", "delay_sums", "delay_counts")


class PlaybackMemory:
    """First frames per HMM and delays per symbol pair (the module docstring).

    Args:
        n_learners: ``H``, the HMMs.
        n_joints: ``n``, the values of a frame.
        n_symbols: ``M``, the symbols (row ``M`` of the delays is the start).

    Attributes:
        first_frames: ``(H, n)`` the mean first frame [rad] of each HMM's demonstrations.
        first_counts: ``(H,)`` how many.
        delay_sums: ``(M + 1, M)`` the delays [s] summed per pair; ``delay_counts`` how many.
    """

    def __init__(self, n_learners: int, n_joints: int, n_symbols: int) -> None:
        self.first_frames = np.zeros((n_learners, n_joints))
        self.first_counts = np.zeros(n_learners)
        self.delay_sums = np.zeros((n_symbols + 1, n_symbols))
        self.delay_counts = np.zeros((n_symbols + 1, n_symbols))

    @property
    def start(self) -> int:
        """The row of the delays from the start of a performance."""
        return self.delay_sums.shape[0] - 1

    def record(self, h: int, first: np.ndarray, symbols: np.ndarray, delays: np.ndarray) -> None:
        """Remember a demonstration HMM ``h`` learnt: its first frame ``(n,)`` [rad], its ``symbols (L,)`` and
        each one's delay ``(L,)`` [s] after the one before (the first: after the start)."""
        self.first_counts[h] += 1
        self.first_frames[h] += (first - self.first_frames[h]) / self.first_counts[h]
        previous = np.concatenate([[self.start], symbols[:-1]]).astype(np.intp)
        np.add.at(self.delay_sums, (previous, symbols), delays)
        np.add.at(self.delay_counts, (previous, symbols), 1.0)

    def first_frame(self, h: int) -> np.ndarray | None:
        """HMM ``h``'s mean first frame ``(n,)`` [rad], ``None`` if it learnt no demonstration."""
        return self.first_frames[h].copy() if self.first_counts[h] > 0 else None

    def delay(self, previous: int | None, symbol: int) -> float:
        """The mean delay [s] of ``symbol`` after ``previous`` (``None``: the start); a pair never seen takes
        the symbol's mean delay after any movement, else 0."""
        row = self.start if previous is None else previous
        if self.delay_counts[row, symbol] > 0:
            return float(self.delay_sums[row, symbol] / self.delay_counts[row, symbol])
        after_any = self.delay_counts[: self.start, symbol].sum()
        return float(self.delay_sums[: self.start, symbol].sum() / after_any) if after_any > 0 else 0.0

    def arrays(self) -> dict[str, np.ndarray]:
        """Its arrays by name (for a model file)."""
        return {name: getattr(self, name).copy() for name in _ARRAYS}

    @classmethod
    def from_arrays(
        cls, n_learners: int, n_joints: int, n_symbols: int, arrays: dict[str, np.ndarray]
    ) -> PlaybackMemory:
        """The memory :meth:`arrays` described.

        Raises:
            InvalidInputError: arrays of other shapes, or values that are not finite and (counts, delays) >= 0.
        """
        out = cls(n_learners, n_joints, n_symbols)
        for name in _ARRAYS:
            a = np.asarray(arrays[name], dtype=float)
            want = getattr(out, name).shape
            if a.shape != want or not np.isfinite(a).all() or (name != "first_frames" and (a < 0).any()):
                raise InvalidInputError(f"{name} must be {want} finite values (>= 0 but first_frames), got {a.shape}")
            setattr(out, name, a.copy())
        return out
