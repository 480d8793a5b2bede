"""The corpus summary (json + markdown) and the progress line of a batch."""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kinretarget.atomic import atomic_write_text
from kinretarget.batch.jobs import Outcome

__all__ = ["CorpusSummary", "Progress", "format_duration"]


def format_duration(seconds: float) -> str:
    """``h:mm:ss`` of a duration [s]."""
    s = max(0, round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


@dataclass(frozen=True)
class CorpusSummary:
    """Every job's outcome, and the totals: done, skipped (done by an earlier run), failed, frames, shares."""

    outcomes: tuple[Outcome, ...]
    jobs: int
    """Jobs in the batch (more than the outcomes when it was interrupted)."""
    seconds: float
    """The batch's wall-clock time [s]."""
    interrupted: bool = False
    engine: str = ""

    def count(self, status: str) -> int:
        """How many jobs ended ``"done"``, ``"skipped"`` or ``"failed"``."""
        return sum(o.status == status for o in self.outcomes)

    @property
    def finished(self) -> tuple[Outcome, ...]:
        """The outcomes with outputs (done now or by an earlier run)."""
        return tuple(o for o in self.outcomes if o.status != "failed")

    def share(self, what: str) -> float:
        """Share of arm-frames over the finished jobs ``"inside"``, ``"alternative"`` or ``"held"``."""
        total = sum(o.arm_frames for o in self.finished)
        return sum(getattr(o, what) * o.arm_frames for o in self.finished) / total if total else 0.0

    def totals(self) -> dict[str, Any]:
        """The corpus's figures as plain values."""
        done_now = [o for o in self.outcomes if o.status == "done"]
        frames_now = sum(o.frames for o in done_now)
        return {
            "jobs": self.jobs,
            "done": self.count("done"),
            "skipped": self.count("skipped"),
            "failed": self.count("failed"),
            "not_run": self.jobs - len(self.outcomes),
            "interrupted": self.interrupted,
            "frames": sum(o.frames for o in self.finished),
            "share_inside": self.share("inside"),
            "share_alternative": self.share("alternative"),
            "share_held": self.share("held"),
            "invalid_frames": sum(o.invalid_frames for o in self.finished),
            "simulated": sum(o.feasible is not None for o in self.finished),
            "feasible": sum(o.feasible is True for o in self.finished),
            "seconds": self.seconds,
            "clips_per_second": len(done_now) / self.seconds if self.seconds > 0 else 0.0,
            "frames_per_second": frames_now / self.seconds if self.seconds > 0 else 0.0,
            "engine": self.engine,
        }

    def to_json(self) -> str:
        """The totals and every outcome."""
        return json.dumps({**self.totals(), "outcomes": [o.to_dict() for o in self.outcomes]}, indent=2) + "\n"

    def to_markdown(self) -> str:
        """A page: the totals, the failed jobs with their reason, then every job."""
        t = self.totals()
        lines = [
            "# Corpus retargeting summary",
            "",
            f"{t['jobs']} jobs: {t['done']} done, {t['skipped']} skipped (done before, inputs unchanged), "
            f"{t['failed']} failed" + (f", {t['not_run']} not run (interrupted)" if t["not_run"] else "") + ".",
            "",
            f"- frames: {t['frames']:,}; inside the reachable space {t['share_inside']:.1%}, alternatives "
            f"{t['share_alternative']:.1%}, held {t['share_held']:.1%}; invalid frames {t['invalid_frames']}",
            *([f"- executed in PyBullet: {t['feasible']} of {t['simulated']} feasible"] if t["simulated"] else []),
            f"- time: {format_duration(t['seconds'])} ({t['clips_per_second']:.2f} clips/s, "
            f"{t['frames_per_second']:,.0f} frames/s){'; engine ' + self.engine if self.engine else ''}",
            "",
        ]
        failed = [o for o in self.outcomes if o.status == "failed"]
        if failed:
            lines += ["## Failed", "", *(f"- `{o.key}`: {o.reason}" for o in failed), ""]
        lines += [
            "## Jobs",
            "",
            "| job | status | frames | inside | alternatives | held | invalid | s |",
            "|---" * 8 + "|",
        ]
        lines += [
            f"| `{o.key}` | {o.status} | {o.frames} | {o.inside:.1%} | {o.alternative:.1%} | {o.held:.1%} | "
            f"{o.invalid_frames} | {o.seconds:.2f} |"
            for o in self.finished
        ]
        return "\n".join(lines) + "\n"

    def write(self, out: Path) -> tuple[Path, Path]:
        """``summary.json`` and ``summary.md`` in ``out``, each written atomically."""
        return (
            atomic_write_text(out / "summary.json", self.to_json()),
            atomic_write_text(out / "summary.md", self.to_markdown()),
        )


@dataclass
class Progress:
    """The progress line: jobs finished of all, throughput of this run, estimated time left."""

    total: int
    t0: float = field(default_factory=time.perf_counter)
    finished: int = 0
    frames: int = 0
    ran: int = 0
    failed: int = 0

    def add(self, outcome: Outcome) -> None:
        """Count one outcome (a skipped job counts as finished, not as throughput)."""
        self.finished += 1
        self.failed += outcome.status == "failed"
        if outcome.status != "skipped":
            self.ran += 1
            self.frames += outcome.frames

    def line(self, now: float | None = None) -> str:
        """``[12/40] 3.10 clips/s, 1,200 frames/s, 2 failed, ETA 0:00:09``."""
        elapsed = (time.perf_counter() if now is None else now) - self.t0
        rate = self.ran / elapsed if elapsed > 0 else 0.0
        left = self.total - self.finished
        eta = format_duration(left / rate) if rate > 0 else "?"
        fps = self.frames / elapsed if elapsed > 0 else 0.0
        return (
            f"[{self.finished}/{self.total}] {rate:.2f} clips/s, {fps:,.0f} frames/s, {self.failed} failed, ETA {eta}"
        )


def summarize(
    outcomes: Sequence[Outcome], jobs: int, seconds: float, *, interrupted: bool = False, engine: str = ""
) -> CorpusSummary:
    """The summary of ``outcomes``, in job order."""
    return CorpusSummary(tuple(sorted(outcomes, key=lambda o: o.key)), jobs, seconds, interrupted, engine)
