"""Seed 002's YMCA experiment (§4, Table 1) and the time of one training epoch.

1. Time per epoch of the demonstration (the YMCA: 144 time steps, 4 joints, 4 modules): the kinematic plant
   (computation only) and the PyBullet plant (the robot, 60 Hz physics) with the reduced body (only the
   plant's joints movable, the default) and the full body (every joint simulated, the others held by the
   servo), wall and CPU time, the PyBullet epoch split into computation and simulation (wall time in the
   plant's steps).
2. Table 1: ``--runs`` seeded trainings per condition (self-organised; predictors pre-trained on the
   context) on the ``--plant`` (kinematic, or pybullet: the default reduced body), to the stopping rule or
   ``--max-epochs``; our figures beside the paper's.
3. ``--figures DIR``: the λ plot (Fig. 4-5) of each condition's first run, written there.

Run: ``python benchmarks/bench_mpma.py [--runs 20] [--workers 2] [--plant pybullet] [--figures docs/figures/mpma]``
(``--runs 0``: the times only). ``--robot talos``, ``--joints full``, ``--data bandai [--gestures ...] [--style ...]
[--takes ...] [--bandai-root DIR]``: another robot, the full arm, the Bandai gestures (the paper's figures are
the YMCA's: set beside another demonstration's they are for orientation only).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from functools import lru_cache
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_ik import machine

import kinretarget as kr
from kinretarget.mpma import (
    CONDITIONS,
    DEFAULT_GESTURES,
    DEV_TAKES,
    BulletPlant,
    Condition,
    Dance,
    KinematicPlant,
    Mpma,
    MpmaParams,
    Plant,
    RunResult,
    bandai,
    plot_responsibilities,
    run_condition,
    table_1,
    ymca,
)

#: What a run trains on: robot, data set, joints ("" four, "full", or comma-separated), and the Bandai
#: gestures, style, takes (comma-separated) and folder ("" the default).
Setup = tuple[str, str, str, str, str, str, str]


@lru_cache(maxsize=4)
def robot_of(name: str) -> kr.Robot:
    """The robot (loaded once per process)."""
    return kr.load_robot(name)


@lru_cache(maxsize=4)
def make_dance(setup: Setup) -> Dance:
    """The demonstration of ``setup`` (made once per process: the Bandai clips are retargeted)."""
    robot, data, joints, gestures, style, takes, root = setup
    model = robot_of(robot)
    choice: list[str] | str | None = None
    if joints:
        choice = joints if joints in ("four", "full") else joints.split(",")
    if data == "ymca":
        return ymca(model, choice)
    if data != "bandai":
        raise SystemExit(f"--data must be ymca or bandai, got {data!r}")
    return bandai(
        model,
        root or None,
        gestures=gestures.split(",") if gestures else DEFAULT_GESTURES,
        style=style,
        takes=takes.split(",") if takes else DEV_TAKES,
        joints=choice,
    )


class TimedPlant:
    """A plant whose steps are timed: what the simulation costs, apart from the networks."""

    def __init__(self, plant: BulletPlant) -> None:
        self.plant = plant
        self.seconds = 0.0

    @property
    def n_joints(self) -> int:
        return self.plant.n_joints

    @property
    def dt(self) -> float:
        return self.plant.dt

    def reset(self, x: np.ndarray) -> np.ndarray:
        return self.plant.reset(x)

    def step(self, u: np.ndarray) -> np.ndarray:
        start = time.perf_counter()
        x = self.plant.step(u)
        self.seconds += time.perf_counter() - start
        return x

    def close(self) -> None:
        self.plant.close()


def epoch_times(setup: Setup, epochs_kinematic: int = 100, epochs_bullet: int = 5) -> None:
    """Print the time of one training epoch on each plant."""
    robot = robot_of(setup[0])
    dance = make_dance(setup)
    params = MpmaParams()
    rng = np.random.default_rng(0)
    J, C = len(dance.scale.names), dance.context.shape[1]
    plants = (("kinematic", epochs_kinematic), ("pybullet reduced", epochs_bullet), ("pybullet full", epochs_bullet))
    for name, n in plants:
        mpma = Mpma(params, J, C, rng)
        body = name.split()[-1]
        timed = (
            TimedPlant(BulletPlant(robot, dance.scale.names, params.dt, body=body))  # type: ignore[arg-type]
            if name != "kinematic"
            else None
        )
        plant = timed if timed is not None else KinematicPlant(J, params.dt)
        per, cpu = [], []
        for _ in range(n):
            targets = dance.states[1:] + rng.normal(0.0, params.data_noise, dance.states[1:].shape)
            start, start_cpu = time.perf_counter(), time.process_time()
            mpma.run(plant, targets, dance.context, dance.states[0])
            per.append(time.perf_counter() - start)
            cpu.append(time.process_time() - start_cpu)
        plant.close()
        total = 1000 * float(np.median(per))
        sim = 1000 * timed.seconds / n if timed is not None else 0.0
        print(
            f"| {name} | {dance.n_steps} | {n} | {total:.1f} | {1000 * float(np.median(cpu)):.1f} | "
            f"{total - sim:.1f} | {sim:.1f} | {1000 * float(np.min(per)):.1f} |"
        )


def _one(condition: Condition, seed: int, max_epochs: int, setup: Setup, plant: str) -> RunResult:
    dance = make_dance(setup)
    params = MpmaParams(max_epochs=max_epochs)
    J = len(dance.scale.names)

    def factory() -> Plant:
        if plant == "pybullet":
            return BulletPlant(robot_of(setup[0]), dance.scale.names, params.dt)
        return KinematicPlant(J, params.dt)

    start = time.process_time()
    (result,) = run_condition(condition, dance, factory, runs=1, seed=seed, params=params)
    print(
        f"{condition} seed {seed}: {result.epochs} epochs, {time.process_time() - start:.0f} s CPU, "
        f"load {os.getloadavg()[0]:.1f}",
        flush=True,
    )
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=20, help="runs per condition (the paper: 20)")
    parser.add_argument("--seed", type=int, default=0, help="the first run's seed")
    parser.add_argument("--max-epochs", type=int, default=MpmaParams().max_epochs)
    parser.add_argument("--workers", type=int, default=1, help="processes (the machine has 2 cores)")
    parser.add_argument("--figures", default="", help="write each condition's first λ plot into this folder")
    parser.add_argument("--skip-times", action="store_true", help="only the table")
    parser.add_argument("--robot", default="hoap", help="a bundled robot (default hoap)")
    parser.add_argument("--data", default="ymca", help="ymca or bandai (default ymca)")
    parser.add_argument("--joints", default="", help="four (default), full, or comma-separated joint names")
    parser.add_argument("--gestures", default="", help="bandai: comma-separated gestures (default the four)")
    parser.add_argument("--style", default="normal", help="bandai: the style (default normal)")
    parser.add_argument("--takes", default="", help="bandai: comma-separated takes (default 001,002)")
    parser.add_argument("--bandai-root", default="", help="bandai: the folder of dataset-2/")
    parser.add_argument("--bullet-epochs", type=int, default=20, help="PyBullet epochs timed (default 20)")
    parser.add_argument("--plant", default="kinematic", help="Table 1's plant: kinematic (default) or pybullet")
    args = parser.parse_args()
    setup: Setup = (args.robot, args.data, args.joints, args.gestures, args.style, args.takes, args.bandai_root)
    if args.plant not in ("kinematic", "pybullet"):
        raise SystemExit(f"--plant must be kinematic or pybullet, got {args.plant!r}")
    print(machine())
    dance = make_dance(setup)
    print(f"{args.robot}, {args.data}: {dance.n_steps} time steps, joints {', '.join(dance.scale.names)}")
    if not args.skip_times:
        print("\n| plant | time steps | epochs | ms/epoch (median, wall) | CPU | computation | simulation | fastest |")
        print("|---|---|---|---|---|---|---|---|")
        epoch_times(setup, epochs_bullet=args.bullet_epochs)
    if args.runs < 1:
        return
    start = time.perf_counter()
    jobs = [(c, args.seed + k, args.max_epochs, setup, args.plant) for c in CONDITIONS for k in range(args.runs)]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        done = list(pool.map(_one, *zip(*jobs, strict=True)))
    results: dict[Condition, list[RunResult]] = {c: [] for c in CONDITIONS}
    for (condition, *_), result in zip(jobs, done, strict=True):
        results[condition].append(result)
    seconds = time.perf_counter() - start
    epochs = sum(r.epochs for rows in results.values() for r in rows)
    print(
        f"\nTable 1 ({args.runs} runs per condition, {args.robot}, {args.data}, {args.plant} plant; {epochs} epochs "
        f"in {seconds:.0f} s, load average now {', '.join(f'{x:.1f}' for x in os.getloadavg())}):\n"
    )
    print(table_1(results))
    for condition, rows in results.items():
        switches = [int(s) + 1 for r in rows for s in np.flatnonzero(np.diff(r.last.controller))]
        print(f"{condition}: switch steps of all runs' last epochs: {sorted(switches)}")
    if args.figures:
        for condition, rows in results.items():
            r = rows[0]
            title = (
                f"condition {condition}, seed {r.seed}: {r.epochs} epochs, {r.transitions} transitions, pe {r.pe:.1f}"
            )
            print(
                f"wrote {plot_responsibilities(r.last, dance, Path(args.figures) / f'lambda_{condition}.png', title)}"
            )


if __name__ == "__main__":
    main()
