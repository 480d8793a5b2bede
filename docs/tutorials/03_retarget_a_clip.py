"""Retarget a motion-capture clip: read, map, solve, plot, save.

The whole job of kinretarget in five steps (seed 003 §4.4, Fig. 5 and Fig. 7), on the bundled CMU clip
13_26 ("direct traffic, wave") and the HOAP-like robot of the seed:

1. **read** the BVH file into a :class:`~kinretarget.trajectory.Demonstration` (metres, z up, x forward;
   the skeleton preset is detected from the joint names);
2. **map** each wrist, relative to its shoulder in the demonstrator's own body frame, from the human
   model's reachable grid into the robot's, with the non-uniform scale mapping (NUSM) — and, to compare,
   the uniform one (USM);
3. **solve** every frame with the elbow-circle IK and pose selection: the robot's elbow takes the
   demonstrator's elbow direction, invalid poses take alternatives on the elbow circle or hold;
4. **plot** the demonstrator's and the robot's hand paths side by side (like 003 Fig. 7);
5. **save** the joint trajectory (npz and csv) and the report (json), and load the trajectory back.

Run it with an output folder (the grids are built once, some seconds, and cached):

    python docs/tutorials/03_retarget_a_clip.py [OUT_DIR]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

import kinretarget as kr
from kinretarget.collision import SelfCollision
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter
from kinretarget.trajectory import JointTrajectory
from kinretarget.viz import plot_hand_paths

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="kinretarget-"))
out.mkdir(parents=True, exist_ok=True)

# 1. read: frame 0 of this clip is a T-pose (the reader drops it); 10 s of it at 60 fps keep the tutorial quick
demo = read_demonstration(bundled_clip()).slice(0, 1200, 2)
upper, fore = demo.arm_lengths("right")
print(f"1. {Path(demo.source).name}: {demo.n_frames} frames at {demo.frame_rate:.0f} fps, skeleton {demo.skeleton!r},")
print(f"   right arm {upper:.3f} + {fore:.3f} m; keypoints {', '.join(demo.names)}")

# 2. map + 3. solve: a Retargeter is built once per pair (grids, collision checkers) and reused
robot = kr.load_robot("hoap")
results = {}
for mapping in ("usm", "nusm"):
    trajectory, report = Retargeter(robot, mapping=mapping).retarget(demo)
    results[mapping] = (trajectory, report)
    s = report.summary()
    print(
        f"2-3. {mapping.upper():4}: inside the reachable space {s['share_inside']:.1%}, alternatives "
        f"{s['share_alternative']:.1%}, held {s['share_held']:.1%}, fidelity (Procrustes, 0 = same shape) "
        f"left {s['fidelity']['left']:.4f} right {s['fidelity']['right']:.4f}, {s['frames_per_second']:,.0f} frames/s"
    )
trajectory, report = results["nusm"]

# the guarantee, checked independently: every pose inside the limits and free of collision (exact meshes)
exact = SelfCollision.exact(robot)
Q = trajectory.configurations(robot)
colliding = sum(exact.in_collision(q) for q in Q)
print(f"   {len(Q)} poses checked with exact meshes: {colliding} collide")
assert colliding == 0

# 4. plot
png = plot_hand_paths(report, out / "hand_paths.png")
print(f"4. wrote {png}")

# 5. save and load back
npz = trajectory.save(out / "cmu_13_26_hoap.npz")
trajectory.save(out / "cmu_13_26_hoap.csv")
report.save_json(out / "cmu_13_26_hoap_report.json")
back = JointTrajectory.load(npz)
assert np.array_equal(back.positions, trajectory.positions) and back.joint_names == trajectory.joint_names
print(f"5. wrote {npz.name}, the csv and the report; loaded back: {back}")
print(f"   status of frame 100, right arm: {back.status_names(100, 'right')}")
