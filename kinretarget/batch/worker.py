"""One job run where it lands: its clip read, retargeted, checked and written (``kinretarget retarget``'s
pipeline, :mod:`kinretarget.batch.pipeline`), with the robots' retargeters kept for the next job.

Nothing here knows the engine: a Dask worker holds a :class:`RobotTools` in a worker plugin
(:mod:`kinretarget.batch.dask_engine`), the one-process loop holds its own.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.atomic import atomic_write_text
from kinretarget.batch.jobs import Job, Outcome
from kinretarget.batch.pipeline import execute_trajectory, read_clip, retarget_demo, write_retargeted
from kinretarget.options import MappingName

if TYPE_CHECKING:
    from kinretarget.collision import SelfCollision
    from kinretarget.outputs import OutputSet
    from kinretarget.retarget import Retargeter
    from kinretarget.robots import Robot

__all__ = ["LIMIT_SLACK", "RobotTools", "count_invalid", "load_robot_arg", "run_job"]

#: Joint values this far outside a limit [rad] count as inside (the solvers' round-off).
LIMIT_SLACK = 1e-7


@dataclass(frozen=True)
class _Tools:
    retargeter: Retargeter
    exact: SelfCollision
    """Exact meshes at zero margin: the independent check of the poses."""


@dataclass
class RobotTools:
    """The retargeters (grids, collision checkers, warm kernels) of the robots a process has met, built once
    per robot and mapping: the first job of a robot on a worker pays for them, the next ones do not."""

    _built: dict[tuple[str, str], _Tools] = field(default_factory=dict)

    def get(self, robot: str, mapping: MappingName) -> tuple[Retargeter, SelfCollision]:
        """The retargeter and exact checker of ``robot`` (a name or a spec file) with ``mapping``."""
        key = (robot, mapping)
        if key not in self._built:
            from kinretarget.collision import SelfCollision
            from kinretarget.retarget import Retargeter

            retargeter = Retargeter(load_robot_arg(robot), mapping=mapping, progress=False)
            retargeter.warm_up()  # kernels loaded now: a job's time is its own
            self._built[key] = _Tools(retargeter, SelfCollision.exact(retargeter.imitator))
        tools = self._built[key]
        return tools.retargeter, tools.exact


def load_robot_arg(name_or_spec: str) -> Robot:
    """A bundled robot by name, or the robot of a spec file (``.toml``), as ``--robot`` takes them.

    Raises:
        UnknownNameError: no bundled robot has that name (the message lists them).
        RobotSpecError, RobotModelError: the spec file or its URDF is wrong.
    """
    from kinretarget.robots import Robot, load_robot

    path = Path(name_or_spec)
    if path.suffix.lower() == ".toml":
        from kinretarget.specs import load_spec_file

        return Robot.from_spec(load_spec_file(path))
    return load_robot(name_or_spec)


def count_invalid(robot: Robot, exact: SelfCollision, Q: np.ndarray) -> int:
    """Frames of ``Q (N, nq)`` [rad] that break an arm joint's limit or collide under exact meshes."""
    bad = np.zeros(Q.shape[0], dtype=bool)
    for arm in robot.arms.values():
        qa = Q[:, arm.q_index]
        bad |= np.any((qa < arm.lower - LIMIT_SLACK) | (qa > arm.upper + LIMIT_SLACK), axis=1)
    bad |= exact.in_collision_batch(Q, threads=1)  # one core per worker: the engine spreads the clips
    return int(bad.sum())


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else '(no message)'}"


def run_job(job: Job, out: Path, digest: str, tools: RobotTools, worker: str = "") -> Outcome:
    """Run one job: read, retarget, make executable, check, (simulate), write; never raises for a bad clip.

    Args:
        job: the job.
        out: the batch's output folder.
        digest: the job's input hash (:func:`~kinretarget.batch.jobs.job_hash`), recorded with its outputs.
        tools: the process's retargeters.
        worker: who runs it (recorded in the outcome).

    Returns:
        ``done`` with the clip's figures, or ``failed`` with a one-line reason (the file cannot be read, the
        robot is unknown, the output folder cannot be written, ...).
    """
    t0, cpu0 = time.perf_counter(), time.process_time()
    try:
        outcome = _run(job, out, digest, tools, worker, t0)
    except Exception as exc:  # one broken clip fails its job, never the batch
        outcome = Outcome(job.key, "failed", _one_line(exc), seconds=time.perf_counter() - t0, worker=worker)
    return replace(outcome, cpu_seconds=time.process_time() - cpu0)


def _run(job: Job, out: Path, digest: str, tools: RobotTools, worker: str, t0: float) -> Outcome:
    demo, _ = read_clip(job.clip.path, job.clip.skeleton, job.clip.frames)  # a broken file fails before the robot loads
    retargeter, exact = tools.get(job.robot, job.options.mapping)
    robot = retargeter.imitator
    clip = retarget_demo(retargeter, demo, keep_time=job.options.keep_time)
    report = clip.report
    folder = job.folder(out)
    feasible = None
    if job.options.simulate:
        execution, _, _ = execute_trajectory(clip.trajectory, robot, folder / job.stem, mode="position")
        feasible = bool(execution.feasible)
    arm_frames = report.n_frames * len(report.arms)
    outcome = Outcome(
        key=job.key,
        status="done",
        frames=report.n_frames,
        arm_frames=arm_frames,
        inside=report.share("inside"),
        alternative=report.share("alternative"),
        held=report.share("held"),
        invalid_frames=count_invalid(robot, exact, clip.trajectory.configurations(robot)),
        retarget_seconds=report.seconds,
        worker=worker,
        feasible=feasible,
    )

    def record(files: OutputSet) -> None:
        done = {**outcome.to_dict(), "seconds": time.perf_counter() - t0}
        record = {"hash": digest, "clip": str(job.clip.path), "robot": job.robot, "outcome": done}
        atomic_write_text(files.path("_job.json"), json.dumps(record, indent=2) + "\n")

    write_retargeted(clip, robot, folder, job.stem, extra=record, plots=job.options.plots)
    return Outcome.from_dict({**outcome.to_dict(), "seconds": time.perf_counter() - t0})
