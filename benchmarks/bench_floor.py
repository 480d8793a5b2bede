"""Whole-body soles under the floor: the frames where a sole corner goes more than 1 mm into it, per robot.

Every clip (the bundled CMU clip and the Bandai gestures in ``../shared/data``, read in place; ``--split``) is
retargeted whole-body (:class:`~kinretarget.body.retarget.WholeBodyRetargeter`); its report's soles
(``report.feet.lowest``: per frame the height of each sole's lowest corner) give, per robot, the clips and
frames with a corner more than ``--depth`` [mm] under the floor, and the deepest, with the worst clips.

Run: ``python benchmarks/bench_floor.py [--robots g1 talos romeo hoap] [--split all|eval|dev] [--depth 1]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from bench_continuity import clips
from bench_ik import machine

import kinretarget as kr
from kinretarget.body.retarget import WholeBodyRetargeter
from kinretarget.retarget import Retargeter


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["g1", "talos", "romeo", "hoap"])
    parser.add_argument("--split", choices=["all", "eval", "dev"], default="all")
    parser.add_argument("--depth", type=float, default=1.0, help="[mm] how deep a corner counts as under")
    args = parser.parse_args()
    demos = clips(args.split)
    print(f"machine: {machine()}; {len(demos)} clips, split {args.split}; corners more than {args.depth:g} mm under")
    for name in args.robots:
        retargeter = WholeBodyRetargeter(Retargeter(kr.load_robot(name), progress=False))
        rows = []
        for demo in demos:
            _, report = retargeter.retarget(demo)
            lowest = np.min(np.stack(list(report.feet.lowest.values())), axis=0)  # [m] per frame
            under = int((lowest < -args.depth / 1000).sum())
            if under:
                rows.append((float(-lowest.min()) * 1000, Path(demo.source).stem, under, demo.n_frames))
        rows.sort(reverse=True)
        deepest = rows[0][0] if rows else 0.0
        print(f"{name}: {len(rows)} clips, {sum(r[2] for r in rows)} frames; deepest {deepest:.1f} mm", flush=True)
        for depth, clip, under, frames in rows[:5]:
            print(f"  {depth:6.1f} mm  {clip}: {under} of {frames} frames")


if __name__ == "__main__":
    main()
