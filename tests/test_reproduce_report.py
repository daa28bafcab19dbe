"""report.md rendered from hand-built typed results: no run, no simulation."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import jinja2
import pytest

from vlctrl.scenario import paper
from vlctrl.scenario.specs import Gains
from vlctrl.studies.reproduce import report as report_module
from vlctrl.studies.reproduce.analysis import ErrataChecks
from vlctrl.studies.reproduce.analysis_results import (
    AnalysisResult,
    AxisResponse,
    GravitySummary,
    LoopSummary,
    ModalMargins,
    ModeSummary,
    PredictedError,
    StepInfo,
)
from vlctrl.studies.reproduce.cases import (
    CASES,
    GAIN_SETS,
    PAPER_LEVEL,
    PI_MODES,
    PLANES,
    CaseKey,
    DecompositionKey,
    ReproduceSettings,
    SweepKey,
)
from vlctrl.studies.reproduce.decomposition import Decomposition, ErrorStats, VariantRun
from vlctrl.studies.reproduce.plan import RecordedKey
from vlctrl.studies.reproduce.report import DRIFT_ROWS, render_report
from vlctrl.studies.reproduce.reproduction import Reproduction, WallTime
from vlctrl.studies.reproduce.results import (
    XY,
    CaseResult,
    DriftSummary,
    RecordedRun,
    Sweep,
    SweepCell,
    select_paper_level_gains,
)

TUNED = Gains(kp=300.0, ki=3e5, name="tuned")
OUT = Path("/tmp/hand-built")


def _case_result(key: CaseKey) -> CaseResult:
    case = next(c for c in CASES if c.name == key.case)
    # Table III misses by millimetres, the tuned gains by micrometres; vertical sags 10 times more.
    scale = (1.0 if key.gain_set == "paper" else 1e-3) * (10.0 if key.plane == "vertical" else 1.0)
    return CaseResult(
        key=key,
        case=case,
        gains=Gains() if key.gain_set == "paper" else TUNED,
        max_abs_error_mm=XY(16.6 * scale, 12.4 * scale),
        rms_error_mm=XY(7.83 * scale, 6.83 * scale),
        peak_torque_nm=(0.0046 / scale, 0.0026, None),
        status="completed",
        reason="",
        window_s=(1.0, 5.0),
        duration_s=5.0,
        dt_s=1e-4,
        trajectory_parameters={"amplitude": 0.01, "offset": [0.009347, 0.1097], "form": "base"},
    )


def _sweep() -> Sweep:
    cells = []
    for pi in PI_MODES:
        for case in CASES:
            for kp in (paper.KP, 300.0):
                for ki in (paper.KI, 3e5):
                    # only the continuous PI's tuned point meets the stated errors
                    good = kp == 300.0 and ki == 3e5
                    meets = good and pi == "continuous"
                    cells.append(
                        SweepCell(
                            key=SweepKey(case.name, kp, ki, pi),
                            status="diverged" if (kp, ki) == (300.0, paper.KI) else "completed",
                            max_abs_error_mm=XY(0.0004, 0.0007)
                            if meets
                            else (XY(0.0004, 0.005) if good else XY(16.6, 12.4)),
                            rms_error_mm=XY(0.0002, 0.0003) if good else XY(7.8, 6.8),
                            peak_torque_nm=0.891 if good else 0.0046,
                            meets_stated_max=meets,
                            meets_stated_rms=good,
                        )
                    )
    return Sweep(tuple(cells))


def _decompositions() -> tuple[Decomposition, ...]:
    def stats(x: float, y: float) -> ErrorStats:
        return ErrorStats(XY(abs(x), abs(y)), XY(x, y), XY(abs(x), abs(y)))

    found = []
    for gain_set, gains in (("tuned", TUNED), (PAPER_LEVEL, Gains(300.0, 3e5, PAPER_LEVEL))):
        for case in CASES:
            # a start-up offset of -5 um along y, 2.5 um at dt/2, on a 7 um bandwidth error
            runs = {
                "tustin": VariantRun("completed", 1e-4, stats(0.0, -0.012), 0.9, 1.0),
                "tustin-cancelled": VariantRun("completed", 1e-4, stats(0.0, -0.007), 0.9, 1.0),
                "continuous": VariantRun("completed", 1e-4, stats(0.0, -0.007), 0.9, 1.0),
                "tustin-half-dt": VariantRun("completed", 5e-5, stats(0.0, -0.0095), 0.9, 2.0),
                "continuous-half-dt": VariantRun("completed", 5e-5, stats(0.0, -0.007), 0.9, 2.0),
            }
            components = {
                "bandwidth": stats(0.0, -0.007),
                "hold": stats(0.0, -3e-6),
                "start_up": stats(0.0, -0.005),
                "total": stats(0.0, -0.012),
            }
            found.append(
                Decomposition(
                    key=DecompositionKey(case.name, gain_set),
                    gains=gains,
                    dt_s=1e-4,
                    window_s=(1.0, 5.0),
                    reference_velocity_m_s=(0.0, 0.1),
                    runs=runs,
                    components=components,
                    wall_time_s=7.0,
                )
            )
    return tuple(found)


def _recorded() -> tuple[RecordedRun, ...]:
    drift = DriftSummary(8, (9e-4, -2e-4, 1e-4), (3e-3, -1e-3, 5e-4), 0.002, 1.26, 5.03)
    runs = []
    keys = [
        RecordedKey(CaseKey(c.name, p, g, "tustin"))
        for c in CASES
        for p in PLANES
        for g in GAIN_SETS
    ]
    keys += [key for key in DRIFT_ROWS if key not in keys]
    for key in keys:
        half = 1.0
        runs.append(
            RecordedRun(
                name=f"{key.case.plane}-{key.case.case}-{key.case.gain_set}-{key.controller}",
                key=key,
                record={"scenario": "hand-built"},
                max_abs_error_mm=XY(16.6, 12.4)
                if key.case.gain_set == "paper"
                else XY(4e-4, 0.012),
                rms_error_mm=XY(7.83, 6.83),
                dt_s=1e-4 * half,
                mean_error_mm=XY(0.0, -0.005 * half),
                drift=drift if key.case.case == "circle" else None,
                figures=(
                    str(OUT / "figures" / f"{key.case.case}-{key.case.gain_set}" / "error.png"),
                )
                if key.case.plane == "horizontal"
                else None,
                wall_time_s=1.0,
            )
        )
    return tuple(runs)


def _loop(kp: float, ki: float) -> LoopSummary:
    margins = ModalMargins(math.inf, 95.5, math.nan, 8.58, 8.58, 95.5, math.inf)
    step = StepInfo(0.442, math.nan, 0.9, 1.0, 0.0, 0.0, 0.91, 0.73, 1.0)
    return LoopSummary(
        kp=kp,
        ki=ki,
        modes=(
            ModeSummary(17.25, (1.0, 0.0056), margins, 7.677, 7.680),
            ModeSummary(0.7224, (0.0297, 0.9996), margins, 0.005833, 0.005833),
        ),
        axes={
            "x": AxisResponse(7.680, 7.683, step),
            "y": AxisResponse(0.005833, 0.005833, step),
        },
        poles_continuous=(complex(-9.46, 0.0), complex(-0.0054, 0.0), complex(-1.34, 0.5)),
        poles_discrete_s=(complex(-9.47, 0.0),),
        jacobian_singular_values_m=(0.142, 0.0326),
    )


def _analysis() -> AnalysisResult:
    errata = ErrataChecks(
        *(0.132, (0.0193, 0.1097), 0.7958, (2.0, -2.4), 0.496, 0.1, 1.0, 10.0, 1.3e-7),
        *(1.25, 0.0, 0.05, 0.0, 24.1, (-0.0407, -0.00718), (-0.0381, -0.022), 0.0827),
        *((-0.0141, 0.0169), (-0.0141, -0.0169)),
    )
    predicted = tuple(
        PredictedError(CaseKey(c.name, "horizontal", g, pi), XY(7.11, 9.94), XY(5.02, 6.85))
        for g in GAIN_SETS
        for pi in PI_MODES
        for c in CASES
    )
    gravity = GravitySummary((0.00831, 4.52e-5, -0.00108), (-0.0354, 0.229), 0.000985, 23.1)
    return AnalysisResult(
        position_coupling_per_s=0.0,
        mass_matrix_inverse_diagonal=(1000.0, 1000.0, 1000.0),
        loops={"paper": _loop(paper.KP, paper.KI), "tuned": _loop(TUNED.kp, TUNED.ki)},
        predicted=predicted,
        gravity={"paper": gravity, "tuned": replace(gravity, integral_m=7.7e-7)},
        reference_velocity_at_0_m_s={"circle": (0.0, 0.1), "eight": (0.1, 0.0), "knot": (0.0, 0.1)},
        errata=errata,
    )


def _reproduction() -> Reproduction:
    keys = [
        CaseKey(c.name, p, g, pi)
        for pi in PI_MODES
        for c in CASES
        for p in PLANES
        for g in GAIN_SETS
    ]
    sweep = _sweep()
    return Reproduction(
        settings=ReproduceSettings(workers=2),
        cases=tuple(_case_result(key) for key in keys),
        sweep=sweep,
        paper_level=select_paper_level_gains(sweep),
        recorded=_recorded(),
        decompositions=_decompositions(),
        analysis=_analysis(),
        wall_time=WallTime(40.4, 25.2, 66.0),
        versions={"vlctrl": "0.1.0", "mujoco": "9.9", "numpy": "9.9"},
        cpu_count=2,
        command="vlctrl reproduce --out /tmp/hand-built",
    )


def test_report_renders_the_hand_built_numbers() -> None:
    text = render_report(_reproduction(), OUT)
    lines = text.splitlines()
    assert lines[0] == "# Reproduction of Sutar et al. (2013), Section V"
    # the paper's method and the digital controller are kept apart, the first first
    continuous = text.index("### What the paper's method gives: Fig. 8 in continuous time")
    digital = text.index("### What a 10 kHz digital controller gives: the Tustin PI")
    assert continuous < digital < text.index("## 2. Figures")
    assert "| Case I (circle) | x | 0.0033 | 16.6 | 7.83 | 5e+03 | 0.0166 | 0.00783 | 5 |" in lines
    assert (
        "- Horizontal plane, the tuned gains: vlctrl's max |e| is 3.5 to 22 times the paper's "
        "stated error." in lines
    )
    assert "![circle, tuned gains: error](figures/circle-tuned/error.png)" in lines
    assert "| paper | x | 7.68 / 7.68 | 0.442 | - | 0 |" in lines  # NaN settling time is "-"
    assert "| 0.5 | 17 / 0.0046 | 17 / 0.0046 |" in lines
    assert "| 300 | div | 0.0007 / 0.89 **max** |" in lines  # continuous
    assert "| 300 | div | 0.005 / 0.89 *rms* |" in lines  # digital
    assert any(line.startswith("1 of 4 grid points reach the stated error") for line in lines)
    # the frontier and the paper-level gains
    assert (
        "| 300 | 300000 | 0.891 | 0.0004 / 0.0007 | 0.0004 / 0.0007 | 0.0004 / 0.0007 "
        "| eight x: 0.541 | Ki 0.01: not completed |" in lines
    )
    assert "**Kp = 300 N s/m, Ki = 300000 N/m, peak joint torque 0.891 N m**" in text
    assert "The digital PI (Tustin, 10 kHz): 0 of 4 pairs of the grid meet" in text
    # the decomposition and the offset's halving
    assert (
        "| Case II | y | 0.0023 | 0.012 | 0.007 (0.58) | 3e-06 (0.00025) | 0.005 (0.42) "
        "| -0.005 | -0.005 |" in lines
    )
    assert "| Case II | y | 0.1 | -0.005 | -0.012 | -0.007 | -0.005 | -0.0025 | 2 |" in lines
    assert "- Gravity torques at q0: 0.00831, 4.52e-05, -0.00108 N m; matching tip effort F = " in (
        text
    )
    assert "largest relative difference of 48 metrics: 1e+03." in text
    assert "largest relative difference of 24 max errors: 9." in text
    assert text.endswith(
        "so no batch needed rerunning (`vlctrl.studies.reproduce.run."
        "rerun_beside_stopped_continuous`).\n"
    )
    assert "\n\n\n" not in text


def test_report_is_strict_about_the_fields_it_names(tmp_path: Path) -> None:
    base = _reproduction()
    failed = RecordedRun.failed("x", DRIFT_ROWS[3], "diverged at t = 0.1 s")
    variants = [
        base,
        replace(
            base,
            settings=ReproduceSettings(figures=False, sweep=False),
            sweep=Sweep(),
            paper_level=select_paper_level_gains(Sweep()),
            decompositions=(),
            continuous_reruns=3,
        ),
        replace(
            base,
            cases=tuple(replace(c, status="diverged") for c in base.cases),
            recorded=tuple(
                failed if run.key == DRIFT_ROWS[3] else replace(run, figure_error="boom")
                for run in base.recorded
            ),
            decompositions=tuple(
                replace(d, components={}, error="diverged") for d in base.decompositions
            ),
        ),
    ]
    for reproduction in variants:  # every branch of the template renders under StrictUndefined
        assert "Section V" in render_report(reproduction, OUT)
    # ... and a name the results do not have is an error, not an empty cell
    template = (report_module.TEMPLATES_DIR / report_module.TEMPLATE).read_text()
    broken = template.replace("checks.largest_difference", "checks.largest_diff")
    assert broken != template
    (tmp_path / report_module.TEMPLATE).write_text(broken)
    env = report_module.make_environment(jinja2.FileSystemLoader(tmp_path))
    with pytest.raises(jinja2.UndefinedError, match="largest_diff"):
        env.get_template(report_module.TEMPLATE).render(**report_module.template_context(base, OUT))


def test_json_products_come_from_the_typed_results() -> None:
    reproduction = _reproduction()
    record = reproduction.cases[0].to_json()
    assert list(record)[:6] == ["case", "paper_case", "scenario_file", "plane", "gain_set", "pi"]
    assert record["paper_stated_error_mm"] == paper.STATED_ERRORS_MM["circle"]
    cell = reproduction.sweep.to_json()[0]
    assert list(cell)[:4] == ["case", "kp", "ki", "pi"]
    table = reproduction.reproduction_json()
    assert list(table) == ["records", "paper_level_gains"]
    assert {(r["pi"], r["plane"], r["gain_set"]) for r in table["records"]} == {
        (pi, plane, g) for pi in PI_MODES for plane in PLANES for g in GAIN_SETS
    }
    assert table["paper_level_gains"] == {
        "pi": "continuous",
        "kp": 300.0,
        "ki": 3e5,
        "peak_torque_nm": 0.891,
        "max_abs_error_mm": {c.name: {"x": 0.0004, "y": 0.0007} for c in CASES},
    }
    splits = reproduction.analysis_json()["decompositions"]
    assert list(splits["circle-tuned"])[:2] == ["case", "gain_set"]
    loops = reproduction.analysis_json()["analysis"]["loops"]["paper"]
    assert list(loops["bandwidth_rad_s"])[:2] == ["mode1_discrete", "mode1_continuous"]
    assert list(loops["step"]["x"])[:2] == ["RiseTime", "SettlingTime"]
    json.dumps([case.to_json() for case in reproduction.cases], allow_nan=False)
