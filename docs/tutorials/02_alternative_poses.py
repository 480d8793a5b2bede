"""Staying out of collision: alternative poses on the elbow circle.

A retargeted wrist target fixes where the hand goes, not where the elbow goes: the elbow is free on a
circle around the shoulder-to-wrist line (seed 003, Appendix B). When the pose the IK picks breaks a
joint limit or drives the arm into the body, kinretarget's :class:`~kinretarget.poses.PoseSelector`
tests ``N`` other swivel angles on that circle, in symmetric pairs around the current elbow, dense near
it and exponentially sparser away from it (003 eq. 9: offsets ``+-pi / 100^((n - i) / n)``), and takes
the nearest valid one; with none valid the arm holds its last valid pose. A valid pose is nudged to the
lower of its two nearest neighbours when that one is valid too ("more natural poses").

This tutorial moves the wrist target of the HOAP-like robot (the seed's robot) towards the middle of
its chest until the pose the IK picks drives the arm into the torso, lets the selector repair it, and
draws the circle, the tested alternatives and the chosen elbow like 003 Fig. 10b. Run it with an output folder:

    python docs/tutorials/02_alternative_poses.py [OUT_DIR]
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import kinretarget as kr
from kinretarget.collision import SelfCollision, Shapes
from kinretarget.poses import PoseSelector, alternative_offsets
from kinretarget.status import PoseStatus
from kinretarget.viz import save_figure


def main(out_dir: Path) -> Path:
    robot = kr.load_robot("hoap")
    arm = robot.arms["left"]
    checker = SelfCollision.build(robot)
    selector = PoseSelector(robot, checker=checker, alternatives=20)

    # 1. walk a wrist target from the left of the body towards the middle of the chest until the pose
    #    the IK picks (elbow axis nearest the neutral one, 003 step 3) drives the arm into the body
    right = robot.arms["right"]
    chest = 0.5 * (arm.shoulder + right.shoulder)
    q0 = robot.q_neutral
    reach = arm.reach[1]
    start = arm.shoulder + reach * np.array([0.6, 0.2, -0.4])
    for s in np.linspace(0.0, 1.0, 41):
        target = start + s * (chest + reach * np.array([0.6, 0.0, -0.4]) - start)
        bad = arm.solve(target, previous=q0[arm.q_index])
        q_bad = arm.configuration(bad.q, q0)
        if checker.arm_in_collision("left", q_bad):
            res = selector.solve({"left": target}, q0)
            if res.status["left"] & PoseStatus.ALTERNATIVE:
                break
    else:
        raise RuntimeError("no target on the path needed an alternative; the model changed?")
    print(
        f"wrist target {np.round(target, 3)} m: the IK pose collides: {checker.colliding_pairs(q_bad, side='left')[:3]}"
    )

    # 2. the selector tested the alternatives of eq. 9 around that swivel and kept the nearest valid one
    print(f"selected: {res.names('left')}, swivel offset {res.offset['left']:+.3f} rad")
    q_arm = res.q[arm.q_index]
    wrist, elbow = arm.forward(q_arm)
    assert np.linalg.norm(wrist - target) < 1e-6, "the hand stays on its target"
    exact = SelfCollision.build(robot, Shapes.MESH)  # the exact meshes, same margin and pairs
    assert not exact.arm_in_collision("left", res.q), "the chosen pose is free (exact meshes)"

    # 3. the circle, the tested alternatives and their validity, for the figure
    offsets = alternative_offsets(20)
    psi0 = float(bad.swivel)
    cands = arm.solve(np.broadcast_to(target, (offsets.size, 3)), swivel=psi0 + offsets)  # as the selector does
    valid = np.array(
        [
            bool(cands.within_limits[k]) and not checker.arm_in_collision("left", arm.configuration(cands.q[k], q0))
            for k in range(offsets.size)
        ]
    )
    circle = arm.solve(np.broadcast_to(target, (181, 3)), swivel=np.linspace(-np.pi, np.pi, 181))
    print(f"{valid.sum()} of {offsets.size} alternatives are valid")

    # 4. the figure: seen from the front (y-z), and from the side (x-z)
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.5))
    for ax, (i, j, label) in zip(axes, [(1, 2, "front view: y [m]"), (0, 2, "side view: x [m]")], strict=True):
        ax.plot(circle.elbow[:, i], circle.elbow[:, j], color="0.6", lw=1, label="elbow circle")
        ax.scatter(cands.elbow[~valid, i], cands.elbow[~valid, j], c="red", s=30, label="alternative: invalid")
        ax.scatter(cands.elbow[valid, i], cands.elbow[valid, j], c="orange", s=30, label="alternative: valid")
        ax.scatter([bad.elbow[i]], [bad.elbow[j]], marker="x", c="black", s=80, label="IK elbow (collides)")
        ax.plot(
            [arm.shoulder[i], elbow[i], wrist[i]],
            [arm.shoulder[j], elbow[j], wrist[j]],
            "g-o",
            lw=3,
            label="chosen pose",
        )
        ax.plot([arm.shoulder[i], right.shoulder[i]], [arm.shoulder[j], right.shoulder[j]], "b-", lw=6, alpha=0.3)
        ax.set_xlabel(label)
        ax.set_ylabel("z [m]")
        ax.set_aspect("equal")
    axes[0].legend(loc="lower left", fontsize=8)
    fig.suptitle(
        f"HOAP-like left arm: {res.names('left')[0].lower()} pose, swivel offset {res.offset['left']:+.2f} rad"
    )
    # written to a temporary file, then renamed: never a half-written figure
    out = save_figure(fig, out_dir / "alternative_poses.png")
    print(f"figure written to {out}")
    assert res.status["left"] & (PoseStatus.ALTERNATIVE | PoseStatus.LOWERED) or res.status["left"] == 0
    return out


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out"))
