"""The analyses of 004 Chapter 5 on our real data (issue 7 §4): numbers and plots for docs/spaces_analyses.md.

Data: the CMU clip 13_26 and the Bandai-Namco clips of ``../shared/data`` (read-only), retargeted onto
cog's torso-arm chain by ``_spaces_data.py`` (both arms, the left one mirrored onto the right chain), cached.

1. Roots per kinematic space against ε (Fig. 5-7): the 10,000-stroke language of ``bench_spaces.py``
   built at ε = ζ = 0.005 ... 0.1 rad.
2. Convergence on a homogeneous subset (Fig. 5-9): the strokes of every ``wave-right-hand`` clip (all
   styles, both arms mirrored onto the right), the roots of J(1:8), J(4:8), J(1:3) as the strokes are added.
3. PCA normalised reconstruction error against components (Fig. 5-4, eq. 2.5) on the 10,000 strokes.
4. LLE against PCA topological error (Fig. 5-5, eq. 5.1) on 500 strokes, 10 dimensions.
5. Mimicry of held-out hand paths (Fig. 5-12, 5-14): a language built on CMU + Bandai data set 1 only;
   the inputs are 0.6-s right-wrist paths (body frame y, z, at the clip's highest window) of 12 data set 2
   clips (6 gestures x 2 styles), never seen by the language; F of the plan and of the PyBullet execution
   (``PositionControl``, fixed base).
6. Sequences: 3-s paths of the same clips answered by one primitive (``FeatureSearch.mimic``) and by a
   sequence (``mimic_sequence``, default cutting and beam), both judged by F over the whole path, planned
   and executed.

Run: ``python benchmarks/spaces_analyses.py [--out docs/figures]`` (about 2 minutes).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _spaces_data as sd
from bench_search import language_10k

import kinretarget as kr
from kinretarget.collision import SelfCollision
from kinretarget.sim import PositionControl, Simulation, execute
from kinretarget.spaces import (
    FeatureSearch,
    GesturalLanguage,
    LanguageParams,
    ZeroAcceleration,
    lle_vs_pca,
    mimic_sequence,
    pca_reconstruction_error,
)
from kinretarget.spaces.curves import normalise, project_path, time_normalise
from kinretarget.viz import save_figure

SEGMENTER = ZeroAcceleration(1.0)
EPSILONS = (0.005, 0.01, 0.02, 0.05, 0.1)
HELD_OUT = [
    (g, s)
    for g in (
        "wave-right-hand",
        "raise-up-right-hand",
        "wave-both-hands",
        "raise-up-both-hands",
        "raise-up-left-hand",
        "wave-left-hand",
    )
    for s in ("active", "feminine")
]


def held_out_path(path: Path, seconds: float = 0.6) -> np.ndarray:
    demo = sd.read_clip(path, "bandai").resample(30)
    yz = demo.in_body_frame("right_wrist")[:, 1:]
    n = min(int(seconds * 30), yz.shape[0])
    height = np.convolve(yz[:, 1], np.ones(n) / n, mode="valid")
    start = int(np.argmax(height))
    return yz[start : start + n]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(sd.ROOT / "docs" / "figures"), help="folder for the PNGs")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cog = kr.load_robot("cog")
    if not sd.bandai_files():
        raise SystemExit(f"the analyses need the Bandai clips at {sd.BANDAI}")
    base = language_10k(cog)
    X, strokes = base.data, base.strokes
    names = base.hierarchy.names

    # 1. roots per space against epsilon (Fig. 5-7)
    roots = {}
    for eps in EPSILONS:
        p = LanguageParams(epsilon=eps, zeta=eps, segmenter=SEGMENTER)
        lang = GesturalLanguage.from_vectors(X, sd.CHAIN, grouping=sd.GROUPING, params=p, limits=cog, strokes=strokes)
        roots[eps] = [r["roots"] for r in lang.summary()]
    print(f"1. roots per space on {base.n_strokes} strokes (rows: eps [rad]; columns: {' '.join(names)})")
    for eps in EPSILONS:
        print(f"   {eps:<6g} " + " ".join(f"{r:6d}" for r in roots[eps]))
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, name in enumerate(names):
        if name in ("J(1:8)", "J(4:8)", "J(1:3)", "J(4:6)", "J(7:8)", "J(4:4)", "J(1:1)"):
            ax.plot(EPSILONS, [roots[e][k] for e in EPSILONS], "o-", label=name)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("ε [rad per dimension]")
    ax.set_ylabel("roots (trees)")
    ax.set_title(f"Roots per kinematic space, {base.n_strokes} strokes (004 Fig. 5-7)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "spaces_roots_vs_epsilon.png", dpi=100)

    # 2. convergence on the wave-right-hand strokes (Fig. 5-9)
    files = [(f, "bandai") for f in sd.bandai_files("*wave-right-hand*.bvh")]
    trajs = sd.cached_trajectories(files, cog)
    p = LanguageParams(epsilon=0.02, zeta=0.02, segmenter=SEGMENTER)
    wave = GesturalLanguage.build(trajs, sd.CHAIN, grouping=sd.GROUPING, params=p, limits=cog)
    rng = np.random.default_rng(0)
    order = rng.permutation(wave.n_strokes)
    sizes = np.unique(np.linspace(20, wave.n_strokes, 12).astype(int))
    conv = {name: [] for name in ("J(1:8)", "J(4:8)", "J(1:3)")}
    for n in sizes:
        sub = GesturalLanguage.from_vectors(wave.data[order[:n]], sd.CHAIN, grouping=sd.GROUPING, params=p, limits=cog)
        for name in conv:
            conv[name].append(int(sub.forest(name).roots.size))
    print(f"2. wave-right-hand: {len(files)} clips, {wave.n_strokes} strokes; roots as strokes are added (eps 0.02):")
    for name, r in conv.items():
        print(f"   {name:7} " + " ".join(f"{n}:{x}" for n, x in zip(sizes, r, strict=True)))
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, r in conv.items():
        ax.plot(sizes, r, "o-", label=name)
    ax.plot(sizes, sizes, ":", color="grey", label="one tree per stroke")
    ax.set_xlabel("strokes")
    ax.set_ylabel("roots")
    ax.set_title("wave-right-hand strokes (004 Fig. 5-9)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "spaces_convergence_wave.png", dpi=100)

    # 3. PCA (Fig. 5-4) and 4. LLE vs PCA (Fig. 5-5)
    varying = X[:, X.std(axis=0) > 0]
    curve = pca_reconstruction_error(varying)
    print(
        f"3. PCA on {X.shape[0]} strokes ({varying.shape[1]} varying dimensions of {X.shape[1]}): "
        f"5 % error at {curve.components_for(0.05)} components, 1 % at {curve.components_for(0.01)}"
    )
    sub = varying[rng.permutation(varying.shape[0])[:500]]
    topo = lle_vs_pca(sub, n_components=10, k=8, lle_neighbours=12)
    print(
        f"4. topological error, 500 strokes, {varying.shape[1]} -> 10 dimensions, k = 8: PCA median "
        f"{np.median(topo.pca):.2f} (mean |1 - e| {np.mean(np.abs(1 - topo.pca)):.2f}), LLE median "
        f"{np.median(topo.lle):.2f} (mean |1 - e| {np.mean(np.abs(1 - topo.lle)):.2f})"
    )
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    axes[0].plot(curve.components, curve.error, "o-", ms=3)
    axes[0].set_xlabel("principal components")
    axes[0].set_ylabel("normalised reconstruction error (eq. 2.5)")
    axes[0].set_title("PCA (004 Fig. 5-4)")
    axes[1].plot(topo.pca, label="PCA")
    axes[1].plot(topo.lle, label="LLE (12 neighbours)")
    axes[1].axhline(1.0, color="grey", ls=":")
    axes[1].set_xlabel("strokes (sorted)")
    axes[1].set_ylabel("topological error (eq. 5.1)")
    axes[1].set_title("LLE vs PCA, 10 dimensions (004 Fig. 5-5)")
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "spaces_pca_lle.png", dpi=100)

    # 5. mimicry of held-out hand paths (Fig. 5-12, 5-14)
    train = [sd.cmu_file()] + [(f, "bandai") for f in sd.BANDAI.glob("dataset-1/*.bvh")]
    lang = GesturalLanguage.build(
        sd.cached_trajectories(sorted(train), cog), sd.CHAIN, grouping=sd.GROUPING, params=p, limits=cog
    )
    print(f"5. mimicry: language of CMU + Bandai data set 1 ({lang.n_strokes} strokes); held-out data set 2 inputs:")
    # responses free of self-collision (convex hulls, which contain the meshes, and no margin: no contact)
    checked = FeatureSearch(lang, cog, collision=SelfCollision.build(cog, margin=0.0))
    rows = []
    fig, axes = plt.subplots(len(HELD_OUT) // 2, 6, figsize=(13, 2.2 * len(HELD_OUT) // 2))
    for i, (gesture, style) in enumerate(HELD_OUT):
        path = held_out_path(sd.BANDAI / "dataset-2" / f"dataset-2_{gesture}_{style}_001.bvh")
        t0 = time.perf_counter()
        r = checked.mimic(path, cog.q_neutral)
        t_mimic = time.perf_counter() - t0
        with Simulation(cog, base="fixed") as sim:
            rep = execute(sim, r.trajectory, PositionControl(), return_to_neutral=False)
        side = r.best.side
        tt = rep.planned.time
        F_plan = r.evaluate(tt, rep.hand_planned[side])
        F_exec = r.evaluate(tt, rep.hand_realised[side])
        rows.append((F_plan, F_exec))
        print(
            f"   {gesture:20} {style:9} -> {r.best.space} {r.best.kind:4} {r.best.index:5} {side:5} "
            f"F plan {F_plan:.3f}  executed {F_exec:.3f}  ({1000 * t_mimic:.0f} ms; {r.skipped} passed over: collide)"
        )
        inside = (tt >= r.interval[0]) & (tt <= r.interval[1])
        curves = [r.input_curve]
        for hand in (rep.hand_planned[side], rep.hand_realised[side]):
            xy = project_path(hand[inside], r.plane)
            curves.append(normalise(time_normalise(xy, r.input_curve.shape[0], tt[inside]))[0])
        for j, (c, label) in enumerate(
            zip(curves, ("input", f"plan {F_plan:.2f}", f"PyBullet {F_exec:.2f}"), strict=True)
        ):
            ax = axes[i // 2, 3 * (i % 2) + j]
            ax.plot(c[:, 0], c[:, 1], "-")
            ax.plot(c[0, 0], c[0, 1], "o", color="tab:green", ms=4)
            ax.set_xlim(-1.1, 1.1)
            ax.set_ylim(-1.1, 1.1)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{gesture} {style}\n{label}" if j == 0 else label, fontsize=7)
    F = np.array(rows)
    print(
        f"   mean F: plan {F[:, 0].mean():.3f}, executed {F[:, 1].mean():.3f}; median plan {np.median(F[:, 0]):.3f}, "
        f"executed {np.median(F[:, 1]):.3f}"
    )
    fig.tight_layout()
    save_figure(fig, out / "spaces_mimicry.png", dpi=90)

    # 6. longer held-out paths: one primitive against a sequence (kinretarget.spaces.sequence)
    print("6. 3-s held-out paths: one primitive for the whole path against a sequence, F over the whole path:")
    searcher = checked
    rows = []
    for gesture, style in HELD_OUT:
        path = held_out_path(sd.BANDAI / "dataset-2" / f"dataset-2_{gesture}_{style}_001.bvh", seconds=3.0)
        one = searcher.mimic(path, cog.q_neutral)
        t0 = time.perf_counter()
        seq = mimic_sequence(searcher, path, cog.q_neutral)
        t_seq = time.perf_counter() - t0
        with Simulation(cog, base="fixed") as sim:
            rep_one = execute(sim, one.trajectory, PositionControl(), return_to_neutral=False)
            rep_seq = execute(sim, seq.trajectory, PositionControl(), return_to_neutral=False)
        F1 = one.evaluate(rep_one.planned.time, rep_one.hand_planned[one.best.side])
        F1x = one.evaluate(rep_one.planned.time, rep_one.hand_realised[one.best.side])
        Fs = seq.evaluate(rep_seq.planned.time, rep_seq.hand_planned)
        Fsx = seq.evaluate(rep_seq.planned.time, rep_seq.hand_realised)
        rows.append((len(seq.pieces), F1, F1x, Fs, Fsx))
        print(
            f"   {gesture:20} {style:9} {len(seq.pieces)} pieces: one primitive F plan {F1:.3f} executed {F1x:.3f}; "
            f"sequence F plan {Fs:.3f} executed {Fsx:.3f} ({1000 * t_seq:.0f} ms)"
        )
    R = np.array(rows)
    print(
        f"   median F: one primitive {np.median(R[:, 1]):.3f} planned, {np.median(R[:, 2]):.3f} executed; sequence "
        f"{np.median(R[:, 3]):.3f} planned, {np.median(R[:, 4]):.3f} executed; the sequence is better in "
        f"{int((R[:, 3] < R[:, 1]).sum())} of {len(R)} (planned), {int((R[:, 4] < R[:, 2]).sum())} (executed)"
    )
    print(f"figures in {out}")


if __name__ == "__main__":
    main()
