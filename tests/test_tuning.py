"""The tuned gain set is what the documented tuning procedure gives (re-run here)."""

from __future__ import annotations

from vlctrl.scenario.gains import TUNED_GAINS
from vlctrl.studies.tuning import TuningRule, format_table, tune


def test_stored_tuned_gains_are_the_procedures_result() -> None:
    result = tune("virtual-link")
    assert result.best is not None
    stored = TUNED_GAINS["virtual-link"]
    assert (result.best.gains.kp, result.best.gains.ki) == (stored.kp, stored.ki)
    assert result.best.peak_torque_nm <= TuningRule().torque_limit_nm
    assert result.margin_checked[-1].metrics.status == "completed"
    assert "(chosen)" in format_table(result)
