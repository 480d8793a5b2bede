"""Learn movement sequences from demonstrations without labels, and recognise them (seed 000).

Seed 000 learns sequences of movements in three layers: *base primitives* cut the movement of the joints
they own into locally linear models of the joint velocities (§3.1), *movement specializers* learn the
movements those models describe (§3.2), and *sequence learners*, HMMs whose symbols are the specializers,
compete for each whole demonstration: the one that explains it best learns it (§3.3). Nobody says which
sequence a demonstration is: the learners sort them out.

This tutorial makes a few of the synthetic aerobic sequences of 000 §4.3 on the HOAP-like robot (arm
poses such as the sideways stretch and vertically up, half a second a movement, noise on the shoulder
joints), learns them, recognises new noisy performances frame by frame, meets a sequence it never saw,
and writes the base primitives' reconstruction of one performance (000 Fig. 4) into the output folder:

    python docs/tutorials/09_movement_sequences.py [OUT_DIR]

How well all 8 sequences are told apart (000 Table 1), against noise, and how fast: ``docs/sequences.md``
and ``benchmarks/bench_sequences.py``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

import kinretarget as kr
from kinretarget.sequences import AEROBIC_SEQUENCES, MovementSequences, perform, shoulder_primitives
from kinretarget.sequences.plots import plot_reconstruction

NOISE = math.radians(2.0)  # [rad] on every shoulder joint, every frame
TAUGHT = ("jumping-jack", "front-raise", "cross", "side-front")
NEW = "high-v"


def main(out_dir: Path) -> None:
    robot = kr.load_robot("hoap")
    sequences = {s.name: s for s in AEROBIC_SEQUENCES}
    rng = np.random.default_rng(0)  # the demonstrations' noise and order
    hierarchy = MovementSequences.for_robot(robot, rng=np.random.default_rng(1))  # the learner's own draws
    layout = hierarchy.layout
    primitives = ", ".join(p.name for p in hierarchy.primitives)
    print(f"{robot.name}: primitives {primitives}; frames of {layout.n_joints} joints at {layout.rate:g} Hz")

    # 1. a base primitive's view of one performance: linear velocity models while they fit (000 Fig. 4)
    X = perform(robot, sequences["jumping-jack"], noise=NOISE, rng=rng)
    left = shoulder_primitives(robot)[0]
    segments = hierarchy.segments(X)[0]
    moving = [s for s in segments if s.moving]
    print(f"jumping-jack, {X.shape[0]} frames: the {left.name} fits {len(segments)} linear velocity models")
    worst = max(s.fit_error for s in segments)
    print(f"  {len(moving)} of them movements (the others holds); fit errors at most {worst:.3f} rad")
    png = plot_reconstruction(
        left, left.configurations(X), segments, out_dir / "reconstruction.png", title="jumping-jack"
    )
    print(f"  original, reconstruction and error per joint written to {png}")

    # 2. learn without labels: 12 trials, each sequence once a trial in a random order (winner-takes-all)
    performed: dict[str, list[str]] = {name: [] for name in TAUGHT}
    for _ in range(12):
        for k in rng.permutation(len(TAUGHT)):
            name = TAUGHT[k]
            shown = hierarchy.present(perform(robot, sequences[name], noise=NOISE, rng=rng))
            performed[name].append(shown.name)
    learnt = {name: max(set(w), key=w.count) for name, w in performed.items()}
    in_use = ", ".join(f"{p.n_assigned} of {p.size}" for p in hierarchy.pools)
    print(f"learnt behaviours {', '.join(hierarchy.names)}; specializers in use per primitive: {in_use}")

    # 3. new performances, recognised frame by frame: the confidences follow each movement
    print(f"\n{'performed':13s} {'learnt as':12s} {'recognised as':14s} {'confidence':>10s} {'nats/symbol':>11s}")
    right = 0
    for name in TAUGHT:
        hierarchy.reset()
        for frame in perform(robot, sequences[name], noise=NOISE, rng=rng):
            confidences = hierarchy.update(frame)
        verdict = hierarchy.result()  # the performance has ended: its last movements count too
        right += verdict.recognised == learnt[name]
        best = float(confidences.max()) if confidences.size else 0.0
        print(
            f"{name:13s} {learnt[name]:12s} {verdict.recognised or 'novel':14s} {best:10.2f} {verdict.per_symbol:11.2f}"
        )
    print(f"{right} of {len(TAUGHT)} recognised as the behaviour their demonstrations became")

    # 4. a sequence never shown: no learner explains it better than ignorance -> novel, learnt online
    hierarchy.reset()
    for frame in perform(robot, sequences[NEW], noise=NOISE, rng=rng):
        hierarchy.update(frame)
    verdict = hierarchy.result()
    print(f"\n{NEW} (never shown): {verdict}")
    assert verdict.novel, "a sequence never shown should be novel"
    hierarchy.learn(NEW)
    later = hierarchy.recognize(perform(robot, sequences[NEW], noise=NOISE, rng=rng))
    print(f"  learnt as {NEW!r}; another performance: {later}")
    assert later.recognised == NEW, "the sequence learnt online should be recognised"

    # 5. the learnt hierarchy is a small .npz; loading refuses a model of another robot
    path = hierarchy.save(out_dir / "sequences.npz")
    again = MovementSequences.load(path, robot=robot)
    print(
        f"saved {path.name} ({path.stat().st_size / 1024:.0f} KiB) and loaded it: behaviours {', '.join(again.names)}"
    )


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out"))
