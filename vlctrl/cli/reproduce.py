"""``vlctrl reproduce``: the paper's three cases, measured and explained, in DIR/report.md."""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from vlctrl.cli import COMMANDS
from vlctrl.errors import ConfigError
from vlctrl.results.outputs import claim_output_dir
from vlctrl.studies.sweep import EXECUTORS

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add ``reproduce`` to the CLI."""
    parser = subparsers.add_parser(
        "reproduce",
        help=COMMANDS["reproduce"],
        description="Run Cases I-III of Sutar et al. (2013) in the horizontal and vertical "
        "plane with Table III's and the tuned gains, a Kp x Ki sweep, and the analysis "
        "(linearised loop, error floor, drift, gravity, errata); write DIR/report.md, "
        "DIR/reproduction.json, DIR/analysis.json, DIR/sweep.json and DIR/figures/.",
    )
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace the outputs of an earlier run in DIR (only vlctrl's own files)",
    )
    parser.add_argument(
        "--duration", type=float, metavar="S", help="run length in s (default: the cases' 5 s)"
    )
    parser.add_argument(
        "--window",
        type=float,
        nargs="+",
        metavar="S",
        help="metric window START [END] in s (default: the cases' 1 s to the end)",
    )
    parser.add_argument(
        "--executor", choices=EXECUTORS, default="local", help="how the runs are executed"
    )
    parser.add_argument(
        "--workers", type=int, metavar="N", help="parallel workers (default: every core)"
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")
    parser.add_argument(
        "--animation", action="store_true", help="also write each case's animation.gif (slow)"
    )
    parser.add_argument("--no-sweep", action="store_true", help="skip the Kp x Ki sweep")
    parser.add_argument(
        "--sweep-kp", metavar="KP[,KP...]", help="the sweep's Kp values, N s/m (default: its grid)"
    )
    parser.add_argument(
        "--sweep-ki", metavar="KI[,KI...]", help="the sweep's Ki values, N/m (default: its grid)"
    )
    parser.set_defaults(handler=handle)


def _command(args: argparse.Namespace) -> str:
    words = ["vlctrl", "reproduce", "--out", str(args.out)]
    if args.force:
        words.append("--force")
    if args.duration is not None:
        words += ["--duration", f"{args.duration:g}"]
    if args.window is not None:
        words += ["--window", *(f"{w:g}" for w in args.window)]
    for flag, on in (
        ("--no-figures", args.no_figures),
        ("--animation", args.animation),
        ("--no-sweep", args.no_sweep),
    ):
        if on:
            words.append(flag)
    for flag, values in (("--sweep-kp", args.sweep_kp), ("--sweep-ki", args.sweep_ki)):
        if values is not None:
            words += [flag, values]
    if args.executor != "local":
        words += ["--executor", args.executor]
    if args.workers is not None:
        words += ["--workers", str(args.workers)]
    return " ".join(shlex.quote(w) for w in words)


def handle(args: argparse.Namespace) -> int:
    """Check the flags, then reproduce."""
    # Imported here: vlctrl.reproduce pulls in python-control, which other commands need not load.
    from vlctrl.studies.reproduce import (
        CASES,
        PRODUCTS,
        ReproduceSettings,
        case_scenario,
        prepare_products,
        reproduce,
    )

    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"--duration must be positive, got {args.duration}")
    if args.window is not None and len(args.window) not in (1, 2):
        raise ConfigError("--window takes START [END] in seconds")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {args.workers}")
    grid: dict[str, tuple[float, ...]] = {}
    for name, flag, values in (
        ("sweep_kp", "--sweep-kp", args.sweep_kp),
        ("sweep_ki", "--sweep-ki", args.sweep_ki),
    ):
        if values is not None:
            try:
                grid[name] = tuple(float(v) for v in values.split(","))
            except ValueError:
                message = f"{flag} takes numbers separated by commas, got {values!r}"
                raise ConfigError(message) from None
    window = None
    if args.window is not None:
        window = (args.window[0], args.window[1] if len(args.window) == 2 else None)
    settings = ReproduceSettings(
        duration=args.duration,
        window=window,
        executor=args.executor,
        workers=args.workers,
        figures=not args.no_figures,
        animation=args.animation,
        sweep=not args.no_sweep,
        **grid,
    )
    # Validate the case scenarios before touching the output directory.
    for case in CASES:
        case_scenario(case, "horizontal", "paper", settings)
    started = time.perf_counter()

    def progress(message: str) -> None:
        print(f"\rreproduce: {message}".ljust(78), end="", file=sys.stderr, flush=True)

    with claim_output_dir(
        args.out, force=args.force, products=PRODUCTS, command="vlctrl reproduce"
    ) as out:
        prepare_products(out)
        try:
            reproduce(out, settings, progress=progress, command=_command(args))
        finally:
            print(file=sys.stderr)
    print(f"reproduce: done in {time.perf_counter() - started:.0f} s")
    print(f"  wrote {out}/: {', '.join(PRODUCTS)}, figures/")
    print(f"  read {out}/report.md")
    return 0
