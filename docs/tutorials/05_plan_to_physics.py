"""From plan to physics: retarget a clip, execute it in PyBullet, compare planned and realised motion.

A retargeted trajectory is valid on paper: inside the joint limits and free of self-collision. Whether a
body can follow it is another question (seed 004 §5.4, Fig. 5-13): motors have effort and speed limits,
soft joints sag under gravity. This tutorial, for the HOAP-like robot of seed 003 and for talos,

1. retargets 6 s of the bundled CMU clip (NUSM, the demonstrator's elbow followed), and makes it
   executable (:func:`kinretarget.executable.make_executable`): jumps no plan avoided become smooth moves,
   the arm joints keep 0.03 rad off their position limits, and the straight moves between frames that
   would graze the body become collision-free detours;
2. in the same call, retimes it so that no joint moves faster than its URDF velocity limit or needs more
   than half its URDF effort limit (only the steps that would are slowed);
3. executes it in PyBullet with position control and self-collision detection, fixed base, and prints the
   execution report (tracking errors, contacts, limit violations);
4. executes hoap's again with soft spring-damper joints (004 eq. 2.1, 3 Hz) to show the gravity sag;
5. plots planned against realised joints and hands (like 004 Fig. 5-13) as PNGs.

Run it with an output folder:

    python docs/tutorials/05_plan_to_physics.py [OUT_DIR]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import kinretarget as kr
from kinretarget.executable import make_executable
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter
from kinretarget.sim import PositionControl, Simulation, SpringDamperControl, execute, plot_execution

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="kinretarget-"))
out.mkdir(parents=True, exist_ok=True)

# 1.-3. for the HOAP-like robot of seed 003 and for talos: plan, retime, execute with stiff servos
demo = read_demonstration(bundled_clip()).slice(0, 720, 4)  # 6 s at 30 fps
plans = {}
for name in ("hoap", "talos"):
    robot = kr.load_robot(name)
    plan, report = Retargeter(robot).retarget(demo)
    plan, done = make_executable(plan, robot)  # every frame is valid; now the moves between them too
    moves, timing = done.moves, done.retiming
    assert timing is not None
    print(
        f"1. {name}: {plan.n_frames} frames, inside {report.share('inside'):.1%}, held {report.share('held'):.1%}; "
        f"{len(moves.colliding)} of {moves.moves} moves between frames collided, {len(moves.repaired)} repaired"
    )
    print(
        f"2. {name}: the motion needed {timing.velocity_ratio[0]:.1f}x a velocity limit and "
        f"{timing.effort_ratio[0]:.1f}x an effort limit ({timing.effort_joint}); retimed "
        f"{timing.duration_before:.1f} s -> {timing.duration_after:.1f} s; {len(timing.static_frames)} frames "
        "need more than half an effort limit against gravity alone"
    )
    with Simulation(robot, base="fixed", self_collision=True) as sim:
        stiff = execute(sim, plan, PositionControl())
    print("3. " + stiff.summary().replace("\n", "\n   "))
    print(f"   wrote {plot_execution(stiff, out / f'plan_vs_physics_{name}.png')}")
    plans[name] = (robot, plan)
# talos' plan is valid but its shoulder motors (22 N m on the abduction joint) can barely hold the arms up
# at the demonstrator's heights: retiming cannot lower gravity's share (step 2 counts those frames), and the
# execution report shows the hands below the plan, as 004 §5.4.2 found on Cog

# 4. soft joints: the hands sag below the plan under gravity, and do not without it (004 eq. 2.1)
robot, plan = plans["hoap"]
for gravity in (True, False):
    with Simulation(robot, base="fixed", gravity=gravity) as sim:
        soft = execute(sim, plan, SpringDamperControl.from_frequency(sim, 3.0))
    offsets = ", ".join(f"{side} {soft.hand_offset(side)[2] * 1000:+.1f} mm" for side in robot.arms)
    print(f"4. hoap, spring-damper joints at 3 Hz, gravity {'on ' if gravity else 'off'}: mean hand height {offsets}")
    if gravity:
        # 5. the planned-vs-realised figure of the soft joints (like 004 Fig. 5-13)
        print(f"5. wrote {plot_execution(soft, out / 'plan_vs_physics_hoap_spring_damper.png')}")
