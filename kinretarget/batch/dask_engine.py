"""The batch on Dask distributed: a local cluster of worker processes, or an existing scheduler.

Import it only through :func:`kinretarget.batch.engine.dask_engine`, which says how to install Dask when
it is missing. Each worker holds its :class:`~kinretarget.batch.worker.RobotTools` in a worker plugin,
so a robot's grids, collision models and kernels load once per worker process. A worker process that dies
(killed, out of memory) is restarted by its nanny, and the scheduler gives its jobs to another worker, up
to ``distributed.scheduler.allowed-failures`` times per job; past that the job fails with the reason.

A task carries a *chunk* of jobs (:func:`chunk_size`): a Dask task costs a few milliseconds of scheduling
and transfer, 10 % of a short Bandai clip's retargeting, so short clips travel several to a task; each job
of a chunk still has its own outcome, written outputs and retries (a chunk whose worker died runs again).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import dask
from distributed import Client, Future, KilledWorker, LocalCluster, Worker, WorkerPlugin, as_completed, get_worker

from kinretarget.batch.jobs import Job, Outcome
from kinretarget.batch.worker import RobotTools, run_job

__all__ = [
    "LOCAL_CONFIG",
    "PLUGIN_NAME",
    "TASKS_PER_WORKER",
    "ToolsPlugin",
    "chunk_size",
    "connect",
    "noop_task",
    "retarget_task",
    "run_futures",
    "worker_tools",
]

PLUGIN_NAME = "kinretarget-robot-tools"
#: The local cluster's Dask settings. Its scheduler and nannies live in the calling process, on the same
#: cores as the workers: the event loop's tick, the system monitor and the nanny's memory poll wake less
#: often (20 ms, 500 ms, 100 ms by default), and no work stealing (the scheduler queues the tasks and hands
#: them out as workers free up). A nanny hands its own configuration to the worker it starts (over the
#: environment's), so the workers' settings are here too: no statistical profiler (it samples the running
#: job's Python stack every 10 ms). Measured in docs/batch.md.
LOCAL_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.scheduler.work-stealing": False,
}
#: The worker processes' environment: one numba and BLAS thread each, since the engine spreads the clips;
#: and :data:`LOCAL_CONFIG` spelt as Dask reads it from the environment, for a worker started without a
#: nanny (``dask worker --no-nanny``), which reads its configuration from the environment alone.
WORKER_ENV = {
    "NUMBA_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    # Dask's spelling of a setting in the environment: DASK_, dots as "__", dashes as "_", upper case
    **{"DASK_" + k.replace(".", "__").replace("-", "_").upper(): str(v) for k, v in LOCAL_CONFIG.items()},
}


#: Tasks per worker a batch is cut into at least (:func:`chunk_size`): enough for the last tasks to even out
#: between workers, few enough that the scheduling cost is shared by several jobs.
TASKS_PER_WORKER = 8
#: The most jobs in one task: a long corpus keeps a progress line that moves.
MAX_CHUNK = 16

Task = Callable[[Job, Path, str], Outcome]


def chunk_size(jobs: int, workers: int) -> int:
    """Jobs per task for ``jobs`` jobs on ``workers`` workers: at least :data:`TASKS_PER_WORKER` tasks per
    worker, at most :data:`MAX_CHUNK` jobs per task, at least 1."""
    return max(1, min(MAX_CHUNK, jobs // max(1, workers * TASKS_PER_WORKER)))


class ToolsPlugin(WorkerPlugin):
    """Holds a worker's retargeters for the worker's lifetime (a restarted worker starts a new one)."""

    name = PLUGIN_NAME

    def __init__(self) -> None:
        self.tools = RobotTools()

    def setup(self, worker: object) -> None:
        """A fresh cache per worker (the plugin is copied to each)."""
        self.tools = RobotTools()


def worker_tools(worker: Worker | None = None) -> tuple[RobotTools, str]:
    """The retargeters of ``worker`` (default: the one this task runs on), and its name (address and pid)."""
    worker = get_worker() if worker is None else worker
    plugin = worker.plugins.get(PLUGIN_NAME)
    if not isinstance(plugin, ToolsPlugin):  # a worker that joined without the plugin: give it one
        plugin = ToolsPlugin()
        worker.plugins[PLUGIN_NAME] = plugin
    return plugin.tools, f"{worker.address} (pid {os.getpid()})"


def retarget_task(job: Job, out: Path, digest: str) -> Outcome:
    """One job on the worker that runs it, with that worker's retargeters."""
    tools, name = worker_tools()
    return run_job(job, out, digest, tools, worker=name)


def noop_task(job: Job, out: Path, digest: str) -> Outcome:
    """A job that does nothing but travel: the scheduler's own overhead per task (benchmarks)."""
    return Outcome(job.key, "done", worker=os.getpid().__str__())


@contextmanager
def connect(workers: int, address: str | None, retries: int) -> Iterator[Client]:
    """A client of the scheduler at ``address``, or of a new local cluster of ``workers`` processes.

    ``retries`` is how often a job whose worker died is given to another (the local scheduler's
    ``allowed-failures``; a remote scheduler keeps its own setting).
    """
    if address is not None:
        with Client(address) as client:
            # no registration: registering again would replace the workers' warm plugins of an earlier batch;
            # each worker makes its own on its first job (worker_tools)
            yield client
        return
    with dask.config.set({**LOCAL_CONFIG, "distributed.scheduler.allowed-failures": retries}):
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            env=WORKER_ENV,
        )
    with cluster, Client(cluster) as client:
        client.register_plugin(ToolsPlugin(), name=PLUGIN_NAME)
        yield client


def _run_chunk(task: Task, jobs: Sequence[tuple[Job, str]], out: Path) -> list[Outcome]:
    """The jobs of one chunk, one after the other, on the worker that runs it."""
    return [task(job, out, digest) for job, digest in jobs]


def run_futures(
    client: Client,
    jobs: Sequence[tuple[Job, str]],
    out: Path,
    on_outcome: Callable[[Outcome], None],
    task: Task = retarget_task,
    chunk: int = 1,
) -> list[Outcome]:
    """Submit every ``(job, digest)``, ``chunk`` jobs to a task; call ``on_outcome`` for each job as its task
    ends; returns the outcomes.

    A job whose workers kept dying ends ``failed`` with that reason. On ``KeyboardInterrupt`` the jobs not
    yet finished are cancelled and the interrupt is raised again (the caller writes the summary so far).
    """
    chunks = [list(jobs[i : i + max(1, chunk)]) for i in range(0, len(jobs), max(1, chunk))]
    # one map call: the tasks travel to the scheduler in one message, not one round per task
    futures: list[Future] = client.map(_run_chunk, [task] * len(chunks), chunks, [out] * len(chunks), pure=False)
    keys: dict[object, list[Job]] = {f.key: [job for job, _ in c] for f, c in zip(futures, chunks, strict=True)}
    outcomes: list[Outcome] = []
    try:
        for future in as_completed(futures):
            for outcome in _outcomes(future, keys[future.key]):
                outcomes.append(outcome)
                on_outcome(outcome)
    finally:
        pending = [f for f in futures if not f.done()]
        if pending:
            client.cancel(pending)
    return outcomes


def _outcomes(future: Future, jobs: list[Job]) -> list[Outcome]:
    """The outcome of each job of a chunk's task (all failed with the reason when the task itself failed)."""
    try:
        result = future.result()
    except KilledWorker as exc:
        return [Outcome(job.key, "failed", f"its worker died on every try (KilledWorker: {exc})") for job in jobs]
    except Exception as exc:  # the task itself cannot fail (run_job catches), but its transport can
        return [Outcome(job.key, "failed", f"{type(exc).__name__}: {str(exc).strip()[:200]}") for job in jobs]
    if not (isinstance(result, list) and len(result) == len(jobs) and all(isinstance(o, Outcome) for o in result)):
        what = type(result).__name__
        return [Outcome(job.key, "failed", f"the task returned {what}, not {len(jobs)} Outcomes") for job in jobs]
    return result
