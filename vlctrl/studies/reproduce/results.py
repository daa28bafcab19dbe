"""What the runs of a reproduction measured, as typed values: the table, the grid, recorded runs.

- `CaseResult`: one run of the table (a record of ``reproduction.json``);
- `SweepCell`, `Sweep`: the Kp x Ki grid (``sweep.json``), per PI;
- `PaperLevelGains` (`select_paper_level_gains`): the continuous sweep's pair of
  lowest peak torque that meets the paper's stated errors on all three cases
  (``reproduction.json``'s ``paper_level_gains``); `FrontierPoint`
  (`Sweep.frontier`): per Kp, the smallest Ki that does;
- `RecordedRun`, `DriftSummary`: a run whose recording was analysed (error
  mean, drift of the joints, figures).

Each ``to_json`` gives the product's keys in the product's order. Errors are
reference minus actual tip, per axis (`XY`); None where nothing was measured.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from vlctrl.scenario.specs import Gains
from vlctrl.studies.reproduce.analysis import DriftResult
from vlctrl.studies.reproduce.cases import (
    CASES,
    PAPER_LEVEL,
    Case,
    CaseKey,
    SweepKey,
    case_by_name,
)
from vlctrl.studies.reproduce.plan import CaseRun, RecordedKey, SweepRun
from vlctrl.studies.sweep import SweepResult

__all__ = [
    "AXES",
    "XY",
    "CaseResult",
    "DriftSummary",
    "FrontierPoint",
    "PaperLevelGains",
    "RecordedRun",
    "Sweep",
    "SweepCell",
    "SweepPair",
    "largest",
    "ratio",
    "select_paper_level_gains",
]

AXES = ("x", "y")


def ratio(a: float | None, b: float | None) -> float:
    """a / b, NaN when either is missing or b is 0."""
    if a is None or b is None or not b:
        return math.nan
    return float(a) / float(b)


def largest(values: Iterable[float | None]) -> float:
    """The largest of the values that were measured, NaN if none was."""
    return max((v for v in values if v is not None), default=math.nan)


@dataclass(frozen=True)
class XY:
    """One value per tip axis [the unit of the field holding it]; None where none was measured.

    Attributes:
        x: Along the base frame's x.
        y: Along its y.
    """

    x: float | None
    y: float | None

    @classmethod
    def from_json(cls, values: Mapping[str, float | None] | None) -> XY:
        """From a record's ``{"x": ..., "y": ...}`` (None: nothing measured)."""
        if values is None:
            return cls(None, None)
        return cls(values["x"], values["y"])

    def __getitem__(self, axis: str) -> float | None:
        if axis == "x":
            return self.x
        if axis == "y":
            return self.y
        raise KeyError(axis)

    def largest(self) -> float:
        """The larger of the measured values (NaN if neither was)."""
        return largest((self.x, self.y))

    def to_json(self) -> dict[str, float | None]:
        """``{"x": ..., "y": ...}``."""
        return {"x": self.x, "y": self.y}


# ---------------------------------------------------------------------------
# The table and the sweep


@dataclass(frozen=True)
class CaseResult:
    """One run of the table: a case in a plane with a gain set and a PI (``reproduction.json``).

    Attributes:
        key: Its case, plane, gain set and PI.
        case: The case.
        gains: The PI gains it ran with (Kp [N s/m], Ki [N/m]).
        max_abs_error_mm: Max |error| over the window [mm].
        rms_error_mm: RMS error over the window [mm].
        peak_torque_nm: Per joint, max |tau| over the whole run [N m] (None: the run failed).
        status: ``completed``, ``diverged``, ... or ``error`` (it could not run).
        reason: Why it stopped early, or the error that stopped it.
        window_s: The window scored [s] (None: the run failed).
        duration_s: Run length [s].
        dt_s: Control step [s].
        trajectory_parameters: The reference's resolved parameters (SI; None: the run failed).
    """

    key: CaseKey
    case: Case
    gains: Gains
    max_abs_error_mm: XY
    rms_error_mm: XY
    peak_torque_nm: tuple[float | None, ...] | None
    status: str
    reason: str | None
    window_s: tuple[float, float] | None
    duration_s: float
    dt_s: float
    trajectory_parameters: Mapping[str, Any] | None

    @classmethod
    def from_sweep_result(cls, run: CaseRun, result: SweepResult) -> CaseResult:
        """The table's record of ``run`` from what `vlctrl.studies.sweep.run_many` returned."""
        record = result.record
        sim = result.scenario.sim
        if record is None:
            return cls(
                key=run.key,
                case=run.case,
                gains=result.scenario.controller.gains,
                max_abs_error_mm=XY(None, None),
                rms_error_mm=XY(None, None),
                peak_torque_nm=None,
                status="error",
                reason=result.error,
                window_s=None,
                duration_s=sim.duration,
                dt_s=sim.dt,
                trajectory_parameters=None,
            )
        start, end = record["window_s"]
        return cls(
            key=run.key,
            case=run.case,
            gains=result.scenario.controller.gains,
            max_abs_error_mm=XY.from_json(record["max_abs_error_mm"]),
            rms_error_mm=XY.from_json(record["rms_error_mm"]),
            peak_torque_nm=tuple(record["peak_torque_nm"]),
            status=record["status"],
            reason=record["reason"],
            window_s=(start, end),
            duration_s=sim.duration,
            dt_s=sim.dt,
            trajectory_parameters=record["trajectory_parameters"],
        )

    @property
    def completed(self) -> bool:
        """Whether the run ran to its end."""
        return self.status == "completed"

    @property
    def stated_error_mm(self) -> XY:
        """The error Section V states for the case [mm]."""
        stated = self.case.stated_error_mm
        return XY(stated["x"], stated["y"])

    def stated_ratio(self, axis: str) -> float:
        """Max |error| on ``axis`` over the paper's stated error [-] (NaN if not measured)."""
        return ratio(self.max_abs_error_mm[axis], self.stated_error_mm[axis])

    @property
    def peak_torque(self) -> float | None:
        """The largest peak joint torque [N m] (None if none was measured)."""
        return max((p for p in self.peak_torque_nm or () if p is not None), default=None)

    def to_json(self) -> dict[str, Any]:
        """The record of ``reproduction.json``."""
        key = self.key.to_json()
        return {
            "case": key.pop("case"),
            "paper_case": self.case.label,
            "scenario_file": f"scenarios/{self.case.file}",
            **key,
            "gains": {"kp": self.gains.kp, "ki": self.gains.ki},
            "max_abs_error_mm": self.max_abs_error_mm.to_json(),
            "rms_error_mm": self.rms_error_mm.to_json(),
            "paper_stated_error_mm": dict(self.case.stated_error_mm),
            "peak_torque_nm": None if self.peak_torque_nm is None else list(self.peak_torque_nm),
            "status": self.status,
            "reason": self.reason,
            "window_s": None if self.window_s is None else list(self.window_s),
            "duration_s": self.duration_s,
            "dt_s": self.dt_s,
            "trajectory_parameters": None
            if self.trajectory_parameters is None
            else dict(self.trajectory_parameters),
        }


@dataclass(frozen=True)
class SweepCell:
    """One point of the Kp x Ki grid (a record of ``sweep.json``).

    Attributes:
        key: Its case, gains and PI.
        status: ``completed``, ``diverged``, ... or ``error``.
        max_abs_error_mm: Max |error| over the window [mm].
        rms_error_mm: RMS error over the window [mm].
        peak_torque_nm: The largest peak joint torque over the whole run [N m].
        meets_stated_max: Completed, and max |error| within the stated error on both axes.
        meets_stated_rms: Completed, and the RMS error within it on both axes.
    """

    key: SweepKey
    status: str
    max_abs_error_mm: XY
    rms_error_mm: XY
    peak_torque_nm: float | None
    meets_stated_max: bool
    meets_stated_rms: bool

    @classmethod
    def from_sweep_result(cls, run: SweepRun, result: SweepResult) -> SweepCell:
        """The grid's record of ``run`` from what `vlctrl.studies.sweep.run_many` returned."""
        record = result.record
        status = "error" if record is None else record["status"]
        max_abs = XY.from_json(None if record is None else record["max_abs_error_mm"])
        rms = XY.from_json(None if record is None else record["rms_error_mm"])
        stated = case_by_name(run.key.case).stated_error_mm

        def meets(values: XY) -> bool:
            return status == "completed" and all(
                (value := values[axis]) is not None and value <= stated[axis] for axis in AXES
            )

        peak = (
            None
            if record is None
            else max((v for v in record["peak_torque_nm"] if v is not None), default=None)
        )
        return cls(run.key, status, max_abs, rms, peak, meets(max_abs), meets(rms))

    @property
    def completed(self) -> bool:
        """Whether the run ran to its end."""
        return self.status == "completed"

    @property
    def largest_max_error_mm(self) -> float:
        """max(max |e| x, max |e| y) [mm]."""
        return self.max_abs_error_mm.largest()

    def to_json(self) -> dict[str, Any]:
        """The record of ``sweep.json``."""
        return {
            **self.key.to_json(),
            "status": self.status,
            "max_abs_error_mm": self.max_abs_error_mm.to_json(),
            "rms_error_mm": self.rms_error_mm.to_json(),
            "peak_torque_nm": self.peak_torque_nm,
            "meets_stated_max": self.meets_stated_max,
            "meets_stated_rms": self.meets_stated_rms,
        }


@dataclass(frozen=True)
class Sweep:
    """The Kp x Ki grid, per case and PI (empty when it was not run).

    Attributes:
        cells: Its points, PI by PI, case by case, Kp then Ki.
    """

    cells: tuple[SweepCell, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.cells)

    @property
    def kps(self) -> list[float]:
        """The grid's Kp values, ascending [N s/m]."""
        return sorted({cell.key.kp for cell in self.cells})

    @property
    def kis(self) -> list[float]:
        """The grid's Ki values, ascending [N/m]."""
        return sorted({cell.key.ki for cell in self.cells})

    @property
    def pis(self) -> list[str]:
        """The PIs the grid was run with, in the order they were run."""
        return list(dict.fromkeys(cell.key.pi for cell in self.cells))

    def for_case(self, case: str, pi: str) -> tuple[SweepCell, ...]:
        """The points run on ``case`` with ``pi``."""
        return tuple(cell for cell in self.cells if cell.key.case == case and cell.key.pi == pi)

    @functools.cached_property
    def _by_key(self) -> dict[SweepKey, SweepCell]:
        return {cell.key: cell for cell in self.cells}

    def cell(self, key: SweepKey) -> SweepCell | None:
        """The point ``key``, None if it was not run."""
        return self._by_key.get(key)

    def meeting_max(self, case: str, pi: str) -> tuple[SweepCell, ...]:
        """The points of ``case`` whose max |e| is within the stated error on both axes."""
        return tuple(cell for cell in self.for_case(case, pi) if cell.meets_stated_max)

    def meeting_rms(self, case: str, pi: str) -> tuple[SweepCell, ...]:
        """The points of ``case`` whose RMS error is within the stated error on both axes."""
        return tuple(cell for cell in self.for_case(case, pi) if cell.meets_stated_rms)

    def cheapest_meeting_max(self, case: str, pi: str) -> SweepCell | None:
        """Of `meeting_max`, the one with the lowest peak torque."""
        meeting = self.meeting_max(case, pi)
        return min(meeting, key=lambda cell: cell.peak_torque_nm or 0.0) if meeting else None

    def best(self, case: str, pi: str) -> SweepCell | None:
        """The completed point of ``case`` with the smallest max |e|."""
        completed = [cell for cell in self.for_case(case, pi) if cell.completed]
        return min(completed, key=lambda cell: cell.largest_max_error_mm) if completed else None

    def pair(self, kp: float, ki: float, pi: str) -> SweepPair:
        """(Kp, Ki) with ``pi`` over the cases it was run on."""
        found = ((case.name, self.cell(SweepKey(case.name, kp, ki, pi))) for case in CASES)
        return SweepPair(kp, ki, pi, {name: cell for name, cell in found if cell is not None})

    def pairs(self, pi: str) -> tuple[SweepPair, ...]:
        """Every (Kp, Ki) of the grid with ``pi``, Kp then Ki ascending."""
        return tuple(self.pair(kp, ki, pi) for kp in self.kps for ki in self.kis)

    def pairs_meeting_all(self, pi: str) -> tuple[SweepPair, ...]:
        """The pairs within the stated max errors on all three cases."""
        return tuple(pair for pair in self.pairs(pi) if pair.meets_all)

    def frontier(self, pi: str) -> tuple[FrontierPoint, ...]:
        """Per Kp of the grid, the smallest Ki meeting the stated errors on all three cases."""
        points = []
        for kp in self.kps:
            meeting = [self.pair(kp, ki, pi) for ki in self.kis]
            first = next((pair for pair in meeting if pair.meets_all), None)
            points.append(FrontierPoint(kp, first))
        return tuple(points)

    def best_within_torque(self, pi: str, budget_nm: float) -> SweepPair | None:
        """Of the pairs completed on all three cases with peak torque <= ``budget_nm`` [N m],
        the one with the smallest worst max |e| / stated error (None: no such pair)."""
        within = [
            pair
            for pair in self.pairs(pi)
            if pair.completed
            and pair.peak_torque_nm is not None
            and pair.peak_torque_nm <= budget_nm
            and math.isfinite(pair.worst_stated_ratio)
        ]
        return min(within, key=lambda pair: pair.worst_stated_ratio) if within else None

    def to_json(self) -> list[dict[str, Any]]:
        """``sweep.json``."""
        return [cell.to_json() for cell in self.cells]


@dataclass(frozen=True)
class SweepPair:
    """One (Kp, Ki) of the grid with one PI, over the three cases.

    Attributes:
        kp: Kp [N s/m].
        ki: Ki [N/m].
        pi: ``continuous`` or ``tustin``.
        cells: Its points, by case name (the cases it was run on).
    """

    kp: float
    ki: float
    pi: str
    cells: Mapping[str, SweepCell]

    @property
    def completed(self) -> bool:
        """Whether it ran to the end on every case of Section V."""
        return all(case.name in self.cells and self.cells[case.name].completed for case in CASES)

    @property
    def meets_all(self) -> bool:
        """Whether its max |e| is within the stated error on both axes of every case."""
        return all(
            case.name in self.cells and self.cells[case.name].meets_stated_max for case in CASES
        )

    @property
    def peak_torque_nm(self) -> float | None:
        """The largest peak joint torque over its cases [N m] (None: none measured)."""
        peaks = (cell.peak_torque_nm for cell in self.cells.values())
        return max((p for p in peaks if p is not None), default=None)

    def max_abs_error_mm(self, case: str) -> XY:
        """Max |error| on ``case`` [mm] (None per axis: not run)."""
        cell = self.cells.get(case)
        return cell.max_abs_error_mm if cell is not None else XY(None, None)

    def stated_ratios(self) -> dict[tuple[str, str], float]:
        """Max |e| / stated error per (case, axis) [-] (NaN: not measured)."""
        return {
            (case.name, axis): ratio(
                self.max_abs_error_mm(case.name)[axis], case.stated_error_mm[axis]
            )
            for case in CASES
            for axis in AXES
        }

    @property
    def worst_stated_ratio(self) -> float:
        """The largest max |e| / stated error over the cases and axes [-] (NaN: not all run)."""
        ratios = self.stated_ratios().values()
        return math.nan if any(math.isnan(v) for v in ratios) else max(ratios)

    @property
    def binding(self) -> tuple[str, str] | None:
        """The (case, axis) of `worst_stated_ratio` (None: not all run)."""
        if math.isnan(self.worst_stated_ratio):
            return None
        ratios = self.stated_ratios()
        return max(ratios, key=lambda key: ratios[key])


@dataclass(frozen=True)
class FrontierPoint:
    """Where one Kp of the grid first meets the paper's stated errors on all three cases.

    Attributes:
        kp: Kp [N s/m].
        pair: The pair with the smallest Ki of the grid that does (None: no Ki does).
    """

    kp: float
    pair: SweepPair | None


@dataclass(frozen=True)
class PaperLevelGains:
    """The lowest-torque pair of a sweep that meets the stated errors on all three cases.

    ``reproduction.json``'s ``paper_level_gains``: the (Kp, Ki) of the
    continuous sweep whose max |error| is at or below the paper's stated error
    (Section V) on both axes of all three horizontal cases, with the lowest
    peak torque (the largest peak joint torque over the three cases' runs,
    start-up included); ties go to the lower Kp, then the lower Ki.

    Attributes:
        pi: The PI of the sweep it was picked from.
        kp: Kp [N s/m] (None: no pair meets them).
        ki: Ki [N/m] (None: no pair meets them).
        peak_torque_nm: Its peak joint torque over the three cases [N m].
        max_abs_error_mm: Each case's max |error| with it [mm], by case name.
        reason: Why there is no pair (None when there is one).
    """

    pi: str
    kp: float | None
    ki: float | None
    peak_torque_nm: float | None = None
    max_abs_error_mm: Mapping[str, XY] = field(default_factory=dict)
    reason: str | None = None

    @property
    def found(self) -> bool:
        """Whether a pair meets the stated errors."""
        return self.kp is not None and self.ki is not None

    @property
    def gains(self) -> Gains | None:
        """The pair as gains named `PAPER_LEVEL` (None: no pair)."""
        if self.kp is None or self.ki is None:
            return None
        return Gains(kp=self.kp, ki=self.ki, name=PAPER_LEVEL)

    def to_json(self) -> dict[str, Any]:
        """``{pi, kp, ki, peak_torque_nm, max_abs_error_mm: {case: {x, y}}}``, or a reason.

        ``{pi, kp: null, ki: null, reason}`` when no pair meets the stated errors.
        """
        if not self.found:
            return {"pi": self.pi, "kp": None, "ki": None, "reason": self.reason}
        return {
            "pi": self.pi,
            "kp": self.kp,
            "ki": self.ki,
            "peak_torque_nm": self.peak_torque_nm,
            "max_abs_error_mm": {
                name: errors.to_json() for name, errors in self.max_abs_error_mm.items()
            },
        }


def select_paper_level_gains(sweep: Sweep, pi: str = "continuous") -> PaperLevelGains:
    """The pair of ``sweep``'s ``pi`` runs that `PaperLevelGains` describes (or why there is none).

    Args:
        sweep: The Kp x Ki grid.
        pi: Which PI's runs to pick from (the paper's method: ``continuous``).
    """
    if not sweep.for_case(CASES[0].name, pi):
        return PaperLevelGains(pi, None, None, reason=f"the sweep was not run with pi = {pi}")
    meeting = sweep.pairs_meeting_all(pi)
    if not meeting:
        kps, kis = sweep.kps, sweep.kis
        return PaperLevelGains(
            pi,
            None,
            None,
            reason=f"no (Kp, Ki) of the {pi} sweep (Kp {kps[0]:g} to {kps[-1]:g} N s/m, "
            f"Ki {kis[0]:g} to {kis[-1]:g} N/m) has its max |error| at or below the stated "
            "errors on all three horizontal cases",
        )

    def cost(pair: SweepPair) -> tuple[float, float, float]:
        peak = pair.peak_torque_nm
        return (math.inf if peak is None else peak, pair.kp, pair.ki)

    best = min(meeting, key=cost)
    return PaperLevelGains(
        pi,
        best.kp,
        best.ki,
        peak_torque_nm=best.peak_torque_nm,
        max_abs_error_mm={case.name: best.max_abs_error_mm(case.name) for case in CASES},
    )


# ---------------------------------------------------------------------------
# The recorded runs


@dataclass(frozen=True)
class DriftSummary:
    """The joint angles sampled once per period of the reference (`analysis.drift`).

    Attributes:
        samples: How many period marks fell in the window.
        rate_rad_s: Least-squares slope of each joint angle [rad/s].
        change_rad: Last sample minus first [rad].
        tip_spread_mm: Largest distance of the tip at the samples from the first [mm].
        first_sample_s: Time of the first sample [s] (NaN: none).
        last_sample_s: Time of the last sample [s] (NaN: none).
    """

    samples: int
    rate_rad_s: tuple[float, ...]
    change_rad: tuple[float, ...]
    tip_spread_mm: float
    first_sample_s: float
    last_sample_s: float

    @classmethod
    def from_drift(cls, found: DriftResult) -> DriftSummary:
        """From the drift analysis of one recording."""
        count = int(found.times.shape[0])
        return cls(
            samples=count,
            rate_rad_s=tuple(float(v) for v in found.rate_rad_s),
            change_rad=tuple(float(v) for v in found.change_rad),
            tip_spread_mm=found.tip_spread_mm,
            first_sample_s=float(found.times[0]) if count else math.nan,
            last_sample_s=float(found.times[-1]) if count else math.nan,
        )

    @property
    def measured(self) -> bool:
        """Whether there were two samples to fit a rate to."""
        return self.samples >= 2

    @property
    def largest_rate_rad_s(self) -> float:
        """The fastest joint's |rate| [rad/s] (NaN without two samples)."""
        return max(abs(v) for v in self.rate_rad_s) if self.measured else math.nan

    def to_json(self) -> dict[str, Any]:
        """The ``drift`` of a recorded run in ``analysis.json``."""
        return {
            "samples": self.samples,
            "rate_rad_s": list(self.rate_rad_s),
            "change_rad": list(self.change_rad),
            "tip_spread_mm": self.tip_spread_mm,
            "first_sample_s": self.first_sample_s,
            "last_sample_s": self.last_sample_s,
        }


@dataclass(frozen=True)
class RecordedRun:
    """A run whose recording was analysed where it ran.

    Attributes:
        name: Its name in ``analysis.json``.
        key: What it is (`vlctrl.studies.reproduce.plan.RecordedKey`).
        record: Its metrics record (`vlctrl.results.records.run_record`), None if it failed.
        max_abs_error_mm: Max |error| over the window [mm] (None: failed).
        rms_error_mm: RMS error over the window [mm] (None: failed).
        dt_s: Its control step [s] (None: failed).
        mean_error_mm: Mean error over the window [mm] (the sag, the floor's offset).
        drift: The joint angles period by period, if asked for and recorded.
        figures: The figure files written (None: none asked for, or they failed).
        figure_error: Why the figures failed, if they did.
        error: The error that stopped the run, if one did.
        wall_time_s: Wall time of the run and its analysis [s] (None: failed).
    """

    name: str
    key: RecordedKey
    record: Mapping[str, Any] | None
    max_abs_error_mm: XY
    rms_error_mm: XY
    dt_s: float | None
    mean_error_mm: XY | None = None
    drift: DriftSummary | None = None
    figures: tuple[str, ...] | None = None
    figure_error: str | None = None
    error: str | None = None
    wall_time_s: float | None = None

    @classmethod
    def failed(cls, name: str, key: RecordedKey, error: str) -> RecordedRun:
        """A run that an error stopped."""
        return cls(name, key, None, XY(None, None), XY(None, None), None, error=error)

    @property
    def largest_max_error_mm(self) -> float:
        """max(max |e| x, max |e| y) [mm] (NaN: failed)."""
        return self.max_abs_error_mm.largest()

    def to_json(self) -> dict[str, Any]:
        """The run's entry in ``analysis.json``'s ``recorded`` (its record goes apart)."""
        if self.error is not None:
            return {"key": self.name, "error": self.error}
        out: dict[str, Any] = {"key": self.name}
        if self.mean_error_mm is not None:
            out["mean_error_mm"] = self.mean_error_mm.to_json()
        if self.drift is not None:
            out["drift"] = self.drift.to_json()
        if self.figures is not None:
            out["figures"] = list(self.figures)
        if self.figure_error is not None:
            out["figure_error"] = self.figure_error
        out["job_wall_time_s"] = self.wall_time_s
        return out
