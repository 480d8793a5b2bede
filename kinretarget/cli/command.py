"""The ``kinretarget`` command's parser and entry point."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from kinretarget.cli import actions, batch, bench, learning, motion, mpma, sequences, view
from kinretarget.errors import KinRetargetError

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command (their ``func`` default runs them)."""
    import kinretarget.cli

    parser = argparse.ArgumentParser(
        prog="kinretarget", description=kinretarget.cli.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", required=True)
    motion.add_commands(sub)
    learning.add_commands(sub)
    sequences.add_commands(sub)
    actions.add_commands(sub)
    mpma.add_commands(sub)
    bench.add_commands(sub)
    batch.add_commands(sub)
    view.add_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``kinretarget`` command."""
    args = build_parser().parse_args(argv)
    try:
        code: int = args.func(args)
    except (KinRetargetError, OSError) as exc:
        if args.debug:
            raise
        print(f"kinretarget: error: {exc}", file=sys.stderr)
        return 2
    except (Exception, MemoryError) as exc:  # a fault of ours, not of the input: still one clear line
        if args.debug:
            raise
        print(
            f"kinretarget: internal error ({type(exc).__name__}: {exc}); run `kinretarget --debug ...` for the "
            "traceback and report it",
            file=sys.stderr,
        )
        return 3
    return code
