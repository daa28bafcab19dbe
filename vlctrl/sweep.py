"""Many runs at once: the scenarios of a benchmark, a gain sweep or a tuning grid.

`run_many` is the one entry point the benchmark, the reproduction and the
tuning use. Each scenario gives one `SweepResult` (its metrics record, or the
error that stopped it), in the order given, whatever executor ran it; a
scenario that fails or diverges is reported in its own result and does not
stop the others.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

from vlctrl.config import Scenario
from vlctrl.errors import VlctrlError
from vlctrl.results import run_record
from vlctrl.runner import run_scenario

__all__ = ["EXECUTORS", "SweepResult", "run_many", "run_one"]

EXECUTORS = ("local",)


@dataclass(frozen=True)
class SweepResult:
    """One scenario's outcome.

    Attributes:
        scenario: What ran.
        record: The metrics record (`vlctrl.results.run_record`), or None if it failed.
        error: The one-line error that stopped it, or None.
    """

    scenario: Scenario
    record: dict[str, Any] | None
    error: str | None = None


def run_one(scenario: Scenario) -> SweepResult:
    """Run one scenario, turning a `VlctrlError` into a failed result."""
    try:
        result = run_scenario(scenario)
    except VlctrlError as exc:
        return SweepResult(scenario, None, str(exc))
    record = run_record(
        scenario,
        result.metrics,
        controller_parameters=result.prepared.controller.parameters(),
        trajectory_parameters=result.prepared.reference.parameters(),
    )
    return SweepResult(scenario, record)


def run_many(
    scenarios: Sequence[Scenario],
    *,
    executor: str = "local",
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[SweepResult]:
    """Run every scenario; results in input order.

    Args:
        scenarios: What to run.
        executor: ``"local"``: a process pool on this machine.
        workers: Processes (default: the CPU count); 1 runs in this process.
        progress: Called with (done, total) after each scenario.
    """
    if executor not in EXECUTORS:
        raise VlctrlError(f"unknown executor {executor!r} (valid: {', '.join(EXECUTORS)})")
    total = len(scenarios)
    workers = workers or os.cpu_count() or 1
    results: list[SweepResult] = []
    if workers == 1 or total <= 1:
        for scenario in scenarios:
            results.append(run_one(scenario))
            if progress:
                progress(len(results), total)
        return results
    with ProcessPoolExecutor(max_workers=min(workers, total)) as pool:
        for result in pool.map(run_one, scenarios):
            results.append(result)
            if progress:
                progress(len(results), total)
    return results
