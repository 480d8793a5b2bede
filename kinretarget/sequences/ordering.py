"""The order of the active specializers: by the frame their segment ended, simultaneous ones by primitive.

000 §3.3 gives the sequence learners "the time-series of active movement specializers". Two arms that
move together end their segments a few frames apart, in an order the noise decides; a left-right HMM
that learnt one order would not explain the other, and one sequence would split between two learners.
So the moving segments, taken in the order they end (then by primitive), are cut into *groups*: a group
starts at the earliest segment not yet grouped and takes every segment that ends within ``window``
frames of it; inside a group the segments are ordered by primitive (then by end). With ``window = 0``
the order is the plain one.

:func:`grouped` orders the segments of a whole performance; :class:`OnlineOrder` releases a group as
soon as no later segment can join it (a segment closed at frame ``t`` ends at frame ``t - 1``), so that
online and whole performances give the same symbols in the same order.
"""

from __future__ import annotations

from kinretarget.sequences.segments import Segment

__all__ = ["Event", "OnlineOrder", "grouped"]

Event = tuple[int, Segment]  # (primitive, segment)


def _sorted_group(group: list[Event]) -> list[Event]:
    return sorted(group, key=lambda e: (e[0], e[1].stop))


def grouped(events: list[Event], window: int) -> list[Event]:
    """``events`` (any order) in symbol order: by end frame, in groups of ``window`` frames ordered by primitive."""
    pending = sorted(events, key=lambda e: (e[1].stop, e[0]))
    out: list[Event] = []
    while pending:
        first = pending[0][1].stop
        n = 1
        while n < len(pending) and pending[n][1].stop - first <= window:
            n += 1
        out += _sorted_group(pending[:n])
        pending = pending[n:]
    return out


class OnlineOrder:
    """:func:`grouped`, one closed segment at a time.

    Args:
        window: the group's span [frames].
    """

    def __init__(self, window: int) -> None:
        self.window = window
        self._pending: list[Event] = []

    def copy(self) -> OnlineOrder:
        """An independent copy (the segments are shared: they are frozen)."""
        other = OnlineOrder(self.window)
        other._pending = list(self._pending)
        return other

    def push(self, event: Event) -> None:
        """Take a moving segment closed at the current frame (segments arrive in their end order)."""
        self._pending.append(event)

    def ready(self, frame: int) -> list[Event]:
        """The events of the groups complete after ``frame`` (a segment closed later ends at ``frame`` or after)."""
        out: list[Event] = []
        while self._pending and frame - self._pending[0][1].stop > self.window:
            first = self._pending[0][1].stop
            n = 1
            while n < len(self._pending) and self._pending[n][1].stop - first <= self.window:
                n += 1
            out += _sorted_group(self._pending[:n])
            self._pending = self._pending[n:]
        return out

    def finish(self, last: list[Event]) -> list[Event]:
        """Every pending event with the performance's ``last`` segments (it has ended), in symbol order."""
        return grouped(self._pending + last, self.window)
