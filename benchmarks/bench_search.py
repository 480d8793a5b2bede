"""Speed of the feature search (issue 7 §5): one 2-D input against the 10,000-stroke language of cog.

Data: the same real strokes as ``bench_spaces.py`` (CMU 13_26 and the Bandai-Namco clips of
``../shared/data``, retargeted onto cog's torso-arm chain at four arm scalings, the first 10,000 valid
zero-acceleration strokes; ``GesturalLanguage.from_vectors`` at ε = ζ = 0.02 rad). Inputs: 1-s windows of
the right wrist's frontal-plane path (body frame y, z) of real clips.

Measured per input, for the default :class:`SearchParams` (whole chain and its two halves, both arms,
links, activation 0.6 rad, at most 1,500 primitives per space and side) and for all 15 spaces: the time of
``search`` (activation, batch forward kinematics of every candidate at 32 samples, normalisation, F,
heuristics) *cold* (the first search from a state: every candidate activated and projected) and *warm* (a
later search from the same state, e.g. the robot at rest at neutral: the projections are cached, keyed by
the state), and of ``mimic`` (search plus the response trajectory); how many primitives were projected.
Goal: at most 50 ms per search. Run: ``python benchmarks/bench_search.py [--inputs 20]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _spaces_data as sd
from bench_spaces import N_STROKES, SEGMENTER, SHARES, machine

import kinretarget as kr
from kinretarget.spaces import GesturalLanguage, LanguageParams, chain_limits, encode, segment, spline_range
from kinretarget.spaces.search import FeatureSearch, SearchParams, _candidates, _searched

GOAL = 0.050  # [s]


def language_10k(cog: kr.Robot) -> GesturalLanguage:
    files = [sd.cmu_file()] + [(f, "bandai") for f in sd.bandai_files()]
    trajectories = []
    for share in SHARES:
        trajectories += sd.cached_trajectories(files, cog, reach_share=share, verbose=True)
    strokes = segment(trajectories, sd.CHAIN, SEGMENTER)
    M = encode(trajectories, sd.CHAIN, strokes, 5)
    lower, upper = chain_limits(cog, sd.CHAIN)
    lo, hi = spline_range(M, 5)
    valid = ((lo >= lower - 1e-9) & (hi <= upper + 1e-9)).all(axis=1)
    keep = valid & (np.cumsum(valid) <= N_STROKES)
    params = LanguageParams(epsilon=0.02, zeta=0.02, segmenter=SEGMENTER)
    return GesturalLanguage.from_vectors(
        M[keep], sd.CHAIN, grouping=sd.GROUPING, params=params, limits=cog, strokes=strokes.select(keep)
    )


def inputs(n: int) -> list[np.ndarray]:
    files = [sd.cmu_file()] + [(f, "bandai") for f in sd.bandai_files()[::7]]
    out = []
    for path, preset in files:
        demo = sd.read_clip(path, preset).resample(30)
        yz = demo.in_body_frame("right_wrist")[:, 1:]
        for start in range(0, yz.shape[0] - 30, 45):
            out.append(yz[start : start + 30])
            if len(out) == n:
                return out
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--inputs", type=int, default=20, help="number of real 2-D inputs timed")
    args = parser.parse_args()
    print(f"machine: {machine()}")
    cog = kr.load_robot("cog")
    t0 = time.perf_counter()
    language = language_10k(cog)
    print(
        f"language: {language.n_strokes} strokes x {len(language.hierarchy)} spaces in {time.perf_counter() - t0:.1f} s"
    )
    paths = inputs(args.inputs)
    q = cog.q_neutral
    FeatureSearch(language, cog).search(paths[0], q)  # compile and import outside the clock
    all_spaces = SearchParams(spaces=language.hierarchy.names)
    for label, params in (("default (3 spaces)", SearchParams()), ("all 15 spaces", all_spaces)):
        n_cand = sum(
            _candidates(
                language, s, q[[cog.model.joints[cog.model.getJointId(j)].idx_q for j in sd.CHAIN]], params
            ).vectors.shape[0]
            for s in _searched(language, params)
        )
        cold, times, mtimes, Fs = [], [], [], []
        for p in paths:
            fresh = FeatureSearch(language, cog)  # cold: activation and projection of every candidate
            t1 = time.perf_counter()
            fresh.search(p, q, params)
            cold.append(time.perf_counter() - t1)
        searcher = FeatureSearch(language, cog)
        searcher.search(paths[0], q, params)
        for p in paths:  # warm: one searcher, the projections at this state kept (the robot at rest, at neutral)
            t1 = time.perf_counter()
            best = searcher.search(p, q, params)[0][0]
            times.append(time.perf_counter() - t1)
            t1 = time.perf_counter()
            searcher.mimic(p, q, params)
            mtimes.append(time.perf_counter() - t1)
            Fs.append(best.F)
        med = float(np.median(times))
        med_cold = float(np.median(cold))
        print(
            f"  {label:20} {n_cand:6} primitives per side; search cold median {1000 * float(np.median(cold)):.1f} ms, "
            f"warm median {1000 * med:.1f} ms (max {1000 * max(times):.1f} ms), mimic warm median "
            f"{1000 * float(np.median(mtimes)):.1f} ms over {len(paths)} real inputs; best F median "
            f"{np.median(Fs):.3f}; goal <= {1000 * GOAL:.0f} ms: cold {'met' if med_cold <= GOAL else 'MISSED'}, "
            f"warm {'met' if med <= GOAL else 'MISSED'}"
        )


if __name__ == "__main__":
    main()
