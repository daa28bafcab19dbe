"""vlctrl reproduce with both PIs: keys, the paper-level gains and the error decomposition.

The selection and the decomposition's arithmetic are checked on hand-built
values (no simulation); the decomposition's physics and the paper-level pair
on short and on full-length runs.
"""

from __future__ import annotations

import json
import math
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest
from helpers import short_scenario

from vlctrl.cli import main
from vlctrl.scenario import paper
from vlctrl.scenario.specs import Gains
from vlctrl.studies.reproduce import CASES, GAIN_SETS, PLANES, ReproduceSettings, plan
from vlctrl.studies.reproduce.cases import PI_MODES, CaseKey, SweepKey, scenarios_dir
from vlctrl.studies.reproduce.decomposition import Decomposition, decompose
from vlctrl.studies.reproduce.plan import decomposition_jobs
from vlctrl.studies.reproduce.results import (
    XY,
    Sweep,
    SweepCell,
    select_paper_level_gains,
)
from vlctrl.studies.reproduce.run import rerun_beside_stopped_continuous, run_decomposition
from vlctrl.studies.sweep import SweepResult, run_many

# ---------------------------------------------------------------------------
# Keys and plan


def test_the_keys_carry_the_pi() -> None:
    assert [f.name for f in fields(CaseKey)] == ["case", "plane", "gain_set", "pi"]
    assert [f.name for f in fields(SweepKey)] == ["case", "kp", "ki", "pi"]
    assert list(CaseKey("circle", "horizontal", "tuned", "continuous").to_json()) == [
        "case",
        "plane",
        "gain_set",
        "pi",
    ]
    assert CaseKey("circle", "horizontal", "tuned", "continuous") != CaseKey(
        "circle", "horizontal", "tuned", "tustin"
    )


def test_the_plan_runs_every_case_plane_and_gain_set_with_both_pis() -> None:
    settings = ReproduceSettings(duration=1.0, window=(0.5, None), sweep_kp=(1.0, 2.0))
    planned = plan(settings)
    keys = {run.key for run in planned.cases}
    assert keys == {
        CaseKey(c.name, p, g, pi)
        for c in CASES
        for p in PLANES
        for g in GAIN_SETS
        for pi in PI_MODES
    }
    for run in planned.cases + planned.sweep:
        assert run.scenario.controller.pi == run.key.pi
    assert {run.key for run in planned.sweep} == {
        SweepKey(c.name, kp, ki, pi)
        for c in CASES
        for kp in (1.0, 2.0)
        for ki in settings.sweep_ki
        for pi in PI_MODES
    }
    # the decompositions: three runs at dt, both PIs at dt/2, one job per case
    (job, *_) = planned.decompositions
    assert [name for name, _ in job.runs] == [
        "continuous",
        "tustin",
        "tustin-cancelled",
        "continuous-half-dt",
        "tustin-half-dt",
    ]
    assert job.scenario("tustin-half-dt").sim.dt == job.scenario("tustin").sim.dt / 2
    assert job.scenario("continuous").controller.pi == "continuous"


# ---------------------------------------------------------------------------
# The paper-level gains, from a hand-built sweep


def _cell(case: str, kp: float, ki: float, pi: str, scale: float, peak: float) -> SweepCell:
    """A completed point whose max |e| is ``scale`` times the stated error on both axes."""
    stated = paper.STATED_ERRORS_MM[case]
    error = XY(stated["x"] * scale, stated["y"] * scale)
    return SweepCell(SweepKey(case, kp, ki, pi), "completed", error, error, peak, scale <= 1, True)


def _hand_built_sweep() -> Sweep:
    # (kp, ki) -> per case (error / stated, peak torque), continuous PI
    table = {
        (100.0, 1e6): {"circle": (0.6, 1.8), "eight": (0.2, 2.1), "knot": (0.9, 1.8)},  # 2.1
        (300.0, 1e6): {"circle": (0.6, 1.7), "eight": (0.2, 3.3), "knot": (0.9, 1.7)},  # 3.3
        (30.0, 1e6): {"circle": (0.6, 1.9), "eight": (0.2, 2.4), "knot": (0.99, 1.9)},  # 2.4
        # cheapest, but the knot misses: not paper-level
        (150.0, 6e5): {"circle": (0.9, 1.4), "eight": (0.3, 1.5), "knot": (1.5, 1.4)},
        # the lowest torque on two cases, the highest on the third: its peak is 9
        (1000.0, 3e5): {"circle": (0.5, 0.5), "eight": (0.5, 9.0), "knot": (0.5, 0.5)},
    }
    cells = [
        _cell(case, kp, ki, "continuous", scale, peak)
        for (kp, ki), cases in table.items()
        for case, (scale, peak) in cases.items()
    ]
    # a diverged run meets nothing, however cheap its other cases
    cells += [_cell(c, 10.0, 1e6, "continuous", 0.5, 0.1) for c in ("circle", "eight")]
    cells.append(
        replace(
            _cell("knot", 10.0, 1e6, "continuous", 0.5, 0.1),
            status="diverged",
            meets_stated_max=False,
        )
    )
    # the digital PI's runs are not the paper's method, however cheap
    cells += [_cell(c.name, 100.0, 1e6, "tustin", 0.1, 0.01) for c in CASES]
    return Sweep(tuple(cells))


def test_paper_level_gains_are_the_cheapest_pair_meeting_all_three_cases() -> None:
    found = select_paper_level_gains(_hand_built_sweep())
    assert (found.pi, found.kp, found.ki) == ("continuous", 100.0, 1e6)
    assert found.peak_torque_nm == 2.1  # the largest over the three cases
    knot = paper.STATED_ERRORS_MM["knot"]
    assert found.max_abs_error_mm["knot"] == XY(knot["x"] * 0.9, knot["y"] * 0.9)
    record = found.to_json()
    assert list(record) == ["pi", "kp", "ki", "peak_torque_nm", "max_abs_error_mm"]
    assert set(record["max_abs_error_mm"]) == {"circle", "eight", "knot"}
    json.dumps(record, allow_nan=False)
    # the frontier: per Kp, the smallest Ki meeting all three
    frontier = {p.kp: p.pair for p in _hand_built_sweep().frontier("continuous")}
    assert frontier[150.0] is None and frontier[10.0] is None
    assert frontier[100.0] is not None and frontier[100.0].ki == 1e6
    assert frontier[1000.0] is not None and frontier[1000.0].ki == 3e5
    assert frontier[30.0] is not None and frontier[30.0].binding in {("knot", "x"), ("knot", "y")}


def test_paper_level_gains_say_why_when_no_pair_meets_them() -> None:
    sweep = _hand_built_sweep()
    missing = Sweep(
        tuple(
            replace(c, meets_stated_max=False) if c.key.case == "eight" else c for c in sweep.cells
        )
    )
    found = select_paper_level_gains(missing)
    assert found.kp is None and found.ki is None and not found.found
    assert "all three horizontal cases" in (found.reason or "")
    assert found.to_json() == {"pi": "continuous", "kp": None, "ki": None, "reason": found.reason}
    assert select_paper_level_gains(Sweep()).reason == "the sweep was not run with pi = continuous"
    # the digital PI's pair would be picked from the digital PI's runs
    assert select_paper_level_gains(sweep, "tustin").kp == 100.0


def test_ties_go_to_the_lower_kp_then_the_lower_ki() -> None:
    cells = tuple(
        _cell(c.name, kp, ki, "continuous", 0.5, 2.0)
        for c in CASES
        for kp, ki in ((300.0, 1e6), (100.0, 3e6), (100.0, 1e6))
    )
    found = select_paper_level_gains(Sweep(cells))
    assert (found.kp, found.ki) == (100.0, 1e6)


# ---------------------------------------------------------------------------
# The decomposition

COMPONENTS = ("bandwidth", "hold", "start_up")


def _value(xy: XY, axis: str) -> float:
    value = xy[axis]
    assert value is not None
    return value


def test_the_components_add_up_to_the_digital_error() -> None:
    rng = np.random.default_rng(7)
    continuous = rng.normal(0.0, 0.003, size=(500, 2))
    hold = rng.normal(0.0, 3e-6, size=(500, 2))
    start_up = np.array([0.0, -0.005])
    cancelled = continuous + hold
    digital = cancelled + start_up
    parts = decompose(digital, cancelled, continuous)
    assert list(parts) == ["bandwidth", "hold", "start_up", "total"]
    for axis, k in (("x", 0), ("y", 1)):
        assert _value(parts["start_up"].mean_mm, axis) == pytest.approx(start_up[k], abs=1e-15)
        start_up_max = _value(parts["start_up"].max_abs_mm, axis)
        assert start_up_max == pytest.approx(abs(start_up[k]), abs=1e-15)
        hold_rms = np.sqrt(np.mean(hold[:, k] ** 2))
        assert _value(parts["hold"].rms_mm, axis) == pytest.approx(hold_rms, rel=1e-9)
        assert _value(parts["bandwidth"].max_abs_mm, axis) == np.abs(continuous[:, k]).max()
        means = sum(_value(parts[name].mean_mm, axis) for name in COMPONENTS)
        assert means == pytest.approx(_value(parts["total"].mean_mm, axis), abs=1e-15)
        maxima = sum(_value(parts[name].max_abs_mm, axis) for name in COMPONENTS)
        assert _value(parts["total"].max_abs_mm, axis) <= maxima + 1e-15
    with pytest.raises(ValueError, match="differ in shape"):
        decompose(digital, cancelled[:-1], continuous)


@pytest.fixture(scope="module")
def short_decomposition() -> Decomposition:
    settings = ReproduceSettings(duration=0.6, window=(0.3, None))
    circle = decomposition_jobs(settings, "tuned", Gains(kp=300.0, ki=3e5, name="tuned"))[0]
    return run_decomposition(circle)


def test_the_start_up_error_is_half_a_step_of_the_start_velocity(
    short_decomposition: Decomposition,
) -> None:
    # circle, tuned gains, 0.6 s scored over [0.3, 0.6] s; v_ref(0) = (0, 0.1) m/s
    found = short_decomposition
    assert found.complete and found.error is None
    parts = found.components
    predicted = found.predicted_start_up_mm  # -(dt/2) v_ref(0) = (0, -0.005) mm
    assert predicted.y == pytest.approx(-0.005, rel=1e-12)
    # the start-up component is that offset, constant: measured -0.00500, ptp 4e-6 mm
    assert _value(parts["start_up"].mean_mm, "y") == pytest.approx(predicted.y, rel=0.02)
    assert abs(_value(parts["start_up"].mean_mm, "x")) < 2e-4 * 0.005  # measured 2e-8 mm
    # the hold adds thousandths of a micrometre: measured max 3.5e-6 mm (y), 2e-6 mm (x)
    assert 0 < _value(parts["hold"].max_abs_mm, "y") < 1e-5
    assert _value(parts["hold"].max_abs_mm, "x") < 1e-5
    # the bandwidth (the continuous PI's error) is most of the rest: measured 0.0071 mm (y)
    assert 0.002 < _value(parts["bandwidth"].max_abs_mm, "y") < 0.02
    # the three add up to the digital error
    for axis in ("x", "y"):
        means = sum(_value(parts[n].mean_mm, axis) for n in COMPONENTS)
        assert means == pytest.approx(_value(parts["total"].mean_mm, axis), rel=1e-9, abs=1e-15)
        # max |sum| <= sum of max |part|; the parts' maxima fall at different times, so the
        # shares sum to more than 1: measured 1.003 (x) and 1.47 (y) over this short window
        shares = sum(found.share(n, axis) for n in COMPONENTS)
        assert 1.0 - 1e-9 <= shares < 2.0
    # the digital PI's offset from the continuous PI halves with the step
    assert found.offset_halving_ratio("y") == pytest.approx(2.0, rel=0.02)
    assert found.continuous_step_change("y") < 1e-4  # measured 1.5e-9


def test_the_cancelled_digital_run_is_the_continuous_one_but_for_the_hold(
    short_decomposition: Decomposition,
) -> None:
    # with its start-up error cancelled, the digital PI's mean is the continuous one's to the
    # hold (measured 6e-7 mm); as it runs, 0.005 mm off
    found = short_decomposition
    cancelled = _value(found.runs["tustin-cancelled"].error.mean_mm, "y")
    continuous = _value(found.runs["continuous"].error.mean_mm, "y")
    digital = _value(found.runs["tustin"].error.mean_mm, "y")
    assert cancelled == pytest.approx(continuous, abs=2e-6)
    assert digital - continuous == pytest.approx(-0.005, rel=0.02)


# ---------------------------------------------------------------------------
# The batch workaround


def test_continuous_runs_batched_beside_one_that_stopped_are_rerun_alone() -> None:
    fast = {"sim": {"duration": 0.05, "window": [0.01]}}
    good = short_scenario(controller={"pi": "continuous", "gains": "tuned"}, **fast)
    digital = short_scenario(controller={"gains": "tuned"}, **fast)
    stopped = SweepResult(good, {"status": "diverged"})
    fake = SweepResult(good, {"status": "completed", "max_abs_error_mm": {"x": 1.0, "y": 1.0}})
    results = [fake, stopped, SweepResult(digital, {"status": "completed"})]
    assert rerun_beside_stopped_continuous([good, good, digital], results, workers=1) == 1
    rerun = results[0].record
    assert rerun is not None and rerun["pi"] == "continuous"  # a real run's record now
    assert 0.0 < rerun["max_abs_error_mm"]["x"] < 0.01  # measured 0.0025 mm over [0.01, 0.05] s
    assert results[1] is stopped and results[2].record == {"status": "completed"}
    # nothing stopped: nothing rerun
    assert rerun_beside_stopped_continuous([good], [fake], workers=1) == 0


# ---------------------------------------------------------------------------
# The paper-level pair of `make reproduce`, rerun with `vlctrl run`

# What `make reproduce` (vlctrl reproduce --out results/reproduction --force) found and its
# report and the README quote: the continuous sweep's paper-level pair, and its max |e| [mm],
# as printed there (three digits) and as a `vlctrl run` of the pair gives it (repr).
PAPER_LEVEL_PAIR = (150.0, 1e6)
PAPER_LEVEL_ERRORS_MM = {
    "circle": {"x": 0.000143, "y": 0.00212},
    "eight": {"x": 0.000101, "y": 0.000394},
    "knot": {"x": 0.000197, "y": 0.00247},
}
PAPER_LEVEL_RUN_ERRORS_MM = {
    "circle": {"x": 0.00014254134288269743, "y": 0.0021187053794308186},
    "eight": {"x": 0.00010085634657291953, "y": 0.0003941855305222841},
    "knot": {"x": 0.0001967668941402559, "y": 0.00247253287725957},
}


def test_the_paper_level_pair_rerun_with_vlctrl_run_gives_the_reported_errors(
    tmp_path: Path,
) -> None:
    kp, ki = PAPER_LEVEL_PAIR
    # the pair's neighbourhood of the grid, at the case files' duration and window, batched
    # as the sweep runs it: the selection still picks it
    settings = ReproduceSettings(sweep_kp=(100.0, kp, 300.0), sweep_ki=(6e5, ki))
    runs = [run for run in plan(settings).sweep if run.key.pi == "continuous"]
    results = run_many([run.scenario for run in runs], workers=2)
    pairs = zip(runs, results, strict=True)
    sweep = Sweep(tuple(SweepCell.from_sweep_result(run, result) for run, result in pairs))
    found = select_paper_level_gains(sweep)
    assert (found.kp, found.ki) == PAPER_LEVEL_PAIR
    for case in CASES:
        out = tmp_path / case.name
        code = main(
            [
                "run",
                str(scenarios_dir() / case.file),
                "--pi",
                "continuous",
                "--kp",
                f"{kp:g}",
                "--ki",
                f"{ki:g}",
                "--no-log",
                "--no-figures",
                "--out",
                str(out),
            ]
        )
        assert code == 0
        metrics = json.loads((out / "metrics.json").read_text())
        assert metrics["pi"] == "continuous" and metrics["duration_s"] == 5.0
        assert metrics["window_s"] == [1.0, 5.0]
        for axis in ("x", "y"):
            error = metrics["max_abs_error_mm"][axis]
            # the single run is the batched sweep's, to rounding ...
            assert error == pytest.approx(found.max_abs_error_mm[case.name][axis], rel=1e-6)
            # ... the run's numbers, to 1e-9 (the run is deterministic), and the report's,
            # to their three digits ...
            assert error == pytest.approx(PAPER_LEVEL_RUN_ERRORS_MM[case.name][axis], rel=1e-9)
            assert float(f"{error:.3g}") == PAPER_LEVEL_ERRORS_MM[case.name][axis]
            # ... and at or below the paper's
            assert error <= paper.STATED_ERRORS_MM[case.name][axis]
    assert found.peak_torque_nm is not None and math.isfinite(found.peak_torque_nm)
