"""Speed of the feature search (issue 7 §5): one 2-D input against the 10,000-stroke language of cog.

Data: the same real strokes as ``bench_spaces.py`` (CMU 13_26 and the Bandai-Namco clips of
``../shared/data``, retargeted onto cog's torso-arm chain at four arm scalings, the first 10,000 valid
zero-acceleration strokes; ``GesturalLanguage.from_vectors`` at ε = ζ = 0.02 rad). Inputs: 1-s windows of
the right wrist's frontal-plane path (body frame y, z) of real clips.

Measured per input, for the default :class:`SearchParams` (whole chain and its two halves, both arms,
links, activation 0.6 rad, at most 1,500 primitives per space and side) and for all 15 spaces, the time of
``FeatureSearch.search`` (activation, decoding and forward kinematics of every candidate at 32 samples,
projection, normalisation, F, heuristics):

- *cold, fresh*: a new ``FeatureSearch`` per input, searching from neutral (nothing kept);
- *cold, new state*: one ``FeatureSearch``, each input searched from another real state (the end of a
  real stroke, where the robot stands after a gesture): every candidate activated and projected anew;
- *warm*: a later search from the same state (the projections are kept, keyed by the state);

and ``mimic`` (search plus the response trajectory, checked for self-collision: convex hulls, no
margin). Baseline in the same run: the same projection done
with Pinocchio (``framesForwardKinematics`` per sample of every candidate), timed on a subset and scaled
to the candidates of one search. Goal: at most 50 ms per search.
Run: ``python benchmarks/bench_search.py [--inputs 20]``.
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
from kinretarget.collision import SelfCollision
from kinretarget.spaces import GesturalLanguage, LanguageParams, chain_limits, encode, segment, spline_range
from kinretarget.spaces.activation import SearchParams
from kinretarget.spaces.chains import mirror_signs
from kinretarget.spaces.encode import decode
from kinretarget.spaces.search import FeatureSearch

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


def end_states(language: GesturalLanguage, cog: kr.Robot, n: int) -> list[np.ndarray]:
    """Configurations where real strokes end (chain joints of the right arm, the rest at neutral)."""
    k = language.params.n_via
    idx = [cog.model.joints[cog.model.getJointId(j)].idx_q for j in language.hierarchy.chain]
    rows = np.linspace(0, language.n_strokes - 1, n).astype(int)
    out = []
    for r in rows:
        q = cog.q_neutral.copy()
        q[idx] = language.data[r, k - 1 :: k]
        out.append(q)
    return out


def pinocchio_seconds_per_candidate(language: GesturalLanguage, cog: kr.Robot, q: np.ndarray, n: int = 60) -> float:
    """Baseline: one candidate's projection through Pinocchio's forward kinematics, sample by sample [s]."""
    import pinocchio as pin

    searcher = FeatureSearch(language, cog)
    _, name, cand, _, _ = searcher.candidates(q, SearchParams(sides=("left",)))[0]  # the root space, mirrored
    s = language.space(name)
    chain, signs = mirror_signs(cog, language.hierarchy.chain)
    idx = [cog.model.joints[cog.model.getJointId(j)].idx_q for j in chain][s.first : s.last + 1]
    frame = cog.arms["left"].wrist_frame_id
    u = np.linspace(0.0, 1.0, SearchParams().n_samples)
    t0 = time.perf_counter()
    for k in range(min(n, cand.vectors.shape[0])):
        motion = decode(cand.vectors[k], language.params.n_via, u) * signs[s.first : s.last + 1]
        P = np.empty((u.size, 3))
        for t in range(u.size):
            qt = q.copy()
            qt[idx] = motion[t]
            pin.framesForwardKinematics(cog.model, cog.data, qt)
            P[t] = cog.data.oMf[frame].translation
    return (time.perf_counter() - t0) / min(n, cand.vectors.shape[0])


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
    states = end_states(language, cog, len(paths))
    q = cog.q_neutral
    FeatureSearch(language, cog).search(paths[0], q)  # compile and import outside the clock
    t0 = time.perf_counter()
    FeatureSearch(language, cog).search(paths[0], states[0])
    print(f"first search of a fresh FeatureSearch (arms, kinematics): {1000 * (time.perf_counter() - t0):.1f} ms")
    per_candidate = pinocchio_seconds_per_candidate(language, cog, q)
    checker = SelfCollision.build(cog, margin=0.0)  # convex hulls: no contact
    all_spaces = SearchParams(spaces=language.hierarchy.names)
    for label, params in (("default (3 spaces)", SearchParams()), ("all 15 spaces", all_spaces)):
        n_cand = sum(c.vectors.shape[0] for *_, c, _, _ in FeatureSearch(language, cog).candidates(q, params))
        fresh_t, new_t, warm_t, mimic_t, Fs, counts = [], [], [], [], [], []
        for p in paths:
            fresh = FeatureSearch(language, cog)
            t1 = time.perf_counter()
            fresh.search(p, q, params)
            fresh_t.append(time.perf_counter() - t1)
        moving = FeatureSearch(language, cog)
        moving.search(paths[0], q, params)
        for p, state in zip(paths, states, strict=True):  # the robot somewhere new for every input
            t1 = time.perf_counter()
            try:
                moving.search(p, state, params)
            except kr.errors.InvalidInputError:  # nothing activated near this state: not timed
                continue
            new_t.append(time.perf_counter() - t1)
            counts.append(sum(c.vectors.shape[0] for *_, c, _, _ in moving.candidates(state, params)))
        searcher = FeatureSearch(language, cog, collision=checker)
        searcher.mimic(paths[0], q, params)
        skipped = []
        for p in paths:  # warm: the projections at this state kept (the robot at rest, at neutral)
            t1 = time.perf_counter()
            best = searcher.search(p, q, params)[0][0]
            warm_t.append(time.perf_counter() - t1)
            t1 = time.perf_counter()
            skipped.append(searcher.mimic(p, q, params).skipped)
            mimic_t.append(time.perf_counter() - t1)
            Fs.append(best.F)
        fresh_med, new_med, warm_med = (1000 * float(np.median(x)) for x in (fresh_t, new_t, warm_t))
        pin_ms = 1000 * per_candidate * n_cand
        print(f"  {label}: {n_cand} primitives at neutral (both arms), {np.median(counts):.0f} at the other states")
        print(
            f"    cold, fresh       median {fresh_med:6.1f} ms (max {1000 * max(fresh_t):.1f})   "
            f"Pinocchio projection of the same primitives {pin_ms:.0f} ms: {pin_ms / fresh_med:.0f}x"
        )
        print(
            f"    cold, new state   median {new_med:6.1f} ms (max {1000 * max(new_t):.1f}) "
            f"over {len(new_t)} real states"
        )
        print(
            f"    warm              median {warm_med:6.1f} ms (max {1000 * max(warm_t):.1f}); mimic warm, "
            f"self-collision checked, median {1000 * float(np.median(mimic_t)):.1f} ms (max "
            f"{1000 * max(mimic_t):.1f}; {sum(skipped)} colliding answers passed over); "
            f"best F median {np.median(Fs):.3f}"
        )
        verdict = " ".join(
            f"{name} {'met' if v <= 1000 * GOAL else 'MISSED'}"
            for name, v in (("cold/fresh", fresh_med), ("cold/new state", new_med), ("warm", warm_med))
        )
        print(f"    goal <= {1000 * GOAL:.0f} ms: {verdict}")


if __name__ == "__main__":
    main()
