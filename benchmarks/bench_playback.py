"""Playing back learnt movement sequences (issue 16 §6) on seed 000's aerobic sequences, executed in PyBullet.

A hierarchy (hoap, default parameters but ``end_bound``) learns 4 labelled demonstrations (1 deg of noise)
of each of the 8 sequences of :data:`~kinretarget.sequences.AEROBIC_SEQUENCES`; each learnt sequence is
then played back (:func:`~kinretarget.sequences.play`), made valid (:func:`~kinretarget.sequences.valid_motion`),
made executable (:func:`~kinretarget.executable.make_executable`) and executed in PyBullet (fixed base,
position control, DIRECT). Per sequence: the symbols against the demonstrations', colliding frames (the
pose selector's convex checker) before and after, feasibility and the worst joint RMS tracking error, the
joint-space DTW distance of the valid motion to its own demonstrations and to the nearest other
sequence's (:func:`~kinretarget.sequences.joint_dtw_distance`), and the time of each stage; with
``end_bound`` off (000's segmentation) and at 0.25 rad. The demonstrations themselves (the first of each
sequence) are made executable and executed too: 000's data shown in PyBullet.

Run: ``python benchmarks/bench_playback.py [--out docs/figures/sequences]``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from bench_ik import machine

import kinretarget as kr
from kinretarget.atomic import atomic_write_text
from kinretarget.collision import SelfCollision
from kinretarget.executable import make_executable
from kinretarget.poses import PoseSelector
from kinretarget.sequences import (
    AEROBIC_SEQUENCES,
    HierarchyParams,
    MovementSequences,
    PrimitiveParams,
    joint_dtw_distance,
    perform,
    performance_trajectory,
    play,
    valid_motion,
)
from kinretarget.sim.execute import execute
from kinretarget.sim.world import Simulation

OUT = Path(__file__).resolve().parents[1] / "docs" / "figures" / "sequences"
NOISE = math.radians(1.0)


@dataclass(frozen=True)
class Played:
    """One behaviour played back, made valid, executed; compared with reference performances."""

    name: str
    symbols: int
    seconds: tuple[float, float]  # the played motion's and the executable one's duration [s]
    colliding: tuple[int, int]  # frames, before and after valid_motion
    feasible: bool
    worst_rms: float  # [rad]
    own: float  # [rad] mean DTW to its own references (nan: none)
    other: float  # [rad] the smallest mean DTW to another behaviour's references
    stage_times: tuple[float, float, float, float]  # play, valid_motion, make_executable, execute [s]

    def row(self, robot: str, label: str) -> str:
        t = " / ".join(f"{v:.2f}" for v in self.stage_times)
        return (
            f"| {robot} | {label} | {self.name} | {self.symbols} | {self.seconds[0]:.2f} → {self.seconds[1]:.2f} | "
            f"{self.colliding[0]} → {self.colliding[1]} | {'yes' if self.feasible else 'NO'} | {self.worst_rms:.4f} | "
            f"{self.own:.3f} | {self.other:.3f} | {t} |"
        )


HEADER = [
    "| robot | setting | behaviour | symbols | motion [s] (executable) | colliding frames (valid) | PyBullet | "
    "worst joint RMS [rad] | DTW own [rad] | DTW nearest other | time: play / valid / executable / execute [s] |",
    "|---|---|---|---:|---|---|---|---:|---:|---:|---|",
]


def play_and_execute(
    h: MovementSequences, robot: kr.Robot, name: str, references: Mapping[str, Sequence[np.ndarray]]
) -> Played:
    """Behaviour ``name`` played, made valid, executable and executed; DTW against ``references``."""
    checker = SelfCollision.build(robot)
    selector = PoseSelector(robot, checker)
    t0 = time.perf_counter()
    shown = play(h, name, robot)
    t1 = time.perf_counter()
    motion = valid_motion(shown, robot, selector)
    t2 = time.perf_counter()
    executable, _ = make_executable(motion, robot, checker)
    t3 = time.perf_counter()
    with Simulation(robot, base="fixed") as sim:
        run = execute(sim, executable)
    t4 = time.perf_counter()
    before = int(checker.in_collision_batch(shown.trajectory.configurations(robot)).sum())
    after = int(checker.in_collision_batch(motion.configurations(robot)).sum())
    X = motion.positions
    mine = references.get(name, ())
    own = float(np.mean([joint_dtw_distance(X, D) for D in mine])) if mine else math.nan
    other = min(float(np.mean([joint_dtw_distance(X, D) for D in v])) for k, v in references.items() if k != name and v)
    durations = (float(shown.trajectory.time[-1]), float(executable.time[-1]))
    return Played(
        name, len(shown.symbols), durations, (before, after), run.feasible, float(np.max(run.joint_rms)), own, other,
        (t1 - t0, t2 - t1, t3 - t2, t4 - t3),
    )  # fmt: skip


def demonstrations_executed(robot: kr.Robot, demos: Mapping[str, Sequence[np.ndarray]]) -> list[str]:
    """Rows: the first demonstration of each sequence made executable and executed (000 §4.3 shown in
    PyBullet): feasible, worst joint RMS, colliding frames, the retimed duration."""
    checker = SelfCollision.build(robot)
    rows = ["| sequence | frames | colliding frames | motion [s] (executable) | PyBullet | worst joint RMS [rad] |"]
    rows.append("|---|---:|---:|---|---|---:|")
    for name, performances in demos.items():
        shown = performance_trajectory(robot, performances[0])
        colliding = int(checker.in_collision_batch(shown.configurations(robot)).sum())
        executable, _ = make_executable(shown, robot, checker)
        with Simulation(robot, base="fixed") as sim:
            run = execute(sim, executable)
        rows.append(
            f"| {name} | {shown.n_frames} | {colliding} | {shown.time[-1]:.2f} → {executable.time[-1]:.2f} | "
            f"{'yes' if run.feasible else 'NO'} | {np.max(run.joint_rms):.4f} |"
        )
    return rows


def summary(robot: str, label: str, played: Sequence[Played]) -> str:
    """The last row: feasible behaviours, the ones nearest their own references, the largest DTW ratio."""
    scored = [p for p in played if not math.isnan(p.own)]
    nearest = sum(p.own < p.other for p in scored)
    ratio = max(p.own / p.other for p in scored)
    return (
        f"| {robot} | {label} | **all {len(played)}** | | | | **{sum(p.feasible for p in played)} feasible** | | "
        f"**nearest own: {nearest} of {len(scored)}** | largest own / other: {ratio:.2f} | |"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    robot = kr.load_robot("hoap")
    rng = np.random.default_rng(1)
    demos = {s.name: [perform(robot, s, noise=NOISE, rng=rng) for _ in range(4)] for s in AEROBIC_SEQUENCES}
    rows = list(HEADER)
    for end_bound in (math.inf, 0.25):
        label = "end_bound off (000)" if math.isinf(end_bound) else f"end_bound {end_bound:g} rad"
        params = HierarchyParams(primitive=PrimitiveParams(end_bound=end_bound))
        h = MovementSequences.for_robot(robot, rng=np.random.default_rng(0), params=params)
        h.fit([X for n, v in demos.items() for X in v], [n for n, v in demos.items() for _ in v])
        played = [play_and_execute(h, robot, name, demos) for name in h.names]
        rows += [p.row(robot.name, label) for p in played] + [summary(robot.name, label, played)]
        print("\n".join(rows[-len(played) - 1 :]), flush=True)
    shown = demonstrations_executed(robot, demos)
    print("\n".join(shown), flush=True)
    command = "python benchmarks/bench_playback.py " + " ".join(sys.argv[1:])
    text = ["# Seed 000: learnt aerobic sequences played back and executed", "", f"`{command}` ({machine()})", ""]
    text += ["4 labelled demonstrations of each sequence, 1 deg of noise; DTW against those demonstrations.", ""]
    text += ["The demonstrations (the first of each sequence), made executable and executed:", "", *shown, ""]
    text += ["Each learnt sequence played back:", ""]
    path = atomic_write_text(args.out / "playback.md", "\n".join([*text, *rows, ""]))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
