"""A corpus retargeted onto robots: :func:`retarget_corpus`, the library call behind
``kinretarget retarget-batch``.

The steps: discover the clips (:mod:`kinretarget.batch.corpus`), make a job per clip and robot, hash
their inputs and skip those whose outputs are complete and match (:mod:`kinretarget.batch.jobs`), build
(or load) each robot's grids and kernels once in this process so that no worker builds them and all
workers load them from the cache, run the jobs on the engine (or in this process), write the summary.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

from kinretarget.batch.corpus import Clip, discover
from kinretarget.batch.engine import dask_engine
from kinretarget.batch.jobs import Job, JobOptions, Outcome, finished_outcome, job_hash
from kinretarget.batch.summary import CorpusSummary, Progress, summarize
from kinretarget.batch.worker import RobotTools, run_job
from kinretarget.errors import InvalidInputError

__all__ = ["BatchSettings", "make_jobs", "retarget_corpus", "run_in_process"]


@dataclass(frozen=True)
class BatchSettings:
    """How a batch runs."""

    robots: tuple[str, ...]
    """Bundled robots' names or robot spec files (``.toml``)."""
    options: JobOptions = field(default_factory=JobOptions)
    workers: int | None = None
    """Worker processes of the local cluster (default: the machine's cores); ignored with ``address``."""
    address: str | None = None
    """An existing Dask scheduler to join (``tcp://host:8786``); ``None``: start a local cluster."""
    retries: int = 3
    """How often a job whose worker died is tried on another before it fails (local cluster)."""
    engine: bool = True
    """``False``: run the jobs one by one in this process (no Dask needed; the baseline of the benchmark)."""
    chunk: int | None = None
    """Jobs per Dask task (default: :func:`~kinretarget.batch.dask_engine.chunk_size`, from the jobs and the
    workers)."""

    def __post_init__(self) -> None:
        if not self.robots:
            raise InvalidInputError("a batch needs at least one robot: --robot NAME (kinretarget robots lists them)")
        if self.workers is not None and self.workers < 1:
            raise InvalidInputError(f"--workers must be at least 1, got {self.workers}")
        if self.retries < 0:
            raise InvalidInputError(f"--retries must be 0 or more, got {self.retries}")
        if self.chunk is not None and self.chunk < 1:
            raise InvalidInputError(f"--chunk must be at least 1 job per task, got {self.chunk}")


def make_jobs(clips: Sequence[Clip], robots: Sequence[str], options: JobOptions) -> list[Job]:
    """A job per clip and robot, robot by robot."""
    return [Job(clip, robot, options) for robot in robots for clip in clips]


def _hashed(jobs: Sequence[Job], out: Path) -> tuple[list[tuple[Job, str]], list[Outcome]]:
    """The jobs to run with their input hash, and the outcomes of those already done (or unreadable)."""
    todo: list[tuple[Job, str]] = []
    known: list[Outcome] = []
    for job in jobs:
        try:
            digest = job_hash(job)
        except OSError as exc:
            known.append(Outcome(job.key, "failed", f"cannot read {job.clip.path}: {exc.strerror or exc}"))
            continue
        done = finished_outcome(job, out, digest)
        if done is None:
            todo.append((job, digest))
        else:
            known.append(Outcome.from_dict({**done.to_dict(), "status": "skipped"}))
    return todo, known


def run_in_process(
    todo: Sequence[tuple[Job, str]], out: Path, tools: RobotTools, on_outcome: Callable[[Outcome], None]
) -> list[Outcome]:
    """The plain loop: every job in this process, one after the other."""
    outcomes = []
    for job, digest in todo:
        outcome = run_job(job, out, digest, tools, worker=f"pid {os.getpid()}")
        outcomes.append(outcome)
        on_outcome(outcome)
    return outcomes


def _prebuild(
    todo: Sequence[tuple[Job, str]], settings: BatchSettings, tools: RobotTools, say: Callable[[str], None]
) -> None:
    """Each robot's grids and kernels built or loaded once here, before any worker needs them."""
    for robot in settings.robots:
        if any(job.robot == robot for job, _ in todo):
            t0 = time.perf_counter()
            tools.get(robot, settings.options.mapping)
            say(f"grids and kernels of {robot} ready in {time.perf_counter() - t0:.1f} s")


@dataclass
class _Collector:
    """Gathers the outcomes as they come and prints the progress line (at most one a second, and the last)."""

    progress: Progress
    say: Callable[[str], None]
    on_outcome: Callable[[Outcome], None] | None
    outcomes: list[Outcome] = field(default_factory=list)
    engine: str = ""
    _last_line: float = 0.0  # when the progress line was last printed [s, perf_counter]

    def __call__(self, outcome: Outcome) -> None:
        self.outcomes.append(outcome)
        self.progress.add(outcome)
        if self.on_outcome is not None:
            self.on_outcome(outcome)
        now = time.perf_counter()
        if now - self._last_line >= 1.0 or self.progress.finished == self.progress.total:
            self._last_line = now
            self.say(self.progress.line(now))


def _run_jobs(
    engine: ModuleType | None,
    todo: Sequence[tuple[Job, str]],
    out: Path,
    settings: BatchSettings,
    tools: RobotTools,
    collect: _Collector,
) -> None:
    """The jobs in this process (no engine) or on the Dask cluster."""
    if engine is None:
        collect.engine = "in-process"
        run_in_process(todo, out, tools, collect)
        return
    collect.engine = "dask"
    if not todo:
        return
    workers = settings.workers or os.cpu_count() or 1
    with engine.connect(workers, settings.address, settings.retries) as client:
        n = len(client.scheduler_info()["workers"])
        chunk = settings.chunk if settings.chunk is not None else engine.chunk_size(len(todo), n)
        collect.engine = f"dask, {n} workers, {chunk} jobs per task"
        engine.run_futures(client, todo, out, collect, chunk=chunk)


def retarget_corpus(
    source: str | Path,
    out: str | Path,
    settings: BatchSettings,
    *,
    report: Callable[[str], None] | None = print,
    on_outcome: Callable[[Outcome], None] | None = None,
    tools: RobotTools | None = None,
) -> CorpusSummary:
    """Retarget every clip of ``source`` (a folder or a manifest) onto every robot; write ``summary.json``
    and ``summary.md`` in ``out``.

    Args:
        source: a corpus folder or manifest (:func:`~kinretarget.batch.corpus.discover`).
        out: the output folder (``<out>/<robot>/<clip name>_<robot>.*``).
        settings: robots, options, engine.
        report: where the progress lines go (``None``: nowhere).
        on_outcome: called with each job's outcome as it ends.
        tools: this process's retargeters, kept from an earlier batch (default: new ones, built or loaded
            from the cache here before any worker starts).

    Returns:
        The summary (also written). On Ctrl-C the summary so far is written, then the interrupt is raised.

    Raises:
        EngineMissingError: Dask is not installed (and ``settings.engine`` is on).
        MotionFileError, InvalidInputError: the corpus cannot be read.
        UnknownNameError: a robot that does not exist (before any job runs).
    """
    t0 = time.perf_counter()
    root = Path(out)
    say = report or (lambda line: None)
    root.mkdir(parents=True, exist_ok=True)
    engine = dask_engine() if settings.engine else None
    # an output folder inside the corpus folder: its trajectories (.npz) are outputs, not clips
    clips = [c for c in discover(source) if root.resolve() not in c.path.resolve().parents]
    jobs = make_jobs(clips, settings.robots, settings.options)
    todo, known = _hashed(jobs, root)
    say(
        f"{len(jobs)} jobs ({len(jobs) // len(settings.robots)} clips x {len(settings.robots)} robots): "
        f"{len(known)} done before or unreadable, {len(todo)} to run"
    )
    tools = RobotTools() if tools is None else tools
    _prebuild(todo, settings, tools, say)
    collect = _Collector(Progress(len(jobs)), say, on_outcome)
    for outcome in known:
        collect(outcome)
    try:
        _run_jobs(engine, todo, root, settings, tools, collect)
    except KeyboardInterrupt:
        seconds = time.perf_counter() - t0
        summarize(collect.outcomes, len(jobs), seconds, interrupted=True, engine=collect.engine).write(root)
        say("interrupted: the summary so far is written")
        raise
    summary = summarize(collect.outcomes, len(jobs), time.perf_counter() - t0, engine=collect.engine)
    json_path, md_path = summary.write(root)
    say(f"wrote {json_path} and {md_path}")
    return summary
