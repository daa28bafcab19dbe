"""``vlctrl bench``: controllers x trajectories x arms x gain sets x conditions x speeds.

The results go to DIR/results.md, with the figures beside them.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any

from vlctrl.cli import COMMANDS
from vlctrl.cli.scenario_args import (
    add_allow_imports_argument,
    add_condition_arguments,
    condition_overrides,
)
from vlctrl.errors import ConfigError
from vlctrl.results.outputs import claim_output_dir
from vlctrl.studies.bench import (
    PRODUCTS,
    full_matrix,
    load_matrix,
    matrix_from_mapping,
    plan,
    quick_matrix,
    run_bench,
    with_command_line_condition,
)
from vlctrl.studies.sweep import EXECUTORS

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add ``bench`` to the CLI."""
    parser = subparsers.add_parser(
        "bench",
        help=COMMANDS["bench"],
        description="Run every controller on every trajectory (circle, eight, knot), arm "
        "(3-paper, 5/8-equal, 5/8-tapered) and gain set (paper, tuned), and on the paper's "
        "arm and circle under every condition (nominal, payload, noise, torque-limit, delay, "
        "friction, push) and at speeds of 1-40 rad/s, and write DIR/results.json (one record "
        "per run), DIR/results.md (the tables), the figures (errors_by_condition.png, "
        "error_vs_speed.png, torque_vs_error.png), DIR/coriolis.json and DIR/matrix.toml "
        "(the matrix, rerunnable with --config). A condition flag runs the whole matrix "
        "under the condition the flags describe.",
    )
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="the reduced matrix: 2 s runs, the 3-link arm plus 5-tapered on the circle; "
        "nominal, payload and noise on the 3-link circle",
    )
    parser.add_argument(
        "--config",
        type=Path,
        metavar="BENCH.toml",
        help="a bench config choosing a sub-matrix (keys: controllers, trajectories, arms, "
        "gain_sets, plane, duration, window, dt, n_link_trajectories, n_link_gain_sets, "
        "conditions, speeds, sweep_arms, sweep_trajectories, crossed, seed, [gains.NAME] "
        "kp/ki, [condition.NAME] condition keys); it overrides the full (or --quick) matrix",
    )
    parser.add_argument(
        "--controller",
        action="append",
        default=[],
        metavar="NAME",
        help="add a controller to the matrix's (repeatable): a registered name, or MODULE:NAME "
        "for a Controller subclass or factory outside vlctrl",
    )
    add_allow_imports_argument(parser)
    parser.add_argument("--duration", type=float, metavar="S", help="run length in s")
    parser.add_argument(
        "--window", type=float, nargs="+", metavar="S", help="metric window START [END] in s"
    )
    parser.add_argument(
        "--executor", choices=EXECUTORS, default="local", help="how runs are executed"
    )
    parser.add_argument(
        "--workers", type=int, metavar="N", help="parallel workers (default: every core)"
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace the outputs of an earlier bench in DIR (only vlctrl's own files)",
    )
    add_condition_arguments(parser)
    parser.set_defaults(handler=handle)


class _Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, width: int = 30) -> None:
        self.width = width
        self.shown = False

    def __call__(self, done: int, total: int, controller: str) -> None:
        filled = round(self.width * done / total) if total else self.width
        bar = "#" * filled + "." * (self.width - filled)
        print(
            f"\rbench [{bar}] {done}/{total} runs ({controller})".ljust(80),
            end="",
            file=sys.stderr,
            flush=True,
        )
        self.shown = True

    def close(self) -> None:
        if self.shown:
            print(file=sys.stderr)


def _command(args: argparse.Namespace) -> str:
    """The command line that ran, for the results' header."""
    words = ["vlctrl", "bench", "--out", str(args.out)]
    if args.quick:
        words.append("--quick")
    if args.config is not None:
        words += ["--config", str(args.config)]
    for controller in args.controller:
        words += ["--controller", controller]
    if args.allow_imports:
        words.append("--allow-imports")
    if args.duration is not None:
        words += ["--duration", f"{args.duration:g}"]
    if args.window is not None:
        words += ["--window", *(f"{w:g}" for w in args.window)]
    if args.executor != "local":
        words += ["--executor", args.executor]
    if args.workers is not None:
        words += ["--workers", str(args.workers)]
    for flag in (
        "payload",
        "noise_q",
        "noise_qd",
        "seed",
        "torque_limit",
        "delay",
        "friction",
        "push",
        "speed",
    ):
        value = getattr(args, flag)
        if value is not None:
            words += [
                f"--{flag.replace('_', '-')}",
                f"{value:g}" if isinstance(value, float) else str(value),
            ]
    if args.push_window is not None:
        words += ["--push-window", *(f"{w:g}" for w in args.push_window)]
    return " ".join(shlex.quote(w) for w in words)


def handle(args: argparse.Namespace) -> int:
    """Validate the matrix, then run it."""
    base = quick_matrix() if args.quick else full_matrix()
    if args.config is not None:
        matrix = load_matrix(args.config, base, imports_allowed=args.allow_imports)
    else:
        matrix = base
    overrides: dict[str, Any] = {}
    if args.controller:
        added = [c for c in args.controller if c not in matrix.controllers]
        overrides["controllers"] = [*matrix.controllers, *dict.fromkeys(added)]
    if args.duration is not None:
        overrides["duration"] = args.duration
    if args.window is not None:
        overrides["window"] = args.window
    if overrides:  # the command line's controllers are the user's own: imported if paths
        matrix = matrix_from_mapping(overrides, matrix, source="command line", imports_allowed=True)
    conditions = condition_overrides(args)
    if conditions:
        matrix = with_command_line_condition(matrix, conditions)
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {args.workers}")
    bench_plan = plan(matrix)
    progress = _Progress()
    command = _command(args)
    with claim_output_dir(
        args.out, force=args.force, products=PRODUCTS, command="vlctrl bench"
    ) as out:
        try:
            state = run_bench(
                bench_plan,
                out,
                executor=args.executor,
                workers=args.workers,
                progress=progress,
                command=command,
            )
        finally:
            progress.close()
    diverged = sum(1 for r in state.records if r.get("status") != "completed")
    skipped = sum(1 for c in bench_plan.cells if c.scenario is None)
    print(
        f"bench: {len(state.records)} runs in {state.wall_time_s:.0f} s"
        + (f", {diverged} diverged or failed" if diverged else "")
        + (f", {skipped} cells not applicable or not run" if skipped else "")
    )
    written = [name for name in PRODUCTS if (out / name).is_file()]
    print(f"  wrote {out}/: {', '.join(written)}")
    return 0
