"""Running a bench plan: the records, the Coriolis study, and the files of the output folder.

`run_bench` runs the scenarios through `vlctrl.studies.sweep.run_many`, one
controller at a time, and rewrites ``results.json`` and ``results.md`` after
each, so an interrupted bench leaves readable results of what it finished. A
run that diverges or fails is a row that says so; it does not stop the others.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import tomli_w

from vlctrl.pipeline.runs import prepare, run_scenario
from vlctrl.results.outputs import atomic_write_json, atomic_write_text
from vlctrl.results.records import versions
from vlctrl.results.store import STORE_FILE, write_store
from vlctrl.studies.bench.matrix import ARMS, BenchMatrix, matrix_to_mapping
from vlctrl.studies.bench.plan import BenchPlan, Cell, cell_scenario, not_applicable
from vlctrl.studies.bench.report import render_results
from vlctrl.studies.bench_figures import FIGURE_FILES, write_bench_figures
from vlctrl.studies.bench_tables import NOMINAL
from vlctrl.studies.coriolis import SpeedPoint, reference_point, run_share
from vlctrl.studies.sweep import SweepResult, run_many

__all__ = ["PRODUCTS", "BenchRun", "coriolis_study", "run_bench"]


def _record(cell: Cell, result: SweepResult) -> dict[str, Any]:
    bench = {
        "arm": cell.arm,
        "gain_set": cell.gain_set,
        "condition": cell.condition,
        "speed_rad_s": cell.speed,
    }
    if result.record is not None:
        return {**result.record, "bench": bench}
    scenario = result.scenario
    return {
        "scenario": scenario.name,
        "controller": cell.controller,
        "trajectory": cell.trajectory,
        "links": scenario.arm.links,
        "lengths_m": list(scenario.arm.lengths),
        "plane": scenario.arm.plane,
        "gains": {
            "kp": scenario.controller.gains.kp,
            "ki": scenario.controller.gains.ki,
            "name": scenario.controller.gains.name,
        },
        "status": "error",
        "diverged": False,
        "error": result.error,
        "bench": bench,
        "versions": versions(),
    }


@dataclass
class BenchRun:
    """What `run_bench` produced: the records (in plan order) and how long it took.

    Attributes:
        coriolis: Per trajectory of the speed sweep on the 3-link arm, the
            Coriolis share at each speed (`vlctrl.studies.coriolis.SpeedPoint`),
            empty if the matrix has no speed sweep there or it has not run yet.
    """

    plan: BenchPlan
    records: list[dict[str, Any]]
    wall_time_s: float
    complete: bool
    executor: str
    workers: int | None
    coriolis: dict[str, list[SpeedPoint]] = field(default_factory=dict)


def run_bench(
    bench_plan: BenchPlan,
    out: Path,
    *,
    executor: str = "local",
    workers: int | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    command: str = "vlctrl bench",
) -> BenchRun:
    """Run the plan's scenarios, writing results.json and results.md after each controller.

    At the end (or when interrupted) it also writes the figures
    (`vlctrl.studies.bench_figures`) and, if the matrix sweeps speed on the
    3-link arm, the Coriolis shares (`coriolis_study`) to coriolis.json.
    """
    runs = bench_plan.runs
    records: dict[int, dict[str, Any]] = {}
    total = len(runs)
    start = time.perf_counter()
    state = BenchRun(bench_plan, [], 0.0, False, executor, workers)
    done_before = 0
    try:
        for controller in bench_plan.matrix.controllers:
            group = [i for i, c in enumerate(runs) if c.controller == controller]
            if not group:
                continue
            # Longest runs first, so the pool's tail is short.
            group.sort(key=lambda i: -_cost(runs[i]))

            def tick(
                done: int, _total: int, _offset: int = done_before, _c: str = controller
            ) -> None:
                if progress:
                    progress(_offset + done, total, _c)

            results = run_many(
                [s for i in group if (s := runs[i].scenario) is not None],
                executor=executor,
                workers=workers,
                progress=tick,
            )
            for i, result in zip(group, results, strict=True):
                records[i] = _record(runs[i], result)
            done_before += len(group)
            state.records = [records[i] for i in sorted(records)]
            state.wall_time_s = time.perf_counter() - start
            _write(out, state, command)
        state.coriolis = coriolis_study(bench_plan.matrix)
        state.complete = True
    finally:
        state.records = [records[i] for i in sorted(records)]
        state.wall_time_s = time.perf_counter() - start
        _write(out, state, command, final=True)
    return state


def _cost(cell: Cell) -> float:
    scenario = cell.scenario
    if scenario is None:
        return 0.0
    return scenario.sim.steps * (scenario.arm.links + 2)


def coriolis_study(matrix: BenchMatrix) -> dict[str, list[SpeedPoint]]:
    """The Coriolis share at every speed of the matrix, per sweep trajectory, on the 3-link arm.

    Along each reference (`vlctrl.studies.coriolis.reference_point`) and along
    single runs of the virtual-link controller with each of the matrix's gain
    sets (its applied torque; `vlctrl.studies.coriolis.run_share`), over the
    matrix's window. Empty unless the matrix has two speeds or more and runs
    the 3-link arm's sweeps.
    """
    arm = "3-paper"
    if (
        len(matrix.speeds) < 2
        or arm not in matrix.arms
        or (matrix.sweep_arms is not None and arm not in matrix.sweep_arms)
    ):
        return {}
    trajectories = [
        t
        for t in matrix.trajectories
        if matrix.sweep_trajectories is None or t in matrix.sweep_trajectories
    ]
    gain_sets = [
        g
        for g in matrix.gain_sets
        if "virtual-link" in matrix.controllers and not not_applicable("virtual-link", g)
    ]
    out: dict[str, list[SpeedPoint]] = {}
    for trajectory in trajectories:
        points = []
        for speed in sorted(matrix.speeds):
            base = cell_scenario(
                matrix, "virtual-link", trajectory, ARMS[arm], "tuned", NOMINAL, speed
            )
            window = base.sim.resolved_window()
            prepared = prepare(base)
            point = reference_point(base.arm, prepared.reference, speed, window)
            shares = {}
            for gain_set in gain_sets:
                scenario = cell_scenario(
                    matrix, "virtual-link", trajectory, ARMS[arm], gain_set, NOMINAL, speed
                )
                result = run_scenario(scenario)
                recording = result.recording
                if recording.status != "completed":
                    continue
                shares[gain_set] = run_share(
                    scenario.arm, recording.t, recording.q, recording.qd, recording.tau, window
                )
            points.append(replace(point, run_shares=shares))
        out[trajectory] = points
    return out


PRODUCTS = (
    "results.json",
    STORE_FILE,
    "results.md",
    "matrix.toml",
    "coriolis.json",
    *FIGURE_FILES,
)  # every file a bench may write in its output directory


def _write(out: Path, state: BenchRun, command: str, *, final: bool = False) -> None:
    atomic_write_json(out / "results.json", state.records)
    if final:
        write_store(state.records, out, extra={"store.command": command})
        write_bench_figures(out, state.records, state.plan.matrix.conditions)
        if state.coriolis:
            atomic_write_json(
                out / "coriolis.json",
                {t: [p.to_json() for p in points] for t, points in state.coriolis.items()},
            )
    atomic_write_text(out / "results.md", render_results(state, command=command))
    atomic_write_text(
        out / "matrix.toml",
        "# The bench matrix of this run; `vlctrl bench --config THIS_FILE` repeats it.\n"
        + tomli_w.dumps(matrix_to_mapping(state.plan.matrix)),
    )
