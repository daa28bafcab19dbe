"""What the paper's controller does on the paper's arm: the headline numbers, as checks."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import short_scenario

from vlctrl.pipeline.runs import RunResult, run_scenario
from vlctrl.pipeline.scenarios import scenario_from_mapping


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
