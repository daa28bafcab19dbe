"""The continuous-time PI (``pi = "continuous"``): the paper's Fig. 8 as one continuous system.

Its integral is a state MuJoCo integrates with the arm, and the law runs at
every RK4 stage through MuJoCo's control callback. Checked here against
identities it must satisfy and against the digital PI it converges to.
"""

from __future__ import annotations

import subprocess
import sys
from typing import Any

import mujoco
import numpy as np
import pytest
from helpers import short_scenario

from vlctrl.arm.kinematics import tip_position
from vlctrl.errors import ConfigError
from vlctrl.pipeline.runs import run_batch, run_scenario
from vlctrl.results.metrics import tip_error, window_mask
from vlctrl.sim.loop import ListRecorder, run_closed_loop
from vlctrl.sim.runner import prepare

TUNED = {"kp": 300.0, "ki": 3e5}


def continuous(**overrides: Any) -> Any:
    controller = {"pi": "continuous", "gains": TUNED, **overrides.pop("controller", {})}
    return short_scenario(controller=controller, **overrides)


@pytest.mark.parametrize("compiled", [True, False])
def test_the_integral_state_is_the_tip_position_error(compiled: bool) -> None:
    # x' = v_ref - v_tip and every reference starts at the tip: x(t) = p_ref(t) - p_tip(t)
    scenario = continuous(controller={"gains": {"kp": 300.0, "ki": 1e6}})
    prepared = prepare(scenario)
    recorder = ListRecorder(every=100)
    steps = 4000 if compiled else 1500
    recording = run_closed_loop(
        prepared.model,
        prepared.controller,
        steps,
        reference=prepared.reference,
        recorders=[recorder],
        compiled=compiled,
    )
    assert recording.loop == ("compiled" if compiled else "python")
    steps_seen = [s.step for s in recorder.samples]
    integral = np.array([s.diagnostics["integral"] for s in recorder.samples])
    error = prepared.reference.position(recording.t[steps_seen]) - tip_position(
        scenario.arm.lengths, recording.q[steps_seen]
    )
    assert np.max(np.abs(error)) > 1e-5  # the error itself is far above the bound
    np.testing.assert_allclose(integral, error, rtol=0, atol=1e-13)  # measured 1.6e-14 m


def test_the_digital_pis_integral_is_not_the_position_error() -> None:
    # the same identity fails for the Tustin PI, by its start-up error (dt/2) |v_ref(0)|
    scenario = short_scenario(controller={"gains": TUNED})
    prepared = prepare(scenario)
    recorder = ListRecorder(every=1000)
    recording = run_closed_loop(
        prepared.model,
        prepared.controller,
        4000,
        reference=prepared.reference,
        recorders=[recorder],
    )
    last = recorder.samples[-1]
    error = prepared.reference.position(recording.t[last.step]) - tip_position(
        scenario.arm.lengths, recording.q[last.step]
    )
    offset = last.diagnostics["integral"] - error
    start_up = 0.5e-4 * np.linalg.norm(prepared.reference.velocity(0.0))
    assert np.linalg.norm(offset) == pytest.approx(start_up, rel=0.05)


def test_the_compiled_callback_and_the_python_callback_agree() -> None:
    prepared = prepare(continuous(arm={"links": 5}, controller={"name": "virtual-link-posture"}))
    fast = run_closed_loop(prepared.model, prepared.controller, 1500, reference=prepared.reference)
    slow = run_closed_loop(
        prepared.model, prepared.controller, 1500, reference=prepared.reference, compiled=False
    )
    assert (fast.loop, slow.loop) == ("compiled", "python")
    np.testing.assert_allclose(fast.q, slow.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.tau, slow.tau, rtol=1e-9, atol=1e-12)


_FOREIGN_XML = (
    '<mujoco><size nuserdata="{size}"/><worldbody><body><joint name="j" type="hinge"/>'
    '<geom size="0.1"/></body></worldbody><actuator><motor joint="j"/></actuator></mujoco>'
)
_FOREIGN_RUN = """
import sys, mujoco
from vlctrl.sim.compiled import compiled_callback_installed
model = mujoco.MjModel.from_xml_string(sys.argv[1])
data = mujoco.MjData(model)
data.userdata[:] = 1.0
data.ctrl[:] = 0.5
with compiled_callback_installed():
    for _ in range(200):
        mujoco.mj_step(model, data)
        garbage = [bytearray(64) for _ in range(500)]  # the heap in use, as a program's is
print(repr(float(data.qpos[0])))
"""


@pytest.mark.parametrize("size", [10, 100_000])
def test_a_users_model_steps_as_usual_while_the_callback_is_installed(size: int) -> None:
    # mjcb_control is one global: every MjData stepped while a continuous run is on calls it,
    # and the callback reads the whole userdata to find its mark (it once overran its buffer).
    xml = _FOREIGN_XML.format(size=size)
    done = subprocess.run(
        [sys.executable, "-c", _FOREIGN_RUN, xml],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    data.ctrl[:] = 0.5
    mujoco.mj_step(model, data, 200)  # the same steps without the callback
    assert float(done.stdout) == float(data.qpos[0]) != 0.0


def _mean_error_mm(pi: str, dt: float) -> np.ndarray:
    scenario = short_scenario(
        controller={"pi": pi, "gains": TUNED}, sim={"duration": 0.6, "window": [0.3], "dt": dt}
    )
    result = run_scenario(scenario)
    error = tip_error(result.recording, scenario.arm.lengths, result.prepared.reference)
    mask = window_mask(result.recording.t, (0.3, 0.6), dt)
    return np.asarray(error[mask].mean(axis=0) * 1e3)


def test_digital_and_continuous_converge_as_the_step_shrinks() -> None:
    dts = (1e-4, 5e-5)
    digital = [_mean_error_mm("tustin", dt) for dt in dts]
    analog = [_mean_error_mm("continuous", dt) for dt in dts]
    # the continuous PI does not depend on the control step (it does not sample) ...
    np.testing.assert_allclose(analog[0], analog[1], rtol=2e-3)
    # ... and the digital PI's offset from it is its start-up error (dt/2)|v_ref(0)|, along y
    for dt, d, a in zip(dts, digital, analog, strict=True):
        offset = d - a
        assert offset[1] == pytest.approx(-(dt / 2) * 0.1 * 1e3, rel=0.02)
        assert abs(offset[0]) < 0.01 * abs(offset[1])
    # which halves with dt
    assert (digital[0][1] - analog[0][1]) / (digital[1][1] - analog[1][1]) == pytest.approx(
        2.0, rel=0.02
    )


def test_batched_continuous_runs_equal_their_single_runs() -> None:
    scenarios = [
        continuous(),
        continuous(trajectory={"name": "knot"}, controller={"gains": {"kp": 30.0, "ki": 1e4}}),
        continuous(arm={"lengths": [0.05, 0.04, 0.03]}, controller={"gains": "paper"}),
    ]
    runs = run_batch([prepare(s) for s in scenarios], threads=2)
    for scenario, run in zip(scenarios, runs, strict=True):
        single = run_scenario(scenario).metrics
        assert run.mode == "batched" and run.loop == "compiled"
        for key in ("max_abs_error_mm", "rms_error_mm"):
            for axis in ("x", "y"):
                assert getattr(run.metrics, key)[axis] == pytest.approx(
                    getattr(single, key)[axis], rel=1e-12
                )


def test_continuous_pi_is_recorded_and_refused_where_there_is_no_tip_pi() -> None:
    result = run_scenario(continuous())
    assert result.prepared.controller.parameters()["pi_discretisation"] == "continuous"
    assert result.prepared.model.na == 2  # the integral: two activation states
    with pytest.raises(ConfigError, match="no tip-velocity PI"):
        prepare(short_scenario(controller={"name": "resolved-rate", "pi": "continuous"}))
    with pytest.raises(ConfigError, match="pi must be one of tustin, continuous"):
        short_scenario(controller={"pi": "analog"})
