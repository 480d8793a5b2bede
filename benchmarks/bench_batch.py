"""Batch retargeting throughput on Dask (issue 21): 1 and 2 workers against the one-process loop.

Measured in one run on the same jobs (every Bandai clip of ``../shared`` onto hoap when it is there, read
only; else the bundled CMU clip cut into 2 s pieces):

- the plain loop: every job in this process, its retargeter warm (``run_in_process``);
- Dask with 1 and 2 worker processes, each worker warmed first (its retargeter built, as on its first job),
  timed from the first submission to the last outcome; the cluster's start and warm-up are printed apart;
- the engine's overhead per clip: (1-worker time - loop time) / clips, as a share of the median clip's
  retargeting time (``RetargetReport.seconds``) and of its whole job (read, retarget, check, write);
- the scheduler's own overhead at scale: 10,000 no-op tasks carrying the real jobs (``noop_task``);
- ``--rounds`` interleaved rounds of the loop, the loop with one-thread collision batches, 2 workers and the
  machine's own two-process ceiling (a pure-Python loop alone and two copies at once, :func:`machine_ceiling`),
  and the same jobs in two plain processes at once without any engine (:func:`two_plain_processes`), and on 2
  Dask workers started without a nanny (:func:`connect_without_nannies`, a probe: the engine keeps its
  nannies, which restart a worker that dies): this machine's speed drifts by +-15-30 % within minutes, so the
  ratios are taken within a round.

Goals (issue 21): >= 1.8x the loop's throughput with 2 workers; overhead <= 5 % of a median Bandai clip.

    python benchmarks/bench_batch.py [--clips N] [--plots] [--tasks 10000] [--rounds 3] [--chunk N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

SHARED = Path(__file__).resolve().parents[2] / "shared"
BANDAI = SHARED / "data" / "mocap" / "bandai"
os.environ.setdefault("KINRETARGET_CACHE", str(Path(__file__).resolve().parents[1] / ".cache"))
# the loop runs like one worker: one numba thread (the workers' WORKER_ENV), so that the ratios compare cores
os.environ.setdefault("NUMBA_NUM_THREADS", "1")


def corpus(folder: Path, limit: int) -> tuple[list, str]:
    """The clips: every Bandai BVH (read in place), else pieces of the bundled clip written to ``folder``."""
    from kinretarget.batch import Clip
    from kinretarget.io import bundled_clip, read_demonstration

    if BANDAI.is_dir():
        files = sorted(BANDAI.glob("dataset-*/*.bvh"))
        clips = [Clip(f, f"{f.parent.name}/{f.stem}") for f in files]
        source = f"Bandai ({len(files)} clips in ../shared)"
    else:
        demo = read_demonstration(bundled_clip())
        clips = []
        for i, start in enumerate(range(0, demo.n_frames - 240, 240)):
            path = folder / f"piece{i:02d}.npz"
            demo.slice(start, start + 240).save(path)
            clips.append(Clip(path, path.stem))
        source = f"the bundled CMU clip in {len(clips)} pieces of 240 frames (../shared absent)"
    return (clips[:limit] if limit else clips), source


def _warm(robot: str, mapping: str, dask_worker: object = None) -> int:
    """Build a worker's retargeter, as its first job would (``Client.run`` passes the worker)."""
    from kinretarget.batch.dask_engine import worker_tools

    worker_tools(dask_worker)[0].get(robot, mapping)  # type: ignore[arg-type]
    return os.getpid()


def on_dask(
    workers: int, todo: list, out: Path, task: object = None, chunk: int | None = None, connect: object = None
) -> tuple[float, float, list]:
    """(start + warm-up time [s], run time [s], outcomes) of ``todo`` on a local cluster of ``workers``, ``chunk``
    jobs per task (default: ``chunk_size``, as ``retarget_corpus`` cuts them); ``connect``: the cluster
    (default: the engine's, ``dask_engine.connect``)."""
    from kinretarget.batch import dask_engine as engine

    t0 = time.perf_counter()
    with (connect or engine.connect)(workers, None, retries=3) as client:  # type: ignore[operator]
        client.run(_warm, "hoap", "nusm")
        started = time.perf_counter() - t0
        t1 = time.perf_counter()
        kwargs: dict[str, object] = {} if task is None else {"task": task}
        kwargs["chunk"] = engine.chunk_size(len(todo), workers) if chunk is None else chunk
        outcomes = engine.run_futures(client, todo, out, lambda o: None, **kwargs)
        return started, time.perf_counter() - t1, outcomes


@contextmanager
def connect_without_nannies(workers: int, address: str | None, retries: int) -> Iterator[object]:
    """``dask_engine.connect``'s local cluster, its workers started as plain ``dask worker --no-nanny``
    processes (the same environment and plugin); nothing restarts a worker that dies."""
    import subprocess
    import sys

    from distributed import Client, LocalCluster

    from kinretarget.batch import dask_engine as engine

    cluster = LocalCluster(n_workers=0, processes=True, dashboard_address=":0")
    env = os.environ | engine.WORKER_ENV | {"PYTHONPATH": str(Path(__file__).resolve().parent)}
    command = [sys.executable, "-m", "distributed.cli.dask_worker", cluster.scheduler_address, "--no-nanny"]
    command += ["--nthreads", "1", "--no-dashboard"]
    quiet = subprocess.DEVNULL
    procs = [subprocess.Popen(command, env=env, stdout=quiet, stderr=quiet) for _ in range(workers)]
    with cluster, Client(cluster) as client:
        try:
            client.wait_for_workers(workers)
            client.register_plugin(engine.ToolsPlugin(), name=engine.PLUGIN_NAME)
            yield client
        finally:
            client.retire_workers(close_workers=True)
            for proc in procs:
                proc.kill()
                proc.wait()


def _loop(todo: list, out: Path, tools: object, one_thread: bool) -> tuple[float, list]:
    """(wall time [s], outcomes) of the plain loop; ``one_thread``: its collision batches on one thread, as
    in a worker (``OMP_NUM_THREADS=1``, read by ``collision.default_threads`` at each call)."""
    from kinretarget.batch.run import run_in_process

    before = os.environ.get("OMP_NUM_THREADS")
    if one_thread:
        os.environ["OMP_NUM_THREADS"] = "1"
    try:
        t0 = time.perf_counter()
        outcomes = run_in_process(todo, out, tools, lambda o: None)  # type: ignore[arg-type]
        return time.perf_counter() - t0, outcomes
    finally:
        if before is None:
            os.environ.pop("OMP_NUM_THREADS", None)
        else:
            os.environ["OMP_NUM_THREADS"] = before


def _cpu(outcomes: list) -> float:
    """CPU time per job [s] (every thread of the process that ran it)."""
    return sum(o.cpu_seconds for o in outcomes) / len(outcomes)


_SPIN = "s = 0\nfor i in range(12_000_000):\n    s += i * i % 7\n"


def machine_ceiling() -> float:
    """The machine's own two-process ceiling: (time of a pure-Python loop alone) x 2 / (time of two copies at
    once). No shared data, no engine: what two busy processes get from this machine's two cores."""
    import subprocess
    import sys

    def spin(copies: int) -> float:
        t0 = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, "-c", _SPIN]) for _ in range(copies)]
        for proc in procs:
            proc.wait()
        return time.perf_counter() - t0

    # one and two in turn, three times each: the machine drifts within seconds
    alone, pairs = [], []
    for _ in range(3):
        alone.append(spin(1))
        pairs.append(spin(2))
    return 2.0 * statistics.mean(alone) / statistics.mean(pairs)


_TOOLS: dict[str, object] = {}


def _plain_warm(_: int) -> int:
    """A plain process's retargeter, built before the timing (the pool's first map)."""
    from kinretarget.batch.worker import RobotTools

    os.environ["OMP_NUM_THREADS"] = "1"  # as in a Dask worker
    if "tools" not in _TOOLS:
        _TOOLS["tools"] = RobotTools()
    _TOOLS["tools"].get("hoap", "nusm")  # type: ignore[attr-defined]
    time.sleep(0.5)  # both processes take one warm-up each
    return os.getpid()


def _plain_half(args: tuple[list, str]) -> float:
    """One half of the jobs in a plain process; its CPU time [s]."""
    from kinretarget.batch.run import run_in_process

    todo, out = args
    c0 = time.process_time()
    run_in_process(todo, Path(out), _TOOLS["tools"], lambda o: None)  # type: ignore[arg-type]
    return time.process_time() - c0


def two_plain_processes(todo: list, out: Path) -> tuple[float, float]:
    """(wall time [s], CPU per job [s]) of the jobs split in two halves (alternate jobs) run by two plain
    processes at once, no engine: the real work's ceiling on two of this machine's cores."""
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(2) as pool:
        pool.map(_plain_warm, [0, 1], chunksize=1)
        t0 = time.perf_counter()
        cpu = pool.map(_plain_half, [(todo[0::2], str(out / "a")), (todo[1::2], str(out / "b"))], chunksize=1)
        return time.perf_counter() - t0, sum(cpu) / len(todo)


def rounds(todo: list, scratch: Path, tools: object, n_rounds: int, chunk: int | None) -> list[dict[str, float]]:
    """``n_rounds`` rounds of loop, one-thread loop and 2 Dask workers, interleaved so that the machine's drift
    (the loop alone varies by +-15 % from run to run here) falls on all three alike."""
    from kinretarget.batch.dask_engine import chunk_size

    results = []
    for r in range(n_rounds):
        t_loop, loop = _loop(todo, scratch / f"loop{r}", tools, one_thread=False)
        t_one, one = _loop(todo, scratch / f"one{r}", tools, one_thread=True)
        started, t_two, two = on_dask(2, todo, scratch / f"dask2-{r}", chunk=chunk)
        _, t_bare, _ = on_dask(2, todo, scratch / f"bare{r}", chunk=chunk, connect=connect_without_nannies)
        t_plain, cpu_plain = two_plain_processes(todo, scratch / f"plain{r}")
        ceiling = machine_ceiling()
        row = {"loop": t_loop, "one": t_one, "two": t_two, "bare": t_bare, "start": started, "ceiling": ceiling}
        row |= {"plain": t_plain, "cpu_plain": cpu_plain}
        row |= {"cpu_loop": _cpu(loop), "cpu_one": _cpu(one), "cpu_two": _cpu(two)}
        results.append(row)
        print(
            f"round {r + 1}: loop {t_loop:.1f} s ({row['cpu_loop'] * 1000:.0f} ms CPU per clip), one-thread loop "
            f"{t_one:.1f} s ({row['cpu_one'] * 1000:.0f} ms), 2 workers ({chunk or chunk_size(len(todo), 2)} jobs per "
            f"task) {t_two:.1f} s ({row['cpu_two'] * 1000:.0f} ms; started in {started:.1f} s): "
            f"{t_loop / t_two:.2f}x the loop, {t_one / t_two:.2f}x the one-thread loop; without nannies "
            f"{t_bare:.1f} s, {t_loop / t_bare:.2f}x the loop; two plain processes "
            f"{t_plain:.1f} s ({cpu_plain * 1000:.0f} ms), {t_loop / t_plain:.2f}x the loop; "
            f"the pure-Python two-process ceiling now {ceiling:.2f}x"
        )
    return results


def main() -> None:  # long: one measurement after the other, printed as it goes
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clips", type=int, default=0, help="use the first N clips (default: all)")
    parser.add_argument("--plots", action="store_true", help="draw each clip's two plots, as kinretarget retarget")
    parser.add_argument("--tasks", type=int, default=10_000, help="no-op tasks of the scheduler run")
    parser.add_argument("--chunk", type=int, default=None, help="jobs per Dask task (default: chunk_size)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds of loop and 2 workers")
    args = parser.parse_args()
    from kinretarget.batch import Job, JobOptions, job_hash
    from kinretarget.batch.dask_engine import chunk_size, noop_task
    from kinretarget.batch.worker import RobotTools

    scratch = Path(tempfile.mkdtemp(prefix="kinretarget-bench-batch-"))
    clips, source = corpus(scratch, args.clips)
    options = JobOptions(plots=args.plots)
    todo = [(job, job_hash(job)) for job in (Job(c, "hoap", options) for c in clips)]
    print(f"machine: {os.cpu_count()} cores, shared with other work; corpus: {source}; robot hoap; plots {args.plots}")
    tools = RobotTools()
    t0 = time.perf_counter()
    tools.get("hoap", "nusm")
    print(
        f"grids and kernels of hoap in this process: {time.perf_counter() - t0:.1f} s (built once, before any worker)"
    )
    _loop(todo[:20], scratch / "warm", tools, one_thread=False)  # the first calls' lazy imports and caches

    t_loop, loop = _loop(todo, scratch / "loop", tools, one_thread=False)
    done = [o for o in loop if o.status == "done"]
    frames = sum(o.frames for o in done)
    med_retarget = statistics.median(o.retarget_seconds for o in done)
    med_job = statistics.median(o.seconds for o in done)
    print(
        f"one-process loop: {len(todo)} clips ({len(done)} done, {frames:,} frames) in {t_loop:.1f} s: "
        f"{len(todo) / t_loop:.2f} clips/s, {frames / t_loop:,.0f} frames/s; median clip "
        f"{statistics.median(o.frames for o in done):.0f} frames, retargeting {med_retarget * 1000:.1f} ms, "
        f"whole job {med_job * 1000:.1f} ms"
    )
    started, t_run, outcomes = on_dask(1, todo, scratch / "dask1", chunk=args.chunk)
    # the time the worker was not inside a job: submission, scheduling, transfer, result handling
    idle = (t_run - sum(o.seconds for o in outcomes)) / len(todo)
    print(
        f"dask, 1 worker: started and warmed in {started:.1f} s; {sum(o.status == 'done' for o in outcomes)} done "
        f"in {t_run:.1f} s, {t_loop / t_run:.2f}x the loop; engine overhead per clip {idle * 1000:.1f} ms outside "
        f"the jobs = {idle / med_retarget:.1%} of the median clip's retargeting, {idle / med_job:.1%} of its whole "
        f"job (goal <= 5 %)"
    )
    results = rounds(todo, scratch, tools, args.rounds, args.chunk)
    loop_ratios = sorted(r["loop"] / r["two"] for r in results)
    one_ratios = sorted(r["one"] / r["two"] for r in results)
    t_two = statistics.median(r["two"] for r in results)
    print(
        f"2 workers over {args.rounds} interleaved rounds: median {statistics.median(loop_ratios):.2f}x the loop "
        f"(each round: {', '.join(f'{x:.2f}' for x in loop_ratios)}), median "
        f"{statistics.median(one_ratios):.2f}x the one-thread loop ({', '.join(f'{x:.2f}' for x in one_ratios)}); "
        f"goal >= 1.8x; median {frames / t_two:,.0f} frames/s"
    )
    ceilings = sorted(r["ceiling"] for r in results)
    print(
        f"the machine's two-process ceiling (a pure-Python loop alone and two copies at once): median "
        f"{statistics.median(ceilings):.2f}x ({', '.join(f'{x:.2f}' for x in ceilings)}); 2 workers / loop / ceiling: "
        f"median {statistics.median(r['loop'] / r['two'] / r['ceiling'] for r in results):.0%}"
    )
    bare = sorted(r["loop"] / r["bare"] for r in results)
    print(
        f"2 workers without nannies (a probe): median {statistics.median(bare):.2f}x the loop "
        f"({', '.join(f'{x:.2f}' for x in bare)}); over the engine's 2 workers in the same round: median "
        f"{statistics.median(r['two'] / r['bare'] for r in results):.2f}x"
    )
    plain = sorted(r["loop"] / r["plain"] for r in results)
    print(
        f"two plain processes (the same jobs, no engine): median {statistics.median(plain):.2f}x the loop "
        f"({', '.join(f'{x:.2f}' for x in plain)}); Dask's 2 workers / two plain processes: median "
        f"{statistics.median(r['plain'] / r['two'] for r in results):.0%}"
    )
    many = [todo[i % len(todo)] for i in range(args.tasks)]
    for chunk in (1, args.chunk or chunk_size(len(many), 2)):
        started, t_run, outcomes = on_dask(2, many, scratch / "noop", task=noop_task, chunk=chunk)
        print(
            f"scheduler: {len(outcomes):,} no-op jobs carrying real jobs on 2 workers, {chunk} per task, in "
            f"{t_run:.1f} s: {t_run / len(outcomes) * 1000:.2f} ms per job ({len(outcomes) / t_run:,.0f} jobs/s), "
            f"{t_run / len(outcomes) / med_retarget:.1%} of the median clip's retargeting"
        )
    print(f"outputs in {scratch}")


if __name__ == "__main__":
    main()
