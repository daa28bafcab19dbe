"""The README's headline numbers, pinned at +-5 % by the runs that produce them.

Each test quotes the README sentence it pins. The values are the README's, as
printed; the runs are the ones the README names (the full 5 s of
scenarios/case1_circle.toml take about a second each).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from vlctrl.pipeline.runs import run_scenario
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.scenario.loading import load_scenario_file, merge_mappings
from vlctrl.scenario.specs import Scenario
from vlctrl.studies.reproduce.analysis import analyse_loop
from vlctrl.studies.validation import validate

CASE1 = Path(__file__).resolve().parents[1] / "scenarios" / "case1_circle.toml"
PIN = 0.05


def case1(**overrides: Any) -> Scenario:
    return scenario_from_mapping(merge_mappings(load_scenario_file(CASE1), overrides))


def test_table_iii_circle() -> None:
    """README, "A worked example", `vlctrl run scenarios/case1_circle.toml`:

    "tip error over [1, 5] s: max |e| x 16.56 mm, y 12.36 mm; RMS x 7.834 mm, y 6.828 mm"
    (and the first bullet: "misses the 10 mm circle by up to 16.6 mm (RMS 7.8 / 6.8 mm in
    x / y)").
    """
    scenario = case1()
    assert (scenario.controller.gains.kp, scenario.controller.gains.ki) == (0.5, 0.01)
    metrics = run_scenario(scenario).metrics
    assert metrics.status == "completed"
    assert metrics.window_s == (1.0, 5.0)
    assert metrics.max_abs_error_mm["x"] == pytest.approx(16.56, rel=PIN)
    assert metrics.max_abs_error_mm["y"] == pytest.approx(12.36, rel=PIN)
    assert metrics.rms_error_mm["x"] == pytest.approx(7.834, rel=PIN)
    assert metrics.rms_error_mm["y"] == pytest.approx(6.828, rel=PIN)


def test_tuned_circle() -> None:
    """README, "A worked example", `vlctrl run scenarios/case1_circle.toml --gains tuned`:

    "gains tuned (Kp = 300 N s/m, Ki = 300000 N/m) ... tip error over [1, 5] s: max |e|
    x 0.0004736 mm, y 0.01208 mm; RMS x 0.0002616 mm, y 0.006404 mm" (and the second
    bullet: "tracks the circle to RMS 0.0003 / 0.0064 mm").
    """
    scenario = case1(controller={"gains": "tuned"})
    assert (scenario.controller.gains.kp, scenario.controller.gains.ki) == (300.0, 3e5)
    metrics = run_scenario(scenario).metrics
    assert metrics.status == "completed"
    assert metrics.window_s == (1.0, 5.0)
    assert metrics.max_abs_error_mm["x"] == pytest.approx(0.0004736, rel=PIN)
    assert metrics.max_abs_error_mm["y"] == pytest.approx(0.01208, rel=PIN)
    assert metrics.rms_error_mm["x"] == pytest.approx(0.0002616, rel=PIN)
    assert metrics.rms_error_mm["y"] == pytest.approx(0.006404, rel=PIN)


def test_loop_bandwidths() -> None:
    """README, first bullet: "Linearised about the start pose, those gains close a
    tip-velocity loop of 7.7 rad/s bandwidth along one direction and 0.006 rad/s along the
    other"; and "Step and integrator": the tuned loop's "bandwidth 750 and 6100 rad/s along
    its two principal directions".
    """
    paper_loop = analyse_loop(case1())
    assert paper_loop.bandwidth_rad_s["mode1_continuous"] == pytest.approx(7.7, rel=PIN)
    assert paper_loop.bandwidth_rad_s["mode2_continuous"] == pytest.approx(0.006, rel=PIN)
    tuned_loop = analyse_loop(case1(controller={"gains": "tuned"}))
    assert tuned_loop.bandwidth_rad_s["mode1_continuous"] == pytest.approx(6100, rel=PIN)
    assert tuned_loop.bandwidth_rad_s["mode2_continuous"] == pytest.approx(750, rel=PIN)


def test_bond_graph_agreement() -> None:
    """README, "Cross-validation against a bond graph", the soft-pads table's exact row:

    "| horizontal | exact | - | 7.0e-11 | 5.3e-10 |" (3-link closed loop, Table III gains,
    2 s: the largest tip [m] and joint [rad] deviation of MuJoCo from the reference);
    the first section's "agrees with it to within 1e-9 m over 2 s" rests on it.
    """
    result = validate(case1(sim={"duration": 2.0}))
    assert result.mujoco.steps == 20_000
    assert result.max_tip_deviation_m == pytest.approx(7.0e-11, rel=PIN)
    assert result.max_joint_deviation_rad == pytest.approx(5.3e-10, rel=PIN)
