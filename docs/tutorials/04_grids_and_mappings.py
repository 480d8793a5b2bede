"""Where hands can go: reachable-space grids, and the uniform / non-uniform scale mappings (003 §4.4).

Seed 003 relates a demonstrator's hand to an imitator's hand through three-dimensional grids, one per
hand: each quantises the space the hand can reach (Fig. 5b-c), and a look-up table relates demonstrator
cells to imitator cells, many to one. Two mappings build that relation: the uniform scale mapping (USM)
scales by the ratio of the stretched arms; the non-uniform scale mapping (NUSM) relates the *shapes* of
the two reachable spaces, which is what the seed used for its HOAP robot (Fig. 7).

This tutorial builds the grids of the human demonstrator model and of the HOAP-like robot from their
body models (joint limits and self-collision), maps the bundled CMU clip (13_26, "direct traffic,
wave") onto the robot with both mappings, and draws three figures:

- ``reach_grids.png``: slices through the shoulder of both grids (like 003 Fig. 5b-c);
- ``usm_nusm.png``: the right hand's path, demonstrator and imitator, with USM and NUSM (like Fig. 7);
- ``nusm_tables.png``: what NUSM relates: per direction the polar and radial reach of both arms.

Run it with an output folder (grids are cached in the user's cache directory, or ``$KINRETARGET_CACHE``):

    python docs/tutorials/04_grids_and_mappings.py [OUT_DIR]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import kinretarget as kr
from kinretarget.grids import LookupTable, NonUniformScaleMapping, ReachGrid, load_pair, mapping, reach_grid
from kinretarget.io.bvh import read_bvh
from kinretarget.viz import save_figure

CLIP = Path(__file__).resolve().parents[2] / "kinretarget" / "data" / "cmu_13_26.bvh"
JOINTS = {"left": ("LeftArm", "LeftForeArm", "LeftHand"), "right": ("RightArm", "RightForeArm", "RightHand")}


def shoulder_frame_wrists(path: Path, arm_length: float) -> dict[str, np.ndarray]:
    """The CMU clip's wrists in each shoulder frame [m] (z up, y along the shoulder line, x forward).

    The file is y up in CMU units; each arm is scaled so that its median length is ``arm_length``.
    Frame 0 of a CMU file is a calibration pose and is dropped.
    """
    motion = read_bvh(path)
    P = motion.positions()[1:]
    up = np.array([0.0, 1.0, 0.0])
    lateral = P[:, motion.index("LeftArm")] - P[:, motion.index("RightArm")]
    lateral -= (lateral @ up)[:, None] * up
    y = lateral / np.linalg.norm(lateral, axis=1, keepdims=True)
    R_frame_file = np.stack([np.cross(y, up), y, np.broadcast_to(up, y.shape)], axis=1)
    out = {}
    for side, (s, e, w) in JOINTS.items():
        S, E, W = (P[:, motion.index(n)] for n in (s, e, w))
        length = float(np.median(np.linalg.norm(E - S, axis=1) + np.linalg.norm(W - E, axis=1)))
        out[side] = arm_length / length * np.einsum("fij,fj->fi", R_frame_file, W - S)
    return out


def save(fig: plt.Figure, out_dir: Path, name: str) -> Path:
    """Write a figure atomically (temporary file, then rename): never a half-written PNG."""
    out = save_figure(fig, out_dir / name, dpi=100)
    print(f"figure written to {out}")
    return out


def slice_image(grid: ReachGrid, axis: int) -> tuple[np.ndarray, list[float]]:
    """The grid's slice through the shoulder across ``axis``, as an image with its extent [m]."""
    sl = np.take(grid.reachable, grid.shape[axis] // 2, axis=axis)  # the shoulder sits at the middle cell
    other = [a for a in range(3) if a != axis]
    lo = grid.origin[other]
    hi = lo + np.asarray(grid.shape)[other] * grid.resolution
    return sl.T, [lo[0], hi[0], lo[1], hi[1]]


def silhouette(grid: ReachGrid, axis: int) -> tuple[np.ndarray, list[float]]:
    """The grid's reachable cells projected along ``axis`` (any cell on the line reachable)."""
    proj = grid.reachable.any(axis=axis)
    other = [a for a in range(3) if a != axis]
    lo = grid.origin[other]
    hi = lo + np.asarray(grid.shape)[other] * grid.resolution
    return proj.T, [lo[0], hi[0], lo[1], hi[1]]


def main(out_dir: Path) -> list[Path]:
    pair = load_pair("human", "hoap")
    human, hoap = kr.load_robot("human"), kr.load_robot("hoap")

    # 1. the grids, built from the body models (or loaded from the cache)
    grids: dict[tuple[str, str], ReachGrid] = {}
    for robot, spec in ((human, pair.demonstrator_grid), (hoap, pair.imitator_grid)):
        for side in ("left", "right"):
            t0 = time.perf_counter()
            g = reach_grid(robot, side, spec, progress=False)
            grids[(robot.name, side)] = g
            print(f"{g}  [{time.perf_counter() - t0:.1f} s]")

    # 2. the clip in the shoulder frames, at the human model's arm length (the demonstrator grid's body)
    arm = human.arms["left"]
    wrists = shoulder_frame_wrists(CLIP, arm.upper_arm_length + arm.forearm_length)
    print(f"CMU 13_26: {len(wrists['left'])} frames")
    mapped = {}
    for side in ("left", "right"):
        demo, imit = grids[("human", side)], grids[("hoap", side)]
        for name in ("usm", "nusm"):
            m = mapping(name, demo, imit, pair.nusm if name == "nusm" else None)
            mapped[(name, side)] = out = m.map(wrists[side])
            print(f"  {side:5s} {name.upper():4s}: {out.inside_share:6.1%} of the frames inside the reach")
    nusm = mapping("nusm", grids[("human", "right")], grids[("hoap", "right")], pair.nusm)
    assert isinstance(nusm, NonUniformScaleMapping)
    table = LookupTable.build(nusm)
    via_table = table.lookup(wrists["right"])
    gap = np.linalg.norm(via_table.p_shoulder - mapped[("nusm", "right")].p_shoulder, axis=1) / table.imit_resolution
    print(
        f"look-up table: {table}; its targets differ from the direct NUSM's by {gap.mean():.1f} imitator cells "
        f"on average (a {table.demo_resolution * 100:g} cm demonstrator cell spans several imitator cells)"
    )

    # 3. figure: slices through the shoulder (003 Fig. 5b-c)
    fig, axes = plt.subplots(2, 3, figsize=(12, 8))
    views = [(0, "front (y-z), x = 0", "y [m]", "z [m]"), (1, "side (x-z), y = 0", "x [m]", "z [m]"),
             (2, "top (x-y), z = 0", "x [m]", "y [m]")]  # fmt: skip
    for row, name in enumerate(("human", "hoap")):
        g = grids[(name, "left")]
        for col, (axis, title, xl, yl) in enumerate(views):
            img, extent = slice_image(g, axis)
            ax = axes[row, col]
            ax.imshow(img, origin="lower", extent=extent, cmap="Greens", vmin=0, vmax=1.4, interpolation="nearest")
            ax.plot(0, 0, "k+", ms=10)
            ax.set_title(f"{name} left arm: {title}", fontsize=9)
            ax.set_xlabel(xl)
            ax.set_ylabel(yl)
    fig.suptitle(f"reachable cells through the shoulder: human {grids[('human', 'left')].resolution * 100:g} cm, "
                 f"hoap {grids[('hoap', 'left')].resolution * 1000:g} mm cells")  # fmt: skip
    fig.tight_layout()
    outs = [save(fig, out_dir, "reach_grids.png")]

    # 4. figure: the right hand's path, demonstrator and imitator, USM and NUSM (003 Fig. 7)
    side = "right"
    p_demo = wrists[side]
    fig, axes = plt.subplots(2, 3, figsize=(13, 8.5))
    for row, (axis, xi, yi, xl) in enumerate(((0, 1, 2, "y [m]"), (1, 0, 2, "x [m]"))):
        panels = [
            ("demonstrator (human model)", grids[("human", side)], p_demo, None),
            ("USM on hoap", grids[("hoap", side)], mapped[("usm", side)].p_mapped, mapped[("usm", side)].inside),
            ("NUSM on hoap", grids[("hoap", side)], mapped[("nusm", side)].p_mapped, mapped[("nusm", side)].inside),
        ]
        for col, (title, g, p, inside) in enumerate(panels):
            ax = axes[row, col]
            img, extent = silhouette(g, axis)
            ax.imshow(img, origin="lower", extent=extent, cmap="Greys", vmin=0, vmax=4, interpolation="nearest")
            ax.plot(p[:, xi], p[:, yi], "-", color="tab:blue", lw=0.8)
            if inside is not None and not inside.all():
                ax.plot(p[~inside, xi], p[~inside, yi], ".", color="red", ms=2, label="outside the reach")
                ax.legend(loc="lower left", fontsize=8)
            share = "" if inside is None else f": {inside.mean():.0%} inside"
            ax.set_title(f"{title}{share}", fontsize=9)
            ax.set_xlabel(xl)
            ax.set_ylabel("z [m]")
            ax.set_aspect("equal")
    fig.suptitle("CMU 13_26, right wrist in the shoulder frame; grey: the arm's reachable cells (projection)")
    fig.tight_layout()
    outs.append(save(fig, out_dir, "usm_nusm.png"))

    # 5. figure: the direction tables NUSM relates
    d, i = nusm.demo_table, nusm.imit_table
    fig = plt.figure(figsize=(13, 4.5))
    ax = fig.add_subplot(1, 3, 1, projection="polar")
    ax.plot(np.append(d.alpha, d.alpha[0]), np.degrees(np.append(d.beta_edge, d.beta_edge[0])), label="human")
    ax.plot(np.append(i.alpha, i.alpha[0]), np.degrees(np.append(i.beta_edge, i.beta_edge[0])), label="hoap")
    ax.set_rticks([45, 90, 135, 180])
    ax.set_rlabel_position(-30)
    ax.tick_params(labelsize=7)
    pole = np.round(nusm.pole, 2).tolist()
    ax.set_title(f"how far from the pole {pole} the reached\ndirections extend [deg], per azimuth", fontsize=9, pad=14)
    ax.legend(loc="lower left", fontsize=8)
    for k, (t, name) in enumerate(((d, "human"), (i, "hoap"))):
        ax = fig.add_subplot(1, 3, 2 + k)
        r_out = np.where(t.hit, t.r_out, np.nan)
        im = ax.imshow(r_out.T, origin="lower", aspect="auto", cmap="viridis",
                       extent=[-180, 180, 0, 180])  # fmt: skip
        fig.colorbar(im, ax=ax, label="outer reach r_out [m]")
        ax.set_xlabel("azimuth about the pole [deg]")
        ax.set_ylabel("angle from the pole [deg]")
        ax.set_title(f"{name} right arm: outer reach per direction (white: none)", fontsize=9)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.93))
    outs.append(save(fig, out_dir, "nusm_tables.png"))

    # the outer boundary maps onto the outer boundary where both reach and the direction is kept
    u = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    r_d = grids[("human", side)].reach_along(u).r_out
    r_i = grids[("hoap", side)].reach_along(u).r_out
    r_m = np.linalg.norm(nusm.transform(r_d[:, None] * u), axis=1)
    print(
        f"outer reach down / forward / up: human {np.round(r_d, 3)} m -> {np.round(r_m, 3)} m (hoap {np.round(r_i, 3)})"
    )
    return outs


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="kinretarget_grids_")))
