"""The batch command: ``retarget-batch`` (a corpus onto robots, on Dask; docs/batch.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from kinretarget.options import MAPPINGS

__all__ = ["add_commands"]


def _cmd_retarget_batch(args: argparse.Namespace) -> int:
    from kinretarget.batch import BatchSettings, JobOptions, retarget_corpus

    settings = BatchSettings(
        robots=tuple(args.robot),
        options=JobOptions(
            mapping=args.mapping, keep_time=args.keep_time, simulate=args.simulate, plots=not args.no_plots
        ),
        workers=args.workers,
        address=args.address,
        retries=args.retries,
        engine=not args.in_process,
        chunk=args.chunk,
    )

    def report(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    try:
        summary = retarget_corpus(args.corpus, Path(args.out), settings, report=report)
    except KeyboardInterrupt:
        print("kinretarget: interrupted; summary.json and summary.md hold the jobs finished so far", file=sys.stderr)
        return 130
    t = summary.totals()
    print(
        f"{t['done']} done, {t['skipped']} skipped, {t['failed']} failed of {t['jobs']} jobs; {t['frames']:,} frames, "
        f"inside {t['share_inside']:.1%}, alternatives {t['share_alternative']:.1%}, held {t['share_held']:.1%}, "
        f"invalid frames {t['invalid_frames']}; {t['seconds']:.1f} s"
    )
    for outcome in summary.outcomes:
        if outcome.status == "failed":
            print(f"  failed {outcome.key}: {outcome.reason}")
    return 1 if t["failed"] else 0


def add_commands(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """The batch command: retarget-batch."""
    p = sub.add_parser(
        "retarget-batch",
        help="retarget a corpus (a folder of BVH/C3D/npz files, or a manifest .toml) onto robots, on Dask",
    )
    p.add_argument("corpus", help="a folder (walked for .bvh, .c3d, .npz) or a manifest (.toml; see docs/batch.md)")
    p.add_argument(
        "--robot",
        action="append",
        required=True,
        help="a bundled robot or a spec file (.toml); repeat for several robots",
    )
    p.add_argument("--out", required=True, help="output folder: <out>/<robot>/<clip>_<robot>.* and summary.json/.md")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default: the machine's cores)")
    p.add_argument("--address", default=None, help="join an existing Dask scheduler (tcp://host:8786)")
    p.add_argument(
        "--chunk", type=int, default=None, help="jobs per Dask task (default: from the jobs and workers, at most 16)"
    )
    p.add_argument("--simulate", action="store_true", help="also execute each trajectory in PyBullet")
    p.add_argument(
        "--retries", type=int, default=3, help="tries of a job on another worker when its worker dies (default 3)"
    )
    p.add_argument("--mapping", choices=MAPPINGS, default="nusm", help="grid mapping (default: nusm)")
    p.add_argument("--keep-time", action="store_true", help="keep the demonstrations' time stamps (no retiming)")
    p.add_argument("--no-plots", action="store_true", help="no hand-path and joint plots (most of a short clip's time)")
    p.add_argument("--in-process", action="store_true", help="no engine: every clip in this process, one by one")
    p.set_defaults(func=_cmd_retarget_batch)
