"""A gestural language from motion capture: learn primitives, then mimic a hand path you have not seen.

Seed 004 (Chapters 3-5) cuts real motion into strokes, clusters them per kinematic space of the robot's
chain into trees of primitives, and answers a perceived 2-D hand path with the primitive whose hand path,
seen in the frontal plane of the robot's gaze, looks most like it (§3.4.7, §4.3, Fig. 4-1). This tutorial:

1. retargets a few real clips onto cog's 8-joint torso-arm chain (the bundled CMU clip 13_26, plus three
   Bandai-Namco clips from ``../shared/data/mocap/bandai`` when they are there: read-only, CC BY-NC 4.0,
   nothing of them is copied) and builds a language (:class:`~kinretarget.spaces.GesturalLanguage`);
2. prints the number of trees (roots) per kinematic space;
3. takes one held-out 2-D hand path (a Bandai ``wave-right-hand`` performance in a style not in the
   language; without the Bandai data, one second of the CMU demonstrator's right wrist) and mimics it
   (:func:`~kinretarget.spaces.mimic`);
4. executes the response in PyBullet (DIRECT) and prints F, the distance between the normalised input
   and hand paths, for the plan and for what the simulated body did;
5. writes ``07_mimicry.png`` (input, response, execution; like 004 Fig. 5-14) into the output folder;
6. takes 3 s of the same performance (several movements), cuts it where the hand slows down and answers
   it with a sequence of primitives (:func:`~kinretarget.spaces.mimic_sequence`), against one primitive
   for the whole path, both judged by F over the whole path, planned and executed.

    python docs/tutorials/07_gestural_language.py [OUT_DIR]

The same from the shell: ``kinretarget language build FILE... --robot cog --out L.npz``, then
``kinretarget mimic PATH.csv --language L.npz --simulate``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import kinretarget as kr
from kinretarget.collision import SelfCollision
from kinretarget.io import bundled_clip
from kinretarget.sim import PositionControl, Simulation, execute
from kinretarget.spaces import (
    FeatureSearch,
    GesturalLanguage,
    LanguageParams,
    ZeroAcceleration,
    cog_chain,
    mimic_sequence,
)
from kinretarget.spaces.curves import normalise, project_path, time_normalise
from kinretarget.spaces.data import file_trajectories, read_clip
from kinretarget.viz import save_figure

BANDAI = Path(__file__).resolve().parents[3] / "shared" / "data" / "mocap" / "bandai" / "dataset-2"


def clip(name: str) -> Path:
    return BANDAI / f"dataset-2_{name}.bvh"


def held_out_path(path: Path, seconds: float = 0.6) -> np.ndarray:
    """The right wrist's (y, z) path in the performer's body frame [m], over the window where it is highest."""
    demo = read_clip(path).resample(30)
    yz = demo.in_body_frame("right_wrist")[:, 1:]
    n = int(seconds * 30)
    height = np.convolve(yz[:, 1], np.ones(n) / n, mode="valid")  # mean height of each window
    start = int(np.argmax(height))
    return yz[start : start + n]


def main(out_dir: Path) -> None:
    cog = kr.load_robot("cog")
    files = [bundled_clip()]
    if BANDAI.is_dir():
        files += [
            clip(n)
            for n in ("wave-right-hand_normal_001", "raise-up-right-hand_normal_001", "wave-both-hands_normal_001")
        ]
        held_out = clip("wave-right-hand_masculine_001")
    else:
        print(f"no Bandai data at {BANDAI}: the CMU clip only (its own wrist path is not held out)")
        held_out = bundled_clip()
    trajectories = file_trajectories(files, cog)  # both arms: the left one mirrored onto the right chain
    chain, grouping = cog_chain("right")
    params = LanguageParams(epsilon=0.02, zeta=0.02, segmenter=ZeroAcceleration(epsilon=1.0))
    language = GesturalLanguage.build(trajectories, chain, grouping=grouping, params=params, limits=cog)
    print(f"{len(files)} clips -> {len(trajectories)} trajectories -> {language.n_strokes} strokes")
    print("roots (trees) per kinematic space:")
    for row in language.summary():
        print(f"  {row['space']:7} {len(row['joints'])} joints, d = {row['dimension']:2}: {row['roots']:4} roots")

    path = held_out_path(held_out)
    print(f"held-out input: {held_out.name}, right wrist, {path.shape[0]} samples")
    # the searcher keeps each arm's kinematics; with a checker, motions that collide are passed over
    searcher = FeatureSearch(language, cog, collision=SelfCollision.build(cog, margin=0.0))  # hulls: no contact
    response = searcher.mimic(path, cog.q_neutral)
    best = response.best
    print(
        f"answer: {best.space} {best.kind} {best.index} on the {best.side} arm, F = {best.F:.3f} "
        f"(α = {best.alpha:.1f} 1/m; {response.trajectory.time[-1]:.2f} s with the approach and the return)"
    )
    for m in response.matches[1:]:
        print(f"  runner-up: {m.space} {m.kind} {m.index} ({m.side}), F = {m.F:.3f}, score {m.score:.3f}")

    with Simulation(cog, base="fixed") as sim:
        report = execute(sim, response.trajectory, PositionControl(), return_to_neutral=False)
    t = report.planned.time
    planned = response.evaluate(t, report.hand_planned[best.side])
    realised = response.evaluate(t, report.hand_realised[best.side])
    print(f"F before execution (planned hand path): {planned:.3f}; after execution in PyBullet: {realised:.3f}")
    print(f"hand tracking RMS {1000 * report.hand_rms[best.side]:.1f} mm, feasible: {report.feasible}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    inside = (t >= response.interval[0]) & (t <= response.interval[1])
    curves = [response.input_curve]
    for hand in (report.hand_planned[best.side], report.hand_realised[best.side]):
        xy = project_path(hand[inside], response.plane)
        curves.append(normalise(time_normalise(xy, response.input_curve.shape[0], t[inside]))[0])
    fig, axes = plt.subplots(1, 3, figsize=(10, 3.6))
    titles = ["input (held out)", f"response {best.space}, F = {planned:.2f}", f"executed, F = {realised:.2f}"]
    for ax, c, title in zip(axes, curves, titles, strict=True):
        ax.plot(c[:, 0], c[:, 1], "-", color="tab:blue")
        ax.plot(c[0, 0], c[0, 1], "o", color="tab:green")
        ax.set_title(title, fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlim(-1.1, 1.1)
        ax.set_ylim(-1.1, 1.1)
        ax.set_xlabel("y (normalised)")
    axes[0].set_ylabel("z (normalised)")
    fig.tight_layout()
    print(f"wrote {save_figure(fig, out_dir / '07_mimicry.png', dpi=100)}")

    # 6. a longer path: one primitive for all of it, or one per movement
    demo = read_clip(held_out).resample(30)
    long_path = demo.in_body_frame("right_wrist")[:90, 1:]  # 3 s
    single = searcher.mimic(long_path, cog.q_neutral)
    answer = mimic_sequence(searcher, long_path, cog.q_neutral, slow=0.35)  # cut at each turn of the wave
    steps = ", ".join(f"{m.space} {m.kind} {m.index}" for m in answer.steps)
    print(f"3 s of {held_out.name}: {len(answer.pieces)} pieces -> {steps} on the {answer.steps[0].side} arm")
    with Simulation(cog, base="fixed") as sim:
        one = execute(sim, single.trajectory, PositionControl(), return_to_neutral=False)
        seq = execute(sim, answer.trajectory, PositionControl(), return_to_neutral=False)
    side = single.best.side
    print(
        f"F over the whole path: one primitive {single.best.F:.3f} planned, "
        f"{single.evaluate(one.planned.time, one.hand_realised[side]):.3f} executed; sequence {answer.F:.3f} "
        f"planned, {answer.evaluate(seq.planned.time, seq.hand_realised):.3f} executed"
    )


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out"))
