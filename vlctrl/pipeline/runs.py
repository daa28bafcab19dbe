"""Runs from start to end: prepare -> run -> score -> write, for one scenario or a batch.

`vlctrl.sim` steps and records (`prepare`, `run_prepared`, `step_batch`; the
first two, with `prepare_plant` and `controller_context`, are this module's too);
`vlctrl.results` scores (`MetricsAccumulator`) and writes (`execute`, the run
directory). This module joins them: a single run is scored from its recording,
a batch chunk by chunk as it steps (`BatchScores`, the sink each shard hands
its chunks to), so the two give the same numbers bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vlctrl.arm.kinematics import tip_position
from vlctrl.recording import Chunk, Recorder, Recording
from vlctrl.references.trajectories import Trajectory
from vlctrl.results.mcap import DEFAULT_LOG_RATE_HZ, log_stride
from vlctrl.results.metrics import Metrics, MetricsAccumulator, compute_metrics
from vlctrl.results.run_dir import RunOutcome, RunResult, WrittenRun, claimed, execute
from vlctrl.scenario.specs import Scenario
from vlctrl.sim.batch import reference_groups, step_batch
from vlctrl.sim.runner import Prepared, controller_context, prepare, prepare_plant, run_prepared

__all__ = [
    "BatchResult",
    "BatchScores",
    "Prepared",
    "RunResult",
    "WrittenRun",
    "controller_context",
    "prepare",
    "prepare_plant",
    "run_batch",
    "run_into_dir",
    "run_prepared",
    "run_scenario",
    "score",
    "score_recording",
    "write_run_dir",
]

FloatArray = NDArray[np.float64]


# ---------------------------------------------------------------------------
# One run


def score(prepared: Prepared, recording: Recording) -> Metrics:
    """The metrics of a recording of ``prepared``: over its window, and its push if it has one."""
    return score_recording(prepared.scenario, prepared.reference, recording)


def score_recording(scenario: Scenario, reference: Trajectory, recording: Recording) -> Metrics:
    """The metrics of a recording of ``scenario`` against its ``reference`` (as `score`)."""
    conditions = scenario.conditions
    return compute_metrics(
        recording,
        scenario.arm.lengths,
        reference,
        scenario.sim.resolved_window(),
        push=conditions.tip_force_window_s if conditions.pushes else None,
    )


def run_scenario(scenario: Scenario, *, recorders: Sequence[Recorder] = ()) -> RunResult:
    """Prepare and run ``scenario``, returning its recording and metrics."""
    prepared = prepare(scenario)
    recording = run_prepared(prepared, recorders=recorders)
    return RunResult(prepared, recording, score(prepared, recording))


def run_into_dir(
    prepared: Prepared,
    out: Path,
    *,
    log_rate: float | None,
    force: bool = False,
    draw_figures: bool = True,
    svg: bool = False,
    compiled: bool = True,
    progress: bool = False,
) -> tuple[Path, Metrics, RunOutcome]:
    """Run ``prepared`` into the run directory ``out``, claimed for it: what `vlctrl run` does.

    Args:
        prepared: What runs.
        out: The run directory.
        log_rate: The MCAP log's rate [Hz], or None for no log (checked by the caller).
        force: Replace an earlier run's files in ``out`` (only vlctrl's own).
        draw_figures: Write the figures.
        svg: Also write the still figures as SVG.
        compiled: Use the compiled loop where the controller offers it.
        progress: A progress bar on stderr while it runs, if stderr is a terminal.

    Returns:
        The directory, the metrics written, and how the run ended (`RunOutcome`:
        what stopped it, if anything, is noted there rather than raised).
    """
    with claimed(out, force) as path:
        metrics, outcome = execute(
            prepared,
            path,
            log_rate,
            run=lambda recorders: run_prepared(prepared, recorders=recorders, compiled=compiled),
            score=lambda recording: score(prepared, recording),
            draw_figures=draw_figures,
            svg=svg,
            progress=progress,
        )
    return path, metrics, outcome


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
    if log:
        log_stride(log_rate, prepared.scenario.sim.dt)  # a bad rate fails before any output
    path, metrics, outcome = run_into_dir(
        prepared,
        out,
        log_rate=log_rate if log else None,
        force=force,
        draw_figures=draw_figures,
        svg=svg,
        compiled=compiled,
    )
    if outcome.stopped is not None:
        raise outcome.stopped
    assert outcome.recording is not None and outcome.record is not None
    result = RunResult(prepared, outcome.recording, metrics)
    return WrittenRun(path, result, outcome.record, tuple(outcome.written))


# ---------------------------------------------------------------------------
# A batch


@dataclass(frozen=True)
class BatchResult:
    """One scenario's outcome in a batch, scored.

    Attributes:
        prepared: What ran.
        metrics: Its metrics, those of a single run of the same scenario.
        mode: ``"batched"``, or ``"single"`` if it was rerun alone (MuJoCo warned).
        loop: ``"compiled"`` or ``"python"``: which loop stepped it.
    """

    prepared: Prepared
    metrics: Metrics
    mode: str
    loop: str


def run_batch(
    prepared: Sequence[Prepared], *, threads: int = 1, compiled: bool = True
) -> list[BatchResult]:
    """Run prepared scenarios that share a `vlctrl.sim.batch.batch_key` together, scored.

    Each shard's chunks are scored as they are stepped (`BatchScores`), so
    memory does not grow with the duration; an arm rerun alone is scored from
    its recording, as a single run is. Results in input order.

    Args:
        prepared: The scenarios, from `prepare`; their controllers are reset.
        threads: Shards stepped on parallel threads (`vlctrl.sim.batch.step_batch`).
        compiled: Run the compiled laws in the compiled loop, as single runs do.

    Raises:
        ConfigError: if the scenarios do not share a batch key.
    """
    results: list[BatchResult] = []
    for run in step_batch(prepared, BatchScores, threads=threads, compiled=compiled):
        if run.recording is not None:
            metrics = score(run.prepared, run.recording)
        else:
            assert isinstance(run.sink, BatchScores)
            metrics = run.sink.scores.metrics(
                run.row,
                steps_planned=run.prepared.scenario.sim.steps,
                status=run.status,
                reason=run.reason,
                wall_time_s=run.wall_time_s,
            )
        results.append(BatchResult(run.prepared, metrics, run.mode, run.loop))
    return results


class BatchScores:
    """The metrics of a shard's arms, fed each chunk as the batch steps it (a `ChunkSink`).

    Made by `step_batch` for each shard (``sinks``), or set as a shard's ``sink``
    by hand to score a shard stepped chunk by chunk.

    The tip error of a chunk is computed where some arm's scores need it
    (`MetricsAccumulator.error_span`), each distinct reference evaluated once
    for its arms, from the tip positions the compiled loop recorded if it did,
    else from the joint angles.
    """

    def __init__(self, prepared: Sequence[Prepared]) -> None:
        first = prepared[0].scenario
        self.arms = len(prepared)
        self.lengths = np.array([p.scenario.arm.lengths for p in prepared])[:, None, :]
        self.reference_groups = reference_groups([p.reference for p in prepared])
        self.scores = MetricsAccumulator(
            [p.scenario.sim.resolved_window() for p in prepared],
            first.arm.links,
            first.sim.dt,
            [
                p.scenario.conditions.tip_force_window_s if p.scenario.conditions.pushes else None
                for p in prepared
            ],
        )

    def add(self, chunk: Chunk) -> None:
        """Add the chunk's first ``valid_rows[b]`` rows of each arm b to its scores."""
        t = chunk.t
        rows = t.shape[0]
        scored = np.flatnonzero(self.scores.error_span(t))
        error = None
        if scored.size:  # the tip error only where some arm's scores need it
            arms = self.arms
            error = np.zeros((rows, arms, 2)).transpose(1, 0, 2)  # steps first in memory
            span = slice(int(scored[0]), int(scored[-1]) + 1)
            in_span = error[:, span].transpose(1, 0, 2)  # steps first, as the memory is
            for reference, group in self.reference_groups:
                index = slice(None) if group.size == arms else group
                in_span[:, index] = reference.position(t[span])[:, None, :]
            tips = (
                tip_position(self.lengths, chunk.q[:, span])
                if chunk.tip is None
                else chunk.tip[:, span]
            )
            in_span -= tips.transpose(1, 0, 2)  # reference minus actual
        self.scores.add(t, error, chunk.tau, chunk.valid_rows)
