"""Reachable-space grids, the USM / NUSM mappings, look-up tables, the cache and the pair files.

Real models and real coal collision checks throughout; real motion capture (the bundled CMU clip, and
the Bandai-Namco files from ``../shared/data`` when present). Grids are coarse (2-5 cm) to stay fast.
"""

from __future__ import annotations

import os
import re
from dataclasses import replace
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from conftest import SHARED

import kinretarget as kr
from kinretarget.collision import SelfCollision
from kinretarget.errors import InvalidInputError, KinRetargetError, RobotSpecError, UnknownNameError
from kinretarget.grids import (
    GridSpec,
    LookupTable,
    NonUniformScaleMapping,
    NusmParams,
    PairSpec,
    ReachGrid,
    UniformScaleMapping,
    cache_dir,
    grid_key,
    list_mappings,
    list_pairs,
    load_pair,
    mapping,
    reach_bound,
    reach_grid,
)
from kinretarget.grids import cache as cache_module
from kinretarget.grids.spec import MAX_CELLS, parse_pair
from kinretarget.ik.solution import Status
from kinretarget.io.bvh import read_bvh
from kinretarget.specs import bundled_specs, shipped_dir

ROOT = Path(__file__).resolve().parents[1]
CMU_CLIP = ROOT / "kinretarget" / "data" / "cmu_13_26.bvh"
BANDAI = SHARED / "data" / "mocap" / "bandai"
CMU_JOINTS = ("LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm", "RightHand")
BANDAI_JOINTS = ("UpperArm_L", "LowerArm_L", "Hand_L", "UpperArm_R", "LowerArm_R", "Hand_R")
SIDES = ("left", "right")
# test resolutions [m]: about a twelfth of each arm's reach, so that every grid is built in about a second
RESOLUTION = {"human": 0.045, "talos": 0.045, "hoap": 0.0175, "icub": 0.025, "g1": 0.025}
IMITATORS = ("talos", "hoap", "icub", "g1")
INSIDE_GOAL = 0.99  # NUSM keeps at least this share of real frames inside the imitator's reachable space
COVERAGE_GOAL = 0.98  # share of IK-solvable valid cell centres a grid must mark


# -- fixtures ---------------------------------------------------------------------------------------------
@pytest.fixture(autouse=True)
def _private_cache(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    """Every test gets its own empty grid cache."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("KINRETARGET_CACHE", str(folder))
    return folder


@pytest.fixture(scope="session")
def checkers(robots: dict[str, kr.Robot]) -> dict[str, SelfCollision]:
    return {name: SelfCollision.build(robots[name]) for name in RESOLUTION}


@pytest.fixture(scope="session")
def grids(robots: dict[str, kr.Robot], checkers: dict[str, SelfCollision]) -> dict[tuple[str, str], ReachGrid]:
    """Coarse grids of both arms of the test robots (built once, not cached on disk)."""
    return {
        (name, side): reach_grid(
            robots[name], side, GridSpec(resolution=res), cache=False, progress=False, checker=checkers[name]
        )
        for name, res in RESOLUTION.items()
        for side in SIDES
    }


def shoulder_frame_wrists(path: Path, joints: tuple[str, ...], arm_length: float) -> dict[str, np.ndarray]:
    """Wrist positions of a BVH file in each arm's shoulder frame [m], each arm scaled to ``arm_length``.

    The file is y up. Per frame: z up, y along the horizontal part of the right-to-left shoulder line,
    x = y x z forward. Each arm is scaled so that its median upper-arm + forearm length is ``arm_length``.
    """
    motion = read_bvh(path)
    P = motion.positions()
    ls, le, lw, rs, re_, rw = (P[:, motion.index(n)] for n in joints)
    up = np.array([0.0, 1.0, 0.0])
    lateral = ls - rs
    lateral -= (lateral @ up)[:, None] * up
    y = lateral / np.linalg.norm(lateral, axis=1, keepdims=True)
    z = np.broadcast_to(up, y.shape)
    R_frame_file = np.stack([np.cross(y, z), y, z], axis=1)  # rows: the frame's axes in file coordinates
    out = {}
    for side, (s, e, w) in {"left": (ls, le, lw), "right": (rs, re_, rw)}.items():
        length = float(np.median(np.linalg.norm(e - s, axis=1) + np.linalg.norm(w - e, axis=1)))
        out[side] = arm_length / length * np.einsum("fij,fj->fi", R_frame_file, w - s)
    return out


@pytest.fixture(scope="session")
def cmu_wrists(robots: dict[str, kr.Robot]) -> dict[str, np.ndarray]:
    arm = robots["human"].arms["left"]
    wrists = shoulder_frame_wrists(CMU_CLIP, CMU_JOINTS, arm.upper_arm_length + arm.forearm_length)
    return {side: p[1:] for side, p in wrists.items()}  # frame 0 of a CMU file is the calibration pose


@pytest.fixture(scope="session")
def bandai_wrists(robots: dict[str, kr.Robot]) -> dict[str, np.ndarray]:
    files = sorted(BANDAI.glob("dataset-*/*.bvh"))
    if not files:
        pytest.skip(f"the Bandai-Namco motion files are not present under {BANDAI} (shared data, not bundled)")
    arm = robots["human"].arms["left"]
    per_file = [shoulder_frame_wrists(f, BANDAI_JOINTS, arm.upper_arm_length + arm.forearm_length) for f in files]
    return {side: np.concatenate([w[side] for w in per_file]) for side in SIDES}


def ik_valid_centres(
    robot: kr.Robot, checker: SelfCollision, grid: ReachGrid, n: int, seed: int, swivels: int = 24
) -> tuple[np.ndarray, np.ndarray]:
    """Random cells of the reach ball and whether the IK reaches each centre with a valid pose.

    Valid: some swivel of ``arm.solve`` reaches the centre (no clamp, converged, to 1e-6 m), inside the
    joint limits and free of collision under ``checker`` (the other arm at neutral).
    """
    arm = robot.arms[grid.side]
    rng = np.random.default_rng(seed)
    cells = rng.integers(0, np.asarray(grid.shape), size=(8 * n, 3))
    d = np.linalg.norm(grid.centre_of(cells), axis=1)
    cells = cells[(d > arm.reach[0]) & (d < reach_bound(arm))][:n]
    centres = grid.centre_of(cells) + arm.shoulder
    psi = np.linspace(-np.pi, np.pi, swivels, endpoint=False)
    P = np.repeat(centres, swivels, axis=0)
    sol = arm.solve(P, swivel=np.tile(psi, len(centres)))
    bad = int(Status.CLAMPED | Status.OUTSIDE_LIMITS | Status.NOT_CONVERGED)
    ok = (sol.status.astype(int) & bad) == 0
    ok &= np.linalg.norm(arm.forward_fast(sol.q)[0] - P, axis=1) < 1e-6
    idx = np.flatnonzero(ok)
    Q = np.tile(robot.q_neutral, (idx.size, 1))
    Q[:, arm.q_index] = sol.q[idx]
    valid = np.zeros(P.shape[0], dtype=bool)
    valid[idx[~checker.in_collision_batch(Q, side=grid.side)]] = True
    return cells, valid.reshape(len(centres), swivels).any(axis=1)


# -- the grid ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["human", "talos", "hoap"])
def test_every_marked_cell_has_a_valid_witness(
    name: str, robots: dict[str, kr.Robot], checkers: dict[str, SelfCollision], grids: dict
) -> None:
    robot = robots[name]
    for side in SIDES:
        grid = grids[(name, side)]
        arm = robot.arms[side]
        rng = np.random.default_rng(3)
        k = rng.choice(grid.n_reachable, size=min(300, grid.n_reachable), replace=False)
        cells, q = grid.cells[k], grid.witness[k]
        assert np.all((q >= arm.lower) & (q <= arm.upper)), "a witness outside the joint limits"
        Q = np.tile(robot.q_neutral, (len(q), 1))
        Q[:, arm.q_index] = q
        assert not checkers[name].in_collision_batch(Q, side=side).any(), "a witness in collision"
        wrist, _ = arm.forward_fast(q)
        assert np.array_equal(grid.cell_of(wrist - arm.shoulder), cells), "a witness's wrist outside its cell"
        assert np.array_equal(grid.witness_of(cells), q)


@pytest.mark.parametrize("name", ["human", "talos", "hoap", "icub", "g1"])
def test_no_cell_beyond_the_reach(name: str, robots: dict[str, kr.Robot], grids: dict) -> None:
    for side in SIDES:
        grid = grids[(name, side)]
        arm = robots[name].arms[side]
        lo = grid.origin + grid.cells * grid.resolution
        nearest = np.linalg.norm(np.clip(0.0, lo, lo + grid.resolution), axis=1)  # cell point nearest the shoulder
        limit = arm.reach[1] if arm.spherical else reach_bound(arm)
        assert nearest.max() <= limit + 1e-9, f"{name} {side}: a cell {nearest.max():.3f} m away, reach {limit:.3f} m"
        assert grid.reachable.sum() == grid.n_reachable == len(grid.centres())


@pytest.mark.parametrize("name", ["human", "hoap", "talos"])
def test_coverage_of_ik_solvable_cells(
    name: str, robots: dict[str, kr.Robot], checkers: dict[str, SelfCollision], grids: dict
) -> None:
    """Holes left by sampling are errors: cells whose centre the IK reaches with a valid pose are marked."""
    robot = robots[name]
    for side in SIDES:
        grid = grids[(name, side)]
        cells, valid = ik_valid_centres(robot, checkers[name], grid, 150, seed=11)
        assert valid.sum() >= 20, "too few solvable cells sampled to measure coverage"
        covered = grid.is_reachable(cells[valid]).mean()
        assert covered >= COVERAGE_GOAL, f"{name} {side}: only {covered:.1%} of {valid.sum()} solvable centres marked"


def test_left_and_right_grids_mirror(grids: dict) -> None:
    """The bundled arms are mirror images, so their grids agree up to sampling noise at the boundary."""
    for name in ("human", "talos", "hoap"):
        left, right = grids[(name, "left")].reachable, grids[(name, "right")].reachable
        differ = np.count_nonzero(left[:, ::-1, :] != right)
        assert differ <= 0.03 * left.sum(), f"{name}: {differ} of {left.sum()} cells differ from the mirror image"


def test_queries(grids: dict) -> None:
    grid = grids[("hoap", "left")]
    centres = grid.centres()
    assert grid.contains(centres).all()
    assert np.array_equal(grid.cell_of(centres), grid.cells)
    assert np.allclose(grid.nearest(centres), centres)
    far = np.array([[5.0, 0.0, 0.0], [0.0, -5.0, 0.0]])
    assert not grid.contains(far).any(), "points outside the bounds are not contained"
    assert not grid.in_bounds(grid.cell_of(far)).any()
    assert grid.contains(centres[0]).shape == ()
    assert grid.nearest(np.zeros((2, 5, 3))).shape == (2, 5, 3)
    assert grid.volume == pytest.approx(grid.n_reachable * grid.resolution**3)
    rr = grid.reach_along(np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]))
    assert np.all(rr.hit) and np.all(rr.r_out > rr.r_in)
    with pytest.raises(InvalidInputError):
        grid.witness_of(np.array([[0, 0, 0]]))  # a corner cell of the cube is out of reach


# -- USM ----------------------------------------------------------------------------------------------
def brute_nearest(grid: ReachGrid, p: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(p[:, None, :] - grid.centres()[None, :, :], axis=2)
    return d.min(axis=1)


def test_usm_scales_then_snaps_to_the_nearest_reachable_cell(robots: dict[str, kr.Robot], grids: dict) -> None:
    demo, imit = grids[("human", "left")], grids[("hoap", "left")]
    usm = mapping("usm", demo, imit)
    assert isinstance(usm, UniformScaleMapping)
    h, r = robots["human"].arms["left"], robots["hoap"].arms["left"]
    k = (r.upper_arm_length + r.forearm_length) / (h.upper_arm_length + h.forearm_length)
    p = np.array([[0.31, 0.12, -0.27]])
    out = usm.map(p)
    assert np.allclose(out.p_mapped, p * k, atol=1e-15)
    P = np.random.default_rng(5).uniform(-0.6, 0.6, size=(300, 3))
    out = usm.map(P)
    assert imit.contains(out.p_shoulder).all(), "snapped targets are reachable cells"
    assert np.allclose(imit.centre_of(imit.cell_of(out.p_shoulder)), out.p_shoulder), "snapped to cell centres"
    dist = np.linalg.norm(out.p_shoulder - out.p_mapped, axis=1)
    assert np.allclose(dist, brute_nearest(imit, out.p_mapped), atol=1e-12), "not the nearest reachable centre"
    assert np.array_equal(out.inside, imit.contains(P * k))
    # continuous mode: inside points are kept, outside ones go to the nearest reachable centre, flagged
    cont = usm.map(P, snap=False)
    assert np.allclose(cont.p_shoulder[cont.inside], P[cont.inside] * k)
    assert np.allclose(cont.p_shoulder[~cont.inside], out.p_shoulder[~cont.inside])
    assert 0 < cont.inside.sum() < len(P)


# -- NUSM ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("imitator", ["hoap", "talos"])
def test_nusm_maps_the_outer_reach_onto_the_imitators(imitator: str, grids: dict) -> None:
    for side in SIDES:
        demo, imit = grids[("human", side)], grids[(imitator, side)]
        nusm = mapping("nusm", demo, imit)
        assert isinstance(nusm, NonUniformScaleMapping)
        rng = np.random.default_rng(2)
        u = rng.normal(size=(400, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        # independent reference: the grids' own ray marches, at a finer step than the mapping's
        rd = demo.reach_along(u, step=demo.resolution / 8)
        ri = imit.reach_along(u, step=imit.resolution / 8)
        both = rd.hit & ri.hit
        p = rd.r_out[both, None] * u[both]
        detail = nusm.detail(p)
        # directions the warp keeps: the outer boundary goes onto the imitator's outer boundary (a ray that
        # grazes a cell corner far out may differ by a cell or two between the two step sizes)
        keep = ~detail.exact & np.isclose(detail.beta_warped, detail.beta)
        assert keep.sum() >= 100
        r_mapped = np.linalg.norm(detail.p_mapped[keep], axis=1)
        err = np.abs(r_mapped - ri.r_out[both][keep]) / imit.resolution
        assert np.quantile(err, 0.95) <= 1.5 and err.max() <= 2.5, f"{imitator} {side}: {np.sort(err)[-5:]} cells"
        # short reachable intervals (a few samples of a quarter cell) put r_out a little below the top
        share = detail.fraction[keep]
        assert np.median(share) >= 0.98 and share.min() >= 0.9, "the outer boundary is not at the top of the reach"


def test_stretched_human_arm_is_the_demonstrator_outer_reach(robots: dict[str, kr.Robot], grids: dict) -> None:
    """Analytic check of the ray march: where the stretched arm is a valid pose, r_out is l1 + l2."""
    human = robots["human"]
    arm = human.arms["left"]
    grid = grids[("human", "left")]
    rng = np.random.default_rng(4)
    q = rng.uniform(arm.lower, arm.upper, size=(2000, 4))
    q[:, 3] = 0.0  # the human elbow's stretched value (its lower limit)
    checker = SelfCollision.build(human)
    Q = np.tile(human.q_neutral, (len(q), 1))
    Q[:, arm.q_index] = q
    free = ~checker.in_collision_batch(Q, side="left")
    wrist = arm.forward_fast(q[free][:200])[0] - arm.shoulder
    length = arm.upper_arm_length + arm.forearm_length
    assert np.allclose(np.linalg.norm(wrist, axis=1), length, atol=1e-9)
    r_out = grid.reach_along(wrist).r_out
    assert np.all(r_out <= length + np.sqrt(3) * grid.resolution)
    assert np.median(np.abs(r_out - length)) <= grid.resolution


def inside_shares(grids: dict, wrists: dict[str, np.ndarray]) -> dict[tuple[str, str], dict[str, float]]:
    shares = {}
    for name in IMITATORS:
        for side in SIDES:
            demo, imit = grids[("human", side)], grids[(name, side)]
            shares[(name, side)] = {m: mapping(m, demo, imit).map(wrists[side]).inside_share for m in list_mappings()}
    return shares


def report(title: str, shares: dict[tuple[str, str], dict[str, float]]) -> None:
    print(f"\n{title}: share of frames whose mapped wrist is in a reachable imitator cell")
    for (name, side), s in shares.items():
        print(f"  {name:6s} {side:5s}  USM {s['usm']:6.1%}  NUSM {s['nusm']:6.1%}")


def test_nusm_keeps_real_motion_inside_and_beats_usm(grids: dict, cmu_wrists: dict) -> None:
    shares = inside_shares(grids, cmu_wrists)
    report("CMU 13_26", shares)
    for key, s in shares.items():
        assert s["nusm"] >= INSIDE_GOAL, f"NUSM keeps only {s['nusm']:.1%} of the CMU frames inside for {key}"
    gains = {key: s["nusm"] - s["usm"] for key, s in shares.items()}
    best = max(gains, key=lambda k: gains[k])
    assert gains[best] > 0.05, f"NUSM does not beat USM anywhere: {gains}"


def test_nusm_keeps_bandai_motion_inside(grids: dict, bandai_wrists: dict) -> None:
    shares = inside_shares(grids, bandai_wrists)
    report(f"Bandai-Namco ({len(bandai_wrists['left'])} frames)", shares)
    for key, s in shares.items():
        assert s["nusm"] >= INSIDE_GOAL, f"NUSM keeps only {s['nusm']:.1%} of the Bandai frames inside for {key}"
        assert s["nusm"] >= s["usm"]


def test_nusm_is_continuous_on_real_motion(grids: dict, cmu_wrists: dict) -> None:
    """A frame-to-frame step of the mapped wrist is never much larger than the scaled demonstrator's step."""
    demo, imit = grids[("human", "left")], grids[("talos", "left")]
    p = cmu_wrists["left"]
    mapped = mapping("nusm", demo, imit).map(p, snap=False).p_mapped
    step = np.linalg.norm(np.diff(mapped, axis=0), axis=1)
    scaled = np.linalg.norm(np.diff(p, axis=0), axis=1) * imit.stretched_length / demo.stretched_length
    assert np.all(step <= 3.0 * scaled + 2.0 * imit.resolution), "NUSM jumps between consecutive frames"


def test_mapping_shapes_and_flags(grids: dict) -> None:
    demo, imit = grids[("human", "right")], grids[("icub", "right")]
    nusm = mapping("nusm", demo, imit, NusmParams(knee=0.5))
    one = nusm.map(np.array([0.2, -0.2, -0.3]))
    assert one.p_shoulder.shape == (3,) and one.inside.shape == () and one.imit_cell.shape == (3,)
    batch = nusm.map(np.broadcast_to([0.1, -0.3, 0.0], (4, 7, 3)))
    assert batch.p_shoulder.shape == (4, 7, 3) and batch.inside.shape == (4, 7)
    inside_body = nusm.map(np.array([[0.0, 0.21, -0.1]]))  # a point in the middle of the chest
    assert not inside_body.demo_reachable[0]
    assert imit.contains(inside_body.p_shoulder).all()


# -- look-up tables -------------------------------------------------------------------------------------
def test_lookup_table_round_trip(tmp_path: Path, grids: dict) -> None:
    demo, imit = grids[("human", "left")], grids[("hoap", "left")]
    nusm = mapping("nusm", demo, imit)
    table = LookupTable.build(nusm)
    direct = nusm.map(demo.centres())
    assert np.array_equal(table.lookup(demo.centres()).imit_cell, direct.imit_cell)
    assert imit.is_reachable(table.imit_cells).all()
    path = table.save(tmp_path / "human_hoap_left")
    assert path.suffix == ".npz" and not list(tmp_path.glob("*.tmp"))
    loaded = LookupTable.load(path)
    assert loaded.meta == table.meta and loaded.mapping == "nusm"
    P = np.random.default_rng(8).uniform(-0.7, 0.7, size=(500, 3))
    a, b = table.lookup(P), loaded.lookup(P)
    for field in ("p_shoulder", "p_mapped", "inside", "demo_cell", "demo_reachable", "imit_cell"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    # a point in an unreachable demonstrator cell uses the nearest reachable demonstrator cell
    off = ~a.demo_reachable
    assert off.sum() > 50
    nearest = table.lookup(demo.nearest(P[off]))
    assert np.array_equal(a.imit_cell[off], nearest.imit_cell)
    with pytest.raises(InvalidInputError):
        LookupTable.load(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file")
    with pytest.raises(InvalidInputError):
        LookupTable.load(junk)


# -- cache ----------------------------------------------------------------------------------------------
def test_cache_loads_the_same_grid_and_keys_follow_the_spec(
    robots: dict[str, kr.Robot], _private_cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    robot = robots["hoap"]
    spec = GridSpec(resolution=0.04)
    first = reach_grid(robot, "left", spec, progress=False)
    files = list((_private_cache / "grids").glob("*.npz"))
    assert len(files) == 1 and cache_dir() == _private_cache

    def no_build(*args: object, **kwargs: object) -> ReachGrid:
        raise AssertionError("the grid was rebuilt although it is cached")

    with monkeypatch.context() as m:
        m.setattr(cache_module, "build_reach_grid", no_build)
        second = reach_grid(robot, "left", spec, progress=False)
    assert np.array_equal(first.reachable, second.reachable) and np.array_equal(first.witness, second.witness)
    assert second.key == first.key == grid_key(robot, "left", spec)
    assert grid_key(robot, "left", replace(spec, seed=1)) != first.key
    assert grid_key(robot, "left", replace(spec, resolution=0.05)) != first.key
    assert grid_key(robot, "right", spec) != first.key
    assert grid_key(robot, "left", spec, margin=0.01) != first.key
    assert grid_key(robots["talos"], "left", spec) != first.key


def test_a_grid_file_of_an_earlier_layout_is_rebuilt_without_a_warning(
    robots: dict[str, kr.Robot], _private_cache: Path, caplog: pytest.LogCaptureFixture
) -> None:
    robot = robots["hoap"]
    spec = GridSpec(resolution=0.04)
    good = reach_grid(robot, "left", spec, progress=False)
    (path,) = (_private_cache / "grids").glob("*.npz")
    # the members an earlier kinretarget wrote: a format number, no metadata
    np.savez_compressed(path, format=np.array(2), key=np.array(good.key), reachable=np.packbits(good.reachable))
    with caplog.at_level("WARNING", logger="kinretarget.grids.cache"):
        rebuilt = reach_grid(robot, "left", spec, progress=False)
    assert np.array_equal(rebuilt.reachable, good.reachable)
    assert not [r for r in caplog.records if r.levelname == "WARNING"], "an old cache file is not an error"
    assert cache_module._load(path, good.key, spec, robot.arms["left"]) is not None, "written back in the new layout"


@pytest.mark.parametrize("damage", ["garbage", "truncated", "wrong_key", "bad_witness"])
def test_corrupt_cache_is_rebuilt(robots: dict[str, kr.Robot], _private_cache: Path, damage: str) -> None:
    robot = robots["hoap"]
    spec = GridSpec(resolution=0.04)
    good = reach_grid(robot, "left", spec, progress=False)
    (path,) = (_private_cache / "grids").glob("*.npz")
    data = path.read_bytes()
    if damage == "garbage":
        path.write_bytes(b"\x00" * 100)
    elif damage == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "wrong_key":
        other = reach_grid(robot, "left", replace(spec, seed=7), progress=False, cache=False)
        cache_module._save(replace(other, key="0" * 64), path)
    else:  # parses, right key, but a witness outside the joint limits
        cache_module._save(replace(good, witness=good.witness + 10.0), path)
    rebuilt = reach_grid(robot, "left", spec, progress=False)
    assert np.array_equal(rebuilt.reachable, good.reachable)
    assert cache_module._load(path, good.key, spec, robot.arms["left"]) is not None, "the rebuilt grid was written back"


def _make_prebuilt() -> ModuleType:
    """``grids/make_prebuilt.py`` as a module (a script of the checkout, not of the package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_prebuilt", ROOT / "grids" / "make_prebuilt.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_bundled_pair_ships_its_grids_and_nothing_else() -> None:
    # a robot model, pair file, checker or build change makes new keys: rerun grids/make_prebuilt.py
    files = _make_prebuilt().wanted()
    assert len(files) >= 2 * len(list_pairs()), "one grid per imitator arm, plus the demonstrator's"
    missing = sorted(p.name for p in files if not p.is_file())
    assert not missing, f"run python grids/make_prebuilt.py: missing {missing}"
    shipped = {p.name for p in (shipped_dir("grids") / "prebuilt").glob("*.npz")}
    assert shipped == {p.name for p in files}, "stale shipped grids: run python grids/make_prebuilt.py"
    assert all(p.stat().st_size < 200_000 for p in files), "shipped grids keep the cells only"


def test_a_shipped_grid_is_the_grid_a_build_gives(robots: dict[str, kr.Robot], _private_cache: Path) -> None:
    robot = robots["hoap"]
    spec = load_pair("human", "hoap").imitator_grid
    shipped = reach_grid(robot, "left", spec, progress=False)
    assert shipped.witness is None and not list(_private_cache.glob("grids/*.npz")), "read from grids/prebuilt"
    built = reach_grid(robot, "left", spec, progress=False, shipped=False)
    assert built.witness is not None and built.key == shipped.key
    assert np.array_equal(built.reachable, shipped.reachable)
    assert built.max_reach == shipped.max_reach and np.array_equal(built.origin, shipped.origin)
    with pytest.raises(InvalidInputError, match="shipped=False"):
        shipped.witness_of(shipped.cells[:1])
    # the user cache now holds the grid with witnesses, and is read first
    assert reach_grid(robot, "left", spec, progress=False).witness is not None


def test_a_damaged_shipped_grid_is_ignored_and_the_grid_built(
    robots: dict[str, kr.Robot], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    robot = robots["hoap"]
    spec = GridSpec(resolution=0.05)
    good = reach_grid(robot, "right", spec, cache=False, progress=False)
    damaged = tmp_path / "shipped.npz"
    cache_module._save(replace(good, witness=None), damaged)
    damaged.write_bytes(damaged.read_bytes()[:200])
    monkeypatch.setattr(cache_module, "shipped_path", lambda *_: damaged)
    grid = reach_grid(robot, "right", spec, progress=False)
    assert grid.witness is not None and np.array_equal(grid.reachable, good.reachable)


def test_progress_bar_goes_to_stderr_and_can_be_silenced(
    robots: dict[str, kr.Robot], capfd: pytest.CaptureFixture[str]
) -> None:
    robot = robots["hoap"]
    reach_grid(robot, "right", GridSpec(resolution=0.05), cache=False, progress=False)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    reach_grid(robot, "right", GridSpec(resolution=0.05), cache=False, progress=True)
    out, err = capfd.readouterr()
    assert out == "" and "reach grid hoap right" in err
    # the stages stop early: the bar's total shrinks with them and it ends full, not at half
    last = [frame for frame in err.split("\r") if frame.strip()][-1]
    assert "100%" in last, last


# -- errors ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs",
    [
        {"resolution": 0.0},
        {"resolution": -0.02},
        {"resolution": float("nan")},
        {"bounds": ((0.0, 0.0, 0.0), (1.0, -1.0, 1.0))},
        {"bounds": ((0.0, 0.0), (1.0, 1.0))},
        {"bounds": ((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)), "resolution": 0.001},
        {"bounds_factor": 0.0},
        {"candidates": 0},
        {"face_fraction": 1.0},
    ],
)
def test_bad_grid_specs_raise(kwargs: dict) -> None:
    with pytest.raises(InvalidInputError):
        GridSpec(**kwargs)


def test_bad_inputs_raise(robots: dict[str, kr.Robot], grids: dict) -> None:
    robot = robots["hoap"]
    with pytest.raises(UnknownNameError, match="'left', 'right'"):
        reach_grid(robot, "middle", progress=False)
    with pytest.raises(InvalidInputError, match=f"{MAX_CELLS:,}"):
        reach_grid(robot, "left", GridSpec(resolution=0.001), progress=False)  # a cube of 420^3 cells
    with pytest.raises(InvalidInputError):
        reach_grid(robot, "left", spec="fine", progress=False)  # type: ignore[arg-type]
    demo, imit = grids[("human", "left")], grids[("hoap", "left")]
    with pytest.raises(UnknownNameError) as info:
        mapping("affine", demo, imit)
    assert "'nusm', 'usm'" in str(info.value)
    assert list_mappings() == sorted(list_mappings()) == ["nusm", "usm"]
    with pytest.raises(InvalidInputError):
        mapping("usm", demo, grids[("hoap", "right")])
    with pytest.raises(InvalidInputError):
        mapping("usm", demo, imit, NusmParams())
    usm = mapping("usm", demo, imit)
    for bad in (np.array([[0.1, np.nan, 0.0]]), np.zeros((3, 2)), "wrist"):
        with pytest.raises(InvalidInputError):
            usm.map(bad)
    with pytest.raises(InvalidInputError):
        imit.contains(np.array([np.inf, 0.0, 0.0]))
    with pytest.raises(InvalidInputError):
        NusmParams(knee=1.5)
    assert issubclass(InvalidInputError, KinRetargetError)


# -- pair files -----------------------------------------------------------------------------------------
def test_pair_files_are_honest() -> None:
    folder = shipped_dir("grids")
    files = sorted(folder.glob("*.toml"))
    pairs = list_pairs()
    assert pairs == sorted(pairs) and len(files) == len(pairs)
    for demonstrator, imitator in pairs:
        pair = load_pair(demonstrator, imitator)
        assert isinstance(pair, PairSpec)
        assert {demonstrator, imitator} <= set(kr.list_robots())
        assert pair.default_mapping in list_mappings()
        assert Path(pair.source).name == f"{demonstrator}_to_{imitator}.toml"
    two_armed = {name for name, spec in bundled_specs().items() if set(spec.arms) == {"left", "right"}} - {"human"}
    assert two_armed <= {i for d, i in pairs if d == "human"}, "a bundled two-armed robot has no pair file"
    readme = (folder / "README.md").read_text(encoding="utf-8")
    for key in ("demonstrator", "imitator", "default_mapping", "resolution", "bounds_factor", "knee", "shrink"):
        assert re.search(rf"`{key}`", readme), f"grids/README.md does not describe {key!r}"


def test_pair_spec_validation() -> None:
    with pytest.raises(UnknownNameError):
        PairSpec(demonstrator="human", imitator="nao")
    with pytest.raises(UnknownNameError):
        PairSpec(demonstrator="human", imitator="hoap", default_mapping="affine")
    with pytest.raises(UnknownNameError, match="human->talos"):
        load_pair("human", "nao")
    with pytest.raises(RobotSpecError):
        parse_pair({"imitator": "hoap"})
    with pytest.raises(RobotSpecError, match="unknown keys"):
        parse_pair({"demonstrator": "human", "imitator": "hoap", "grid": {"imitator": {"cell": 0.01}}})
    with pytest.raises(InvalidInputError):
        parse_pair({"demonstrator": "human", "imitator": "hoap", "grid": {"imitator": {"resolution": -1.0}}})
    pair = parse_pair({"demonstrator": "human", "imitator": "hoap", "nusm": {"knee": 0.5}})
    assert pair.nusm.knee == 0.5 and pair.imitator_grid == GridSpec()


# -- the documentation page ---------------------------------------------------------------------------------
def test_grids_page_python_blocks_run() -> None:
    page = ROOT / "docs" / "grids.md"
    blocks = re.findall(r"^```python[ \t]*\n(.*?)^```[ \t]*$", page.read_text(encoding="utf-8"), re.M | re.S)
    assert blocks, "docs/grids.md has no python block"
    for i, code in enumerate(blocks):  # (its speed is benchmarks/bench_grids.py's to measure)
        exec(compile(code, f"grids.md[python block {i}]", "exec"), {"__name__": f"grids_md_{i}"})
    assert str(cache_dir()) == os.environ["KINRETARGET_CACHE"], "the page's grids went to the test's cache"


def test_a_guided_build_is_deterministic_valid_and_as_complete(
    robots: dict[str, kr.Robot], checkers: dict[str, SelfCollision]
) -> None:
    # guidance skips samples whose nearest checked configurations all collide: it may only save checks,
    # never mark a cell without a valid witness, and two builds give the same grid
    from kinretarget.grids.build import build_reach_grid

    robot, arm = robots["hoap"], robots["hoap"].arms["left"]
    spec = GridSpec(resolution=0.01)
    a, b = (build_reach_grid(robot, "left", spec, checkers["hoap"], progress=False, guided=True) for _ in range(2))
    plain = build_reach_grid(robot, "left", spec, checkers["hoap"], progress=False, guided=False)
    assert np.array_equal(a.cells, b.cells) and np.array_equal(a.witness, b.witness)
    assert a.n_reachable >= 0.99 * plain.n_reachable
    Q = np.tile(robot.q_neutral, (a.n_reachable, 1))
    Q[:, arm.q_index] = a.witness
    assert np.all((a.witness >= arm.lower) & (a.witness <= arm.upper))
    assert not checkers["hoap"].in_collision_batch(Q, side="left").any()
    assert np.array_equal(a.cell_of(arm.forward_fast(a.witness)[0] - arm.shoulder), a.cells)
