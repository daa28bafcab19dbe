"""``vlctrl reproduce``: the paper's three cases measured, and a report explaining the difference.

`reproduce` runs, in order:

1. through `vlctrl.studies.sweep.run_many`: the three cases of Section V
   (``scenarios/case1_circle.toml``, ``case2_eight.toml``, ``case3_knot.toml``)
   x horizontal/vertical plane x Table III/tuned gains, and a Kp x Ki grid on
   each case (horizontal) showing which gains reach the paper's stated errors
   and at what torque;
2. in a process pool, the runs whose recordings the analysis needs: each
   case with figures (`vlctrl.results.figures.write_run_figures`), the vertical runs
   (the error's mean, i.e. the sag), the tuned runs at half the control step
   (the error floor of the velocity-only PI), and the drift runs of the
   redundant joint (virtual-link vs jacobian-transpose vs virtual-link-posture);
3. in this process, the linearised-loop analysis (`vlctrl.studies.reproduce.analysis`), the
   gravity load and the errata checks;

and writes ``report.md`` (every number in it measured by this run, except the
paper's own from `vlctrl.scenario.paper`), ``reproduction.json`` (one record per case
x plane x gain set), ``analysis.json`` (every analysis number), ``sweep.json``
(the grid) and ``figures/``.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vlctrl.errors import ConfigError, VlctrlError
from vlctrl.results.metrics import tip_error, window_mask
from vlctrl.results.outputs import atomic_write_json, atomic_write_text, json_safe
from vlctrl.results.records import run_record, versions
from vlctrl.scenario import paper
from vlctrl.scenario.gains import PAPER_GAINS, TUNED_GAINS
from vlctrl.scenario.loading import load_scenario_file, merge_mappings, scenario_from_mapping
from vlctrl.scenario.specs import Gains, Scenario
from vlctrl.sim.runner import run_scenario
from vlctrl.studies.reproduce.analysis import (
    LoopAnalysis,
    analyse_loop,
    drift,
    errata_checks,
    gravity_load,
    linearise_arm,
    predicted_error,
    reference_for,
    tidy_zero,
)
from vlctrl.studies.sweep import SweepResult, run_many

__all__ = [
    "CASES",
    "PRODUCTS",
    "SWEEP_KI",
    "SWEEP_KP",
    "Case",
    "ReproduceSettings",
    "case_scenario",
    "reproduce",
    "scenarios_dir",
]

PRODUCTS = ("report.md", "reproduction.json", "analysis.json", "sweep.json")
FIGURES_DIR = "figures"


@dataclass(frozen=True)
class Case:
    """One of the paper's cases (Section V)."""

    name: str
    label: str
    file: str
    equations: str


CASES = (
    Case("circle", "Case I", "case1_circle.toml", "eqs. 19-20"),
    Case("eight", "Case II", "case2_eight.toml", "eqs. 21-22"),
    Case("knot", "Case III", "case3_knot.toml", "eqs. 23-24"),
)
PLANES = ("horizontal", "vertical")
GAIN_SETS = ("paper", "tuned")
SWEEP_KP = (0.5, 2.0, 8.0, 30.0, 100.0, 300.0, 600.0)  # [N s/m]; 0.5 is Table III's
SWEEP_KI = (0.01, 1.0, 100.0, 1e4, 1e5, 3e5, 1e6)  # [N/m]; 0.01 is Table III's


def scenarios_dir() -> Path:
    """The folder holding the case files (packaged copy first, then the repository's)."""
    here = Path(__file__).resolve().parent
    for candidate in (here.parents[1] / "_scenarios", here.parents[2] / "scenarios"):
        if (candidate / CASES[0].file).is_file():
            return candidate
    raise ConfigError(f"cannot find the scenarios folder (with {CASES[0].file}) next to {here}")


@dataclass(frozen=True)
class ReproduceSettings:
    """What `reproduce` runs.

    Attributes:
        duration: Run length [s]; None keeps the case files' (5 s).
        window: Metric window [s]; None keeps the case files' ([1 s, end]).
        executor: `vlctrl.studies.sweep.run_many` executor.
        workers: Parallel workers (None: every core).
        figures: Write the figures of each case.
        animation: Also write each case's animation.gif (slow).
        sweep: Run the Kp x Ki grid.
    """

    duration: float | None = None
    window: tuple[float, float | None] | None = None
    executor: str = "local"
    workers: int | None = None
    figures: bool = True
    animation: bool = False
    sweep: bool = True


def case_scenario(
    case: Case,
    plane: str,
    gain_set: str,
    settings: ReproduceSettings,
    *,
    gains: Gains | None = None,
    dt: float | None = None,
    controller: str | None = None,
    name: str | None = None,
) -> Scenario:
    """The case file's scenario with the plane, gains (a set or explicit) and overrides applied."""
    base = load_scenario_file(scenarios_dir() / case.file)
    override: dict[str, Any] = {"arm": {"plane": plane}, "controller": {}, "sim": {}}
    if gains is not None:
        override["controller"]["gains"] = {"kp": gains.kp, "ki": gains.ki, "name": gains.name}
    else:
        override["controller"]["gains"] = gain_set
    if controller is not None:
        override["controller"]["name"] = controller
    if settings.duration is not None:
        override["sim"]["duration"] = settings.duration
    if settings.window is not None:
        start, end = settings.window
        override["sim"]["window"] = [start] if end is None else [start, end]
    if dt is not None:
        override["sim"]["dt"] = dt
    merged = merge_mappings(base, override)
    if isinstance(base.get("controller", {}).get("gains"), str):
        merged["controller"]["gains"] = override["controller"]["gains"]
    merged["name"] = name or f"{case.name}-{plane}-{gain_set}"
    return scenario_from_mapping(merged, source=f"{case.file} ({plane}, {gain_set})")


# ---------------------------------------------------------------------------
# Runs that need the recording (figures, means, drift): one process each


@dataclass(frozen=True)
class RecordedJob:
    """A run whose recording is analysed where it ran.

    Attributes:
        key: Its name in the results.
        scenario: What runs.
        figure_dir: Where to write its figures (None: none).
        animation: Whether to write the animation too.
        drift_period: Sample the joint angles every this many seconds (None: not).
    """

    key: str
    scenario: Scenario
    figure_dir: str | None = None
    animation: bool = False
    drift_period: float | None = None


def run_recorded(job: RecordedJob) -> dict[str, Any]:
    """Run ``job`` and return its record, the error's mean, drift and figure files (picklable)."""
    started = time.perf_counter()
    try:
        result = run_scenario(job.scenario)
    except VlctrlError as exc:
        return {"key": job.key, "error": str(exc)}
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
    out: dict[str, Any] = {
        "key": job.key,
        "record": record,
        "mean_error_mm": {"x": float(mean[0]), "y": float(mean[1])},
    }
    if job.drift_period is not None and result.recording.steps > 1:
        found = drift(
            result.recording.t,
            result.recording.q,
            lengths,
            job.drift_period,
            scenario.sim.resolved_window()[0],
        )
        out["drift"] = {
            "samples": int(found.times.shape[0]),
            "rate_rad_s": [float(v) for v in found.rate_rad_s],
            "change_rad": [float(v) for v in found.change_rad],
            "tip_spread_mm": found.tip_spread_mm,
            "first_sample_s": float(found.times[0]) if found.times.shape[0] else math.nan,
            "last_sample_s": float(found.times[-1]) if found.times.shape[0] else math.nan,
        }
    if job.figure_dir is not None:
        figure_dir = Path(job.figure_dir)
        figure_dir.mkdir(parents=True, exist_ok=True)
        try:
            from vlctrl.results.figures import write_run_figures

            files = write_run_figures(figure_dir, result, svg=False, animation=job.animation)
            out["figures"] = [str(p) for p in files]
        except Exception as exc:  # a figure that fails must not lose the measurements
            out["figure_error"] = f"{type(exc).__name__}: {exc}"
    out["job_wall_time_s"] = time.perf_counter() - started
    return out


# ---------------------------------------------------------------------------
# The reproduction


def _circle_period(scenario: Scenario) -> float:
    omega = float(reference_for(scenario).parameters()["omega"])
    return 2 * math.pi / omega


def reproduce(
    out: Path,
    settings: ReproduceSettings | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    command: str = "vlctrl reproduce",
) -> dict[str, Any]:
    """Run the reproduction into ``out`` (prepared by the caller); return the analysis data."""
    settings = settings or ReproduceSettings()
    say = progress or (lambda _message: None)
    started = time.perf_counter()
    workers = settings.workers or os.cpu_count() or 1
    tuned = TUNED_GAINS["virtual-link"]

    # 1. The table and the sweep, through run_many
    table_keys: list[tuple[str, str, str]] = []
    scenarios: list[Scenario] = []
    for case in CASES:
        for plane in PLANES:
            for gain_set in GAIN_SETS:
                table_keys.append((case.name, plane, gain_set))
                scenarios.append(case_scenario(case, plane, gain_set, settings))
    sweep_keys: list[tuple[str, float, float]] = []
    if settings.sweep:
        for case in CASES:
            for kp in SWEEP_KP:
                for ki in SWEEP_KI:
                    gains = Gains(kp=kp, ki=ki, name="sweep")
                    sweep_keys.append((case.name, kp, ki))
                    scenarios.append(
                        case_scenario(
                            case,
                            "horizontal",
                            "sweep",
                            settings,
                            gains=gains,
                            name=f"{case.name}-sweep-kp{kp:g}-ki{ki:g}",
                        )
                    )
    total = len(scenarios)

    def tick(done: int, _total: int) -> None:
        if done == total or done % 10 == 0:
            say(f"cases and sweep: {done}/{total} runs")

    results = run_many(
        scenarios, executor=settings.executor, workers=settings.workers, progress=tick
    )
    table = {key: results[i] for i, key in enumerate(table_keys)}
    sweep = {key: results[len(table_keys) + i] for i, key in enumerate(sweep_keys)}
    runs_wall = time.perf_counter() - started
    # The table's data first, so that a run stopped later still leaves it.
    reproduction = _reproduction_records(table)
    sweep_records = [_sweep_record(key, sweep[key]) for key in sweep_keys]
    atomic_write_json(out / "reproduction.json", reproduction)
    atomic_write_json(out / "sweep.json", sweep_records)

    # 2. The recorded runs
    jobs: list[RecordedJob] = []
    circle_h = case_scenario(CASES[0], "horizontal", "paper", settings)
    period = _circle_period(circle_h)
    # The improved controller, numpy-only and the slowest run: first.
    for plane in PLANES:
        jobs.append(
            RecordedJob(
                f"drift-virtual-link-posture-tuned-{plane}",
                case_scenario(
                    CASES[0],
                    plane,
                    "tuned",
                    settings,
                    controller="virtual-link-posture",
                    gains=tuned,
                    name=f"circle-{plane}-drift-virtual-link-posture-tuned",
                ),
                drift_period=period,
            )
        )
    figure_root = out / FIGURES_DIR
    for case in CASES:
        for gain_set in GAIN_SETS:
            jobs.append(
                RecordedJob(
                    f"horizontal-{case.name}-{gain_set}",
                    case_scenario(case, "horizontal", gain_set, settings),
                    figure_dir=str(figure_root / f"{case.name}-{gain_set}")
                    if settings.figures
                    else None,
                    animation=settings.animation,
                    drift_period=period if case.name == "circle" else None,
                )
            )
            jobs.append(
                RecordedJob(
                    f"vertical-{case.name}-{gain_set}",
                    case_scenario(case, "vertical", gain_set, settings),
                    drift_period=period if case.name == "circle" else None,
                )
            )
        dt = case_scenario(case, "horizontal", "tuned", settings).sim.dt
        jobs.append(
            RecordedJob(
                f"half-dt-{case.name}",
                case_scenario(
                    case,
                    "horizontal",
                    "tuned",
                    settings,
                    dt=dt / 2,
                    name=f"{case.name}-horizontal-tuned-half-dt",
                ),
            )
        )
    # The same PI gains as virtual-link's, so that only the torque map differs.
    for plane, gain_set, gains in (
        ("horizontal", "paper", PAPER_GAINS),
        ("horizontal", "tuned", tuned),
        ("vertical", "tuned", tuned),
    ):
        jobs.append(
            RecordedJob(
                f"drift-jacobian-transpose-{gain_set}-{plane}",
                case_scenario(
                    CASES[0],
                    plane,
                    gain_set,
                    settings,
                    controller="jacobian-transpose",
                    gains=gains,
                    name=f"circle-{plane}-drift-jacobian-transpose-{gain_set}",
                ),
                drift_period=period,
            )
        )
    say(f"recorded runs (figures, sag, floor, drift): {len(jobs)} runs")
    recorded_start = time.perf_counter()
    pool = ProcessPoolExecutor(max_workers=min(workers, len(jobs))) if workers > 1 else None
    try:
        futures = [pool.submit(run_recorded, job) for job in jobs] if pool is not None else []
        # 3. The analysis, here, while the pool works
        say("linearised loop, gravity and errata analysis")
        analysis = _analysis(circle_h, tuned, settings)
        recorded = (
            {f.result()["key"]: f.result() for f in futures}
            if pool is not None
            else {job.key: run_recorded(job) for job in jobs}
        )
    finally:
        if pool is not None:
            pool.shutdown()
    recorded_wall = time.perf_counter() - recorded_start

    # 4. Write
    data: dict[str, Any] = {
        "settings": {
            "duration_s": settings.duration,
            "window_s": None if settings.window is None else list(settings.window),
            "executor": settings.executor,
            "workers": workers,
            "figures": settings.figures,
            "animation": settings.animation,
            "sweep": settings.sweep,
        },
        "analysis": analysis,
        "recorded": {
            k: {kk: vv for kk, vv in v.items() if kk != "record"} for k, v in recorded.items()
        },
        "recorded_records": {k: v.get("record") for k, v in recorded.items()},
        "wall_time_s": {
            "table_and_sweep": runs_wall,
            "recorded_and_analysis": recorded_wall,
            "total": time.perf_counter() - started,
        },
        "versions": versions(),
        "cpu_count": os.cpu_count(),
        "command": command,
    }
    report = render_report(reproduction, sweep_records, data, out)
    data["wall_time_s"]["total"] = time.perf_counter() - started
    atomic_write_json(out / "analysis.json", json_safe(data))
    atomic_write_text(out / "report.md", report)
    return data


def _metric(record: dict[str, Any] | None, key: str) -> dict[str, float | None]:
    if record is None:
        return {"x": None, "y": None}
    return dict(record[key])


def _reproduction_records(table: dict[tuple[str, str, str], SweepResult]) -> list[dict[str, Any]]:
    out = []
    for case in CASES:
        for plane in PLANES:
            for gain_set in GAIN_SETS:
                result = table[(case.name, plane, gain_set)]
                record = result.record
                gains = result.scenario.controller.gains
                out.append(
                    {
                        "case": case.name,
                        "paper_case": case.label,
                        "scenario_file": f"scenarios/{case.file}",
                        "plane": plane,
                        "gain_set": gain_set,
                        "gains": {"kp": gains.kp, "ki": gains.ki},
                        "max_abs_error_mm": _metric(record, "max_abs_error_mm"),
                        "rms_error_mm": _metric(record, "rms_error_mm"),
                        "paper_stated_error_mm": dict(paper.STATED_ERRORS_MM[case.name]),
                        "peak_torque_nm": None if record is None else record["peak_torque_nm"],
                        "status": "error" if record is None else record["status"],
                        "reason": result.error if record is None else record["reason"],
                        "window_s": None if record is None else record["window_s"],
                        "duration_s": result.scenario.sim.duration,
                        "dt_s": result.scenario.sim.dt,
                        "trajectory_parameters": None
                        if record is None
                        else record["trajectory_parameters"],
                    }
                )
    return out


def _sweep_record(key: tuple[str, float, float], result: SweepResult) -> dict[str, Any]:
    case, kp, ki = key
    record = result.record
    stated = paper.STATED_ERRORS_MM[case]
    out: dict[str, Any] = {
        "case": case,
        "kp": kp,
        "ki": ki,
        "status": "error" if record is None else record["status"],
        "max_abs_error_mm": _metric(record, "max_abs_error_mm"),
        "rms_error_mm": _metric(record, "rms_error_mm"),
        "peak_torque_nm": None
        if record is None
        else max((v for v in record["peak_torque_nm"] if v is not None), default=None),
    }

    def meets(metric: str) -> bool:
        values = out[metric]
        return out["status"] == "completed" and all(
            values[a] is not None and values[a] <= stated[a] for a in ("x", "y")
        )

    out["meets_stated_max"] = meets("max_abs_error_mm")
    out["meets_stated_rms"] = meets("rms_error_mm")
    return out


def _loop_summary(loop: LoopAnalysis) -> dict[str, Any]:
    return {
        "kp": loop.kp,
        "ki": loop.ki,
        "mobility_eigenvalues": list(loop.mobility_eigenvalues),
        "mobility_directions": loop.mobility_directions.T.tolist(),
        "modal_margins": loop.modal_margins,
        "bandwidth_rad_s": loop.bandwidth_rad_s,
        "step": loop.step,
        "poles_continuous": [complex(p) for p in loop.poles_continuous],
        "poles_discrete_s": [complex(p) for p in loop.poles_discrete_s],
        "jacobian_singular_values_m": list(loop.singular_values),
    }


def _analysis(circle: Scenario, tuned: Gains, settings: ReproduceSettings) -> dict[str, Any]:
    arm = linearise_arm(circle)
    out: dict[str, Any] = {
        "position_coupling_per_s": arm.position_coupling,
        "mass_matrix_inverse_diagonal": np.diag(arm.b_continuous).tolist(),
    }
    loops: dict[str, Any] = {}
    predictions: dict[str, Any] = {}
    gravity: dict[str, Any] = {}
    for gain_set, gains in (("paper", PAPER_GAINS), ("tuned", tuned)):
        scenario = circle.with_gains(gains)
        loop = analyse_loop(scenario, arm)
        loops[gain_set] = _loop_summary(loop)
        for case in CASES:
            case_s = case_scenario(case, "horizontal", gain_set, settings)
            window = case_s.sim.resolved_window()
            predictions[f"{case.name}-{gain_set}"] = predicted_error(
                loop.discrete, reference_for(case_s), window
            )
        load = gravity_load(scenario)
        gravity[gain_set] = {
            "torques_nm": load.torques_nm.tolist(),
            "tip_force_n": load.tip_force_n.tolist(),
            "unmatched_nm": load.unmatched_nm,
            "integral_m": load.integral_m,
        }
    velocity0: dict[str, list[float]] = {}
    for case in CASES:
        case_s = case_scenario(case, "horizontal", "tuned", settings)
        velocity0[case.name] = [tidy_zero(v) for v in reference_for(case_s).velocity(0.0)]
    out["loops"] = loops
    out["predicted_error"] = predictions
    out["gravity"] = gravity
    out["reference_velocity_at_0_m_s"] = velocity0
    out["errata"] = errata_checks()
    return out


# ---------------------------------------------------------------------------
# The report


def _f(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    number = float(value)
    if math.isnan(number):
        return "-"
    if math.isinf(number):
        return "inf"
    return f"{number:.{digits}g}"


def _ratio(a: Any, b: Any) -> float:
    if a is None or b is None or not b:
        return math.nan
    return float(a) / float(b)


def _table_section(reproduction: list[dict[str, Any]]) -> list[str]:
    lines = [
        "## 1. The paper's stated errors and vlctrl's",
        "",
        "Per case and axis: the error Section V states (quoted from `vlctrl/paper.py`), and "
        "vlctrl's max |e| and RMS over the metric window, with Table III's gains exactly "
        f"(Kp = {paper.KP:g} N s/m, Ki = {paper.KI:g} N/m) and with the tuned gains. The paper "
        "does not say whether its figure is a maximum or an RMS, nor over which interval "
        '("after some initial disturbances"), so both are given. ratio = vlctrl max |e| / '
        "stated.",
        "",
    ]
    by_key = {(r["case"], r["plane"], r["gain_set"]): r for r in reproduction}
    for plane in PLANES:
        lines += [
            f"### {plane.capitalize()} plane",
            "",
            "| case | axis | paper [mm] | Table III max [mm] | Table III RMS [mm] | ratio "
            "| tuned max [mm] | tuned RMS [mm] | ratio |",
            "|:---|:---|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for case in CASES:
            paper_run = by_key[(case.name, plane, "paper")]
            tuned_run = by_key[(case.name, plane, "tuned")]
            for axis in ("x", "y"):
                stated = paper.STATED_ERRORS_MM[case.name][axis]
                cells = [f"{case.label} ({case.name})", axis, f"{stated:g}"]
                for run in (paper_run, tuned_run):
                    if run["status"] != "completed":
                        cells += [f"**{run['status']}**", "", ""]
                        continue
                    mx = run["max_abs_error_mm"][axis]
                    cells += [_f(mx), _f(run["rms_error_mm"][axis]), _f(_ratio(mx, stated), 2)]
                lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    for gain_set in GAIN_SETS:
        ratios = [
            _ratio(r["max_abs_error_mm"][a], r["paper_stated_error_mm"][a])
            for r in reproduction
            if r["gain_set"] == gain_set and r["plane"] == "horizontal"
            for a in ("x", "y")
        ]
        finite = [v for v in ratios if math.isfinite(v)]
        if finite:
            label = "Table III's gains" if gain_set == "paper" else "the tuned gains"
            lines.append(
                f"- Horizontal plane, {label}: vlctrl's max |e| is {_f(min(finite), 2)} to "
                f"{_f(max(finite), 2)} times the paper's stated error."
            )
    peaks = {
        (r["case"], r["plane"], r["gain_set"]): max(v for v in r["peak_torque_nm"] if v is not None)
        for r in reproduction
        if r["peak_torque_nm"]
    }
    if peaks:
        lines.append(
            "- Peak joint torque over the whole run (start-up included): Table III "
            f"{_f(min(v for k, v in peaks.items() if k[2] == 'paper'))} to "
            f"{_f(max(v for k, v in peaks.items() if k[2] == 'paper'))} N m, tuned "
            f"{_f(min(v for k, v in peaks.items() if k[2] == 'tuned'))} to "
            f"{_f(max(v for k, v in peaks.items() if k[2] == 'tuned'))} N m."
        )
    lines.append("")
    return lines


def _figures_section(data: dict[str, Any], out: Path) -> list[str]:
    lines = ["## 2. Figures", ""]
    recorded = data["recorded"]
    if not data["settings"]["figures"]:
        return [*lines, "Figures were not requested (`--no-figures`).", ""]
    lines += [
        "For each case, from the horizontal-plane run with each gain set (written by "
        "`vlctrl.results.figures.write_run_figures`): the reference and actual "
        "tip path (the paper's "
        "Figs. 10, 12, 14), the x and y tip error against time with the metric window shaded "
        "(Figs. 11, 13, 15) and a stroboscopic still of the arm (Figs. 16-18 are animations; "
        "`--animation` writes those too).",
        "",
    ]
    for case in CASES:
        lines.append(f"### {case.label}: {case.name} ({case.equations})")
        lines.append("")
        for gain_set in GAIN_SETS:
            entry = recorded.get(f"horizontal-{case.name}-{gain_set}", {})
            files = entry.get("figures", [])
            label = "Table III gains" if gain_set == "paper" else "tuned gains"
            if entry.get("figure_error"):
                lines.append(f"- {label}: figures failed: {entry['figure_error']}")
                continue
            if not files:
                lines.append(f"- {label}: no figures written")
                continue
            links = []
            for name in files:
                rel = Path(name).resolve().relative_to(out.resolve())
                if rel.suffix == ".png":
                    links.append(f"![{case.name}, {label}: {rel.stem}]({rel.as_posix()})")
                else:
                    links.append(f"[{rel.name}]({rel.as_posix()})")
            lines.append(f"{label}:")
            lines.append("")
            lines += links
            lines.append("")
    return lines


def _loop_section(data: dict[str, Any], reproduction: list[dict[str, Any]]) -> list[str]:
    analysis = data["analysis"]
    loops = analysis["loops"]
    omega = paper.CIRCLE_OMEGA
    paper_loop = loops["paper"]
    lines = [
        "## 3. The bandwidth Table III's gains give this arm",
        "",
        "How: the arm (Table III, initial angles 0.69813 rad, horizontal plane) is linearised "
        "about its initial configuration at rest twice, independently: continuous, by central "
        "differences (step 1e-6) of MuJoCo's forward dynamics (`mj_forward`, joint "
        "accelerations per joint rate and per torque), and discrete, by central differences of "
        "one control step of `mj_step` (RK4, torque held over the step, which is what the "
        "digital controller sees; MuJoCo's `mjd_transitionFD` does not support RK4). The "
        "joint angles do not enter the velocity dynamics at rest in this plane (largest "
        f"d(q'[k+1])/d(q[k]) measured: {_f(analysis['position_coupling_per_s'])} 1/s), so the "
        "joint rates are the plant's whole state. The PI of Fig. 8 (continuous Kp + Ki/s, and "
        "the discrete Tustin filter of `vlctrl.control.pi` that the runs use) is closed around it "
        "through the virtual-link torque map at q0 (eq. 18 with the 0.5 modulus of eq. 15), "
        "and python-control computes the poles, `margin`, `bandwidth` (continuous) and "
        "`step_info`; for the discrete loop the -3 dB point and margins are found on "
        "python-control's frequency response (its `bandwidth` evaluates discrete systems "
        "off the unit circle in this version).",
        "",
        "K = J M^-1 T (tip acceleration per unit tip effort through the map T) has two "
        "principal directions (eigenvectors); along each the velocity loop is about "
        "lambda (Kp + Ki/s) / (s + R_j/I_j), R_j/I_j being the joint resistance over the "
        "joint inertia: the proportional term alone would cross over near Kp lambda if that "
        "exceeds R_j/I_j, and not at all if it does not, leaving the crossover to the "
        "integral term; the table sets Kp lambda beside the crossover python-control finds.",
        "",
        "| gains | direction | lambda [1/kg] | unit vector (x, y) | Kp lambda [rad/s] | "
        "crossover [rad/s] | phase margin [deg] | gain margin | crossover, digital [rad/s] | "
        "phase margin, digital [deg] | closed-loop bandwidth [rad/s] (continuous / digital) |",
        "|:---|:---|---:|:---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for gain_set in GAIN_SETS:
        loop = loops[gain_set]
        for i in range(2):
            margins = loop["modal_margins"][i]
            bw = loop["bandwidth_rad_s"]
            vector = loop["mobility_directions"][i]
            lines.append(
                f"| {gain_set} (Kp {loop['kp']:g}, Ki {loop['ki']:g}) | {i + 1} | "
                f"{_f(loop['mobility_eigenvalues'][i])} | ({vector[0]:.3f}, {vector[1]:.3f}) | "
                f"{_f(loop['kp'] * loop['mobility_eigenvalues'][i])} | "
                f"{_f(margins['crossover_rad_s'])} | {_f(margins['phase_margin_deg'])} | "
                f"{_f(margins['gain_margin'])} | {_f(margins['discrete_crossover_rad_s'])} | "
                f"{_f(margins['discrete_phase_margin_deg'])} | "
                f"{_f(bw[f'mode{i + 1}_continuous'])} / {_f(bw[f'mode{i + 1}_discrete'])} |"
            )
    lines += [
        "",
        "| gains | axis | bandwidth v_ref -> v [rad/s] (continuous / digital) | rise time [s] "
        "| settling time (2 %) [s] | overshoot [%] |",
        "|:---|:---|---:|---:|---:|---:|",
    ]
    for gain_set in GAIN_SETS:
        loop = loops[gain_set]
        for axis in ("x", "y"):
            step = loop["step"][axis]
            bw = loop["bandwidth_rad_s"]
            lines.append(
                f"| {gain_set} | {axis} | {_f(bw[f'{axis}_continuous'])} / "
                f"{_f(bw[f'{axis}_discrete'])} | {_f(step['RiseTime'])} | "
                f"{_f(step['SettlingTime'])} | {_f(step['Overshoot'])} |"
            )
    lines += [
        "",
        "(- : python-control's `step_info` found no settling within its simulated horizon.)",
    ]
    slowest = min(paper_loop["bandwidth_rad_s"][f"{a}_continuous"] for a in ("x", "y"))
    fastest = max(paper_loop["bandwidth_rad_s"][f"{a}_continuous"] for a in ("x", "y"))
    poles = sorted(paper_loop["poles_continuous"], key=abs)
    lines += [
        "",
        f"Against the trajectories' {omega:g} rad/s (Table III's w; the eight's x and the "
        "knot's y run at it, the others at half): with Table III's gains the closed "
        f"tip-velocity loop's bandwidth is {_f(fastest)} rad/s on one axis and {_f(slowest)} "
        f"rad/s on the other, {_f(omega / fastest, 2)} and {_f(omega / slowest, 2)} times below "
        "the trajectory's frequency; the closed loop's slowest poles are at "
        + ", ".join(f"{_f(abs(p))}" for p in poles[:3])
        + " rad/s (continuous model).",
        "",
        "Prediction against simulation: the steady-state tip error the linear (digital) loop "
        "predicts for each case, (I - T(w)) V(w) / (j w) summed over the reference's "
        "frequencies and scored over the same window, beside the simulated one (the "
        "nonlinear arm moves away from q0 along the path; the prediction holds q0).",
        "",
        "| case | gains | predicted max x / y [mm] | simulated max x / y [mm] | predicted RMS "
        "x / y [mm] | simulated RMS x / y [mm] |",
        "|:---|:---|---:|---:|---:|---:|",
    ]
    by_key = {(r["case"], r["plane"], r["gain_set"]): r for r in reproduction}
    circle_pred = analysis["predicted_error"]["circle-paper"]["max_abs_error_mm"]
    amplitude_mm = 1e3 * float(
        (by_key[("circle", "horizontal", "paper")]["trajectory_parameters"] or {}).get(
            "amplitude", math.nan
        )
    )
    lines[-4] = lines[-4].replace(
        "(continuous model).",
        "(continuous model). For the circle the linear loop predicts, with these gains, a "
        f"steady lag of up to {_f(max(circle_pred.values()))} mm, "
        f"{_f(100 * max(circle_pred.values()) / amplitude_mm, 2)} % of the circle's radius.",
    )
    for case in CASES:
        for gain_set in GAIN_SETS:
            pred = analysis["predicted_error"][f"{case.name}-{gain_set}"]
            sim = by_key[(case.name, "horizontal", gain_set)]
            lines.append(
                f"| {case.label} | {gain_set} | {_f(pred['max_abs_error_mm']['x'])} / "
                f"{_f(pred['max_abs_error_mm']['y'])} | {_f(sim['max_abs_error_mm']['x'])} / "
                f"{_f(sim['max_abs_error_mm']['y'])} | {_f(pred['rms_error_mm']['x'])} / "
                f"{_f(pred['rms_error_mm']['y'])} | {_f(sim['rms_error_mm']['x'])} / "
                f"{_f(sim['rms_error_mm']['y'])} |"
            )
    sv = paper_loop["jacobian_singular_values_m"]
    lines += [
        "",
        f"Singular values of the tip Jacobian at q0: {_f(sv[0])} m and {_f(sv[1])} m "
        "(the damped-least-squares baseline's default damping is set against the smaller).",
        "",
    ]
    return lines


def _sweep_section(
    sweep: list[dict[str, Any]], data: dict[str, Any], reproduction: list[dict[str, Any]]
) -> list[str]:
    if not sweep:
        return ["## 4. Which gains reach the paper's errors", "", "The sweep was not run.", ""]
    lines = [
        "## 4. Which gains reach the paper's errors",
        "",
        "How: every (Kp, Ki) of the grid below runs each case (horizontal "
        "plane, the case "
        "file's duration and window, virtual-link controller) through "
        "`vlctrl.studies.sweep.run_many`. "
        "A cell shows max(max |e| x, max |e| y) [mm] / peak joint torque over the whole run "
        "[N m]; **max** marks a run whose max |e| is within the paper's stated error on both "
        "axes, *rms* one whose RMS only is; `div` a run that diverged.",
        "",
    ]
    kps = sorted({r["kp"] for r in sweep})
    kis = sorted({r["ki"] for r in sweep})
    for case in CASES:
        rows = {(r["kp"], r["ki"]): r for r in sweep if r["case"] == case.name}
        if not rows:
            continue
        stated = paper.STATED_ERRORS_MM[case.name]
        lines += [
            f"### {case.label} ({case.name}): stated x {stated['x']:g} mm, y {stated['y']:g} mm",
            "",
            "| Kp \\ Ki | " + " | ".join(f"{ki:g}" for ki in kis) + " |",
            "|---:|" + "---:|" * len(kis),
        ]
        for kp in kps:
            cells = []
            for ki in kis:
                r = rows.get((kp, ki))
                if r is None:
                    cells.append("")
                    continue
                if r["status"] != "completed":
                    cells.append("div" if r["status"] == "diverged" else r["status"])
                    continue
                worst = max(r["max_abs_error_mm"]["x"], r["max_abs_error_mm"]["y"])
                mark = (
                    " **max**"
                    if r["meets_stated_max"]
                    else (" *rms*" if r["meets_stated_rms"] else "")
                )
                cells.append(f"{_f(worst, 2)} / {_f(r['peak_torque_nm'], 2)}{mark}")
            lines.append(f"| {kp:g} | " + " | ".join(cells) + " |")
        meeting = [r for r in rows.values() if r["meets_stated_max"]]
        meeting_rms = [r for r in rows.values() if r["meets_stated_rms"]]
        lines.append("")
        if meeting:
            cheapest = min(meeting, key=lambda r: r["peak_torque_nm"])
            lines.append(
                f"{len(meeting)} of {len(rows)} grid points reach the stated error as a max; "
                f"the one with the lowest peak torque is Kp = {cheapest['kp']:g}, Ki = "
                f"{cheapest['ki']:g} at {_f(cheapest['peak_torque_nm'])} N m; the lowest Kp "
                f"that does is {min(r['kp'] for r in meeting):g} N s/m (Table III: "
                f"{paper.KP:g})."
            )
        elif meeting_rms:
            lines.append(
                f"No grid point reaches the stated error as a max; {len(meeting_rms)} reach it "
                "as an RMS."
            )
        else:
            lines.append("No grid point reaches the stated error, neither as a max nor as an RMS.")
        completed = [r for r in rows.values() if r["status"] == "completed"]
        if completed:
            best = min(
                completed, key=lambda r: max(r["max_abs_error_mm"]["x"], r["max_abs_error_mm"]["y"])
            )
            lines.append(
                "The grid's smallest max |e|: "
                f"x {_f(best['max_abs_error_mm']['x'])} mm, y {_f(best['max_abs_error_mm']['y'])} "
                f"mm at Kp = {best['kp']:g}, Ki = {best['ki']:g} (peak torque "
                f"{_f(best['peak_torque_nm'])} N m)."
            )
        dt = next(r["dt_s"] for r in reproduction if r["case"] == case.name)
        v0 = data["analysis"]["reference_velocity_at_0_m_s"][case.name]
        for k, axis in enumerate(("x", "y")):
            floor = dt / 2 * abs(v0[k]) * 1e3
            if floor > 0:
                lines.append(
                    f"On {axis}, the axis this reference starts along, the velocity-only PI's "
                    f"floor (section 5) is (dt/2) |v_ref(0)| = {_f(floor)} mm at dt = {dt:g} s, "
                    + (
                        f"above the stated {stated[axis]:g} mm: no gain can reach it at this dt."
                        if floor > stated[axis]
                        else f"below the stated {stated[axis]:g} mm."
                    )
                )
        table3 = rows.get((paper.KP, paper.KI))
        if table3 is not None and table3["status"] == "completed":
            worst = max(table3["max_abs_error_mm"]["x"], table3["max_abs_error_mm"]["y"])
            lines.append(
                f"Table III's point: {_f(worst)} mm, {_f(worst / max(stated.values()), 2)} "
                "times the larger stated error."
            )
        lines.append("")
    return lines


def _floor_section(data: dict[str, Any]) -> list[str]:
    recorded = data["recorded"]
    analysis = data["analysis"]
    lines = [
        "## 5. The error floor of the velocity-only PI",
        "",
        "The PI of Fig. 8 sees only the tip-velocity error; position is never fed back. Its "
        "integral state is the sampled sum of velocity errors, and the Tustin filter counts "
        "the start-up jump of the error (the reference starts moving at v_ref(0) while the arm "
        "is at rest) with half a step too much, so the tip settles with a permanent offset of "
        "about -(dt/2) v_ref(0) that no gain removes. How: the tuned runs of each case at the "
        "case's dt and at dt/2 (horizontal); mean tip error over the window, against the "
        "predicted -(dt/2) v_ref(0).",
        "",
        "| case | axis | v_ref(0) [m/s] | predicted offset at dt [mm] | mean error at dt [mm] "
        "| mean error at dt/2 [mm] | ratio dt / (dt/2) |",
        "|:---|:---|---:|---:|---:|---:|---:|",
    ]
    for case in CASES:
        full = recorded.get(f"horizontal-{case.name}-tuned", {})
        half = recorded.get(f"half-dt-{case.name}", {})
        record = data["recorded_records"].get(f"horizontal-{case.name}-tuned") or {}
        dt = record.get("dt_s", math.nan)
        v0 = analysis["reference_velocity_at_0_m_s"][case.name]
        for k, axis in enumerate(("x", "y")):
            m_full = full.get("mean_error_mm", {}).get(axis, math.nan)
            m_half = half.get("mean_error_mm", {}).get(axis, math.nan)
            predicted = -dt / 2 * v0[k] * 1e3 + 0.0  # + 0.0: no "-0"
            lines.append(
                f"| {case.label} | {axis} | {_f(v0[k])} | {_f(predicted)} | {_f(m_full)} | "
                f"{_f(m_half)} | {_f(_ratio(m_full, m_half), 3)} |"
            )
    lines.append("")
    return lines


DRIFT_ROWS = (
    ("virtual-link", "horizontal", "paper", "horizontal-circle-paper"),
    ("virtual-link", "horizontal", "tuned", "horizontal-circle-tuned"),
    ("jacobian-transpose", "horizontal", "paper", "drift-jacobian-transpose-paper-horizontal"),
    ("jacobian-transpose", "horizontal", "tuned", "drift-jacobian-transpose-tuned-horizontal"),
    (
        "virtual-link-posture",
        "horizontal",
        "tuned",
        "drift-virtual-link-posture-tuned-horizontal",
    ),
    ("virtual-link", "vertical", "tuned", "vertical-circle-tuned"),
    ("jacobian-transpose", "vertical", "tuned", "drift-jacobian-transpose-tuned-vertical"),
    ("virtual-link-posture", "vertical", "tuned", "drift-virtual-link-posture-tuned-vertical"),
)


def _drift_rate(data: dict[str, Any], key: str) -> float:
    found = data["recorded"].get(key, {}).get("drift")
    if not found or found["samples"] < 2:
        return math.nan
    return max(abs(v) for v in found["rate_rad_s"])


def _worst_error(data: dict[str, Any], key: str) -> float:
    record = data["recorded_records"].get(key)
    if not record:
        return math.nan
    values = [v for v in record["max_abs_error_mm"].values() if v is not None]
    return max(values) if values else math.nan


def _drift_section(data: dict[str, Any]) -> list[str]:
    recorded = data["recorded"]
    lines = [
        "## 6. Drift of the redundant joint",
        "",
        "A 3-link arm has one more joint than a planar tip needs, and the tip PI does not see "
        "the extra (self-motion) direction. How: on the circle, the joint angles are sampled "
        "once per period of the reference (2 pi / w), from the first period mark in the metric "
        "window to the end; there the reference is back at its start point, so a change of "
        "the angles while the tip returns (tip spread, small when the tip tracks) is "
        "self-motion. Rate = least-squares slope of each joint angle over the samples; "
        "change = last sample minus first. jacobian-transpose runs the same PI gains as "
        "virtual-link, so only the torque map differs; virtual-link-posture is the paper's law "
        "plus a null-space posture term (a separate controller, `vlctrl.control.baselines`).",
        "",
        "| controller | plane | gains | max |e| [mm] | samples | tip spread [mm] | drift rate "
        "theta1, theta2, theta3 [rad/s] | change [rad] |",
        "|:---|:---|:---|---:|---:|---:|:---|:---|",
    ]
    for controller, plane, gain_set, key in DRIFT_ROWS:
        entry = recorded.get(key, {})
        found = entry.get("drift")
        head = f"| {controller} | {plane} | {gain_set} | {_f(_worst_error(data, key))}"
        if entry.get("error"):
            lines.append(f"{head} | error: {entry['error']} | | | |")
            continue
        if not found or found["samples"] < 2:
            samples = found["samples"] if found else 0
            lines.append(f"{head} | {samples} | - | run too short for two period samples | - |")
            continue
        lines.append(
            f"{head} | {found['samples']} | {_f(found['tip_spread_mm'])} | "
            + ", ".join(_f(v, 2) for v in found["rate_rad_s"])
            + " | "
            + ", ".join(_f(v, 2) for v in found["change_rad"])
            + " |"
        )
    lines.append("")
    vl = _drift_rate(data, "horizontal-circle-tuned")
    jt = _drift_rate(data, "drift-jacobian-transpose-tuned-horizontal")
    vlp = _drift_rate(data, "drift-virtual-link-posture-tuned-horizontal")
    if math.isfinite(vl) and math.isfinite(jt):
        lines.append(
            f"- Horizontal plane, tuned gains: the paper's torque map lets the joints drift at "
            f"up to {_f(vl, 2)} rad/s, the same PI through J^T at up to {_f(jt, 2)} rad/s "
            f"({_f(_ratio(jt, vl), 2)} times the paper's)"
            + (
                "; the virtual-link map's fixed tau3 = 0.5 tau2 (eq. 15) ties the distal joint "
                "to the middle one, which J^T does not, leaving the self-motion to the arm's "
                "inertia coupling and joint damping."
                if jt > vl
                else "."
            )
        )
        if math.isfinite(vlp):
            lines.append(
                f"- With the posture term (virtual-link-posture): up to {_f(vlp, 2)} rad/s."
            )
    vl_v = _drift_rate(data, "vertical-circle-tuned")
    vlp_v = _drift_rate(data, "drift-virtual-link-posture-tuned-vertical")
    if math.isfinite(vl_v) and math.isfinite(vlp_v):
        lines.append(
            f"- Vertical plane, tuned gains: the paper's controller drifts at up to "
            f"{_f(vl_v, 2)} rad/s with a max tip error of "
            f"{_f(_worst_error(data, 'vertical-circle-tuned'))} mm, the posture term holds it "
            f"to {_f(vlp_v, 2)} rad/s and "
            f"{_f(_worst_error(data, 'drift-virtual-link-posture-tuned-vertical'))} mm. "
            "Part of gravity's torque cannot be produced by any tip effort through the "
            "paper's map (section 7) and so acts on the self-motion, which nothing in the "
            "paper's controller holds."
        )
    lines.append("")
    return lines


def _gravity_section(data: dict[str, Any], reproduction: list[dict[str, Any]]) -> list[str]:
    gravity = data["analysis"]["gravity"]
    recorded = data["recorded"]
    paper_load = gravity["paper"]
    lines = [
        "## 7. Gravity in the vertical plane",
        "",
        "Table III gives g = 9.81 m/s^2 but the paper does not say in which plane the arm "
        "moves. How: MuJoCo's gravity torques (`qfrc_bias` at rest) at q0 in the vertical "
        "plane; the tip effort F whose map T F best matches them (least squares) and what "
        "is left over; the integral state |F| / Ki the PI must build to hold F (its integral "
        "is a velocity-error integral, i.e. a position error, in m); and the measured "
        "vertical runs against the horizontal ones (mean error = the sag).",
        "",
        "- Gravity torques at q0: "
        + ", ".join(f"{_f(v)}" for v in paper_load["torques_nm"])
        + f" N m; matching tip effort F = ({_f(paper_load['tip_force_n'][0])}, "
        f"{_f(paper_load['tip_force_n'][1])}) N; left over (acting on the self-motion): "
        f"{_f(paper_load['unmatched_nm'])} N m.",
        f"- Integral needed to hold F: {_f(paper_load['integral_m'])} m with Table III's Ki, "
        f"{_f(gravity['tuned']['integral_m'])} m with the tuned Ki.",
        "",
        "| case | gains | horizontal max x / y [mm] | vertical max x / y [mm] | vertical mean "
        "x / y [mm] | vertical peak torque [N m] |",
        "|:---|:---|---:|---:|---:|---:|",
    ]
    by_key = {(r["case"], r["plane"], r["gain_set"]): r for r in reproduction}
    for case in CASES:
        for gain_set in GAIN_SETS:
            h = by_key[(case.name, "horizontal", gain_set)]
            v = by_key[(case.name, "vertical", gain_set)]
            mean = recorded.get(f"vertical-{case.name}-{gain_set}", {}).get("mean_error_mm", {})
            peak = max((p for p in v["peak_torque_nm"] or [] if p is not None), default=None)
            lines.append(
                f"| {case.label} | {gain_set} | {_f(h['max_abs_error_mm']['x'])} / "
                f"{_f(h['max_abs_error_mm']['y'])} | {_f(v['max_abs_error_mm']['x'])} / "
                f"{_f(v['max_abs_error_mm']['y'])} | {_f(mean.get('x'))} / {_f(mean.get('y'))} "
                f"| {_f(peak)} |"
            )
    lines.append("")
    lost = False
    for gain_set in GAIN_SETS:
        worst = {
            plane: max(
                (
                    v
                    for r in reproduction
                    if r["plane"] == plane and r["gain_set"] == gain_set
                    for v in r["max_abs_error_mm"].values()
                    if v is not None
                ),
                default=math.nan,
            )
            for plane in PLANES
        }
        lines.append(
            f"- {'Table III' if gain_set == 'paper' else 'Tuned'} gains: the largest max |e| "
            f"of the three cases is {_f(worst['vertical'])} mm in the vertical plane against "
            f"{_f(worst['horizontal'])} mm in the horizontal."
        )
        lost = lost or (gain_set == "tuned" and worst["vertical"] > 10 * worst["horizontal"])
    if lost:
        lines.append(
            "- Why the tuned gains lose the tip in the vertical plane while holding it in the "
            "horizontal one, and what stops it: section 6."
        )
    lines.append("")
    return lines


def _errata_section(data: dict[str, Any]) -> list[str]:
    e = data["analysis"]["errata"]
    reach_m = e["reach_m"]
    start = e["eq21_start_m"]
    terms = e["eq21_term_amplitudes"]
    v17, v6 = e["eq17_tip_velocity_m_s"], e["eq6_tip_velocity_m_s"]
    cg_mj, cg_pr = e["eq5a_cg1_velocity_mujoco_m"], e["eq5a_cg1_velocity_printed_m"]
    return [
        "## 8. The paper's errata",
        "",
        "Each checked against the paper's text; the numbers are computed by this run "
        "(`vlctrl.studies.reproduce.analysis.errata_checks`) from the paper's "
        "own equations and Table III.",
        "",
        f"1. **Eq. 21 (Case II) is out of reach.** Its X starts at 1 + 0.4 pi f0 m: at the f0 "
        f"vlctrl uses ({_f(e['eq21_f0_hz'])} Hz, which the paper does not give) the printed "
        f"path starts at ({_f(start[0])}, {_f(start[1])}) m and never comes closer than "
        f"{_f(e['eq21_min_distance_m'])} m to the base; the arm reaches {_f(reach_m)} m. vlctrl "
        "scales the figure-eight to a 0.01 m amplitude like the circle "
        "(`vlctrl.references.trajectories.eight`).",
        "2. **Eq. 21 adds metres, metres per second and metres per second squared.** It is "
        "x_b + dx_b/dt + d^2x_b/dt^2 for x_b = 0.1 sin(4 pi f0 t) (Y likewise): at the f0 "
        f"above the three terms' amplitudes are {_f(terms['x_b [m]'])} m, "
        f"{_f(terms['dx_b/dt [m/s]'])} m/s and {_f(terms['d2x_b/dt2 [m/s^2]'])} m/s^2. Eq. 22 "
        "is its exact time derivative (largest relative difference from a numerical "
        f"derivative of eq. 21: {_f(e['eq22_relative_mismatch'], 2)}), so the slip is in "
        "building eq. 21, not in differentiating it. vlctrl's default is the clean "
        'figure-eight x_b, y_b (`form = "base"`; `"printed"` runs eq. 21 as printed, '
        "scaled).",
        "3. **f0 is not given** (Case II), **nor are a and b** (Case III: only a/b = 0.5). "
        "vlctrl picks f0 so that x runs at the circle's 10 rad/s, and a = 5, b = 10 rad/s.",
        f"4. **Eq. 23 with Table III's A = B = 1 is out of reach:** the knot spans up to "
        f"{_f(e['eq23_max_distance_m'])} m from its centre (and passes through it) for an arm "
        f"of {_f(reach_m)} m reach, and A is also Table III's circle amplitude (0.01 m). vlctrl "
        "uses 0.01 m for both.",
        f"5. **Eq. 24a drops delta:** it gives dX/dt = A a cos(a t), so at t = 0 "
        f"{_f(e['eq24a_velocity_at_0_m_s'])} m/s, where the derivative of eq. 23a, "
        f"A a cos(a t + delta), gives {_f(e['eq23a_velocity_at_0_m_s'], 2)} m/s; integrated, "
        f"eq. 24a's velocity leaves eq. 23a's path by up to {_f(e['eq24a_path_deviation_mm'])} "
        "mm (A = 0.01 m). vlctrl differentiates eq. 23.",
        f"6. **Eq. 17 drops dL_v/dt:** it differentiates eq. 16 as if L_v were constant, but "
        f"eq. 14 makes L_v depend on theta3. At q0, for theta3' = 1 rad/s alone, eq. 17 gives "
        f"a tip velocity ({_f(v17[0])}, {_f(v17[1])}) m/s; the real arm's (eq. 6) is "
        f"({_f(v6[0])}, {_f(v6[1])}) m/s. The controller's moduli (eq. 18) inherit this: the "
        "paper's map is a kinematic approximation, which `virtual-link` implements as printed.",
        f"7. **Eq. 5a's y component has the wrong sign:** the centre of gravity of link 1 moves "
        f"at ({_f(cg_mj[0])}, {_f(cg_mj[1])}) m per rad/s of theta1 at q0 (MuJoCo's body "
        f"Jacobian at the CG); eq. 5a as printed gives ({_f(cg_pr[0])}, {_f(cg_pr[1])}). Table "
        "II's mu12 = 0.5 L1 cos(theta1) has the right sign, so the slip is in eq. 5a only. "
        "Eqs. 5a-5c are also labelled as expressed in frames {1}, {2}, {3} but their "
        "components are in the base frame {0}.",
        "8. **Missing subscripts in eqs. 5b, 5c and 6:** the y components read L1 c1 theta' "
        "where theta1' is meant.",
        '9. **Step II names L4 where eq. 10 uses L3:** "the fictitious link L_v1 and real link '
        'L4 are replaced" (L4 was already folded into L_v1 in Step I; eq. 10 folds L3).',
        '10. **Step III names L_v2 for L_v3:** "replaced with an imaginary link L_v2" and '
        '"zeta6 is the angle between L2 and L_v2" both mean the new link L_v3 (eq. 12; Step '
        "IV's joint angle zeta6 + theta2).",
        "11. **Eq. 15 reads zeta1 + zeta1 + (pi - theta3) = pi** for zeta1 + zeta2 + (pi - "
        "theta3) = pi, and its zeta1 = zeta2 = theta3/2 holds only for L2 = L3 (which the paper "
        "says; vlctrl's general fold uses the triangle's angle, `vlctrl.controller.fold_links`).",
        '12. **Units:** Table III prints the joint inertia in "Kg/m^2" (kg m^2 is meant) and '
        "gives Kp and Ki without units (for the PI of Fig. 8 on tip-velocity error they are "
        "N s/m and N/m); the stated errors do not say max or RMS, nor over which interval.",
        "13. **The plane of motion is not stated**, though g is listed; section 7 measures both.",
        "",
    ]


def _consistency_section(
    data: dict[str, Any], reproduction: list[dict[str, Any]], sweep: list[dict[str, Any]]
) -> list[str]:
    worst = 0.0
    compared = 0
    by_key = {(r["case"], r["plane"], r["gain_set"]): r for r in reproduction}
    for case in CASES:
        for plane in PLANES:
            for gain_set in GAIN_SETS:
                record = data["recorded_records"].get(f"{plane}-{case.name}-{gain_set}")
                table = by_key[(case.name, plane, gain_set)]
                if not record or table["status"] != "completed":
                    continue
                for metric in ("max_abs_error_mm", "rms_error_mm"):
                    for axis in ("x", "y"):
                        a, b = record[metric][axis], table[metric][axis]
                        if a is None or b is None:
                            continue
                        worst = max(worst, abs(a - b) / max(abs(b), 1e-300))
                        compared += 1
    sweep_paper = [r for r in sweep if r["kp"] == paper.KP and r["ki"] == paper.KI]
    sweep_worst = 0.0
    for r in sweep_paper:
        table = by_key[(r["case"], "horizontal", "paper")]
        for axis in ("x", "y"):
            a, b = r["max_abs_error_mm"][axis], table["max_abs_error_mm"][axis]
            if a is not None and b is not None:
                sweep_worst = max(sweep_worst, abs(a - b) / max(abs(b), 1e-300))
    lines = [
        "## 9. Consistency checks",
        "",
        f"- The recorded runs (figures, sag) repeat the table's runs: largest relative "
        f"difference of {compared} metrics: {_f(worst, 2)}.",
    ]
    if sweep_paper:
        lines.append(
            f"- The sweep's Table III point repeats the table's horizontal runs: largest "
            f"relative difference of the max errors: {_f(sweep_worst, 2)}."
        )
    lines.append("")
    return lines


def render_report(
    reproduction: list[dict[str, Any]],
    sweep: list[dict[str, Any]],
    data: dict[str, Any],
    out: Path,
) -> str:
    """report.md from the measurements: every number is one of them, or the paper's own."""
    v = data["versions"]
    first = reproduction[0]
    window = first["window_s"] or [math.nan, math.nan]
    params = {
        r["case"]: r["trajectory_parameters"] for r in reproduction if r["plane"] == "horizontal"
    }
    tuned = next(r["gains"] for r in reproduction if r["gain_set"] == "tuned")
    lines = [
        "# Reproduction of Sutar et al. (2013), Section V",
        "",
        f"Written by `{data['command']}`: vlctrl {v['vlctrl']}, MuJoCo {v['mujoco']}, numpy "
        f"{v['numpy']}, on {data['cpu_count']} cores (workers: {data['settings']['workers']}; "
        "the machine may have been shared). Every number in this report was measured by that "
        "run, except the paper's own (Table III and the errors of Section V, quoted from "
        "`vlctrl/paper.py`). The same numbers are in `reproduction.json` (the table), "
        "`sweep.json` (section 4) and `analysis.json` (everything else).",
        "",
        "## How the numbers were obtained",
        "",
        "- The cases are `scenarios/case1_circle.toml`, `case2_eight.toml` and "
        "`case3_knot.toml`: the Table III arm (3 links of 44 mm and 10 g, joint inertia 0.001 "
        "kg m^2 as armature, joint resistance 0.001 N m s/rad), every joint at 0.69813 rad at "
        "the start, the paper's virtual-link controller (`vlctrl.controller`), "
        f"{first['duration_s']:g} s runs with MuJoCo's RK4 at dt = {first['dt_s']:g} s "
        "(control step = physics step; the controller is digital, its torque held over each "
        "step). Each is run in the horizontal plane (gravity along the joint axes) and in the "
        "vertical plane (gravity 9.81 m/s^2 in the plane), with Table III's gains and with the "
        f"tuned gains (Kp = {tuned['kp']:g} N s/m, Ki = {tuned['ki']:g} N/m, "
        "`vlctrl.scenario.gains.TUNED_GAINS`, found by `vlctrl tune`: the grid sweep of "
        "`vlctrl.studies.tuning` on the Case I circle with a 1 N m peak-torque budget).",
        "- References start at the arm's initial tip (so the error starts at 0) with the "
        "parameters: "
        + "; ".join(
            f"{case}: " + ", ".join(f"{k} = {_fmt_param(val)}" for k, val in (p or {}).items())
            for case, p in params.items()
        )
        + " (SI units; `vlctrl.references.trajectories` documents the mapping "
        "from eqs. 19-24 and the "
        "errata of section 8).",
        f"- Error = reference minus actual tip position, per axis, over the window "
        f'[{window[0]:g}, {window[1]:g}] s (the paper\'s "after some initial disturbances"): '
        "max |e| and RMS, in mm. Peak torque: largest |tau| of any joint over the whole run.",
        f"- Runs: the table and the sweep through `vlctrl.studies.sweep.run_many` (executor "
        f"`{data['settings']['executor']}`), {data['wall_time_s']['table_and_sweep']:.0f} s; "
        "the recorded runs (figures, means, drift) in a process pool and the analysis "
        f"alongside, {data['wall_time_s']['recorded_and_analysis']:.0f} s.",
        "",
    ]
    lines += _table_section(reproduction)
    lines += _figures_section(data, out)
    lines += _loop_section(data, reproduction)
    lines += _sweep_section(sweep, data, reproduction)
    lines += _floor_section(data)
    lines += _drift_section(data)
    lines += _gravity_section(data, reproduction)
    lines += _errata_section(data)
    lines += _consistency_section(data, reproduction, sweep)
    return "\n".join(lines)


def _fmt_param(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return "(" + ", ".join(_fmt_param(v) for v in value) + ")"
    return str(value)


def prepare_products(out: Path) -> None:
    """Remove an earlier run's figures (this command's own files only) before a forced rerun.

    Each case's folder loses the figure files `write_run_figures` writes, by name,
    and is removed only if that leaves it empty; anything else in them stays.
    """
    from vlctrl.results.figures import PRODUCTS as FIGURE_FILES
    from vlctrl.results.outputs import remove_products

    figures = out / FIGURES_DIR
    if not figures.is_dir():
        return
    for case in CASES:
        for gain_set in GAIN_SETS:
            folder = figures / f"{case.name}-{gain_set}"
            if folder.is_dir() and not folder.is_symlink():
                remove_products(folder, FIGURE_FILES)
                with contextlib.suppress(OSError):
                    folder.rmdir()  # only if empty
    with contextlib.suppress(OSError):
        figures.rmdir()
