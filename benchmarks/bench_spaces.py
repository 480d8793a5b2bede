"""Speed of building a gestural language (issue 7 §5): 10,000 real strokes × the 15 spaces of cog's chain.

Data: real motion only. The bundled CMU clip 13_26 and the Bandai-Namco clips of ``../shared/data``
(193 clips, read-only, never copied) are turned into cog trajectories by ``_spaces_data.py`` (torso from
the demonstrator's chest, arms tracked by ``PoseSelector``; both arms, the left one mirrored onto the
right chain), cached in the user's cache folder. One retargeting gives ~3,100 valid zero-acceleration
strokes, so the data set is **augmented with the same clips retargeted at four arm scalings** (the
demonstrator's stretched arm at 0.95, 0.85, 0.75 and 0.65 of cog's reach: four differently sized
demonstrators of the same real motions) and the strokes of all of them are concatenated; the first
10,000 strokes whose decoded motion is inside cog's joint limits are kept. The output says what was used.

Measured:

- the build on those 10,000 strokes (``GesturalLanguage.from_vectors``: validity, Fig. 3-6 clustering in
  all 15 spaces with KD-trees, reconstruction, links, transition graphs), best of ``--repeats``, at
  ε = ζ = 0.005, 0.02 (default) and 0.05 rad; and the end-to-end ``GesturalLanguage.build`` from the
  trajectories (segmentation and encoding included);
- per space: the clustering time, dimension, ε̂ and the number of trees;
- the plain Fig. 3-6 loop (O(N) scan per node, O(N²) per pass) on 500 / 1,000 / 2,000 strokes of the root
  space, against the KD-tree version on the same strokes, with the quadratic extrapolation to 10,000;
- UPGMA (scipy average linkage) on 2,000 and 5,000 strokes of the root space (O(N²) memory);
- ``save`` / ``load`` of the 10,000-stroke language.

Goal: at most 60 s to build on this machine. Run: ``python benchmarks/bench_spaces.py [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from bench_ik import machine

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _spaces_data as sd

import kinretarget as kr
from kinretarget.spaces import (
    Forest,
    GesturalLanguage,
    LanguageParams,
    NearestPairs,
    SpaceHierarchy,
    Upgma,
    ZeroAcceleration,
    chain_limits,
    encode,
    segment,
    spline_range,
)

GOAL = 60.0  # [s]
N_STROKES = 10_000
SHARES = (0.95, 0.85, 0.75, 0.65)
SEGMENTER = ZeroAcceleration(1.0)


def best_of(f: Callable[[], object], repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t0)
    return min(times), out


def plain_fig_3_6(X: np.ndarray, thr: float) -> int:
    """Fig. 3-6 with a full scan per node (vectorised per scan): the merges it makes."""
    V = [x for x in X]
    psi = list(range(len(X)))
    n_merges = 0
    while len(psi) > 1:
        alive = np.ones(len(psi), dtype=bool)
        P = np.array([V[i] for i in psi])
        new = []
        for a in range(len(psi)):
            if not alive[a]:
                continue
            d = np.sqrt(((P - P[a]) ** 2).sum(axis=1))
            d[~alive] = np.inf
            d[a] = np.inf
            j = int(np.argmin(d))
            if d[j] < thr:
                alive[a] = alive[j] = False
                V.append(0.5 * (V[psi[a]] + V[psi[j]]))
                new.append(len(V) - 1)
        if not new:
            break
        n_merges += len(new)
        psi = [p for p, ok in zip(psi, alive, strict=True) if ok] + new
    return n_merges


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="builds per timing (the best is reported)")
    args = parser.parse_args()
    print(f"machine: {machine()}")
    cog = kr.load_robot("cog")
    chain, groups = sd.CHAIN, sd.GROUPING
    hierarchy = SpaceHierarchy.build(chain, groups)
    files = [sd.cmu_file()] + [(f, "bandai") for f in sd.bandai_files()]
    if len(files) == 1:
        print(f"NOTE: no Bandai clips at {sd.BANDAI}: CMU 13_26 only, far fewer than {N_STROKES} strokes")
    t0 = time.perf_counter()
    trajectories = []
    for share in SHARES:
        trajectories += sd.cached_trajectories(files, cog, reach_share=share, verbose=True)
    t_data = time.perf_counter() - t0
    frames = sum(t.n_frames for t in trajectories)
    print(
        f"data: {len(files)} real clips (CMU 13_26 + {len(files) - 1} Bandai-Namco) x 2 arms x {len(SHARES)} arm "
        f"scalings {SHARES} = {len(trajectories)} cog trajectories, {frames} frames at 30 fps "
        f"({frames / 30 / 3600:.2f} h); read or retargeted in {t_data:.1f} s (cached in {sd.cache_dir()})"
    )

    t0 = time.perf_counter()
    strokes = segment(trajectories, chain, SEGMENTER)
    t_seg = time.perf_counter() - t0
    t0 = time.perf_counter()
    M = encode(trajectories, chain, strokes, 5)
    t_enc = time.perf_counter() - t0
    lower, upper = chain_limits(cog, chain)
    lo, hi = spline_range(M, 5)
    valid = ((lo >= lower - 1e-9) & (hi <= upper + 1e-9)).all(axis=1)
    print(
        f"strokes: {SEGMENTER} -> {len(strokes)} strokes ({strokes.n_short} too short, {strokes.n_long} too long) in "
        f"{t_seg:.2f} s; encoded (5 via points, 40-D) in {t_enc:.2f} s; {int(valid.sum())} inside cog's limits"
    )
    keep = valid & (np.cumsum(valid) <= N_STROKES)
    if int(keep.sum()) < N_STROKES:
        print(f"NOTE: only {int(keep.sum())} valid strokes; the build runs on those")
    X, S = M[keep], strokes.select(keep)
    sources = np.unique(S.source)
    print(
        f"augmented data set: {len(S)} strokes from {sources.size} trajectories (all four scalings concatenated), "
        f"{int(S.continues.sum())} continuous pairs\n"
    )

    # warm the compiled kernels
    GesturalLanguage.from_vectors(
        X[:200], chain, grouping=groups, limits=cog, strokes=S.select(np.arange(len(S)) < 200)
    )
    print(
        f"build on {len(S)} strokes x {len(hierarchy)} spaces (GesturalLanguage.from_vectors), best of {args.repeats}:"
    )
    language = None
    for eps in (0.005, 0.02, 0.05):
        params = LanguageParams(epsilon=eps, zeta=eps, segmenter=SEGMENTER)
        t, lang = best_of(
            lambda p=params: GesturalLanguage.from_vectors(X, chain, grouping=groups, params=p, limits=cog, strokes=S),
            args.repeats,
        )
        assert isinstance(lang, GesturalLanguage)
        roots = [r["roots"] for r in lang.summary()]
        print(
            f"  eps = zeta = {eps:<6g} {t:6.2f} s   goal <= {GOAL:.0f} s: {'met' if t <= GOAL else 'MISSED'} "
            f"({GOAL / t:.0f}x margin); trees per space {roots}"
        )
        if eps == 0.02:
            language = lang
    assert language is not None

    print("\nper space at eps = 0.02 (NearestPairs.cluster alone):")
    print(
        f"  {'space':8} {'joints':>6} {'d':>3} {'eps_hat':>8} {'trees':>6} {'height':>6} {'links':>6} {'edges':>6} "
        f"{'time [s]':>9}"
    )
    total = 0.0
    for s, row in zip(hierarchy, language.summary(), strict=True):
        d = s.dimension(5)
        t, forest = best_of(lambda s=s, d=d: NearestPairs().cluster(X[:, s.columns(5)], 0.02 * d), 1)
        total += t
        assert isinstance(forest, Forest)
        print(
            f"  {s.name:8} {s.n_joints:>6} {d:>3} {0.02 * d:>8.3f} {row['roots']:>6} {int(forest.height.max()):>6} "
            f"{row['links']:>6} {row['edges']:>6} {t:>9.3f}"
        )
    print(f"  clustering all 15 spaces: {total:.2f} s")

    t0 = time.perf_counter()
    full = GesturalLanguage.build(
        trajectories, chain, grouping=groups, params=LanguageParams(segmenter=SEGMENTER), limits=cog
    )
    t_full = time.perf_counter() - t0
    print(
        f"\nend to end: GesturalLanguage.build on all {len(trajectories)} trajectories ({full.n_strokes} valid strokes "
        f"of {full.n_strokes + full.n_rejected}; segmentation + encoding + build): {t_full:.2f} s"
    )

    print("\nplain Fig. 3-6 (a full scan per node) vs KD-trees, root space J(1:8), eps = 0.02 (eps_hat = 0.8):")
    root = hierarchy.root
    per_n2 = []
    for n in (500, 1000, 2000):
        Xr = X[:n, root.columns(5)]
        t_plain, merges = best_of(lambda Xr=Xr: plain_fig_3_6(Xr, 0.8), 1)
        t_kd, forest = best_of(lambda Xr=Xr: NearestPairs().cluster(Xr, 0.8), 1)
        assert isinstance(forest, Forest)
        assert merges == forest.n_nodes - forest.n_leaves
        per_n2.append(t_plain / n**2)
        print(f"  N = {n:5d}: plain {t_plain:7.2f} s, KD-trees {t_kd:6.3f} s ({t_plain / t_kd:5.0f}x), {merges} merges")
    t_kd10, _ = best_of(lambda: NearestPairs().cluster(X[:, root.columns(5)], 0.8), 1)
    est = float(np.median(per_n2)) * len(X) ** 2
    print(
        f"  N = {len(X)}: KD-trees {t_kd10:.3f} s; the plain loop extrapolated (N^2): ~{est:.0f} s for this space, "
        f"~{15 * est:.0f} s for 15"
    )

    print("\nUPGMA (scipy average linkage), root space, eps_hat = 0.8:")
    for n in (2000, 5000):
        t_u, forest = best_of(lambda n=n: Upgma().cluster(X[:n, root.columns(5)], 0.8), 1)
        assert isinstance(forest, Forest)
        print(
            f"  N = {n:5d}: {t_u:6.2f} s, {forest.roots.size} trees ({n * (n - 1) // 2 * 8 / 1e6:.0f} MB of distances)"
        )

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "language.npz"
        t_save, _ = best_of(lambda: language.save(path), 1)
        t_load, loaded = best_of(lambda: GesturalLanguage.load(path), 1)
        assert isinstance(loaded, GesturalLanguage)
        same = all(np.array_equal(a.values, b.values) for a, b in zip(language.forests, loaded.forests, strict=True))
        print(
            f"\nfiles: save {t_save:.2f} s, load {t_load:.2f} s (node values recomputed: "
            f"{'bit-identical' if same else 'DIFFERENT'}), {path.stat().st_size / 1e6:.1f} MB"
        )
    sys.stdout.flush()


if __name__ == "__main__":
    main()
