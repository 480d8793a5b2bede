"""Speed of online behaviour recognition (issue 6 §4) against dtaidistance's C implementation.

Behaviours: real wrist paths (both arms) of the Bandai-Namco clips in ``../shared/data/mocap/bandai``
(193 clips, read-only, never copied), binned into 2 cm cells and encoded as 003 §5.2 says
(:func:`~kinretarget.recognition.encode_cells`: outliers removed, self-transitions discarded), which gives
the lengths of real encoded behaviours (median ~90, 10-90 % ~40-210 elements). For 200 behaviours the
Bandai clips are completed with stretches of the bundled CMU clip 13_26 encoded the same way; without the
Bandai folder everything comes from the CMU clip (stated in the output).

Measured, for repertoires of 10, 50 and 200 behaviours:

- per-frame update: ``Recognizer.update(frame)`` (validation, the compiled column update of every
  behaviour, confidences) and the bare ``OnlineDtw.update``, streaming a real performance (a clip of
  another style) frame by frame: median and 99th percentile [us];
- batch recognition, one whole observed behaviour against the whole repertoire (full DTW per pair):
  ours (``OnlineDtw.evaluate``: one compiled call), against dtaidistance's C code on the same pairs:
  ``dtw_ndim.distance(..., use_c=True)`` pair by pair, and ``dtw_ndim.distance_matrix_fast`` with a
  one-row ``block`` (serial and OpenMP-parallel); the ``sqeuclidean`` results are checked equal to
  dtaidistance's (sqrt) to 1e-9.

A second per-frame table measures the default for wrist paths (:class:`StyleFeatures`: four feature
groups, arm weights, DTW divided by ``n + m``) on the paths themselves (longer than cells: median ~150).

Goal: at most 1 ms per frame for 50 behaviours on this machine. Run:
``python benchmarks/bench_recognition.py [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from bench_ik import machine
from dtaidistance import dtw_ndim

from kinretarget.io.bvh import read_bvh
from kinretarget.recognition import (
    ConfidenceRule,
    OnlineDtw,
    RawFeatures,
    Recognizer,
    Repertoire,
    encode_cells,
    shoulder_frame_paths,
)

ROOT = Path(__file__).resolve().parents[1]
BANDAI = ROOT.parent / "shared" / "data" / "mocap" / "bandai"
CMU = ROOT / "kinretarget" / "data" / "cmu_13_26.bvh"
RESOLUTION = 0.02  # [m] cell edge of the stand-in grid
SIZES = (10, 50, 200)


def wrist_paths(path: Path, shoulders: tuple[str, str], hands: tuple[str, str], scale: float) -> np.ndarray:
    """``(T, 2, 3)`` wrist paths [m] of a y-up BVH clip in the heading-aligned shoulder frame."""
    bvh = read_bvh(path)
    P = bvh.positions()
    S = P[:, [bvh.index(shoulders[0]), bvh.index(shoulders[1])]]
    W = P[:, [bvh.index(hands[0]), bvh.index(hands[1])]]
    return shoulder_frame_paths(S, W, up=(0.0, 1.0, 0.0), scale=scale)


def cells_of(p: np.ndarray) -> np.ndarray:
    return encode_cells(np.floor(p / RESOLUTION).astype(np.int64), RESOLUTION)


def real_behaviours(
    n: int, encode: Callable[[np.ndarray], np.ndarray] | None = None
) -> tuple[list[tuple[str, np.ndarray]], np.ndarray, str]:
    """``n`` encoded real behaviours, one performance to stream (not among them), and where they came from.

    ``encode``: wrist paths to the sequences compared (default: 2 cm cells); pass ``paths_30hz`` for paths.
    """
    cells_of_ = encode or cells_of
    out: list[tuple[str, np.ndarray]] = []
    performance = None
    files = sorted(BANDAI.glob("dataset-*/*.bvh")) if BANDAI.is_dir() else []
    for f in files:
        seq = cells_of_(wrist_paths(f, ("UpperArm_L", "UpperArm_R"), ("Hand_L", "Hand_R"), 0.01))
        if f.name == "dataset-2_wave-left-hand_normal_002.bvh":
            performance = seq
        else:
            out.append((f.stem, seq))
    n_bandai = len(out)
    cmu = wrist_paths(CMU, ("LeftArm", "RightArm"), ("LeftHand", "RightHand"), 0.056)[::4]  # 30 fps
    k = 0
    while len(out) < n:
        length = (90, 127, 164)[k % 3]  # frames of paths: ~60-150 cells
        start = (53 * k) % (len(cmu) - length)  # overlapping stretches of real motion
        out.append((f"cmu_13_26_{start}_{length}", cells_of_(cmu[start : start + length])))
        k += 1
    if performance is None:
        performance = cells_of_(cmu[30:150])
    where = f"{min(n, n_bandai)} Bandai clips + {max(0, n - n_bandai)} CMU 13_26 stretches"
    return out[:n], performance, where


def paths_30hz(p: np.ndarray) -> np.ndarray:
    """Wrist paths as they are (the Bandai clips are at 30 Hz), for the paths encoding."""
    return p


def default_paths_table(repeats: int) -> None:
    """``Recognizer.update`` with the defaults for wrist paths (features, arm weights, n + m), per frame."""
    print("\nper frame, the default for wrist paths (StyleFeatures: 4 groups, arm weights; DTW / (n + m)):")
    print(f"{'n':>4} {'elements':>9} | {'Recognizer.update [us]':>24} | {'003 raw paths [us]':>20} | goal")
    for n in SIZES:
        chosen, stream, _ = real_behaviours(n, paths_30hz)
        rep = Repertoire("bench", "paths", reach=0.6)
        for name, seq in chosen:
            rep.add(rep.behaviour(name, seq, "real motion capture"))
        rec = Recognizer(rep)
        raw = Recognizer(rep, features=RawFeatures(), normalisation="path", novelty=ConfidenceRule())
        times = {}
        for label, r in (("default", rec), ("raw", raw)):
            t: list[float] = []
            for _ in range(repeats):
                r.reset()
                for frame in stream:
                    t0 = time.perf_counter()
                    r.update(frame)
                    t.append(time.perf_counter() - t0)
            times[label] = (statistics.median(t) * 1e6, float(np.percentile(t, 99)) * 1e6)
        goal = ("met" if times["default"][0] <= 1000 else "MISSED") if n == 50 else ""
        d, r99 = times["default"], times["raw"]
        print(
            f"{n:>4} {sum(len(s) for _, s in chosen):>9} | {f'{d[0]:.1f} (p99 {d[1]:.1f})':>24} | "
            f"{f'{r99[0]:.1f} (p99 {r99[1]:.1f})':>20} | {goal}"
        )


def per_frame(rec: Recognizer, dtw: OnlineDtw, stream: np.ndarray, repeats: int) -> tuple[list[float], list[float]]:
    """Per-frame times [s] of ``Recognizer.update`` and of the bare ``OnlineDtw.update``."""
    t_rec: list[float] = []
    t_dtw: list[float] = []
    for _ in range(repeats):
        rec.reset()
        dtw.reset()
        for frame in stream:
            t0 = time.perf_counter()
            rec.update(frame)
            t1 = time.perf_counter()
            dtw.update(frame)
            t2 = time.perf_counter()
            t_rec.append(t1 - t0)
            t_dtw.append(t2 - t1)
    return t_rec, t_dtw


def best_of(f: object, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()  # type: ignore[operator]
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="passes over the stream / batch timings")
    args = parser.parse_args()
    print(f"machine: {machine()}")
    print(f"behaviours: 2-arm wrist paths binned at {RESOLUTION * 100:.0f} cm, encoded as cells (003 §5.2)")
    every, performance, _ = real_behaviours(max(SIZES))
    # warm the compiled kernels (cache=True keeps them on disk across runs)
    warm = Repertoire("bench", "paths")
    warm.add(warm.behaviour("a", every[0][1]))
    Recognizer(warm).recognize(performance)
    OnlineDtw([every[0][1]], metric="sqeuclidean").evaluate(performance)

    stream = performance
    print(f"stream: {len(stream)} observed elements (dataset-2 wave-left-hand normal 002, not in the repertoire)\n")
    print(
        f"{'n':>4} {'elements':>9} {'lengths (min/med/max)':>22} | {'Recognizer.update [us]':>24} "
        f"{'OnlineDtw.update [us]':>22} | goal"
    )
    rows = []
    for n in SIZES:
        chosen, _, where = real_behaviours(n)
        rep = Repertoire("bench", "cells", grid="bins-2cm", resolution=RESOLUTION)
        for name, seq in chosen:
            rep.add(rep.behaviour(name, seq, "real motion capture"))
        lengths = np.array([len(s) for _, s in chosen])
        t_build = time.perf_counter()
        rec = Recognizer(rep)
        t_build = time.perf_counter() - t_build
        dtw = OnlineDtw(rep.sequences())
        t_rec, t_dtw = per_frame(rec, dtw, stream, args.repeats)
        med_rec, p99_rec = statistics.median(t_rec) * 1e6, float(np.percentile(t_rec, 99)) * 1e6
        med_dtw, p99_dtw = statistics.median(t_dtw) * 1e6, float(np.percentile(t_dtw, 99)) * 1e6
        goal = ("met" if med_rec <= 1000 else "MISSED") if n == 50 else ""
        print(
            f"{n:>4} {lengths.sum():>9} {f'{lengths.min()}/{int(np.median(lengths))}/{lengths.max()}':>22} | "
            f"{f'{med_rec:.1f} (p99 {p99_rec:.1f})':>24} {f'{med_dtw:.1f} (p99 {p99_dtw:.1f})':>22} | {goal}"
        )
        rows.append((n, rep, where, t_build))
    for n, _, where, t_build in rows:
        print(f"  n={n}: {where}; Recognizer built in {t_build * 1e3:.0f} ms (pairwise distances for tau)")
    default_paths_table(args.repeats)

    print(f"\nbatch: one whole observed behaviour (full DTW) against the whole repertoire, best of {args.repeats} [ms]")
    print(
        f"{'n':>4} {'ours eucl':>10} {'ours sq':>9} | {'dtai pairs':>10} {'dtai block':>10} "
        f"{'dtai block par':>14} | {'pairs/ours':>10} {'block/ours':>10} {'par/ours':>9}"
    )
    x = performance
    x6 = np.array(x.reshape(len(x), -1))  # dtaidistance wants writeable C arrays
    for n, rep, _, _ in rows:
        seqs = rep.sequences()
        eu = OnlineDtw(seqs)
        sq = OnlineDtw(seqs, metric="sqeuclidean")
        flat = [np.array(s.reshape(len(s), -1)) for s in seqs]
        series = [x6, *flat]
        block = ((0, 1), (1, n + 1))
        t_eu = best_of(lambda eu=eu: eu.evaluate(x), args.repeats)
        t_sq = best_of(lambda sq=sq: sq.evaluate(x), args.repeats)
        t_pairs = best_of(lambda flat=flat: [dtw_ndim.distance(x6, y, use_c=True) for y in flat], args.repeats)
        t_block = best_of(
            lambda s=series, b=block: dtw_ndim.distance_matrix_fast(s, ndim=6, block=b, parallel=False, compact=True),
            args.repeats,
        )
        t_par = best_of(
            lambda s=series, b=block: dtw_ndim.distance_matrix_fast(s, ndim=6, block=b, parallel=True, compact=True),
            args.repeats,
        )
        ours = np.sqrt(sq.evaluate(x).full)
        theirs = np.array([dtw_ndim.distance(x6, y, use_c=True) for y in flat])
        if not np.allclose(ours, theirs, rtol=1e-9, atol=0):
            raise SystemExit(f"results differ from dtaidistance: max rel {np.max(np.abs(ours / theirs - 1)):.2e}")
        print(
            f"{n:>4} {t_eu * 1e3:>10.2f} {t_sq * 1e3:>9.2f} | {t_pairs * 1e3:>10.2f} {t_block * 1e3:>10.2f} "
            f"{t_par * 1e3:>14.2f} | {t_pairs / t_sq:>10.1f} {t_block / t_sq:>10.1f} {t_par / t_sq:>9.1f}"
        )
    print(
        "\n'ours sq' and dtaidistance compute the same numbers (sqrt of ours equals theirs to 1e-9, checked); "
        "'ours eucl' is the recognizer's default cost (sum of per-arm distances). Ratios are dtaidistance "
        "time / 'ours sq' time."
    )


if __name__ == "__main__":
    main()
