"""Learn "push it that way, this far" from what a box does, then ask the robot for a push (seed 001).

Seed 001 recognises actions by their effect on an object: pushes of a box in different directions, each
direction one class whatever the distance, the distance being the action's parameter. This tutorial

1. learns from synthetic pushes (four directions, four distances, a millimetre of noise): the object
   trajectory is cut where the box moves, covered by Gaussians by arc length, merged into one left-right
   HMM, and the classes come out of the primitive graph; it draws 001 Fig. 2 and Fig. 3;
2. lets hoap push a box in PyBullet (headless) forward, left and right, learns those pushes as they come,
3. and asks for a push of a learnt class by a chosen distance: the robot reaches from its neutral
   posture to the box around the table and pushes, the box's real displacement is compared with the
   request.

    python docs/tutorials/11_push_actions.py [OUT_DIR]
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

import kinretarget as kr
from kinretarget.actions import ActionLearner, ObjectDemo
from kinretarget.actions.approach import plan_reach_and_push
from kinretarget.actions.plots import plot_covered_paths, plot_primitive_graph
from kinretarget.actions.push import direction_error, run_push
from kinretarget.actions.scene import learner_params, push_setup, push_simulation
from kinretarget.actions.synthetic import push_set
from kinretarget.poses import PoseSelector


def main(out_dir: Path) -> None:
    # 1. synthetic pushes: 4 directions x 4 distances [m], in a random order, no labels
    rng = np.random.default_rng(0)
    learner = ActionLearner()
    pushes = push_set(rng, [0.1, 0.2, 0.3, 0.4], noise=0.001)
    for push in pushes:
        learner.present(push.demo)
    print(f"{len(pushes)} synthetic pushes -> {len(learner.classes)} classes, {learner.model.n_states} states")
    for label in learner.classes:
        members = [pushes[i] for i in learner.members(label)]
        directions = sorted({p.direction for p in members})
        print(f"  class {label}: {len(members)} pushes, direction {', '.join(directions)}")
    assert len(learner.classes) == 4, "four directions should give four classes"
    errors = [abs(learner.parameter_of(p.demo) - p.distance) / p.distance for p in pushes]
    print(f"  the parameter (distance moved) within {100 * max(errors):.1f} % of the truth")
    print(f"  wrote {plot_covered_paths(learner, out_dir / 'fig2_covered_paths.png')}")
    print(f"  wrote {plot_primitive_graph(learner, out_dir / 'fig3_primitive_graph.png')}")

    # 2. hoap pushes a box on a table in PyBullet; the box's trajectory is all the learner sees
    robot = kr.load_robot("hoap")
    setup = push_setup(robot)
    selector = PoseSelector(robot)
    scene = ActionLearner(learner_params(setup))  # sized to hoap's reach: its pushes are a few cm
    shares = (0.1, 0.15, 0.2, 0.25)
    with push_simulation(robot) as sim:  # one simulation serves every push (loading hoap costs 0.1 s)
        records = [run_push(setup, robot, d, s * setup.reach, selector, sim) for d in setup.directions for s in shares]
    order = np.random.default_rng(1).permutation(len(records))  # demonstrations come in any order
    for k in order:
        scene.present(ObjectDemo(records[k].p_world_box, records[k].time))
    print(f"\nhoap pushed the box {len(records)} times ({', '.join(setup.directions)}): {len(scene.classes)} classes")

    # 3. a request: the class of the forward pushes, 36 mm, from the neutral posture: the arm is planned to
    # the box around the table (a collision-free path, then the hand's straight lead-in)
    forward = {scene.labels[j] for j, k in enumerate(order) if records[k].direction == "forward"}
    (label,) = forward
    wanted = 0.18 * setup.reach
    done = run_push(setup, robot, "forward", wanted, selector, plan=plan_reach_and_push)
    along = float(done.moved @ setup.direction("forward"))
    off = math.degrees(direction_error(done, setup))
    print(f"asked class {label} for {1000 * wanted:.0f} mm: the box moved {1000 * along:.1f} mm, {off:.1f} deg off")
    assert abs(along - wanted) < 0.2 * wanted and off < 10.0


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out"))
