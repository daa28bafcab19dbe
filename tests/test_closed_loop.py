"""The closed loop: determinism, divergence, interruption, recorders, substeps, metrics windows."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import pytest
from helpers import short_scenario

from vlctrl.control.base import Controller, FloatArray
from vlctrl.pipeline.runs import run_batch, run_scenario
from vlctrl.results.metrics import compute_metrics, window_mask
from vlctrl.sim.loop import ListRecorder, Recording, Sample, run_closed_loop
from vlctrl.sim.runner import prepare, run_prepared


@pytest.mark.parametrize("compiled", [True, False])
def test_same_inputs_same_numbers(compiled: bool) -> None:
    scenario = short_scenario()
    runs = []
    for _ in range(2):
        prepared = prepare(scenario)
        runs.append(
            run_closed_loop(
                prepared.model,
                prepared.controller,
                1500,
                reference=prepared.reference,
                compiled=compiled,
            )
        )
    np.testing.assert_array_equal(runs[0].q, runs[1].q)
    np.testing.assert_array_equal(runs[0].tau, runs[1].tau)


@pytest.mark.parametrize("compiled", [True, False])
def test_recorders_see_every_stride_and_the_final_recording(compiled: bool) -> None:
    prepared = prepare(short_scenario())
    recorder = ListRecorder(every=250)
    recording = run_closed_loop(
        prepared.model,
        prepared.controller,
        1000,
        reference=prepared.reference,
        recorders=[recorder],
        compiled=compiled,
    )
    assert [s.step for s in recorder.samples] == [0, 250, 500, 750]
    assert recorder.finished is recording
    for sample in recorder.samples:
        np.testing.assert_array_equal(sample.q, recording.q[sample.step])
        np.testing.assert_array_equal(sample.tau, recording.tau[sample.step])
        assert set(sample.diagnostics) == {"force", "integral", "virtual_lengths", "virtual_angles"}


def test_diagnostics_agree_between_loops() -> None:
    prepared = prepare(short_scenario())
    taken = []
    for compiled in (True, False):
        recorder = ListRecorder(every=400)
        run_closed_loop(
            prepared.model,
            prepared.controller,
            1200,
            reference=prepared.reference,
            recorders=[recorder],
            compiled=compiled,
        )
        taken.append(recorder.samples)
    for fast, slow in zip(*taken, strict=True):
        for name in fast.diagnostics:
            np.testing.assert_allclose(
                fast.diagnostics[name], slow.diagnostics[name], rtol=1e-9, atol=1e-15
            )


@pytest.mark.parametrize("compiled", [True, False])
def test_divergence_stops_the_run_and_is_reported(compiled: bool) -> None:
    prepared = prepare(short_scenario(controller={"gains": {"kp": 1e6, "ki": 0.0}}))
    recording = run_closed_loop(
        prepared.model, prepared.controller, 5000, reference=prepared.reference, compiled=compiled
    )
    assert recording.status == "diverged" and recording.diverged
    assert 0 < recording.steps < 5000
    assert "t = " in recording.reason
    assert np.all(np.isfinite(recording.q))


class TurnsNonFinite(Controller):
    """A Python controller whose torque is NaN from its call ``after + 1`` on."""

    name = "turns-non-finite"

    def __init__(self, after: int) -> None:
        self.after = after
        self.calls = 0

    def reset(self, q: FloatArray, qd: FloatArray) -> None:
        self.calls = 0

    def torques(self, t: float, q: FloatArray, qd: FloatArray) -> FloatArray:
        self.calls += 1
        return np.full(np.shape(q), np.nan if self.calls > self.after else 1e-4)


def test_the_python_loop_stops_an_arm_on_its_controllers_non_finite_torque() -> None:
    # the row is judged before MuJoCo sees it: stopped at row 50 for the torque, not a row later
    # for MuJoCo's warning about the ctrl; in a batch, alone and without disturbing the others
    sim = {"duration": 0.02, "window": [0.01]}
    single = run_prepared(prepare(short_scenario(sim=sim), controller=TurnsNonFinite(50)))
    assert (single.status, single.steps) == ("diverged", 50)
    assert single.reason == "controller returned a non-finite torque at t = 0.0050 s"
    runs = run_batch(
        [
            prepare(short_scenario(sim=sim), controller=TurnsNonFinite(50)),
            prepare(short_scenario(sim=sim), controller=TurnsNonFinite(10**9)),
        ]
    )
    (alone,) = run_batch([prepare(short_scenario(sim=sim), controller=TurnsNonFinite(10**9))])
    assert [run.mode for run in runs] == ["batched", "batched"]
    assert runs[0].metrics.reason == single.reason
    assert alone.metrics.status == "completed"
    assert dataclasses.replace(runs[1].metrics, wall_time_s=0) == dataclasses.replace(
        alone.metrics, wall_time_s=0
    )


@dataclass
class Exploding:
    """A recorder that raises part way through the run."""

    at_step: int
    every: int = 100
    finished: Recording | None = None
    seen: list[int] = field(default_factory=list)

    def record(self, sample: Sample) -> None:
        self.seen.append(sample.step)
        if sample.step >= self.at_step:
            raise KeyboardInterrupt

    def finish(self, recording: Recording) -> None:
        self.finished = recording


@pytest.mark.parametrize("compiled", [True, False])
def test_an_interrupted_run_still_finishes_its_recorders(compiled: bool) -> None:
    prepared = prepare(short_scenario())
    recorder = Exploding(at_step=700)
    with pytest.raises(KeyboardInterrupt):
        run_closed_loop(
            prepared.model,
            prepared.controller,
            5000,
            reference=prepared.reference,
            recorders=[recorder],
            compiled=compiled,
        )
    assert recorder.finished is not None
    assert recorder.finished.status == "interrupted"
    assert 700 <= recorder.finished.steps <= 800
    assert np.all(np.isfinite(recorder.finished.q))


def test_substeps_keep_the_control_step_and_refine_the_physics() -> None:
    one = run_scenario(short_scenario(sim={"substeps": 1}))
    two = run_scenario(short_scenario(sim={"substeps": 2}))
    assert two.prepared.model.opt.timestep == pytest.approx(one.prepared.model.opt.timestep / 2)
    assert one.recording.steps == two.recording.steps == 5000
    np.testing.assert_allclose(one.recording.t, two.recording.t)
    # RK4 at 1e-4 s is converged for this arm: halving the physics step changes the joint
    # angles by 6.8e-15 rad
    np.testing.assert_allclose(one.recording.q, two.recording.q, rtol=0, atol=2e-14)


def test_window_and_metrics_by_hand() -> None:
    result = run_scenario(short_scenario(sim={"window": [0.2, 0.4]}))
    mask = window_mask(result.recording.t, (0.2, 0.4), result.recording.dt)
    assert mask.sum() == 2001
    metrics = compute_metrics(
        result.recording,
        result.prepared.scenario.arm.lengths,
        result.prepared.reference,
        (0.2, 0.4),
    )
    assert metrics.samples_in_window == 2001
    peak = np.abs(result.recording.tau).max(axis=0)
    np.testing.assert_allclose(metrics.peak_torque_nm, peak)
