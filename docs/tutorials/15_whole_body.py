"""Retarget the whole body: legs, feet on the floor, a floating base, the same validity guarantee.

On the bundled CMU clip 13_26 and the Unitree G1:

1. **build** a :class:`~kinretarget.body.retarget.WholeBodyRetargeter` around the arms' retargeter (the
   grids of the arms are built once and cached; the legs need none);
2. **retarget**: stance phases found from the feet's height and speed, the base and ankles scaled by leg
   length, the legs solved on the knee circle like arms on the elbow circle, the soles flat in stance;
3. **check** it independently: every frame free of self-collision under the exact meshes with no margin,
   the stance feet where their stance began, no sole below the floor;
4. **save** the trajectory (format 2: with the base pose per frame), load it back, and plot the joints
   and the balance margin.

    python docs/tutorials/15_whole_body.py [OUT_DIR]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

import kinretarget as kr
from kinretarget.body.limbs import whole_body_collision
from kinretarget.body.retarget import WholeBodyRetargeter
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter
from kinretarget.shapes import Shapes
from kinretarget.trajectory import JointTrajectory
from kinretarget.viz import plot_balance, plot_joints

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="kinretarget-"))
out.mkdir(parents=True, exist_ok=True)

# 1. build: the arms' retargeter as for arms-only use, wrapped
robot = kr.load_robot("g1")
retargeter = WholeBodyRetargeter(Retargeter(robot, progress=False))
print(f"1. {robot.name}: legs {', '.join(robot.spec.legs)} (ankle joints {robot.spec.legs['left'].ankle_joints})")

# 2. retarget 10 s of the clip at 60 fps
demo = read_demonstration(bundled_clip()).slice(0, 1200, 2)
trajectory, report = retargeter.retarget(demo)
s = report.summary()
print(
    f"2. {demo.n_frames} frames, scale {s['scale']:.3f}, stance left {s['stance_share']['left']:.0%} right "
    f"{s['stance_share']['right']:.0%}; skating {s['skating_mm_per_stance_frame']['left']:.2f} / "
    f"{s['skating_mm_per_stance_frame']['right']:.2f} mm per stance frame, soles slid on the floor in swing "
    f"{s['dragged_mm']['left']:.0f} / {s['dragged_mm']['right']:.0f} mm, deepest below the floor "
    f"{s['penetration_mm']:.1f} mm; balance inside {s['balance']['inside']:.0%} of supported frames"
)

# 3. check independently: exact meshes, zero margin, every pair an arm or a leg moves
Q = trajectory.configurations(robot)  # with the base in Q[:, :7]
exact = whole_body_collision(robot, Shapes.MESH, margin=0.0)
colliding = exact.in_collision_batch(Q)
print(f"3. frames in self-collision under exact meshes: {int(colliding.sum())} of {len(Q)}")
assert not colliding.any()
data = robot.model.createData()
ankle = robot.frame_id(robot.spec.legs["left"].ankle_frame)
p_ankle = np.empty((len(Q), 3))
for t, q in enumerate(Q):
    pin.framesForwardKinematics(robot.model, data, q)
    p_ankle[t] = data.oMf[ankle].translation
stance = report.targets.stance["left"]
slide = np.linalg.norm(np.diff(p_ankle[:, :2], axis=0), axis=1)[stance[1:] & stance[:-1]]
print(f"   left ankle in stance: slides {1000 * slide.mean():.3f} mm per frame (the sole pivots about it)")
assert slide.max() < 1e-3
assert report.penetration() < 0.01

# 4. save, load, plot
path = trajectory.save(out / "13_26_g1_whole.npz")
loaded = JointTrajectory.load(path)
assert loaded.base is not None and np.array_equal(loaded.base, trajectory.base)
plot_joints(loaded, robot, out / "13_26_g1_whole_joints.png", {"left leg": [*robot.spec.legs["left"].joints]})
plot_balance(report.balance, out / "13_26_g1_whole_balance.png", time=demo.time, title="g1")  # type: ignore[arg-type]
print(f"4. wrote {path.name} (base pose per frame: {loaded.base.shape}) and two plots in {out}")
