"""Seed 000's hierarchy on real motion: the Bandai gestures retargeted onto a robot, in joint space.

The 14 gestures of ``../shared/data/mocap/bandai`` (read-only, CC BY-NC: only figures are written) are
retargeted once per robot (:func:`kinretarget.recognition.bandai_performances`, ``kind="joints"``, cached
in the kinretarget cache). The development / evaluation split is the recognition benchmark's
(:attr:`~kinretarget.recognition.bandai.GesturePerformance.part`); settings were chosen on the dev part
(``bench_recognition_styles.movement_sequences``: shoulder + elbow primitives, ``min_travel`` 0.1 rad), and
every figure below is measured on the eval part:

1. **Reconstruction** (000 Fig. 4) of novel real movements by the base primitives' linear velocity
   models (the Bandai eval clips, and the bundled CMU clip 13_26 retargeted the same way): per clip and
   primitive, the RMS and the largest joint-space error [rad] of
   :func:`~kinretarget.sequences.reconstruct` against the clip, the largest among the clips without a
   joint step above 1 rad (the jumps the retargeting still leaves, issue 12: a linear model cannot follow
   them), and the segments per second, with ``end_bound`` off (000's rule) and at 0.25 rad; and a figure
   of one clip.
2. **Playback** (issue 16 §6): the hierarchy learns the dev performances (labelled), each gesture is
   played back (:func:`~kinretarget.sequences.play`), made valid (:func:`~kinretarget.sequences.valid_motion`),
   made executable and executed in PyBullet (fixed base, position control): feasible gestures, colliding
   frames before and after, and the joint-space DTW distance (:func:`~kinretarget.sequences.joint_dtw_distance`)
   of each playback to the gesture's eval performances against the other gestures' (the share of gestures
   whose playback is nearest its own).

The protocols P1/P2/P3 and novelty of the hierarchy beside the other learners are in
``bench_recognition_styles.py --sequences``. Run::

    python benchmarks/bench_sequences_real.py [--robots hoap talos] [--out docs/figures/sequences]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from bench_ik import machine
from bench_playback import HEADER, play_and_execute, summary
from bench_recognition_styles import BANDAI, movement_sequences

import kinretarget as kr
from kinretarget.atomic import atomic_write_text
from kinretarget.io import bundled_clip
from kinretarget.recognition import FrontEnd, Repertoire
from kinretarget.recognition.bandai import GesturePerformance, bandai_performances
from kinretarget.retarget import Retargeter
from kinretarget.sequences import (
    MovementSequences,
    PrimitiveParams,
    arm_primitives,
    reconstruct,
    segment_movement,
)
from kinretarget.sequences.plots import plot_reconstruction
from kinretarget.sequences.segments import GramTable

OUT = Path(__file__).resolve().parents[1] / "docs" / "figures" / "sequences"
RATE = 30.0  # [Hz] the retargeted Bandai clips
FIGURE_CLIP = ("wave-both-hands", "normal", "003")


def _arms(robot: kr.Robot) -> MovementSequences:
    """A hierarchy of the benchmark's primitives (shoulder + elbow per arm) at the clips' rate."""
    return MovementSequences.for_robot(robot, rng=np.random.default_rng(0), rate=RATE, primitives=arm_primitives(robot))


def cmu_clip(robot: kr.Robot) -> GesturePerformance:
    """The bundled CMU clip (13_26) retargeted onto ``robot`` at 30 Hz, as a performance of joint values."""
    seen = FrontEnd(Retargeter(robot), "paths").observe(bundled_clip(), "cmu-13-26")
    assert seen.trajectory is not None  # observe() retargets
    return GesturePerformance("cmu-13-26", "cmu", "026", 1, seen.trajectory.positions)


def reconstruction(
    robot: kr.Robot, perfs: list[GesturePerformance], end_bound: float, what: str = "Bandai eval"
) -> list[str]:
    """Rows: the reconstruction error of the clips' primitives at ``end_bound``."""
    params = PrimitiveParams(min_travel=0.1, end_bound=end_bound)
    h = _arms(robot)
    table = GramTable(1.0 / RATE)
    rms, worst, per_second, smooth = [], [], [], []
    for p in perfs:
        for prim in h.primitives:
            Q = prim.configurations(p.sequence)
            segments = segment_movement(Q, table, params)
            error = np.linalg.norm(Q - reconstruct(segments, len(Q), prim.n_joints), axis=1)
            rms.append(float(np.sqrt(np.mean(error**2))))
            worst.append(float(error.max()))
            per_second.append(len(segments) / (len(Q) / RATE))
            smooth.append(bool(np.abs(np.diff(Q, axis=0)).max() <= 1.0))  # no joint jump left by retargeting
    r, w, ok = np.degrees(rms), np.degrees(worst), np.array(smooth)
    label = "off (000)" if not np.isfinite(end_bound) else f"{end_bound:g} rad"
    return [
        f"| {robot.name} | {what} | {label} | {len(rms)} | {np.median(r):.2f} | {np.percentile(r, 95):.2f} | "
        f"{np.median(w):.2f} | {np.percentile(w, 95):.2f} | {w.max():.1f} | {int((~ok).sum())} | "
        f"{f'{w[ok].max():.1f}' if ok.any() else 'n/a'} | {np.median(per_second):.2f} |"
    ]


def playback(robot: kr.Robot, perfs: list[GesturePerformance], template: Repertoire) -> list[str]:
    """Rows: each gesture learnt from the dev part, played back, made valid and executed in PyBullet; DTW
    against the gestures' eval performances."""
    h = movement_sequences(template)
    dev = [p for p in perfs if p.part == "dev"]
    h.fit([p.sequence for p in dev], [p.gesture for p in dev])
    evals = {g: [p.sequence for p in perfs if p.part == "eval" and p.gesture == g] for g in h.names}
    played = [play_and_execute(h, robot, g, evals) for g in h.names]
    return [p.row(robot.name, "dev -> eval") for p in played] + [summary(robot.name, "dev -> eval", played)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["hoap", "talos"])
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    if not BANDAI.is_dir():
        print(f"no Bandai data at {BANDAI}: nothing to measure")
        return 1
    head = ["| robot | clips | end_bound | clip x primitive | RMS median [deg] | RMS p95 | max median [deg] |"]
    head[0] += " max p95 | max | with a > 1 rad step | max without [deg] | segments / s |"
    recon = [*head, "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    play_rows = list(HEADER)
    for name in args.robots:
        robot = kr.load_robot(name)
        perfs, template = bandai_performances(BANDAI, name, kind="joints")
        evals = [p for p in perfs if p.part == "eval"]
        cmu = cmu_clip(robot)
        for bound in (np.inf, 0.25):
            recon += reconstruction(robot, evals, bound)
            recon += reconstruction(robot, [cmu], bound, "CMU 13_26 (bundled)")
            print("\n".join(recon[-2:]), flush=True)
        clip = next(p for p in evals if (p.gesture, p.style, p.take) == FIGURE_CLIP)
        h = MovementSequences.for_robot(
            robot, rng=np.random.default_rng(0), rate=RATE, primitives=arm_primitives(robot)
        )
        prim = h.primitives[0]
        Q = prim.configurations(clip.sequence)
        segments = segment_movement(Q, GramTable(1.0 / RATE), PrimitiveParams(min_travel=0.1))
        title = f"{name}, Bandai {'/'.join(FIGURE_CLIP)} (eval)"
        plot_reconstruction(prim, Q, segments, args.out / f"reconstruction_real_{name}.png", title=title)
        play_rows += playback(robot, perfs, template)
        print("\n".join(play_rows[-15:]), flush=True)
    command = "python benchmarks/bench_sequences_real.py " + " ".join(sys.argv[1:])
    text = ["# Seed 000 on real motion (Bandai, eval part)", "", f"`{command}` ({machine()})", ""]
    text += ["Reconstruction of the eval clips by the base primitives (shoulder + elbow, min_travel 0.1 rad):", ""]
    text += [*recon, "", "Playback of each gesture learnt from the dev part, executed in PyBullet:", "", *play_rows, ""]
    atomic_write_text(args.out / "real_motion.md", "\n".join(text))
    print("\n".join(text))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
