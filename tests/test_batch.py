"""Batch retargeting of a corpus (issue 21) on a real local Dask cluster of 2 worker processes.

The corpus is the bundled CMU clip cut into short pieces (BVH and npz) plus a truncated BVH and a garbage
file. One cluster serves the module; the runs build on each other: a first run with a worker killed
mid-batch, a second that resumes, a third after an output was corrupted.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from kinretarget.batch import BatchSettings, Clip, Job, JobOptions, Outcome, discover, job_hash, retarget_corpus
from kinretarget.batch.engine import EngineMissingError, dask_engine
from kinretarget.batch.pipeline import read_clip, retarget_demo, write_retargeted
from kinretarget.batch.worker import RobotTools
from kinretarget.cli import main
from kinretarget.errors import InvalidInputError, MotionFileError
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.outputs import verify_output_set
from kinretarget.trajectory import JointTrajectory

distributed = pytest.importorskip("distributed", reason="the batch extra is not installed: pip install -e '.[batch]'")

PIECES = {"piece0": (1, 121), "sub/piece1": (400, 520)}  # BVH frame lines [start, stop)
NPZ_PIECE = ("piece2", (1200, 1320))  # demonstration frames (T-pose dropped)
FRAMES = 120


def _cut_bvh(text: list[str], start: int, stop: int) -> str:
    m = text.index("MOTION")
    return "\n".join([*text[: m + 1], f"Frames: {stop - start}", text[m + 2], *text[m + 3 + start : m + 3 + stop]])


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("corpus")
    text = bundled_clip().read_text().splitlines()
    for name, (a, b) in PIECES.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / f"{name}.bvh").write_text(_cut_bvh(text, a, b) + "\n")
    name, (a, b) = NPZ_PIECE
    read_demonstration(bundled_clip()).slice(a, b).save(root / f"{name}.npz")
    (root / "broken").mkdir()
    (root / "broken" / "truncated.bvh").write_text("\n".join(text[: text.index("MOTION") - 20]))
    (root / "broken" / "garbage.c3d").write_bytes(b"\x00not a c3d file" * 64)
    (root / "notes.txt").write_text("not a motion file: not a clip")
    return root


@pytest.fixture(scope="module")
def cluster() -> Iterator[distributed.LocalCluster]:
    import dask

    from kinretarget.batch.dask_engine import WORKER_ENV

    with dask.config.set({"distributed.scheduler.allowed-failures": 3}):
        local = distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0", env=WORKER_ENV
        )
    with local:
        yield local


@pytest.fixture(scope="module")
def tools() -> RobotTools:
    """The test process's retargeters, built once for every batch of the module."""
    return RobotTools()


def _settings(cluster: distributed.LocalCluster) -> BatchSettings:
    # no plots: they take most of a short clip's time; the trajectories and reports are compared
    return BatchSettings(("hoap",), JobOptions(plots=False), address=cluster.scheduler_address)


@pytest.fixture(scope="module")
def first_run(
    corpus: Path, cluster: distributed.LocalCluster, tools: RobotTools, tmp_path_factory: pytest.TempPathFactory
) -> dict:
    """The corpus onto hoap, one worker process killed (SIGKILL) once the first clip is done."""
    out = tmp_path_factory.mktemp("out")
    killed: list[tuple[int, bool]] = []
    client = distributed.Client(cluster)

    def kill_a_busy_worker(outcome: Outcome) -> None:
        if killed or outcome.status != "done":
            return
        pids = client.run(os.getpid)
        busy = [addr for addr, keys in client.processing().items() if keys and addr in pids]
        victim = (busy or list(pids))[0]
        killed.append((pids[victim], bool(busy)))
        os.kill(pids[victim], signal.SIGKILL)

    summary = retarget_corpus(corpus, out, _settings(cluster), report=None, on_outcome=kill_a_busy_worker, tools=tools)
    client.close()
    return {"out": out, "summary": summary, "killed": killed}


def test_discovery_walks_the_folder_for_motion_files(corpus: Path) -> None:
    names = [c.name for c in discover(corpus)]
    assert names == sorted(["broken/garbage", "broken/truncated", "piece0", "sub/piece1", "piece2"])


def test_a_broken_file_fails_its_clip_and_a_killed_worker_loses_nothing(first_run: dict) -> None:
    summary, out = first_run["summary"], first_run["out"]
    assert [busy for _, busy in first_run["killed"]] == [True]  # a worker died with a job in hand
    t = summary.totals()
    assert (t["jobs"], t["done"], t["failed"], t["skipped"], t["not_run"]) == (5, 3, 2, 0, 0)
    reasons = {o.key: o.reason for o in summary.outcomes if o.status == "failed"}
    assert set(reasons) == {"hoap/broken/truncated_hoap", "hoap/broken/garbage_hoap"}
    assert all(r.startswith("MotionFileError:") and "\n" not in r for r in reasons.values())
    assert t["frames"] == 3 * FRAMES and t["invalid_frames"] == 0
    assert 0.9 <= t["share_inside"] <= 1.0 and t["share_held"] < 0.05
    for o in summary.finished:
        job_dir, stem = (out / o.key).parent, Path(o.key).name
        assert verify_output_set(job_dir, stem) == [], o.key
        assert not (job_dir / f"{stem}_hands.png").exists()  # plots=False
    written = json.loads((out / "summary.json").read_text())
    assert written["done"] == 3 and len(written["outcomes"]) == 5
    assert "truncated" in (out / "summary.md").read_text()


def test_batch_outputs_are_those_of_one_clip_retargeting(
    first_run: dict, corpus: Path, tools: RobotTools, tmp_path: Path
) -> None:
    # the BVH piece through the `kinretarget retarget` command, the npz piece through the library calls
    assert (
        main(["retarget", str(corpus / "sub" / "piece1.bvh"), "--robot", "hoap", "--out", str(tmp_path), "--quiet"])
        == 0
    )
    retargeter, _ = tools.get("hoap", "nusm")
    demo, _ = read_clip(corpus / f"{NPZ_PIECE[0]}.npz")
    write_retargeted(
        retarget_demo(retargeter, demo), retargeter.imitator, tmp_path, f"{NPZ_PIECE[0]}_hoap", plots=False
    )
    for name in ("sub/piece1", NPZ_PIECE[0]):
        stem, folder = f"{Path(name).name}_hoap", first_run["out"] / "hoap" / Path(name).parent
        one, batch = (JointTrajectory.load(d / f"{stem}.npz") for d in (tmp_path, folder))
        assert one.joint_names == batch.joint_names
        assert np.array_equal(one.time, batch.time) and np.array_equal(one.positions, batch.positions)
        assert np.array_equal(one.status, batch.status)
        assert (tmp_path / f"{stem}.csv").read_bytes() == (folder / f"{stem}.csv").read_bytes()
        a, b = (json.loads((d / f"{stem}_report.json").read_text()) for d in (tmp_path, folder))
        assert _untimed(a) == _untimed(b)


def _untimed(report: object) -> object:
    """A report's json without its timings (``seconds`` and ``frames_per_second``, at any depth)."""
    if isinstance(report, dict):
        return {k: _untimed(v) for k, v in report.items() if k not in ("seconds", "frames_per_second")}
    return report


def test_chunked_tasks_give_each_job_its_own_outcome_and_the_same_outputs(
    first_run: dict, corpus: Path, cluster: distributed.LocalCluster, tools: RobotTools, tmp_path: Path
) -> None:
    from dataclasses import replace

    from kinretarget.batch.dask_engine import MAX_CHUNK, TASKS_PER_WORKER, chunk_size

    # three jobs to a task: a broken clip fails its job, never its chunk's others
    settings = replace(_settings(cluster), chunk=3)
    summary = retarget_corpus(corpus, tmp_path, settings, report=None, tools=tools)
    t = summary.totals()
    assert (t["jobs"], t["done"], t["failed"]) == (5, 3, 2) and "3 jobs per task" in summary.engine
    for o in summary.finished:
        a, b = (JointTrajectory.load(d / f"{o.key}.npz") for d in (tmp_path, first_run["out"]))
        assert np.array_equal(a.positions, b.positions) and np.array_equal(a.time, b.time)
    # enough tasks per worker to even out the end, never more than MAX_CHUNK jobs in one
    assert chunk_size(5, 2) == 1 and chunk_size(193, 2) == 193 // (2 * TASKS_PER_WORKER)
    assert chunk_size(10_000, 2) == MAX_CHUNK and chunk_size(0, 4) == 1
    with pytest.raises(InvalidInputError, match="--chunk"):
        replace(settings, chunk=0)


def test_a_second_run_skips_everything_done(
    first_run: dict, corpus: Path, cluster: distributed.LocalCluster, tools: RobotTools
) -> None:
    out = first_run["out"]
    npz = out / "hoap" / "piece0_hoap.npz"
    before = npz.stat().st_mtime_ns
    summary = retarget_corpus(corpus, out, _settings(cluster), report=None, tools=tools)
    t = summary.totals()
    assert (t["done"], t["skipped"], t["failed"]) == (0, 3, 2)
    assert npz.stat().st_mtime_ns == before
    assert t["frames"] == 3 * FRAMES  # the skipped jobs' figures come from their records


def test_a_corrupted_output_is_redone(first_run: dict, corpus: Path, tools: RobotTools) -> None:
    out = first_run["out"]
    npz = out / "hoap" / "piece2_hoap.npz"
    good = JointTrajectory.load(npz).positions
    npz.write_bytes(npz.read_bytes()[:100])  # cut short, as a full disk would leave it
    # the resume rule does not depend on the engine: in this process, with its warm retargeter (a worker
    # restarted after the kill above would first load its own)
    settings = BatchSettings(("hoap",), JobOptions(plots=False), engine=False)
    summary = retarget_corpus(corpus, out, settings, report=None, tools=tools)
    t = summary.totals()
    assert (t["done"], t["skipped"], t["failed"]) == (1, 2, 2)
    assert [o.key for o in summary.outcomes if o.status == "done"] == ["hoap/piece2_hoap"]
    assert np.array_equal(JointTrajectory.load(npz).positions, good)


def test_the_command_resumes_and_reports_the_failed_clips(
    first_run: dict, corpus: Path, cluster: distributed.LocalCluster, capsys: pytest.CaptureFixture[str]
) -> None:
    out, address = str(first_run["out"]), cluster.scheduler_address
    command = ["retarget-batch", str(corpus), "--robot", "hoap", "--out", out, "--address", address, "--no-plots"]
    assert main(command) == 1  # some clips failed
    printed = capsys.readouterr()
    assert printed.out.startswith("0 done, 3 skipped, 2 failed of 5 jobs; 360 frames")
    assert "failed hoap/broken/truncated_hoap: MotionFileError" in printed.out
    assert "[5/5]" in printed.err  # the last progress line
    assert main(["retarget-batch", str(corpus), "--robot", "nosuch", "--out", out, "--address", address]) == 2
    assert "unknown robot 'nosuch'" in capsys.readouterr().err
    assert main(["retarget-batch", str(corpus), "--robot", "hoap", "--out", out, "--workers", "0"]) == 2
    assert "--workers must be at least 1" in capsys.readouterr().err


def test_the_hash_follows_every_input(corpus: Path, tmp_path: Path) -> None:
    clip = Clip(tmp_path / "a.bvh", "a")
    clip.path.write_bytes((corpus / "piece0.bvh").read_bytes())
    base = job_hash(Job(clip, "hoap"))
    assert job_hash(Job(clip, "hoap")) == base
    changed = [
        Job(clip, "g1"),
        Job(clip, "hoap", JobOptions(mapping="usm")),
        Job(clip, "hoap", JobOptions(plots=False)),
        Job(Clip(clip.path, "a", frames=(0, 50)), "hoap"),
        Job(Clip(clip.path, "a", skeleton="cmu"), "hoap"),
    ]
    assert len({job_hash(j) for j in changed} | {base}) == len(changed) + 1
    clip.path.write_bytes(clip.path.read_bytes() + b"\n")
    assert job_hash(Job(clip, "hoap")) != base


def test_a_manifest_run_interrupted_writes_the_summary_so_far_and_resumes(
    corpus: Path, tools: RobotTools, tmp_path: Path
) -> None:
    manifest = tmp_path / "corpus.toml"
    manifest.write_text(
        f'[defaults]\nskeleton = "cmu"\n\n[[clip]]\npath = "{corpus / "piece0.bvh"}"\nframes = [0, 60]\n\n'
        f'[[clip]]\npath = "{corpus / "sub" / "piece1.bvh"}"\nname = "second"\n'
    )
    clips = discover(manifest)
    assert [(c.name, c.skeleton, c.frames) for c in clips][1] == ("second", "cmu", None)
    assert clips[0].frames == (0, 60) and clips[0].name.endswith("piece0_0-60")
    settings = BatchSettings(("hoap",), JobOptions(plots=False), engine=False)

    def interrupt(outcome: Outcome) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        retarget_corpus(manifest, tmp_path / "out", settings, report=None, on_outcome=interrupt, tools=tools)
    so_far = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert so_far["interrupted"] and (so_far["done"], so_far["not_run"]) == (1, 1)
    summary = retarget_corpus(manifest, tmp_path / "out", settings, report=None, tools=tools)
    assert (summary.count("skipped"), summary.count("done")) == (1, 1)
    assert {o.frames for o in summary.outcomes} == {60, FRAMES}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[[clip]]\npath = "a.bvh"\nfps = 3\n', "valid keys: path, skeleton, frames, name"),
        ('[[clip]]\npath = "a.bvh"\nframes = [5, 2]\n', "0 <= start < stop"),
        ('[[clip]]\npath = "a.bvh"\n[[clip]]\npath = "a.npz"\n', "would write the same outputs"),
        ("title = 'no clips'\n", "[[clip]] tables"),
    ],
)
def test_bad_manifests_say_what_is_wrong(tmp_path: Path, text: str, message: str) -> None:
    manifest = tmp_path / "m.toml"
    manifest.write_text(text)
    with pytest.raises(InvalidInputError, match=message.replace("[", r"\[").replace("]", r"\]")):
        discover(manifest)
    with pytest.raises(MotionFileError, match="manifest"):
        discover(tmp_path / "missing.toml")


def test_without_dask_the_error_says_how_to_install_it(monkeypatch: pytest.MonkeyPatch) -> None:
    import kinretarget.batch

    monkeypatch.delitem(sys.modules, "kinretarget.batch.dask_engine", raising=False)
    monkeypatch.delattr(kinretarget.batch, "dask_engine", raising=False)  # `from pkg import mod` reads it first
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(EngineMissingError, match=r"pip install 'kinretarget\[batch\]'"):
        dask_engine()


def test_importing_the_batch_loads_no_engine() -> None:
    code = "import sys, kinretarget.batch.run; print(sorted({'dask', 'distributed'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def _settings_seen() -> tuple[str, str, bool]:
    import dask

    return (
        str(dask.config.get("distributed.admin.tick.interval")),
        str(dask.config.get("distributed.worker.memory.monitor-interval")),
        bool(dask.config.get("distributed.worker.profile.enabled")),
    )


def test_the_local_cluster_runs_quieter_monitors_and_no_work_stealing() -> None:
    from kinretarget.batch.dask_engine import LOCAL_CONFIG, connect

    with connect(1, None, retries=1) as client:
        # a nanny hands its configuration to its worker over the environment: LOCAL_CONFIG reaches both
        assert set(client.run(_settings_seen).values()) == {("1s", "1s", False)}
        assert "stealing" not in client.run_on_scheduler(lambda dask_scheduler: list(dask_scheduler.extensions))
        nannies = list(client.cluster.workers.values())  # type: ignore[union-attr]
        assert [n.memory_manager.memory_monitor_interval for n in nannies] == [1.0]
    assert LOCAL_CONFIG["distributed.scheduler.work-stealing"] is False


def test_a_worker_without_a_nanny_reads_the_same_settings_from_its_environment() -> None:
    from kinretarget.batch.dask_engine import LOCAL_CONFIG, WORKER_ENV

    code = "import dask, distributed, json, sys; print(json.dumps({k: dask.config.get(k) for k in sys.argv[1:]}))"
    env = {**os.environ, **WORKER_ENV}
    out = subprocess.run(
        [sys.executable, "-c", code, *LOCAL_CONFIG], env=env, capture_output=True, text=True, check=True
    )
    assert json.loads(out.stdout) == LOCAL_CONFIG
