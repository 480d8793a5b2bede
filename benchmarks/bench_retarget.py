"""End-to-end retargeting speed: the bundled CMU clip onto talos and hoap, both arms, file reading excluded.

Measured in one run, on the same frames:

- kinretarget's :class:`~kinretarget.retarget.Retargeter` (body frame, NUSM mapping, pose selection with
  the demonstrator's elbow, alternatives and self-collision checks): frames per second;
- mink, one differential-IK solve per frame to the same wrist targets (two position tasks, joint limits
  and its ``CollisionAvoidanceLimit``, iterated from the previous frame's pose until both wrists are within
  1 mm, at most 50 QP steps), as in ``bench_poses.py``: frames per second and the ratio.

GMR (General Motion Retargeting) publishes 35-70 frames/s on 24-core desktop CPUs for whole-body
retargeting; the goal here is at least 1,000 frames/s on this machine. Run:
``python benchmarks/bench_retarget.py [--mink-frames 300]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_ik import machine
from bench_poses import MinkTwoArms

import kinretarget as kr
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mink-frames", type=int, default=300, help="frames solved with mink (it is slow)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"machine: {machine()}")
    demo = read_demonstration(bundled_clip())  # the reader drops the T-pose frame 0
    print(f"clip: {demo.source} ({demo.n_frames} frames, {demo.frame_rate:.0f} fps)\n")
    for name in ("talos", "hoap"):
        robot = kr.load_robot(name)
        t0 = time.perf_counter()
        rt = Retargeter(robot)
        build = time.perf_counter() - t0
        rt.retarget(demo.slice(0, 50))  # compile and warm up outside the clock
        best = np.inf
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            _, report = rt.retarget(demo)
            best = min(best, time.perf_counter() - t0)
        fps = demo.n_frames / best
        # mink on the same targets, frame by frame from the previous frame's pose
        mk = MinkTwoArms(robot)
        targets = {side: robot.arms[side].shoulder + report.p_target[side] for side in report.arms}
        n = min(args.mink_frames, demo.n_frames)
        q = robot.q_neutral.copy()
        mk.solve({s: p[0] for s, p in targets.items()}, q)
        reached = 0
        t0 = time.perf_counter()
        for t in range(n):
            q, ok = mk.solve({s: p[t] for s, p in targets.items()}, q)
            reached += ok
        mink_fps = n / (time.perf_counter() - t0)
        print(f"{name}: grids and checkers built or loaded in {build:.1f} s")
        print(
            f"  kinretarget: {fps:8,.0f} frames/s ({best / demo.n_frames * 1e6:6.0f} us/frame), "
            f"inside {report.share('inside'):.1%}, held {report.share('held'):.2%}"
        )
        print(f"  mink + CollisionAvoidanceLimit, {n} frames: {mink_fps:,.0f} frames/s, reached {reached / n:.0%}")
        goal = "met" if fps >= 1000 else "NOT met"
        print(f"  ratio kinretarget / mink: {fps / mink_fps:.1f}x; against GMR's published 35-70 frames/s: "
              f"{fps / 70:.0f}-{fps / 35:.0f}x; goal 1,000 frames/s {goal}\n")  # fmt: skip


if __name__ == "__main__":
    main()
