"""Batch retargeting throughput on Dask (issue 21): 1 and 2 workers against the one-process loop.

Measured in one run on the same jobs (every Bandai clip of ``../shared`` onto hoap when it is there, read
only; else the bundled CMU clip cut into 2 s pieces):

- the plain loop: every job in this process, its retargeter warm (``run_in_process``);
- Dask with 1 and 2 worker processes, each worker warmed first (its retargeter built, as on its first job),
  timed from the first submission to the last outcome; the cluster's start and warm-up are printed apart;
- the engine's overhead per clip: (1-worker time - loop time) / clips, as a share of the median clip's
  retargeting time (``RetargetReport.seconds``) and of its whole job (read, retarget, check, write);
- the scheduler's own overhead at scale: 10,000 no-op tasks carrying the real jobs (``noop_task``).

Goals (issue 21): >= 1.8x the loop's throughput with 2 workers; overhead <= 5 % of a median Bandai clip.

    python benchmarks/bench_batch.py [--clips N] [--plots] [--tasks 10000]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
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
    workers: int, todo: list, out: Path, task: object = None, chunk: int | None = None
) -> tuple[float, float, list]:
    """(start + warm-up time [s], run time [s], outcomes) of ``todo`` on a local cluster of ``workers``, ``chunk``
    jobs per task (default: ``chunk_size``, as ``retarget_corpus`` cuts them)."""
    from kinretarget.batch import dask_engine as engine

    t0 = time.perf_counter()
    with engine.connect(workers, None, retries=3) as client:
        client.run(_warm, "hoap", "nusm")
        started = time.perf_counter() - t0
        t1 = time.perf_counter()
        kwargs: dict[str, object] = {} if task is None else {"task": task}
        kwargs["chunk"] = engine.chunk_size(len(todo), workers) if chunk is None else chunk
        outcomes = engine.run_futures(client, todo, out, lambda o: None, **kwargs)
        return started, time.perf_counter() - t1, outcomes


def main() -> None:  # long: one measurement after the other, printed as it goes
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clips", type=int, default=0, help="use the first N clips (default: all)")
    parser.add_argument("--plots", action="store_true", help="draw each clip's two plots, as kinretarget retarget")
    parser.add_argument("--tasks", type=int, default=10_000, help="no-op tasks of the scheduler run")
    parser.add_argument("--chunk", type=int, default=None, help="jobs per Dask task (default: chunk_size)")
    args = parser.parse_args()
    from kinretarget.batch import Job, JobOptions, job_hash
    from kinretarget.batch.dask_engine import chunk_size, noop_task
    from kinretarget.batch.run import run_in_process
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

    t0 = time.perf_counter()
    loop = run_in_process(todo, scratch / "loop", tools, lambda o: None)
    t_loop = time.perf_counter() - t0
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
    times: dict[int, float] = {}
    idle: dict[int, float] = {}
    cpu: dict[int, float] = {}
    for workers in (1, 2):
        started, t_run, outcomes = on_dask(workers, todo, scratch / f"dask{workers}", chunk=args.chunk)
        times[workers] = t_run
        ok = sum(o.status == "done" for o in outcomes)
        # the time the worker was not inside a job: submission, scheduling, transfer, result handling
        idle[workers] = (workers * t_run - sum(o.seconds for o in outcomes)) / len(todo)
        cpu[workers] = sum(o.cpu_seconds for o in outcomes) / len(todo)
        print(
            f"dask, {workers} worker(s), {args.chunk or chunk_size(len(todo), workers)} jobs per task: started and "
            f"warmed in {started:.1f} s; {ok} done in {t_run:.1f} s: "
            f"{len(todo) / t_run:.2f} clips/s, {frames / t_run:,.0f} frames/s, {t_loop / t_run:.2f}x the loop; "
            f"time outside the jobs {idle[workers] * 1000:.1f} ms per clip and worker"
        )
    overhead = (times[1] - t_loop) / len(todo)
    print(
        f"engine overhead per clip, 1 worker: {idle[1] * 1000:.1f} ms outside the jobs = {idle[1] / med_retarget:.1%} "
        f"of the median clip's retargeting, {idle[1] / med_job:.1%} of its whole job (goal <= 5 %); by wall time "
        f"(1 worker - loop) {overhead * 1000:.1f} ms = {overhead / med_retarget:.1%}; 2 workers: "
        f"{t_loop / times[2]:.2f}x the loop (goal >= 1.8x)"
    )
    loop_cpu = sum(o.cpu_seconds for o in loop) / len(todo)
    print(
        f"CPU time per clip (the work, whatever the load): loop {loop_cpu * 1000:.0f} ms, 1 worker "
        f"{cpu[1] * 1000:.0f} ms, 2 workers {cpu[2] * 1000:.0f} ms; on 2 idle cores 2 workers would give at most "
        f"{2 * loop_cpu / cpu[2]:.2f}x the loop (2 x loop CPU / worker CPU, before scheduling and the last clips)"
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
