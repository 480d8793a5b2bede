"""Behaviour recognition (003 §5): encodings, DTW against dtaidistance, online recognition, novelty, files."""

from __future__ import annotations

import json
import math
import re
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED
from dtaidistance import dtw_ndim
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.io.bvh import read_bvh
from kinretarget.recognition import (
    Behaviour,
    ConfidenceRule,
    Encoding,
    OnlineDtw,
    RawFeatures,
    Recognizer,
    Repertoire,
    clean_cells,
    dtw_distance,
    encode_cells,
    encode_paths,
    outlier_frames,
    pairwise_distances,
    shoulder_frame_paths,
)
from kinretarget.recognition.dtw import Metric
from kinretarget.recognition.repertoire import FORMAT, FORMAT_VERSION

ROOT = Path(__file__).resolve().parents[1]
CMU_CLIP = ROOT / "kinretarget" / "data" / "cmu_13_26.bvh"
BANDAI = SHARED / "data" / "mocap" / "bandai"
needs_bandai = pytest.mark.skipif(
    not BANDAI.is_dir(), reason=f"Bandai-Namco motion data not found at {BANDAI} (read-only shared data, CC BY-NC)"
)
# the six gestures the recognition tests use: (dataset, content)
GESTURES = [(1, "bow"), (1, "bye"), (1, "guide"), (1, "punch"), (2, "wave-left-hand"), (2, "raise-up-right-hand")]


# ------------------------------------------------------------------------------------------------ real data


@cache
def cmu_paths() -> np.ndarray:
    """Both wrists of the bundled CMU clip in the heading-aligned shoulder frame [m], at 30 fps ``(758, 2, 3)``."""
    bvh = read_bvh(CMU_CLIP)
    P = bvh.positions()
    S = P[:, [bvh.index("LeftArm"), bvh.index("RightArm")]]
    W = P[:, [bvh.index("LeftHand"), bvh.index("RightHand")]]
    # CMU units are about 0.056 m; 120 fps thinned to the Bandai clips' 30 fps
    return shoulder_frame_paths(S, W, up=(0.0, 1.0, 0.0), scale=0.056)[::4]


@cache
def bandai_paths(dataset: int, content: str, style: str = "normal", take: int = 1) -> np.ndarray:
    """Wrist paths ``(T, 2, 3)`` [m] of one Bandai clip (cm, y up)."""
    path = BANDAI / f"dataset-{dataset}" / f"dataset-{dataset}_{content}_{style}_{take:03d}.bvh"
    bvh = read_bvh(path)
    P = bvh.positions()
    S = P[:, [bvh.index("UpperArm_L"), bvh.index("UpperArm_R")]]
    W = P[:, [bvh.index("Hand_L"), bvh.index("Hand_R")]]
    return shoulder_frame_paths(S, W, up=(0.0, 1.0, 0.0), scale=0.01)


def warp(sequence: np.ndarray, factor: float) -> np.ndarray:
    """``sequence`` replayed ``factor`` times slower (linear interpolation onto ``round(T * factor)`` frames)."""
    T = sequence.shape[0]
    s = np.linspace(0.0, T - 1.0, max(2, round(T * factor)))
    i = np.minimum(np.floor(s).astype(int), T - 2)
    f = (s - i)[:, None, None]
    out: np.ndarray = (1 - f) * sequence[i] + f * sequence[i + 1]
    return out


def paths_repertoire(exclude: str | None = None) -> Repertoire:
    rep = Repertoire("human", "paths", ("left", "right"))
    for dataset, content in GESTURES:
        if content != exclude:
            rep.add(rep.behaviour(content, bandai_paths(dataset, content), f"bandai {content} normal 001"))
    return rep


def reference_dtw(x: np.ndarray, y: np.ndarray, sq: bool = False, w: int = -1) -> tuple[float, int, np.ndarray]:
    """Plain full-matrix DTW (the module's definition): ``D(n-1, m-1)``, ``K(n-1, m-1)`` and the last row ``D/K``."""
    n, m = len(x), len(y)
    D = np.full((n, m), np.inf)
    K = np.zeros((n, m), dtype=int)
    for i in range(n):
        for j in range(m):
            if w >= 0 and abs(i - j) > w:
                continue
            s = np.sum((x[i] - y[j]) ** 2, axis=-1)
            c = float(np.sum(s if sq else np.sqrt(s)))
            if i == 0 and j == 0:
                D[i, j], K[i, j] = c, 1
                continue
            cands = []
            if i > 0 and j > 0:
                cands.append((D[i - 1, j - 1], K[i - 1, j - 1]))
            if i > 0:
                cands.append((D[i - 1, j], K[i - 1, j]))
            if j > 0:
                cands.append((D[i, j - 1], K[i, j - 1]))
            best = cands[0]
            for cand in cands[1:]:
                if cand[0] < best[0]:  # ties go to the earlier: diagonal, then (i-1, j), then (i, j-1)
                    best = cand
            if np.isfinite(best[0]):
                D[i, j], K[i, j] = best[0] + c, best[1] + 1
    with np.errstate(invalid="ignore", divide="ignore"):
        last = np.where(K[-1] > 0, D[-1] / np.maximum(K[-1], 1), np.inf)
    return float(D[-1, -1]), int(K[-1, -1]), last


def sequences(arms: int, max_len: int = 25) -> st.SearchStrategy[np.ndarray]:
    return hnp.arrays(
        np.float64,
        st.tuples(st.integers(1, max_len), st.just(arms), st.just(3)),
        elements=st.floats(-1.0, 1.0, allow_nan=False, width=64),
    )


def close(a: float, b: float, rel: float = 1e-9) -> bool:
    return math.isclose(a, b, rel_tol=rel, abs_tol=1e-12)


# --------------------------------------------------------------------------- DTW: definitions, dtaidistance


@settings(max_examples=60, deadline=None)
@given(x=sequences(1), y=sequences(1))
def test_euclidean_dtw_equals_dtaidistance_inner_euclidean(x: np.ndarray, y: np.ndarray) -> None:
    # one arm: our cost ||x - y|| is dtaidistance's inner_dist="euclidean" (no square root at the end)
    ours = dtw_distance(x, y).distance
    theirs = dtw_ndim.distance(x[:, 0], y[:, 0], use_c=True, inner_dist="euclidean")
    assert close(ours, theirs), (ours, theirs)


@settings(max_examples=60, deadline=None)
@given(data=st.data(), arms=st.integers(1, 3))
def test_sqeuclidean_dtw_is_the_square_of_dtaidistance_default(data: st.DataObject, arms: int) -> None:
    # any number of arms: sum over arms of squared distances = squared distance of the flattened (n, 3A) frames
    x = data.draw(sequences(arms))
    y = data.draw(sequences(arms))
    ours = math.sqrt(dtw_distance(x, y, metric="sqeuclidean").distance)
    theirs = dtw_ndim.distance(x.reshape(len(x), -1), y.reshape(len(y), -1), use_c=True)
    assert close(ours, theirs), (ours, theirs)


@settings(max_examples=40, deadline=None)
@given(data=st.data(), arms=st.integers(1, 2), sq=st.booleans())
def test_online_after_the_last_frame_equals_offline_and_the_reference(data: st.DataObject, arms: int, sq: bool) -> None:
    ys = [data.draw(sequences(arms)) for _ in range(3)]
    x = data.draw(sequences(arms))
    metric: Metric = "sqeuclidean" if sq else "euclidean"
    online = OnlineDtw(ys, metric=metric)
    for frame in x:
        online.update(frame)
    for b, y in enumerate(ys):
        offline = dtw_distance(x, y, metric=metric)
        D, K, last = reference_dtw(x, y, sq)
        assert close(online.full[b], offline.distance, 1e-12) and online.path_length[b] == offline.path_length
        assert close(offline.distance, D, 1e-12) and offline.path_length == K
        assert close(online.open_end[b], float(np.min(last)), 1e-12)


def test_dtw_equals_dtaidistance_on_real_wrist_paths() -> None:
    p = cmu_paths()
    segments = [p[i : i + 90] for i in range(0, 540, 90)]
    for a in range(len(segments)):
        for b in (a + 1, a + 2):
            if b >= len(segments):
                continue
            x, y = segments[a], segments[b]
            for arm in range(2):
                ours = dtw_distance(x[:, arm], y[:, arm]).distance
                theirs = dtw_ndim.distance(x[:, arm], y[:, arm], use_c=True, inner_dist="euclidean")
                assert close(ours, theirs), (a, b, arm, ours, theirs)
            ours = math.sqrt(dtw_distance(x, y, metric="sqeuclidean").distance)
            theirs = dtw_ndim.distance(x.reshape(len(x), 6), y.reshape(len(y), 6), use_c=True)
            assert close(ours, theirs)


@needs_bandai
def test_dtw_equals_dtaidistance_on_bandai_gestures() -> None:
    clips = [bandai_paths(d, c) for d, c in GESTURES]
    online = OnlineDtw(clips, metric="sqeuclidean")
    for k, x in enumerate([bandai_paths(1, "bow", "sad"), bandai_paths(2, "wave-left-hand", "normal", 2)]):
        online.reset()
        for frame in x:
            online.update(frame)
        for b, y in enumerate(clips):
            theirs = dtw_ndim.distance(x.reshape(len(x), 6), y.reshape(len(y), 6), use_c=True)
            assert close(math.sqrt(online.full[b]), theirs), (k, b)
            for arm in range(2):
                ours = dtw_distance(x[:, arm], y[:, arm]).distance
                assert close(ours, dtw_ndim.distance(x[:, arm], y[:, arm], use_c=True, inner_dist="euclidean"))


def test_open_end_distance_of_an_exact_prefix_is_zero() -> None:
    p = cmu_paths()
    memorised = [p[0:100], p[200:280], p[400:520]]
    online = OnlineDtw(memorised)
    for b, y in enumerate(memorised):
        online.reset()
        for k in range(len(y)):
            d = online.update(y[k])
            assert d[b] < 1e-12, (b, k, d[b])
            # the open end is the best prefix, never worse than the whole
            assert np.all(d <= online.normalised + 1e-12)


def test_wide_band_equals_no_band_and_narrow_band_matches_the_reference() -> None:
    p = cmu_paths()
    x, ys = p[100:170], [p[0:60], p[300:390], p[500:545]]
    free = OnlineDtw(ys).evaluate(x)
    wide = OnlineDtw(ys, band=3.0).evaluate(x)  # w = 3 m >= max(n, m): every cell allowed
    np.testing.assert_array_equal(free.full, wide.full)
    np.testing.assert_array_equal(free.path_length, wide.path_length)
    np.testing.assert_array_equal(free.open_trace, wide.open_trace)
    narrow = OnlineDtw(ys, band=0.5).evaluate(x)
    for b, y in enumerate(ys):
        w = math.ceil(0.5 * len(y))
        D, K, last = reference_dtw(x, y, w=w)
        assert (D == narrow.full[b] == math.inf) or close(narrow.full[b], D, 1e-12)
        assert narrow.path_length[b] == K
        assert close(narrow.open_end[b], float(np.min(last)), 1e-12) or narrow.open_end[b] == np.min(last)
        assert narrow.full[b] >= free.full[b]
    # a band too narrow for the length difference excludes the end: the distance is inf, its confidence 0
    assert math.isinf(dtw_distance(p[:100], p[:40], band=0.2).normalised)


def test_pairwise_distances_are_offline_dtw() -> None:
    p = cmu_paths()
    segs = [p[0:50], p[60:130], p[200:240]]
    M = pairwise_distances(segs)
    assert np.all(np.diag(M) == 0)
    for a in range(3):
        for b in range(3):
            if a != b:
                assert close(M[a, b], dtw_distance(segs[a], segs[b]).normalised, 1e-12)


# ------------------------------------------------------------------------------------------------ encodings


def test_encode_cells_removes_a_spike_and_discards_self_transitions() -> None:
    # a wrist crossing cells 0..9 along x, two frames per cell, with a 1-frame jump of 4 cells at frame 7
    x = np.repeat(np.arange(10), 2)
    cells = np.zeros((20, 1, 3), dtype=int)
    cells[:, 0, 0] = x
    cells[7, 0, 2] = 4
    flags = outlier_frames(cells)
    assert flags.tolist() == [t == 7 for t in range(20)]
    kept = clean_cells(cells)
    np.testing.assert_array_equal(kept[:, 0, 0], np.arange(10))
    assert np.all(kept[:, 0, 1:] == 0)
    centres = encode_cells(cells, 0.02, origin=(0.1, 0.0, -0.3))
    np.testing.assert_allclose(centres[:, 0, 0], 0.1 + (np.arange(10) + 0.5) * 0.02)
    np.testing.assert_allclose(centres[:, 0, 2], -0.3 + 0.01)


def test_encode_cells_keeps_fast_smooth_motion_and_removes_a_two_frame_cluster() -> None:
    # 3 cells per frame, monotone: every frame is at its window's median
    cells = np.zeros((12, 2, 3), dtype=int)
    cells[:, 0, 1] = 3 * np.arange(12)
    cells[:, 1, 2] = -np.arange(12)
    assert not outlier_frames(cells).any()
    assert len(clean_cells(cells)) == 12
    # a cluster of 2 frames away from the rest of a 5-frame window cannot move its median
    cells[5:7, 1, 0] = 6
    assert np.flatnonzero(outlier_frames(cells)).tolist() == [5, 6]
    assert np.flatnonzero(outlier_frames(cells, tolerance=6)).tolist() == []
    assert len(clean_cells(cells, window=1)) == 12


@needs_bandai
def test_encode_cells_on_real_wrist_paths() -> None:
    # binned at 2 cm (a stand-in for the grid front end): smooth mocap loses no frame, only self-transitions
    p = bandai_paths(1, "bow")
    cells = np.floor(p / 0.02).astype(int)
    assert not outlier_frames(cells).any()
    enc = encode_cells(cells, 0.02)
    assert len(enc) == 78 < len(p)
    assert np.all(np.any(enc[1:] != enc[:-1], axis=(1, 2)))
    # every element is the centre of a cell some frame was in: within half a cell diagonal of that frame
    gap = np.max(np.linalg.norm(enc[:, None] - p[None, :], axis=-1), axis=-1).min(axis=1)
    assert np.all(gap <= math.sqrt(3) / 2 * 0.02 + 1e-12)


def test_encode_paths_thins_still_frames() -> None:
    p = cmu_paths()[:200]
    np.testing.assert_array_equal(encode_paths(p), p)
    thin = encode_paths(p, min_step=0.02)
    assert len(p) > len(thin) > 1
    assert np.all(np.max(np.linalg.norm(np.diff(thin, axis=0), axis=-1), axis=-1) > 0.02)


def test_shoulder_frame_paths_drop_the_heading() -> None:
    p = cmu_paths()[:50]
    bvh = read_bvh(CMU_CLIP)
    P = bvh.positions()[:200:4]
    S = P[:, [bvh.index("LeftArm"), bvh.index("RightArm")]]
    W = P[:, [bvh.index("LeftHand"), bvh.index("RightHand")]]
    c, s = math.cos(1.1), math.sin(1.1)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # a turn about y, the file's up
    turned = shoulder_frame_paths(S @ R.T + 3.0, W @ R.T + 3.0, up=(0.0, 1.0, 0.0), scale=0.056)
    np.testing.assert_allclose(turned, p, atol=1e-12)
    # arms hang below the shoulders at some point and the forearm + upper arm bound the reach
    assert np.all(np.linalg.norm(p, axis=-1) < 0.56)


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((0, 2, 3)),
        np.zeros((5, 2, 2)),
        np.full((5, 2, 3), np.nan),
        np.zeros((5, 3, 3)),
        "not numbers",
    ],
)
def test_bad_behaviours_are_refused(bad: object) -> None:
    with pytest.raises(InvalidInputError):
        Behaviour("b", bad, Encoding.PATHS, "human", arms=("left", "right"))  # type: ignore[arg-type]


def test_behaviour_metadata_is_validated() -> None:
    seq = np.zeros((4, 2, 3))
    with pytest.raises(InvalidInputError, match="resolution"):
        Behaviour("b", seq, Encoding.CELLS, "talos", grid="g")
    with pytest.raises(InvalidInputError, match="resolution"):
        Behaviour("b", seq, Encoding.PATHS, "talos", resolution=0.02)
    with pytest.raises(InvalidInputError, match="encoding"):
        Behaviour("b", seq, "voxels", "talos")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="name"):
        Behaviour(" ", seq, Encoding.PATHS, "talos")
    with pytest.raises(InvalidInputError, match="arms"):
        Behaviour("b", seq, Encoding.PATHS, "talos", arms=("left", "left"))
    b = Behaviour("b", seq, "paths", "talos")  # type: ignore[arg-type]  # a string is accepted too
    assert b.encoding is Encoding.PATHS and not b.sequence.flags.writeable
    with pytest.raises(InvalidInputError, match="odd"):
        clean_cells(np.zeros((5, 1, 3), dtype=int), window=4)
    with pytest.raises(InvalidInputError, match="integer"):
        encode_cells(np.full((5, 1, 3), 0.5), 0.02)
    with pytest.raises(InvalidInputError, match="resolution"):
        encode_cells(np.zeros((5, 1, 3), dtype=int), -0.02)


# ---------------------------------------------------------------------------------------------- recognition


def test_dtw_and_recognizer_refuse_bad_inputs() -> None:
    with pytest.raises(UnknownNameError, match="DTW metric 'cosine'; valid DTW metrics: 'euclidean', 'sqeuclidean'"):
        OnlineDtw([np.zeros((3, 1, 3))], metric="cosine")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="band"):
        OnlineDtw([np.zeros((3, 1, 3))], band=-1.0)
    with pytest.raises(InvalidInputError, match="arm"):
        OnlineDtw([np.zeros((3, 1, 3)), np.zeros((3, 2, 3))])
    with pytest.raises(InvalidInputError, match="arm"):
        dtw_distance(np.zeros((3, 1, 3)), np.zeros((3, 2, 3)))
    rep = Repertoire("human", "paths")
    p = cmu_paths()
    rep.add(rep.behaviour("a", p[:60]))
    rep.add(rep.behaviour("b", p[100:160]))
    rec = Recognizer(rep)
    with pytest.raises(InvalidInputError, match="no frame"):
        rec.best()
    with pytest.raises(InvalidInputError, match="shape"):
        rec.update(np.zeros(3))
    with pytest.raises(InvalidInputError, match="NaN"):
        rec.update(np.full((2, 3), np.nan))
    rec.update(p[0])
    rep.add(rep.behaviour("c", p[200:260]))
    with pytest.raises(InvalidInputError, match="reset"):
        rec.update(p[1])
    rec.reset()
    assert rec.names == ("a", "b", "c")
    with pytest.raises(InvalidInputError, match="tau"):
        Recognizer(rep, tau=0.0)
    with pytest.raises(InvalidInputError, match="margin"):
        ConfidenceRule(margin=2.0)
    with pytest.raises(InvalidInputError, match="cannot be compared"):
        rec.recognize(Behaviour("x", p[:10], Encoding.CELLS, "human", "g", resolution=0.02))


@needs_bandai
def test_each_memorised_behaviour_is_recognised_as_itself() -> None:
    rec = Recognizer(paths_repertoire())
    for b in rec.repertoire:
        verdict = rec.recognize(b)
        assert verdict.best == b.name and verdict.recognised == b.name
        assert verdict.confidence(b.name) == 1.0
        others = [verdict.confidence(n) for n in verdict.names if n != b.name]
        assert max(others) < 0.7, verdict  # bye and guide are neighbours: 0.68


@needs_bandai
@pytest.mark.parametrize("factor", [0.7, 0.85, 1.2, 1.4])
def test_time_warped_real_gestures_are_recognised_as_their_source(factor: float) -> None:
    rec = Recognizer(paths_repertoire())
    for dataset, content in GESTURES:
        performance = warp(bandai_paths(dataset, content), factor)
        verdict = rec.recognize(performance)
        assert verdict.recognised == content, (factor, content, str(verdict))
        # the direction features change a little with speed: a 0.7x or 1.4x copy still scores > 0.8
        assert verdict.confidence(content) > 0.8
        # online, frame by frame: the same verdict, and the best already at the end of the stream
        rec.reset()
        for frame in performance:
            conf = rec.update(frame)
        assert rec.best() == content and conf.max() == rec.confidences.max()
        assert rec.result().recognised == content
        np.testing.assert_allclose(rec.result().distances, verdict.distances, rtol=1e-12)


@needs_bandai
def test_time_warped_gestures_encoded_as_cells_are_recognised() -> None:
    res = 0.03
    rep = Repertoire("human", "cells", grid="test-bins-3cm", resolution=res)
    for dataset, content in GESTURES:
        rep.add(rep.behaviour(content, encode_cells(np.floor(bandai_paths(dataset, content) / res).astype(int), res)))
    rec = Recognizer(rep)
    assert rec.skip_repeats
    for dataset, content in GESTURES:
        raw_cells = np.floor(warp(bandai_paths(dataset, content), 1.3) / res).astype(int)
        verdict = rec.recognize(encode_cells(raw_cells, res))
        assert verdict.recognised == content, str(verdict)
        # a raw stream of cell centres (repeats included) gives the same verdict online
        rec.reset()
        for frame in (raw_cells + 0.5) * res:
            rec.update(frame)
        assert rec.result().recognised == content


@needs_bandai
def test_confidences_over_time_recognise_a_partial_performance() -> None:
    # 003 Fig. 8: the trace of a performance, the performed behaviour ahead from mid-way on
    rec = Recognizer(paths_repertoire())
    performance = warp(bandai_paths(2, "wave-left-hand"), 1.2)
    trace = rec.confidence_trace(performance)
    assert trace.shape == (len(performance), len(rec.names))
    assert np.all((trace >= 0) & (trace <= 1))
    k = rec.names.index("wave-left-hand")
    assert np.all(np.argmax(trace[len(performance) // 2 :], axis=1) == k)
    rec.reset()
    for t, frame in enumerate(performance):
        np.testing.assert_allclose(rec.update(frame), trace[t], rtol=1e-12)
    partial = rec.result(complete=False)
    assert partial.best == "wave-left-hand" and not partial.complete


@needs_bandai
def test_a_withheld_gesture_is_novel_then_learnt_then_recognised() -> None:
    rep = paths_repertoire(exclude="wave-left-hand")
    rec = Recognizer(rep)
    tau_before = rec.tau
    for frame in bandai_paths(2, "wave-left-hand", "normal", 2):
        rec.update(frame)
    verdict = rec.result()
    assert verdict.novel and verdict.recognised is None, str(verdict)
    learnt = rec.learn("wave-left", source="bandai wave-left-hand normal 002")
    assert "wave-left" in rep and learnt.robot == "human" and learnt.n_frames == 206
    assert rec.t == 0 and rec.names == rep.names and rec.tau != tau_before
    # another take of it, by stream and whole
    take3 = bandai_paths(2, "wave-left-hand", "normal", 3)
    for frame in take3:
        rec.update(frame)
    assert rec.result().recognised == "wave-left", str(rec.result())
    assert rec.recognize(take3).recognised == "wave-left"
    # a known gesture is not learnt twice unless forced
    rec.reset()
    for frame in warp(bandai_paths(1, "punch"), 1.1):
        rec.update(frame)
    with pytest.raises(InvalidInputError, match="not novel"):
        rec.learn("punch again")
    rec.learn("punch again", force=True)
    assert len(rep) == 7


def test_pairwise_distances_after_learning_equal_a_fresh_build() -> None:
    p = cmu_paths()
    rep = Repertoire("human", "paths")
    for k in range(5):
        rep.add(rep.behaviour(f"s{k}", p[95 * k : 95 * k + 80]))
    rec = Recognizer(rep)
    for frame in p[600:700]:
        rec.update(frame)
    rec.learn("new", force=True)
    fresh = Recognizer(rep)
    assert rec.names == fresh.names and rec.tau == pytest.approx(fresh.tau, rel=1e-12)
    np.testing.assert_allclose(rec.pairwise, fresh.pairwise, rtol=1e-12)
    # each pair at the smaller direction: the features' running arm weights make DTW asymmetric
    assert np.array_equal(fresh.pairwise, fresh.pairwise.T) and not np.any(np.isnan(fresh.pairwise))
    raw = Recognizer(rep, features=RawFeatures(), normalisation="path")
    np.testing.assert_allclose(raw.pairwise, pairwise_distances(rep.sequences()), rtol=1e-12)


def test_a_band_that_excludes_the_end_gives_zero_confidence_not_nan() -> None:
    p = cmu_paths()
    rep = Repertoire("human", "paths")
    rep.add(rep.behaviour("short", p[:30]))
    rep.add(rep.behaviour("long", p[100:200]))
    rec = Recognizer(rep, band=0.1)
    verdict = rec.recognize(p[300:400])
    assert verdict.confidence("short") == 0.0 and math.isinf(verdict.distances[rec.names.index("short")])
    assert np.all(np.isfinite(verdict.confidences)) and 0.0 < verdict.confidence("long") < 1.0
    for frame in p[300:400]:
        conf = rec.update(frame)
    assert np.all((conf >= 0) & (conf <= 1)) and conf[rec.names.index("short")] == 0.0


def test_learning_from_an_empty_repertoire() -> None:
    rep = Repertoire("human", "paths")
    rec = Recognizer(rep)
    p = cmu_paths()
    assert rec.update(p[0]).shape == (0,)
    assert rec.novel()
    for frame in p[1:90]:
        rec.update(frame)
    rec.learn("first")
    for frame in warp(p[:90], 1.2):
        rec.update(frame)
    assert rec.result().recognised == "first"


# --------------------------------------------------------------------------------------------- repertoire


def test_repertoire_add_remove_list() -> None:
    p = cmu_paths()
    rep = Repertoire("talos", "paths")
    for name, start in (("wave", 0), ("direct", 100), ("bow", 300)):
        rep.add(rep.behaviour(name, p[start : start + 40]))
    assert rep.names == ("bow", "direct", "wave") and len(rep) == 3
    assert [b.name for b in rep] == list(rep.names)
    with pytest.raises(InvalidInputError, match="already has a behaviour named 'wave'"):
        rep.add(rep.behaviour("wave", p[:10]))
    rep.add(rep.behaviour("wave", p[:10]), replace=True)
    assert rep["wave"].n_frames == 10
    with pytest.raises(UnknownNameError) as info:
        rep.remove("jump")
    assert "'bow', 'direct', 'wave'" in str(info.value)
    assert rep.remove("direct").name == "direct" and rep.names == ("bow", "wave")
    with pytest.raises(InvalidInputError, match="robot 'icub'"):
        rep.add(Behaviour("x", p[:10], Encoding.PATHS, "icub"))
    with pytest.raises(InvalidInputError, match="grid"):
        Repertoire("talos", "cells", resolution=0.02)


def test_repertoire_round_trip_is_exact(tmp_path: Path) -> None:
    p = cmu_paths()
    rep = Repertoire("talos", "cells", ("left", "right"), grid="a1b2c3", resolution=0.02)
    for name, start in (("wave é", 0), ("direct/traffic", 100), ("b0000", 300)):
        cells = np.floor(p[start : start + 80] / 0.02).astype(int)
        rep.add(rep.behaviour(name, encode_cells(cells, 0.02), source=f"cmu 13_26 from frame {start}"))
    path = rep.save(tmp_path / "sub" / "rep.npz")
    assert [f.name for f in path.parent.iterdir()] == ["rep.npz"]  # no temporary file left
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["metadata"][()]))
        assert meta["format"] == FORMAT and meta["version"] == FORMAT_VERSION and meta["encoding"] == "cells"
        assert sorted(z.files) == ["b0000", "b0001", "b0002", "metadata"]
    back = Repertoire.load(path, robot="talos", grid="a1b2c3")
    assert back.names == rep.names and back.resolution == 0.02 and back.grid == "a1b2c3"
    for a, b in zip(rep, back, strict=True):
        assert a == b and a.sequence.tobytes() == b.sequence.tobytes()


def test_loading_for_another_robot_or_grid_fails_clearly(tmp_path: Path) -> None:
    p = cmu_paths()
    paths_rep = Repertoire("talos", "paths")
    paths_rep.add(paths_rep.behaviour("wave", p[:50]))
    f = paths_rep.save(tmp_path / "paths.npz")
    with pytest.raises(InvalidInputError, match=r"recorded on robot 'talos'.*'icub' was requested"):
        Repertoire.load(f, robot="icub")
    with pytest.raises(InvalidInputError, match="arm_lengths"):
        Repertoire.load(f, robot="icub", remap=True)
    icub = Repertoire.load(f, robot="icub", remap=True, arm_lengths=(0.539, 0.291))
    assert icub.robot == "icub"
    np.testing.assert_allclose(icub["wave"].sequence, p[:50] * 0.291 / 0.539, rtol=1e-15)
    assert Repertoire.load(f, robot="talos", grid="any").robot == "talos"  # a paths repertoire has no grid

    cells_rep = Repertoire("talos", "cells", grid="g-talos", resolution=0.02)
    cells_rep.add(cells_rep.behaviour("wave", encode_cells(np.floor(p[:50] / 0.02).astype(int), 0.02)))
    g = cells_rep.save(tmp_path / "cells.npz")
    with pytest.raises(InvalidInputError, match=r"grid 'g-talos'.*grid 'g-other'"):
        Repertoire.load(g, robot="talos", grid="g-other")
    with pytest.raises(InvalidInputError, match="grid mapping"):
        Repertoire.load(g, robot="icub", grid="g-icub", remap=True)

    def halve(seq: np.ndarray) -> np.ndarray:
        return (np.floor(seq * 0.5 / 0.02) + 0.5) * 0.02

    mapped = Repertoire.load(g, robot="icub", grid="g-icub", remap=True, cell_mapper=halve, resolution=0.02)
    seq = mapped["wave"].sequence
    assert mapped.grid == "g-icub" and len(seq) < 50 and np.all(np.any(seq[1:] != seq[:-1], axis=(1, 2)))


def test_bad_repertoire_files_raise_motion_file_errors(tmp_path: Path) -> None:
    with pytest.raises(MotionFileError, match="does not exist"):
        Repertoire.load(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(MotionFileError, match="cannot read"):
        Repertoire.load(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(MotionFileError, match="no 'metadata'"):
        Repertoire.load(tmp_path / "other.npz")
    rep = Repertoire("talos", "paths")
    rep.add(rep.behaviour("wave", cmu_paths()[:20]))
    path = rep.save(tmp_path / "rep.npz")
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["metadata"][()]))
    meta["version"] = FORMAT_VERSION + 1
    np.savez(tmp_path / "newer.npz", **{**arrays, "metadata": np.array(json.dumps(meta))})
    with pytest.raises(MotionFileError, match="version"):
        Repertoire.load(tmp_path / "newer.npz")
    meta["version"] = FORMAT_VERSION
    meta["behaviours"][0]["frames"] = 21
    np.savez(tmp_path / "lying.npz", **{**arrays, "metadata": np.array(json.dumps(meta))})
    with pytest.raises(MotionFileError, match="expected float64"):
        Repertoire.load(tmp_path / "lying.npz")


# ---------------------------------------------------------------------------------------------------- docs


def test_the_recognition_guide_runs() -> None:
    text = (ROOT / "docs" / "recognition.md").read_text(encoding="utf-8")
    blocks = re.findall(r"^```python[ \t]*\n(.*?)^```[ \t]*$", text, re.MULTILINE | re.DOTALL)
    assert blocks, "docs/recognition.md has no ```python block"
    for i, code in enumerate(blocks):
        exec(compile(code, f"recognition.md[python block {i}]", "exec"), {"__name__": f"docs_block_{i}"})
