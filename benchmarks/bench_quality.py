"""Retargeting quality on real motion capture: every Bandai gesture clip and the CMU clip, USM and NUSM.

For talos, hoap, icub and g1, with each mapping, over all clips: share of frames inside the robot's
reachable space, share held, shape fidelity of the hand paths (Procrustes disparity between the
demonstrator's and the robot's wrist paths, 0 = same shape), largest joint speed, and the number of
invalid poses, checked independently of the selector (its convex hulls) with exact meshes at zero margin
and the joint limits. Goal: NUSM keeps at least 99 % of frames inside on every robot.

Run: ``python benchmarks/bench_quality.py [--robots talos hoap icub g1] [--step 1]``; ``--step 2`` keeps
every other frame of every clip (quicker). Needs ``../shared/data`` for the Bandai clips (skipped if absent).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from bench_ik import machine

import kinretarget as kr
from kinretarget.collision import SelfCollision
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter
from kinretarget.trajectory import Demonstration

BANDAI = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap" / "bandai"


def clips(step: int) -> list[Demonstration]:
    """The CMU clip (without its T-pose frame) and every Bandai clip, every ``step``-th frame."""
    out = [read_demonstration(bundled_clip()).slice(0, None, step)]  # without the T-pose frame 0
    if BANDAI.is_dir():
        out += [read_demonstration(f).slice(0, None, step) for f in sorted(BANDAI.glob("dataset-*/*.bvh"))]
    return out


def invalid_poses(robot: kr.Robot, exact: SelfCollision, Q: np.ndarray) -> int:
    """Frames that break a joint limit (1e-7 rad slack) or collide under exact meshes at zero margin."""
    bad = np.zeros(Q.shape[0], dtype=bool)
    for arm in robot.arms.values():
        qa = Q[:, arm.q_index]
        bad |= np.any((qa < arm.lower - 1e-7) | (qa > arm.upper + 1e-7), axis=1)
    bad |= exact.in_collision_batch(Q)
    return int(bad.sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["talos", "hoap", "icub", "g1"])
    parser.add_argument("--step", type=int, default=1)
    args = parser.parse_args()
    print(f"machine: {machine()}")
    demos = clips(args.step)
    frames = sum(d.n_frames for d in demos)
    bandai = "" if BANDAI.is_dir() else " (../shared/data absent: CMU clip only)"
    print(f"{len(demos)} clips, {frames} frames (every {args.step}. frame){bandai}\n")
    header = (
        f"{'robot':6} {'map':4} {'inside':>8} {'min clip':>9} {'held':>7} {'altern.':>8} {'fidelity':>9} "
        f"{'max speed':>10} {'p99 speed':>10} {'invalid':>8} {'frames/s':>9}"
    )
    print(header)
    print("-" * len(header))
    for name in args.robots:
        robot = kr.load_robot(name)
        exact = SelfCollision.exact(robot)
        for mapping in ("usm", "nusm"):
            rt = Retargeter(robot, mapping=mapping, progress=False)
            inside, held, alt, fid, speeds, invalid, n, seconds = [], [], [], [], [], 0, 0, 0.0
            clip_inside = []
            for demo in demos:
                traj, report = rt.retarget(demo)
                seconds += report.seconds
                n += demo.n_frames
                w = demo.n_frames
                inside.append(report.share("inside") * w)
                clip_inside.append(report.share("inside"))
                held.append(report.share("held") * w)
                alt.append(report.share("alternative") * w)
                fid.extend(report.fidelity(side) for side in report.arms)
                speeds.append(np.abs(traj.velocities()).max(axis=1))
                invalid += invalid_poses(robot, exact, traj.configurations(robot))
            v = np.concatenate(speeds)
            print(
                f"{name:6} {mapping:4} {sum(inside) / n:8.2%} {min(clip_inside):9.2%} {sum(held) / n:7.2%} "
                f"{sum(alt) / n:8.2%} {np.median(fid):9.4f} {v.max():10.1f} {np.percentile(v, 99):10.1f} "
                f"{invalid:8d} {n / seconds:9,.0f}",
                flush=True,
            )
    print(
        "\ninside: share of arm-frames whose mapped target lies in a reachable robot cell (min clip: the worst clip);"
        "\nheld / altern.: arm-frames held at the last valid pose / solved by an alternative swivel;"
        "\nfidelity: median over clips and arms of the Procrustes disparity of the wrist paths;"
        "\nspeeds: joint speeds [rad/s] at the clips' own frame rates; invalid: frames breaking a limit or"
        "\ncolliding under exact meshes (should be 0); frames/s: retargeting, both arms, file reading excluded."
    )


if __name__ == "__main__":
    main()
