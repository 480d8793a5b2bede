"""Whole-body feet and the floor: the frames where a foot goes more than 1 mm into it, per robot.

Every clip (the bundled CMU clip and the Bandai gestures in ``../shared/data``, read in place; ``--split``) is
retargeted whole-body (:class:`~kinretarget.body.retarget.WholeBodyRetargeter`). Its report gives per frame
the height of each foot's lowest point (``report.feet.lowest``: its whole collision geometry) and the base's
raise (``report.raised``, :mod:`kinretarget.body.floor`: the base up where a foot would stay in the floor).
Per robot the script prints the clips and frames with a foot more than ``--depth`` [mm] under the floor, the
deepest, the worst clips; and the price of the raise: the stance frames whose foot is more than
``--float-height`` (5 mm, the library's ``FLOAT_HEIGHT``) over the floor
(:meth:`~kinretarget.body.report.WholeBodyReport.floating`), the frames raised by more than 1 mm and the
largest raise. It also runs on a checkout from before the raise (``PYTHONPATH``), whose raise is 0.
``--executable`` also measures every frame of :func:`~kinretarget.body.executable.make_whole_body_executable`'s
trajectory (default checker), the frames its detours and its played splits insert included.

Run: ``python benchmarks/bench_floor.py [--robots g1 talos romeo hoap] [--split all|eval|dev] [--depth 1]
[--executable]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from bench_continuity import clips
from bench_ik import machine

import kinretarget as kr
from kinretarget.body.executable import make_whole_body_executable
from kinretarget.body.feet import robot_feet
from kinretarget.body.report import foot_paths
from kinretarget.body.retarget import WholeBodyRetargeter
from kinretarget.retarget import Retargeter


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["g1", "talos", "romeo", "hoap"])
    parser.add_argument("--split", choices=["all", "eval", "dev"], default="all")
    parser.add_argument("--depth", type=float, default=1.0, help="[mm] how deep a foot counts as under")
    parser.add_argument(
        "--float-height", type=float, default=5.0, help="[mm] (FLOAT_HEIGHT) a stance sole this high floats"
    )
    parser.add_argument(
        "--executable", action="store_true", help="also every frame of make_whole_body_executable's trajectory"
    )
    args = parser.parse_args()
    demos = clips(args.split)
    print(f"machine: {machine()}; {len(demos)} clips, split {args.split}; feet more than {args.depth:g} mm under")
    for name in args.robots:
        robot = kr.load_robot(name)
        retargeter, feet = WholeBodyRetargeter(Retargeter(robot, progress=False)), robot_feet(robot)
        rows, played = [], []
        raised, top, floating = 0, 0.0, 0
        for demo in demos:
            trajectory, report = retargeter.retarget(demo)
            if args.executable:  # the detours' and the played splits' frames too
                out, _ = make_whole_body_executable(trajectory, robot, stance=report.targets.stance)
                low = np.min(np.stack(list(foot_paths(robot, feet, out.configurations(robot)).lowest.values())), axis=0)
                if (n := int((low < -args.depth / 1000).sum())) > 0:
                    played.append((float(-low.min()) * 1000, Path(demo.source).stem, n, out.n_frames))
            soles = np.stack(list(report.feet.lowest.values()))  # [m] per sole and frame
            lowest = soles.min(axis=0)
            floating += int((np.stack(list(report.targets.stance.values())) & (soles > args.float_height / 1000)).sum())
            raise_ = getattr(report, "raised", np.zeros(demo.n_frames))  # a checkout from before the raise
            raised += int((raise_ > 1e-3).sum())
            top = max(top, float(raise_.max(initial=0.0)))
            under = int((lowest < -args.depth / 1000).sum())
            if under:
                rows.append((float(-lowest.min()) * 1000, Path(demo.source).stem, under, demo.n_frames))
        rows.sort(reverse=True)
        deepest = rows[0][0] if rows else 0.0
        print(
            f"{name}: {len(rows)} clips, {sum(r[2] for r in rows)} frames under; deepest {deepest:.1f} mm; stance"
            f" frames floating (> {args.float_height:g} mm) {floating}; base raised by more than 1 mm in"
            f" {raised} frames, at most {1000 * top:.1f} mm",
            flush=True,
        )
        for depth, clip, under, frames in rows[:5]:
            print(f"  {depth:6.1f} mm  {clip}: {under} of {frames} frames")
        if args.executable:
            played.sort(reverse=True)
            print(
                f"{name}, executable: {len(played)} clips, {sum(r[2] for r in played)} frames under; deepest "
                f"{played[0][0] if played else 0.0:.1f} mm",
                flush=True,
            )
            for depth, clip, under, frames in played[:5]:
                print(f"  {depth:6.1f} mm  {clip}: {under} of {frames} frames")


if __name__ == "__main__":
    main()
