"""`vlctrl.linearize`: the loop's named pieces, put together as python-control would."""

from __future__ import annotations

import sys
from pathlib import Path

import control
import numpy as np
import pytest

import vlctrl
from vlctrl.errors import ConfigError
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.sim.linear import LinearLoop, linearise_arm, linearize

FREQUENCIES = np.geomspace(0.1, 3000.0, 9)  # rad/s, below the 10 kHz loop's Nyquist rate


@pytest.fixture(scope="module")
def loops() -> dict[str, LinearLoop]:
    scenario = scenario_from_mapping({"controller": {"gains": "tuned"}})
    arm = linearise_arm(scenario)
    return {pi: linearize(scenario, pi=pi, arm=arm) for pi in ("continuous", "tustin")}


def _response(system: control.StateSpace) -> np.ndarray:
    return np.asarray(system.frequency_response(FREQUENCIES).complex)


def test_the_pieces_are_named_and_of_the_form_asked(loops: dict[str, LinearLoop]) -> None:
    loop = loops["tustin"]
    assert loop.plant.input_labels == ["tau[0]", "tau[1]", "tau[2]"]
    assert loop.plant.output_labels == ["v[0]", "v[1]"]
    assert loop.torque_map.input_labels == ["F[0]", "F[1]"]
    assert loop.controller.input_labels == ["e[0]", "e[1]"]
    assert loop.closed_loop.input_labels == ["v_ref[0]", "v_ref[1]"]
    assert loop.closed_loop.output_labels == ["v[0]", "v[1]"]
    assert loop.closed_loop.dt == pytest.approx(1e-4) and loop.controller.dt == loop.plant.dt
    assert control.isctime(loops["continuous"].open_loop, strict=True)


@pytest.mark.parametrize("pi", ["continuous", "tustin"])
def test_open_loop_is_the_pieces_in_series(loops: dict[str, LinearLoop], pi: str) -> None:
    loop = loops[pi]
    chain = control.series(loop.controller, loop.torque_map, loop.plant)
    np.testing.assert_allclose(_response(loop.open_loop), _response(chain), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("pi", ["continuous", "tustin"])
def test_closed_loop_is_the_open_loop_fed_back(loops: dict[str, LinearLoop], pi: str) -> None:
    loop = loops[pi]
    fed_back = control.feedback(loop.open_loop, np.eye(2))
    np.testing.assert_allclose(
        _response(loop.closed_loop), _response(fed_back), rtol=1e-8, atol=1e-12
    )
    # integral action: the tip follows a constant velocity reference exactly
    np.testing.assert_allclose(control.dcgain(loop.closed_loop), np.eye(2), atol=1e-9)


def test_the_digital_plant_is_the_continuous_one_sampled(loops: dict[str, LinearLoop]) -> None:
    """One RK4 step with the torque held against the exact zero-order-hold sampling."""
    sampled = control.c2d(loops["continuous"].plant, 1e-4, method="zoh")
    np.testing.assert_allclose(loops["tustin"].plant.A, sampled.A, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(loops["tustin"].plant.B, sampled.B, rtol=1e-6)


def test_python_controls_functions_take_the_loop_directly(loops: dict[str, LinearLoop]) -> None:
    """The tuned gains' x channel, as measured (a PI on the damped velocity plant: no -180 deg)."""
    loop = loops["continuous"]
    with np.errstate(invalid="ignore"):  # margin compares NaN phase crossings
        gm, pm, _, crossover = control.margin(loop.open_loop[0, 0])
    assert gm == np.inf
    assert pm == pytest.approx(79.26, abs=0.05)
    assert crossover == pytest.approx(5268.9, rel=1e-4)
    step = control.step_response(loop.closed_loop[0, 0], T=np.linspace(0.0, 0.2, 400))
    assert step.outputs[-1] == pytest.approx(1.0, abs=1e-9)


def test_only_tip_pi_controllers_and_known_forms_linearise() -> None:
    with pytest.raises(ConfigError, match="no tip-PI torque map"):
        linearize(scenario_from_mapping({"controller": {"name": "resolved-rate"}}))
    with pytest.raises(ConfigError, match="pi must be"):
        linearize(scenario_from_mapping({}), pi="euler")  # type: ignore[arg-type]


def test_it_is_public_as_vlctrl_linearize() -> None:
    assert vlctrl.linearize is linearize
    assert "linearize" in vlctrl.__all__


def test_the_bode_example_draws_the_papers_loop(tmp_path: Path) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
    try:
        import bode
    finally:
        sys.path.pop(0)
    margins = bode.main(tmp_path / "bode.png")
    assert (tmp_path / "bode.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert margins["tuned"] == pytest.approx((79.26, 5268.9), rel=1e-3)
    assert margins["paper"][1] == pytest.approx(8.585, rel=1e-3)  # about Kp * the mobility
