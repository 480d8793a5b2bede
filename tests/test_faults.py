"""Caches and faults: one rule for every cache, output sets written as a whole, and runs that are killed
(``kill -9``), run three at once on an empty cache, run again, or given a read-only cache or one that others
can write.

The end-to-end tests run the library in a subprocess the way ``kinretarget retarget --simulate`` does (a
clip retargeted onto hoap, made executable, written as an output set, executed in PyBullet and its report
written as a second set), on coarse grids so that a run with an empty cache takes seconds. Every run shares
the test session's compiled kernels (``NUMBA_CACHE_DIR``) and has its own grid and simulator caches
(``KINRETARGET_CACHE``). One test runs the command itself twice.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as pb
import pytest
import trimesh

import kinretarget as kr
from kinretarget.atomic import STALE_AFTER, atomic_write_text
from kinretarget.caches import CACHE_ENV, cache_folder
from kinretarget.files import read_versioned_npz, with_metadata
from kinretarget.grids import GridSpec, reach_grid
from kinretarget.grids import cache as grid_cache
from kinretarget.grids.cache import FILE_FORMAT, FILE_VERSION
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.jit import heal_kernel_cache, kernel_folder, sources_tag
from kinretarget.outputs import OutputSet, verify_output_set
from kinretarget.sim.model import prepare_urdf

ROOT = Path(__file__).resolve().parents[1]
STEMS = ("clip_hoap", "clip_hoap_execution")
TIMING_KEYS = {"seconds", "frames_per_second", "wall_time"}  # wall-clock times in the reports
PAST = time.time() - STALE_AFTER - 60.0

# one run of `kinretarget retarget clip --robot hoap --simulate`, through the library, on coarse grids
RUN = """
import sys
from dataclasses import replace
from pathlib import Path

import kinretarget as kr
from kinretarget.executable import make_executable
from kinretarget.grids import load_pair
from kinretarget.io import read_demonstration
from kinretarget.outputs import OutputSet
from kinretarget.retarget import Retargeter
from kinretarget.sim import PositionControl, Simulation, execute, plot_execution
from kinretarget.viz import plot_hand_paths, plot_joints

clip, out = Path(sys.argv[1]), Path(sys.argv[2])
robot = kr.load_robot("hoap")
pair = load_pair("human", "hoap")
pair = replace(
    pair,
    demonstrator_grid=replace(pair.demonstrator_grid, resolution=0.04),
    imitator_grid=replace(pair.imitator_grid, resolution=0.015),
)
retargeter = Retargeter(robot, pair=pair, progress=False)
retargeter.warm_up()
trajectory, report = retargeter.retarget(read_demonstration(clip))
trajectory, _ = make_executable(trajectory, robot)
with OutputSet(out, "clip_hoap") as files:
    trajectory.save(files.path(".npz"))
    trajectory.save(files.path(".csv"))
    report.save_json(files.path("_report.json"))
    plot_hand_paths(report, files.path("_hands.png"))
    plot_joints(trajectory, robot, files.path("_joints.png"))
with Simulation(robot, base="fixed", self_collision=True) as sim:
    execution = execute(sim, trajectory, PositionControl())
with OutputSet(out, "clip_hoap_execution") as files:
    execution.save_json(files.path(".json"))
    plot_execution(execution, files.path(".png"))
print("feasible" if execution.feasible else "infeasible")
"""


# -- running -----------------------------------------------------------------------------------------------
def _env(cache: Path) -> dict[str, str]:
    # the session's compiled kernels (warm after the first run), the run's own grid and simulator caches
    return {**os.environ, CACHE_ENV: str(cache), "NUMBA_CACHE_DIR": str(kernel_folder()), "MPLBACKEND": "Agg"}


def _start(script: Path, clip: Path, cache: Path, out: Path) -> subprocess.Popen[bytes]:
    log = out.parent / f"{out.name}.log"
    with log.open("ab") as f:
        return subprocess.Popen(
            [sys.executable, str(script), str(clip), str(out)],
            env=_env(cache),
            stdout=f,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its own process group: kill -9 reaches it and nothing else
        )


def _finish(process: subprocess.Popen[bytes], out: Path) -> str:
    process.wait(timeout=300)  # a guard against a hang, not a speed goal
    log = (out.parent / f"{out.name}.log").read_text(errors="replace")
    assert process.returncode == 0, log
    return log


def _run(script: Path, clip: Path, cache: Path, out: Path) -> str:
    return _finish(_start(script, clip, cache, out), out)


@dataclass(frozen=True)
class Reference:
    """One run on an empty cache: its outputs, the cache it filled, how long it took [s], of which sources."""

    out: Path
    cache: Path
    seconds: float
    sources: str


def _sources() -> str:
    """A hash of the package's sources: runs of different sources are not comparable."""
    return sources_tag(sorted(Path(kr.__file__).parent.rglob("*.py")))


@pytest.fixture(scope="module")
def script(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("script") / "run.py"
    path.write_text(RUN)
    return path


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    demo = read_demonstration(bundled_clip()).slice(0, 240, 4)  # 2 s of the bundled clip at 30 fps
    return demo.save(tmp_path_factory.mktemp("clip") / "clip.npz")


@pytest.fixture(scope="module")
def reference(script: Path, clip: Path, tmp_path_factory: pytest.TempPathFactory) -> Reference:
    folder = tmp_path_factory.mktemp("reference")
    if not any(Path(str(kernel_folder())).rglob("*.nbi")):  # compile the kernels first: time a run, not that
        _run(script, clip, folder / "warm-up", folder / "warm-up-out")
    sources, t0 = _sources(), time.perf_counter()
    log = _run(script, clip, folder / "cache", folder / "out")
    assert "feasible" in log
    return Reference(folder / "out", folder / "cache", time.perf_counter() - t0, sources)


# -- checking ----------------------------------------------------------------------------------------------
def _untimed(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _untimed(v) for k, v in value.items() if k not in TIMING_KEYS}
    if isinstance(value, list):
        return [_untimed(v) for v in value]
    return value


def _visible(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if not p.name.startswith(".")) if folder.is_dir() else []


def _hidden(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.name.startswith(".")) if folder.is_dir() else []


def _same_file(path: Path, expected: Path) -> None:
    """``path`` is the file ``expected`` is: byte for byte, reports but for their wall-clock times."""
    if path.name.endswith("_manifest.json"):  # lists the files and their SHA-256 (the reports' vary)
        files, wanted = (json.loads(p.read_text())["files"] for p in (path, expected))
        assert sorted(files) == sorted(wanted), path
        assert all(files[n] == wanted[n] for n in files if not n.endswith(".json")), path
    elif path.suffix == ".json":
        assert _untimed(json.loads(path.read_text())) == _untimed(json.loads(expected.read_text())), path
    else:
        assert path.read_bytes() == expected.read_bytes(), f"{path} differs from {expected}"


def _comparable(reference: Reference) -> None:
    """The runs since ``reference`` ran the same sources (not so when the checkout is edited meanwhile)."""
    assert _sources() == reference.sources, "kinretarget's sources were edited since the reference run"


def _same_outputs(out: Path, expected: Path) -> None:
    """``out`` holds the complete output sets of ``expected``, the same files."""
    assert [p.name for p in _visible(out)] == [p.name for p in _visible(expected)]
    for path in _visible(out):
        _same_file(path, expected / path.name)
    for stem in STEMS:
        assert verify_output_set(out, stem) == []


def _grid_arrays(path: Path) -> dict[str, object]:
    meta, arrays = read_versioned_npz(path, FILE_FORMAT, FILE_VERSION, "reachable grid")
    meta.pop("stats")  # the build's wall-clock time
    return {**arrays, "metadata": meta}


def _whole_cache(cache: Path, expected: Path) -> None:
    """Every cache file under its final name is one ``expected`` holds, whole (a grid the same but for its
    build time, a URDF byte for byte)."""
    for path in _visible(cache / "grids"):
        model = expected / "grids" / path.name
        assert model.is_file(), f"{path.name} is not a grid of this run"
        want = _grid_arrays(model)
        got = _grid_arrays(path)  # a torn or garbled file fails here
        assert got.keys() == want.keys() and all(np.array_equal(got[k], want[k]) for k in want), path
    for path in _visible(cache / "pybullet"):
        if path.is_file():
            assert path.read_bytes() == (expected / "pybullet" / path.name).read_bytes(), path


def _whole_outputs(out: Path, expected: Path) -> None:
    """Every output file under its final name is whole (the file of a complete run), and each output set is
    complete or reported incomplete: never a mixture vouched for by a manifest."""
    for path in _visible(out):
        if path.is_file() and not path.name.endswith(".log"):
            _same_file(path, expected / path.name)
    for stem in STEMS:
        problems = verify_output_set(out, stem)
        assert problems == [] or "was not completed" in problems[0], problems


@contextlib.contextmanager
def _read_only(folder: Path) -> Iterator[None]:
    """``folder`` and every folder in it read-only: mode bits, and for root (whom they do not stop) the
    immutable attribute."""
    folders = [folder, *(p for p in folder.rglob("*") if p.is_dir())]
    immutable = False
    try:
        for f in folders:
            f.chmod(0o555)
        if _writable(folder) and shutil.which("chattr"):
            immutable = subprocess.run(["chattr", "+i", *map(str, folders)], capture_output=True).returncode == 0
        if _writable(folder):
            pytest.skip("this user can write any folder (root without chattr): no read-only folder to test")
        yield
    finally:
        if immutable:
            subprocess.run(["chattr", "-i", *map(str, folders)], check=True)
        for f in folders:
            f.chmod(0o700)


def _writable(folder: Path) -> bool:
    try:
        (folder / ".probe").touch()
    except OSError:
        return False
    (folder / ".probe").unlink()
    return True


def _snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {
        str(p.relative_to(folder)): (p.read_bytes(), p.stat().st_mtime_ns) for p in folder.rglob("*") if p.is_file()
    }


# -- end to end --------------------------------------------------------------------------------------------
def test_runs_killed_at_random_moments_leave_whole_files_and_a_rerun_gives_the_same_result(
    script: Path, clip: Path, reference: Reference, tmp_path: Path
) -> None:
    cache, out = tmp_path / "cache", tmp_path / "out"
    rng = np.random.default_rng(13)
    length = reference.seconds  # a run on an empty cache; one that found part of it filled, once one ends
    killed = 0
    for share in rng.uniform(0.05, 0.9, size=6):  # anywhere in a run: starting, building grids, writing
        process = _start(script, clip, cache, out)
        t0 = time.perf_counter()
        try:
            process.wait(timeout=share * length)
            length = time.perf_counter() - t0  # it ended first: the next runs are no longer
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
            killed += 1
        # whatever the moment: every file under its final name is whole, no manifest vouches for a mixture
        _comparable(reference)
        _whole_cache(cache, reference.cache)
        _whole_outputs(out, reference.out)
    assert killed >= 3, "the moments should fall inside the runs"
    # what the killed runs left (temporary files, staging folders), as if the kills were long ago
    leftovers = [p for f in (out, cache / "grids", cache / "pybullet") for p in _hidden(f)]
    for p in leftovers:
        os.utime(p, (PAST, PAST))
    _run(script, clip, cache, out)
    _comparable(reference)
    _same_outputs(out, reference.out)
    _whole_cache(cache, reference.cache)
    assert sorted(p.name for p in _visible(cache / "grids")) == sorted(
        p.name for p in _visible(reference.cache / "grids")
    )
    # the rerun removed them: in the output folder at its writes, in the cache folders when it used them
    assert [p for f in (out, cache / "grids", cache / "pybullet") for p in _hidden(f)] == []


def test_three_runs_at_once_on_an_empty_cache_give_the_same_files_and_a_whole_cache(
    script: Path, clip: Path, reference: Reference, tmp_path: Path
) -> None:
    cache = tmp_path / "cache"
    outs = [tmp_path / f"out{i}" for i in range(3)]
    processes = [_start(script, clip, cache, out) for out in outs]
    for process, out in zip(processes, outs, strict=True):
        _finish(process, out)
    _comparable(reference)
    for out in outs:
        _same_outputs(out, reference.out)
    for name in ("clip_hoap.npz", "clip_hoap.csv", "clip_hoap_joints.png", "clip_hoap_execution.png"):
        assert len({(out / name).read_bytes() for out in outs}) == 1
    _whole_cache(cache, reference.cache)
    assert sorted(p.name for p in _visible(cache / "grids")) == sorted(
        p.name for p in _visible(reference.cache / "grids")
    )
    assert [p.name for p in _visible(cache / "pybullet") if p.is_file()] == [
        p.name for p in _visible(reference.cache / "pybullet") if p.is_file()
    ]
    for folder in (cache, cache / "grids", cache / "pybullet", cache / "pybullet" / "meshes"):
        assert stat.S_IMODE(folder.stat().st_mode) == 0o700, folder  # created for their owner only
    assert [p for f in (cache / "grids", cache / "pybullet") for p in _hidden(f)] == []  # no temporary file left


def test_a_rerun_on_the_filled_cache_gives_the_same_bytes_and_rewrites_nothing(
    script: Path, clip: Path, reference: Reference, tmp_path: Path
) -> None:
    before = _snapshot(reference.cache)
    _run(script, clip, reference.cache, tmp_path / "out")
    _comparable(reference)
    _same_outputs(tmp_path / "out", reference.out)  # the loaded grids give what the built ones gave
    assert _snapshot(reference.cache) == before  # every cache file loaded as it was, none rebuilt


def test_the_command_run_twice_writes_the_same_files_and_simulates_with_the_cache_it_is_given(
    clip: Path, tmp_path: Path
) -> None:
    # the session's grids of hoap (and of the human model), so that only the first use of the pair builds them
    cache = tmp_path / "cache"
    (cache / "grids").mkdir(parents=True)
    shared = Path(os.environ[CACHE_ENV]) / "grids"
    for grid in [*shared.glob("hoap_*.npz"), *shared.glob("human_*.npz")]:
        shutil.copy2(grid, cache / "grids")
    command = [sys.executable, "-m", "kinretarget.cli", "retarget", str(clip), "--robot", "hoap", "--simulate"]
    for out in ("a", "b"):
        run = subprocess.run(
            [*command, "--out", str(tmp_path / out)], env=_env(cache), capture_output=True, text=True, timeout=600
        )
        assert run.returncode == 0, run.stderr
    _same_outputs(tmp_path / "b", tmp_path / "a")
    # `simulate` writes its URDF under KINRETARGET_CACHE, not into the user's cache
    assert list((cache / "pybullet").glob("hoap-*.urdf"))


def _planted(reference: Reference, folder: Path) -> Path:
    """A cache holding the reference's grids but for hoap's left arm, planted: a whole grid of its key
    that has only every third reachable cell (a file someone else put there)."""
    shutil.copytree(reference.cache / "grids", folder / "grids")
    (planted,) = (folder / "grids").glob("hoap_left_*.npz")
    meta, arrays = read_versioned_npz(planted, FILE_FORMAT, FILE_VERSION, "reachable grid")
    shape = tuple(int(n) for n in meta["shape"])
    reachable = np.unpackbits(arrays["reachable"], count=int(np.prod(shape))).astype(bool)
    cells = np.flatnonzero(reachable)
    keep = np.zeros(cells.size, dtype=bool)
    keep[::3] = True
    reachable[cells[~keep]] = False
    arrays.update(reachable=np.packbits(reachable), witness=arrays["witness"][keep])
    np.savez_compressed(planted, **with_metadata(FILE_FORMAT, FILE_VERSION, meta, arrays))
    return planted


def test_a_grid_folder_others_can_write_is_not_used(
    script: Path, clip: Path, reference: Reference, tmp_path: Path
) -> None:
    trusted, cache = tmp_path / "trusted", tmp_path / "cache"
    _planted(reference, trusted)
    _planted(reference, cache)
    (cache / "grids").chmod(0o777)  # anyone could have put it there
    before = _snapshot(cache / "grids")
    runs = [_start(script, clip, trusted, trusted / "out"), _start(script, clip, cache, tmp_path / "out")]
    _finish(runs[0], trusted / "out")
    log = _finish(runs[1], tmp_path / "out")
    _comparable(reference)
    # in a private folder the planted grid is a valid cache entry: it changes the result
    assert (trusted / "out" / "clip_hoap.npz").read_bytes() != (reference.out / "clip_hoap.npz").read_bytes()
    # in a folder others can write it is not used: the grids are built again, in memory
    _same_outputs(tmp_path / "out", reference.out)
    assert _snapshot(cache / "grids") == before, "nothing is written into it either"
    assert f"{cache / 'grids'} can be written by its group or others (mode 0o777)" in log


def test_a_read_only_cache_gives_the_same_result(
    script: Path, clip: Path, reference: Reference, tmp_path: Path
) -> None:
    # the human model's grids are there, hoap's are not, nor is the simulator's folder
    cache = tmp_path / "cache"
    (cache / "grids").mkdir(parents=True)
    for grid in (reference.cache / "grids").glob("human_*.npz"):
        shutil.copy2(grid, cache / "grids")
    before = _snapshot(cache)
    with _read_only(cache):
        log = _run(script, clip, cache, tmp_path / "out")
    _comparable(reference)
    _same_outputs(tmp_path / "out", reference.out)
    assert _snapshot(cache) == before and not (cache / "pybullet").exists()
    assert "grids: it cannot be written (read-only)" in log
    assert "pybullet: it cannot be created" in log  # its URDF went to a temporary folder of the run


# -- the rule, one cache at a time -------------------------------------------------------------------------
def test_cache_folders_are_made_for_their_owner_only(tmp_path: Path) -> None:
    folder = cache_folder("numba", "abc", root=tmp_path / "root")
    assert folder.path == tmp_path / "root" / "numba" / "abc" and folder.readable and folder.writable
    for f in (tmp_path / "root", tmp_path / "root" / "numba", folder.path):
        assert stat.S_IMODE(f.stat().st_mode) == 0o700, f
    assert folder.work_folder() == folder.path
    # a folder above the cache's own, up to the root, that others can write also refuses it
    (tmp_path / "root" / "numba").chmod(0o770)
    refused = cache_folder("numba", "abc", root=tmp_path / "root")
    assert not refused.readable and not refused.writable and "mode 0o770" in refused.reason
    scratch = refused.work_folder()
    assert scratch is not None and tmp_path not in scratch.parents and stat.S_IMODE(scratch.stat().st_mode) == 0o700
    assert refused.work_folder() == scratch  # one temporary folder per cache and process


def test_stray_temporary_files_are_removed_at_the_next_write_in_their_folder(tmp_path: Path) -> None:
    def temporary(name: str, old: bool) -> Path:
        p = tmp_path / name
        p.write_text("half a file\n")
        if old:
            os.utime(p, (PAST, PAST))
        return p

    dead = temporary(".grid.npz.k2j4_x9q.tmp", old=True)  # a writer killed long ago
    alive = temporary(".grid.npz.a8c3mm0z.tmp", old=False)  # one writing now
    other = temporary(".notes.tmp", old=True)  # not atomic_write's: not ours to remove
    atomic_write_text(tmp_path / "report.json", "{}\n")
    assert not dead.exists() and alive.exists() and other.exists()
    assert (tmp_path / "report.json").read_text() == "{}\n"
    # an output set's folder and a cache folder are cleaned the same way (a cache even when nothing is written)
    dead = temporary(".clip_manifest.json.0a1b2c3d.tmp", old=True)
    with OutputSet(tmp_path, "other") as out:
        atomic_write_text(out.path(".npz"), "x\n")
    assert not dead.exists() and alive.exists()
    dead = temporary(".hoap_left_0123.npz.zz99yy88.tmp", old=True)
    cache_folder(root=tmp_path)
    assert not dead.exists() and alive.exists()


def test_killed_numba_writers_leave_nothing_behind(tmp_path: Path) -> None:
    index = tmp_path / "kernel.nearest_turn-10.py311.nbi"
    old = tmp_path / f"{index.name}.tmp.0123456789abcdef"
    fresh = tmp_path / f"{index.name}.tmp.fedcba9876543210"
    for p in (old, fresh):
        p.write_bytes(b"\x80\x04half")
    os.utime(old, (PAST, PAST))
    assert heal_kernel_cache(tmp_path) == [old]
    assert fresh.exists()


_TOY = """<robot name="toy">
  <link name="base">
    <inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="arm">
    <inertial><mass value="0.5"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><mesh filename="meshes/box.stl" scale="2 2 2"/></geometry></collision>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"""


def _toy(folder: Path) -> Path:
    """A URDF whose collision mesh is an ASCII STL (converted to binary for PyBullet, so cached)."""
    (folder / "meshes").mkdir(parents=True)
    box = trimesh.creation.box(extents=(0.1, 0.2, 0.3))
    (folder / "meshes" / "box.stl").write_text(str(box.export(file_type="stl_ascii")), encoding="ascii")
    urdf = folder / "toy.urdf"
    urdf.write_text(_TOY, encoding="utf-8")
    return urdf


def _box_extents(urdf: Path) -> np.ndarray:
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(urdf), useFixedBase=True, physicsClientId=client)
        lo, hi = pb.getAABB(body, 0, physicsClientId=client)
        return np.subtract(hi, lo)
    finally:
        pb.disconnect(client)


def test_the_simulator_cache_follows_the_rule_and_rebuilds_damaged_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    urdf = _toy(tmp_path / "robot")
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    first = prepare_urdf(urdf, [], robot_name="toy", free_base=False)
    folder = tmp_path / "cache" / "pybullet"
    assert first.path.parent == folder  # $KINRETARGET_CACHE, not the user's cache
    (mesh,) = (folder / "meshes").glob("box-*.stl")
    for f in (tmp_path / "cache", folder, folder / "meshes"):
        assert stat.S_IMODE(f.stat().st_mode) == 0o700, f
    urdf_bytes, mesh_bytes = first.path.read_bytes(), mesh.read_bytes()
    np.testing.assert_allclose(_box_extents(first.path), [0.2, 0.4, 0.6], atol=0.05)
    # a truncated URDF and a garbled mesh, as by a full disk or a bad block: rebuilt, not trusted
    first.path.write_bytes(urdf_bytes[: len(urdf_bytes) // 2])
    garbled = bytearray(mesh_bytes)
    garbled[100:112] = np.full(3, np.nan, dtype="<f4").tobytes()
    mesh.write_bytes(bytes(garbled))
    again = prepare_urdf(urdf, [], robot_name="toy", free_base=False)
    assert again.path == first.path and again.path.read_bytes() == urdf_bytes and mesh.read_bytes() == mesh_bytes
    mesh.write_bytes(mesh_bytes[:-30])  # truncated
    prepare_urdf(urdf, [], robot_name="toy", free_base=False)
    assert mesh.read_bytes() == mesh_bytes


def test_the_mujoco_mesh_cache_follows_the_rule_and_rebuilds_damaged_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from kinretarget.mujoco_model import build_mujoco_model

    urdf = _toy(tmp_path / "robot")
    cache = tmp_path / "cache"
    monkeypatch.setenv(CACHE_ENV, str(cache))
    model = build_mujoco_model(urdf, [], free_base=False)
    (mesh,) = (cache / "mujoco_meshes").glob("*.stl")  # under KINRETARGET_CACHE, owner-only
    assert stat.S_IMODE(mesh.parent.stat().st_mode) == 0o700
    good = mesh.read_bytes()
    mesh.write_bytes(good[:-30])  # truncated: converted again, not handed to MuJoCo
    again = build_mujoco_model(urdf, [], free_base=False)
    assert mesh.read_bytes() == good and again.nmesh == model.nmesh == 1
    # a folder others can write: nothing in it is used or written, the meshes go to a private folder
    mesh.write_bytes(b"planted")
    (cache / "mujoco_meshes").chmod(0o757)
    before = _snapshot(cache)
    planted = build_mujoco_model(urdf, [], free_base=False)
    assert planted.nmesh == 1 and np.array_equal(planted.mesh_vert, model.mesh_vert)
    assert _snapshot(cache) == before


@pytest.fixture
def full_disk(tmp_path: Path) -> Iterator[Path]:
    """A folder on a small file system that is full (a 64 kB tmpfs, filled): folders and empty files can
    still be made in it, so it passes the cache rule's write probe, but no data fits."""
    folder = tmp_path / "full"
    folder.mkdir()
    if not hasattr(os, "geteuid") or os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a small file system to fill needs root")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(folder)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs: {done.stderr.decode().strip()}")
    try:
        fd = os.open(folder / "filler", os.O_WRONLY | os.O_CREAT)
        try:
            while True:
                os.write(fd, b"\0" * 4096)
        except OSError:
            pass
        finally:
            os.close(fd)
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


def test_a_full_cache_disk_gives_the_same_results_without_the_cache(
    full_disk: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from kinretarget.mujoco_model import build_mujoco_model
    from kinretarget.spaces.data import file_trajectories

    robot, spec = kr.load_robot("hoap"), GridSpec(resolution=0.04)
    built = reach_grid(robot, "left", spec, cache=False, progress=False)
    cog, clip = kr.load_robot("cog"), _cmu_excerpt(tmp_path / "clip.bvh")
    fresh = file_trajectories([clip], cog, cache=False)
    urdf = _toy(tmp_path / "robot")
    mujoco_mesh = build_mujoco_model(urdf, [], free_base=False, cache_dir=tmp_path / "meshes").mesh_vert
    cache = full_disk / "cache"
    monkeypatch.setenv(CACHE_ENV, str(cache))
    grid = reach_grid(robot, "left", spec, progress=False)
    assert np.array_equal(grid.reachable, built.reachable) and np.array_equal(grid.witness, built.witness)
    for a, b in zip(file_trajectories([clip], cog), fresh, strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)
    prepared = prepare_urdf(urdf, [], robot_name="toy", free_base=False)
    assert Path(tempfile.gettempdir()) in prepared.path.parents and full_disk not in prepared.path.parents
    np.testing.assert_allclose(_box_extents(prepared.path), [0.2, 0.4, 0.6], atol=0.05)
    assert np.array_equal(build_mujoco_model(urdf, [], free_base=False).mesh_vert, mujoco_mesh)
    # numba: a kernel compiled but not saved is used, the run goes on (a new process: this one has its kernels)
    code = "import numpy as np, kinretarget as kr; print(kr.load_robot('hoap').arms['left'].forward_fast(np.zeros(4)))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "cannot write compiled kernels to the cache" in done.stderr
    files = [p for p in cache.rglob("*") if p.is_file()]
    assert all(p.stat().st_size == 0 for p in files), f"partial files left: {files}"


def _cmu_excerpt(path: Path, first: int = 1200, frames: int = 45) -> Path:
    """``frames`` frames of the bundled clip from ``first`` on, as a BVH."""
    lines = bundled_clip().read_text().splitlines(keepends=True)
    motion = lines.index("MOTION\n")
    body = lines[motion + 3 + first : motion + 3 + first + frames]
    path.write_text("".join([*lines[: motion + 1], f"Frames: {frames}\n", lines[motion + 2], *body]))
    return path


def test_the_language_cache_follows_the_rule(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from kinretarget.spaces.data import file_trajectories

    cog = kr.load_robot("cog")
    clip = _cmu_excerpt(tmp_path / "clip.bvh")
    fresh = file_trajectories([clip], cog, cache=False)
    cache = tmp_path / "cache"
    monkeypatch.setenv(CACHE_ENV, str(cache))
    assert not cache.exists(), "cache=False touches no cache"
    file_trajectories([clip], cog)
    folder = cache / "language-data"
    files = sorted(folder.glob("*.npz"))
    assert len(files) == 2 and stat.S_IMODE(folder.stat().st_mode) == 0o700
    # a planted file of the right name (a valid trajectory: the mirror's) in a folder others can write
    files[0].write_bytes(files[1].read_bytes())
    folder.chmod(0o777)
    before = _snapshot(cache)
    for a, b in zip(file_trajectories([clip], cog), fresh, strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)
    assert _snapshot(cache) == before, "not read, not overwritten"
    # a read-only cache: the clip is retargeted, nothing written
    folder.chmod(0o700)
    for f in files:
        f.unlink()
    with _read_only(cache):
        for a, b in zip(file_trajectories([clip], cog), fresh, strict=True):
            np.testing.assert_array_equal(a.positions, b.positions)
    assert _visible(folder) == []


@pytest.mark.parametrize("fault", ["others can write it", "read-only"])
def test_a_simulator_cache_that_cannot_be_used_gives_a_private_temporary_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fault: str
) -> None:
    urdf = _toy(tmp_path / "robot")
    cache = tmp_path / "cache"
    monkeypatch.setenv(CACHE_ENV, str(cache))
    prepare_urdf(urdf, [], robot_name="toy", free_base=False)
    before = _snapshot(cache)
    with contextlib.ExitStack() as stack:
        if fault == "read-only":
            stack.enter_context(_read_only(cache))
        else:
            (cache / "pybullet").chmod(0o757)
        prepared = prepare_urdf(urdf, [], robot_name="toy", free_base=False)
    assert cache not in prepared.path.parents and Path(tempfile.gettempdir()) in prepared.path.parents
    assert stat.S_IMODE(prepared.path.parent.stat().st_mode) == 0o700
    np.testing.assert_allclose(_box_extents(prepared.path), [0.2, 0.4, 0.6], atol=0.05)
    assert _snapshot(cache) == before  # nothing read from it was trusted, nothing written to it


def test_a_grid_cache_that_cannot_be_written_or_is_not_private_builds_in_memory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    robot = kr.load_robot("hoap")
    spec = GridSpec(resolution=0.04)
    built = reach_grid(robot, "left", spec, cache=False, progress=False)
    cache = tmp_path / "cache"
    monkeypatch.setenv(CACHE_ENV, str(cache))
    (cache / "grids").mkdir(parents=True)
    with _read_only(cache):
        grid = reach_grid(robot, "left", spec, progress=False)
    assert np.array_equal(grid.reachable, built.reachable) and np.array_equal(grid.witness, built.witness)
    assert _visible(cache / "grids") == []
    # a planted grid of the right key, in a folder others can write: not loaded, not overwritten
    path = grid_cache._cache_path(robot.name, "left", built.key)
    few = np.zeros_like(built.reachable)
    first = tuple(np.argwhere(built.reachable)[0])
    few[first] = True
    grid_cache._save(replace(built, reachable=few, witness=built.witness[:1]), path)
    assert grid_cache._load(path, built.key, spec, robot.arms["left"]) is not None  # a valid entry by itself
    (cache / "grids").chmod(0o777)
    planted = path.read_bytes()
    grid = reach_grid(robot, "left", spec, progress=False)
    assert np.array_equal(grid.reachable, built.reachable)
    assert path.read_bytes() == planted
