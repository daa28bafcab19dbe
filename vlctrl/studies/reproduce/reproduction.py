"""`Reproduction`: everything a reproduction measured, and the questions its report asks of it.

The report (`vlctrl.studies.reproduce.report`) reads a `Reproduction` only:
its lookups by typed key (`Reproduction.case_result`, `Reproduction.select`,
`Reproduction.recorded_run`, `Reproduction.decomposition`) and the derived
views (`FloorResult`, `Consistency`, ranges and largest errors).
``reproduction.json`` is `Reproduction.reproduction_json`, ``analysis.json``
`Reproduction.analysis_json`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from vlctrl.scenario.specs import Gains
from vlctrl.studies.reproduce.analysis_results import AnalysisResult
from vlctrl.studies.reproduce.cases import (
    PAPER_LEVEL,
    Case,
    CaseKey,
    DecompositionKey,
    ReproduceSettings,
    SweepKey,
    case_by_name,
)
from vlctrl.studies.reproduce.decomposition import Decomposition
from vlctrl.studies.reproduce.plan import RecordedKey
from vlctrl.studies.reproduce.results import (
    AXES,
    XY,
    CaseResult,
    PaperLevelGains,
    RecordedRun,
    Sweep,
    largest,
    ratio,
)

__all__ = ["Consistency", "FloorResult", "Reproduction", "WallTime", "reproduction_json"]


def reproduction_json(
    cases: tuple[CaseResult, ...], paper_level: PaperLevelGains
) -> dict[str, Any]:
    """``reproduction.json``: ``records`` (the table, one per case x plane x gain set x PI)
    and ``paper_level_gains`` (`PaperLevelGains.to_json`)."""
    return {
        "records": [case.to_json() for case in cases],
        "paper_level_gains": paper_level.to_json(),
    }


@dataclass(frozen=True)
class FloorResult:
    """The digital PI's offset from the continuous one on one case and axis (report section 5).

    Attributes:
        case: The case.
        axis: ``x`` or ``y``.
        reference_velocity_m_s: v_ref(0) on the axis [m/s].
        dt_s: The case's control step [s].
        digital_mean_mm: Mean error of the digital PI's tuned run over the window [mm].
        continuous_mean_mm: The continuous PI's [mm].
        offset_mm: The first minus the second [mm].
        offset_half_dt_mm: The same at dt/2 [mm].
    """

    case: Case
    axis: str
    reference_velocity_m_s: float
    dt_s: float
    digital_mean_mm: float
    continuous_mean_mm: float
    offset_mm: float
    offset_half_dt_mm: float

    @property
    def predicted_offset_mm(self) -> float:
        """-(dt/2) v_ref(0) [mm]."""
        return -self.dt_s / 2 * self.reference_velocity_m_s * 1e3 + 0.0  # + 0.0: no "-0"

    @property
    def halving_ratio(self) -> float:
        """The offset at dt over the offset at dt/2 [-]."""
        return ratio(self.offset_mm, self.offset_half_dt_mm)


@dataclass(frozen=True)
class Consistency:
    """Whether runs that should agree do (report section 9).

    Attributes:
        compared: How many metrics of the recorded runs were compared with the table's.
        largest_difference: Their largest relative difference [-].
        sweep_compared: How many of the sweep's max errors were compared with the
            table's horizontal runs (Table III's and the tuned gains are grid points).
        sweep_largest_difference: Their largest relative difference [-].
        single_compared: How many max errors of the decompositions' single runs
            (``tustin``, ``continuous`` at dt) were compared with the batched table's
            and sweep's runs of the same gains.
        single_largest_difference: Their largest relative difference [-].
    """

    compared: int
    largest_difference: float
    sweep_compared: int
    sweep_largest_difference: float
    single_compared: int = 0
    single_largest_difference: float = 0.0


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
        cases: The table, case x plane x gain set x PI.
        sweep: The Kp x Ki grid, per PI.
        paper_level: The continuous sweep's lowest-torque pair meeting the stated errors.
        recorded: The recorded runs, in the order they were planned.
        decompositions: The digital PI's error split by cause, per case and gain set.
        analysis: The linearised loop, gravity and errata.
        wall_time: Where the time went.
        versions: Of vlctrl, MuJoCo and numpy.
        cpu_count: Cores of the machine.
        command: The command line that ran it.
        continuous_reruns: Continuous runs rerun alone after a batch in which one
            stopped early (`vlctrl.studies.reproduce.run.rerun_beside_stopped_continuous`).
    """

    settings: ReproduceSettings
    cases: tuple[CaseResult, ...]
    sweep: Sweep
    paper_level: PaperLevelGains
    recorded: tuple[RecordedRun, ...]
    decompositions: tuple[Decomposition, ...]
    analysis: AnalysisResult
    wall_time: WallTime
    versions: Mapping[str, str]
    cpu_count: int | None
    command: str
    continuous_reruns: int = 0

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

    def decomposition(self, key: DecompositionKey) -> Decomposition | None:
        """The decomposition ``key``, None if none was run."""
        for found in self.decompositions:
            if found.key == key:
                return found
        return None

    def decompositions_of(self, gain_set: str) -> tuple[Decomposition, ...]:
        """The decompositions with ``gain_set`` (``tuned`` or `PAPER_LEVEL`), case by case."""
        return tuple(d for d in self.decompositions if d.key.gain_set == gain_set)

    # -- what the numbers say

    def gains_of(self, gain_set: str) -> Gains:
        """The gains the table ran ``gain_set`` with."""
        return self.select(gain_set=gain_set)[0].gains

    def trajectory_parameters(self) -> dict[str, Mapping[str, Any]]:
        """Each case's reference parameters, from its horizontal runs."""
        return {r.key.case: r.trajectory_parameters or {} for r in self.select(plane="horizontal")}

    def stated_ratio_range(self, plane: str, gain_set: str, pi: str) -> tuple[float, float] | None:
        """Smallest and largest max |e| / stated error over the cases and axes [-]."""
        ratios = [
            r.stated_ratio(axis)
            for r in self.select(plane=plane, gain_set=gain_set, pi=pi)
            for axis in AXES
        ]
        finite = [v for v in ratios if math.isfinite(v)]
        return (min(finite), max(finite)) if finite else None

    def peak_torque_range(self, gain_set: str, pi: str) -> tuple[float, float] | None:
        """Smallest and largest peak joint torque of ``gain_set``'s runs with ``pi`` [N m]."""
        peaks = [
            peak
            for r in self.select(gain_set=gain_set, pi=pi)
            if (peak := r.peak_torque) is not None
        ]
        return (min(peaks), max(peaks)) if peaks else None

    def largest_error_mm(self, plane: str, gain_set: str, pi: str) -> float:
        """The largest max |e| of the cases in ``plane`` with ``gain_set`` and ``pi`` [mm]."""
        return largest(
            value
            for r in self.select(plane=plane, gain_set=gain_set, pi=pi)
            for value in (r.max_abs_error_mm.x, r.max_abs_error_mm.y)
        )

    def meets_stated(self, plane: str, gain_set: str, pi: str) -> tuple[str, ...]:
        """The cases whose max |e| is within the stated error on both axes (completed runs)."""
        return tuple(
            r.key.case
            for r in self.select(plane=plane, gain_set=gain_set, pi=pi)
            if r.completed and all(r.stated_ratio(axis) <= 1.0 for axis in AXES)
        )

    def start_up_floor_mm(self, case: str) -> XY:
        """(dt/2) |v_ref(0)| per axis [mm]: the velocity-only PI's floor (section 5)."""
        dt = self.select(case=case)[0].dt_s
        vx, vy = self.analysis.reference_velocity_at_0_m_s[case]
        return XY(dt / 2 * abs(vx) * 1e3, dt / 2 * abs(vy) * 1e3)

    def case_dt_s(self, case: str) -> float:
        """The control step of ``case``'s runs [s]."""
        return self.select(case=case)[0].dt_s

    def floor(self, gain_set: str = "tuned") -> tuple[FloorResult, ...]:
        """The digital PI's offset from the continuous one per case and axis, at dt and dt/2."""
        rows = []
        for found in self.decompositions_of(gain_set):
            full, half = found.offset_mm(), found.offset_mm(half_dt=True)
            digital, continuous = found.runs.get("tustin"), found.runs.get("continuous")
            for k, axis in enumerate(AXES):
                rows.append(
                    FloorResult(
                        case=case_by_name(found.key.case),
                        axis=axis,
                        reference_velocity_m_s=found.reference_velocity_m_s[k],
                        dt_s=found.dt_s,
                        digital_mean_mm=_measured(digital.error.mean_mm[axis] if digital else None),
                        continuous_mean_mm=_measured(
                            continuous.error.mean_mm[axis] if continuous else None
                        ),
                        offset_mm=_measured(full[axis] if full else None),
                        offset_half_dt_mm=_measured(half[axis] if half else None),
                    )
                )
        return tuple(rows)

    def continuous_step_change(self, gain_set: str) -> float:
        """The largest relative change of the continuous PI's max |e| from dt to dt/2 over the
        cases and axes of the ``gain_set`` decompositions [-] (NaN: not measured)."""
        changes = [
            change
            for found in self.decompositions_of(gain_set)
            for axis in AXES
            if math.isfinite(change := found.continuous_step_change(axis))
        ]
        return max(changes, default=math.nan)

    def paper_level_rerun_difference(self) -> float:
        """Largest relative difference of the paper-level pair's single continuous runs from
        what `paper_level` claims (the batched sweep's) [-] (NaN: nothing to compare)."""
        if not self.paper_level.found:
            return math.nan
        differences = []
        for found in self.decompositions_of(PAPER_LEVEL):
            run = found.runs.get("continuous")
            claimed = self.paper_level.max_abs_error_mm.get(found.key.case)
            if run is None or claimed is None:
                continue
            for axis in AXES:
                difference = _relative_difference(run.error.max_abs_mm[axis], claimed[axis])
                if difference is not None:
                    differences.append(difference)
        return max(differences, default=math.nan)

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
        """The recorded runs against the table's; the sweep's and the decompositions' against both.

        - each recorded run repeats a table run (digital PI): max and RMS errors;
        - the sweep's points at Table III's and the tuned gains repeat the table's
          horizontal runs of the same PI: max errors;
        - the decompositions' single runs (``tustin``, ``continuous`` at dt) repeat
          the batched table's (tuned) or sweep's (paper-level) runs: max errors.
        """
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
        sweep_largest, sweep_compared = 0.0, 0
        for result in self.select(plane="horizontal"):
            key = result.key
            cell = self.sweep.cell(SweepKey(key.case, result.gains.kp, result.gains.ki, key.pi))
            if cell is None or not cell.completed or not result.completed:
                continue
            for axis in AXES:
                difference = _relative_difference(
                    cell.max_abs_error_mm[axis], result.max_abs_error_mm[axis]
                )
                if difference is not None:
                    sweep_largest = max(sweep_largest, difference)
                    sweep_compared += 1
        single_largest, single_compared = 0.0, 0
        for found in self.decompositions:
            for pi in ("tustin", "continuous"):
                single = found.runs.get(pi)
                batched = self._batched_max_error(found, pi)
                if single is None or batched is None or not single.completed:
                    continue
                for axis in AXES:
                    difference = _relative_difference(single.error.max_abs_mm[axis], batched[axis])
                    if difference is not None:
                        single_largest = max(single_largest, difference)
                        single_compared += 1
        return Consistency(
            compared,
            largest,
            sweep_compared,
            sweep_largest,
            single_compared,
            single_largest,
        )

    def _batched_max_error(self, found: Decomposition, pi: str) -> XY | None:
        """The batched run (table or sweep) of a decomposition's run with ``pi``, its max |e|."""
        if found.key.gain_set in {result.key.gain_set for result in self.cases}:
            key = CaseKey(found.key.case, "horizontal", found.key.gain_set, pi)
            result = self.case_result(key)
            return result.max_abs_error_mm if result.completed else None
        cell = self.sweep.cell(SweepKey(found.key.case, found.gains.kp, found.gains.ki, pi))
        return cell.max_abs_error_mm if cell is not None and cell.completed else None

    def reproduction_json(self) -> dict[str, Any]:
        """``reproduction.json`` (`reproduction_json`)."""
        return reproduction_json(self.cases, self.paper_level)

    # -- the JSON products

    def analysis_json(self) -> dict[str, Any]:
        """``analysis.json`` (before `vlctrl.results.outputs.json_safe`)."""
        return {
            "settings": self.settings.to_json(),
            "analysis": self.analysis.to_json(),
            "recorded": {run.name: run.to_json() for run in self.recorded},
            "decompositions": {
                f"{d.key.case}-{d.key.gain_set}": d.to_json() for d in self.decompositions
            },
            "continuous_reruns": self.continuous_reruns,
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
