"""The robot's wrists from the demonstrator's hands: the hand's direction relative to the forearm, and its
roll from the thumb (issue 19).

**The demonstrator's hand.** Its forearm frame (:func:`forearm_frames`): x along the forearm (elbow to
wrist), z the elbow plane's normal (upper arm × forearm), y = z × x (towards the shoulder's side). The hand
direction is the wrist → ``*_hand_tip`` keypoint in that frame; its angle to x is the hand's *bend*. The
*roll* is the angle about x of the wrist → ``*_thumb`` vector, from y (a handshake: the thumb towards the
shoulder's side of the forearm) towards z.

**The robot's wrist joints**: :func:`~kinretarget.body.wrists.wrist_chain` (found from the model) and
their vectorised forward kinematics (:class:`~kinretarget.body.wrists.WristChain`).

**Calibration.** The robot's hand frames differ per robot: its *straight hand* is its neutral wrist, so
the neutral wrist's hand direction (in the robot's own forearm frame, built from its shoulder, elbow and
wrist points as the demonstrator's) is where the demonstrator's forearm axis goes, and the demonstrator's
hand direction is turned with it (the smallest turn). Likewise the robot's neutral roll is the
demonstrator's handshake.

**Solve.** The roll joint takes the demonstrator's roll where there is a thumb (neutral otherwise); the
other wrist joints take the direction by a few damped Gauss-Newton steps on a vectorised forward kinematics
of the wrist chain (every frame at once: the joints' placements from the model), from the neutral wrist
and again warm-started from the previous frame's solution, the better kept. Every joint is clipped
:data:`LIMIT_MARGIN` inside its limits, then its steps are capped at its velocity limit over the clip's
time steps. A frame whose arm is straight (no elbow plane) or without a hand tip keeps the previous frame's
wrist.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from kinretarget.body.head import LIMIT_MARGIN
from kinretarget.body.wrists import WristChain, wrist_chain
from kinretarget.demonstration import unit_rows

if TYPE_CHECKING:
    from collections.abc import Mapping

    from kinretarget.collision import SelfCollision
    from kinretarget.demonstration import Demonstration
    from kinretarget.robots import Robot

__all__ = ["LIMIT_MARGIN", "HandReport", "forearm_frames", "retarget_wrists"]

_STEPS = 6  # Gauss-Newton steps per start: two joints converge in three or four
_DAMPING = 1e-4
_STRAIGHT = 0.05  # sin of the elbow angle under which the elbow plane is undefined (3 degrees)


def forearm_frames(shoulder: np.ndarray, elbow: np.ndarray, wrist: np.ndarray) -> np.ndarray:
    """The forearm frames ``(T, 3, 3)`` (columns x, y, z: see the module) of points ``(T, 3)`` [m]; NaN where
    the arm is straight (the elbow angle's sine under 0.05) or a segment has no length."""
    upper, fore = elbow - shoulder, wrist - elbow
    x = unit_rows(fore)
    normal = np.cross(upper, fore)
    with np.errstate(invalid="ignore", divide="ignore"):
        sine = np.linalg.norm(normal, axis=1) / (np.linalg.norm(upper, axis=1) * np.linalg.norm(fore, axis=1))
    z = unit_rows(normal)
    z[~(sine > _STRAIGHT)] = np.nan
    out: np.ndarray = np.stack([x, np.cross(z, x), z], axis=2)
    return out


def _align(c: np.ndarray) -> np.ndarray:
    """The smallest rotations ``(T, 3, 3)`` that take x to the unit vectors ``c (T, 3)`` (not opposite x)."""
    x = np.array([1.0, 0.0, 0.0])
    v = np.cross(x, c)
    cos = c[:, 0]
    K = np.zeros((c.shape[0], 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    K -= np.transpose(K, (0, 2, 1))
    out: np.ndarray = np.eye(3) + K + (K @ K) / (1.0 + cos)[:, None, None]
    return out


@dataclass(frozen=True)
class _Arm:
    """One arm's robot geometry per frame at the neutral wrist, from forward kinematics."""

    R_world_elbow: np.ndarray  # (T, 3, 3) the elbow joint's frame
    F: np.ndarray  # (T, 3, 3) the robot's forearm frames


def _robot_arms(robot: Robot, chains: dict[str, WristChain], Q: np.ndarray) -> dict[str, _Arm]:
    """The elbow frames and forearm frames of each arm along ``Q (T, nq)`` (one kinematics pass per frame)."""
    model, data = robot.model, robot.model.createData()
    T = Q.shape[0]
    R = {s: np.empty((T, 3, 3)) for s in chains}
    pts = {s: np.empty((3, T, 3)) for s in chains}
    for t in range(T):
        pin.forwardKinematics(model, data, Q[t])
        for s, c in chains.items():
            M = data.oMi[c.elbow]
            R[s][t] = M.rotation
            pts[s][0, t] = data.oMi[c.shoulder].translation
            pts[s][1, t] = M.translation
            pts[s][2, t] = pin.updateFramePlacement(model, data, c.wrist_frame).translation
    return {s: _Arm(R[s], forearm_frames(*pts[s])) for s in chains}


def _solve_direction(chain: WristChain, target: np.ndarray, q0: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Damped Gauss-Newton on the joints ``free`` for hand directions ``target (T, 3)`` (unit, elbow frame)
    from ``q0 (T, k)``, each step clipped to the limits (:meth:`WristChain.unit_direction_jacobian`)."""
    q = q0.copy()
    for _ in range(_STEPS):
        d, J_all = chain.unit_direction_jacobian(q)
        r = d - target
        J = J_all[:, :, free]
        JT = np.transpose(J, (0, 2, 1))
        step = np.linalg.solve(JT @ J + _DAMPING * np.eye(free.size), -(JT @ r[:, :, None]))[:, :, 0]
        q[:, free] = np.clip(q[:, free] + step, chain.lower[free], chain.upper[free])
    return q


def _rate_capped(q: np.ndarray, time: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """``q (T, k)`` [rad] followed with steps of at most ``speed (k,)`` [rad/s] over the steps of ``time``."""
    step = np.diff(time)[:, None] * speed
    if not (np.abs(np.diff(q, axis=0)) > step).any():
        return q
    out = q.copy()
    for t in range(1, q.shape[0]):
        out[t] = np.clip(q[t], out[t - 1] - step[t - 1], out[t - 1] + step[t - 1])
    return out


@dataclass(frozen=True)
class HandReport:
    """What the wrists did, per arm.

    Attributes:
        joints: the wrist joints moved.
        bend: ``(T,)`` the demonstrator's hand bend: its angle to the forearm [rad] (NaN: no direction).
        error: ``(T,)`` the angle between the robot's hand direction and the wanted one [rad].
        fell_back: ``(T,)`` frames whose wanted wrist made the arm collide (it took the nearest valid).
    """

    joints: dict[str, tuple[str, ...]]
    bend: dict[str, np.ndarray]
    error: dict[str, np.ndarray]
    fell_back: dict[str, np.ndarray]

    def summary(self) -> dict[str, Any]:
        """Per arm, the bend and the error [deg] (median, p95) and the frames fallen back."""

        def stats(a: np.ndarray) -> dict[str, float]:
            a = np.degrees(a[np.isfinite(a)]) if np.isfinite(a).any() else np.zeros(1)
            return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95))}

        return {
            side: {
                "joints": list(self.joints[side]),
                "demonstrator_bend_deg": stats(self.bend[side]),
                "direction_error_deg": stats(self.error[side]),
                "fell_back_frames": int(self.fell_back[side].sum()),
            }
            for side in self.joints
        }


def wanted_wrists(
    demo: Demonstration, chain: WristChain, arm: _Arm
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The wrist angles ``(T, k)`` [rad] of one arm (clipped, velocity-capped), the hand directions wanted
    ``(T, 3)`` in the elbow frame (NaN: none), the demonstrator's bend ``(T,)`` [rad] and the frames solved."""
    side = chain.side
    F_d = forearm_frames(demo[f"{side}_shoulder"], demo[f"{side}_elbow"], demo[f"{side}_wrist"])
    c_d = unit_rows(np.einsum("tji,tj->ti", F_d, demo[f"{side}_hand_tip"] - demo[f"{side}_wrist"]))
    T, k = c_d.shape[0], len(chain.names)
    neutral = np.tile(chain.neutral, (T, 1))
    h0 = np.einsum("tij,tj->ti", arm.R_world_elbow, unit_rows(chain.hand_direction(neutral)))
    c0 = np.einsum("tji,tj->ti", arm.F, h0)  # the robot's straight hand in its forearm frame
    c_r = np.einsum("tij,tj->ti", _align(c0), c_d)
    target = np.einsum("tji,tj->ti", arm.R_world_elbow, np.einsum("tij,tj->ti", arm.F, c_r))
    ok = np.isfinite(target).all(axis=1)
    q0 = neutral.copy()
    if chain.roll >= 0 and f"{side}_thumb" in demo.keypoints:
        u = np.einsum("tji,tj->ti", F_d, demo[f"{side}_thumb"] - demo[f"{side}_wrist"])
        roll = np.arctan2(u[:, 2], u[:, 1])
        good = np.isfinite(roll) & (np.hypot(u[:, 1], u[:, 2]) > 1e-3)
        if good.any():
            roll[good] = np.unwrap(roll[good])
            axis = np.einsum("tij,j->ti", arm.R_world_elbow, chain.R_parent[0] @ chain.axes[0])  # roll first
            sign = np.sign(np.einsum("ti,ti->t", axis, arm.F[:, :, 0]))
            value = chain.neutral[chain.roll] + np.where(good & np.isfinite(sign), sign * roll, 0.0)
            q0[:, chain.roll] = np.clip(np.nan_to_num(value), chain.lower[chain.roll], chain.upper[chain.roll])
    free = np.array([i for i in range(k) if i != chain.roll])
    q = q0
    if ok.any():
        first = _solve_direction(chain, target[ok], q0[ok], free)
        e1 = np.linalg.norm(unit_rows(chain.hand_direction(first)) - target[ok], axis=1)
        again = np.flatnonzero(e1 > 1e-6)[1:]  # not reached (a limit, or a poor start): from the previous frame
        if again.size:
            warm = first[again - 1]
            if chain.roll >= 0:
                warm[:, chain.roll] = first[again, chain.roll]  # the roll is the thumb's, not solved
            second = _solve_direction(chain, target[ok][again], warm, free)
            e2 = np.linalg.norm(unit_rows(chain.hand_direction(second)) - target[ok][again], axis=1)
            first[again] = np.where((e2 < e1[again] - 1e-9)[:, None], second, first[again])
        q = q0.copy()
        q[ok] = first
    for t in np.flatnonzero(~ok):  # no direction: the previous frame's wrist (neutral at the start)
        q[t] = q[t - 1] if t else chain.neutral
    q = _rate_capped(q, np.asarray(demo.time, dtype=float), chain.velocity)
    return q, target, np.arccos(np.clip(c_d[:, 0], -1.0, 1.0)), ok


def _forward(
    Q: np.ndarray, chain: WristChain, wanted: np.ndarray, bad: np.ndarray, step: np.ndarray, checker: SelfCollision
) -> np.ndarray:
    """One arm's wrists along ``wanted (T, k)``, capped at ``step (T, k)`` from the previous frame; a frame in
    ``bad`` (or whose capped wrist was not checked) takes the first of the capped wrist, the previous frame's,
    a capped step towards neutral that keeps the arm free, else neutral (the arm was checked with it)."""
    idx = chain.idx_q
    final = wanted.copy()
    for t in range(Q.shape[0]):
        previous = final[t - 1] if t else chain.neutral
        capped = np.clip(wanted[t], previous - step[t], previous + step[t])
        if not bad[t] and np.array_equal(capped, wanted[t]):
            continue
        toward = previous + np.clip(chain.neutral - previous, -step[t], step[t])
        tried = [] if bad[t] and np.array_equal(capped, wanted[t]) else [capped]
        q = Q[t].copy()
        final[t] = chain.neutral
        for candidate in (*tried, previous, toward):
            q[idx] = candidate
            if not checker.arm_in_collision(chain.side, q):
                final[t] = candidate
                break
    return final


def _backward_capped(q: np.ndarray, step: np.ndarray) -> np.ndarray:
    """``q (T, k)`` with each frame within ``step`` of the next one's, from the end (a wrist that must be back
    at neutral at frame t starts to go there before it)."""
    out = q.copy()
    for t in np.flatnonzero((np.abs(np.diff(q, axis=0)) > step[1:] + 1e-12).any(axis=1))[::-1]:
        for s in range(t, -1, -1):
            capped = np.clip(out[s], out[s + 1] - step[s + 1], out[s + 1] + step[s + 1])
            if np.array_equal(capped, out[s]):
                break
            out[s] = capped
    return out


def _keep_valid(
    Q: np.ndarray, chain: WristChain, wanted: np.ndarray, time: np.ndarray, checker: SelfCollision | None
) -> np.ndarray:
    """Puts one arm's wrists ``wanted (T, k)`` into ``Q (T, nq)`` in place, where its checker finds the arm free;
    elsewhere the nearest valid (:func:`_forward`), and the frames before a fallback eased into it
    (:func:`_backward_capped`), every step within the velocity limits. Returns the frames whose wrist is not
    the wanted one."""
    idx = chain.idx_q
    Q_try = Q.copy()
    Q_try[:, idx] = wanted
    # the rest of the arm was checked at its pose: only the pairs with a geometry the wrist moves can change
    query = (
        None if checker is None else checker.arm_query_batch(chain.side, checker.robot.model.getJointId(chain.names[0]))
    )
    bad = query(Q_try) if query is not None else np.zeros(len(Q), bool)
    if checker is None or query is None or not bad.any():
        Q[:, idx] = wanted
        return np.zeros(Q.shape[0], dtype=bool)
    step = np.concatenate([[0.0], np.diff(time)])[:, None] * chain.velocity
    target = wanted
    for _ in range(4):  # a fallback eased into from before; those frames checked again
        final = _forward(Q, chain, target, bad, step, checker)
        back = _backward_capped(final, step)
        moved = np.flatnonzero((back != final).any(axis=1))
        bad = np.zeros(Q.shape[0], dtype=bool)
        if moved.size:
            Q_try[:, idx] = back
            bad[moved] = query(np.ascontiguousarray(Q_try[moved]))
        target = back
        if not bad.any():
            break
    Q[:, idx] = target if not bad.any() else final
    fell: np.ndarray = (np.abs(Q[:, idx] - wanted) > 1e-9).any(axis=1)
    return fell


def retarget_wrists(
    demo: Demonstration,
    robot: Robot,
    Q: np.ndarray,
    checker: SelfCollision | None,
    wrists: Mapping[str, WristChain | None] | None = None,
) -> HandReport | None:
    """The wrists of ``demo``'s hands put into the whole-body configurations ``Q (T, nq)`` (neutral wrists,
    arms selected) in place, each arm kept free of collision under ``checker`` (see the module); ``None``
    (``Q`` unchanged) where the demonstration has no hand tips or the robot no wrist joints. ``wrists``: per
    arm, :func:`wrist_chain` of ``robot``, built once by a caller of many clips (default: built here)."""
    built = wrists if wrists is not None else {side: wrist_chain(robot, side) for side in robot.arms}
    chains = {s: c for s, c in built.items() if c is not None and f"{s}_hand_tip" in demo.keypoints}
    if not chains:
        return None
    arms = _robot_arms(robot, chains, Q)
    time = np.asarray(demo.time, dtype=float)
    bend, error, fell = {}, {}, {}
    for side, chain in chains.items():
        wanted, target, bend[side], ok = wanted_wrists(demo, chain, arms[side])
        fell[side] = _keep_valid(Q, chain, wanted, time, checker)
        d = unit_rows(chain.hand_direction(Q[:, chain.idx_q]))
        error[side] = np.where(ok, np.arccos(np.clip(np.einsum("ti,ti->t", d, target), -1.0, 1.0)), np.nan)
    return HandReport({s: c.names for s, c in chains.items()}, bend, error, fell)
