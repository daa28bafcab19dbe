"""A run's metrics against a plain Python loop over its recording.

The tip comes from plain trigonometry, the circle from its closed form (eqs.
19-20: centre = start tip - (A, 0), X = A cos(wt) + X0, Y = A sin(wt) + Y0), and
max, RMS and the window from loops over floats, all written here; none of it
is the formula vlctrl/results/metrics.py uses.
"""

from __future__ import annotations

import math

import pytest

from vlctrl.pipeline.runs import run_scenario
from vlctrl.pipeline.scenarios import scenario_from_mapping

LENGTH = 0.044  # m, Table III
START_ANGLE = 0.69813  # rad, every joint (Section V)
AMPLITUDE, OMEGA = 0.01, 10.0  # m, rad/s: the circle of Table III
WINDOW = (0.2, 0.4)  # s, ending before the run does, so both ends are exercised


def tip(q: list[float]) -> tuple[float, float]:
    x = y = angle = 0.0
    for joint in q:
        angle += joint
        x += LENGTH * math.cos(angle)
        y += LENGTH * math.sin(angle)
    return x, y


@pytest.mark.parametrize("gains", ["paper", "tuned"])
def test_metrics_are_those_of_a_plain_loop_over_the_recording(gains: str) -> None:
    scenario = scenario_from_mapping(
        {
            "trajectory": {"name": "circle", "params": {"amplitude": AMPLITUDE, "omega": OMEGA}},
            "controller": {"gains": gains},
            "sim": {"duration": 0.5, "window": list(WINDOW)},
        }
    )
    result = run_scenario(scenario)
    rec, metrics = result.recording, result.metrics
    assert rec.steps == 5000
    assert [float(v) for v in rec.q[0]] == [START_ANGLE] * 3
    x0, y0 = tip([START_ANGLE] * 3)
    centre = (x0 - AMPLITUDE, y0)

    max_error = [0.0, 0.0]
    square_error = [0.0, 0.0]
    in_window = 0
    for k in range(rec.steps):
        t = float(rec.t[k])
        assert t == pytest.approx(k * 1e-4, abs=1e-12)
        if not (WINDOW[0] - 1e-6 <= t <= WINDOW[1] + 1e-6):
            continue
        in_window += 1
        actual = tip([float(v) for v in rec.q[k]])
        reference = (
            centre[0] + AMPLITUDE * math.cos(OMEGA * t),
            centre[1] + AMPLITUDE * math.sin(OMEGA * t),
        )
        for axis in (0, 1):
            error = reference[axis] - actual[axis]
            max_error[axis] = max(max_error[axis], abs(error))
            square_error[axis] += error * error
    assert in_window == 2001  # 0.2 s to 0.4 s inclusive at 1e-4 s
    assert metrics.samples_in_window == in_window
    rms_error = [math.sqrt(s / in_window) for s in square_error]

    peak_torque = [0.0, 0.0, 0.0]
    square_torque = [0.0, 0.0, 0.0]
    for row in rec.tau:  # the whole run, start-up included
        for joint in range(3):
            peak_torque[joint] = max(peak_torque[joint], abs(float(row[joint])))
            square_torque[joint] += float(row[joint]) ** 2
    rms_torque = [math.sqrt(s / rec.steps) for s in square_torque]

    # Errors are mm; the tuned errors are ~1e-6 m, where the tip's rounding (1e-17 m) is 1e-11.
    for axis, name in ((0, "x"), (1, "y")):
        assert metrics.max_abs_error_mm[name] == pytest.approx(1e3 * max_error[axis], rel=1e-9)
        assert metrics.rms_error_mm[name] == pytest.approx(1e3 * rms_error[axis], rel=1e-9)
    assert metrics.peak_torque_nm == pytest.approx(peak_torque, rel=1e-12)
    assert metrics.rms_torque_nm == pytest.approx(rms_torque, rel=1e-12)
    # not trivially satisfied: the arm was off the circle and pushing
    assert min(max_error) > 1e-7 and min(peak_torque) > 1e-4
