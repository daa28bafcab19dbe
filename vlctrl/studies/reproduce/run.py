"""Execute a `ReproductionPlan`: the runs, the recorded runs and the analysis, into typed results.

- `run_table_and_sweep`: the table and the grid through `vlctrl.studies.sweep.run_many`;
- `run_recorded_and_analysis`: the recorded runs in a process pool (one
  process each: their recordings are analysed where they ran) and, in this
  process meanwhile, `analyse`: the linearised loop, gravity and errata.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from vlctrl.errors import VlctrlError
from vlctrl.results.metrics import tip_error, window_mask
from vlctrl.results.records import run_record
from vlctrl.sim.runner import run_scenario
from vlctrl.studies.reproduce.analysis import (
    analyse_loop,
    drift,
    errata_checks,
    gravity_load,
    linearise_arm,
    predicted_error,
    reference_for,
    tidy_zero,
)
from vlctrl.studies.reproduce.analysis_results import (
    AnalysisResult,
    GravitySummary,
    LoopSummary,
    PredictedError,
)
from vlctrl.studies.reproduce.cases import CASES, CaseKey
from vlctrl.studies.reproduce.plan import RecordedJob, ReproductionPlan
from vlctrl.studies.reproduce.results import (
    XY,
    CaseResult,
    DriftSummary,
    RecordedRun,
    Sweep,
    SweepCell,
)
from vlctrl.studies.sweep import run_many

__all__ = ["analyse", "run_recorded", "run_recorded_and_analysis", "run_table_and_sweep"]

Progress = Callable[[str], None]


def run_table_and_sweep(
    plan: ReproductionPlan, progress: Progress | None = None
) -> tuple[tuple[CaseResult, ...], Sweep]:
    """Run the plan's table and grid, batched; a run that fails is recorded as failed."""
    say = progress or (lambda _message: None)
    scenarios = plan.scenarios()
    total = len(scenarios)

    def tick(done: int, _total: int) -> None:
        if done == total or done % 10 == 0:
            say(f"cases and sweep: {done}/{total} runs")

    settings = plan.settings
    results = run_many(
        scenarios, executor=settings.executor, workers=settings.workers, progress=tick
    )
    table = len(plan.cases)
    cases = tuple(CaseResult.from_sweep_result(run, results[i]) for i, run in enumerate(plan.cases))
    cells = tuple(
        SweepCell.from_sweep_result(run, results[table + i]) for i, run in enumerate(plan.sweep)
    )
    return cases, Sweep(cells)


def run_recorded(job: RecordedJob, figure_root: Path | None) -> RecordedRun:
    """Run ``job``; return its record, the error's mean, drift and figure files (picklable).

    Args:
        job: What to run and what to measure on its recording.
        figure_root: The ``figures/`` folder its figure folder goes in.
    """
    started = time.perf_counter()
    try:
        result = run_scenario(job.scenario)
    except VlctrlError as exc:
        return RecordedRun.failed(job.name, job.key, str(exc))
    scenario = job.scenario
    record = run_record(
        scenario,
        result.metrics,
        controller_parameters=result.prepared.controller.parameters(),
        trajectory_parameters=result.prepared.reference.parameters(),
    )
    lengths = np.asarray(scenario.arm.lengths)
    error = tip_error(result.recording, lengths, result.prepared.reference)
    mask = window_mask(result.recording.t, scenario.sim.resolved_window(), result.recording.dt)
    mean = error[mask].mean(axis=0) * 1e3 if mask.any() else np.full(2, math.nan)
    found = None
    if job.drift_period is not None and result.recording.steps > 1:
        found = DriftSummary.from_drift(
            drift(
                result.recording.t,
                result.recording.q,
                lengths,
                job.drift_period,
                scenario.sim.resolved_window()[0],
            )
        )
    figures: tuple[str, ...] | None = None
    figure_error: str | None = None
    if job.figure_folder is not None and figure_root is not None:
        figure_dir = figure_root / job.figure_folder
        figure_dir.mkdir(parents=True, exist_ok=True)
        try:
            # matplotlib is loaded only by the runs that draw.
            from vlctrl.results.figures import write_run_figures

            files = write_run_figures(figure_dir, result, svg=False, animation=job.animation)
            figures = tuple(str(p) for p in files)
        except Exception as exc:  # a figure that fails must not lose the measurements
            figure_error = f"{type(exc).__name__}: {exc}"
    return RecordedRun(
        name=job.name,
        key=job.key,
        record=record,
        max_abs_error_mm=XY.from_json(record["max_abs_error_mm"]),
        rms_error_mm=XY.from_json(record["rms_error_mm"]),
        dt_s=record["dt_s"],
        mean_error_mm=XY(float(mean[0]), float(mean[1])),
        drift=found,
        figures=figures,
        figure_error=figure_error,
        wall_time_s=time.perf_counter() - started,
    )


def analyse(plan: ReproductionPlan) -> AnalysisResult:
    """The linearised loop per gain set, its predicted errors, gravity and the errata."""
    arm = linearise_arm(plan.arm_scenario)
    loops: dict[str, LoopSummary] = {}
    predicted: list[PredictedError] = []
    gravity: dict[str, GravitySummary] = {}
    for gain_set, gains in plan.loop_gains:
        scenario = plan.arm_scenario.with_gains(gains)
        loop = analyse_loop(scenario, arm)
        loops[gain_set] = LoopSummary.from_analysis(loop)
        for case in CASES:
            key = CaseKey(case.name, "horizontal", gain_set)
            case_s = plan.case_run(key).scenario
            found = predicted_error(
                loop.discrete, reference_for(case_s), case_s.sim.resolved_window()
            )
            predicted.append(PredictedError.from_prediction(key, found))
        gravity[gain_set] = GravitySummary.from_load(gravity_load(scenario))
    velocity0: dict[str, tuple[float, float]] = {}
    for case in CASES:
        case_s = plan.case_run(CaseKey(case.name, "horizontal", "tuned")).scenario
        vx, vy = (tidy_zero(v) for v in reference_for(case_s).velocity(0.0))
        velocity0[case.name] = (vx, vy)
    return AnalysisResult(
        position_coupling_per_s=arm.position_coupling,
        mass_matrix_inverse_diagonal=tuple(np.diag(arm.b_continuous).tolist()),
        loops=loops,
        predicted=tuple(predicted),
        gravity=gravity,
        reference_velocity_at_0_m_s=velocity0,
        errata=errata_checks(),
    )


def run_recorded_and_analysis(
    plan: ReproductionPlan, figure_root: Path | None, progress: Progress | None = None
) -> tuple[tuple[RecordedRun, ...], AnalysisResult]:
    """Run the recorded runs in a process pool and the analysis here, meanwhile.

    Args:
        plan: What to run.
        figure_root: The ``figures/`` folder (None: no figures, whatever the plan says).
        progress: Called with a one-line message at each stage.
    """
    say = progress or (lambda _message: None)
    jobs = plan.recorded
    workers = plan.settings.resolved_workers()
    pool = ProcessPoolExecutor(max_workers=min(workers, len(jobs))) if workers > 1 else None
    try:
        futures = [pool.submit(run_recorded, job, figure_root) for job in jobs] if pool else []
        say("linearised loop, gravity and errata analysis")
        analysis = analyse(plan)
        if pool is not None:
            recorded = tuple(future.result() for future in futures)
        else:
            recorded = tuple(run_recorded(job, figure_root) for job in jobs)
    finally:
        if pool is not None:
            pool.shutdown()
    return recorded, analysis
