"""Moves between frames (kinretarget.transitions): how many collide, and what repairing them costs.

Data: the CMU clip 13_26 (without its T-pose frame) and, when ``../shared/data`` is there, every Bandai-Namco
clip, retargeted with the default :class:`~kinretarget.retarget.Retargeter` (NUSM, continuous). For each
robot: the moves between consecutive frames whose straight joint-space line collides, checked at 0.02 rad
with the pose selector's checker (convex hulls, the robot's margin) and with exact meshes at zero margin,
before and after :func:`~kinretarget.transitions.repair_transitions`; the frames it inserts; its time
against the retargeting time of the same clips (the baseline measured in the same run).
Run: ``python benchmarks/bench_transitions.py [--robots hoap talos icub g1]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_ik import machine
from bench_quality import clips

import kinretarget as kr
from kinretarget.collision import SelfCollision, Shapes
from kinretarget.retarget import Retargeter
from kinretarget.transitions import colliding_segments, repair_transitions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["hoap", "talos", "icub", "g1"])
    args = parser.parse_args()
    print(f"machine: {machine()}")
    demos = clips(1)
    print(f"{len(demos)} clips, {sum(d.n_frames for d in demos)} frames\n")
    print(
        f"{'robot':8} {'moves':>7} | {'colliding (checker / exact)':>28} | {'after repair':>13} | {'failed':>6} "
        f"{'inserted':>8} | {'repair [s]':>10} {'retarget [s]':>12} {'ratio':>6}"
    )
    for name in args.robots:
        robot = kr.load_robot(name)
        retargeter = Retargeter(robot, progress=False)
        checker = SelfCollision.build(robot)
        exact = SelfCollision.build(robot, shapes=Shapes.MESH, margin=0.0)
        retargeter.retarget(demos[0].slice(0, 10))  # grids and kernels outside the clock
        moves = before = before_exact = after = after_exact = failed = inserted = 0
        t_repair = t_retarget = 0.0
        for demo in demos:
            t0 = time.perf_counter()
            plan, _ = retargeter.retarget(demo)
            t_retarget += time.perf_counter() - t0
            t0 = time.perf_counter()
            fixed, report = repair_transitions(plan, robot, checker)
            t_repair += time.perf_counter() - t0
            Q, Qf = plan.configurations(robot), fixed.configurations(robot)
            moves += report.moves
            before += len(report.colliding)
            before_exact += int(colliding_segments(exact, Q).sum())
            after += int(colliding_segments(checker, Qf).sum())
            after_exact += int(colliding_segments(exact, Qf).sum())
            failed += len(report.failed)
            inserted += report.inserted
        share = f"{before} ({100 * before / moves:.2f} %) / {before_exact}"
        print(
            f"{name:8} {moves:>7} | {share:>28} | {f'{after} / {after_exact}':>13} | {failed:>6} {inserted:>8} | "
            f"{t_repair:>10.1f} {t_retarget:>12.1f} {t_repair / t_retarget:>5.2f}x"
        )


if __name__ == "__main__":
    main()
