"""Kinematic spaces and the gestural language (004 Chapter 3) on real motion retargeted onto cog's 8-joint chain.

The trajectories come from real motion capture (the bundled CMU clip 13_26; Bandai-Namco clips from
``../shared/data`` where present), turned into cog trajectories by ``benchmarks/_spaces_data.py``
(torso from the demonstrator's chest, arms through ``PoseSelector.track``).
"""

from __future__ import annotations

import importlib.util
import inspect
import json
import sys
import zipfile
from functools import cache
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from conftest import SHARED
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation
from sklearn.decomposition import PCA

import kinretarget as kr
import kinretarget.spaces.data as spaces_data
from kinretarget.demonstration import Demonstration
from kinretarget.errors import InvalidInputError, MotionFileError, UnknownNameError
from kinretarget.poses import PoseSelector
from kinretarget.spaces import (
    Forest,
    GesturalLanguage,
    LanguageParams,
    NearestPairs,
    SpaceHierarchy,
    Strokes,
    SumOfSquares,
    Upgma,
    ZeroAcceleration,
    ZeroVelocity,
    chain_limits,
    chain_positions,
    cog_chain,
    column,
    decode,
    encode,
    encode_stroke,
    filtered_velocities,
    lle_vs_pca,
    pca_reconstruction_error,
    segment,
    spline_range,
    topological_error,
    via_times,
)
from kinretarget.spaces.data import read_clip, torso_angles
from kinretarget.spaces.language import FORMAT
from kinretarget.trajectory import JointTrajectory

ROOT = Path(__file__).resolve().parents[1]
BANDAI = SHARED / "data" / "mocap" / "bandai"
needs_bandai = pytest.mark.skipif(
    not BANDAI.is_dir(), reason=f"Bandai-Namco motion data not found at {BANDAI} (read-only shared data, CC BY-NC)"
)
CHAIN, GROUPS = cog_chain("right")
RATE = 30.0  # [fps] the clips are tracked at the Bandai rate


def _data_module() -> ModuleType:
    """``benchmarks/_spaces_data.py``, the real-data helper shared with the benchmark."""
    if "_spaces_data" in sys.modules:
        return sys.modules["_spaces_data"]
    spec = importlib.util.spec_from_file_location("_spaces_data", ROOT / "benchmarks" / "_spaces_data.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["_spaces_data"] = module
    spec.loader.exec_module(module)
    return module


@cache
def cog() -> kr.Robot:
    return kr.load_robot("cog")


@cache
def selector() -> PoseSelector:
    return PoseSelector(cog())


@cache
def cmu() -> tuple[JointTrajectory, ...]:
    """The CMU clip on cog's right chain, as performed and mirrored (its left arm), at 30 fps."""
    sd = _data_module()
    return tuple(sd.clip_trajectories(sd.cmu_file()[0], "cmu", cog(), selector(), rate=RATE))


@cache
def bandai(pattern: str) -> tuple[JointTrajectory, ...]:
    """Bandai clips matching ``pattern`` on cog's right chain (as performed only)."""
    sd = _data_module()
    files = sorted([*BANDAI.glob(f"dataset-1/{pattern}"), *BANDAI.glob(f"dataset-2/{pattern}")])
    assert files, f"no Bandai clip matches {pattern}"
    return tuple(t for f in files for t in sd.clip_trajectories(f, "bandai", cog(), selector(), both_arms=False))


# the CMU clip alone gives ~130 strokes: at eps = 0.04 rad the trees mix merges and lone strokes
PARAMS = LanguageParams(epsilon=0.04, zeta=0.04, segmenter=ZeroAcceleration(1.0))


@cache
def cmu_language() -> GesturalLanguage:
    return GesturalLanguage.build(list(cmu()), CHAIN, grouping=GROUPS, params=PARAMS, limits=cog())


# ------------------------------------------------------------------------------------------------ hierarchy


def test_the_cog_chain_has_the_15_spaces_of_the_thesis() -> None:
    h = SpaceHierarchy.build(CHAIN, GROUPS)
    assert len(h) == 15  # 004 Fig. 3-3: 8 single joints + 7 compound spaces
    assert h.root.joints == CHAIN and h.root.name == "J(1:8)"
    spans = {s.name: s.joints for s in h}
    torso, shoulder, elbow_wrist = CHAIN[:3], CHAIN[3:6], CHAIN[6:]
    assert spans["J(1:3)"] == torso and spans["J(4:6)"] == shoulder and spans["J(7:8)"] == elbow_wrist
    expected = {
        "J(1:8)": ("J(1:3)", "J(4:8)"),
        "J(4:8)": ("J(4:6)", "J(7:8)"),
        "J(1:3)": ("J(1:2)", "J(3:3)"),
        "J(4:6)": ("J(4:5)", "J(6:6)"),
        "J(7:8)": ("J(7:7)", "J(8:8)"),
        "J(1:2)": ("J(1:1)", "J(2:2)"),
        "J(4:5)": ("J(4:4)", "J(5:5)"),
    }
    got = {s.name: tuple(h[c].name for c in s.children) for s in h if s.children}
    assert got == expected
    assert [s.name for s in h if s.is_leaf] == [f"J({k}:{k})" for k in range(1, 9)]
    assert {s.dimension(5) for s in h if s.is_leaf} == {5} and h.root.dimension(5) == 40
    assert h["J(4:6)"].dimension(5) == 15  # the thesis's example (Fig. 3-4)
    for s in h:  # children before parents; halves partition their parent
        if s.children:
            a, b = (h[c] for c in s.children)
            assert a.index < s.index and b.index < s.index
            assert a.joints + b.joints == s.joints and h[a.index].parent == s.index


@pytest.mark.parametrize(
    "groups",
    [None, (1,) * 7, (2, 5), (4, 3), (1, 3, 3), (3, 1, 1, 2), [["a", "b"], ["c", "d", "e", "f", "g"]]],
)
def test_any_chain_and_grouping_gives_a_full_binary_hierarchy(groups: object) -> None:
    chain = ["a", "b", "c", "d", "e", "f", "g"]
    h = SpaceHierarchy.build(chain, groups)  # type: ignore[arg-type]
    assert len(h) == 2 * len(chain) - 1
    names = {s.joints for s in h}
    sizes = h.groups
    start = 0
    for size in sizes:  # every group is a space of its own
        assert tuple(chain[start : start + size]) in names
        start += size
    assert SpaceHierarchy.from_dict(h.to_dict()) == h


def test_bad_hierarchies_say_what_is_wrong() -> None:
    with pytest.raises(InvalidInputError, match="add up to the chain's 8 joints"):
        SpaceHierarchy.build(CHAIN, (3, 3, 3))
    with pytest.raises(InvalidInputError, match="consecutive runs in chain order"):
        SpaceHierarchy.build(CHAIN, [list(CHAIN[3:6]), list(CHAIN[:3]), list(CHAIN[6:])])
    with pytest.raises(InvalidInputError, match="unique; repeated: torso_yaw"):
        SpaceHierarchy.build([*CHAIN, "torso_yaw"])
    with pytest.raises(UnknownNameError, match="J\\(4:6\\)"):
        SpaceHierarchy.build(CHAIN, GROUPS)["J(4:7)"]


# ------------------------------------------------------------------------------------------------ strokes


def _with_pauses(traj: JointTrajectory, cuts: list[int], hold: float = 0.5) -> tuple[JointTrajectory, list[range]]:
    """The real trajectory with its pose held for ``hold`` seconds after each frame of ``cuts``."""
    n = round(hold * RATE)
    pieces, pauses, start, pos = [], [], 0, 0
    for c in cuts:
        pieces.append(traj.positions[start : c + 1])
        pos += c + 1 - start
        pieces.append(np.repeat(traj.positions[c : c + 1], n, axis=0))
        pauses.append(range(pos - 1, pos + n))  # the frame held and its n copies
        pos += n
        start = c + 1
    pieces.append(traj.positions[start:])
    q = np.concatenate(pieces)
    held = JointTrajectory(np.arange(q.shape[0]) / RATE, traj.joint_names, q, traj.robot, arms=())
    return held, pauses


@pytest.mark.parametrize("segmenter", [ZeroVelocity(0.5), SumOfSquares(0.05), ZeroAcceleration(1.0)])
def test_segmentation_cuts_in_the_pauses_of_a_real_motion(segmenter: object) -> None:
    traj = cmu()[0]
    # the CMU performer never rests (Z(t) >= 0.9 rad/s all along): the pauses are the only rests
    z = ZeroVelocity().signal(traj.time, chain_positions(traj, CHAIN))
    assert z.min() > 0.5
    cuts = [150, 300, 450, 600]
    held, pauses = _with_pauses(traj, cuts)
    st = segment([held], CHAIN, segmenter, min_duration=0.1, max_duration=30.0)  # type: ignore[arg-type]
    for p in pauses:  # no stroke runs through a pause, and one ends inside it
        assert not ((st.start < p.start) & (st.stop > p.stop - 1)).any(), f"a stroke spans the pause {p}"
        assert np.isin(st.stop, p).any() and np.isin(st.start, p).any(), f"no cut in the pause {p}"
    if not isinstance(segmenter, ZeroAcceleration):  # rest thresholds: exactly the five pieces
        assert len(st) == len(cuts) + 1
        assert all(st.stop[k] in p and st.start[k + 1] in p for k, p in enumerate(pauses))
        assert st.continues[1:].all() and not st.continues[0]  # the held pose joins each pair


def test_durations_and_continuity_follow_their_definitions() -> None:
    trajs = list(cmu())
    st = segment(trajs, CHAIN, ZeroAcceleration(1.0), min_duration=0.3, max_duration=1.5, continuity_tol=0.05)
    assert st.n_short > 0 and len(st) > 50
    assert ((st.duration >= 0.3) & (st.duration <= 1.5)).all()
    for i in range(1, len(st)):
        q = [chain_positions(trajs[int(st.source[k])], CHAIN) for k in (i - 1, i)]
        gap = np.max(np.abs(q[0][st.stop[i - 1]] - q[1][st.start[i]]))
        same = st.source[i] == st.source[i - 1]
        assert st.continues[i] == (same and gap <= 0.05)
    assert st.continues.any() and not st.continues.all()
    seqs = st.sequences()
    assert sum(len(s) for s in seqs) == len(st) and len(seqs) == len(st) - st.continues.sum()


def test_the_velocity_filter_removes_fast_wobble_only() -> None:
    traj = cmu()[0]
    q = chain_positions(traj, CHAIN)
    raw = np.gradient(q, traj.time, axis=0)
    smooth = filtered_velocities(traj.time, q, cutoff=4.0)
    f = np.fft.rfftfreq(q.shape[0], 1.0 / RATE)
    spectrum = lambda v: np.abs(np.fft.rfft(v - v.mean(axis=0), axis=0)).sum(axis=1)  # noqa: E731
    assert spectrum(smooth)[f > 8.0].sum() < 0.05 * spectrum(raw)[f > 8.0].sum()
    slow = (f > 0) & (f < 1.0)
    np.testing.assert_allclose(spectrum(smooth)[slow], spectrum(raw)[slow], rtol=0.05)
    with pytest.raises(InvalidInputError, match="Nyquist"):
        filtered_velocities(traj.time, q, cutoff=16.0)
    t = traj.time.copy()
    t[10:] += 0.01
    with pytest.raises(InvalidInputError, match="resample"):
        filtered_velocities(t, q)


# ------------------------------------------------------------------------------------------------ encoding


@pytest.mark.parametrize("n_via", [3, 4, 5])
def test_encoded_vectors_are_the_stroke_spline_at_the_via_points(n_via: int) -> None:
    trajs = list(cmu())
    st = segment(trajs, CHAIN, ZeroAcceleration(1.0))
    M = encode(trajs, CHAIN, st, n_via)
    assert M.shape == (len(st), 8 * n_via)
    uv = via_times(n_via)
    exact = 0
    for i in range(0, len(st), 7):
        traj = trajs[int(st.source[i])]
        q = chain_positions(traj, CHAIN)[st.start[i] : st.stop[i] + 1]
        t = traj.time[st.start[i] : st.stop[i] + 1]
        via = CubicSpline((t - t[0]) / (t[-1] - t[0]), q, axis=0)(uv)  # (n, J)
        for k in range(8):  # joint-major: column k * n + v
            np.testing.assert_allclose(M[i, [column(k, v, n_via) for v in range(n_via)]], via[:, k], atol=1e-12)
        np.testing.assert_allclose(M[i].reshape(8, n_via)[:, 0], q[0], atol=1e-12)
        np.testing.assert_allclose(M[i].reshape(8, n_via)[:, -1], q[-1], atol=1e-12)
        if (len(t) - 1) % (n_via - 1) == 0:  # every via time on a frame: the via points are frames
            np.testing.assert_allclose(M[i].reshape(8, n_via).T, q[:: (len(t) - 1) // (n_via - 1)], atol=1e-12)
            exact += 1
        np.testing.assert_allclose(M[i], encode_stroke(t, q, n_via), atol=1e-12)
    assert exact > 0
    # decoding runs a spline through the via points exactly
    np.testing.assert_allclose(decode(M, n_via, uv), np.swapaxes(M.reshape(-1, 8, n_via), 1, 2), atol=1e-12)


def test_spline_range_is_the_exact_extreme_of_the_decoded_motion() -> None:
    M = encode(list(cmu()), CHAIN, segment(list(cmu()), CHAIN, ZeroAcceleration(1.0)), 5)
    lo, hi = spline_range(M, 5)
    dense = decode(M, 5, 20001)  # (N, 20001, J)
    assert (lo <= dense.min(axis=1) + 1e-12).all() and (hi >= dense.max(axis=1) - 1e-12).all()
    np.testing.assert_allclose(lo, dense.min(axis=1), atol=1e-7)
    np.testing.assert_allclose(hi, dense.max(axis=1), atol=1e-7)
    assert (hi > M.reshape(-1, 8, 5).max(axis=2) + 1e-6).any()  # some motions overshoot their via points


# ------------------------------------------------------------------------------------------------ clustering


def _plain_fig_3_6(X: np.ndarray, thr: float) -> list[tuple[int, int]]:
    """Fig. 3-6 transcribed: O(N) nearest-node scans, Ψ kept as a list (the reference)."""
    V = list(X)
    psi = list(range(len(X)))
    merges: list[tuple[int, int]] = []
    while len(psi) > 1:
        removed: set[int] = set()
        new: list[int] = []
        for i in psi:
            if i in removed:
                continue
            cand = [j for j in psi if j != i and j not in removed]
            if not cand:
                continue
            d = np.sqrt(((np.array([V[j] for j in cand]) - V[i]) ** 2).sum(axis=1))
            j = cand[int(np.argmin(d))]
            if d.min() < thr:
                removed |= {i, j}
                new.append(len(V))
                merges.append((i, j))
                V.append(0.5 * (V[i] + V[j]))
        psi = [p for p in psi if p not in removed] + new
        if not new:
            break
    return merges


@pytest.mark.parametrize("space", ["J(1:3)", "J(4:6)", "J(8:8)", "J(1:8)"])
@pytest.mark.parametrize("eps", [0.005, 0.02, 0.1])
def test_kd_tree_clustering_is_fig_3_6_node_for_node(space: str, eps: float) -> None:
    L = cmu_language()
    s = L.space(space)
    X = L.data[:150, s.columns(5)]  # J(8:8) is all twins: cog's wrist pitch does not move in the data
    thr = eps * s.dimension(5)
    forest = NearestPairs(neighbours=4).cluster(X, thr)
    assert forest.children[forest.n_leaves :].tolist() == [list(m) for m in _plain_fig_3_6(X, thr)]
    assert np.array_equal(forest.values, NearestPairs(neighbours=32).cluster(X, thr).values)


@pytest.mark.parametrize("clusterer", [NearestPairs(), Upgma()])
def test_every_node_is_the_mean_of_its_children_and_leaves_stay_near(clusterer: object) -> None:
    L = cmu_language()
    for s in (L.space("J(4:6)"), L.hierarchy.root):
        X = L.data[:, s.columns(5)]
        thr = 0.04 * s.dimension(5)
        f = clusterer.cluster(X, thr)  # type: ignore[attr-defined]
        assert f.n_nodes > f.n_leaves + 10 and f.roots.size > 1
        kids = f.children[f.n_leaves :]
        a, b = f.values[kids[:, 0]], f.values[kids[:, 1]]
        inner = f.values[f.n_leaves :]
        if isinstance(clusterer, NearestPairs):
            np.testing.assert_array_equal(inner, 0.5 * (a + b))
            assert (np.linalg.norm(a - b, axis=1) < thr).all()  # the merge rule
            step = thr / 2
        else:  # UPGMA: the mean of its leaves; the average leaf-to-leaf distance of the halves < thr
            for q in range(f.n_leaves, f.n_nodes):
                np.testing.assert_allclose(f.values[q], X[f.leaves(q)].mean(axis=0), atol=1e-12)
                la, lb = f.leaves(int(f.children[q, 0])), f.leaves(int(f.children[q, 1]))
                assert np.linalg.norm(X[la][:, None] - X[lb][None], axis=2).mean() < thr
            step = thr
        # the guarantee: a leaf k levels under a node is within k * step of it
        for q in range(f.n_leaves, f.n_nodes):
            leaves = f.leaves(q)
            levels = f.depth[leaves] - f.depth[q]
            assert (np.linalg.norm(X[leaves] - f.values[q], axis=1) <= levels * step + 1e-12).all()
        roots = f.values[f.roots]
        if isinstance(clusterer, NearestPairs):  # no two trees could still merge
            gaps = np.linalg.norm(roots[:, None] - roots[None], axis=2) + np.diag(np.full(len(roots), np.inf))
            assert gaps.min() >= thr
        else:
            r0, r1 = f.leaves(int(f.roots[0])), f.leaves(int(f.roots[1]))
            assert np.linalg.norm(X[r0][:, None] - X[r1][None], axis=2).mean() >= thr
        for r in f.roots:  # the thesis: two nodes of a tree of height l are within l * eps_hat
            leaves = f.leaves(int(r))
            if leaves.size > 1:
                far = np.linalg.norm(X[leaves][:, None] - X[leaves][None], axis=2).max()
                assert far <= f.height[r] * 2 * step + 1e-12


def test_upgma_trees_are_scipys_clusters_below_the_threshold() -> None:
    X = cmu_language().data[:, :15]
    thr = 0.02 * 15
    f = Upgma().cluster(X, thr)
    labels = fcluster(linkage(X, method="average"), t=np.nextafter(thr, 0.0), criterion="distance")
    ours = np.empty(len(X), dtype=int)
    for k, r in enumerate(f.roots):
        ours[f.leaves(int(r))] = k
    # the same partition: every scipy cluster is one of our trees
    pairs = set(zip(ours.tolist(), labels.tolist(), strict=True))
    assert len(pairs) == len(set(ours.tolist())) == len(set(labels.tolist()))
    with pytest.raises(InvalidInputError, match="max_points"):
        Upgma(max_points=10).cluster(X, thr)


# ------------------------------------------------------------------------------------------------ lookup


def _plain_fig_3_8(f: Forest, x: np.ndarray, zeta_hat: float) -> int:
    """Fig. 3-8 transcribed."""
    psi = [int(r) for r in f.roots]
    while True:
        d = [float(np.linalg.norm(x - f.values[p])) for p in psi]
        p = psi[int(np.argmin(d))]
        if min(d) < zeta_hat or p < f.n_leaves:
            return p
        psi = [int(c) for c in f.children[p]]


def test_lookup_is_fig_3_8_and_keeps_its_documented_bound() -> None:
    L = cmu_language()
    # queries the language has not seen: the same clip segmented with another criterion
    st = segment(list(cmu()), CHAIN, SumOfSquares(1.0))
    queries = encode(list(cmu()), CHAIN, st, 5)
    assert len(queries) > 10
    for space in ("J(4:6)", "J(4:8)", "J(1:8)"):
        s = L.space(space)
        f = L.forest(space)
        eps_hat, zeta_hat = L.threshold(space)
        Q = queries[:, s.columns(5)]
        nodes, dist = L.lookup(space, Q)
        assert nodes.tolist() == [_plain_fig_3_8(f, q, zeta_hat) for q in Q]
        np.testing.assert_allclose(dist, np.linalg.norm(f.values[nodes] - Q, axis=1), atol=1e-12)
        assert ((dist < zeta_hat) | f.is_leaf(nodes)).all()
        # greedy, not exhaustive: within D* + (h + h*) eps_hat / 2 of the nearest node of all trees
        all_d = np.linalg.norm(f.values[None, :, :] - Q[:, None, :], axis=2)
        best = all_d.argmin(axis=1)
        root_of = np.array([f.ancestors(int(q))[-1] for q in range(f.n_nodes)])
        bound = all_d.min(axis=1) + (f.height[root_of[nodes]] + f.height[root_of[best]]) * eps_hat / 2
        assert (dist <= np.maximum(zeta_hat, bound) + 1e-12).all()
    # zeta = 0 maps a stroke of the data onto its own leaf; a huge zeta onto its root
    f = L.forest("J(1:8)")
    leaves = np.arange(L.n_strokes)
    assert np.array_equal(f.path_search(leaves, 0.0), leaves)
    tops = f.path_search(leaves, 1e9)
    assert all(tops[i] == f.ancestors(i)[-1] for i in leaves)


# ------------------------------------------------------------------------------------------------ language


def _dense_inside(vectors: np.ndarray, lower: np.ndarray, upper: np.ndarray, n_via: int) -> np.ndarray:
    """Independent validity check: scipy splines through the via points, sampled 2001 times."""
    V = vectors.reshape(len(vectors), -1, n_via)
    u = np.linspace(0.0, 1.0, 2001)
    q = CubicSpline(via_times(n_via), np.moveaxis(V, 2, 0), axis=0)(u)  # (2001, N, J)
    out: np.ndarray = ((q >= lower - 1e-9) & (q <= upper + 1e-9)).all(axis=(0, 2))
    return out


def test_reconstruction_links_valid_combinations_that_include_every_stroke() -> None:
    L = cmu_language()
    lower, upper = chain_limits(cog(), CHAIN)
    # strokes whose decoded motion leaves the limits were set aside, the rest kept
    all_strokes = segment(list(cmu()), CHAIN, PARAMS.segmenter)
    M_all = encode(list(cmu()), CHAIN, all_strokes, 5)
    inside = _dense_inside(M_all, lower, upper, 5)
    assert L.n_rejected == int((~inside).sum()) and L.n_strokes == int(inside.sum())
    assert _dense_inside(L.data, lower, upper, 5).all()
    rng = np.random.default_rng(0)
    for s in L.hierarchy:
        f = L.forests[s.index]
        sl = slice(s.first, s.last + 1)
        assert _dense_inside(f.values, lower[sl], upper[sl], 5).all(), f"{s.name}: a primitive leaves the limits"
        assert f.contains(L.assignment[:, s.index], np.arange(L.n_strokes)).all()
        if s.children is None:
            continue
        lk = L.links[s.index]
        assert lk is not None and lk.count.sum() == L.n_strokes
        a, b = (L.forests[c] for c in s.children)
        row = L.link_of[:, s.index]
        # every stroke is one of the combinations of its link: its own leaves lie under both halves
        assert a.contains(lk.left[row], np.arange(L.n_strokes)).all()
        assert b.contains(lk.right[row], np.arange(L.n_strokes)).all()
        np.testing.assert_array_equal(
            L.data[:, s.columns(5)], np.concatenate([a.values[: L.n_strokes], b.values[: L.n_strokes]], axis=1)
        )
        # new combinations: any node under the left primitive with any node under the right one
        combos = []
        for link in rng.integers(0, len(lk), 40):
            ua = [q for q in range(a.n_nodes) if lk.left[link] in a.ancestors(q)]
            ub = [q for q in range(b.n_nodes) if lk.right[link] in b.ancestors(q)]
            combos.append(L.compose(s.index, int(link), int(rng.choice(ua)), int(rng.choice(ub))))
        assert _dense_inside(np.array(combos), lower[sl], upper[sl], 5).all()
        assert L.is_valid(s.index, np.array(combos)).all()
    root = L.hierarchy.root.index
    assert L.n_combinations(root) > L.n_strokes  # the generalisation: motions not in the data
    lk, children = L.links[root], L.hierarchy.root.children
    assert lk is not None and children is not None
    left = L.forests[children[0]]
    outside = next(q for q in range(left.n_nodes) if lk.left[0] not in left.ancestors(q))
    with pytest.raises(InvalidInputError, match="not under the link's primitive"):
        L.compose(root, 0, left=outside)


def test_transition_graphs_are_normalised_per_node_and_count_every_continuous_pair() -> None:
    L = cmu_language()
    pairs = L.strokes.pairs()
    assert len(pairs) > 20
    for s, g in zip(L.hierarchy, L.graphs, strict=True):
        assert g.count.sum() == len(pairs)
        sums = np.bincount(np.searchsorted(np.unique(g.source), g.source), weights=g.probability)
        np.testing.assert_allclose(sums, 1.0, atol=1e-12)
        nodes, P = g.matrix()
        rows = P.sum(axis=1)
        np.testing.assert_allclose(rows[np.isin(nodes, g.source)], 1.0, atol=1e-12)
        np.testing.assert_allclose(g.thesis_weight.sum(), g.count.sum() / len(g))
        edges = {}
        for i, j in pairs:
            e = (int(L.assignment[i, s.index]), int(L.assignment[j, s.index]))
            edges[e] = edges.get(e, 0) + 1
        assert edges == {(int(a), int(b)): int(c) for a, b, c in zip(g.source, g.target, g.count, strict=True)}
    # cycles are allowed: the torso barely moves, so its primitives repeat
    g = L.graphs[L.space("J(1:3)").index]
    assert (g.source == g.target).any()


@needs_bandai
def test_waving_makes_cycles_in_the_transition_graph() -> None:
    waves = list(bandai("dataset-2_wave-right-hand_*_001.bvh"))
    L = GesturalLanguage.build(waves, CHAIN, grouping=GROUPS, params=PARAMS, limits=cog())
    g = L.graphs[L.space("J(4:8)").index]  # the arm
    succ = {int(a): set() for a in g.source}
    for a, b in zip(g.source, g.target, strict=True):
        succ[int(a)].add(int(b))
    two_cycles = [(a, b) for a in succ for b in succ[a] if a != b and a in succ.get(b, set())]
    assert two_cycles, "a wave goes back and forth: some arm primitive must be followed by one that leads back"


# ------------------------------------------------------------------------------------------------ analysis


def test_pca_error_is_non_increasing_and_zero_at_full_rank() -> None:
    X = cmu_language().data
    X = X[:, X.std(axis=0) > 0]  # cog's wrist pitch never moves
    curve = pca_reconstruction_error(X)
    assert curve.error[0] == pytest.approx(1.0) and curve.error.size == X.shape[1] + 1
    assert (np.diff(curve.error) <= 0.0).all()
    assert curve.error[-1] < 1e-12
    for m in (1, 3, 10, 20):  # eq. 2.5 literally, through sklearn's own projection and back
        pca = PCA(n_components=m, svd_solver="full").fit(X)
        back = pca.inverse_transform(pca.transform(X))
        direct = np.sum((X - back) ** 2) / np.sum((X - X.mean(axis=0)) ** 2)
        assert curve.error[m] == pytest.approx(direct, rel=1e-9, abs=1e-12)
    assert curve.components_for(0.05) < X.shape[1]


def test_topological_error_follows_eq_5_1() -> None:
    X = cmu_language().data
    X = X[:, X.std(axis=0) > 0]
    np.testing.assert_allclose(topological_error(X, X, k=6), 1.0)
    np.testing.assert_allclose(topological_error(X, 3.0 * X + 1.0, k=6), 1.0)  # scale and shift do not count
    full = PCA(svd_solver="full").fit_transform(X)
    np.testing.assert_allclose(topological_error(X, full, k=6), 1.0, atol=1e-9)  # a rotation keeps distances
    cmp = lle_vs_pca(X, n_components=5, k=6, lle_neighbours=12)
    assert cmp.pca.shape == cmp.lle.shape == (len(X),)
    assert (np.diff(cmp.pca) >= 0).all() and np.isfinite(cmp.lle).all() and (cmp.pca > 0).all()
    with pytest.raises(InvalidInputError, match="same points"):
        topological_error(X, X[:-1])


# ------------------------------------------------------------------------------------------------ files


def test_save_load_round_trip_is_exact(tmp_path: Path) -> None:
    L = cmu_language()
    path = L.save(tmp_path / "cmu.npz")
    assert [p.name for p in tmp_path.iterdir()] == ["cmu.npz"]  # atomic: no temporary file left
    M = GesturalLanguage.load(path)
    assert M.params == L.params and M.hierarchy == L.hierarchy and M.robots == L.robots == ("cog",)
    assert M.rejected == L.rejected and M.n_rejected == L.n_rejected
    for name in ("data", "lower", "upper", "assignment", "link_of"):
        assert np.array_equal(getattr(M, name), getattr(L, name)), name
    for name in ("source", "start", "stop", "duration", "continues"):
        assert np.array_equal(getattr(M.strokes, name), getattr(L.strokes, name)), name
    for fa, fb in zip(L.forests, M.forests, strict=True):
        assert np.array_equal(fa.values, fb.values) and np.array_equal(fa.children, fb.children)
        assert fa.threshold == fb.threshold and fa.method == fb.method
    for la, lb in zip(L.links, M.links, strict=True):
        assert (la is None) == (lb is None)
        if la is not None and lb is not None:
            assert all(np.array_equal(getattr(la, k), getattr(lb, k)) for k in ("left", "right", "count"))
    for ga, gb in zip(L.graphs, M.graphs, strict=True):
        assert all(np.array_equal(getattr(ga, k), getattr(gb, k)) for k in ("source", "target", "count"))
    Q = L.data[:20]
    assert np.array_equal(M.lookup("J(1:8)", Q)[0], L.lookup("J(1:8)", Q)[0])
    with np.load(path, allow_pickle=False) as z:  # plain arrays and JSON: no pickles
        meta = json.loads(str(z["metadata"][()]))
        assert meta["format"] == FORMAT and meta["spaces"] == list(L.hierarchy.names)


def test_bad_files_raise_motion_file_errors(tmp_path: Path) -> None:
    with pytest.raises(MotionFileError, match="does not exist"):
        GesturalLanguage.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", metadata=np.array(json.dumps({"format": "kinretarget-repertoire"})))
    with pytest.raises(MotionFileError, match="not a kinretarget gestural language"):
        GesturalLanguage.load(tmp_path / "other.npz")
    path = cmu_language().save(tmp_path / "cmu.npz")
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["metadata"][()]))
    meta["version"] = 99
    np.savez(tmp_path / "newer.npz", **{**arrays, "metadata": np.array(json.dumps(meta))})
    with pytest.raises(MotionFileError, match="version 99"):
        GesturalLanguage.load(tmp_path / "newer.npz")
    del arrays["merges_03"]
    np.savez(tmp_path / "broken.npz", **arrays)
    with pytest.raises(MotionFileError, match="merges_03"):
        GesturalLanguage.load(tmp_path / "broken.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(MotionFileError, match="cannot read"):
        GesturalLanguage.load(tmp_path / "junk.npz")
    assert zipfile.is_zipfile(path)


# ------------------------------------------------------------------------------------------------ errors


def test_bad_inputs_raise_errors_that_name_the_problem() -> None:
    trajs = list(cmu())
    with pytest.raises(UnknownNameError, match=r"right_elbow_twist.*valid joints"):
        segment(trajs, [*CHAIN[:-1], "right_elbow_twist"])
    with pytest.raises(UnknownNameError, match="'nope'"):
        cmu_language().space("nope")
    with pytest.raises(InvalidInputError, match="non-empty sequence of JointTrajectory"):
        GesturalLanguage.build([], CHAIN)
    with pytest.raises(InvalidInputError, match="epsilon must be a non-negative"):
        LanguageParams(epsilon=-0.1)
    with pytest.raises(InvalidInputError, match=r"n_via .* 2\.\.50"):
        LanguageParams(n_via=1)
    with pytest.raises(InvalidInputError, match=r"min_duration .* must be below max_duration"):
        LanguageParams(min_duration=2.0, max_duration=1.0)
    with pytest.raises(InvalidInputError, match="zero-velocity epsilon must be a positive"):
        ZeroVelocity(0.0)
    with pytest.raises(InvalidInputError, match="order must be an integer"):
        ZeroAcceleration(order=0)
    with pytest.raises(InvalidInputError, match="no stroke found"):
        GesturalLanguage.build(trajs, CHAIN, params=LanguageParams(segmenter=ZeroVelocity(1e6)))
    with pytest.raises(InvalidInputError, match=r"limits must have shape \(8,\)"):
        GesturalLanguage.build(trajs, CHAIN, limits=(np.zeros(3), np.ones(3)))
    with pytest.raises(UnknownNameError, match="robot 'talos'"):
        chain_limits(kr.load_robot("talos"), CHAIN)
    with pytest.raises(InvalidInputError, match="NaN"):
        NearestPairs().cluster(np.array([[0.0, np.nan], [1.0, 2.0]]), 1.0)
    with pytest.raises(InvalidInputError, match=r"shape \(Q, 15\)"):
        cmu_language().lookup("J(4:6)", np.zeros((2, 7)))
    with pytest.raises(InvalidInputError, match=r"start must have shape \(N,\)"):
        Strokes(np.zeros(2), np.zeros(3), np.ones(2), np.ones(2), np.zeros(2, dtype=bool))


# ------------------------------------------------------------------------ the retargeting recipe (spaces.data)


def _leant(demo: Demonstration, angle: float) -> tuple[Demonstration, np.ndarray]:
    """``demo`` leant forward by ``angle`` [rad] at the waist, and the turns ``R (T, 3, 3)``: every keypoint but
    the hips turned about the hip line (horizontal, :func:`torso_angles`) through the pelvis."""
    y_hips = demo["left_hip"] - demo["right_hip"]
    y_hips[:, 2] = 0.0
    R = Rotation.from_rotvec(angle * y_hips / np.linalg.norm(y_hips, axis=1, keepdims=True)).as_matrix()
    p_pelvis = demo["pelvis"]
    keypoints = {
        k: v if k.endswith("_hip") else np.einsum("tij,tj->ti", R, v - p_pelvis) + p_pelvis
        for k, v in demo.keypoints.items()
    }
    return Demonstration.from_arrays(demo.time, keypoints, source="leant"), R


def test_the_chest_frame_leans_with_the_spine_and_the_body_frame_does_not() -> None:
    demo = read_clip(_data_module().cmu_file()[0]).slice(0, 200)
    R_world_chest = demo.chest_frames()
    assert np.allclose(np.einsum("tji,tjk->tik", R_world_chest, R_world_chest), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R_world_chest), 1.0)
    spine = demo["neck"] - demo["pelvis"]
    assert np.allclose(R_world_chest[:, :, 2], spine / np.linalg.norm(spine, axis=1, keepdims=True))
    assert (np.einsum("ti,ti->t", R_world_chest[:, :, 1], demo["left_shoulder"] - demo["right_shoulder"]) > 0).all()
    # a lean turns the chest frame with the body and leaves the upright body frame upright: the arms in the
    # chest frame (the language, whose torso joints take the lean) do not move, in the body frame they do
    leant, R_lean = _leant(demo, 0.3)
    assert np.allclose(leant.chest_frames(), R_lean @ R_world_chest, atol=1e-12)
    assert np.allclose(leant.body_frames()[0][:, :, 2], [0.0, 0.0, 1.0])
    for side in ("left", "right"):
        p_chest = demo.arm_path(side, R_world_chest, arm_length=0.5)
        assert np.allclose(leant.arm_path(side, leant.chest_frames(), arm_length=0.5), p_chest, atol=1e-12)
        assert not np.allclose(leant.arm_path(side, leant.body_frames()[0], arm_length=0.5), p_chest, atol=1e-3)
    # the lean is the torso's: the chest in the hips frame turns by the lean about the hips' y axis
    R_hips_chest = Rotation.from_euler("ZYX", torso_angles(demo, R_world_chest)).as_matrix()
    R_hips_leant = Rotation.from_euler("ZYX", torso_angles(leant, leant.chest_frames())).as_matrix()
    assert np.allclose(R_hips_leant, Rotation.from_euler("y", 0.3).as_matrix() @ R_hips_chest, atol=1e-9)


def test_arm_path_scales_the_demonstrators_arm_to_the_given_length() -> None:
    demo = read_clip(_data_module().cmu_file()[0]).slice(0, 200)
    R_world_body, _ = demo.body_frames()
    big = Demonstration.from_arrays(demo.time, {k: 1.7 * v for k, v in demo.keypoints.items()})
    for side in ("left", "right"):
        upper, fore = demo.arm_lengths(side)
        p_body = demo.in_frames(f"{side}_wrist", R_world_body, origin=f"{side}_shoulder")
        assert np.array_equal(demo.arm_path(side, R_world_body, arm_length=upper + fore), p_body)
        # the retargeter's scaling is a length, so a taller demonstrator gives the same path
        p_demo = demo.arm_path(side, R_world_body, arm_length=0.6)
        assert np.allclose(big.arm_path(side, R_world_body, arm_length=0.6), p_demo)
        stretched = np.linalg.norm(p_demo, axis=1)
        assert stretched.max() <= 0.6 * 1.05  # a stretched arm reaches about the length, not past it
    with pytest.raises(UnknownNameError, match="side 'middle'"):
        demo.arm_path("middle", R_world_body, arm_length=0.6)  # type: ignore[arg-type]


def test_the_trajectory_cache_key_covers_every_source_of_the_recipe() -> None:
    """A change of any function the recipe calls gives a new cache key (``file_trajectories``)."""
    package = ROOT / "kinretarget"
    covered = {f for g in spaces_data._TRAJECTORY_RECIPE for f in package.glob(g)}
    assert all(any(package.glob(g)) for g in spaces_data._TRAJECTORY_RECIPE), "a glob of the recipe matches nothing"
    for piece in (
        spaces_data.clip_trajectory,
        spaces_data.torso_angles,
        Demonstration.chest_frames,
        Demonstration.arm_path,
        Demonstration.arm_lengths,
        PoseSelector.track,
        JointTrajectory.from_configurations,
    ):
        assert Path(inspect.getsourcefile(piece) or "") in covered, piece.__qualname__
    # the key is a hash of those sources: leaving one out changes it
    without = [g for g in spaces_data._TRAJECTORY_RECIPE if g != "demonstration.py"]
    assert spaces_data._recipe_code(spaces_data._TRAJECTORY_RECIPE) != spaces_data._recipe_code(without)


def test_recipe_options_are_checked_at_the_edge() -> None:
    with pytest.raises(UnknownNameError, match="preset 'kinect'; valid presets: 'bandai', 'cmu'"):
        read_clip(_data_module().cmu_file()[0], "kinect")  # type: ignore[arg-type]
    with pytest.raises(UnknownNameError, match="hand 'both'"):
        spaces_data.read_path(_data_module().cmu_file()[0], "both")  # type: ignore[arg-type]
    with pytest.raises(UnknownNameError, match="side 'up'"):
        cog_chain("up")  # type: ignore[arg-type]
