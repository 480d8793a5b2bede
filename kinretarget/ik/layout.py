"""The packed chain array: every constant of an arm chain that a compiled kernel reads, in one float64 array.

One array instead of a dozen arguments: numba dispatches a plain array fastest (a tuple of arrays costs
several microseconds per call from Python), and every kernel of :mod:`kinretarget.ik` takes the same
``C``. It is built once per chain (:attr:`kinretarget.ik.geometry.ArmGeometry.packed`, also
``ArmChain.constants``). All in the world frame, reference posture, arm joints at zero (see
:mod:`kinretarget.ik.geometry`). The offsets, and what is stored there:

======================  ======  ==============================================================
offset                  size    content
======================  ======  ==============================================================
``_S``                  3       shoulder centre ``S`` [m]
``_A1`` ... ``_A4``     4 x 3   unit joint axes, shoulder first (``_AXES``: the four as rows)
``_E``                  3       elbow point ``E`` [m]
``_WP``                 3       the wrist's part perpendicular to the elbow axis, from ``E`` [m]
``_WQ``                 3       ``a4 x wp`` [m]
``_P3``                 3       a unit vector perpendicular to ``a3`` (third shoulder angle's zero)
``_A12``                3       ``a1 x a2``
``_LO``, ``_HI``        4, 4    lower and upper joint limits [rad]
``_QN``                 4       arm joint values of the neutral posture [rad]
``_L1`` ... ``_SPHI``   13      scalars: ``l1``, ``l2``, ``h``, ``rho`` [m], ``phi0`` [rad], ``d_min``,
                                ``d_max`` [m], ``a1.a2``, ``1 / (1 - (a1.a2)^2)``, ``a2.a3``, whether
                                ``h != 0`` (1.0 or 0.0), ``cos(phi0)``, ``sin(phi0)``
``_PTS``                4 x 3   a point on each joint axis [m] (the screw model)
``_W``                  3       wrist point ``W`` [m]
======================  ======  ==============================================================
"""

from __future__ import annotations

__all__ = ["N_CONSTANTS"]

_S, _A1, _A2, _A3, _A4, _E, _WP, _WQ, _P3, _A12 = 0, 3, 6, 9, 12, 15, 18, 21, 24, 27
_AXES = _A1
_LO, _HI, _QN = 30, 34, 38
_L1, _L2, _H, _RHO, _PHI0, _DMIN, _DMAX, _C12, _INV, _A2X, _HAS_H, _CPHI, _SPHI = range(42, 55)
_PTS, _W = 55, 67
N_CONSTANTS = 70
