"""What the paper's controller does on the paper's arm: the headline numbers, as checks."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import short_scenario

from vlctrl.scenario.loading import scenario_from_mapping
from vlctrl.sim.runner import RunResult, run_scenario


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
    assert min(metrics.max_abs_error_mm.values()) > 1.0
    assert max(metrics.max_abs_error_mm.values()) < 20.0


def test_tuned_gains_track_the_circle_to_micrometres(circle_runs: dict[str, RunResult]) -> None:
    metrics = circle_runs["tuned"].metrics
    assert not metrics.diverged
    assert max(metrics.rms_error_mm.values()) < 0.01
    assert max(metrics.peak_torque_nm) <= 1.0


def test_redundant_joint_moves_in_the_null_space() -> None:
    result = run_scenario(short_scenario(controller={"gains": "tuned"}, sim={"duration": 1.0}))
    q = result.recording.q
    assert np.ptp(q[:, 2]) > 0.05  # joint 3 swings well beyond the tip motion's need of it


@pytest.mark.parametrize("links", [5, 8])
@pytest.mark.parametrize("reduction", ["real-virtual", "virtual-virtual"])
def test_n_link_arms_run_under_both_reductions(links: int, reduction: str) -> None:
    result = run_scenario(
        short_scenario(arm={"links": links}, controller={"reduction": reduction, "gains": "tuned"})
    )
    assert result.metrics.status == "completed"
    assert max(result.metrics.rms_error_mm.values()) < 0.5
