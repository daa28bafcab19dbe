"""``vlctrl run``: one closed-loop run, written to DIR/metrics.json with its scenario and model.

By default the run also writes DIR/run.mcap (the MCAP log, `vlctrl.results.mcap`)
and the paper's figures (`vlctrl.results.figures`); a run that fails part way still
finishes its log and writes its metrics.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import tomli_w

from vlctrl import interrupts
from vlctrl.cli import COMMANDS
from vlctrl.cli.scenario_args import add_scenario_arguments, scenario_from_args
from vlctrl.errors import ConfigError, VlctrlError
from vlctrl.results import figures
from vlctrl.results.mcap import DEFAULT_LOG_RATE_HZ, McapRecorder, log_stride
from vlctrl.results.metrics import Metrics
from vlctrl.results.outputs import atomic_write_json, atomic_write_text, claim_output_dir
from vlctrl.results.records import describe_scenario, run_record
from vlctrl.scenario.loading import scenario_to_mapping
from vlctrl.scenario.specs import Scenario, format_bytes, recording_bytes
from vlctrl.sim.recording import Recorder, Recording, Sample

if TYPE_CHECKING:
    from vlctrl.sim.runner import Prepared, RunResult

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
        help=COMMANDS["run"],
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
    write_inputs(out, prepared)
    return write_metrics(out, prepared, metrics)


def write_inputs(out: Path, prepared: Prepared) -> None:
    """scenario.toml and model.xml: what runs, written before it runs."""
    atomic_write_text(out / "scenario.toml", scenario_toml(prepared.scenario))
    atomic_write_text(out / "model.xml", prepared.mjcf)


def write_metrics(out: Path, prepared: Prepared, metrics: Metrics) -> dict[str, Any]:
    """metrics.json, the last product written: its status says how the run ended."""
    record = run_record(
        prepared.scenario,
        metrics,
        controller_parameters=prepared.controller.parameters(),
        trajectory_parameters=prepared.reference.parameters(),
    )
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
    from vlctrl.sim.runner import prepare  # MuJoCo and numba: only once a run is asked for

    scenario = scenario_from_args(args)
    out = args.out if args.out is not None else default_out_dir(scenario)
    rate = log_rate(args, scenario.sim.dt)
    check_memory(scenario)
    prepared = prepare(scenario)
    with _claimed(out, args.force) as path:
        metrics, outcome = _execute(
            prepared, path, rate, draw_figures=not args.no_figures, svg=args.svg
        )
    return _report(path, prepared, metrics, outcome)


@dataclass(frozen=True)
class WrittenRun:
    """A run written to its directory (`write_run_dir`).

    Attributes:
        out: The run directory.
        result: The run: what ran, its recording, its metrics.
        record: The metrics.json record.
        written: Names of the files written, in the order of `PRODUCTS`.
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
    """Run ``prepared`` into the run directory ``out``: what `vlctrl run` writes, for the API.

    The same products and the same guarantees as the command: the directory
    is claimed (locked; ``force`` replaces only vlctrl's own files), what runs
    is written first, and a run stopped part way (an error, Ctrl-C) still
    finishes its log and writes its metrics, with a status that says so,
    before the error propagates.
    """
    from vlctrl.sim.runner import RunResult

    if log:
        log_stride(log_rate, prepared.scenario.sim.dt)  # a bad rate fails before any output
    with _claimed(out, force) as path:
        metrics, outcome = _execute(
            prepared,
            path,
            log_rate if log else None,
            draw_figures=draw_figures,
            svg=svg,
            compiled=compiled,
        )
    if outcome.stopped is not None:
        raise outcome.stopped
    assert outcome.recording is not None and outcome.record is not None
    result = RunResult(prepared, outcome.recording, metrics)
    return WrittenRun(path, result, outcome.record, tuple(outcome.written))


@contextlib.contextmanager
def _claimed(out: Path, force: bool) -> Iterator[Path]:
    """``out`` claimed for one run: released if the run wrote it, else abandoned.

    Abandoning removes the directory only if this run made it and it is empty.
    """
    claim = claim_output_dir(out, force=force, products=PRODUCTS, command="vlctrl run")
    wrote = False
    try:
        yield claim.path
        wrote = True
    finally:
        if wrote:
            claim.release()
        else:
            claim.abandon()


@dataclass
class _Outcome:
    """What a run left and how it ended, for its last line."""

    written: list[str] = field(default_factory=list)
    stopped: BaseException | None = None  # what stopped it early (a signal, an error)
    recording: Recording | None = None
    record: dict[str, Any] | None = None


def _execute(
    prepared: Prepared,
    out: Path,
    rate: float | None,
    *,
    draw_figures: bool,
    svg: bool,
    compiled: bool = True,
) -> tuple[Metrics, _Outcome]:
    """Run ``prepared`` into ``out``: inputs first, then the loop, log and figures, metrics last.

    Raises only what stopped the run before anything was written (an error
    that is not a signal); anything later is noted in the outcome.
    """
    from vlctrl.sim.runner import RunResult, run_prepared, score

    outcome = _Outcome()
    final = _FinalRecording()
    log: McapRecorder | None = None
    scored: Metrics | None = None  # final.recording's metrics, once scored
    inputs_written = False
    try:
        # What runs is written first: whatever happens next, the directory says what it was.
        with interrupts.deferred():
            write_inputs(out, prepared)
        inputs_written = True
        recorders: list[Recorder] = [final]
        if rate is not None:
            log = McapRecorder(out / LOG_FILE, prepared, rate_hz=rate)
            # The compiled loop returns to Python at the gcd of the strides: keep it the log's.
            final.every = log.every
            recorders.append(log)
        run_prepared(prepared, recorders=recorders, compiled=compiled)
        if final.recording is not None:
            scored = score(prepared, final.recording)
            if draw_figures:
                result = RunResult(prepared, final.recording, scored)
                figures.write_run_figures(out, result, svg=svg)
    except BaseException as exc:  # finished below, then reported (or raised again: a bug)
        if not inputs_written and not isinstance(exc, KeyboardInterrupt):
            raise  # nothing has run: there is nothing to finish
        outcome.stopped = exc
    # From here on a signal is only noted: what the run has is written whatever comes.
    with interrupts.finishing():
        recording = final.recording or _not_started(prepared, outcome.stopped)
        log = _finish_log(out, prepared, log, rate, recording, outcome)
        metrics = _final_metrics(scored or score(prepared, recording), recording, log, outcome)
        try:
            outcome.record = write_metrics(out, prepared, metrics)
        except VlctrlError as exc:
            outcome.stopped = outcome.stopped or exc
    outcome.recording = recording
    # Every product here is this run's: --force removed an earlier run's when it began.
    outcome.written = [name for name in PRODUCTS if (out / name).is_file()]
    return metrics, outcome


def _not_started(prepared: Prepared, stopped: BaseException | None) -> Recording:
    """The empty recording of a run stopped before its loop took a step."""
    scenario = prepared.scenario
    links = scenario.arm.links
    if isinstance(stopped, KeyboardInterrupt):
        status, reason = "interrupted", f"{interrupts.signal_name(stopped)} before the first step"
    else:
        status, reason = "error", f"stopped before the first step: {_describe(stopped)}"
    return Recording(
        t=np.zeros(0),
        q=np.zeros((0, links)),
        qd=np.zeros((0, links)),
        tau=np.zeros((0, links)),
        dt=scenario.sim.dt,
        steps_planned=scenario.sim.steps,
        status=status,
        reason=reason,
    )


def _finish_log(
    out: Path,
    prepared: Prepared,
    log: McapRecorder | None,
    rate: float | None,
    recording: Recording,
    outcome: _Outcome,
) -> McapRecorder | None:
    """Leave a complete run.mcap: finish the loop's log, or write one if it never started."""
    if rate is None:
        return None
    try:
        if log is None:  # stopped while the log was being opened
            log = McapRecorder(out / LOG_FILE, prepared, rate_hz=rate)
        if not log.finished:
            log.finish(recording)
    except VlctrlError as exc:
        outcome.stopped = outcome.stopped or exc
    return log


def _final_metrics(
    metrics: Metrics, recording: Recording, log: McapRecorder | None, outcome: _Outcome
) -> Metrics:
    """``recording``'s ``metrics``, with a status that says so if a product is missing.

    ``completed`` is only written for a run whose loop completed and whose log
    and figures were all written.
    """
    status, reason = metrics.status, metrics.reason
    stopped = outcome.stopped
    if status == "interrupted" and isinstance(stopped, KeyboardInterrupt) and recording.steps:
        reason = f"{interrupts.signal_name(stopped)} at t = {recording.steps * recording.dt:.4f} s"
    elif status == "completed" and isinstance(stopped, KeyboardInterrupt):
        status = "interrupted"
        reason = (
            f"{interrupts.signal_name(stopped)} while the figures were written "
            "(the closed loop had completed)"
        )
    elif status == "completed" and stopped is not None and not (log and log.error):
        status, reason = "error", f"the figures were not written: {_describe(stopped)}"
    if log is not None and log.error:
        if status == "completed":
            status = "error"
        if log.error not in reason:
            reason = f"{reason}; {log.error}" if reason else log.error
    if (status, reason) == (metrics.status, metrics.reason):
        return metrics
    return replace(metrics, status=status, reason=reason)


def _describe(error: BaseException | None) -> str:
    if error is None:
        return "unknown"
    if isinstance(error, VlctrlError):
        return str(error)
    return f"{type(error).__name__}: {error}"


def _report(out: Path, prepared: Prepared, metrics: Metrics, outcome: _Outcome) -> int:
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
