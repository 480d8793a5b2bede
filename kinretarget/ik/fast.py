"""The unchecked fast path of the IK: what pose selection and the lookahead plan call in their hot loops.

:func:`kinretarget.ik.solve.solve_arm` (``Arm.solve``) is the IK's one checked entry point: it refuses
non-numbers, NaN, shapes that do not broadcast and implausible targets, and picks the path for the
arm and the batch. The functions here skip all of that; a caller that checked a whole path once
(:class:`~kinretarget.poses.PoseSelector`, :mod:`kinretarget.continuity`) calls them frame by frame.

Preconditions the caller guarantees (nothing here checks them; breaking one gives a wrong answer or a
numba error, not a :class:`~kinretarget.errors.KinRetargetError`):

- targets are finite float64 ``(3,)`` or C-contiguous ``(N, 3)`` arrays [m] in the world frame, with
  coordinates within :data:`kinretarget.checks.MAX_COORDINATE`;
- swivels are finite [rad], previous joint values finite float64 ``(4,)`` / ``(N, 4)`` [rad];
- ``arm`` is an :class:`~kinretarget.ik.chain.ArmChain` (an ``Arm``); ``C`` its packed ``arm.constants``.

The pieces:

- :func:`solve_single`: one target, spherical arms in closed form, offset arms refined from ``previous``
  (``None`` when the refinement does not converge).
- :func:`solve_batch`: the closed form over ``N`` targets and swivels (the idealised spherical arm).
- :func:`refine_candidates`: offset arms, candidate poses at given swivels, no restarts.
- :func:`intervals_one`, :func:`nearest_inside`: the closed-form swivel arcs inside the joint limits,
  and the swivel nearest a given one in each.
- :func:`solve_one`, :func:`circle_basis_one`, :data:`FLAG`: the compiled kernel itself, for callers that
  are compiled too.
"""

from __future__ import annotations

from kinretarget.ik.intervals import intervals_one, nearest_inside
from kinretarget.ik.kernel import FLAG, circle_basis_one, solve_batch, solve_one
from kinretarget.ik.offset import refine_candidates
from kinretarget.ik.single import OnePose, solve_single

__all__ = [
    "FLAG",
    "OnePose",
    "circle_basis_one",
    "intervals_one",
    "nearest_inside",
    "refine_candidates",
    "solve_batch",
    "solve_one",
    "solve_single",
]
