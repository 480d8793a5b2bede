"""Speed and quality of the reachable-space grids and of the USM / NUSM mappings.

In one run:

- build time of the 2 cm grid of the left arm of the human, talos and hoap (cold: no cache; the
  collision checker's own build is timed apart), its cells, volume and build statistics, and the ratio
  of the build time to the 10 s goal (goal: human under 10 s on the project's 2-core machine);
- coverage: of a random sample of cells whose centre the IK reaches with a valid pose (some of 24
  swivels: inside the limits, free of collision), the share the grid marks;
- a robot the project does not ship: example-robot-data's PR2, loaded as a user would
  (``propose_arms``, ``Robot.from_urdf``), its left arm's 2 cm grid built cold four times in the same run,
  each with a new checker: the unguided build of earlier versions with every pair tested at once (the
  baseline), the guided build with every pair at once, the guided build with the exact-mesh pairs last,
  and the default (the same with clearance tables); build times, their ratios (goal: 5x), checks, cells
  and coverage; then once more with PR2's own SRDF (``srdf=pr2.srdf``: a laxer checker, without the
  exact-mesh pairs);
- mapping throughput (points/s) of USM, NUSM and a NUSM look-up table on the CMU clip, human -> talos and
  human -> hoap at 2 cm, and the time to build NUSM's tables and the look-up table;
- with ``--shares``: per bundled pair (the resolutions of ``grids/*.toml``) and arm, the share of real
  frames (the CMU clip; the Bandai-Namco files when ``../shared/data`` has them) whose mapped wrist lies
  in a reachable imitator cell, for USM and NUSM (grids are built or loaded from the cache).

Run: ``python benchmarks/bench_grids.py [--shares] [--no-pr2] [--repeats N]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from bench_ik import machine

import kinretarget as kr
from kinretarget.collision import SelfCollision
from kinretarget.grids import GridSpec, LookupTable, ReachGrid, list_pairs, load_pair, mapping, reach_bound, reach_grid
from kinretarget.grids.build import build_reach_grid
from kinretarget.ik.solution import Status
from kinretarget.io.bvh import read_bvh

GOAL = 10.0  # [s] build of the 2 cm human arm grid
ROOT = Path(__file__).resolve().parents[1]
CMU = ROOT / "kinretarget" / "data" / "cmu_13_26.bvh"
BANDAI = ROOT.parent / "shared" / "data" / "mocap" / "bandai"
JOINTS = {
    "cmu": ("LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm", "RightHand"),
    "bandai": ("UpperArm_L", "LowerArm_L", "Hand_L", "UpperArm_R", "LowerArm_R", "Hand_R"),
}


def shoulder_frame_wrists(path: Path, joints: tuple[str, ...], arm_length: float) -> dict[str, np.ndarray]:
    """Wrists of a y-up BVH file in each shoulder frame [m] (z up, x forward), arms scaled to ``arm_length``."""
    motion = read_bvh(path)
    P = motion.positions()
    ls, le, lw, rs, re_, rw = (P[:, motion.index(n)] for n in joints)
    up = np.array([0.0, 1.0, 0.0])
    lateral = ls - rs
    lateral -= (lateral @ up)[:, None] * up
    y = lateral / np.linalg.norm(lateral, axis=1, keepdims=True)
    R_frame_file = np.stack([np.cross(y, up), y, np.broadcast_to(up, y.shape)], axis=1)
    out = {}
    for side, (s, e, w) in {"left": (ls, le, lw), "right": (rs, re_, rw)}.items():
        length = float(np.median(np.linalg.norm(e - s, axis=1) + np.linalg.norm(w - e, axis=1)))
        out[side] = arm_length / length * np.einsum("fij,fj->fi", R_frame_file, w - s)
    return out


def coverage(robot: kr.Robot, checker: SelfCollision, grid: ReachGrid, n: int, seed: int = 1) -> tuple[float, int]:
    """Share of IK-solvable valid cell centres (random cells of the reach ball) the grid marks."""
    arm = robot.arms[grid.side]
    rng = np.random.default_rng(seed)
    cells = rng.integers(0, np.asarray(grid.shape), size=(10 * n, 3))
    d = np.linalg.norm(grid.centre_of(cells), axis=1)
    cells = cells[(d > arm.reach[0]) & (d < reach_bound(arm))][:n]
    P = np.repeat(grid.centre_of(cells) + arm.shoulder, 24, axis=0)
    sol = arm.solve(P, swivel=np.tile(np.linspace(-np.pi, np.pi, 24, endpoint=False), len(cells)))
    bad = int(Status.CLAMPED | Status.OUTSIDE_LIMITS | Status.NOT_CONVERGED)
    ok = ((sol.status.astype(int) & bad) == 0) & (np.linalg.norm(arm.forward_fast(sol.q)[0] - P, axis=1) < 1e-6)
    idx = np.flatnonzero(ok)
    Q = np.tile(robot.q_neutral, (idx.size, 1))
    Q[:, arm.q_index] = sol.q[idx]
    valid = np.zeros(P.shape[0], dtype=bool)
    valid[idx[~checker.in_collision_batch(Q, side=grid.side)]] = True
    solvable = valid.reshape(len(cells), 24).any(axis=1)
    return float(grid.is_reachable(cells[solvable]).mean()), int(solvable.sum())


def rate(f: object, points: np.ndarray, repeat: int = 3) -> float:
    """Best points/s of ``f(points)`` over ``repeat`` runs."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f(points)  # type: ignore[operator]
        best = min(best, time.perf_counter() - t0)
    return points.shape[0] / best


def builds(robots: dict[str, kr.Robot], n_coverage: int) -> dict[str, ReachGrid]:
    print("\n2 cm grids of the left arm (cold build, no cache)")
    print(f"{'robot':8s} {'checker':>8s} {'build':>8s} {'/goal':>6s} {'cells':>8s} {'volume':>9s} "
          f"{'samples':>9s} {'refine':>9s} {'checks':>8s} {'rounds':>6s} {'coverage':>14s}")  # fmt: skip
    out = {}
    for name in ("human", "talos", "hoap"):
        robot = robots[name]
        t0 = time.perf_counter()
        checker = SelfCollision.build(robot)
        t_checker = time.perf_counter() - t0
        t0 = time.perf_counter()
        grid = reach_grid(robot, "left", GridSpec(resolution=0.02), cache=False, progress=False, checker=checker)
        t_build = time.perf_counter() - t0
        cov, n = coverage(robot, checker, grid, n_coverage)
        s = grid.stats
        assert s is not None
        print(f"{name:8s} {t_checker:7.2f}s {t_build:7.2f}s {t_build / GOAL:6.2f} {grid.n_reachable:8d} "
              f"{grid.volume:7.3f}m³ {s.samples:9d} {s.refine_samples:9d} {s.collision_checks:8d} {s.rounds:6d} "
              f"{cov:6.1%} of {n:4d}")  # fmt: skip
        out[name] = grid
    return out


def _one_stage(checker: SelfCollision) -> SelfCollision:
    """The same checker with its exact-mesh pairs tested together with the others (earlier versions), for
    the baseline: its answers are the same, only their cost differs."""
    import copy

    flat = copy.copy(checker)
    flat._checkers = {side: copy.copy(c) for side, c in checker._checkers.items()}
    for c in flat._checkers.values():
        c._stages = None
        c._pool = None
    return flat


def _untabled(checker: SelfCollision) -> SelfCollision:
    """The checker with its exact-mesh pairs last but without clearance tables (the previous default)."""
    for c in checker._checkers.values():
        if c._stages is not None:
            c._stages[1].tables = [None] * len(c._stages[1].tables)
    return checker


def unshipped(n_coverage: int, repeats: int) -> None:
    """PR2's left arm at 2 cm, cold: the default build (guided, exact-mesh pairs last) against those of
    earlier versions (unguided, one stage: the baseline; guided, one stage), in one run."""
    from kinretarget.specs import example_robot_data_share

    urdf = example_robot_data_share() / "example-robot-data/robots/pr2_description/urdf/pr2.urdf"
    t0 = time.perf_counter()
    proposals = kr.propose_arms(urdf)
    robot = kr.Robot.from_urdf(urdf, arms={side: p.spec for side, p in proposals.items()}, name="pr2")
    t_load = time.perf_counter() - t0
    t0 = time.perf_counter()
    checker = SelfCollision.build(robot)
    t_checker = time.perf_counter() - t0
    left = set(checker.pairs("left"))
    mesh = sum(1 for p, s in checker.fallback.items() if s.name == "MESH" and p in left)
    print(f"\na robot not shipped: PR2 (example-robot-data), arms {proposals['left'].joints} proposed and loaded "
          f"in {t_load:.2f} s, checker {t_checker:.2f} s ({len(checker.pairs('left'))} pairs of the left arm, "
          f"{mesh} with exact meshes)")  # fmt: skip
    print(f"2 cm grid of the left arm, cold, best of {repeats} (wall and process CPU seconds; CPU counts both cores)")
    print(f"{'build':30s} {'wall':>8s} {'cpu':>8s} {'cells':>8s} {'checks':>8s} {'coverage':>14s}")
    best: dict[str, tuple[float, float]] = {}
    # a new checker for every build: the clearance tables fill during a build, and a cold build starts empty
    builds: tuple[tuple[str, bool | None, Callable[[], SelfCollision]], ...] = (
        ("unguided, one stage (baseline)", False, lambda: _one_stage(SelfCollision.build(robot))),
        ("guided, one stage", None, lambda: _one_stage(SelfCollision.build(robot))),
        ("guided, meshes last", None, lambda: _untabled(SelfCollision.build(robot))),
        ("default (+ clearance tables)", None, lambda: SelfCollision.build(robot)),
    )
    nodes = 0
    for _ in range(repeats):
        for label, guided, make in builds:
            used = make()
            t0, c0 = time.perf_counter(), time.process_time()
            grid = build_reach_grid(robot, "left", GridSpec(resolution=0.02), used, progress=False, guided=guided)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            if label not in best or wall < best[label][0]:
                best[label] = (wall, cpu)
            s = grid.stats
            assert s is not None
            cov, n = coverage(robot, checker, grid, n_coverage)
            print(f"{label:30s} {wall:7.1f}s {cpu:7.1f}s {grid.n_reachable:8d} {s.collision_checks:8d} "
                  f"{cov:6.1%} of {n:4d}")  # fmt: skip
            stages = used._checkers["left"]._stages
            if label.startswith("default") and stages is not None:
                nodes = sum(t.computed for t in stages[1].tables if t is not None)
    (w0, c0), (wg, _), (wm, _), (w1, c1) = (best[label] for label, _, _ in builds)
    print(f"clearance-table nodes computed by the default build: {nodes}")
    print(f"ratio baseline (unguided, one stage) / default: {w0 / w1:.2f}x wall, {c0 / c1:.2f}x CPU "
          f"(goal: 5x, under 60 s wall); guided one stage / default: {wg / w1:.2f}x; "
          f"meshes last / default: {wm / w1:.2f}x")  # fmt: skip
    # PR2's own SRDF disables 1,163 pairs, among them the four checked with exact meshes: another checker
    srdf = urdf.parents[1] / "srdf" / "pr2.srdf"
    robot = kr.Robot.from_urdf(urdf, arms={side: p.spec for side, p in proposals.items()}, name="pr2", srdf=srdf)
    checker = SelfCollision.build(robot)
    t0, c0 = time.perf_counter(), time.process_time()
    grid = reach_grid(robot, "left", GridSpec(resolution=0.02), cache=False, progress=False, checker=checker)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    cov, n = coverage(robot, checker, grid, n_coverage)
    s = grid.stats
    assert s is not None
    left = set(checker.pairs("left"))
    mesh = sum(1 for p, v in checker.fallback.items() if v.name == "MESH" and p in left)
    print(f"{'with pr2.srdf (default)':24s} {wall:7.1f}s {cpu:7.1f}s {grid.n_reachable:8d} {s.collision_checks:8d} "
          f"{cov:6.1%} of {n:4d}   ({len(checker.pairs('left'))} pairs, "
          f"{mesh} with exact meshes)")  # fmt: skip


def throughput(grids: dict[str, ReachGrid], robots: dict[str, kr.Robot]) -> None:
    arm = robots["human"].arms["left"]
    points = shoulder_frame_wrists(CMU, JOINTS["cmu"], arm.upper_arm_length + arm.forearm_length)["left"]
    points = np.tile(points, (30, 1))  # about 90k points
    print(f"\nmapping throughput on {len(points)} CMU points (human -> imitator, left arm, 2 cm grids)")
    for imitator in ("talos", "hoap"):
        demo, imit = grids["human"], grids[imitator]
        t0 = time.perf_counter()
        nusm = mapping("nusm", demo, imit)
        t_nusm = time.perf_counter() - t0
        usm = mapping("usm", demo, imit)
        t0 = time.perf_counter()
        table = LookupTable.build(nusm)
        t_table = time.perf_counter() - t0
        rates = [rate(usm.map, points), rate(nusm.map, points), rate(table.lookup, points)]
        print(
            f"  {imitator:6s} USM {rates[0]:10,.0f} pts/s   NUSM {rates[1]:10,.0f} pts/s   look-up table "
            f"{rates[2]:10,.0f} pts/s   (NUSM tables {t_nusm:.2f} s, table of {len(table.demo_cells)} cells "
            f"{t_table:.2f} s)"
        )


def shares(robots: dict[str, kr.Robot]) -> None:
    arm = robots["human"].arms["left"]
    length = arm.upper_arm_length + arm.forearm_length
    clips = {"CMU": shoulder_frame_wrists(CMU, JOINTS["cmu"], length)}
    clips["CMU"] = {side: p[1:] for side, p in clips["CMU"].items()}  # frame 0: the calibration pose
    files = sorted(BANDAI.glob("dataset-*/*.bvh"))
    if files:
        per_file = [shoulder_frame_wrists(f, JOINTS["bandai"], length) for f in files]
        clips["Bandai"] = {side: np.concatenate([w[side] for w in per_file]) for side in ("left", "right")}
    else:
        print(f"(no Bandai-Namco files under {BANDAI}: CMU only)")
    counts = ", ".join(f"{k} {len(v['left'])} frames" for k, v in clips.items())
    print(f"\nshare of frames mapped inside the imitator's reachable cells ({counts}); grids of grids/*.toml")
    header = "  ".join(f"{c + ' ' + m:>11s}" for c in clips for m in ("USM", "NUSM", "smooth"))
    print(f"{'pair':24s} {'side':5s}  {header}")
    for demonstrator, imitator in list_pairs():
        pair = load_pair(demonstrator, imitator)
        for side in ("left", "right"):
            demo = reach_grid(robots[demonstrator], side, pair.demonstrator_grid, progress=False)
            imit = reach_grid(robots[imitator], side, pair.imitator_grid, progress=False)
            usm, nusm = mapping("usm", demo, imit), mapping("nusm", demo, imit, pair.nusm)
            row = []
            for clip in clips.values():
                detail = nusm.detail(clip[side])  # type: ignore[attr-defined]
                row += [usm.map(clip[side]).inside_share, nusm.map(clip[side]).inside_share, 1 - detail.exact.mean()]
            print(f"{demonstrator + ' -> ' + imitator:24s} {side:5s}  " + "  ".join(f"{x:11.1%}" for x in row))
    print("(smooth: share placed by NUSM's smooth map, before its exact fallback along the ray)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--coverage", type=int, default=300, help="cells sampled for the coverage check")
    parser.add_argument("--shares", action="store_true", help="inside shares of every bundled pair")
    parser.add_argument("--no-pr2", action="store_true", help="skip the robot not shipped (PR2, minutes)")
    parser.add_argument("--repeats", type=int, default=1, help="PR2 builds of each kind (the best is kept)")
    args = parser.parse_args()
    print(machine())
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    robots = {name: kr.load_robot(name) for name in kr.list_robots()}
    grids = builds(robots, args.coverage)
    if not args.no_pr2:
        unshipped(4 * args.coverage, args.repeats)
    throughput(grids, robots)
    if args.shares:
        shares(robots)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
