"""Seed 001 in PyBullet (issue 17 §1, §3): the robot pushes a box, the pushes are learnt, requested pushes made.

1. **Scene**: ``push_setup(robot)`` then ``run_push`` for each direction of the scene and distances of 0.1 to
   0.25 of the arm's reach: the box's displacement against the request (direction error [deg], distance
   error [%]), the simulated time over the wall time.
2. **Learning**: an :class:`~kinretarget.actions.ActionLearner` is shown the recorded box trajectories
   (seeded order): the classes found, and the parameter (the distance the learner measures) against the
   box's real displacement.
3. **Generation**: the setup calibrated (``calibrate``: two pushes per direction), then for each learnt
   class and requested distances across the demonstrated range, the class's learnt object path
   (``object_path``) gives the push direction (the scene's direction nearest its end), the robot pushes in
   PyBullet, and the box's real displacement is compared with the request. Goal (issue 17): direction
   right in >= 95 % of requests, distance error <= 20 %.

``--start neutral`` starts every push at the neutral posture, the hand planned to the box around the table
(:func:`~kinretarget.actions.approach.plan_reach_and_push`), where the scene allows it (a long back push's
table reaches under the hanging arm: those start from the ready pose, marked ``ready`` in the rows); the
calibration is the push's own, from the ready pose.

Run: ``python benchmarks/bench_actions_scene.py [--robots hoap talos] [--pushes 40] [--start ready|neutral]``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from bench_ik import machine

import kinretarget as kr
from kinretarget.actions import ActionLearner, ObjectDemo
from kinretarget.actions.approach import approachable, plan_reach_and_push
from kinretarget.actions.push import PushPlanner, PushRecord, calibrate, direction_error, run_push
from kinretarget.actions.scene import PushSetup, learner_params, plan_push, push_setup, push_simulation
from kinretarget.errors import InvalidInputError
from kinretarget.poses import PoseSelector
from kinretarget.sim.world import Simulation

SHARES = (0.1, 0.15, 0.2, 0.25)  # push distances [reach]
REQUESTS = (0.12, 0.18, 0.22)  # requested distances [reach], inside the demonstrated range


def planner(
    robot: kr.Robot, setup: PushSetup, selector: PoseSelector, direction: str, distance: float, start: str
) -> PushPlanner:
    """From the neutral posture when ``start`` says so and the scene allows it, else from the ready pose."""
    if start == "neutral" and approachable(setup, robot, direction, distance, selector):
        return plan_reach_and_push
    return plan_push


def scene(
    robot: kr.Robot, setup: PushSetup, selector: PoseSelector, sim: Simulation, start: str
) -> tuple[list[PushRecord], list[str]]:
    """Every push of the scene, and its table rows."""
    records, rows = [], []
    for direction in setup.directions:
        for share in SHARES:
            distance = share * setup.reach
            plan = planner(robot, setup, selector, direction, distance, start)
            record = run_push(setup, robot, direction, distance, selector, sim, plan)
            records.append(record)
            along = float(record.moved @ setup.direction(direction))
            simulated = float(record.time[-1] - record.time[0])
            rows.append(
                f"| {robot.name} | {direction} | {1000 * distance:.1f} | {1000 * along:.1f} | "
                f"{100 * (along - distance) / distance:+.0f} | {math.degrees(direction_error(record, setup)):.1f} | "
                f"{'yes' if record.feasible else 'NO'} | {simulated / record.wall_time:.1f} | "
                f"{'neutral' if plan is plan_reach_and_push else 'ready'} |"
            )
    return records, rows


def simulated_time(records: list[PushRecord]) -> float:
    """The pushes' simulated time [s], all together."""
    return sum(float(r.time[-1] - r.time[0]) for r in records)


def long_scene(robot: kr.Robot, setup: PushSetup, selector: PoseSelector, n: int, start: str) -> str:
    """A scene of ``n`` pushes (directions in turn, distances spread over the range), timed as a whole: one
    simulation, loaded once (timed too), serves every push."""
    shares = np.linspace(0.1, 0.25, max(1, -(-n // len(setup.directions))))
    requests = [(d, s) for s in shares for d in setup.directions][:n]
    began = time.perf_counter()
    with push_simulation(robot) as sim:
        records = [
            run_push(
                setup,
                robot,
                d,
                s * setup.reach,
                selector,
                sim,
                planner(robot, setup, selector, d, s * setup.reach, start),
            )
            for d, s in requests
        ]
    wall = time.perf_counter() - began
    simulated = simulated_time(records)
    feasible = sum(r.feasible for r in records)
    return (
        f"a {n}-push scene: {simulated:.1f} s simulated in {wall:.1f} s (planning included): {simulated / wall:.1f}x "
        f"real time (goal >= 5x); {feasible} of {n} feasible"
    )


def learn(records: list[PushRecord], setup: PushSetup, seed: int = 0) -> tuple[ActionLearner, list[str]]:
    """The learner after the recorded pushes in a seeded order; rows: classes and parameter errors."""
    learner = ActionLearner(learner_params(setup))
    order = np.random.default_rng(seed).permutation(len(records))
    labels: dict[str, set[int]] = {}
    errors = []
    for k in order:
        r = records[k]
        shown = learner.present(ObjectDemo(r.p_world_box, r.time))
        labels.setdefault(r.direction, set()).add(-1 if shown.label is None else shown.label)
        real = float(np.linalg.norm(r.moved[:2]))
        errors.append(abs(shown.parameter - real) / real)
    pure = all(len(v) == 1 for v in labels.values()) and len({next(iter(v)) for v in labels.values()}) == len(labels)
    found = "one per direction" if pure else str(labels)
    rows = [
        f"- {setup.robot}: {len(records)} pushes, {len(learner.classes)} classes ({found}); the parameter against "
        f"the real displacement: median {100 * np.median(errors):.1f} %, max {100 * max(errors):.1f} %"
    ]
    return learner, rows


def generate(
    robot: kr.Robot, setup: PushSetup, selector: PoseSelector, learner: ActionLearner, sim: Simulation, start: str
) -> tuple[list[str], float, float]:
    """Rows of the requested pushes; the share with the right direction, the median distance error."""
    rows, right, errors = [], 0, []
    for label in learner.classes:
        path = learner.object_path(label, setup.max_distance)
        end = path[-1] / max(float(np.linalg.norm(path[-1])), 1e-12)
        direction = max(setup.directions, key=lambda d: float(setup.direction(d) @ end))
        for share in REQUESTS:
            wanted = share * setup.reach
            try:
                plan = planner(robot, setup, selector, direction, wanted, start)
                record = run_push(setup, robot, direction, wanted, selector, sim, plan)
            except InvalidInputError as exc:
                rows.append(f"| {label} | {direction} | {1000 * wanted:.1f} | failed: {exc} | | |")
                continue
            moved = record.moved
            error_deg = math.degrees(
                math.acos(np.clip(moved[:2] @ end[:2] / max(np.linalg.norm(moved[:2]), 1e-12), -1, 1))
            )
            along = float(moved @ end)
            right += error_deg < 20.0
            errors.append(abs(along - wanted) / wanted)
            rows.append(
                f"| {label} | {direction} | {1000 * wanted:.1f} | {1000 * along:.1f} | {error_deg:.1f} | "
                f"{100 * (along - wanted) / wanted:+.0f} | {'neutral' if plan is plan_reach_and_push else 'ready'} |"
            )
    n = len(learner.classes) * len(REQUESTS)
    return rows, right / n, float(np.median(errors)) if errors else math.nan


def report_robot(robot: kr.Robot, sim: Simulation, pushes: int, start: str) -> None:
    """Print one robot's scene, learning, calibration and generation figures."""
    name = robot.name
    setup, selector = push_setup(robot), PoseSelector(robot)
    began = time.perf_counter()
    try:
        records, rows = scene(robot, setup, selector, sim, start)
    except InvalidInputError as exc:
        print(f"| {name} | failed: {exc} |")
        return
    print("\n".join(rows), flush=True)
    wall = time.perf_counter() - began
    simulated = simulated_time(records)
    stepping = sum(r.wall_time for r in records)
    print(
        f"({len(records)} pushes: {simulated:.1f} s simulated in {wall:.1f} s of wall time, planning and set-up "
        f"included: {simulated / wall:.1f}x real time; the physics steps alone {simulated / stepping:.1f}x)"
    )
    if pushes > len(records):
        print(long_scene(robot, setup, selector, pushes, start))
    learner, learnt = learn(records, setup)
    print("\n".join(learnt))
    calibrated = calibrate(setup, robot, selector, sim)
    lines = ", ".join(f"{d} {1000 * u:+.1f} mm + {v:.3f} D" for d, (u, v) in calibrated.calibration.items())
    print(f"calibration (the box moved u + v D for a push planned for D): {lines}")
    gen, right, error = generate(robot, calibrated, selector, learner, sim, start)
    print("| class | direction | requested [mm] | moved along the class [mm] | direction error [deg] | error | start |")
    print("|---|---|---:|---:|---:|---:|---|")
    print("\n".join(gen))
    print(
        f"{name}: direction right (< 20 deg) in {100 * right:.0f} % of requests (goal >= 95 %), median distance "
        f"error {100 * error:.1f} % (goal <= 20 %)"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["hoap", "talos"])
    ap.add_argument("--pushes", type=int, default=40, help="the long scene's pushes, timed as a whole (0: none)")
    ap.add_argument("--start", choices=("ready", "neutral"), default="ready", help="where each push starts")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    head = "| robot | direction | requested [mm] | moved [mm] | distance error [%] | direction error [deg] | PyBullet |"
    print(head + " simulated / wall time | start |")
    print("|---|---|---:|---:|---:|---:|---|---:|---|")
    for name in args.robots:
        robot = kr.load_robot(name)
        with push_simulation(robot) as sim:  # one simulation for the robot's scene, calibration and requests
            report_robot(robot, sim, args.pushes, args.start)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
