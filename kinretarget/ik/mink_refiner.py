"""mink as the refinement backend of the elbow-circle IK (the alternative to damped least squares)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np
import pinocchio as pin

from kinretarget.ik.chain import RefineResult
from kinretarget.ik.geometry import screw_forward
from kinretarget.ik.mink_backend import MinkPointIK
from kinretarget.mujoco_model import FREE_JOINT_NAME, build_mujoco_model

if TYPE_CHECKING:
    from kinretarget.ik.chain import ArmChain
    from kinretarget.specs import RobotSpec

__all__ = ["MinkRefiner", "UrdfRobot"]


class UrdfRobot(Protocol):
    """What :class:`MinkRefiner` reads of a robot; a :class:`kinretarget.robots.Robot` has all of it."""

    spec: RobotSpec
    urdf_path: Path
    package_dirs: list[Path]
    model: pin.Model
    T_world_model: pin.SE3


@dataclass
class MinkRefiner:
    """Refine with mink's QP IK on a MuJoCo model built from the robot's URDF.

    The wrist goes to the target; a low-weight second task holds the elbow where the closed form put
    it, which keeps the swivel. Much slower than :class:`~kinretarget.ik.refine.DampedLeastSquares`
    (a QP per iteration); it is here for users who already trust mink, and for comparison.

    Attributes:
        robot: the robot whose arms are refined.
        tol: wrist position tolerance [m].
        max_iterations: iteration cap per target.
    """

    robot: UrdfRobot
    tol: float = 1e-9
    max_iterations: int = 200
    _ik: dict[str, MinkPointIK] = field(default_factory=dict, repr=False)

    def _solver(self, arm: ArmChain) -> MinkPointIK:
        if arm.side not in self._ik:
            robot = self.robot
            mj = build_mujoco_model(
                robot.urdf_path, robot.package_dirs, free_base=robot.spec.base == "free", collision_meshes=False
            )
            model = robot.model
            elbow_frame = next(
                f for f in model.frames if f.parentJoint == arm.elbow_parent and f.type == pin.FrameType.BODY
            )
            wrist_frame = model.frames[arm.wrist_frame_id]
            # other joints are frozen at the arm's reference posture, matched by name
            q_rest = mj.qpos0.copy()
            for j in range(1, model.njoints):
                name = str(model.names[j])
                if name == FREE_JOINT_NAME or model.joints[j].nq != 1:
                    continue
                jid = mj.joint(name).id
                q_rest[mj.jnt_qposadr[jid]] = arm.q_reference[model.joints[j].idx_q]
            self._ik[arm.side] = MinkPointIK(
                mj,
                arm.joint_names,
                wrist_frame.name,
                np.zeros(3) if wrist_frame.type == pin.FrameType.BODY else wrist_frame.placement.translation,
                elbow_body_name=elbow_frame.name,
                elbow_point_in_body=elbow_frame.placement.actInv(arm.p_parent_elbow),
                q_rest=q_rest,
            )
        return self._ik[arm.side]

    def refine(self, arm: ArmChain, q0: np.ndarray, target: np.ndarray, psi: np.ndarray) -> RefineResult:
        """See :class:`~kinretarget.ik.refine.Refiner`; the swivel is held through the elbow task."""
        del psi  # held through the elbow position the closed form chose
        ik = self._solver(arm)
        R_model_world = self.robot.T_world_model.rotation.T
        _, elbow0, _, _ = screw_forward(arm.geometry, q0)
        N = q0.shape[0]
        q = np.empty_like(q0)
        iterations = np.zeros(N, dtype=np.int32)
        for i in range(N):
            q[i], iterations[i], _ = ik.solve(
                R_model_world @ target[i],
                q0[i],
                p_world_elbow=R_model_world @ elbow0[i],
                tol=self.tol,
                max_iters=self.max_iterations,
            )
        wrist, elbow, _, _ = screw_forward(arm.geometry, q)
        error = np.linalg.norm(wrist - target, axis=1)
        return RefineResult(q, elbow, wrist, iterations, error, error < max(self.tol, 1e-9))
