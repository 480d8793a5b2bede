"""Analytic IK on four robots

The elbow-circle IK of seed 003 (Appendix B) on four arms that look alike and are not.

An arm here is three shoulder rotations and an elbow: four joints for a three-number wrist target,
so one degree of freedom is left over. With the shoulder centre ``S`` and the wrist target ``P`` at
distance ``d``, the law of cosines fixes the elbow angle and puts the elbow point on a circle, the
*elbow circle*: centre ``S + b n`` with ``n = (P - S) / d`` and ``b = (d^2 + l1^2 - l2^2) / (2 d)``,
radius ``r = sqrt(l1^2 - b^2)``, in the plane perpendicular to ``n``. Every point of that circle is
an exact solution; the *swivel angle* ``psi`` says which one.

Swivel convention: ``psi = 0`` is the lowest elbow, the point of the circle closest to world -z
(kinretarget's world is z up, x forward, y left, in metres and radians), and ``psi`` grows
right-handedly about ``n``, the shoulder-to-wrist direction. Where ``n`` is vertical, "lowest" means
nothing and ``psi = 0`` points the elbow backward (world -x).

``Arm.solve(targets, swivel=None, previous=None)``:

- with ``swivel``, the elbow goes where you asked;
- with neither, ``psi = 0``: the lowest, most relaxed elbow;
- with ``previous`` (the joint values of the last frame) and no ``swivel``, the elbow axis is the
  previous one projected onto the new circle's plane (003 step 3), so a tracked arm keeps its
  elbow where it was instead of dropping it to ``psi = 0``; ``previous`` also decides between the
  solution branches, so the joints do not jump.

Out-of-reach targets are moved onto the reachable shell and flagged ``CLAMPED``; a solution that
cannot be brought inside the joint limits (even after 2 pi shifts) is flagged ``OUTSIDE_LIMITS``.

On a spherical shoulder (human, romeo, icub) this is a closed form, exact to rounding. Romeo's arm
is the "2 + 2" layout of the seed: two shoulder joints, then ``LElbowRoll`` (despite its name the
upper-arm twist, whose axis passes through the shoulder centre) and ``LElbowYaw`` (despite its name
the elbow flexion). iCub's elbow axis misses the upper-arm line by 15 mm: an elbow offset, which
the closed form handles without a special case. TALOS' first shoulder axis is 137 mm away from
where the other two meet: an *offset shoulder*. There the closed form solves the nearest spherical
idealisation, an offset fixed point moves its target, and a damped least-squares refinement
reaches the real target while holding the swivel in the null space of the position task. Such
solutions are exact to the refiner's tolerance (1e-10 m), take far longer, and may carry two more
flags: ``NOT_CONVERGED`` and ``SWIVEL_MOVED`` (the requested swivel could not be held; the one
reached is reported).

Run it with ``python docs/tutorials/01_analytic_ik.py``.
"""

from __future__ import annotations

import time
from collections import Counter

import numpy as np
import pinocchio as pin

import kinretarget as kr
from kinretarget import Status

N_TARGETS = 10_000
ROBOTS = ("human", "romeo", "icub", "talos")
EXACT = 1e-9  # [m] closed-form accuracy on spherical shoulders
REFINED = 1e-6  # [m] accuracy of refined solutions on offset shoulders


def flag_names(status: int) -> str:
    """``"OK"`` or the flags of one status value, joined by ``|``."""
    names = [f.name for f in Status if f and status & f and f.name]
    return "|".join(names) or "OK"


def status_counts(status: np.ndarray) -> str:
    """How many samples carry each combination of flags, most frequent first."""
    counts = Counter(int(s) for s in status.ravel())
    return ", ".join(f"{flag_names(s)}: {n}" for s, n in counts.most_common())


def axis_distances(arm: kr.Arm) -> np.ndarray:
    """Distance [m] of each of the four joint axes from the shoulder centre (arm joints at zero)."""
    g = arm.geometry
    S = np.asarray(g.S)
    return np.array(
        [np.linalg.norm(np.cross(S - np.asarray(p), np.asarray(a))) for p, a in zip(g.points, g.axes, strict=True)]
    )


def main() -> None:
    """Run the tutorial."""
    rng = np.random.default_rng(0)

    # 1. Load the robots. Each spec in robots/*.toml names four joints and a wrist frame per arm;
    #    everything else is measured on the Pinocchio model.
    robots = {name: kr.load_robot(name) for name in ROBOTS}
    arms = {name: robot.arms["left"] for name, robot in robots.items()}

    # 2. What each left arm is.
    print("== 1. The left arms")
    for name, arm in arms.items():
        shoulder = "spherical" if arm.spherical else f"offset {arm.shoulder_offset * 1e3:.1f} mm (refined)"
        d_min, d_max = arm.reach  # of the spherical idealisation, for an offset shoulder
        distances = np.array2string(axis_distances(arm) * 1e3, precision=1, suppress_small=True)
        print(f"{name}: joints {', '.join(arm.joint_names)} -> wrist frame {arm.wrist_frame}")
        print(
            f"    upper arm {arm.upper_arm_length:.4f} m, forearm {arm.forearm_length:.4f} m, "
            f"elbow offset {arm.elbow_offset * 1e3:.1f} mm, shoulder {shoulder}"
        )
        print(
            f"    shoulder centre {np.array2string(arm.shoulder, precision=4)} m, "
            f"reach {d_min:.4f} .. {d_max:.4f} m, axis distances from the centre {distances} mm"
        )

    # 3. A batch of reachable targets: forward kinematics of random joint values inside the limits.
    #    One call solves them all; Pinocchio's forward kinematics checks the answers.
    print(f"\n== 2. {N_TARGETS} reachable targets per arm, one batch each (swivel 0: the lowest elbow)")
    fk_error: dict[str, np.ndarray] = {}
    solutions: dict[str, kr.ArmSolution] = {}
    for name, arm in arms.items():
        q_true = rng.uniform(arm.lower, arm.upper, size=(N_TARGETS, 4))
        targets, _ = arm.forward_fast(q_true)
        arm.solve(targets[:8])  # warm-up: loads the compiled kernel
        t0 = time.perf_counter()
        sol = arm.solve(targets)
        dt = time.perf_counter() - t0
        wrist, _ = arm.forward(sol.q)  # Pinocchio
        err = np.linalg.norm(wrist - targets, axis=1)
        fk_error[name], solutions[name] = err, sol
        ok = (sol.status & (Status.NOT_CONVERGED | Status.CLAMPED)) == 0
        print(
            f"{name:6s} {dt * 1e3:8.1f} ms = {dt / N_TARGETS * 1e6:7.2f} us/target, "
            f"max FK error {err[ok].max():.1e} m (converged, unclamped), "
            f"mean iterations {sol.iterations.mean():.1f}"
        )
        print(f"       status: {status_counts(sol.status)}")
    print(
        "OUTSIDE_LIMITS is the price of psi = 0: the lowest elbow is not always inside the limits, while the\n"
        "sampled configuration's own swivel is (choosing the swivel is the pose selector's job)."
    )

    # 4. One target, one call: the kernel is called directly, without batching overhead.
    human = arms["human"]
    target = human.shoulder + np.array([0.20, 0.15, -0.30])
    human.solve(target)
    t0 = time.perf_counter()
    for _ in range(1000):
        human.solve(target)
    print(f"\nOne target at a time on the human arm: {(time.perf_counter() - t0) * 1e3:.1f} us per call")

    # 5. The swivel sweep: the same target, the elbow walked around its circle.
    print("\n== 3. Swivel sweep on the human arm, target", np.array2string(target, precision=3))
    psis = np.linspace(-np.pi, np.pi, 13)
    sweep = human.solve(np.broadcast_to(target, (psis.size, 3)), swivel=psis)
    wrist, elbow = human.forward(sweep.q)
    heights = sweep.elbow[:, 2]
    for psi, z, e in zip(psis, heights, np.linalg.norm(wrist - target, axis=1), strict=True):
        bar = "#" * int(60 * (z - heights.min()) / np.ptp(heights) + 0.5)
        print(f"  psi {psi:+.3f} rad: elbow z {z:.4f} m  |{bar:<60s}|  wrist error {e:.0e} m")
    lowest = float(psis[np.argmin(sweep.elbow[:, 2])])
    print(f"lowest elbow at psi = {lowest:+.3f}")
    # the elbow stays on the circle: |E - S| = l1 everywhere
    assert np.allclose(np.linalg.norm(elbow - human.shoulder, axis=1), human.upper_arm_length, atol=EXACT)

    # 6. Tracking: a smooth wrist path, each frame seeded with the last frame's joints.
    #    The first frame asks for a raised elbow (psi = 0.8); `previous` keeps it raised.
    print("\n== 4. Tracking a 60-frame wrist circle with previous=")
    t = np.linspace(0.0, 2.0 * np.pi, 60)
    circle = np.stack([np.zeros_like(t), np.cos(t), np.sin(t)], axis=1)
    tracking: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, list[int]]] = {}
    lowest_tracked_swivel: dict[str, float] = {}
    for name in ("human", "talos"):
        arm = arms[name]
        path = arm.shoulder + np.array([0.25, 0.05, -0.25]) + 0.06 * circle
        sol = arm.solve(path[0], swivel=0.8)
        qs, swivels, statuses = [sol.q], [float(sol.swivel)], [int(sol.status)]
        arm.solve(path[1], previous=sol.q)  # warm-up, not timed
        t0 = time.perf_counter()
        for p in path[1:]:
            sol = arm.solve(p, previous=sol.q)
            qs.append(sol.q)
            swivels.append(float(sol.swivel))
            statuses.append(int(sol.status))
        dt = (time.perf_counter() - t0) / (len(path) - 1)
        q = np.array(qs)
        wrist, _ = arm.forward(q)
        tracking[name] = (path, wrist, q, statuses)
        lowest_tracked_swivel[name] = min(swivels)
        print(
            f"{name:6s} {dt * 1e6:8.0f} us/frame, max FK error {np.abs(wrist - path).max():.1e} m, "
            f"largest joint step {np.abs(np.diff(q, axis=0)).max():.3f} rad, "
            f"swivel {min(swivels):+.2f} .. {max(swivels):+.2f} rad, status {status_counts(np.array(statuses))}"
        )
        # the same path without history: every frame gets the lowest elbow
        free = arm.solve(path)
        print(f"       without previous=: swivel {free.swivel.min():+.2f} .. {free.swivel.max():+.2f} rad")

    # 7. An unreachable target: the wrist goes as far as it can towards it. On a spherical shoulder
    #    that is the point at full reach on the shoulder-target line; an offset shoulder reaches past
    #    its idealised reach (arm.reach), and stops where no joint motion brings the wrist closer.
    print("\n== 5. A target out of reach")
    clamped: dict[str, kr.ArmSolution] = {}
    for name in ("human", "talos"):
        arm = arms[name]
        direction = np.array([0.6, 0.3, -0.2]) / np.linalg.norm([0.6, 0.3, -0.2])
        far = arm.shoulder + 1.5 * arm.reach[1] * direction
        sol = arm.solve(far)
        wrist, _ = arm.forward(sol.q)
        clamped[name] = sol
        print(
            f"{name:6s} target {np.linalg.norm(far - arm.shoulder):.3f} m from the shoulder -> "
            f"status {sol.status_names()}, reached={bool(sol.reached)}, "
            f"wrist at {np.linalg.norm(sol.wrist - arm.shoulder):.4f} m "
            f"(reach {arm.reach[1]:.4f}), FK of q misses sol.wrist by {np.linalg.norm(wrist - sol.wrist):.0e} m"
        )

    # 8. Full configurations: the arm values written into the robot's q, ready for Pinocchio.
    print("\n== 6. Full configurations")
    talos_robot, talos = robots["talos"], arms["talos"]
    path, _, q_arm, _ = tracking["talos"]
    q_full = talos.configuration(q_arm)  # rest of the body at the arm's reference posture
    data = talos_robot.model.createData()
    pin.framesForwardKinematics(talos_robot.model, data, q_full[10])
    frame_error = float(np.linalg.norm(data.oMf[talos.wrist_frame_id].translation - path[10]))
    print(
        f"talos: q_arm {q_arm.shape} -> q {q_full.shape} (nq = {talos_robot.model.nq}); arm joints at "
        f"q indices {talos.q_index.tolist()}; {talos.wrist_frame} of frame 10 is {frame_error:.0e} m from its target"
    )

    # 9. Checks: these fail if the IK is wrong.
    for name in ("human", "romeo", "icub"):
        assert arms[name].spherical
        assert fk_error[name].max() < EXACT, name
        assert solutions[name].reached.all() and (solutions[name].iterations == 0).all(), name
    talos_sol = solutions["talos"]
    converged = ((talos_sol.status & Status.NOT_CONVERGED) == 0) & talos_sol.reached
    assert not talos.spherical
    assert converged.mean() > 0.999
    assert fk_error["talos"][converged].max() < REFINED
    assert abs(lowest) < 1e-12
    assert (sweep.elbow[:, 2] >= sweep.elbow[psis == 0.0, 2] - 1e-12).all()
    assert np.abs(np.angle(np.exp(1j * (sweep.swivel - psis)))).max() < 1e-9  # the swivel asked for, mod 2 pi
    for name, (path, wrist, q, statuses) in tracking.items():
        assert np.abs(wrist - path).max() < REFINED, name
        assert np.abs(np.diff(q, axis=0)).max() < 0.1, name  # no branch jump
        assert all(s & (Status.CLAMPED | Status.NOT_CONVERGED) == 0 for s in statuses), name
        assert lowest_tracked_swivel[name] > 0.3, name  # previous= kept the raised elbow
    for name, sol in clamped.items():
        assert not bool(sol.reached) and "CLAMPED" in sol.status_names(), name
    assert abs(np.linalg.norm(clamped["human"].wrist - human.shoulder) - human.reach[1]) < 1e-12
    assert frame_error < REFINED
    print("\nAll checks passed.")


if __name__ == "__main__":
    main()
