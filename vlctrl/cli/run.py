"""``vlctrl run``: one closed-loop run, written to DIR/metrics.json with its scenario and model.

By default the run also writes DIR/run.mcap (the MCAP log, `vlctrl.results.mcap`)
and the paper's figures (`vlctrl.results.figures`); a run that fails part way still
finishes its log and writes its metrics. The flags become a scenario
(`vlctrl.cli.scenario_args`), and the run pipeline (`vlctrl.pipeline.runs.run_into_dir`)
runs it into the directory that `vlctrl.results.run_dir` writes; this module
only says what ran and how it ended.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vlctrl import interrupts
from vlctrl.cli import COMMANDS
from vlctrl.cli.scenario_args import (
    add_allow_imports_argument,
    add_scenario_arguments,
    scenario_from_args,
)
from vlctrl.errors import ConfigError, VlctrlError
from vlctrl.results.mcap import DEFAULT_LOG_RATE_HZ, log_stride
from vlctrl.results.metrics import Metrics
from vlctrl.results.records import describe_scenario
from vlctrl.results.run_dir import LOG_FILE, RunOutcome
from vlctrl.scenario.specs import Scenario, format_bytes, recording_bytes

if TYPE_CHECKING:
    from vlctrl.sim.runner import Prepared

__all__ = ["check_memory", "default_out_dir", "register", "summary"]

EXIT_DIVERGED = 3


def register(subparsers: Any) -> None:
    """Add ``run`` to the CLI."""
    parser = subparsers.add_parser(
        "run",
        help=COMMANDS["run"],
        description="Run one closed-loop scenario (a scenario file and/or flags) and write "
        "DIR/metrics.json, DIR/scenario.toml (the resolved scenario, rerunnable) and "
        "DIR/model.xml (the MJCF that ran), and by default DIR/run.mcap (a log for Foxglove "
        "and `vlctrl inspect`) and the figures trajectory.png, error.png, strobe.png and "
        "animation.gif.",
    )
    add_scenario_arguments(parser)
    add_allow_imports_argument(parser)
    parser.add_argument(
        "--out", type=Path, metavar="DIR", help="output directory (default runs/NAME)"
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace the outputs of an earlier run in DIR (only vlctrl's own files)",
    )
    group = parser.add_argument_group("log and figures")
    group.add_argument(
        "--log-rate",
        type=float,
        metavar="HZ",
        help=f"MCAP log rate in Hz, a whole number of control steps apart "
        f"(default {DEFAULT_LOG_RATE_HZ:g}, or every step if the control rate is lower)",
    )
    group.add_argument("--no-log", action="store_true", help=f"do not write DIR/{LOG_FILE}")
    group.add_argument("--no-figures", action="store_true", help="do not write the figures")
    group.add_argument("--svg", action="store_true", help="also write the still figures as SVG")
    parser.set_defaults(handler=handle)


def summary(prepared: Prepared, metrics: Metrics) -> str:
    """A few lines saying what ran and how it scored."""
    lines = [describe_scenario(prepared.scenario)]
    if metrics.samples_in_window:
        mx, rms = metrics.max_abs_error_mm, metrics.rms_error_mm
        start, end = metrics.window_s
        lines.append(
            f"  tip error over [{start:g}, {end:g}] s: max |e| x {mx['x']:.4g} mm, "
            f"y {mx['y']:.4g} mm; RMS x {rms['x']:.4g} mm, y {rms['y']:.4g} mm"
        )
    else:
        lines.append("  tip error: no samples in the metric window")
    peak = ", ".join(f"{v:.3g}" for v in metrics.peak_torque_nm)
    lines.append(f"  peak torque {peak} N*m; wall time {metrics.wall_time_s:.2f} s")
    return "\n".join(lines)


def default_out_dir(scenario: Scenario, suffix: str = "") -> Path:
    """``runs/NAME`` (+ ``suffix``); ConfigError if the name cannot be one folder in runs/."""
    folder = scenario.name + suffix
    if (
        folder in (".", "..")
        or "/" in folder
        or (os.sep != "/" and os.sep in folder)
        or (os.altsep is not None and os.altsep in folder)
        or "\0" in folder
    ):
        raise ConfigError(
            f"the scenario name {scenario.name!r} cannot name a folder in runs/ (it is a path, "
            "not a name): give --out DIR, or a --name without '/'"
        )
    return Path("runs") / folder


def log_rate(args: argparse.Namespace, dt: float) -> float | None:
    """The MCAP log rate [Hz] (None: no log). Unset, it is 200 Hz or the control rate if lower."""
    if args.no_log:
        return None
    if args.log_rate is None:
        return min(DEFAULT_LOG_RATE_HZ, 1.0 / dt)
    log_stride(args.log_rate, dt)  # a bad --log-rate fails before any output
    return float(args.log_rate)


def run_memory_bytes(scenario: Scenario) -> float:
    """About the most memory a run takes [bytes]: its recording plus the metrics' work arrays."""
    steps, links = scenario.sim.steps, scenario.arm.links
    return recording_bytes(steps, links) + steps * 8.0 * (3 * links + 15)


def check_memory(scenario: Scenario) -> None:
    """ConfigError if the run cannot fit in this machine's memory, with what it would take."""
    try:
        total = float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # not known here: let the run try
        return
    needed = run_memory_bytes(scenario)
    if needed > total:
        raise ConfigError(
            f"the run is {scenario.sim.steps:.3g} control steps: it would take about "
            f"{format_bytes(needed)} of memory, and this machine has {format_bytes(total)} "
            "(a shorter --duration or a longer --dt)"
        )


def handle(args: argparse.Namespace) -> int:
    """Run the scenario the arguments describe."""
    # MuJoCo and numba: only once a run is asked for
    from vlctrl.pipeline.runs import prepare, run_into_dir

    scenario = scenario_from_args(args)
    out = args.out if args.out is not None else default_out_dir(scenario)
    rate = log_rate(args, scenario.sim.dt)
    check_memory(scenario)
    prepared = prepare(scenario)
    path, metrics, outcome = run_into_dir(
        prepared,
        out,
        log_rate=rate,
        force=args.force,
        draw_figures=not args.no_figures,
        svg=args.svg,
        progress=True,  # drawn only where stderr is a terminal
    )
    return _report(path, prepared, metrics, outcome)


def _report(out: Path, prepared: Prepared, metrics: Metrics, outcome: RunOutcome) -> int:
    """Print what ran and what was written; the exit code says how it ended."""
    stopped = outcome.stopped
    wrote = f"wrote {out}/: {', '.join(outcome.written)}"
    if isinstance(stopped, KeyboardInterrupt):
        print(f"vlctrl run: {metrics.reason}; {wrote}", file=sys.stderr)
        return interrupts.exit_code(stopped)
    if isinstance(stopped, VlctrlError):
        raise stopped
    if stopped is not None:
        raise stopped  # not a user's error: a bug, with its traceback
    print(summary(prepared, metrics))
    for note in prepared.scenario.notes:
        print(f"  note: {note}")
    print(f"  {wrote}")
    late = interrupts.received()
    if late is not None:
        name = "terminated (SIGTERM)" if late == signal.SIGTERM else "interrupted (Ctrl-C)"
        print(f"vlctrl run: {name} after the run was written", file=sys.stderr)
        return interrupts.EXIT_CODES[signal.Signals(late)]
    if metrics.diverged:
        print(f"vlctrl run: the run diverged: {metrics.reason}", file=sys.stderr)
        return EXIT_DIVERGED
    return 0
