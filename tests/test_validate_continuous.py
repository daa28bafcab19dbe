"""The continuous PI (``pi = "continuous"``) against the bond-graph reference.

MuJoCo runs the paper's PI as a state of the closed loop, its law evaluated at
each RK4 stage; the reference integrates the same loop (the plant graph of
Fig. 2, the PI graph and the controller graph of Fig. 8) in one LSODA solve at
rtol 1e-12. Measured on this machine (docs/validation.md): Table III's gains,
1 s, 1.2e-13 m at the tip; the tuned gains' agreement, which peaks in the
start-up transient (t = 0.3 ms), falls 18.6 and 17.3 times per halving of dt,
RK4's fourth order. Each bound sits 5-80 times above what its test measures.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vlctrl.arm.kinematics import tip_position
from vlctrl.bondgraph import assign_causality
from vlctrl.bondgraph_ref import PIReader, pi_graph, pi_system, simulate_reference
from vlctrl.cli import main
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.scenario.specs import Scenario
from vlctrl.sim.runner import prepare
from vlctrl.studies.validation import run_mujoco, validate, validation_record


def scenario(
    gains: str,
    duration: float,
    *,
    plane: str = "horizontal",
    dt: float = 1e-4,
    pi: str = "continuous",
) -> Scenario:
    mapping: dict[str, Any] = {
        "arm": {"plane": plane},
        "controller": {"gains": gains, "pi": pi},
        "sim": {"duration": duration, "window": [0.0], "dt": dt},
    }
    return scenario_from_mapping(mapping)


def test_the_pi_graph_is_kp_plus_ki_over_s() -> None:
    # the C on the error junction is Fig. 8's integrator (integral causality, q' = e),
    # and the junction's effort is F = Kp e + Ki q
    causality = assign_causality(pi_graph(300.0, 3e5))
    assert causality.storage == {"integral_x": "integral", "integral_y": "integral"}
    reader = PIReader(pi_system(300.0, 3e5))
    rng = np.random.default_rng(4)
    for _ in range(5):
        integral, v_ref, v_tip = rng.normal(size=(3, 2)) * [[1e-4], [0.1], [0.1]]
        force, rates = reader(integral, v_ref, v_tip)
        np.testing.assert_allclose(force, 300.0 * (v_ref - v_tip) + 3e5 * integral, rtol=1e-14)
        np.testing.assert_allclose(rates, v_ref - v_tip, rtol=1e-14)
    proportional = PIReader(pi_system(0.5, 0.0))  # Ki = 0: no integrator, no state
    assert proportional.n_states == 0
    force, rates = proportional([], [0.1, -0.2], [0.3, 0.1])
    np.testing.assert_allclose(force, [-0.1, -0.15], rtol=1e-14)
    assert rates.shape == (0,)


@pytest.mark.parametrize("plane", ["horizontal", "vertical"])
def test_continuous_reference_holds_mujoco_with_table_iii_gains(plane: str) -> None:
    result = validate(scenario("paper", 0.2, plane=plane))
    assert result.mujoco.status == "completed" and result.mujoco.steps == 2000
    assert result.reference.pi == "continuous"
    assert (
        result.max_tip_deviation_m <= 1e-12
    )  # measured 1.7e-14 m (horizontal), 2.0e-14 m (vertical)
    assert result.max_joint_deviation_rad <= 5e-12  # measured 8.3e-14 rad, 6.6e-14 rad
    moved = np.max(np.linalg.norm(result.reference.tip - result.reference.tip[0], axis=-1))
    assert moved > 1e-3  # measured 6.2 mm, 3.7 mm: 1e9 times the bound


def test_the_comparison_tells_the_continuous_pi_from_the_digital_one() -> None:
    # the same reference against MuJoCo's digital PI: apart by its start-up offset (dt/2)|v_ref(0)|
    continuous = scenario("tuned", 0.05)
    reference = simulate_reference(continuous)
    digital = run_mujoco(scenario("tuned", 0.05, pi="tustin"))
    tip = tip_position(continuous.arm.lengths, digital.q)
    # measured 1.1e-5 m, against 9.7e-11 m for MuJoCo's continuous run on the same scenario
    assert np.max(np.linalg.norm(tip - reference.tip, axis=-1)) > 2e-6
    assert prepare(continuous).controller.parameters()["pi_discretisation"] == "continuous"


def test_the_reference_integral_is_its_tip_position_error() -> None:
    # x' = v_ref - v_tip in the PI graph and x_tip' = v_tip in the plant graph: x = p_ref - x_tip
    s = scenario("tuned", 0.2)
    reference = simulate_reference(s)
    assert reference.integral is not None
    error = prepare(s).reference.position(reference.t) - reference.tip
    assert np.max(np.abs(error)) > 1e-4
    np.testing.assert_allclose(reference.integral, error, rtol=0, atol=1e-13)  # measured 1.9e-15 m


def _tip_agreement(dt: float) -> float:
    # the largest deviation is in the start-up transient (t = 0.3 ms), well inside 20 ms
    return validate(scenario("tuned", 0.02, dt=dt)).max_tip_deviation_m


def test_tuned_agreement_falls_at_rk4s_order_when_dt_halves() -> None:
    coarse, fine = _tip_agreement(1e-4), _tip_agreement(5e-5)
    assert coarse <= 5e-10  # measured 9.7e-11 m
    assert fine <= 5e-11  # measured 5.2e-12 m
    assert 8.0 <= coarse / fine <= 40.0  # measured 18.6: fourth order; a hold would give ~2


def test_cli_validate_continuous_records_the_pi(tmp_path: Path) -> None:
    out = tmp_path / "v"
    assert main(["validate", "--pi", "continuous", "--duration", "0.05", "--out", str(out)]) == 0
    record = json.loads((out / "validation.json").read_text())
    assert record["pi"] == "continuous"
    assert record["controller"] == "virtual-link"
    assert record["max_tip_deviation_m"] <= 1e-12  # measured 1.6e-14 m
    free = validation_record(validate(scenario("paper", 0.01), controller=False))
    assert free["pi"] is None
