"""Numeric point IK with mink (QP differential IK) on a MuJoCo model.

Used to refine the analytic elbow-circle IK and as the speed baseline it is measured against. Only the
named arm joints move: every other DOF, a free base included, is held by a :class:`mink.DofFreezingTask`
equality constraint, so targets are in the world frame of the rest configuration.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import mink
import mujoco
import numpy as np
import numpy.typing as npt
import qpsolvers

from kinretarget.errors import InvalidInputError

__all__ = ["MinkPointIK", "PointSolution"]


class PointSolution(NamedTuple):
    """What :meth:`MinkPointIK.solve` returns."""

    q: np.ndarray
    """The arm joint values [rad]."""
    iterations: int
    """QP steps taken."""
    error: float
    """The final distance of the point from its target [m]."""


# A descent counts as stalled when the hand error has not dropped below _PROGRESS x its last
# reference value for _PATIENCE steps (Gauss-Newton gains orders of magnitude per step near a solution).
_PROGRESS = 0.9
_PATIENCE = 8


class _BodyPointTask(mink.Task):
    """Put a point fixed in a body at a world position; the error is ``p(q) - target`` [m].

    A position-only :class:`mink.FrameTask` would need a site at the point and would take the SE(3)
    log of the pose error, which couples the unused orientation into the position rows; this task uses
    the exact point Jacobian (``mj_jac``) instead, so Gauss-Newton steps are exact.
    """

    def __init__(
        self, model: mujoco.MjModel, body_id: int, point_in_body: np.ndarray, cost: float, lm_damping: float
    ) -> None:
        super().__init__(cost=np.full(3, cost), gain=1.0, lm_damping=lm_damping)
        self.model = model
        self.body_id = body_id
        self.point_in_body = point_in_body
        self.target = np.zeros(3)
        self._jacp = np.zeros((3, model.nv))

    def point_world(self, configuration: mink.Configuration) -> np.ndarray:
        """World position of the point at the configuration's current kinematics [m]."""
        data = configuration.data
        return data.xpos[self.body_id] + data.xmat[self.body_id].reshape(3, 3) @ self.point_in_body

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """Point minus target, world frame [m]."""
        return self.point_world(configuration) - self.target

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """d(point)/dv, world frame, shape (3, nv) [m/rad or m/m]."""
        mujoco.mj_jac(self.model, configuration.data, self._jacp, None, self.point_world(configuration), self.body_id)
        return self._jacp.copy()


class _SubsetConfigurationLimit(mink.ConfigurationLimit):
    """:class:`mink.ConfigurationLimit` restricted to some DOFs.

    The frozen DOFs must not be limited: a frozen joint resting outside its range (a zero rest pose
    on a joint whose range excludes 0) would make ``Δq = 0`` and the limit row contradict each other,
    and the QP infeasible.
    """

    def __init__(self, model: mujoco.MjModel, dofs: Sequence[int], gain: float) -> None:
        super().__init__(model, gain=gain)
        keep = np.isin(self.indices, np.asarray(dofs))
        indices = np.asarray(self.indices)[keep]
        indices.setflags(write=False)
        self.indices = indices
        self.projection_matrix = np.eye(model.nv)[indices] if len(indices) > 0 else None
        if len(getattr(self, "_ball_qposadr", ())) > 0:  # pragma: no cover - URDFs have no ball joints
            raise InvalidInputError("models with limited ball joints are not supported by MinkPointIK")


class MinkPointIK:
    """Place a point of one body at a world position by moving only the given arm joints.

    Built once per (model, arm, point); :meth:`solve` then iterates ``mink.solve_ik`` and integrates
    until the point is within ``tol`` of the target. Joint limits are enforced through
    :class:`mink.ConfigurationLimit`.

    Args:
        mj_model: MuJoCo model, e.g. from :func:`kinretarget.mujoco_model.build_mujoco_model`.
        joint_names: the arm joints, hinge or slide, in the order of ``q_arm`` [rad or m].
        body_name: the body carrying the target point (the wrist link).
        point_in_body: the point in ``body_name``'s frame [m], shape (3,).
        elbow_body_name: optional body carrying an elbow point, to keep the swivel when refining.
        elbow_point_in_body: the elbow point in ``elbow_body_name``'s frame [m]; default the origin.
        elbow_cost: weight of the elbow task relative to the hand task's 1 [-].
        q_rest: full ``qpos`` the non-arm DOFs are frozen at (length ``nq``); default ``qpos0``.
        solver: qpsolvers backend; default ``"daqp"`` if installed, else the first one available.
        lm_damping: Levenberg-Marquardt scale of the hand task, ``μ = lm_damping |e|²`` [1/m²]; it
            fades as the error shrinks, so convergence stays quadratic near the solution.
        limit_gain: fraction of the distance to a joint limit one step may cover, in (0, 1].
        random_restarts: when a descent stalls (on a joint limit, or at a singularity such as a straight
            arm) before reaching ``tol``, restart from a random in-limit arm configuration, within the
            same ``max_iters`` budget. Without restarts a local QP IK started at ``q = 0`` misses
            15-35 % of reachable targets on TALOS or iCub.
        seed: seed of the restart configurations; each :meth:`solve` reuses it, so results repeat.

    Raises:
        InvalidInputError: an unknown joint or body name, a joint that is not 1-DOF, or a bad shape.
    """

    def __init__(
        self,
        mj_model: mujoco.MjModel,
        joint_names: Sequence[str],
        body_name: str,
        point_in_body: npt.ArrayLike,
        *,
        elbow_body_name: str | None = None,
        elbow_point_in_body: npt.ArrayLike | None = None,
        elbow_cost: float = 0.1,
        q_rest: npt.ArrayLike | None = None,
        solver: str | None = None,
        lm_damping: float = 0.1,
        limit_gain: float = 0.95,
        random_restarts: bool = True,
        seed: int = 0,
    ) -> None:
        self.model = mj_model
        self.joint_names = tuple(joint_names)
        if not self.joint_names or len(set(self.joint_names)) != len(self.joint_names):
            raise InvalidInputError(f"joint_names must be distinct and non-empty, got {list(joint_names)}")
        joint_ids = [_name_to_id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, name, "joint") for name in self.joint_names]
        one_dof = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        for name, jid in zip(self.joint_names, joint_ids, strict=True):
            if int(mj_model.jnt_type[jid]) not in one_dof:
                raise InvalidInputError(
                    f"joint {name!r} is not a hinge or slide joint; MinkPointIK moves 1-DOF joints only"
                )
        self._qposadr = np.array([mj_model.jnt_qposadr[j] for j in joint_ids], dtype=int)
        dofs = [int(mj_model.jnt_dofadr[j]) for j in joint_ids]

        limited = np.array([bool(mj_model.jnt_limited[j]) for j in joint_ids])
        ranges = np.array([mj_model.jnt_range[j] for j in joint_ids], dtype=float)
        self.lower = np.where(limited, ranges[:, 0], -np.inf)
        self.upper = np.where(limited, ranges[:, 1], np.inf)
        self._sample_lower = np.where(limited, self.lower, -np.pi)
        self._sample_upper = np.where(limited, self.upper, np.pi)
        self.random_restarts = random_restarts
        self.seed = seed

        if q_rest is None:
            self._q_rest = mj_model.qpos0.copy()
        else:
            self._q_rest = np.array(q_rest, dtype=float)
            if self._q_rest.shape != (mj_model.nq,):
                raise InvalidInputError(f"q_rest must have shape ({mj_model.nq},), got {self._q_rest.shape}")

        available = list(qpsolvers.available_solvers)
        if solver is None:
            if not available:  # pragma: no cover - daqp is a dependency of mink
                raise InvalidInputError("no QP solver is installed for qpsolvers; install daqp")
            solver = "daqp" if "daqp" in available else available[0]
        elif solver not in available:
            raise InvalidInputError(f"QP solver {solver!r} is not installed; available: {available}")
        self.solver = solver

        self._configuration = mink.Configuration(mj_model, self._q_rest)
        frozen = sorted(set(range(mj_model.nv)) - set(dofs))
        self._constraints: list[mink.Task] = [mink.DofFreezingTask(mj_model, frozen)] if frozen else []
        self._limits: list[mink.Limit] = [_SubsetConfigurationLimit(mj_model, dofs, limit_gain)]

        body_id = _name_to_id(mj_model, mujoco.mjtObj.mjOBJ_BODY, body_name, "body")
        self._hand = _BodyPointTask(mj_model, body_id, _vec3(point_in_body, "point_in_body"), 1.0, lm_damping)
        self._elbow: _BodyPointTask | None = None
        if elbow_body_name is not None:
            elbow_id = _name_to_id(mj_model, mujoco.mjtObj.mjOBJ_BODY, elbow_body_name, "body")
            point = np.zeros(3) if elbow_point_in_body is None else _vec3(elbow_point_in_body, "elbow_point_in_body")
            self._elbow = _BodyPointTask(mj_model, elbow_id, point, elbow_cost, 0.0)
        elif elbow_point_in_body is not None:
            raise InvalidInputError("elbow_point_in_body needs elbow_body_name")

    @property
    def n(self) -> int:
        """Number of arm joints."""
        return len(self.joint_names)

    def solve(
        self,
        p_world_target: npt.ArrayLike,
        q_arm_init: npt.ArrayLike,
        *,
        p_world_elbow: npt.ArrayLike | None = None,
        tol: float = 1e-6,
        max_iters: int = 200,
        dt: float = 1.0,
    ) -> PointSolution:
        """Move the arm joints until the point is within ``tol`` of the target.

        Args:
            p_world_target: target of the point, world frame [m], shape (3,).
            q_arm_init: start values of the arm joints [rad], shape (n,); clipped into the limits.
            p_world_elbow: optional elbow target [m], shape (3,). It is a soft, lower-weight task: it
                steers the swivel while the hand converges, and is dropped once the two targets stop
                agreeing (a step that fails to halve the hand error), so the hand still reaches ``tol``.
            tol: position tolerance on the point [m].
            max_iters: maximum number of QP steps.
            dt: QP integration step [s]. The step taken is ``v dt`` with the velocity ``v`` mink returns,
                and no velocity limit is used, so ``dt`` does not change the result.

        Returns:
            The arm joint values [rad], the number of QP steps taken and the final position error [m]
            (:class:`PointSolution`). The error exceeds ``tol`` when the target is out of reach or the
            solver got stuck.
        """
        target = _vec3(p_world_target, "p_world_target")
        q_arm = np.asarray(q_arm_init, dtype=float)
        if q_arm.shape != (self.n,) or not np.all(np.isfinite(q_arm)):
            raise InvalidInputError(f"q_arm_init must be {self.n} finite values, got {q_arm_init!r}")
        if p_world_elbow is not None and self._elbow is None:
            raise InvalidInputError("p_world_elbow needs an IK built with elbow_body_name")

        tasks: list[mink.Task] = [self._hand]
        self._hand.target = target
        if p_world_elbow is not None and self._elbow is not None:
            self._elbow.target = _vec3(p_world_elbow, "p_world_elbow")
            tasks.append(self._elbow)

        q = self._q_rest.copy()
        q_start = np.clip(q_arm, self.lower, self.upper)
        best_q, best_error = q_start, np.inf
        iterations = 0
        rng: np.random.Generator | None = None
        while True:
            q[self._qposadr] = q_start
            q_arm, error, iterations = self._descend(q, list(tasks), tol, max_iters, iterations, dt)
            if error < best_error:
                best_q, best_error = q_arm, error
            if best_error <= tol or iterations >= max_iters or not self.random_restarts:
                return PointSolution(best_q, iterations, float(best_error))
            # Stuck on a joint limit or a singularity (a straight arm cannot learn to bend from its
            # Jacobian): start again elsewhere. Seeded per call, so a solve is reproducible.
            if rng is None:
                rng = np.random.default_rng(self.seed)
            q_start = rng.uniform(self._sample_lower, self._sample_upper)

    def _descend(
        self, q: np.ndarray, tasks: list[mink.Task], tol: float, max_iters: int, iterations: int, dt: float
    ) -> tuple[np.ndarray, float, int]:
        """QP steps from ``q`` until converged, stalled or out of iterations.

        Returns:
            The arm joint values [rad], the hand error [m] and the updated iteration count.
        """
        configuration = self._configuration
        configuration.update(q)
        error = float(np.linalg.norm(self._hand.compute_error(configuration)))
        reference, stalled = error, 0
        while error > tol and iterations < max_iters:
            iterations += 1
            try:
                velocity = mink.solve_ik(
                    configuration,
                    tasks,
                    dt,
                    self.solver,
                    damping=1e-12,
                    limits=self._limits,
                    constraints=self._constraints,
                )
            except mink.NoSolutionFound:
                break
            configuration.integrate_inplace(velocity, dt)
            previous, error = error, float(np.linalg.norm(self._hand.compute_error(configuration)))
            if len(tasks) > 1 and error > 0.5 * previous:
                # Hand and elbow targets disagree: the weighted compromise would leave the hand off
                # by ~elbow_cost² x elbow error. Keep the swivel reached so far and finish on the hand.
                tasks = tasks[:1]
            if error < _PROGRESS * reference:
                reference, stalled = error, 0
            else:
                stalled += 1
                if self.random_restarts and stalled >= _PATIENCE:
                    break
        return configuration.data.qpos[self._qposadr].copy(), error, iterations


def _name_to_id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str, label: str) -> int:
    index = int(mujoco.mj_name2id(model, kind, name))
    if index < 0:
        count = {"joint": model.njnt, "body": model.nbody}[label]
        valid = sorted(n for n in (mujoco.mj_id2name(model, kind, i) for i in range(count)) if n)
        raise InvalidInputError(f"unknown {label} {name!r}; valid {label}s: {valid}")
    return index


def _vec3(value: npt.ArrayLike, label: str) -> np.ndarray:
    vector = np.array(value, dtype=float)
    if vector.shape != (3,) or not np.all(np.isfinite(vector)):
        raise InvalidInputError(f"{label} must be 3 finite numbers [m], got {value!r}")
    return vector
