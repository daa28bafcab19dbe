"""Metrics (vlctrl/results/metrics.py), every number worked out here by hand.

First a run's metrics against a plain Python loop over its recording: the tip
from plain trigonometry, the circle from its closed form (eqs. 19-20: centre =
start tip - (A, 0), X = A cos(wt) + X0, Y = A sin(wt) + Y0), and max, RMS and
the window from loops over floats, none of it the formula metrics.py uses.
Then small hand-made recordings, without MuJoCo (a few rows written below, the
reference a constant): window ends, chunking, early stops, pushes and the JSON
round trip.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

from vlctrl.pipeline.runs import run_scenario
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.recording import Recording
from vlctrl.references.trajectories import Trajectory
from vlctrl.results.metrics import (
    CHUNK_STEPS,
    Metrics,
    MetricsAccumulator,
    PushMetrics,
    compute_metrics,
    tip_error,
    window_mask,
)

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


# Hand-made recordings: no MuJoCo.

LENGTHS = np.array([1.0, 1.0])  # m: with q = 0 the tip is at (2, 0)


class Still(Trajectory):
    """The reference stands at ``point`` [m]."""

    name = "still"

    def __init__(self, point: tuple[float, float]) -> None:
        self.point = np.asarray(point, dtype=float)

    def position(self, t: Any) -> np.ndarray:
        return np.broadcast_to(self.point, (*np.shape(t), 2)).copy()

    def velocity(self, t: Any) -> np.ndarray:
        return np.zeros((*np.shape(t), 2))

    def parameters(self) -> dict[str, Any]:
        return {}


def recording(tau: np.ndarray, dt: float, planned: int | None = None, **kw: Any) -> Recording:
    steps = tau.shape[0]
    return Recording(
        t=np.asarray(np.arange(steps) * dt, dtype=np.float64),
        q=np.zeros((steps, 2)),
        qd=np.zeros((steps, 2)),
        tau=tau,
        dt=dt,
        steps_planned=steps if planned is None else planned,
        **kw,
    )


def test_window_mask_keeps_both_ends_to_a_tenth_of_a_step() -> None:
    dt = 1.0
    t = np.array([0.85, 0.95, 1.0, 2.0, 2.05, 2.15])
    assert window_mask(t, (1.0, 2.0), dt).tolist() == [False, True, True, True, True, False]


def test_errors_torques_and_counts_by_hand() -> None:
    dt = 0.5
    tau = np.array([[1.0, -2.0], [-3.0, 0.5], [2.0, 1.0], [0.0, -4.0]])
    # reference at (2 + e_x, e_y): the error is the offset itself, in every step
    rec = recording(tau, dt, status="completed", reason="", wall_time_s=1.25)
    metrics = compute_metrics(rec, LENGTHS, Still((2.003, -0.004)), (0.5, 1.0))
    assert metrics.samples_in_window == 2  # t = 0.5 and 1.0
    assert metrics.window_s == (0.5, 1.0)
    assert metrics.max_abs_error_mm == pytest.approx({"x": 3.0, "y": 4.0}, rel=1e-9)
    assert metrics.rms_error_mm == pytest.approx({"x": 3.0, "y": 4.0}, rel=1e-9)
    assert metrics.peak_torque_nm == [3.0, 4.0]
    rms = [math.sqrt((1 + 9 + 4 + 0) / 4), math.sqrt((4 + 0.25 + 1 + 16) / 4)]
    assert metrics.rms_torque_nm == pytest.approx(rms, rel=1e-12)
    assert (metrics.status, metrics.reason, metrics.wall_time_s) == ("completed", "", 1.25)
    assert metrics.diverged is False and metrics.push is None


def test_an_error_that_varies_is_scored_by_max_and_rms_per_axis() -> None:
    dt = 1.0
    steps = 4
    rec = recording(np.zeros((steps, 2)), dt)
    rec.q[:, 0] = [0.0, 0.1, -0.2, 0.3]  # tip y = sin(q1) + sin(q1) (q2 = 0), x = 2 cos(q1)
    error = tip_error(rec, LENGTHS, Still((2.0, 0.0)))
    assert error[:, 1] == pytest.approx(-2 * np.sin(rec.q[:, 0]), rel=1e-12)
    metrics = compute_metrics(rec, LENGTHS, Still((2.0, 0.0)), (1.0, 3.0))
    ex = [2 - 2 * math.cos(a) for a in (0.1, -0.2, 0.3)]
    ey = [-2 * math.sin(a) for a in (0.1, -0.2, 0.3)]
    assert metrics.max_abs_error_mm["x"] == pytest.approx(max(map(abs, ex)) * 1e3, rel=1e-9)
    assert metrics.max_abs_error_mm["y"] == pytest.approx(max(map(abs, ey)) * 1e3, rel=1e-9)
    rms_y = math.sqrt(sum(e * e for e in ey) / 3) * 1e3
    assert metrics.rms_error_mm["y"] == pytest.approx(rms_y, rel=1e-9)


def test_chunks_give_the_numbers_of_one_pass() -> None:
    steps = CHUNK_STEPS * 2 + 7
    rng = np.random.default_rng(0)
    tau = rng.normal(size=(steps, 2))
    tau[CHUNK_STEPS + 3] = [9.0, -8.0]  # the peak sits in the second chunk
    rec = recording(tau, 1e-3)
    rec.q[:, 0] = rng.normal(size=steps) * 1e-3
    metrics = compute_metrics(rec, LENGTHS, Still((2.0, 0.0)), (0.0, 10.0))
    assert metrics.samples_in_window == steps
    assert metrics.peak_torque_nm == [9.0, 8.0]
    assert metrics.rms_torque_nm == pytest.approx(np.sqrt(np.mean(tau**2, axis=0)), rel=1e-12)
    error_y = -2 * np.sin(rec.q[:, 0])
    rms_y = float(np.sqrt(np.mean(error_y**2))) * 1e3
    assert metrics.rms_error_mm["y"] == pytest.approx(rms_y, rel=1e-9)


def test_an_early_stop_cuts_the_window_and_says_why() -> None:
    dt = 0.5
    rec = recording(np.ones((3, 2)), dt, planned=10, status="diverged", reason="blew up")
    metrics = compute_metrics(rec, LENGTHS, Still((2.001, 0.0)), (0.5, 4.0))
    assert metrics.window_s == (0.5, 1.5)  # 3 steps of 0.5 s
    assert metrics.samples_in_window == 2
    assert metrics.diverged is True
    assert (metrics.status, metrics.reason) == ("diverged", "blew up")


def test_a_run_that_did_not_stop_keeps_its_window() -> None:
    rec = recording(np.ones((3, 2)), 0.5, planned=3)
    assert compute_metrics(rec, LENGTHS, Still((2.0, 0.0)), (0.5, 4.0)).window_s == (0.5, 4.0)


def test_an_empty_window_or_run_is_nan() -> None:
    accumulator = MetricsAccumulator([(5.0, 6.0)], links=2, dt=1.0)
    empty = accumulator.metrics(0, steps_planned=0)
    assert (empty.status, empty.reason, empty.wall_time_s) == ("completed", "", 0.0)
    assert all(math.isnan(v) for v in empty.peak_torque_nm + empty.rms_torque_nm)
    assert all(math.isnan(v) for v in empty.max_abs_error_mm.values())
    t = np.arange(3.0)
    accumulator.add(t, np.ones((1, 3, 2)), np.ones((1, 3, 2)), [3])
    scored = accumulator.metrics(0, steps_planned=3)
    assert scored.samples_in_window == 0
    assert all(math.isnan(v) for v in scored.rms_error_mm.values())
    assert scored.peak_torque_nm == [1.0, 1.0]


def test_rows_limit_each_arm_and_a_nan_is_kept() -> None:
    t = np.arange(4.0)
    error = np.zeros((2, 4, 2))
    error[0, 3] = [5.0, 5.0]  # beyond arm 0's valid rows
    error[1, 1] = [np.nan, 1.0]
    tau = np.ones((2, 4, 1))
    tau[0, 3] = 7.0
    accumulator = MetricsAccumulator([(0.0, 3.0), (0.0, 3.0)], links=1, dt=1.0)
    accumulator.add(t, error, tau, [3, 0])  # arm 1 contributes nothing here
    accumulator.add(t, error, tau, [0, 4])
    first, second = (accumulator.metrics(b, steps_planned=4) for b in (0, 1))
    assert first.max_abs_error_mm == {"x": 0.0, "y": 0.0} and first.peak_torque_nm == [1.0]
    assert first.samples_in_window == 3 and first.window_s == (0.0, 3.0)
    assert math.isnan(second.max_abs_error_mm["x"]) and second.max_abs_error_mm["y"] == 1e3
    assert second.samples_in_window == 4


def test_a_chunk_without_error_still_scores_torques() -> None:
    accumulator = MetricsAccumulator([(0.0, 1.0)], links=1, dt=1.0)
    accumulator.add(np.arange(2.0), None, np.array([[[2.0], [-3.0]]]), [2])
    metrics = accumulator.metrics(0, steps_planned=2)
    assert metrics.peak_torque_nm == [3.0]
    assert metrics.samples_in_window == 0


def test_error_span_reaches_back_before_a_push() -> None:
    accumulator = MetricsAccumulator([(3.0, 4.0), (3.0, 4.0)], 1, 0.1, [None, (2.0, 2.5)])
    t = np.array([1.4, 1.5, 2.9, 3.0])
    assert accumulator.error_span(t).tolist() == [False, True, True, True]
    assert accumulator.in_window(t).tolist() == [[False, False, False, True]] * 2


DT_PUSH = 0.25  # s


def test_the_push_spans_end_exactly_a_tenth_of_a_step_out() -> None:
    # Each span of a push is closed at both ends, widened by 0.1 dt: a sample exactly there counts.
    dt, start, end = 0.1, 2.0, 2.5
    accumulator = MetricsAccumulator([(0.0, 9.0)], 1, dt, [(start, end)])
    edge = start - 0.5 - 0.1 * dt  # PRE_PUSH_S before the push, less the slack
    # a window that starts after the edge, so that only the push asks for the error there
    span = MetricsAccumulator([(4.0, 9.0)], 1, dt, [(start, end)])
    assert span.error_span(np.array([edge - dt, edge, start])).tolist() == [False, True, True]
    slack = 0.1 * dt
    t = np.array([start - 0.5 - slack, start - slack, end + slack])
    error = np.zeros((1, 3, 2))
    error[0, :, 0] = [1e-3, 7e-3, 5e-3]  # before the push; at its start; at its end
    accumulator.add(t, error, np.zeros((1, 3, 1)), [3])
    push = accumulator.metrics(0, steps_planned=3).push
    assert push is not None
    assert push.baseline_error_mm == pytest.approx(1.0)
    assert push.peak_error_mm == pytest.approx(7.0)
    late = MetricsAccumulator([(0.0, 9.0)], 1, dt, [(start, end)])
    late.add(t[2:], error[:, 2:], np.zeros((1, 1, 1)), [1])
    assert late.push_metrics(0, 9.0) is not None
    assert late.push_metrics(0, 9.0).peak_error_mm == pytest.approx(5.0)  # type: ignore[union-attr]


def push_case(before: list[float], after: list[float], start: float = 0.0) -> PushMetrics:
    """Error norms (along x) of a run at 0.25 s pushed over [2, 3] s.

    ``before``: t = 0 .. 1.75 (8 values); the push: 1 at t = 2, 5 at 2.5, 4 elsewhere;
    ``after``: t = 3.25 on. ``start``: the metric window's start [s].
    """
    during = [1.0, 4.0, 5.0, 4.0, 4.0]  # t = 2.0 .. 3.0
    norms = [*before, *during, *after]
    t = np.arange(len(norms)) * DT_PUSH
    error = np.zeros((1, len(t), 2))
    error[0, :, 0] = norms
    accumulator = MetricsAccumulator([(start, 99.0)], 1, DT_PUSH, [(2.0, 3.0)])
    for first in range(0, len(t), 3):  # three steps a chunk
        rows = slice(first, first + 3)
        count = len(t[rows])
        accumulator.add(t[rows], error[:, rows], np.zeros((1, count, 1)), [count])
    push = accumulator.metrics(0, steps_planned=len(t)).push
    assert push is not None
    return push


QUIET = [9.0, 9.0, 9.0, 9.0, 9.0, 9.0, 1.0, 0.8]  # only t = 1.5 and 1.75 are PRE_PUSH_S before


def test_push_baseline_peak_and_recovery_by_hand() -> None:
    #                   t = 3.25 3.5  3.75 4.0  4.25 4.5  4.75
    push = push_case(QUIET, [2.5, 1.5, 2.1, 1.0, 1.0, 1.0, 1.0])
    assert push.window_s == (2.0, 3.0)
    assert push.baseline_error_mm == pytest.approx(1e3)  # max over [1.5, 2) s
    assert push.peak_error_mm == pytest.approx(5e3)  # over [2, 3] s
    # beyond 2 x baseline last at t = 3.75: recovered one step later, 1.0 s after the push
    assert push.recovery_s == pytest.approx(1.0)


def test_push_baseline_starts_no_earlier_than_the_window() -> None:
    push = push_case(QUIET, [1.0, 1.0, 1.0, 1.0], start=1.75)
    assert push.baseline_error_mm == pytest.approx(800.0)
    assert push.recovery_s == 0.0  # never beyond 2 x baseline after the push


def test_a_push_not_recovered_by_the_end_has_no_recovery_time() -> None:
    assert push_case(QUIET, [3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0]).recovery_s is None
    late = push_case(QUIET, [3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 1.0])  # back at 4.75 s, the end
    assert late.recovery_s == pytest.approx(1.75)


def test_metrics_round_trip_through_json() -> None:
    push = PushMetrics((2.0, 2.3), 0.5, 3.0, None)
    metrics = Metrics(
        max_abs_error_mm={"x": 1.5, "y": math.nan},
        rms_error_mm={"x": 0.25, "y": 0.75},
        peak_torque_nm=[0.1, 0.2],
        rms_torque_nm=[0.01, math.nan],
        window_s=(1.0, 5.0),
        samples_in_window=40001,
        diverged=True,
        status="diverged",
        reason="the tip ran away",
        wall_time_s=0.7,
        push=push,
    )
    record = json.loads(json.dumps(metrics.to_json()))
    assert record == {
        "max_abs_error_mm": {"x": 1.5, "y": None},
        "rms_error_mm": {"x": 0.25, "y": 0.75},
        "peak_torque_nm": [0.1, 0.2],
        "rms_torque_nm": [0.01, None],
        "window_s": [1.0, 5.0],
        "samples_in_window": 40001,
        "diverged": True,
        "status": "diverged",
        "reason": "the tip ran away",
        "wall_time_s": 0.7,
        "push": {
            "window_s": [2.0, 2.3],
            "baseline_error_mm": 0.5,
            "peak_error_mm": 3.0,
            "recovery_s": None,
        },
    }
    back = Metrics.from_record(record)
    assert math.isnan(back.max_abs_error_mm["y"]) and math.isnan(back.rms_torque_nm[1])
    assert back.to_json() == metrics.to_json()
    assert back.push == push
    assert "push" not in Metrics.from_record({**record, "push": None}).to_json()
    record["push"] = {**record["push"], "baseline_error_mm": None, "peak_error_mm": None}
    record["push"]["recovery_s"] = 1.5
    record["window_s"] = [None, 5.0]
    back = Metrics.from_record(record)
    assert back.push is not None and back.push.recovery_s == 1.5
    assert math.isnan(back.push.baseline_error_mm) and math.isnan(back.push.peak_error_mm)
    assert math.isnan(back.window_s[0]) and back.window_s[1] == 5.0


def test_a_run_that_raised_is_an_error_record() -> None:
    metrics = Metrics.from_record(None, "no such file")
    assert (metrics.status, metrics.reason, metrics.diverged) == ("error", "no such file", False)
    assert metrics.samples_in_window == 0 and metrics.wall_time_s == 0.0
    for axes in (metrics.max_abs_error_mm, metrics.rms_error_mm):
        assert set(axes) == {"x", "y"} and all(math.isnan(v) for v in axes.values())
    assert len(metrics.peak_torque_nm) == len(metrics.rms_torque_nm) == 1
    assert math.isnan(metrics.peak_torque_nm[0]) and math.isnan(metrics.rms_torque_nm[0])
    assert all(math.isnan(v) for v in metrics.window_s) and metrics.push is None
    assert Metrics.from_record(None).reason == ""
