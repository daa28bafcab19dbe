"""``vlctrl inspect``: what a run's MCAP log holds, and its tip error recomputed from /tip."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from vlctrl.cli import COMMANDS
from vlctrl.errors import LogReadError
from vlctrl.results.log_reader import format_report, read_log

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add ``inspect`` to the CLI."""
    parser = subparsers.add_parser(
        "inspect",
        help=COMMANDS["inspect"],
        description="Print the channels, message counts and time span of a run.mcap written "
        "by `vlctrl run`, its scenario, and the tip-error metrics recomputed from /tip alone "
        "over the scenario's window (they match the run's metrics.json to the log's "
        "decimation). A truncated file is read as far as it goes.",
    )
    parser.add_argument("file", type=Path, metavar="FILE.mcap", help="the MCAP file to read")
    parser.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    """Read the log and print the report; a truncated file prints what was read, then fails."""
    log = read_log(args.file)
    print(format_report(log))
    if log.damaged:
        raise LogReadError(
            f"{args.file} is damaged ({log.problem}): read {log.messages} messages, shown above"
        )
    if log.truncated:
        span = log.span_ns
        end = f" up to t = {span[1] * 1e-9:.4f} s" if span else ""
        raise LogReadError(
            f"{args.file} is truncated ({log.problem}): read {log.messages} messages{end}, "
            "shown above"
        )
    return 0
