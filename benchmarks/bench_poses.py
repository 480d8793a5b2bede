"""Speed of two-arm pose selection (alternatives on the elbow circle) against mink with collision avoidance.

For talos and hoap, in one run:

- (a) typical frames: both wrists at targets of random valid configurations, each frame starting
  from a neighbouring pose (0.05 rad away): mostly the first pose is kept, after the lower-elbow check;
- (b) worst case: both wrists deep across the chest, where every one of the N alternatives is tested
  and collides, and the arms hold;
- mink on the typical targets: two position tasks, joint limits and its ``CollisionAvoidanceLimit``
  between each arm's geoms and the rest of the body, iterated from the previous pose until both wrists
  are within 1 mm (at most 50 QP steps); its result is then checked with kinretarget's exact-mesh
  checker: the fraction of frames that are valid and reached, and the time per frame.

Goal: >= 2,000 frames/s typical and >= 200 frames/s worst case with N = 20. Run:
``python benchmarks/bench_poses.py [--frames 200]``.
"""

from __future__ import annotations

import argparse
import time

import mink
import numpy as np
from bench_ik import machine

import kinretarget as kr
from kinretarget.collision import SelfCollision, Shapes
from kinretarget.ik.mink_backend import _BodyPointTask, _SubsetConfigurationLimit
from kinretarget.mujoco_model import FREE_JOINT_NAME, build_mujoco_model
from kinretarget.poses import PoseSelector


def valid_configurations(robot: kr.Robot, checker: SelfCollision, n: int, seed: int) -> np.ndarray:
    """``n`` random configurations with both arms inside their limits and free of collision."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        q = robot.q_neutral.copy()
        for arm in robot.arms.values():
            q[arm.q_index] = rng.uniform(arm.lower, arm.upper)
        if not checker.in_collision(q):
            out.append(q)
    return np.array(out)


def time_selector(selector: PoseSelector, frames: list[tuple[dict[str, np.ndarray], np.ndarray]]) -> tuple[float, dict]:
    counts: dict[str, int] = {}
    t0 = time.perf_counter()
    for targets, q_prev in frames:
        res = selector.solve(targets, q_prev)
        for side in targets:
            key = "|".join(res.names(side))
            counts[key] = counts.get(key, 0) + 1
    return (time.perf_counter() - t0) / len(frames), counts


class MinkTwoArms:
    """Both wrists to position targets with mink, joint limits and collision avoidance; other DOFs frozen."""

    def __init__(self, robot: kr.Robot) -> None:
        self.robot = robot
        mj = build_mujoco_model(robot.urdf_path, robot.package_dirs, free_base=robot.spec.base == "free")
        self.mj = mj
        self.config = mink.Configuration(mj)
        model = robot.model
        self.qpos_of = {}  # our q index -> MuJoCo qpos index, by joint name
        for j in range(1, model.njoints):
            name = str(model.names[j])
            if name == FREE_JOINT_NAME or model.joints[j].nq != 1:
                continue
            self.qpos_of[model.joints[j].idx_q] = int(mj.jnt_qposadr[mj.joint(name).id])
        dofs = [int(mj.jnt_dofadr[mj.joint(n).id]) for arm in robot.arms.values() for n in arm.joint_names]
        self.constraints = [mink.DofFreezingTask(mj, sorted(set(range(mj.nv)) - set(dofs)))]
        arm_bodies = {side: self._arm_bodies(arm) for side, arm in robot.arms.items()}
        geoms_of = {
            side: [g for b in bodies for g in mink.get_body_geom_ids(mj, b)] for side, bodies in arm_bodies.items()
        }
        all_arm = {b for bodies in arm_bodies.values() for b in bodies}
        rest = [
            g
            for g in range(mj.ngeom)
            if mj.geom_bodyid[g] not in all_arm and mj.geom_contype[g] | mj.geom_conaffinity[g]
        ]
        pairs = [(geoms_of["left"], rest), (geoms_of["right"], rest), (geoms_of["left"], geoms_of["right"])]
        self.limits = [
            _SubsetConfigurationLimit(mj, dofs, 0.95),
            mink.CollisionAvoidanceLimit(mj, pairs, minimum_distance_from_collisions=0.005),
        ]
        self.tasks = {
            side: _BodyPointTask(mj, mj.body(arm.wrist_frame).id, np.zeros(3), 1.0, 0.1)
            for side, arm in robot.arms.items()
        }

    def _arm_bodies(self, arm: kr.Arm) -> list[int]:
        first = self.mj.joint(arm.joint_names[0]).id
        root = int(self.mj.jnt_bodyid[first])
        return [int(b) for b in mink.get_subtree_body_ids(self.mj, root)]

    def _to_mj(self, q: np.ndarray) -> np.ndarray:
        qpos = self.mj.qpos0.copy()
        for i, k in self.qpos_of.items():
            qpos[k] = q[i]
        return qpos

    def _from_mj(self, qpos: np.ndarray, q0: np.ndarray) -> np.ndarray:
        q = q0.copy()
        for i, k in self.qpos_of.items():
            q[i] = qpos[k]
        return q

    def solve(self, targets: dict[str, np.ndarray], q_prev: np.ndarray, max_steps: int = 50) -> tuple[np.ndarray, bool]:
        R = self.robot.T_world_model.rotation.T
        for side, p in targets.items():
            self.tasks[side].target = R @ p
        self.config.update(self._to_mj(q_prev))
        tasks = list(self.tasks.values())
        for _ in range(max_steps):
            err = max(float(np.linalg.norm(t.compute_error(self.config))) for t in tasks)
            if err < 1e-3:
                break
            try:
                v = mink.solve_ik(self.config, tasks, 1.0, "daqp", damping=1e-12, limits=self.limits,
                                  constraints=self.constraints)  # fmt: skip
            except mink.NoSolutionFound:
                break
            self.config.integrate_inplace(v, 1.0)
        err = max(float(np.linalg.norm(t.compute_error(self.config))) for t in tasks)
        return self._from_mj(self.config.q, q_prev), err < 1e-3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--robots", nargs="+", default=["hoap", "talos"])
    args = parser.parse_args()
    print(f"machine: {machine()}\n")
    for name in args.robots:
        robot = kr.load_robot(name)
        checker = SelfCollision.build(robot)
        exact = SelfCollision.build(robot, Shapes.MESH)
        selector = PoseSelector(robot, checker=checker, alternatives=20)
        qs = valid_configurations(robot, checker, args.frames, seed=1)
        # each frame starts from a neighbouring valid pose (the arm joints 0.05 rad away), as in a tracked
        # motion: both methods have to move, neither starts on the answer
        rng = np.random.default_rng(2)
        typical = []
        for q in qs:
            q_prev = q
            for _ in range(20):  # a valid neighbour (the pose a frame holds must itself be valid)
                trial = q.copy()
                for arm in robot.arms.values():
                    trial[arm.q_index] = np.clip(q[arm.q_index] + rng.normal(0.0, 0.05, 4), arm.lower, arm.upper)
                if not exact.in_collision(trial):
                    q_prev = trial
                    break
            typical.append(({side: arm.forward(q[arm.q_index])[0] for side, arm in robot.arms.items()}, q_prev))
        # each wrist deep across the chest, at 0.7 of its reach: the elbow angle is inside its limits (so
        # the closed-form elbow test does not cut the search short) and all N alternatives collide
        worst_targets = {}
        for side, other in (("left", "right"), ("right", "left")):
            arm = robot.arms[side]
            v = robot.arms[other].shoulder - arm.shoulder
            v = v / np.linalg.norm(v) + np.array([0.1, 0.0, -0.2])
            worst_targets[side] = arm.shoulder + 0.7 * arm.reach[1] * v / np.linalg.norm(v)
        worst = [(worst_targets, robot.q_neutral)] * max(args.frames // 4, 20)
        time_selector(selector, typical)  # compile and load every path once, outside the clock
        time_selector(selector, worst[:5])
        t_typ, c_typ = time_selector(selector, typical)
        t_worst, c_worst = time_selector(selector, worst)
        print(
            f"{name}: {len(checker.pairs())} checked pairs ({checker.shapes.name.lower()}, margin {checker.margin} m)"
        )
        print(f"  (a) typical frames:    {1 / t_typ:8,.0f} frames/s ({t_typ * 1e6:7.0f} us/frame)  statuses {c_typ}")
        print(
            f"  (b) worst case, N=20:  {1 / t_worst:8,.0f} frames/s ({t_worst * 1e6:7.0f} us/frame)  statuses {c_worst}"
        )
        # validity of our answers under the exact meshes, and mink on the same typical frames
        ours_valid = np.mean([not exact.in_collision(selector.solve(t, q).q) for t, q in typical])
        mk = MinkTwoArms(robot)
        mk.solve(*typical[0])
        t0 = time.perf_counter()
        results = [mk.solve(t, q) for t, q in typical]
        t_mink = (time.perf_counter() - t0) / len(typical)
        mink_ok = np.mean([reached and not exact.in_collision(q) for q, reached in results])
        print(f"  mink + CollisionAvoidanceLimit: {1 / t_mink:8,.0f} frames/s ({t_mink * 1e6:7.0f} us/frame)")
        print(
            f"  valid frames (exact meshes; mink also needs wrists within 1 mm): kinretarget {ours_valid:.1%}, "
            f"mink {mink_ok:.1%}; "
            f"time per frame, mink / kinretarget: {t_mink / t_typ:.2f}x"
        )
        goals = (
            f"typical {'met' if 1 / t_typ >= 2000 else 'NOT met'}, worst {'met' if 1 / t_worst >= 200 else 'NOT met'}"
        )
        print(f"  goals (2,000 typical / 200 worst frames/s): {goals}\n")


if __name__ == "__main__":
    main()
