"""Speed of the arm self-collision checker against Pinocchio's computeCollisions over all pairs, in one run.

For talos, hoap and human (``--robots`` to change), over 1000 random in-limit configurations (every
one-dof joint uniform within its limits, the base at the neutral posture), prints per configuration:

- ``SelfCollision.in_collision`` (both arms, stops at the first hit), ``arm_in_collision("left")`` and
  ``in_collision_batch`` (Pinocchio's broad-phase pool on every core), in each shape mode (MESH, CONVEX,
  CAPSULE) at the spec's margin, with the number of pairs checked;
- the baseline: ``pinocchio.computeCollisions`` on the model's whole collision geometry with every pair
  (``addAllCollisionPairs``) minus the SRDF's ``disable_collisions`` pairs (``removeCollisionPairs``),
  same margin, every pair evaluated (``stop_at_first_collision=False``: with all pairs the adjacent links
  touch at almost every posture, so stopping at the first hit would measure nothing);
- the ratio baseline / checker.

Run: ``python benchmarks/bench_collision.py [--n 1000] [--robots talos hoap human]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import pinocchio as pin

import kinretarget as kr
from kinretarget.collision import SelfCollision, Shapes, sample_configurations


def per_config(fn: object, Q: np.ndarray, repeats: int = 3) -> float:
    """Best-of-``repeats`` time per configuration [us] of ``fn(q)`` over the rows of ``Q``."""
    assert callable(fn)
    fn(Q[0])  # warm up outside the clock
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for q in Q:
            fn(q)
        best = min(best, time.perf_counter() - t0)
    return best / len(Q) * 1e6


def baseline(robot: kr.Robot, margin: float) -> tuple[pin.GeometryModel, pin.GeometryData]:
    geom = robot.collision_model.copy()
    geom.addAllCollisionPairs()
    if robot.spec.collision.srdf:
        pin.removeCollisionPairs(robot.model, geom, str(robot.spec.resolve(robot.spec.collision.srdf)))
    geom_data = geom.createData()
    for request in geom_data.collisionRequests:
        request.security_margin = margin
    return geom, geom_data


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, default=1000, help="random configurations per robot")
    parser.add_argument("--robots", nargs="+", default=["talos", "hoap", "human"])
    args = parser.parse_args()
    print(
        f"{platform.processor() or 'CPU'}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"pinocchio {pin.__version__}; {args.n} random in-limit configurations per robot; times in us per "
        "configuration (best of 3)"
    )
    for name in args.robots:
        robot = kr.load_robot(name)
        Q = sample_configurations(robot, args.n, seed=2024)
        margin = robot.spec.collision.margin
        geom, geom_data = baseline(robot, margin)
        data = robot.model.createData()
        t_base = per_config(
            lambda q, m=robot.model, g=geom, gd=geom_data, d=data: pin.computeCollisions(m, d, g, gd, q, False), Q
        )
        print(
            f"\n{name}: {geom.ngeoms} geometries, margin {margin * 1000:g} mm; baseline computeCollisions over "
            f"{len(geom.collisionPairs)} pairs (all minus SRDF): {t_base:8.1f} us"
        )
        print(
            f"  {'mode':8s} {'pairs':>5s} {'in_collision':>12s} {'ratio':>7s} {'arm_left':>9s} {'batch':>7s} "
            f"{'ratio':>7s} {'colliding':>9s} {'build [s]':>9s}"
        )
        for shapes in Shapes:
            t0 = time.perf_counter()
            checker = SelfCollision.build(robot, shapes)
            t_build = time.perf_counter() - t0
            t_single = per_config(checker.in_collision, Q)
            t_arm = per_config(lambda q, c=checker: c.arm_in_collision("left", q), Q)
            checker.in_collision_batch(Q[:10])
            t0 = time.perf_counter()
            hits = checker.in_collision_batch(Q)
            t_batch = (time.perf_counter() - t0) / len(Q) * 1e6
            print(
                f"  {shapes.name:8s} {len(checker.pairs()):5d} {t_single:12.1f} {t_base / t_single:6.1f}x "
                f"{t_arm:9.1f} {t_batch:7.1f} {t_base / t_batch:6.1f}x {hits.mean():9.1%} {t_build:9.2f}"
            )


if __name__ == "__main__":
    main()
