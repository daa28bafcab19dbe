"""``vlctrl run``: one closed-loop run, written to DIR/metrics.json with its scenario and model.

By default the run also writes DIR/run.mcap (the MCAP log, `vlctrl.results.mcap`)
and the paper's figures (`vlctrl.results.figures`); a run that fails part way still
finishes its log and writes its metrics.
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from vlctrl.cli.scenario_args import add_scenario_arguments, scenario_from_args
from vlctrl.results import figures
from vlctrl.results.mcap import DEFAULT_LOG_RATE_HZ, McapRecorder, log_stride
from vlctrl.results.metrics import Metrics
from vlctrl.results.outputs import atomic_write_json, atomic_write_text, prepare_output_dir
from vlctrl.results.records import describe_scenario, run_record
from vlctrl.scenario.loading import scenario_to_mapping
from vlctrl.scenario.specs import Scenario
from vlctrl.sim.loop import Recorder, Recording, Sample
from vlctrl.sim.runner import Prepared, RunResult, prepare, run_prepared, score

__all__ = ["WrittenRun", "register", "write_run_dir"]

EXIT_DIVERGED = 3
RUN_FILES = ("metrics.json", "scenario.toml", "model.xml")
LOG_FILE = "run.mcap"
# Everything `run` may write: --force removes these (and only these) from DIR first.
PRODUCTS = (*RUN_FILES, LOG_FILE, *figures.PRODUCTS)


def register(subparsers: Any) -> None:
    """Add ``run`` to the CLI."""
    parser = subparsers.add_parser(
        "run",
        help="run one scenario and write its metrics",
        description="Run one closed-loop scenario (a scenario file and/or flags) and write "
        "DIR/metrics.json, DIR/scenario.toml (the resolved scenario, rerunnable) and "
        "DIR/model.xml (the MJCF that ran), and by default DIR/run.mcap (a log for Foxglove "
        "and `vlctrl inspect`) and the figures trajectory.png, error.png, strobe.png and "
        "animation.gif.",
    )
    add_scenario_arguments(parser)
    parser.add_argument(
        "--out", type=Path, metavar="DIR", help="output directory (default runs/NAME)"
    )
    parser.add_argument(
        "--force", action="store_true", help="overwrite the outputs of an earlier run in DIR"
    )
    group = parser.add_argument_group("log and figures")
    group.add_argument(
        "--log-rate",
        type=float,
        default=DEFAULT_LOG_RATE_HZ,
        metavar="HZ",
        help=f"MCAP log rate in Hz, a whole number of control steps apart "
        f"(default {DEFAULT_LOG_RATE_HZ:g})",
    )
    group.add_argument("--no-log", action="store_true", help=f"do not write DIR/{LOG_FILE}")
    group.add_argument("--no-figures", action="store_true", help="do not write the figures")
    group.add_argument("--svg", action="store_true", help="also write the still figures as SVG")
    parser.set_defaults(handler=handle)


@dataclass
class _FinalRecording:
    """Keeps the recording the loop finishes with, also when it raises."""

    every: int = 1 << 62
    recording: Recording | None = field(default=None)

    def record(self, sample: Sample) -> None:
        pass

    def finish(self, recording: Recording) -> None:
        self.recording = recording


def scenario_toml(scenario: Scenario) -> str:
    """The resolved scenario as TOML (``vlctrl run`` reads it back to the same run)."""
    text = tomli_w.dumps(scenario_to_mapping(scenario))
    tomllib.loads(text)  # what we write must read back
    return (
        "# Resolved scenario written by vlctrl run; `vlctrl run THIS_FILE` repeats the run.\n"
        + text
    )


def write_run(out: Path, prepared: Prepared, metrics: Metrics) -> dict[str, Any]:
    """Write metrics.json, scenario.toml and model.xml for a run; return the metrics record."""
    record = run_record(
        prepared.scenario,
        metrics,
        controller_parameters=prepared.controller.parameters(),
        trajectory_parameters=prepared.reference.parameters(),
    )
    atomic_write_text(out / "scenario.toml", scenario_toml(prepared.scenario))
    atomic_write_text(out / "model.xml", prepared.mjcf)
    atomic_write_json(out / "metrics.json", record)
    return record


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


@dataclass(frozen=True)
class WrittenRun:
    """A run written to its directory (`write_run_dir`).

    Attributes:
        out: The run directory.
        result: The run: what ran, its recording, its metrics.
        record: The metrics.json record.
        written: Names of the files written, in order.
    """

    out: Path
    result: RunResult
    record: dict[str, Any]
    written: tuple[str, ...]


def write_run_dir(
    prepared: Prepared,
    out: Path,
    *,
    force: bool = False,
    log: bool = True,
    log_rate: float = DEFAULT_LOG_RATE_HZ,
    draw_figures: bool = True,
    svg: bool = False,
    compiled: bool = True,
) -> WrittenRun:
    """Run ``prepared`` into the run directory ``out``: what `vlctrl run` and `vlctrl.run` write.

    metrics.json, scenario.toml and model.xml, and unless turned off the MCAP
    log and the figures. A run that fails part way still finishes its log and
    writes its metrics before the error propagates.
    """
    out = prepare_output_dir(out, force=force, products=PRODUCTS)
    final = _FinalRecording()
    recorders: list[Recorder] = [final]
    mcap = None
    if log:
        mcap = McapRecorder(out / LOG_FILE, prepared, rate_hz=log_rate)
        # The compiled loop returns to Python at the gcd of the strides: keep it the log's.
        final.every = mcap.every
        recorders.append(mcap)
    try:
        run_prepared(prepared, recorders=recorders, compiled=compiled)
    finally:
        # Whatever happened, what was recorded is scored and written (the loop has
        # already finished the log); a log the loop never started is removed.
        if mcap is not None and not mcap.finished:
            mcap.discard()
        if final.recording is not None:
            metrics = score(prepared, final.recording)
            record = write_run(out, prepared, metrics)
    assert final.recording is not None  # the loop finishes its recorders, also when it raises
    written = [*RUN_FILES, *([LOG_FILE] if mcap is not None else [])]
    result = RunResult(prepared, final.recording, metrics)
    if draw_figures:
        written += [path.name for path in figures.write_run_figures(out, result, svg=svg)]
    return WrittenRun(out, result, record, tuple(written))


def handle(args: argparse.Namespace) -> int:
    """Run the scenario the arguments describe."""
    scenario = scenario_from_args(args)
    out = args.out if args.out is not None else Path("runs") / scenario.name
    if not args.no_log:
        log_stride(args.log_rate, scenario.sim.dt)  # a bad --log-rate fails before any output
    prepared = prepare(scenario)
    run = write_run_dir(
        prepared,
        out,
        force=args.force,
        log=not args.no_log,
        log_rate=args.log_rate,
        draw_figures=not args.no_figures,
        svg=args.svg,
    )
    metrics = run.result.metrics
    print(summary(prepared, metrics))
    print(f"  wrote {run.out}/: {', '.join(run.written)}")
    if metrics.diverged:
        print(f"vlctrl run: the run diverged: {metrics.reason}", file=sys.stderr)
        return EXIT_DIVERGED
    return 0
