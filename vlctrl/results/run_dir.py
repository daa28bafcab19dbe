"""A run's directory: metrics.json with its scenario and model, the MCAP log and the figures.

`execute` writes what `vlctrl run` writes, in its order: what runs first
(scenario.toml, model.xml), then the loop with its log, the figures, and
metrics.json last, whose status says how the run ended. A run that fails part
way still finishes its log and writes its metrics. The loop and the scoring
are given to it (`vlctrl.pipeline` gives them), so this module steps nothing.
"""

from __future__ import annotations

import contextlib
import tomllib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import tomli_w

from vlctrl import interrupts
from vlctrl.errors import VlctrlError
from vlctrl.recording import Recorder, Recording, Sample
from vlctrl.results import figures
from vlctrl.results.mcap import McapRecorder
from vlctrl.results.metrics import Metrics
from vlctrl.results.outputs import atomic_write_json, atomic_write_text, claim_output_dir
from vlctrl.results.progress import ProgressBar
from vlctrl.results.records import run_record
from vlctrl.scenario.loading import scenario_to_mapping
from vlctrl.scenario.specs import Scenario

if TYPE_CHECKING:
    from vlctrl.sim.runner import Prepared

__all__ = [
    "LOG_FILE",
    "PRODUCTS",
    "RUN_FILES",
    "RunOutcome",
    "RunResult",
    "WrittenRun",
    "claimed",
    "execute",
    "scenario_toml",
    "write_inputs",
    "write_metrics",
]

RUN_FILES = ("metrics.json", "scenario.toml", "model.xml")
LOG_FILE = "run.mcap"
# Everything `run` may write: --force removes these (and only these) from DIR first.
PRODUCTS = (*RUN_FILES, LOG_FILE, *figures.PRODUCTS)

# The closed loop of the run, given its recorders (it finishes them), and the scoring.
RunLoop = Callable[[Sequence[Recorder]], object]
Scorer = Callable[[Recording], Metrics]


@dataclass(frozen=True)
class RunResult:
    """A finished run: what ran, what it recorded, how it scored."""

    prepared: Prepared
    recording: Recording
    metrics: Metrics


@dataclass(frozen=True)
class WrittenRun:
    """A run written to its directory (`vlctrl.pipeline.write_run_dir`).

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


@contextlib.contextmanager
def claimed(out: Path, force: bool) -> Iterator[Path]:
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
class RunOutcome:
    """What a run left and how it ended, for its last line."""

    written: list[str] = field(default_factory=list)
    stopped: BaseException | None = None  # what stopped it early (a signal, an error)
    recording: Recording | None = None
    record: dict[str, Any] | None = None


def execute(
    prepared: Prepared,
    out: Path,
    rate: float | None,
    *,
    run: RunLoop,
    score: Scorer,
    draw_figures: bool,
    svg: bool,
    progress: bool = False,
) -> tuple[Metrics, RunOutcome]:
    """Run ``prepared`` into ``out``: inputs first, then the loop, log and figures, metrics last.

    Args:
        prepared: What runs.
        out: The run directory (claimed, `claimed`).
        rate: The MCAP log's rate [Hz], or None for no log.
        run: Steps the closed loop of ``prepared`` with the recorders it is given.
        score: The metrics of a recording of ``prepared``.
        draw_figures: Write the figures.
        svg: Also write the still figures as SVG.
        progress: Draw a progress bar on stderr while the loop runs, if stderr is a
            terminal (`vlctrl.results.progress.ProgressBar`).

    Raises only what stopped the run before anything was written (an error
    that is not a signal); anything later is noted in the outcome.
    """
    outcome = RunOutcome()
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
        if progress and ProgressBar.wanted():
            sim = prepared.scenario.sim
            stride = log.every if log is not None else 1  # a multiple of the log's: no extra stops
            recorders.append(ProgressBar("vlctrl run", sim.duration, sim.steps, stride))
        run(recorders)
        if final.recording is not None:
            scored = score(final.recording)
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
        metrics = _final_metrics(scored or score(recording), recording, log, outcome)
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
    outcome: RunOutcome,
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
    metrics: Metrics, recording: Recording, log: McapRecorder | None, outcome: RunOutcome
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
