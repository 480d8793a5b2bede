"""Arms: one shoulder + elbow chain of a robot, measured from its Pinocchio model, with its IK.

An :class:`Arm` is built once from the model at a reference posture (the neutral one by default). Joint
and frame names are resolved to indices here; the solver works on the constants of
:class:`~kinretarget.ik.geometry.ArmGeometry` and never looks a name up again, and how it solves the arm
(closed form, or closed form and refinement) is chosen here too, once (``ArmChain.method``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from kinretarget.errors import ArmStructureError, InvalidInputError, RobotModelError, UnknownNameError
from kinretarget.ik.chain import ArmChain, Refiner
from kinretarget.ik.geometry import ArmGeometry, screw_forward
from kinretarget.ik.methods import method_for
from kinretarget.ik.solution import ArmSolution
from kinretarget.ik.solve import solve_arm
from kinretarget.options import SIDES, choice
from kinretarget.specs import ArmSpec

__all__ = ["Arm"]

SPHERICAL_TOL = 1e-10  # [m] shoulder axes closer than this to one point make an exactly spherical shoulder
_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}


def shoulder_centre(points: np.ndarray, axes: np.ndarray) -> tuple[np.ndarray, float]:
    """The shoulder centre of three axis lines ``points[i] + t axes[i]`` and their largest distance from it [m].

    The least-squares point nearest to the lines, or, where the last two axes meet, their meeting point.

    Raises:
        ArmStructureError: the axes are parallel.
    """
    A = np.zeros((3, 3))
    rhs = np.zeros(3)
    for p, a in zip(points, axes, strict=True):
        M = np.eye(3) - np.outer(a, a)
        A += M
        rhs += M @ p
    if np.linalg.cond(A) > 1e12:
        raise ArmStructureError("the shoulder axes are parallel, so they do not define a shoulder centre")
    S = np.linalg.solve(A, rhs)
    # where the last two shoulder axes meet (talos: arm_1 alone is offset), their meeting point is the
    # real shoulder joint and the nearest spherical idealisation moves only the first axis
    p2, a2, p3, a3 = points[1], axes[1], points[2], axes[2]
    c = np.cross(a2, a3)
    if np.linalg.norm(c) > 1e-6:
        t = np.linalg.solve(np.array([a2, -a3, c]).T, p3 - p2)
        x2, x3 = p2 + t[0] * a2, p3 + t[1] * a3
        if np.linalg.norm(x2 - x3) < SPHERICAL_TOL:
            S = 0.5 * (x2 + x3)
    dist = max(float(np.linalg.norm((np.eye(3) - np.outer(a, a)) @ (S - p))) for p, a in zip(points, axes, strict=True))
    return S, dist


def _chain_ids(model: pin.Model, spec: ArmSpec, robot_name: str) -> tuple[list[int], int]:
    """The Pinocchio indices of the arm's four joints and of its wrist frame, checked.

    Raises:
        UnknownNameError: a joint or the wrist frame is not in the model (the message lists names).
        ArmStructureError: the joints are not revolute or not one chain, or the wrist does not follow the elbow.
    """
    names = [str(n) for n in model.names[1:]]
    ids = []
    for j in spec.joints:
        if not model.existJointName(j):
            raise UnknownNameError("joint", j, names, hint=f"robot {robot_name!r}, {spec.side} arm")
        jid = int(model.getJointId(j))
        short = model.joints[jid].shortname()
        if short not in _REVOLUTE:
            raise ArmStructureError(
                f"{robot_name} {spec.side} arm: joint {j!r} is a {short}, the elbow-circle IK needs revolute joints"
            )
        ids.append(jid)
    for parent, child in itertools.pairwise(ids):
        if parent not in list(model.supports[child]):
            raise ArmStructureError(
                f"{robot_name} {spec.side} arm: joint {model.names[child]!r} does not come after "
                f"{model.names[parent]!r} in the kinematic chain; list the joints from the torso outwards"
            )
    if not model.existFrame(spec.wrist_frame):
        raise UnknownNameError(
            "frame",
            spec.wrist_frame,
            [f.name for f in model.frames],
            hint=f"robot {robot_name!r} wrist frame",
        )
    fid = int(model.getFrameId(spec.wrist_frame))
    if ids[3] not in list(model.supports[model.frames[fid].parentJoint]):
        raise ArmStructureError(
            f"{robot_name} {spec.side} arm: wrist frame {spec.wrist_frame!r} does not move with the elbow "
            f"{spec.joints[3]!r}; choose a frame on the forearm or hand"
        )
    return ids, fid


def _limits(model: pin.Model, spec: ArmSpec, q_index: np.ndarray, robot_name: str) -> tuple[np.ndarray, np.ndarray]:
    """The arm joints' lower and upper position limits [rad], checked.

    Raises:
        RobotModelError: a lower limit above its upper one.
    """
    lower = model.lowerPositionLimit[q_index].astype(float)
    upper = model.upperPositionLimit[q_index].astype(float)
    for j, lo, hi in zip(spec.joints, lower.tolist(), upper.tolist(), strict=True):
        if not lo <= hi:
            raise RobotModelError(
                f"{robot_name} {spec.side} arm: joint {j!r} has lower limit {lo:g} above its upper limit {hi:g}"
            )
    return lower, upper


def _screw_axes(
    model: pin.Model, data: pin.Data, spec: ArmSpec, ids: list[int], v_index: np.ndarray, robot_name: str
) -> tuple[np.ndarray, np.ndarray]:
    """Unit axes and a point on each ``(4, 3)`` of the arm joints, from the joint Jacobians in ``data`` [m].

    Raises:
        RobotModelError: a joint with a zero axis.
    """
    axes, points = [], []
    for j, jid, vi in zip(spec.joints, ids, v_index, strict=True):
        J = pin.getJointJacobian(model, data, jid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        a = J[3:, vi]
        norm = float(np.linalg.norm(a))
        if not norm > 1e-12:
            raise RobotModelError(
                f"{robot_name} {spec.side} arm: joint {j!r} has a zero axis, so it cannot rotate the arm; "
                "give it a non-zero axis in the URDF"
            )
        axes.append(a / norm)
        points.append(data.oMi[jid].translation.copy())
    return np.array(axes), np.array(points)


def _geometry(
    axes: np.ndarray,
    points: np.ndarray,
    W: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    q_neutral: np.ndarray,
    spec: ArmSpec,
    robot_name: str,
) -> ArmGeometry:
    """The solver's constants of an arm with joint ``axes``, ``points (4, 3)`` and wrist ``W (3,)`` [m].

    Raises:
        ArmStructureError: the axes cannot form a shoulder, the elbow axis passes through the shoulder
            centre, or the wrist lies on the elbow axis.
    """
    S, shoulder_offset = shoulder_centre(points[:3], axes[:3])
    for i, k in ((0, 1), (1, 2)):
        if np.linalg.norm(np.cross(axes[i], axes[k])) < 1e-3:
            raise ArmStructureError(
                f"{robot_name} {spec.side} arm: shoulder joints {spec.joints[i]!r} and {spec.joints[k]!r} "
                "have parallel axes, so they cannot form a three-axis shoulder"
            )
    a4, p4 = axes[3], points[3]
    E = p4 + a4 * np.dot(S - p4, a4)  # foot of the perpendicular from S onto the elbow axis
    l1 = float(np.linalg.norm(E - S))
    w = W - E
    h = float(np.dot(w, a4))
    w_perp = w - h * a4
    rho = float(np.linalg.norm(w_perp))
    if l1 < 1e-4:
        raise ArmStructureError(
            f"{robot_name} {spec.side} arm: the elbow axis of {spec.joints[3]!r} passes through the shoulder "
            "centre, so the elbow cannot change the reach; is the joint order right (3 shoulder, then elbow)?"
        )
    if rho < 1e-4:
        raise ArmStructureError(
            f"{robot_name} {spec.side} arm: wrist frame {spec.wrist_frame!r} lies on the elbow axis"
        )
    u_s = (E - S) / l1
    return ArmGeometry(
        S=tuple(S.tolist()),
        axes=tuple(tuple(a.tolist()) for a in axes),  # type: ignore[arg-type]
        points=tuple(tuple(p.tolist()) for p in points),  # type: ignore[arg-type]
        E=tuple(E.tolist()),
        W=tuple(W.tolist()),
        l1=l1,
        l2=float(np.linalg.norm(w)),
        h=h,
        rho=rho,
        phi0=math.atan2(float(np.dot(a4, np.cross(u_s, w_perp))), float(np.dot(u_s, w_perp))),
        lower=tuple(lower.tolist()),
        upper=tuple(upper.tolist()),
        q_neutral=tuple(q_neutral.tolist()),
        shoulder_offset=shoulder_offset,
    )


@dataclass(frozen=True, eq=False)
class Arm(ArmChain):
    """One arm chain of a robot (see :class:`~kinretarget.ik.chain.ArmChain` for its fields), with its IK.

    Built once by :meth:`build`; :meth:`solve` is the analytic elbow-circle IK, :meth:`forward` and
    :meth:`forward_fast` its forward kinematics.
    """

    @staticmethod
    def build(model: pin.Model, spec: ArmSpec, q_reference: np.ndarray, robot_name: str = "") -> Arm:
        """Measure an arm on ``model`` at ``q_reference``.

        Raises:
            UnknownNameError: a joint or the wrist frame is not in the model (the message lists names).
            ArmStructureError: the joints are not revolute, not one chain, or cannot form a shoulder.
            RobotModelError: a joint with a zero axis, or its lower limit above its upper one.
        """
        ids, fid = _chain_ids(model, spec, robot_name)
        q_index = np.array([model.joints[j].idx_q for j in ids])
        v_index = np.array([model.joints[j].idx_v for j in ids])
        lower, upper = _limits(model, spec, q_index, robot_name)
        q_ref = np.array(q_reference, dtype=float)
        q0 = q_ref.copy()
        q0[q_index] = 0.0  # products of exponentials start from the arm at zero
        data = model.createData()
        pin.forwardKinematics(model, data, q0)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, q0)
        axes, points = _screw_axes(model, data, spec, ids, v_index, robot_name)
        W = data.oMf[fid].translation.copy()
        geometry = _geometry(axes, points, W, lower, upper, q_ref[q_index].copy(), spec, robot_name)
        S, E = np.array(geometry.S), np.array(geometry.E)
        line = (W - S) / np.linalg.norm(W - S)
        elbow_parent = int(model.parents[ids[3]])
        spherical = geometry.shoulder_offset < SPHERICAL_TOL
        return Arm(
            robot_name=robot_name,
            side=choice("side", spec.side, SIDES),
            joint_names=tuple(spec.joints),
            joint_ids=tuple(ids),
            q_index=q_index,
            v_index=v_index,
            wrist_frame=spec.wrist_frame,
            wrist_frame_id=fid,
            shoulder=S,
            upper_arm_length=geometry.l1,
            forearm_length=geometry.l2,
            elbow_offset=float(np.linalg.norm((E - S) - np.dot(E - S, line) * line)),
            shoulder_offset=geometry.shoulder_offset,
            spherical=spherical,
            lower=lower,
            upper=upper,
            q_reference=q_ref,
            geometry=geometry,
            model=model,
            method=method_for(spherical=spherical),
            elbow_parent=elbow_parent,
            p_parent_elbow=data.oMi[elbow_parent].actInv(E),
        )

    # -- configuration ----------------------------------------------------------------------------------
    @property
    def reach(self) -> tuple[float, float]:
        """Smallest and largest shoulder-to-wrist distance [m] (of the idealised arm for an offset shoulder,
        which reaches up to twice its axis offsets further)."""
        return self.geometry.d_min, self.geometry.d_max

    def configuration(self, q_arm: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
        """Write arm values into full configurations.

        Args:
            q_arm: arm joint values ``(..., 4)`` [rad].
            q: full configuration(s) to start from (default: the arm's reference posture).

        Returns:
            Full configurations ``(..., nq)``; the input ``q`` is not modified.
        """
        q_arm = self._check_q_arm(q_arm)
        base = self.q_reference if q is None else np.asarray(q, dtype=float)
        if q_arm.shape == (4,) and base.shape == (self.model.nq,):
            one = base.copy()
            one[self.q_index] = q_arm
            return one
        if base.shape[-1] != self.model.nq:
            raise InvalidInputError(
                f"q must have {self.model.nq} entries for robot {self.robot_name!r}, got {base.shape}"
            )
        out = np.broadcast_to(base, (*np.broadcast_shapes(q_arm.shape[:-1], base.shape[:-1]), self.model.nq)).copy()
        out[..., self.q_index] = q_arm
        return out

    def _check_q_arm(self, q_arm: np.ndarray | Sequence[float]) -> np.ndarray:
        a = np.asarray(q_arm, dtype=float)
        if a.ndim == 0 or a.shape[-1] != 4:
            raise InvalidInputError(f"arm joint values must have shape (..., 4) for {self.joint_names}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise InvalidInputError("arm joint values contain NaN or infinite entries")
        return a

    # -- kinematics -------------------------------------------------------------------------------------
    def forward(self, q_arm: np.ndarray | Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """Wrist and elbow positions via Pinocchio forward kinematics (other joints at the reference posture).

        Args:
            q_arm: arm joint values ``(..., 4)`` [rad].

        Returns:
            ``(p_world_wrist, p_world_elbow)``, each ``(..., 3)`` [m].
        """
        a = self._check_q_arm(q_arm)
        flat = a.reshape(-1, 4)
        data = self.model.createData()
        q = self.q_reference.copy()
        wrist = np.empty((flat.shape[0], 3))
        elbow = np.empty((flat.shape[0], 3))
        for i, qa in enumerate(flat):
            q[self.q_index] = qa
            pin.forwardKinematics(self.model, data, q)
            wrist[i] = pin.updateFramePlacement(self.model, data, self.wrist_frame_id).translation
            elbow[i] = data.oMi[self.elbow_parent].act(self.p_parent_elbow)
        return wrist.reshape(*a.shape[:-1], 3), elbow.reshape(*a.shape[:-1], 3)

    def forward_fast(self, q_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised forward kinematics on the arm's screw model; equal to :meth:`forward` to ~1e-15 m."""
        a = self._check_q_arm(q_arm)
        W, E, _, _ = screw_forward(self.geometry, a.reshape(-1, 4))
        return W.reshape(*a.shape[:-1], 3), E.reshape(*a.shape[:-1], 3)

    def solve(
        self,
        p_world_wrist: np.ndarray | Sequence[float],
        swivel: float | np.ndarray | None = None,
        previous: np.ndarray | Sequence[float] | None = None,
        refiner: Refiner | None = None,
    ) -> ArmSolution:
        """Analytic elbow-circle IK (003 App. B), vectorised over leading dimensions.

        Args:
            p_world_wrist: wrist targets ``(..., 3)`` [m] in the world frame. A target out of reach is
                clamped onto the reachable shell (status ``CLAMPED``; ``wrist`` is where the pose puts the
                wrist). Targets with a coordinate beyond :data:`~kinretarget.checks.MAX_COORDINATE`
                (1000 m) are refused rather than clamped: no arm reaches that far, such a target is a unit
                mistake, and far beyond it the squared distances of the solver overflow.
            swivel: swivel angle(s) [rad], broadcast to the batch; 0 is the lowest elbow on the circle.
            previous: previous arm joint values ``(..., 4)`` [rad]; without ``swivel`` the elbow axis is the
                one closest to the previous one (003 step 3); they also pick between solution branches. On an
                offset shoulder the previous real elbow's swivel is kept and the refinement starts from them.
            refiner: numeric refinement for non-spherical shoulders (default
                :class:`~kinretarget.ik.refine.DampedLeastSquares`).

        Returns:
            An :class:`ArmSolution` with ``q (..., 4)`` and per-sample status.

        Raises:
            InvalidInputError: targets, swivels or previous values that are not numbers (strings, complex
                numbers, other objects), of a shape that does not broadcast, NaN or infinite, or targets
                beyond ``MAX_COORDINATE``.
        """
        return solve_arm(self, p_world_wrist, swivel, previous, refiner)

    def at(self, q_reference: np.ndarray) -> Arm:
        """The same arm measured with the rest of the body at ``q_reference`` (e.g. a bent torso)."""
        spec = ArmSpec(side=self.side, joints=self.joint_names, wrist_frame=self.wrist_frame)  # type: ignore[arg-type]
        return Arm.build(self.model, spec, q_reference, self.robot_name)
