"""One run from a scenario to its metrics: the headline numbers as checks, and the pipeline.

The pipeline's stages: `vlctrl.sim` steps and records (a batch hands its
chunks to the sink it is given), `vlctrl.pipeline.runs` scores.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import pytest
from helpers import short_scenario

from vlctrl.pipeline.runs import RunResult, run_batch, run_scenario
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.recording import CHUNK_STEPS, Chunk
from vlctrl.sim.batch import step_batch
from vlctrl.sim.runner import Prepared, prepare, run_prepared


@pytest.fixture(scope="module")
def circle_runs() -> dict[str, RunResult]:
    runs: dict[str, RunResult] = {}
    for gains in ("paper", "tuned"):
        scenario = scenario_from_mapping(
            {"controller": {"gains": gains}, "sim": {"duration": 2.0, "window": [1.0]}}
        )
        runs[gains] = run_scenario(scenario)
    return runs


def test_table_iii_gains_track_the_circle_only_to_millimetres(
    circle_runs: dict[str, RunResult],
) -> None:
    metrics = circle_runs["paper"].metrics
    assert not metrics.diverged
    # The paper reports 0.0033 / 0.0035 mm; Table III's gains give three orders more on this arm.
    # Measured over [1, 2] s: max 10.65 / 10.40 mm, RMS 6.37 / 6.59 mm; bounds 1.5x either way.
    for axis in ("x", "y"):
        assert 6.9 < metrics.max_abs_error_mm[axis] < 16.0
        assert 4.2 < metrics.rms_error_mm[axis] < 9.9


def test_tuned_gains_track_the_circle_to_micrometres(circle_runs: dict[str, RunResult]) -> None:
    metrics = circle_runs["tuned"].metrics
    assert not metrics.diverged
    # Measured over [1, 2] s: RMS x 0.000248 mm, y 0.00585 mm (the (dt/2)|v_ref(0)| floor on y).
    assert 0.000165 < metrics.rms_error_mm["x"] < 0.00037
    assert 0.0039 < metrics.rms_error_mm["y"] < 0.0088
    # the tuning rule's torque budget; measured peak 0.891 N m
    assert 0.6 < max(metrics.peak_torque_nm) <= 1.0


def test_redundant_joint_moves_in_the_null_space() -> None:
    result = run_scenario(short_scenario(controller={"gains": "tuned"}, sim={"duration": 1.0}))
    q = result.recording.q
    # joint 3 swings well beyond the tip motion's need of it: measured 0.234 rad
    assert 0.16 < np.ptp(q[:, 2]) < 0.35


@pytest.mark.parametrize("links", [5, 8])
@pytest.mark.parametrize("reduction", ["real-virtual", "virtual-virtual"])
def test_n_link_arms_run_under_both_reductions(links: int, reduction: str) -> None:
    result = run_scenario(
        short_scenario(arm={"links": links}, controller={"reduction": reduction, "gains": "tuned"})
    )
    assert result.metrics.status == "completed"
    # measured 0.00491-0.00496 mm (y, the start-up floor) for 5 and 8 links, both reductions
    assert 0.0033 < max(result.metrics.rms_error_mm.values()) < 0.0075


class _KeptChunks:
    """A sink that keeps copies of every chunk it is handed."""

    def __init__(self) -> None:
        self.chunks: list[Chunk] = []

    def add(self, chunk: Chunk) -> None:
        self.chunks.append(
            Chunk(
                first=chunk.first,
                t=chunk.t.copy(),
                q=chunk.q.copy(),
                tau=chunk.tau.copy(),
                tip=None if chunk.tip is None else chunk.tip.copy(),
                valid_rows=chunk.valid_rows.copy(),
            )
        )


def test_a_batch_hands_each_chunk_to_its_sink_as_the_single_runs_record_it() -> None:
    """sim steps and records, the sink scores: the chunks are the single runs' rows, in order."""
    scenarios = [
        short_scenario(sim={"duration": 0.25, "window": [0.05]}, controller={"gains": gains})
        for gains in ("paper", "tuned")
    ]
    steps = scenarios[0].sim.steps
    assert steps > 2 * CHUNK_STEPS  # several chunks, the last a short one
    sinks: list[_KeptChunks] = []

    def make_sink(prepared: Sequence[Prepared]) -> _KeptChunks:
        assert [p.scenario for p in prepared] == scenarios
        sinks.append(_KeptChunks())
        return sinks[-1]

    runs = step_batch([prepare(s) for s in scenarios], make_sink)
    assert [(r.mode, r.status, r.sink, r.row) for r in runs] == [
        ("batched", "completed", sinks[0], 0),
        ("batched", "completed", sinks[0], 1),
    ]
    (sink,) = sinks
    assert [c.first for c in sink.chunks] == list(range(0, steps, CHUNK_STEPS))
    for b, scenario in enumerate(scenarios):
        alone = run_prepared(prepare(scenario))
        for name in ("t", "q", "tau"):
            rows = [getattr(c, name) if name == "t" else getattr(c, name)[b] for c in sink.chunks]
            np.testing.assert_array_equal(np.concatenate(rows), getattr(alone, name), err_msg=name)
        assert all(int(c.valid_rows[b]) == c.t.shape[0] for c in sink.chunks)
    # and the pipeline's sink, the metrics accumulator, scores them as a single run is scored
    for scored, scenario in zip(run_batch([prepare(s) for s in scenarios]), scenarios, strict=True):
        single = run_scenario(scenario).metrics
        assert replace(scored.metrics, wall_time_s=0.0) == replace(single, wall_time_s=0.0)


def test_a_batch_without_a_sink_steps_and_keeps_no_scores() -> None:
    scenario = short_scenario(sim={"duration": 0.01, "window": [0.0]})
    (run,) = step_batch([prepare(scenario)])
    assert (run.mode, run.status, run.sink, run.recording) == ("batched", "completed", None, None)
