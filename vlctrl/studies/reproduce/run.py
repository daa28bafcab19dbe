"""Execute a `ReproductionPlan`: the runs, the recorded runs and the analysis, into typed results.

- `run_table_and_sweep`: the table and the grid through `vlctrl.studies.sweep.run_many`;
- `run_recorded_and_analysis`: the recorded runs and the decompositions in a
  process pool (one process each: their recordings are analysed where they
  ran) and, in this process meanwhile, `analyse`: the linearised loop,
  gravity and errata.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vlctrl.control.tip_pi import TipPIController
from vlctrl.errors import VlctrlError
from vlctrl.pipeline.runs import prepare, run_prepared, run_scenario, score
from vlctrl.results.metrics import tip_error, window_mask
from vlctrl.results.records import run_record
from vlctrl.scenario.specs import Scenario
from vlctrl.sim.batch import batch_key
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
from vlctrl.studies.reproduce.cases import CASES, PI_MODES, CaseKey
from vlctrl.studies.reproduce.decomposition import (
    HALF_DT_VARIANTS,
    Decomposition,
    VariantRun,
    decompose,
    start_up_cancelling_integral,
)
from vlctrl.studies.reproduce.plan import DecompositionJob, RecordedJob, ReproductionPlan
from vlctrl.studies.reproduce.results import (
    XY,
    CaseResult,
    DriftSummary,
    RecordedRun,
    Sweep,
    SweepCell,
)
from vlctrl.studies.sweep import SweepResult, run_many, run_one

__all__ = [
    "analyse",
    "rerun_beside_stopped_continuous",
    "run_decomposition",
    "run_recorded",
    "run_recorded_and_analysis",
    "run_table_and_sweep",
]

Progress = Callable[[str], None]


def _completed(result: SweepResult) -> bool:
    return result.record is not None and result.record["status"] == "completed"


def rerun_beside_stopped_continuous(
    scenarios: Sequence[Scenario], results: list[SweepResult], workers: int
) -> int:
    """Rerun alone the continuous-PI runs batched beside one that stopped early; return how many.

    A workaround, to go when `vlctrl.sim.batch` is fixed: in a compiled batch
    of continuous-PI arms (MuJoCo's control callback), an arm that diverges
    late in the run leaves the others' numbers off by up to ~0.2 % of
    themselves (knot, Kp = 20, Ki = 1e6 batched beside Kp = 2000, Ki = 3e6:
    max |e| y 2e-3 relative from its single run), where digital-PI batches and
    single runs agree to rounding. Whichever arms shared a batch, every
    completed continuous run of a batch key in which one did not complete is
    rerun alone (`vlctrl.studies.sweep.run_one`, as ``vlctrl run`` runs it).
    The default grid has no such run, so this costs nothing there.
    """
    groups: dict[tuple[object, ...], list[int]] = {}
    for index, scenario in enumerate(scenarios):
        if scenario.controller.pi == "continuous":
            groups.setdefault(batch_key(scenario), []).append(index)
    redo = [
        index
        for indices in groups.values()
        if not all(_completed(results[i]) for i in indices)
        for index in indices
        if _completed(results[index])
    ]
    if not redo:
        return 0
    if workers > 1:
        with ProcessPoolExecutor(max_workers=min(workers, len(redo))) as pool:
            again = list(pool.map(run_one, [scenarios[i] for i in redo]))
    else:
        again = [run_one(scenarios[i]) for i in redo]
    for index, result in zip(redo, again, strict=True):
        results[index] = result
    return len(redo)


def run_table_and_sweep(
    plan: ReproductionPlan, progress: Progress | None = None
) -> tuple[tuple[CaseResult, ...], Sweep, int]:
    """Run the plan's table and grid, batched; a run that fails is recorded as failed.

    Returns:
        The table, the grid, and how many continuous runs were rerun alone
        (`rerun_beside_stopped_continuous`).
    """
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
    reruns = rerun_beside_stopped_continuous(scenarios, results, settings.resolved_workers())
    table = len(plan.cases)
    cases = tuple(CaseResult.from_sweep_result(run, results[i]) for i, run in enumerate(plan.cases))
    cells = tuple(
        SweepCell.from_sweep_result(run, results[table + i]) for i, run in enumerate(plan.sweep)
    )
    return cases, Sweep(cells), reruns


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


def run_decomposition(job: DecompositionJob) -> Decomposition:
    """Run ``job``'s runs one at a time and split the digital PI's error (picklable).

    The ``tustin-cancelled`` run starts the PI's integral at -(dt/2) v_ref(0)
    (`vlctrl.control.tip_pi.TipPIController.initial_integral`); the others run
    their scenarios as ``vlctrl run`` does.
    """
    started = time.perf_counter()
    base = job.scenario("tustin")
    window = base.sim.resolved_window()
    runs: dict[str, VariantRun] = {}
    series: dict[str, NDArray[np.float64]] = {}
    velocity: tuple[float, float] = (math.nan, math.nan)
    try:
        for variant, scenario in job.runs:
            prepared = prepare(scenario)
            controller = prepared.controller
            if not isinstance(controller, TipPIController):
                raise VlctrlError(f"{scenario.controller.name} has no tip-velocity PI")
            vx, vy = (tidy_zero(v) for v in prepared.reference.velocity(0.0))
            velocity = (vx, vy)
            if variant == "tustin-cancelled":
                controller.initial_integral = start_up_cancelling_integral(
                    prepared.reference, scenario.sim.dt
                )
            recording = run_prepared(prepared)
            metrics = score(prepared, recording)
            error = tip_error(recording, scenario.arm.lengths, prepared.reference)
            mask = window_mask(recording.t, metrics.window_s, recording.dt)
            error_mm = error[mask] * 1e3
            runs[variant] = VariantRun.from_run(metrics, scenario.sim.dt, error_mm)
            if variant not in HALF_DT_VARIANTS:
                series[variant] = error_mm
    except VlctrlError as exc:
        return Decomposition(
            job.key, job.gains, base.sim.dt, window, velocity, runs, error=str(exc)
        )
    complete = all(runs[name].completed for name in series)
    components = (
        decompose(series["tustin"], series["tustin-cancelled"], series["continuous"])
        if complete
        else {}
    )
    return Decomposition(
        key=job.key,
        gains=job.gains,
        dt_s=base.sim.dt,
        window_s=window,
        reference_velocity_m_s=velocity,
        runs=runs,
        components=components,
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
        for pi in PI_MODES:
            model = loop.continuous if pi == "continuous" else loop.discrete
            for case in CASES:
                key = CaseKey(case.name, "horizontal", gain_set, pi)
                case_s = plan.case_run(key).scenario
                found = predicted_error(model, reference_for(case_s), case_s.sim.resolved_window())
                predicted.append(PredictedError.from_prediction(key, found))
        gravity[gain_set] = GravitySummary.from_load(gravity_load(scenario))
    velocity0: dict[str, tuple[float, float]] = {}
    for case in CASES:
        case_s = plan.case_run(CaseKey(case.name, "horizontal", "tuned", "tustin")).scenario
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
    plan: ReproductionPlan,
    figure_root: Path | None,
    progress: Progress | None = None,
    *,
    decompositions: Sequence[DecompositionJob] | None = None,
) -> tuple[tuple[RecordedRun, ...], tuple[Decomposition, ...], AnalysisResult]:
    """Run the decompositions and the recorded runs in a process pool, the analysis here meanwhile.

    Args:
        plan: What to run.
        figure_root: The ``figures/`` folder (None: no figures, whatever the plan says).
        progress: Called with a one-line message at each stage.
        decompositions: The decompositions to run (default: the plan's); the
            longest jobs (five runs each), so they start first.
    """
    say = progress or (lambda _message: None)
    jobs = plan.recorded
    splits = tuple(plan.decompositions if decompositions is None else decompositions)
    workers = plan.settings.resolved_workers()
    count = len(jobs) + len(splits)
    pool = ProcessPoolExecutor(max_workers=min(workers, count)) if workers > 1 else None
    try:
        split_futures: list[Future[Decomposition]] = []
        futures: list[Future[RecordedRun]] = []
        if pool is not None:
            split_futures = [pool.submit(run_decomposition, job) for job in splits]
            futures = [pool.submit(run_recorded, job, figure_root) for job in jobs]
        say("linearised loop, gravity and errata analysis")
        analysis = analyse(plan)
        if pool is not None:
            split = tuple(future.result() for future in split_futures)
            recorded = tuple(future.result() for future in futures)
        else:
            split = tuple(run_decomposition(job) for job in splits)
            recorded = tuple(run_recorded(job, figure_root) for job in jobs)
    finally:
        if pool is not None:
            pool.shutdown()
    return recorded, split, analysis
