"""Speed of the analytic elbow-circle IK against Pinocchio damped least squares and mink, in one run.

Measures, on the same reachable targets (forward kinematics of random joint values inside the limits):

- batched throughput of ``Arm.solve`` (joint angles included) [solves/s], on every core and on one
  (``numba.set_num_threads(1)``): their ratio shows whether the batch really ran on every core, and the
  one-core figure says what the machine gives when other jobs hold the other cores (the load average is
  printed before and after);
- single-call latency of ``Arm.solve`` on one target [us];
- a classic Pinocchio damped-least-squares position IK loop (``computeFrameJacobian``), iterated to
  1e-6 m from the neutral posture, one target at a time;
- a mink ``solve_ik`` loop (QP differential IK on a MuJoCo model of the same URDF) iterated to 1e-6 m;

and prints solves/s, us per solve, failures and the ratios. Goals (2-core machine): >= 2,000,000
batched solves/s and <= 20 us per call on a spherical arm, >= 100x fewer seconds per solved target than
mink. Run: ``python benchmarks/bench_ik.py [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numba
import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _mink_baseline import time_mink

import kinretarget as kr
from kinretarget.mujoco_model import build_mujoco_model

TOL = 1e-6  # [m] baselines stop here; the closed form is exact to ~1e-15 m


def machine() -> str:
    cpu = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}"


def targets_for(arm: kr.Arm, n: int, seed: int) -> np.ndarray:
    q = np.random.default_rng(seed).uniform(arm.lower, arm.upper, size=(n, 4))
    p, _ = arm.forward_fast(q)
    return p


def bench_batched(
    arm: kr.Arm, targets: np.ndarray, repeats: int, threads: int | None = None
) -> tuple[float, float, int]:
    """Best-of-``repeats`` throughput [solves/s] on ``threads`` threads (default: numba's, every core), the
    max FK error of the last run [m] and its failures (targets not reached: all come from reachable
    configurations)."""
    arm.solve(targets[:1000])  # compile the serial loop outside the clock
    arm.solve(targets[: max(10_000, len(targets) // 10)])  # and the parallel one, and start its threads
    before = numba.get_num_threads()
    best = np.inf
    sol = None
    try:
        numba.set_num_threads(threads or before)
        for _ in range(repeats):
            t0 = time.perf_counter()
            sol = arm.solve(targets)
            best = min(best, time.perf_counter() - t0)
    finally:
        numba.set_num_threads(before)
    assert sol is not None
    check = slice(0, 2000)
    wrist, _ = arm.forward(sol.q[check])
    ok = sol.status[check] & int(kr.Status.NOT_CONVERGED) == 0
    err = float(np.linalg.norm(wrist[ok] - targets[check][ok], axis=1).max())
    failures = int(np.count_nonzero(sol.status & int(kr.Status.NOT_CONVERGED | kr.Status.CLAMPED)))
    return len(targets) / best, err, failures


def bench_single(arm: kr.Arm, targets: np.ndarray) -> float:
    """Median latency of one ``Arm.solve`` call [us]."""
    for t in targets[:100]:
        arm.solve(t)
    times = []
    for t in targets:
        t0 = time.perf_counter()
        arm.solve(t)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e6


def pinocchio_dls(robot: kr.Robot, arm: kr.Arm, targets: np.ndarray, max_iters: int = 1000) -> dict[str, float]:
    """Classic damped-least-squares position IK with Pinocchio Jacobians, from the neutral posture."""
    model = robot.model
    data = model.createData()
    fid = arm.wrist_frame_id
    failures = 0
    iters = 0
    t0 = time.perf_counter()
    for target in targets:
        q = arm.q_reference.copy()
        for it in range(max_iters):  # noqa: B007 - the count is read after the loop
            pin.framesForwardKinematics(model, data, q)
            err = data.oMf[fid].translation - target
            if np.linalg.norm(err) < TOL:
                break
            J = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3, arm.v_index]
            dq = -J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(3), err)
            q[arm.q_index] = np.clip(q[arm.q_index] + dq, arm.lower, arm.upper)
        else:
            failures += 1
        iters += it
    elapsed = time.perf_counter() - t0
    n = len(targets)
    return {"us_per_solve": elapsed / n * 1e6, "failures": failures, "mean_iterations": iters / n, "n": n}


def mink_loop(robot: kr.Robot, arm: kr.Arm, targets: np.ndarray) -> dict[str, float]:
    mj = build_mujoco_model(
        robot.urdf_path, robot.package_dirs, free_base=robot.spec.base == "free", collision_meshes=False
    )
    R_model_world = robot.T_world_model.rotation.T
    return time_mink(mj, arm.joint_names, arm.wrist_frame, np.zeros(3), targets @ R_model_world.T, np.zeros(4), tol=TOL)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller batches (for a smoke run)")
    args = parser.parse_args()
    n_batch = 100_000 if args.quick else 1_000_000
    n_base = 50 if args.quick else 300

    print(f"machine: {machine()}, numba {numba.__version__} ({numba.get_num_threads()} threads)")
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"targets: forward kinematics of random in-limit joint values; baselines to {TOL:g} m\n")
    header = f"{'robot':8s} {'method':34s} {'solves/s':>12s} {'us/solve':>10s} {'failures':>10s} {'iters':>7s}"
    print(header)
    print("-" * len(header))
    rows = []
    for name in ("romeo", "human", "talos"):
        robot = kr.load_robot(name)
        arm = robot.arms["left"]
        big = targets_for(arm, n_batch if arm.spherical else n_batch // 100, seed=1)
        rate, err, fails = bench_batched(arm, big, repeats=3 if arm.spherical else 1)
        rate1, _, _ = bench_batched(arm, big, repeats=3 if arm.spherical else 1, threads=1)
        single = bench_single(arm, big[:2000] if arm.spherical else big[:200])
        small = big[:n_base]
        dls = pinocchio_dls(robot, arm, small)
        mk = mink_loop(robot, arm, small)
        kind = "spherical" if arm.spherical else "offset, refined"
        print(
            f"{name:8s} {'kinretarget batched (' + kind + ')':34s} {rate:12,.0f} {1e6 / rate:10.3f} "
            f"{fails:>4d}/{len(big):<5d}"
        )
        print(
            f"{'':8s} {'kinretarget batched, 1 thread':34s} {rate1:12,.0f} {1e6 / rate1:10.3f} "
            f"{'':>10s} {'':>7s}  (all threads / 1: {rate / rate1:.2f}x)"
        )
        print(f"{'':8s} {'kinretarget single call':34s} {1e6 / single:12,.0f} {single:10.2f} {'':>10s} {'':>7s}")
        print(
            f"{'':8s} {'Pinocchio DLS loop':34s} {1e6 / dls['us_per_solve']:12,.0f} {dls['us_per_solve']:10.1f} "
            f"{dls['failures']:>4d}/{dls['n']:<5d} {dls['mean_iterations']:7.1f}"
        )
        print(
            f"{'':8s} {'mink solve_ik loop':34s} {mk['solves_per_s']:12,.0f} {mk['us_per_solve']:10.1f} "
            f"{mk['failures']:>4d}/{mk['n']:<5d} {mk['mean_iterations']:7.1f}"
        )
        # seconds per solved target: failures cost their time but solve nothing
        ours = 1.0 / rate
        per_mink = mk["us_per_solve"] * 1e-6 * mk["n"] / max(mk["n"] - mk["failures"], 1)
        per_dls = dls["us_per_solve"] * 1e-6 * dls["n"] / max(dls["n"] - dls["failures"], 1)
        rows.append((name, kind, rate, single, err, per_mink / ours, per_dls / ours, single * 1e-6 / per_mink))
    print("\nratios (seconds per solved target; higher = kinretarget faster)")
    print(
        f"{'robot':8s} {'arm':16s} {'vs mink':>10s} {'vs Pinocchio DLS':>17s} "
        f"{'single call vs mink':>20s} {'max FK err [m]':>15s}"
    )
    for name, kind, _, _, err, r_mink, r_dls, s_mink in rows:
        print(f"{name:8s} {kind:16s} {r_mink:9,.0f}x {r_dls:16,.0f}x {1 / s_mink:19,.0f}x {err:15.1e}")
    print(f"\nnumba threading layer: {numba.threading_layer()}; load average after: "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")  # fmt: skip
    print("goals: spherical batched >= 2,000,000 solves/s, single call <= 20 us, >= 100x mink per solved target")
    for name, kind, rate, single, _, r_mink, _, _ in rows:
        if kind == "spherical":
            print(
                f"  {name}: {rate:,.0f} solves/s {'met' if rate >= 2e6 else 'NOT met'}; "
                f"{single:.1f} us {'met' if single <= 20 else 'NOT met'}; {r_mink:,.0f}x mink "
                f"{'met' if r_mink >= 100 else 'NOT met'}"
            )


if __name__ == "__main__":
    main()
