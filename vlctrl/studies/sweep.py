"""Many runs at once: the scenarios of a benchmark, a gain sweep or a tuning grid.

`run_many` is the one entry point the benchmark, the reproduction and the
tuning use. Each scenario gives one `SweepResult` (its metrics record, or the
error that stopped it), in the order given, whatever executor ran it; a
scenario that fails or diverges is reported in its own result and does not
stop the others.

Scenarios that can share a combined MuJoCo model (`vlctrl.sim.batch.batch_key`:
same link count, integrator, steps and gravity, same controller kind) are
grouped, each group cut into units of at most `vlctrl.sim.batch.max_batch_size`
arms and into at least as many units as the executor runs at once, and each
unit is run as one batch (`vlctrl.pipeline.runs.run_batch`) on an executor
(`vlctrl.studies.executors`). A batched arm's numbers depend only on its scenario,
so the results are the same, bit for bit but for ``wall_time_s``, whatever
the executor, the worker count and the cut; they equal those of single runs
(`run_one`) to rounding.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vlctrl.errors import VlctrlError
from vlctrl.pipeline.runs import run_batch, run_scenario
from vlctrl.results.metrics import Metrics
from vlctrl.results.records import run_record
from vlctrl.scenario.specs import Scenario
from vlctrl.sim.batch import batch_key, max_batch_size
from vlctrl.sim.runner import Prepared, prepare
from vlctrl.studies.executors import EXECUTOR_NAMES, check_executor, open_executor

__all__ = ["EXECUTORS", "SweepResult", "plan_units", "run_many", "run_one", "run_unit"]

EXECUTORS = EXECUTOR_NAMES


@dataclass(frozen=True)
class SweepResult:
    """One scenario's outcome.

    Attributes:
        scenario: What ran.
        record: The metrics record (`vlctrl.results.records.run_record`), or None if it failed.
        error: The one-line error that stopped it, or None.
    """

    scenario: Scenario
    record: dict[str, Any] | None
    error: str | None = None


def run_one(scenario: Scenario) -> SweepResult:
    """Run one scenario alone (no batching), turning a `VlctrlError` into a failed result."""
    try:
        result = run_scenario(scenario)
    except VlctrlError as exc:
        return SweepResult(scenario, None, str(exc))
    return _result(result.prepared, result.metrics)


def _result(prepared: Prepared, metrics: Metrics) -> SweepResult:
    record = run_record(
        prepared.scenario,
        metrics,
        controller_parameters=prepared.controller.parameters(),
        trajectory_parameters=prepared.reference.parameters(),
    )
    return SweepResult(prepared.scenario, record)


def run_unit(scenarios: Sequence[Scenario]) -> list[SweepResult]:
    """Run scenarios sharing a batch key as one batch; a scenario that fails to prepare fails alone.

    This is what an executor's worker runs.
    """
    results: list[SweepResult | None] = []
    prepared: list[Prepared] = []
    for scenario in scenarios:
        try:
            prepared.append(prepare(scenario))
            results.append(None)
        except VlctrlError as exc:
            results.append(SweepResult(scenario, None, str(exc)))
    try:
        runs = iter(run_batch(prepared))
    except VlctrlError:  # they cannot share a model after all: run them one by one
        pairs = zip(results, scenarios, strict=True)
        return [result or run_one(scenario) for result, scenario in pairs]
    out = []
    for result in results:
        if result is None:
            run = next(runs)
            result = _result(run.prepared, run.metrics)
        out.append(result)
    return out


def plan_units(scenarios: Sequence[Scenario], slots: int = 1) -> list[list[int]]:
    """Indices of ``scenarios`` cut into batch units, largest first.

    Each `vlctrl.sim.batch.batch_key` group is cut into pieces of at most
    `vlctrl.sim.batch.max_batch_size` arms, and into at least ``slots`` pieces
    (while it has that many scenarios) so that every worker gets a share.
    """
    groups: dict[tuple[object, ...], list[int]] = {}
    for index, scenario in enumerate(scenarios):
        groups.setdefault(batch_key(scenario), []).append(index)
    units: list[list[int]] = []
    for indices in groups.values():
        cap = max_batch_size(scenarios[indices[0]].arm.links)
        pieces = max(math.ceil(len(indices) / cap), min(slots, len(indices)))
        units.extend(part.tolist() for part in np.array_split(np.asarray(indices), pieces))
    work = [
        len(unit) * scenarios[unit[0]].sim.steps * scenarios[unit[0]].arm.links for unit in units
    ]
    order = sorted(range(len(units)), key=lambda i: -work[i])
    return [units[i] for i in order]


def run_many(
    scenarios: Sequence[Scenario],
    *,
    executor: str = "local",
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[SweepResult]:
    """Run every scenario, batched; results in input order.

    Args:
        scenarios: What to run.
        executor: One of `EXECUTORS`: ``"local"``, a process pool on this
            machine; ``"dask"``, a dask.distributed cluster (see `vlctrl.studies.executors`).
        workers: Worker processes (default: the CPU count); ``local`` with 1
            runs in this process.
        progress: Called with (done, total) each time a unit of scenarios finishes.

    Raises:
        ConfigError: for an unknown executor or an unusable worker count.
    """
    total = len(scenarios)
    check_executor(executor, workers)
    if not total:
        return []
    results: list[SweepResult | None] = [None] * total
    done = 0
    with open_executor(executor, workers, tasks=total) as pool:
        units = plan_units(scenarios, pool.slots)
        batches = [[scenarios[i] for i in unit] for unit in units]
        for unit_index, unit_results in pool.map_unordered(run_unit, batches):
            for index, result in zip(units[unit_index], unit_results, strict=True):
                results[index] = result
            done += len(unit_results)
            if progress:
                progress(done, total)
    return [result for result in results if result is not None]
