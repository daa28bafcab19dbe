"""The README's headline numbers, pinned to 1e-9 relative by the runs that produce them.

The runs are deterministic (the same steps in the same order), so each figure is pinned to the
value a run of the code gives, printed with ``repr``: a change that moves one by 1e-8 relative
(a 1 % error in a link's inertia moves them by far more) fails here. Each test also quotes the
README sentence it backs, and checks the figure rounds to the digits the README prints.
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
PIN = 1e-9  # relative


def case1(**overrides: Any) -> Scenario:
    return scenario_from_mapping(merge_mappings(load_scenario_file(CASE1), overrides))


def pinned(value: float, exact: float, printed: str) -> bool:
    """``value`` is ``exact`` to `PIN` relative and, to ``printed``'s digits, ``printed``.

    The digits are the significant ones of ``printed``'s mantissa ("6100": 2, "7.0e-11": 2).
    """
    mantissa = printed.split("e", maxsplit=1)[0]
    if "." not in mantissa:
        mantissa = mantissa.rstrip("0")
    digits = len(mantissa.replace(".", "").lstrip("0"))
    return value == pytest.approx(exact, rel=PIN) and float(f"{value:.{digits}g}") == float(printed)


def test_pinned_checks_both_the_value_and_the_printed_digits() -> None:
    assert pinned(16.558423708343494, 16.558423708343494, "16.56")
    assert not pinned(16.558423708343494 * (1 + 1e-8), 16.558423708343494, "16.56")
    assert not pinned(16.558423708343494, 16.558423708343494, "16.55")
    assert pinned(0.0004735507856835214, 0.0004735507856835214, "0.0004736")
    assert not pinned(0.0004735507856835214, 0.0004735507856835214, "0.0004735")
    assert pinned(7.038323622348069e-11, 7.038323622348069e-11, "7.0e-11")
    assert not pinned(7.038323622348069e-11, 7.038323622348069e-11, "7.1e-11")
    assert pinned(6140.841361436312, 6140.841361436312, "6100")
    assert not pinned(6140.841361436312, 6140.841361436312, "6200")
    assert pinned(0.005832924471156684, 0.005832924471156684, "0.006")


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
    assert pinned(metrics.max_abs_error_mm["x"], 16.558423708343494, "16.56")
    assert pinned(metrics.max_abs_error_mm["y"], 12.359531624657153, "12.36")
    assert pinned(metrics.rms_error_mm["x"], 7.834176204087511, "7.834")
    assert pinned(metrics.rms_error_mm["y"], 6.827510191305236, "6.828")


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
    assert pinned(metrics.max_abs_error_mm["x"], 0.0004735507856835214, "0.0004736")
    assert pinned(metrics.max_abs_error_mm["y"], 0.01207644981143785, "0.01208")
    assert pinned(metrics.rms_error_mm["x"], 0.0002616481217569756, "0.0002616")
    assert pinned(metrics.rms_error_mm["y"], 0.006403979626262096, "0.006404")


def test_loop_bandwidths() -> None:
    """README, first bullet: "Linearised about the start pose, those gains close a
    tip-velocity loop of 7.7 rad/s bandwidth along one direction and 0.006 rad/s along the
    other"; and "Step and integrator": the tuned loop's "bandwidth 750 and 6100 rad/s along
    its two principal directions".
    """
    paper_loop = analyse_loop(case1()).bandwidth_rad_s
    assert pinned(paper_loop["mode1_continuous"], 7.677004027782652, "7.7")
    assert pinned(paper_loop["mode2_continuous"], 0.005832924471156684, "0.006")
    tuned_loop = analyse_loop(case1(controller={"gains": "tuned"})).bandwidth_rad_s
    assert pinned(tuned_loop["mode1_continuous"], 6140.841361436312, "6100")
    assert pinned(tuned_loop["mode2_continuous"], 750.2275976651141, "750")


def test_bond_graph_agreement() -> None:
    """README, "Cross-validation against a bond graph", the soft-pads table's exact row:

    "| horizontal | exact | - | 7.0e-11 | 5.3e-10 |" (3-link closed loop, Table III gains,
    2 s: the largest tip [m] and joint [rad] deviation of MuJoCo from the reference);
    the first section's "agrees with it to within 1e-9 m over 2 s" rests on it.
    """
    result = validate(case1(sim={"duration": 2.0}))
    assert result.mujoco.steps == 20_000
    assert pinned(result.max_tip_deviation_m, 7.038323622348069e-11, "7.0e-11")
    assert pinned(result.max_joint_deviation_rad, 5.334473973661602e-10, "5.3e-10")
