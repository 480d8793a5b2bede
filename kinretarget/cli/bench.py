"""The ``benchmark`` command: ``kinretarget benchmark recognition``, the recognition benchmark of issue 15."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

__all__ = ["DATA_ENV", "add_commands"]

#: Where the Bandai-Namco clips are when ``--data`` is not given (else ``../shared/data/mocap/bandai``).
DATA_ENV = "KINRETARGET_BANDAI"


def _default_data() -> Path:
    env = os.environ.get(DATA_ENV, "").strip()
    return Path(env) if env else Path.cwd().parent / "shared" / "data" / "mocap" / "bandai"


def _cmd_recognition(args: argparse.Namespace) -> int:
    from kinretarget.recognition.benchmark import bandai_performances, evaluate, plot_confusions

    data = Path(args.data) if args.data is not None else _default_data()
    performances, template = bandai_performances(data, args.robot)
    print(f"{len(performances)} performances of 14 gestures retargeted onto {template.robot} (from {data})")
    result = evaluate(performances, template, args.part)
    print(result.to_markdown(), end="")
    if args.out is not None:
        from kinretarget.atomic import atomic_write_text

        out = Path(args.out)
        stem = out / f"{template.robot}-{args.part}-recognizer"
        text = result.to_json() + "\n"
        print(f"wrote {atomic_write_text(stem.with_suffix('.json'), text)}")
        print(f"wrote {atomic_write_text(stem.with_suffix('.md'), result.to_markdown())}")
        print(f"wrote {plot_confusions(result, out)}")
    print("the baselines (1-NN DTW, MiniRocket, HMM): python benchmarks/bench_recognition_styles.py --baselines")
    return 0


def add_commands(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """The ``benchmark`` command."""
    p = sub.add_parser("benchmark", help="benchmarks: `benchmark recognition` runs P1/P2/P3/novelty on real gestures")
    p.add_argument("what", choices=["recognition"], help="recognition: the Recognizer on the Bandai-Namco gestures")
    p.add_argument("--robot", default="hoap", help="the imitator, a bundled robot (default: hoap)")
    p.add_argument(
        "--data",
        default=None,
        help=f"the Bandai-Namco folder of dataset-1/ and dataset-2/ (default: ${DATA_ENV}, else "
        "../shared/data/mocap/bandai from the current folder)",
    )
    p.add_argument("--out", default=None, help="write the result (.json, .md) and its confusion matrices (.png) here")
    p.add_argument("--part", choices=["dev", "eval"], default="eval", help="the part tested (default: eval)")
    p.set_defaults(func=_cmd_recognition)
