"""Play back what a movement-sequence learner learnt, make it valid, and execute it in PyBullet (seed 000).

Seed 000 stops at recognition ("the execution module is now under development"). Here a hierarchy learns
four of the synthetic aerobic sequences from labelled noisy demonstrations, then each learnt sequence is
turned back into a motion:

1. the most likely specializer sequence of its HMM (a beam search; each movement must start where its arm
   is), each specializer's linear velocity model over its learnt duration, movements timed as the
   demonstrations made them (``kinretarget.sequences.play``);
2. the frames made valid by the retargeting's pose machinery: an arm that would collide takes the
   nearest valid swivel of its elbow circle (``valid_motion``), then the moves between frames are repaired
   and the motion retimed to the velocity and effort limits (``make_executable``);
3. executed in PyBullet (headless), and compared with the demonstrations by the joint-space DTW distance.

    python docs/tutorials/10_play_back_sequences.py [OUT_DIR]

Writes the joint angles of one played-back sequence (``playback_joints.png``) into the output folder.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

import kinretarget as kr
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
    play,
    valid_motion,
)
from kinretarget.sim.execute import execute
from kinretarget.sim.world import Simulation
from kinretarget.viz import plot_joints

NOISE = math.radians(1.0)  # [rad] on every shoulder joint, every frame
TAUGHT = ("jumping-jack", "alternate", "cross", "high-v")


def main(out_dir: Path) -> None:
    robot = kr.load_robot("hoap")
    sequences = {s.name: s for s in AEROBIC_SEQUENCES}
    rng = np.random.default_rng(0)
    demos = {name: [perform(robot, sequences[name], noise=NOISE, rng=rng) for _ in range(4)] for name in TAUGHT}
    # end_bound: a segment also ends when its newest frame leaves the model by 0.25 rad, so that segments
    # follow the movements closely enough to be played back (docs/sequences.md, "Playing a sequence back")
    params = HierarchyParams(primitive=PrimitiveParams(end_bound=0.25))
    hierarchy = MovementSequences.for_robot(robot, rng=np.random.default_rng(1), params=params)
    hierarchy.fit([X for name in TAUGHT for X in demos[name]], [name for name in TAUGHT for _ in range(4)])
    print(f"learnt {', '.join(hierarchy.names)} from 4 demonstrations each")

    checker = SelfCollision.build(robot)
    selector = PoseSelector(robot, checker)
    print(
        f"\n{'sequence':13s} {'movements':>9s} {'played [s]':>10s} {'executed [s]':>12s} {'DTW own / other [rad]':>22s}"
    )
    for name in TAUGHT:
        shown = play(hierarchy, name, robot)  # 1. symbols -> linear velocity models -> frames
        motion = valid_motion(shown, robot, selector)  # 2. every frame valid
        executable, _ = make_executable(motion, robot, checker)  # moves repaired, retimed to the limits
        with Simulation(robot, base="fixed") as sim:  # 3. PyBullet, DIRECT
            run = execute(sim, executable)
        assert run.feasible, f"{name}: {run}"
        own = np.mean([joint_dtw_distance(motion.positions, D) for D in demos[name]])
        other = min(np.mean([joint_dtw_distance(motion.positions, D) for D in demos[n]]) for n in TAUGHT if n != name)
        assert own < other, f"{name}: the playback should resemble its own demonstrations most"
        print(
            f"{name:13s} {len(shown.movements):9d} {shown.trajectory.time[-1]:10.2f} {executable.time[-1]:12.2f} "
            f"{own:11.3f} / {other:.3f}"
        )
        if name == "alternate":
            png = plot_joints(executable, robot, out_dir / "playback_joints.png")
    print(f"\nfeasible in PyBullet: all {len(TAUGHT)}; the joint angles of 'alternate': {png}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out"))
