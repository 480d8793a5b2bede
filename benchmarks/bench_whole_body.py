"""Whole-body retargeting beside a GMR-style mink baseline: validity, feet, balance and speed, in one run.

Per robot (g1, talos, romeo; ``--robots``), on the bundled CMU clip (13_26, 3028 frames at 120 fps) and every
Bandai clip in ``../shared/data/mocap/bandai`` (read from there, never copied: CC BY-NC 4.0), each clip is
retargeted by both methods, interleaved clip by clip so that the machine's other load falls on both alike:

- **ours**: :class:`~kinretarget.body.retarget.WholeBodyRetargeter` (arms, legs, ankles, base);
- **mink**: ``_mink_whole_body.py``, GMR's recipe (human keypoints scaled into per-frame targets of the pelvis,
  feet, hands and head, tracked by ``mink.solve_ik`` over every joint and the free base).

Both trajectories are measured by the same code (``_whole_body_metrics.py`` and
:func:`kinretarget.body.balance.balance`) against the SAME stance flags, ours' (``report.targets.stance``; the
baseline does not use stance):

- invalid frames and moves: self-collision under EXACT meshes at zero margin
  (``whole_body_collision(robot, Shapes.MESH, 0.0)``), a move checked at its ends and 4 interior
  configurations (goal 0); frames past a URDF position limit;
- foot skating: horizontal slip of the foot frames between consecutive stance frames [mm per stance frame];
- feet slid on the floor: horizontal travel of a foot frame over the moves in which the foot's lowest point
  is within 2 mm of the floor at both ends and the foot is not in stance at both, per second of clip [mm/s]
  (a sole dragged between two stances; skating measures only the planted foot);
- ground penetration: depth of the lowest point of the feet's collision geometry below z = 0 (goal 0);
- hand and foot position error after scaling, each method against ITS OWN targets: ours' hands against the
  mapped (NUSM) wrist targets of its arms, its ankle frames against ``report.targets.p_world_ankle`` (feet
  locked in stance); mink's wrist and foot frames against its GMR-style targets. Ours is also measured
  against mink's hand and foot targets ("vs mink targets"), carried into ours' world by the two scalings
  (``x -> h_o(t) + (s_o / s_m) (x - h_m(t))``, ``h`` the scaled human hip centre, ``s`` the leg scales):
  that error is mostly the two target definitions' difference (robot vs scaled human hip width, feet locked
  in stance, the reachable-space mapping of the hands), not a tracking error;
- balance: share of the supported frames (a foot in stance) whose centre of mass is inside the support
  polygon, and the smallest margin [mm];
- joint speed: the largest finite-difference joint speed over its URDF velocity limit, and the share of
  moves above a limit;
- speed: frames per second of the retargeting calls only (robot loading, building the retargeters, the
  checkers and the warm-up are excluded): ours ``WholeBodyRetargeter.retarget`` (its report included), mink
  ``human_targets`` plus ``MinkWholeBody.solve``; and the ratio fps(ours) / fps(mink) (goal: ours >= 500 fps
  and >= 10x the baseline);
- the guarantee's least cost: one batched check of every frame ours returns, with ours' own checkers
  (``WholeBodyRetargeter.in_collision``, timed apart from the retargeting), as frames checked per second;
  ``checked fps / mink fps`` caps the ratio of any retargeter that checks each frame it returns once with
  these checkers (it does not count choosing the poses, the moves, the ankles or the report).

Figures are pooled over the clips of each part: the CMU clip; Bandai development (takes 001-002, the takes
the project develops on; all of dataset-1 is take 001-002) and Bandai evaluation (take 003: dataset-2 only).

Run: ``python benchmarks/bench_whole_body.py [--robots g1 talos romeo] [--clips GLOB] [--limit N]
[--repeats N] [--quick] [--json out.json]``. ``--clips`` filters clip names (``cmu_13_26`` and the Bandai
file stems, e.g. ``'dataset-2_wave*'``); ``--limit N`` keeps N clips of each Bandai part, evenly spread;
``--quick``: the CMU clip's first 600 frames and 3 Bandai clips (2 development, 1 evaluation) on the first
robot.
"""

from __future__ import annotations

import argparse
import fnmatch
import hashlib
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numba
import numpy as np
import pinocchio as pin
from _mink_whole_body import MinkWholeBody, WholeBodyTargets, human_targets
from _whole_body_metrics import FootGeometry, PositionTarget, foot_geometry, position_errors, summary
from bench_ik import machine

import kinretarget as kr
from kinretarget.atomic import atomic_write_text
from kinretarget.body.balance import balance
from kinretarget.body.feet import Foot, robot_feet
from kinretarget.body.limbs import whole_body_collision
from kinretarget.body.report import WholeBodyReport
from kinretarget.body.retarget import WholeBodyRetargeter
from kinretarget.collision import SelfCollision
from kinretarget.demonstration import Demonstration
from kinretarget.errors import KinRetargetError
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.retarget import Retargeter
from kinretarget.shapes import Shapes

BANDAI = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap" / "bandai"
CMU_NAME = "cmu_13_26"
PARTS = ("cmu", "dev", "eval")
PART_TITLES = {"cmu": "CMU 13_26", "dev": "Bandai dev 001-002", "eval": "Bandai eval 003"}
METHODS = ("ours", "mink")
SIDES = ("left", "right")
QUICK_FRAMES = 600
WARM_UP_FRAMES = 20
E_Z = np.array([0.0, 0.0, 1.0])


# -- clips ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Clip:
    """One clip to retarget: its name, its part (:data:`PARTS`), its file and how many first frames to keep."""

    name: str
    part: str
    path: Path
    frames: int | None = None

    def read(self) -> Demonstration:
        """The demonstration (its first ``frames`` frames)."""
        demo = read_demonstration(self.path)
        return demo if self.frames is None else demo.slice(0, self.frames)


def bandai_part(stem: str) -> str:
    """``"eval"`` for take 003 (``dataset-N_{content}_{style}_003``), else ``"dev"``."""
    return "eval" if stem.endswith("_003") else "dev"


def _spread(items: list[Path], n: int | None) -> list[Path]:
    """``n`` of ``items`` evenly spread over the list (all of them when ``n`` is ``None`` or large)."""
    if n is None or n >= len(items):
        return items
    if n <= 0:
        return []
    return [items[i] for i in np.unique(np.round(np.linspace(0, len(items) - 1, n)).astype(int))]


def select_clips(data: Path, pattern: str, limit: int | None, quick: bool) -> list[Clip]:
    """The CMU clip and the Bandai clips whose names match ``pattern``, at most ``limit`` per Bandai part."""
    out = [Clip(CMU_NAME, "cmu", bundled_clip(), QUICK_FRAMES if quick else None)]
    out = [c for c in out if fnmatch.fnmatch(c.name, pattern)]
    files = sorted(f for f in data.glob("dataset-*/*.bvh") if fnmatch.fnmatch(f.stem, pattern)) if data.is_dir() else []
    for part, quick_n in (("dev", 2), ("eval", 1)):
        chosen = _spread([f for f in files if bandai_part(f.stem) == part], quick_n if quick else limit)
        out += [Clip(f.stem, part, f) for f in chosen]
    return out


# -- the two methods --------------------------------------------------------------------------------------


@dataclass
class Methods:
    """Both retargeters of one robot and what measures them (built once, untimed)."""

    robot: kr.Robot
    ours: WholeBodyRetargeter
    mink: MinkWholeBody
    checker: SelfCollision
    feet: tuple[FootGeometry, ...]
    soles: dict[str, Foot]
    build_s: dict[str, float]


@dataclass(frozen=True)
class Run:
    """One method's trajectory of one clip: ``Q (T, nq)``, the retargeting call's wall time and its core
    (ours: ``report.seconds``, without the report's final checks; mink: the QP steps alone) [s]."""

    Q: np.ndarray
    seconds: float
    core_seconds: float
    check_seconds: float = math.nan  # ours: one batched check of every returned frame with ours' checkers


def build(name: str) -> Methods:
    """Load the robot and build both methods and the exact checker, timing each build."""
    robot = kr.load_robot(name)
    t0 = time.perf_counter()
    ours = WholeBodyRetargeter(Retargeter(robot, progress=False))
    t1 = time.perf_counter()
    mink = MinkWholeBody(robot)
    t2 = time.perf_counter()
    checker = whole_body_collision(robot, Shapes.MESH, 0.0)
    feet = tuple(foot_geometry(robot, robot.spec.legs[side].foot_frame) for side in SIDES)
    build_s = {"ours": t1 - t0, "mink": t2 - t1, "checker": time.perf_counter() - t2}
    return Methods(robot, ours, mink, checker, feet, robot_feet(robot), build_s)


def warm_up(m: Methods, demo: Demonstration) -> float:
    """Load (or compile) the kernels both methods use, on a few frames; returns the time it took [s]."""
    t0 = time.perf_counter()
    m.ours.arms.warm_up()
    short = demo.slice(0, WARM_UP_FRAMES)
    m.ours.retarget(short)
    m.mink.solve(human_targets(short, m.robot))
    return time.perf_counter() - t0


def run_ours(m: Methods, demo: Demonstration) -> tuple[Run, WholeBodyReport]:
    t0 = time.perf_counter()
    trajectory, report = m.ours.retarget(demo)
    Q = trajectory.configurations(m.robot)
    seconds = time.perf_counter() - t0
    t1 = time.perf_counter()
    m.ours.in_collision(Q)  # the least the guarantee costs: certifying the frames, not choosing them
    return Run(Q, seconds, report.seconds, time.perf_counter() - t1), report


def run_mink(m: Methods, demo: Demonstration) -> tuple[Run, WholeBodyTargets]:
    t0 = time.perf_counter()
    targets = human_targets(demo, m.robot)
    Q = m.mink.solve(targets)
    return Run(Q, time.perf_counter() - t0, m.mink.elapsed_s), targets


def run_both(m: Methods, demo: Demonstration, repeats: int) -> tuple[Run, WholeBodyReport, Run, WholeBodyTargets]:
    """Both methods on one clip, ``repeats`` times interleaved; the trajectories of the first run, the best
    times of all."""
    ours, report = run_ours(m, demo)
    mink, targets = run_mink(m, demo)
    for _ in range(repeats - 1):
        again, _ = run_ours(m, demo)
        ours = Run(
            ours.Q,
            min(ours.seconds, again.seconds),
            min(ours.core_seconds, again.core_seconds),
            min(ours.check_seconds, again.check_seconds),
        )
        again, _ = run_mink(m, demo)
        mink = Run(mink.Q, min(mink.seconds, again.seconds), min(mink.core_seconds, again.core_seconds))
    return ours, report, mink, targets


# -- targets ---------------------------------------------------------------------------------------------


def _carried(robot: kr.Robot, Q: np.ndarray, joint: int, p: np.ndarray) -> np.ndarray:
    """Points ``p (T, 3)`` given in the model frame at the neutral posture, carried by joint ``joint``'s
    motion from there to each configuration of ``Q (T, nq)`` (base at the origin)."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, robot.q_neutral)
    M0_inv = data.oMi[joint].inverse()
    out = np.empty_like(p)
    for t in range(Q.shape[0]):
        q = Q[t].copy()
        q[:7] = robot.q_neutral[:7]
        pin.forwardKinematics(robot.model, data, q)
        out[t] = (data.oMi[joint] * M0_inv).act(p[t])
    return out


def ours_targets(robot: kr.Robot, report: WholeBodyReport, Q: np.ndarray) -> dict[str, PositionTarget]:
    """Ours' own hand targets (the arms' mapped wrist targets, carried by the torso joints that carry the
    arm, placed by the base) and ankle targets."""
    tg = report.targets
    out = {}
    for side in SIDES:
        arm = robot.arms[side]
        parent = int(robot.model.parents[arm.joint_ids[0]])
        p_base = _carried(robot, Q, parent, arm.shoulder + report.arms.p_target[side])
        p_world = tg.p_world_base + np.einsum("tij,tj->ti", tg.R_world_base, p_base)
        out[f"{side}_hand"] = PositionTarget(arm.wrist_frame, p_world)
    for side in SIDES:
        out[f"{side}_foot"] = PositionTarget(robot.spec.legs[side].ankle_frame, tg.p_world_ankle[side])
    return out


def mink_targets_in_ours_world(
    robot: kr.Robot, demo: Demonstration, report: WholeBodyReport, mt: WholeBodyTargets
) -> dict[str, PositionTarget]:
    """mink's hand and foot targets carried into ours' world: ``x -> h_o(t) + (s_o / s_m) (x - h_m(t))``.

    ``h_o``: the human hip centre scaled by ours (the base target before lowering, plus the robot's hip
    centre); ``h_m``: the same point scaled by mink; ``s_o``, ``s_m``: their leg scales. Both scalings are
    similarities of the human's world, so this is exact whatever their origins.
    """
    tg = report.targets
    hips = 0.5 * (demo["left_hip"] + demo["right_hip"])
    c = 0.5 * (robot.legs["left"].shoulder + robot.legs["right"].shoulder)
    h_ours = tg.p_world_base + np.einsum("tij,j->ti", tg.R_world_base, c) + tg.lowered[:, None] * E_Z
    h_mink = mt.leg_scale * hips + mt.ground_offset * E_Z
    k = tg.scale / mt.leg_scale
    out = {}
    for role in (f"{side}_{part}" for part in ("hand", "foot") for side in SIDES):
        p_world = h_ours + k * (mt.p_world[role] - h_mink)
        out[role] = PositionTarget(mt.frames[role].frame, p_world, mt.frames[role].p_frame_point)
    return out


# -- measures ------------------------------------------------------------------------------------------------


def measure(
    m: Methods,
    run: Run,
    stance: np.ndarray,
    dt: float,
    targets: dict[str, PositionTarget],
    cross: dict[str, PositionTarget] | None = None,
) -> dict[str, float]:
    """Every measure of one trajectory (``_whole_body_metrics.summary`` plus balance, the counts pooling
    needs and, with ``cross``, the errors against those other targets as ``<role>_vs_mink_error_*``)."""
    out = summary(
        m.robot, run.Q, checker=m.checker, feet=m.feet, stance=stance, dt=dt, targets=targets, elapsed_s=run.seconds
    )
    out["seconds"], out["core_seconds"] = run.seconds, run.core_seconds
    out["stance_pairs"] = float(np.count_nonzero(stance[1:] & stance[:-1]))
    out["stance_share"] = float(stance.mean())
    out["floor_sliding_mm_per_s"] = out["floor_sliding_mm"] / (len(run.Q) * dt)
    b = balance(m.robot, run.Q, {side: stance[:, i] for i, side in enumerate(SIDES)}, m.soles)
    margin = b.margin[b.supported]
    out["balance_supported_frames"] = float(margin.size)
    out["balance_inside_frames"] = float(np.count_nonzero(margin > 0.0))
    out["balance_min_margin_m"] = float(margin.min()) if margin.size else math.nan
    for role, target in (cross or {}).items():
        e = position_errors(m.robot, run.Q, target.frame, target.p_world_target, target.p_frame_point)
        out[f"{role}_vs_mink_error_mean_m"], out[f"{role}_vs_mink_error_max_m"] = float(e.mean()), float(e.max())
    return out


def measure_clip(m: Methods, clip: Clip, repeats: int) -> dict[str, Any]:
    """Both methods on one clip, measured; ``error`` instead of a method's figures if it failed."""
    demo = clip.read()
    out: dict[str, Any] = {"clip": clip.name, "part": clip.part, "frames": demo.n_frames}
    try:
        ours, report, mink, mt = run_both(m, demo, repeats)
    except (KinRetargetError, ValueError) as exc:
        out["error"] = f"{type(exc).__name__}: {exc}"
        return out
    stance = np.stack([report.targets.stance[side] for side in SIDES], axis=1)
    dt = float(np.median(np.diff(demo.time)))
    cross = mink_targets_in_ours_world(m.robot, demo, report, mt)
    out["ours"] = measure(m, ours, stance, dt, ours_targets(m.robot, report, ours.Q), cross)
    own = report.summary()
    out["ours"]["own_invalid_frames"] = float(own["invalid_frames"])
    out["ours"]["own_penetration_mm"] = float(own["penetration_mm"])
    out["ours"]["held_frames"] = float(own["held_frames"])
    out["ours"]["leg_scale"] = float(report.targets.scale)
    out["ours"]["check_seconds"] = ours.check_seconds
    out["mink"] = measure(m, mink, stance, dt, mt.position_targets())
    out["mink"]["stance_agreement"] = float(np.mean(mt.stance == stance))
    out["mink"]["leg_scale"] = float(mt.leg_scale)
    out["mink"]["qp_steps_per_frame"] = float(m.mink.iterations.mean())
    return out


# -- pooling and printing ----------------------------------------------------------------------------------


_SLID = "floor_sliding_mm_per_s"  # pooled by frames: a clip's seconds are its frames times one dt


def _weighted(rows: list[dict[str, float]], key: str, weight: str) -> float:
    w = np.array([r[weight] for r in rows])
    return float(np.dot([r[key] for r in rows], w) / w.sum()) if w.sum() > 0 else math.nan


def pool(rows: list[dict[str, float]]) -> dict[str, float]:
    """One method's measures pooled over clips: shares and means weighted by frames (moves, stance pairs,
    supported frames), maxima and minima over the clips, fps over the total time."""
    for r in rows:
        r["moves"] = r["frames"] - 1.0
    out = {"clips": float(len(rows)), "frames": float(sum(r["frames"] for r in rows))}
    for key in ("collision_frames_share", "limit_violation_frames_share", "penetration_frames_share", _SLID):
        out[key] = _weighted(rows, key, "frames")
    for key in ("collision_moves_share", "speed_over_limit_moves_share"):
        out[key] = _weighted(rows, key, "moves")
    out["skating_mm_per_stance_frame"] = _weighted(rows, "skating_mm_per_stance_frame", "stance_pairs")
    for key in ("penetration_max_m", "speed_ratio_max", "limit_violation_max"):
        out[key] = max(r[key] for r in rows)
    supported = sum(r["balance_supported_frames"] for r in rows)
    out["balance_inside_share"] = sum(r["balance_inside_frames"] for r in rows) / supported if supported else math.nan
    out["balance_min_margin_m"] = float(np.nanmin([r["balance_min_margin_m"] for r in rows]))
    for limb in ("hand", "foot", "hand_vs_mink", "foot_vs_mink"):
        means = [f"{side}_{limb}_error_mean_m" for side in SIDES]
        if means[0] in rows[0]:
            out[f"{limb}_error_mean_m"] = float(np.mean([_weighted(rows, k, "frames") for k in means]))
            out[f"{limb}_error_max_m"] = max(r[f"{side}_{limb}_error_max_m"] for r in rows for side in SIDES)
    seconds, core = sum(r["seconds"] for r in rows), sum(r["core_seconds"] for r in rows)
    out["seconds"], out["fps"], out["core_fps"] = seconds, out["frames"] / seconds, out["frames"] / core
    if "check_seconds" in rows[0]:
        out["check_fps"] = out["frames"] / sum(r["check_seconds"] for r in rows)
    return out


# label, key, scale, format ("" for a figure only one method has: shown under the other as "-")
ROWS = (
    ("invalid frames, exact meshes [%]", "collision_frames_share", 100.0, "{:.2f}"),
    ("invalid moves, exact meshes [%]", "collision_moves_share", 100.0, "{:.2f}"),
    ("frames past a position limit [%]", "limit_violation_frames_share", 100.0, "{:.2f}"),
    ("foot skating [mm/stance frame]", "skating_mm_per_stance_frame", 1.0, "{:.2f}"),
    ("feet slid on the floor, swing [mm/s]", _SLID, 1.0, "{:.1f}"),
    ("penetration max [mm]", "penetration_max_m", 1000.0, "{:.1f}"),
    ("frames penetrating > 1 mm [%]", "penetration_frames_share", 100.0, "{:.2f}"),
    ("hand error, own targets mean [mm]", "hand_error_mean_m", 1000.0, "{:.1f}"),
    ("hand error, own targets max [mm]", "hand_error_max_m", 1000.0, "{:.0f}"),
    ("foot error, own targets mean [mm]", "foot_error_mean_m", 1000.0, "{:.1f}"),
    ("foot error, own targets max [mm]", "foot_error_max_m", 1000.0, "{:.0f}"),
    ("hand error vs mink targets mean [mm]", "hand_vs_mink_error_mean_m", 1000.0, "{:.1f}"),
    ("foot error vs mink targets mean [mm]", "foot_vs_mink_error_mean_m", 1000.0, "{:.1f}"),
    ("foot error vs mink targets max [mm]", "foot_vs_mink_error_max_m", 1000.0, "{:.0f}"),
    ("balance: CoM inside support [%]", "balance_inside_share", 100.0, "{:.1f}"),
    ("balance: min margin [mm]", "balance_min_margin_m", 1000.0, "{:.0f}"),
    ("max joint speed / URDF limit", "speed_ratio_max", 1.0, "{:.2f}"),
    ("moves over a speed limit [%]", "speed_over_limit_moves_share", 100.0, "{:.2f}"),
    ("frames per second", "fps", 1.0, "{:.0f}"),
    ("frames checked per second (ours' checkers)", "check_fps", 1.0, "{:.0f}"),
)


def table(name: str, pooled: dict[str, dict[str, dict[str, float]]]) -> list[str]:
    """The robot's table: a row per measure, a column per part and method, then the fps ratio."""
    parts = [p for p in PARTS if p in pooled]
    head = f"{name:38}" + "".join(f"{PART_TITLES[p][:19]:>22}" for p in parts)
    sub = f"{'':38}" + "".join(f"{'ours':>11}{'mink':>11}" for _ in parts)
    sizes = [f"{pooled[p]['ours']['clips']:.0f} / {pooled[p]['ours']['frames']:.0f}" for p in parts]
    clips = f"{'clips / frames':38}" + "".join(f"{s:>22}" for s in sizes)
    lines = [head, sub, clips]
    for label, key, scale, fmt in ROWS:
        cells = []
        for p in parts:
            for method in METHODS:
                value = pooled[p][method].get(key)
                cells.append(f"{'-' if value is None else fmt.format(scale * value):>11}")
        lines.append(f"{label:38}" + "".join(cells))
    ratio = "".join(f"{pooled[p]['ours']['fps'] / pooled[p]['mink']['fps']:>21.1f}x" for p in parts)
    lines.append(f"{'fps ratio ours / mink':38}" + ratio)
    # a retargeter that checks each frame it returns once, with these checkers, is at most this fast
    cap = "".join(f"{pooled[p]['ours']['check_fps'] / pooled[p]['mink']['fps']:>21.1f}x" for p in parts)
    lines.append(f"{'ratio cap: checked fps / mink fps':38}" + cap)
    return lines


def bench_robot(name: str, clips: list[Clip], repeats: int) -> dict[str, Any]:
    """Build, warm up, run and measure every clip on one robot; print a line per clip and the table."""
    t0 = time.perf_counter()
    m = build(name)
    warm = warm_up(m, clips[0].read())
    print(
        f"{name}: built ours in {m.build_s['ours']:.1f} s, mink in {m.build_s['mink']:.1f} s, the exact checker "
        f"in {m.build_s['checker']:.1f} s; warm-up {warm:.1f} s (all untimed)",
        flush=True,
    )
    rows = []
    for i, clip in enumerate(clips):
        row = measure_clip(m, clip, repeats)
        rows.append(row)
        if "error" in row:
            print(f"  [{i + 1}/{len(clips)}] {clip.name}: FAILED {row['error']}", flush=True)
            continue
        o, k = row["ours"], row["mink"]
        print(
            f"  [{i + 1}/{len(clips)}] {clip.name:44} {row['frames']:5d} frames  fps ours {o['fps']:6.0f} mink "
            f"{k['fps']:5.0f}  invalid frames ours {o['collision_frames_share']:.1%} mink "
            f"{k['collision_frames_share']:.1%}",
            flush=True,
        )
    pooled = {}
    for part in PARTS:
        done = [r for r in rows if r["part"] == part and "error" not in r]
        if done:
            pooled[part] = {method: pool([r[method] for r in done]) for method in METHODS}
    print("\n" + "\n".join(table(name, pooled)) + "\n", flush=True)
    failed = [r["clip"] for r in rows if "error" in r]
    return {
        "build_s": m.build_s,
        "warm_up_s": warm,
        "wall_s": time.perf_counter() - t0,
        "failed": failed,
        "pooled": pooled,
        "clips": rows,
    }


def source_digest() -> str:
    """A digest of kinretarget's Python sources: the code measured (others may edit it during a run)."""
    root = Path(kr.__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", nargs="+", default=["g1", "talos", "romeo"])
    parser.add_argument("--clips", default="*", help="glob over clip names (cmu_13_26, Bandai file stems)")
    parser.add_argument("--limit", type=int, default=None, help="at most N clips per Bandai part, evenly spread")
    parser.add_argument("--repeats", type=int, default=1, help="time each clip N times, keep the best")
    parser.add_argument("--quick", action="store_true", help="CMU first 600 frames + 3 Bandai clips, one robot")
    parser.add_argument("--data", type=Path, default=BANDAI, help="the Bandai folder (dataset-1, dataset-2)")
    parser.add_argument("--json", type=Path, default=None, help="write every figure and per-clip row here")
    args = parser.parse_args()
    robots = args.robots[:1] if args.quick else args.robots
    clips = select_clips(args.data, args.clips, args.limit, args.quick)
    if not clips:
        parser.error(f"no clip matches {args.clips!r}")
    print(f"machine: {machine()}, numba {numba.__version__} ({numba.get_num_threads()} threads)")
    print(f"load average at the start: {_load()}; kinretarget sources {source_digest()}")
    bandai = "" if args.data.is_dir() else f" ({args.data} absent: CMU clip only)"
    counts = ", ".join(f"{sum(c.part == p for c in clips)} {p}" for p in PARTS)
    print(f"{len(clips)} clips ({counts}){bandai}; robots {' '.join(robots)}; timing: best of {args.repeats}\n")
    results: dict[str, Any] = {
        "machine": machine(),
        "numba_threads": numba.get_num_threads(),
        "load_start": list(os.getloadavg()),
        "sources_start": source_digest(),
        "args": {k: str(v) for k, v in vars(args).items()},
        "robots": {},
    }
    for name in robots:
        results["robots"][name] = bench_robot(name, clips, args.repeats)
        if args.json is not None:
            atomic_write_text(args.json, json.dumps(results, indent=1))
    results["load_end"] = list(os.getloadavg())
    results["sources_end"] = source_digest()
    changed = " (CHANGED during the run)" if results["sources_end"] != results["sources_start"] else ""
    print(f"load average at the end: {_load()}; kinretarget sources {results['sources_end']}{changed}")
    if args.json is not None:
        atomic_write_text(args.json, json.dumps(results, indent=1))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
