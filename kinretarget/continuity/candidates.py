"""A plan window's candidate poses: ``tracks`` swivel tracks evenly around the elbow circle, each solved
from its own previous pose, and the frame-by-frame pose (:func:`window_candidates`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.continuity.jumps import wrap
from kinretarget.continuity.kernels import offset_tracks, spherical_tracks
from kinretarget.ik.fast import DEFAULT_REFINER

if TYPE_CHECKING:
    from kinretarget.arms import Arm
    from kinretarget.poses import PoseSelector

__all__ = ["SAME", "WindowCandidates", "window_candidates"]

SAME = 1e-9  # [rad]: a candidate this close to the frame-by-frame pose in every joint is that pose


@dataclass(frozen=True)
class WindowCandidates:
    """The candidate poses of one arm over a window of ``L`` frames: ``M`` tracks, then (column ``M``) the
    frame-by-frame pose.

    Attributes:
        q: the candidates' arm joints ``(L, M + 1, 4)`` [rad].
        psi: their swivels ``(L, M + 1)`` [rad] (the frame-by-frame one may be NaN).
        valid: which candidates are nodes ``(L, M + 1)``: inside the joint limits, not the frame-by-frame
            pose again, and (once checked, :func:`kinretarget.continuity.paths.free_path`) collision-free.
        checked: which candidates' collisions are known ``(L, M + 1)`` (the frame-by-frame poses are).
        clamped: which candidates the IK clamped ``(L, M + 1)``.
        ref: the wanted swivel per frame ``(L,)`` [rad]: the demonstrator's, else the frame-by-frame one,
            else 0.

    ``valid`` and ``checked`` are updated in place as the plan checks collisions.
    """

    q: np.ndarray
    psi: np.ndarray
    valid: np.ndarray
    checked: np.ndarray
    clamped: np.ndarray
    ref: np.ndarray

    @property
    def greedy(self) -> int:
        """The column of the frame-by-frame poses."""
        return self.q.shape[1] - 1


def window_candidates(
    selector: PoseSelector,
    arm: Arm,
    tracks: int,
    P: np.ndarray,
    want: np.ndarray,
    greedy_psi: np.ndarray,
    q_greedy: np.ndarray,
    q_before: np.ndarray,
) -> WindowCandidates:
    """The candidates of one arm over a window.

    Args:
        selector: the selector of the track (its swivel cap per frame).
        arm: the arm.
        tracks: the number of tracks ``M``.
        P: the window's wrist targets ``(L, 3)`` [m].
        want: the wanted swivels ``(L,)`` [rad] (NaN: none).
        greedy_psi: the frame-by-frame swivels ``(L,)`` [rad] (NaN: none).
        q_greedy: the frame-by-frame arm poses ``(L, 4)`` [rad].
        q_before: the arm's pose before the window ``(4,)`` [rad].
    """
    M, L = tracks, P.shape[0]
    ref = np.where(np.isfinite(want), want, greedy_psi)
    ref = np.where(np.isfinite(ref), ref, 0.0)
    q = np.empty((L, M + 1, 4))
    psi = np.empty((L, M + 1))
    valid = np.zeros((L, M + 1), dtype=bool)
    clamped = np.zeros((L, M + 1), dtype=bool)
    offsets = wrap(2.0 * np.pi * np.arange(M) / M)
    _, elbow0 = arm.forward_fast(q_before[None, :])
    cap = selector.max_swivel_step
    if arm.spherical:
        spherical_tracks(
            arm.constants, arm.shoulder, np.ascontiguousarray(P), ref, offsets, cap,
            np.ascontiguousarray(q_before, dtype=float), elbow0[0], q, psi, valid, clamped,
        )  # fmt: skip
    else:
        _offset_tracks(arm, P, ref, offsets, cap, q_before, elbow0, q, psi, valid)
    q[:, M], psi[:, M], valid[:, M] = q_greedy, greedy_psi, True  # the frame-by-frame poses
    # a candidate that is the frame-by-frame pose is that pose: its node stands in (no check, and a plan
    # through it keeps the frame-by-frame flags)
    valid[:, :M] &= np.abs(q[:, :M] - q[:, M:]).max(axis=2) > SAME
    checked = np.zeros_like(valid)
    checked[:, M] = True  # the frame-by-frame poses are valid
    return WindowCandidates(q=q, psi=psi, valid=valid, checked=checked, clamped=clamped, ref=ref)


def _offset_tracks(
    arm: Arm,
    P: np.ndarray,
    ref: np.ndarray,
    offsets: np.ndarray,
    cap: float,
    q_before: np.ndarray,
    elbow0: np.ndarray,
    q: np.ndarray,
    psi: np.ndarray,
    valid: np.ndarray,
) -> None:
    """The tracks of an offset shoulder (refined numerically, :func:`offset_tracks`), as
    :func:`spherical_tracks` does in closed form, into the first ``M`` columns of ``q``, ``psi`` and
    ``valid``; a track that leaves the joint limits stays where it was."""
    offset_tracks(
        arm.constants, arm.shoulder, np.ascontiguousarray(P, dtype=float), ref, offsets, cap,
        np.ascontiguousarray(q_before, dtype=float), elbow0[0], DEFAULT_REFINER.options,
        np.ascontiguousarray(arm.lower, dtype=float), np.ascontiguousarray(arm.upper, dtype=float), q, psi, valid,
    )  # fmt: skip
