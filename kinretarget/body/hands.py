"""The robot's wrists from the demonstrator's hands: the hand's direction relative to the forearm, and its
roll from the thumb (issue 19).

**The demonstrator's hand.** Its forearm frame (:func:`forearm_frames`): x along the forearm (elbow to
wrist), z the elbow plane's normal (upper arm × forearm), y = z × x (towards the shoulder's side). The hand
direction is the wrist → ``*_hand_tip`` keypoint in that frame; its angle to x is the hand's *bend*. The
*roll* is the angle about x of the wrist → ``*_thumb`` vector, from y (a handshake: the thumb towards the
shoulder's side of the forearm) towards z.

**The robot's wrist joints** (:func:`wrist_chain`, found from the model): the revolute joints after the
arm's elbow joint, up to three, while each is the only moving child of the one before (g1 roll, pitch, yaw;
talos ``arm_*_5/6/7``; romeo ``*WristRoll/Yaw/Pitch``; icub ``*_wrist_prosup/pitch/yaw``; hoap has none).
The hand point is the mean of the origins of the frames the last one carries (away from its origin; the
fingers have joints of their own). The *roll joint* is the wrist joint whose axis at the neutral posture is
along the forearm.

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
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from kinretarget.body.ankles import joint_axis
from kinretarget.body.head import LIMIT_MARGIN
from kinretarget.demonstration import unit_rows

if TYPE_CHECKING:
    from collections.abc import Mapping

    from kinretarget.collision import SelfCollision
    from kinretarget.demonstration import Demonstration
    from kinretarget.robots import Robot

__all__ = ["LIMIT_MARGIN", "HandReport", "WristChain", "forearm_frames", "retarget_wrists", "wrist_chain"]

_STEPS = 6  # Gauss-Newton steps per start: two joints converge in three or four
_DAMPING = 1e-4
_STRAIGHT = 0.05  # sin of the elbow angle under which the elbow plane is undefined (3 degrees)
_ROLL_AXIS = 0.9  # |cos| of the angle between a joint axis and the forearm for a roll joint


def _rodrigues_terms(R_parent: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """``R_parent @ Rot(axis, q) = A + cos(q) B + sin(q) C`` (Rodrigues): ``[A | B | C]`` as ``(3, 9)``, ``axis``
    a unit vector. One matrix product per joint and frame then serves the whole batch."""
    aa = np.outer(axis, axis)
    cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.concatenate([R_parent @ aa, R_parent @ (np.eye(3) - aa), R_parent @ cross], axis=1)


def _rows(R: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``R (T, 3, 3) @ M`` for one ``M`` ``(3,)`` or ``(3, m)``, as a single product over all rows."""
    T = R.shape[0]
    out: np.ndarray = (R.reshape(3 * T, 3) @ M).reshape(T, 3, *M.shape[1:])
    return out


@dataclass(frozen=True)
class WristChain:
    """One arm's wrist joints and its hand, in the frame of the arm's elbow joint.

    Attributes:
        side: the arm.
        names: the wrist joints, in chain order.
        idx_q: their indices in the configuration ``(k,)``.
        axes: their axes in their own frames ``(k, 3)``.
        R_parent: each joint's placement's rotation in its parent's frame (the first: the elbow's) ``(k, 3, 3)``.
        p_parent: its translation ``(k, 3)`` [m].
        wrist_joint: the index in the chain of the joint that carries the arm's wrist frame (-1: the elbow).
        p_wrist: the wrist frame's origin in that joint's frame ``(3,)`` [m].
        p_hand: the hand point in the last joint's frame ``(3,)`` [m].
        roll: the index in the chain of the roll joint (-1: none).
        lower: the joints' lower limits, :data:`LIMIT_MARGIN` inside ``(k,)`` [rad].
        upper: their upper limits, likewise ``(k,)`` [rad].
        velocity: their velocity limits ``(k,)`` [rad/s].
        neutral: their neutral values ``(k,)`` [rad].
        elbow: the elbow joint's id; shoulder: the arm's first joint's id; wrist_frame: the wrist frame's id.
    """

    side: str
    names: tuple[str, ...]
    idx_q: np.ndarray
    axes: np.ndarray
    R_parent: np.ndarray
    p_parent: np.ndarray
    wrist_joint: int
    p_wrist: np.ndarray
    p_hand: np.ndarray
    roll: int
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    neutral: np.ndarray
    elbow: int
    shoulder: int
    wrist_frame: int

    @cached_property
    def _terms(self) -> np.ndarray:
        """Per joint, its :func:`_rodrigues_terms` ``(k, 3, 9)`` (constants of the chain)."""
        return np.array([_rodrigues_terms(R, a) for R, a in zip(self.R_parent, self.axes, strict=True)])

    def hand_direction(self, q: np.ndarray) -> np.ndarray:
        """The wrist → hand point vectors ``(T, 3)`` [m] in the elbow joint's frame at wrist angles ``q (T, k)``."""
        return self._walk(q, jacobian=False)[0]

    def unit_direction_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The unit hand directions ``(T, 3)`` (:meth:`hand_direction`, normalised) and their derivatives by
        the wrist angles ``(T, 3, k)`` [1/rad]: a joint turns the hand point about its axis, and the wrist
        point with it when the wrist frame is on or beyond it."""
        v, J = self._walk(q, jacobian=True)
        n = np.linalg.norm(v, axis=1)
        u = v / n[:, None]
        # d(v / |v|) = (I - u u^T) dv / |v|
        J_u = (J - u[:, :, None] * np.einsum("ti,tik->tk", u, J)[:, None, :]) / n[:, None, None]
        return u, J_u

    def _walk(self, q: np.ndarray, jacobian: bool) -> tuple[np.ndarray, np.ndarray]:
        """The wrist → hand vectors ``(T, 3)`` and, if ``jacobian``, their derivatives ``(T, 3, k)`` (else empty)."""
        T, k = q.shape[0], len(self.names)
        R = np.broadcast_to(np.eye(3), (T, 3, 3))
        p = np.zeros((T, 3))
        wrist = np.broadcast_to(self.p_wrist, (T, 3)) if self.wrist_joint < 0 else None
        origins, axes = [], []
        for i in range(k):
            p = p + _rows(R, self.p_parent[i])
            RABC = _rows(R, self._terms[i])
            c, s = np.cos(q[:, i])[:, None, None], np.sin(q[:, i])[:, None, None]
            R = RABC[:, :, 0:3] + c * RABC[:, :, 3:6] + s * RABC[:, :, 6:9]
            if i == self.wrist_joint:
                wrist = p + _rows(R, self.p_wrist)
            if jacobian:  # a joint's origin and axis do not move with its own angle
                origins.append(p)
                axes.append(_rows(R, self.axes[i]))
        assert wrist is not None
        hand = p + _rows(R, self.p_hand)
        v: np.ndarray = hand - wrist
        J = np.empty((T, 3, k if jacobian else 0))
        for i in range(J.shape[2]):  # the wrist point turns with the joints up to its own
            J[:, :, i] = np.cross(axes[i], v if i <= self.wrist_joint else hand - origins[i])
        return v, J


def wrist_chain(robot: Robot, side: str) -> WristChain | None:
    """The wrist joints of arm ``side`` and its hand point (see the module); ``None`` without wrist joints or
    a hand point (hoap: its hand is on the elbow's link)."""
    model = robot.model
    arm = robot.arms[side]
    elbow = arm.joint_ids[3]
    chain: list[int] = []
    j = elbow
    while len(chain) < 3:
        moving = [c for c in range(1, model.njoints) if model.parents[c] == j and model.nqs[c] == 1]
        moving = [c for c in moving if float(model.velocityLimit[model.joints[c].idx_v]) > 0.0]
        if len(moving) != 1:
            break
        j = moving[0]
        chain.append(j)
    frames = [f for f in model.frames if chain and f.parentJoint == chain[-1]]
    tips = [np.array(f.placement.translation) for f in frames if np.linalg.norm(f.placement.translation) > 1e-3]
    if not chain or not tips:
        return None
    wf = model.getFrameId(robot.spec.arms[side].wrist_frame)
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.q_neutral)
    forearm = unit_rows(data.oMf[wf].translation - data.oMi[elbow].translation)
    idx_q = np.array([model.joints[c].idx_q for c in chain])
    axes = np.array([joint_axis(model, c) for c in chain])
    world_axes = [data.oMi[c].rotation @ a for c, a in zip(chain, axes, strict=True)]
    rolls = [i for i, a in enumerate(world_axes) if abs(float(a @ forearm)) > _ROLL_AXIS]
    parent = int(model.frames[wf].parentJoint)
    return WristChain(
        side=side,
        names=tuple(model.names[c] for c in chain),
        idx_q=idx_q,
        axes=axes,
        R_parent=np.array([model.jointPlacements[c].rotation for c in chain]),
        p_parent=np.array([model.jointPlacements[c].translation for c in chain]),
        wrist_joint=chain.index(parent) if parent in chain else -1,
        p_wrist=np.array(model.frames[wf].placement.translation),
        p_hand=np.mean(tips, axis=0),
        roll=rolls[0] if rolls else -1,
        lower=model.lowerPositionLimit[idx_q] + LIMIT_MARGIN,
        upper=model.upperPositionLimit[idx_q] - LIMIT_MARGIN,
        velocity=np.array([float(model.velocityLimit[model.joints[c].idx_v]) for c in chain]),
        neutral=np.clip(robot.q_neutral[idx_q], model.lowerPositionLimit[idx_q], model.upperPositionLimit[idx_q]),
        elbow=elbow,
        shoulder=arm.joint_ids[0],
        wrist_frame=wf,
    )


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
