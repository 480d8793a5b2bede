"""The jobs of a batch (one per clip and robot), their input hash, their outcome, and the resume rule.

A job's outputs are ``<out>/<robot>/<clip name>_<robot>.*``: the five files of ``kinretarget retarget``
plus ``_job.json`` (the input hash and the outcome), all one :class:`~kinretarget.outputs.OutputSet`
written last, and with ``simulate`` the execution set before it. A job is done, and skipped when the
batch runs again, when its set is complete (every file matches the set's manifest) and its recorded hash
is the hash of its inputs now: the clip's bytes, its options, the robot (a spec file's bytes too) and
kinretarget's version. Anything else (a missing, partial or corrupted set, an edited clip, a new
option or version) runs the job again.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

from kinretarget.batch.corpus import Clip
from kinretarget.options import MappingName
from kinretarget.outputs import verify_output_set

__all__ = ["Job", "JobOptions", "Outcome", "finished_outcome", "job_hash"]

Status = Literal["done", "skipped", "failed"]


@dataclass(frozen=True)
class JobOptions:
    """The options every job of a batch shares."""

    mapping: MappingName = "nusm"
    """The grid mapping (``"nusm"`` or ``"usm"``)."""
    keep_time: bool = False
    """Keep the demonstration's time stamps (default: retimed to the joints' limits)."""
    simulate: bool = False
    """Also execute each trajectory in PyBullet (position control) and write its execution report."""
    plots: bool = True
    """Draw the hand-path and joint plots (PNG) of each clip, as ``kinretarget retarget`` does; they take
    most of a short clip's time (docs/batch.md), so a large corpus may go without them."""


@dataclass(frozen=True)
class Job:
    """One clip onto one robot."""

    clip: Clip
    robot: str
    """A bundled robot's name or a robot spec file (``.toml``)."""
    options: JobOptions = field(default_factory=JobOptions)

    @property
    def robot_label(self) -> str:
        """The robot's name in output paths (a spec file's stem)."""
        return Path(self.robot).stem if self.robot.lower().endswith(".toml") else self.robot

    @property
    def key(self) -> str:
        """A unique, readable name of the job (its outputs' relative stem)."""
        return f"{self.robot_label}/{self.clip.name}_{self.robot_label}"

    def folder(self, out: Path) -> Path:
        """The folder of the job's outputs."""
        return (out / self.key).parent

    @property
    def stem(self) -> str:
        """The file-name start of the job's outputs."""
        return Path(self.key).name


def _file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def job_hash(job: Job) -> str:
    """SHA-256 of the job's inputs: clip bytes, clip and batch options, robot (spec bytes), version.

    Raises:
        OSError: the clip (or the robot's spec file) cannot be read.
    """
    from kinretarget import __version__

    robot_file = Path(job.robot)
    inputs = {
        "clip": _file_digest(job.clip.path),
        "skeleton": job.clip.skeleton,
        "frames": job.clip.frames,
        "options": asdict(job.options),
        "robot": job.robot_label,
        "robot_spec": _file_digest(robot_file) if robot_file.suffix.lower() == ".toml" else None,
        "version": __version__,
    }
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class Outcome:
    """What became of one job."""

    key: str
    """The job's :attr:`Job.key`."""
    status: Status
    reason: str = ""
    """Failed: one line saying why."""
    frames: int = 0
    """The clip's frames (after the calibration frames and the range)."""
    arm_frames: int = 0
    """Frames times arms: what the shares count."""
    inside: float = 0.0
    """Share of arm-frames whose mapped target was inside the reachable space."""
    alternative: float = 0.0
    """Share of arm-frames that took an alternative pose."""
    held: float = 0.0
    """Share of arm-frames that held the last valid pose."""
    invalid_frames: int = 0
    """Frames of the executable trajectory that break a joint limit or collide under exact meshes."""
    seconds: float = 0.0
    """The job's time on its worker: read, retarget, check, write [s]."""
    cpu_seconds: float = 0.0
    """The CPU time of the job's process during the job [s] (its wall time minus what other processes took)."""
    retarget_seconds: float = 0.0
    """The retargeting alone (:attr:`RetargetReport.seconds`) [s]."""
    worker: str = ""
    feasible: bool | None = None
    """With ``simulate``: whether PyBullet executed the trajectory feasibly; ``None``: not simulated."""

    def to_dict(self) -> dict[str, Any]:
        """The outcome as plain JSON values."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Outcome:
        """The outcome of :meth:`to_dict`."""
        names = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in data.items() if k in names})


def finished_outcome(job: Job, out: Path, digest: str) -> Outcome | None:
    """The recorded outcome of ``job`` when its outputs are complete and were made from inputs of hash
    ``digest``; ``None`` when the job must run (again)."""
    folder = job.folder(out)
    if verify_output_set(folder, job.stem):
        return None
    if job.options.simulate and verify_output_set(folder, f"{job.stem}_execution"):
        return None
    try:
        record = json.loads((folder / f"{job.stem}_job.json").read_text(encoding="utf-8"))
        if record.get("hash") != digest:
            return None
        return Outcome.from_dict(record["outcome"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
