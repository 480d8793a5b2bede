"""The unchecked fast path of the IK: what pose selection and the lookahead plan call in their hot loops.

:func:`kinretarget.ik.solve.solve_arm` (``Arm.solve``) is the IK's one checked entry point: it refuses
non-numbers, NaN, shapes that do not broadcast and implausible targets, then calls the arm's method
(``ArmChain.method``, chosen once when the arm was built). The functions here skip the checks; a caller
that checked a whole path once (:class:`~kinretarget.poses.PoseSelector`, :mod:`kinretarget.continuity`)
calls them frame by frame, importing them from here only (and the result types of
:mod:`kinretarget.ik.solution`, re-exported here too).

Preconditions the caller guarantees (nothing here checks them; breaking one gives a wrong answer or a
numba error, not a :class:`~kinretarget.errors.KinRetargetError`):

- targets are finite float64 ``(3,)`` or C-contiguous ``(N, 3)`` arrays [m] in the world frame, with
  coordinates within :data:`kinretarget.checks.MAX_COORDINATE`;
- swivels are finite [rad], previous joint values finite float64 ``(4,)`` / ``(N, 4)`` [rad];
- ``arm`` is an :class:`~kinretarget.ik.chain.ArmChain` (an ``Arm``); ``C`` its packed chain array
  ``arm.constants`` (:mod:`kinretarget.ik.layout`).

The pieces:

- :func:`solve_single`: one target, spherical arms in closed form, offset arms refined from ``previous``
  in one compiled call, else (no ``previous``, or no convergence) through the arm's batch path.
- :func:`solve_batch`: the closed form over ``N`` targets and swivels (the idealised spherical arm).
- :func:`refine_candidates`: offset arms, candidate poses at given swivels, no restarts.
- :func:`intervals_one`, :func:`nearest_inside`: the closed-form swivel arcs inside the joint limits,
  and the swivel nearest a given one in each.
- for callers that are compiled too: :func:`solve_pose` (the closed-form kernel: chain array, target,
  swivel, reference joint values, options :data:`PREVIOUS` / :data:`LIMITS_FIRST`), :func:`solve_one`
  (the same with every number apart), :func:`circle_basis_one`, :data:`FLAG`; for offset arms the
  refiner's own kernels, :func:`refine_one` (one sample's three phases, ``q`` in place, with
  :data:`DEFAULT_REFINER`'s ``options``; :data:`REFINE_TOL` indexes their tolerance), :func:`screw_one`
  (the screw model's forward kinematics), :func:`wrap_one` and :data:`LIMIT_TOL`, so that a compiled loop
  (:func:`kinretarget.continuity.kernels.offset_tracks`) runs them in the order ``refine_candidates`` does.
"""

from __future__ import annotations

from kinretarget.ik.batch import ClosedForm, solve_batch
from kinretarget.ik.geometry import screw_one
from kinretarget.ik.intervals import MAX_ARCS, intervals_one, nearest_inside
from kinretarget.ik.kernel import LIMIT_TOL, LIMITS_FIRST, PREVIOUS, PoseTuple, solve_one, solve_pose, wrap_one
from kinretarget.ik.methods import solve_single
from kinretarget.ik.numerics import FLAG, circle_basis_one
from kinretarget.ik.offset import refine_candidates
from kinretarget.ik.refine import DEFAULT_REFINER
from kinretarget.ik.refine_kernels import _TOL as REFINE_TOL
from kinretarget.ik.refine_kernels import _refine_one as refine_one
from kinretarget.ik.solution import Candidates, OnePose

__all__ = [
    "DEFAULT_REFINER",
    "FLAG",
    "LIMITS_FIRST",
    "LIMIT_TOL",
    "MAX_ARCS",
    "PREVIOUS",
    "REFINE_TOL",
    "Candidates",
    "ClosedForm",
    "OnePose",
    "PoseTuple",
    "circle_basis_one",
    "intervals_one",
    "nearest_inside",
    "refine_candidates",
    "refine_one",
    "screw_one",
    "solve_batch",
    "solve_one",
    "solve_pose",
    "solve_single",
    "wrap_one",
]
