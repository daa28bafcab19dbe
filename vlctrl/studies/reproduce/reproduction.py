"""`Reproduction`: everything a reproduction measured, and the questions its report asks of it.

The report (`vlctrl.studies.reproduce.report`) reads a `Reproduction` only:
its lookups by typed key (`Reproduction.case_result`, `Reproduction.select`,
`Reproduction.recorded_run`) and the derived views (`FloorResult`,
`Consistency`, ranges and largest errors). ``analysis.json`` is
`Reproduction.analysis_json`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from vlctrl.scenario import paper
from vlctrl.scenario.specs import Gains
from vlctrl.studies.reproduce.analysis_results import AnalysisResult
from vlctrl.studies.reproduce.cases import Case, CaseKey, ReproduceSettings
from vlctrl.studies.reproduce.plan import RecordedKey
from vlctrl.studies.reproduce.results import (
    AXES,
    XY,
    CaseResult,
    RecordedRun,
    Sweep,
    largest,
    ratio,
)

__all__ = ["Consistency", "FloorResult", "Reproduction", "WallTime"]


@dataclass(frozen=True)
class FloorResult:
    """The velocity-only PI's error floor on one case and axis (report section 5).

    Attributes:
        case: The case.
        axis: ``x`` or ``y``.
        reference_velocity_m_s: v_ref(0) on the axis [m/s].
        dt_s: The tuned run's control step [s] (NaN: the run failed).
        mean_error_mm: Mean error of the tuned run over the window [mm].
        mean_error_half_dt_mm: The same at dt/2 [mm].
    """

    case: Case
    axis: str
    reference_velocity_m_s: float
    dt_s: float
    mean_error_mm: float
    mean_error_half_dt_mm: float

    @property
    def predicted_offset_mm(self) -> float:
        """-(dt/2) v_ref(0) [mm]."""
        return -self.dt_s / 2 * self.reference_velocity_m_s * 1e3 + 0.0  # + 0.0: no "-0"

    @property
    def halving_ratio(self) -> float:
        """Mean error at dt over mean error at dt/2 [-]."""
        return ratio(self.mean_error_mm, self.mean_error_half_dt_mm)


@dataclass(frozen=True)
class Consistency:
    """Whether runs that should agree do (report section 9).

    Attributes:
        compared: How many metrics of the recorded runs were compared with the table's.
        largest_difference: Their largest relative difference [-].
        sweep_compared: Whether the sweep holds Table III's point.
        sweep_largest_difference: Its largest relative difference of the max errors from
            the table's horizontal runs [-].
    """

    compared: int
    largest_difference: float
    sweep_compared: bool
    sweep_largest_difference: float


def _relative_difference(a: float | None, b: float | None) -> float | None:
    if a is None or b is None:
        return None
    return abs(a - b) / max(abs(b), 1e-300)


@dataclass(frozen=True)
class WallTime:
    """Where the time went [s].

    Attributes:
        table_and_sweep_s: The table and the sweep through run_many.
        recorded_and_analysis_s: The recorded runs and the analysis alongside.
        total_s: Everything, the writing included.
    """

    table_and_sweep_s: float
    recorded_and_analysis_s: float
    total_s: float

    def to_json(self) -> dict[str, float]:
        """``analysis.json``'s ``wall_time_s``."""
        return {
            "table_and_sweep": self.table_and_sweep_s,
            "recorded_and_analysis": self.recorded_and_analysis_s,
            "total": self.total_s,
        }


@dataclass(frozen=True)
class Reproduction:
    """Everything a reproduction measured.

    Attributes:
        settings: What was asked for.
        cases: The table, case x plane x gain set.
        sweep: The Kp x Ki grid.
        recorded: The recorded runs, in the order they were planned.
        analysis: The linearised loop, gravity and errata.
        wall_time: Where the time went.
        versions: Of vlctrl, MuJoCo and numpy.
        cpu_count: Cores of the machine.
        command: The command line that ran it.
    """

    settings: ReproduceSettings
    cases: tuple[CaseResult, ...]
    sweep: Sweep
    recorded: tuple[RecordedRun, ...]
    analysis: AnalysisResult
    wall_time: WallTime
    versions: Mapping[str, str]
    cpu_count: int | None
    command: str

    # -- lookups

    def case_result(self, key: CaseKey) -> CaseResult:
        """The table's run ``key``."""
        for result in self.cases:
            if result.key == key:
                return result
        raise KeyError(key)

    def select(self, **axes: str) -> tuple[CaseResult, ...]:
        """The table's runs whose key has the given values, e.g. ``plane="vertical"``."""
        return tuple(
            result
            for result in self.cases
            if all(getattr(result.key, name) == value for name, value in axes.items())
        )

    def recorded_run(self, key: RecordedKey) -> RecordedRun | None:
        """The recorded run ``key``, None if none was planned."""
        for run in self.recorded:
            if run.key == key:
                return run
        return None

    # -- what the numbers say

    def gains_of(self, gain_set: str) -> Gains:
        """The gains the table ran ``gain_set`` with."""
        return self.select(gain_set=gain_set)[0].gains

    def trajectory_parameters(self) -> dict[str, Mapping[str, Any]]:
        """Each case's reference parameters, from its horizontal runs."""
        return {r.key.case: r.trajectory_parameters or {} for r in self.select(plane="horizontal")}

    def stated_ratio_range(self, plane: str, gain_set: str) -> tuple[float, float] | None:
        """Smallest and largest max |e| / stated error over the cases and axes [-]."""
        ratios = [
            r.stated_ratio(axis)
            for r in self.select(plane=plane, gain_set=gain_set)
            for axis in AXES
        ]
        finite = [v for v in ratios if math.isfinite(v)]
        return (min(finite), max(finite)) if finite else None

    def peak_torque_range(self, gain_set: str) -> tuple[float, float] | None:
        """Smallest and largest peak joint torque of ``gain_set``'s runs [N m]."""
        peaks = [
            peak for r in self.select(gain_set=gain_set) if (peak := r.peak_torque) is not None
        ]
        return (min(peaks), max(peaks)) if peaks else None

    def largest_error_mm(self, plane: str, gain_set: str) -> float:
        """The largest max |e| of the cases in ``plane`` with ``gain_set`` [mm] (NaN: none)."""
        return largest(
            value
            for r in self.select(plane=plane, gain_set=gain_set)
            for value in (r.max_abs_error_mm.x, r.max_abs_error_mm.y)
        )

    def start_up_floor_mm(self, case: str) -> XY:
        """(dt/2) |v_ref(0)| per axis [mm]: the velocity-only PI's floor (section 5)."""
        dt = self.select(case=case)[0].dt_s
        vx, vy = self.analysis.reference_velocity_at_0_m_s[case]
        return XY(dt / 2 * abs(vx) * 1e3, dt / 2 * abs(vy) * 1e3)

    def case_dt_s(self, case: str) -> float:
        """The control step of ``case``'s runs [s]."""
        return self.select(case=case)[0].dt_s

    def floor(self) -> tuple[FloorResult, ...]:
        """The error floor per case and axis, from the tuned runs at dt and dt/2."""
        rows = []
        for result in self.select(plane="horizontal", gain_set="tuned"):
            full = self.recorded_run(RecordedKey(result.key))
            half = self.recorded_run(RecordedKey(result.key, half_dt=True))
            velocity = self.analysis.reference_velocity_at_0_m_s[result.key.case]
            for k, axis in enumerate(AXES):
                rows.append(
                    FloorResult(
                        case=result.case,
                        axis=axis,
                        reference_velocity_m_s=velocity[k],
                        dt_s=_measured(full.dt_s if full else None),
                        mean_error_mm=_mean(full, axis),
                        mean_error_half_dt_mm=_mean(half, axis),
                    )
                )
        return tuple(rows)

    def drift_rate(self, key: RecordedKey) -> float:
        """The fastest joint's drift rate in recorded run ``key`` [rad/s] (NaN: not measured)."""
        run = self.recorded_run(key)
        if run is None or run.drift is None:
            return math.nan
        return run.drift.largest_rate_rad_s

    def recorded_error_mm(self, key: RecordedKey) -> float:
        """max(max |e| x, max |e| y) of recorded run ``key`` [mm] (NaN: not measured)."""
        run = self.recorded_run(key)
        return math.nan if run is None else run.largest_max_error_mm

    def consistency(self) -> Consistency:
        """The recorded runs against the table's, and the sweep's Table III point against it."""
        largest, compared = 0.0, 0
        for result in self.cases:
            run = self.recorded_run(RecordedKey(result.key))
            if run is None or run.record is None or not result.completed:
                continue
            for mine, theirs in (
                (run.max_abs_error_mm, result.max_abs_error_mm),
                (run.rms_error_mm, result.rms_error_mm),
            ):
                for axis in AXES:
                    difference = _relative_difference(mine[axis], theirs[axis])
                    if difference is not None:
                        largest = max(largest, difference)
                        compared += 1
        table3 = [
            cell for cell in self.sweep.cells if (cell.key.kp, cell.key.ki) == (paper.KP, paper.KI)
        ]
        sweep_largest = 0.0
        for cell in table3:
            table = self.case_result(CaseKey(cell.key.case, "horizontal", "paper"))
            for axis in AXES:
                difference = _relative_difference(
                    cell.max_abs_error_mm[axis], table.max_abs_error_mm[axis]
                )
                if difference is not None:
                    sweep_largest = max(sweep_largest, difference)
        return Consistency(compared, largest, bool(table3), sweep_largest)

    # -- the JSON products

    def analysis_json(self) -> dict[str, Any]:
        """``analysis.json`` (before `vlctrl.results.outputs.json_safe`)."""
        return {
            "settings": self.settings.to_json(),
            "analysis": self.analysis.to_json(),
            "recorded": {run.name: run.to_json() for run in self.recorded},
            "recorded_records": {
                run.name: None if run.record is None else dict(run.record) for run in self.recorded
            },
            "wall_time_s": self.wall_time.to_json(),
            "versions": dict(self.versions),
            "cpu_count": self.cpu_count,
            "command": self.command,
        }


def _measured(value: float | None) -> float:
    return math.nan if value is None else value


def _mean(run: RecordedRun | None, axis: str) -> float:
    if run is None or run.mean_error_mm is None:
        return math.nan
    return _measured(run.mean_error_mm[axis])
