"""What a physics loop recorded (:class:`Record`), and the events read from it.

:func:`~kinretarget.sim.execute.execute` and :func:`~kinretarget.sim.whole_body.execute_whole_body` both
record the robot after every physics step and turn the record into the events of
:mod:`kinretarget.sim.events`: the runs of consecutive steps in self-contact (:func:`contact_episodes`) and
beyond a joint limit (:func:`limit_violations`), each timed and tied to the trajectory frames playing by the
:class:`~kinretarget.sim.plan.Plan` that was played (:func:`episodes` finds the runs).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.sim.events import Contact, LimitViolation
from kinretarget.sim.state import SelfContact

if TYPE_CHECKING:
    from kinretarget.sim.plan import Plan
    from kinretarget.sim.world import Simulation

__all__ = ["Record", "contact_episodes", "episodes", "limit_violations"]


@dataclass(frozen=True)
class Record:
    """What the physics loop saw after every step (row 0: before the first).

    Attributes:
        q: joint positions ``(N + 1, n)`` [rad], in the order of the body's joints (``sim.body.joints``).
        base: root link poses ``(N + 1, 7)``, ``x y z qx qy qz qw`` [m], in the world.
        contacts: ``(step, contact)``: the self-contacts read after each step (the step counted from 1).
        wall_time: wall-clock time of the loop [s].
    """

    q: np.ndarray
    base: np.ndarray
    contacts: list[tuple[int, SelfContact]]
    wall_time: float


def episodes(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` index ranges of the runs of True in a 1-D mask."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist(), strict=True))


def limit_violations(sim: Simulation, record: Record, plan: Plan, tolerance: float) -> list[LimitViolation]:
    """One event per joint and episode beyond a limit by more than ``tolerance`` [rad], at its worst sample."""
    joints, h = sim.body.joints, sim.time_step
    events = []
    for limit, sign in ((joints.lower, -1.0), (joints.upper, 1.0)):
        excess = sign * (record.q - limit[None, :])  # > 0 beyond the limit
        for j in np.flatnonzero((excess > tolerance).any(axis=0)):
            for start, stop in episodes(excess[:, j] > tolerance):
                k = start + int(np.argmax(excess[start:stop, j]))
                first, last = plan.frame_range(start, stop)
                events.append(
                    LimitViolation(
                        time=plan.t_start + k * h,
                        joint=joints.names[j],
                        value=float(record.q[k, j]),
                        limit=float(limit[j]),
                        duration=(stop - start) * h,
                        phase=plan.phase(k),
                        frame=plan.frame(k),
                        first_frame=first,
                        last_frame=last,
                    )
                )
    return sorted(events, key=lambda e: e.time)


def contact_episodes(record: Record, plan: Plan, h: float) -> list[Contact]:
    """One event per link pair and run of consecutive steps in contact (steps of ``h`` [s]), with its deepest
    penetration."""
    depth: dict[tuple[str, str], np.ndarray] = {}
    n = record.q.shape[0]
    for k, contact in record.contacts:
        per_step = depth.setdefault((contact.link_a, contact.link_b), np.zeros(n))
        per_step[k] = max(per_step[k], contact.penetration, np.finfo(float).tiny)  # a touch of zero depth still counts
    events = []
    for (a, b), per_step in depth.items():
        for start, stop in episodes(per_step > 0.0):
            first, last = plan.frame_range(start, stop)
            events.append(
                Contact(
                    time=plan.t_start + start * h,
                    link_a=a,
                    link_b=b,
                    penetration=float(per_step[start:stop].max()),
                    duration=(stop - start) * h,
                    phase=plan.phase(start),
                    first_frame=first,
                    last_frame=last,
                )
            )
    return sorted(events, key=lambda e: e.time)
