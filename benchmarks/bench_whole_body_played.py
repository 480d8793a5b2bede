"""Whole-body moves as the executor plays them: grazing moves found and split by make_whole_body_executable.

Every clip (the bundled CMU clip and the Bandai gestures in ``../shared/data``, read in place; ``--split``)
is retargeted whole-body (:class:`~kinretarget.body.retarget.WholeBodyRetargeter`) and made executable
(:func:`~kinretarget.body.executable.make_whole_body_executable`, whose last step checks the moves on the
played curve and splits the grazing ones onto their straight move). Printed per robot, summed over the clips:

- moves, and those whose played curve collided under the whole-body checker (``played.grazing``: before
  the split) and still does (``played.left``: after), with how many of those collide as straight moves too;
- the straight moves repaired by a detour of a standing leg that the frames do not hold still
  (``moves.stance_detours``) and those left colliding where only standing legs collide (``moves.leg_only``);
- the same after, under exact meshes at zero margin (``whole_body_collision(robot, Shapes.MESH, 0.0)``);
- frames inserted, clips not ``ok``, and the time of ``make_whole_body_executable`` [s].

Run: ``python benchmarks/bench_whole_body_played.py [--robots g1 talos romeo hoap] [--split all|eval|dev]
[--clips N]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_continuity import clips
from bench_ik import machine

import kinretarget as kr
from kinretarget.body.executable import BodyChecker, make_whole_body_executable
from kinretarget.body.limbs import whole_body_collision
from kinretarget.body.retarget import WholeBodyRetargeter
from kinretarget.played_moves import colliding_played_moves
from kinretarget.retarget import Retargeter
from kinretarget.shapes import Shapes
from kinretarget.trajectory import JointTrajectory
from kinretarget.transitions import colliding_segments


class _Exact:
    """The exact-mesh checker of the whole body as a check of the robot's own trajectories (its checker is
    built on the robot's limb view, whose name differs)."""

    def __init__(self, robot: kr.Robot) -> None:
        self.robot = robot
        self._checker = whole_body_collision(robot, Shapes.MESH, 0.0)

    def in_collision(self, q: np.ndarray) -> bool:
        return self._checker.in_collision(q)

    def in_collision_batch(self, Q: np.ndarray) -> np.ndarray:
        return self._checker.in_collision_batch(Q)


def _straight_colliding(robot: kr.Robot, checker: BodyChecker, out: JointTrajectory, moves: tuple[int, ...]) -> int:
    """How many of ``moves`` (of ``out``) collide as straight moves too (self-collision: the base at the origin)."""
    if not moves:
        return 0
    Q = out.configurations(robot)
    Q[:, :7] = robot.q_neutral[:7]
    ends = Q[np.stack([np.array(moves), np.array(moves) + 1], axis=1).ravel()]
    return int(colliding_segments(checker, ends)[0::2].sum())


def measure(robot: kr.Robot, demos: list) -> dict[str, float]:
    """The sums over ``demos`` of one robot (module docstring)."""
    retargeter = WholeBodyRetargeter(Retargeter(robot, progress=False))
    checker, exact = BodyChecker(robot), _Exact(robot)
    keys = ("moves", "grazing", "left", "straight", "exact_after", "inserted", "not_ok", "stance_detours", "leg_only")
    tot = dict.fromkeys(keys, 0)
    seconds = 0.0
    for demo in demos:
        trajectory, report = retargeter.retarget(demo)
        t0 = time.perf_counter()
        out, done = make_whole_body_executable(trajectory, robot, checker, stance=report.targets.stance)
        seconds += time.perf_counter() - t0
        played = done.played
        tot["moves"] += out.n_frames - 1
        tot["grazing"] += len(played.grazing)
        tot["left"] += len(played.left)
        tot["straight"] += _straight_colliding(robot, checker, out, played.left)
        tot["exact_after"] += int(colliding_played_moves(exact, out).sum())
        tot["inserted"] += played.inserted
        tot["not_ok"] += int(not done.ok)
        tot["stance_detours"] += len(done.moves.stance_detours)
        tot["leg_only"] += len(done.moves.leg_only)
    return {**tot, "seconds": seconds}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["g1", "talos", "romeo", "hoap"])
    parser.add_argument("--split", choices=["all", "eval", "dev"], default="all")
    parser.add_argument("--clips", type=int, default=None, help="the first N clips only")
    args = parser.parse_args()
    demos = clips(args.split)[: args.clips]
    print(f"machine: {machine()}; {len(demos)} clips, split {args.split}")
    for name in args.robots:
        r = measure(kr.load_robot(name), demos)
        print(
            f"{name}: {r['moves']:,} moves; played moves colliding under the whole-body checker {r['grazing']} "
            f"before the split, {r['left']} after ({r['straight']} of them collide as straight moves too); "
            f"straight moves repaired by a standing leg's detour {r['stance_detours']}, left colliding with only "
            f"standing legs {r['leg_only']}; under exact meshes after: {r['exact_after']}; {r['inserted']} frames "
            f"inserted; {r['not_ok']} clips not ok; make_whole_body_executable {r['seconds']:.1f} s",
            flush=True,
        )


if __name__ == "__main__":
    main()
