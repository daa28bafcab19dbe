"""The bench's records sliced for its summaries and figures: by condition, by speed, by cost.

Pure functions on the records of ``results.json`` (`vlctrl.studies.bench`
writes them): each has ``controller``, ``trajectory`` and ``bench`` {``arm``,
``gain_set``, ``condition``, ``speed_rad_s``}, and the metrics of
`vlctrl.results.records.run_record`. The tables of ``results.md`` and the
figures (`vlctrl.studies.bench_figures`) both read their numbers from here, so
a test can hold a figure's data to the records.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from vlctrl.scenario import paper

__all__ = [
    "NOMINAL",
    "REFERENCE_SPEED",
    "ConditionGrid",
    "Degradation",
    "Series",
    "by_condition",
    "by_speed",
    "condition_grid",
    "degradation",
    "error_mm",
    "peak_torque",
    "row_label",
    "rows",
    "speed_series",
]

NOMINAL = "nominal"  # the condition of the arm as Table III gives it
REFERENCE_SPEED = paper.CIRCLE_OMEGA  # [rad/s] Table III's 10 rad/s, every trajectory's default

Record = dict[str, Any]


def error_mm(record: Record | None) -> float | None:
    """The larger of the x and y max |e| over the window [mm], or None if the run gave none."""
    if record is None or record.get("status") == "error":
        return None
    values = [record["max_abs_error_mm"].get(axis) for axis in ("x", "y")]
    numbers = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return max(numbers) if len(numbers) == 2 else None


def peak_torque(record: Record | None) -> float | None:
    """The largest |tau| of any joint over the run, start-up included [N m], or None."""
    if record is None or record.get("status") == "error":
        return None
    values = [float(v) for v in record["peak_torque_nm"] if v is not None]
    finite = [v for v in values if math.isfinite(v)]
    return max(finite) if finite and len(finite) == len(values) else None


def row_label(controller: str, gain_set: str) -> str:
    """``controller / gain set``, how rows and legend entries name a controller's gains."""
    return f"{controller} / {gain_set}"


def rows(records: Iterable[Record]) -> list[tuple[str, str]]:
    """The (controller, gain set) pairs of ``records``, in their first appearance's order."""
    seen: dict[tuple[str, str], None] = {}
    for record in records:
        seen.setdefault((record["controller"], record["bench"]["gain_set"]), None)
    return list(seen)


def _matches(record: Record, trajectory: str, arm: str) -> bool:
    return record["trajectory"] == trajectory and record["bench"]["arm"] == arm


def by_condition(
    records: Iterable[Record], trajectory: str, arm: str, speed: float = REFERENCE_SPEED
) -> dict[tuple[str, str], dict[str, Record]]:
    """Per (controller, gain set), the records of each condition at ``speed`` [rad/s]."""
    out: dict[tuple[str, str], dict[str, Record]] = {}
    for record in records:
        bench = record["bench"]
        if _matches(record, trajectory, arm) and bench["speed_rad_s"] == speed:
            key = (record["controller"], bench["gain_set"])
            out.setdefault(key, {})[bench["condition"]] = record
    return out


def by_speed(
    records: Iterable[Record], trajectory: str, arm: str, condition: str = NOMINAL
) -> dict[tuple[str, str], dict[float, Record]]:
    """Per (controller, gain set), the records of each speed [rad/s] under ``condition``."""
    out: dict[tuple[str, str], dict[float, Record]] = {}
    for record in records:
        bench = record["bench"]
        if _matches(record, trajectory, arm) and bench["condition"] == condition:
            key = (record["controller"], bench["gain_set"])
            out.setdefault(key, {})[float(bench["speed_rad_s"])] = record
    return out


@dataclass(frozen=True)
class Series:
    """One line of a figure: a controller's gains, its x values and its errors.

    Attributes:
        controller, gain_set: Whose line.
        x: Speeds [rad/s] or peak torques [N m].
        error_mm: Max |e| [mm] at each x (the larger axis).
    """

    controller: str
    gain_set: str
    x: tuple[float, ...]
    error_mm: tuple[float, ...]

    @classmethod
    def from_points(
        cls, controller: str, gain_set: str, points: Sequence[tuple[float, float]]
    ) -> Series:
        """The line through ``points``, each (x, max |e| [mm])."""
        return cls(controller, gain_set, tuple(p[0] for p in points), tuple(p[1] for p in points))


@dataclass(frozen=True)
class Degradation:
    """How a condition changed a controller's error against the nominal run.

    Attributes:
        controller, gain_set: Whose.
        nominal_mm: Max |e| of the nominal run [mm].
        condition_mm: Max |e| under the condition [mm] (None: no number, e.g. diverged).
        status: The condition run's status.
    """

    controller: str
    gain_set: str
    nominal_mm: float | None
    condition_mm: float | None
    status: str

    @property
    def ratio(self) -> float | None:
        """Error under the condition over the nominal error (None if either is missing)."""
        if self.nominal_mm is None or self.condition_mm is None or self.nominal_mm <= 0:
            return None
        return self.condition_mm / self.nominal_mm


def degradation(
    table: dict[tuple[str, str], dict[str, Record]], condition: str
) -> list[Degradation]:
    """For each row of a `by_condition` table that ran ``condition`` and nominal, the change."""
    out = []
    for (controller, gain_set), cells in table.items():
        if condition not in cells or NOMINAL not in cells:
            continue
        record = cells[condition]
        out.append(
            Degradation(
                controller,
                gain_set,
                error_mm(cells[NOMINAL]),
                error_mm(record) if record.get("status") == "completed" else None,
                str(record.get("status")),
            )
        )
    return out


def speed_series(
    table: dict[tuple[str, str], dict[float, Record]], keys: Sequence[tuple[str, str]]
) -> list[Series]:
    """The error-against-speed line of each row of ``keys`` in a `by_speed` table.

    Runs without a number (failed, diverged) are left out of their line.
    """
    out = []
    for controller, gain_set in keys:
        cells = table.get((controller, gain_set), {})
        points = [
            (speed, e)
            for speed, record in sorted(cells.items())
            if record.get("status") == "completed" and (e := error_mm(record)) is not None
        ]
        if points:
            out.append(Series.from_points(controller, gain_set, points))
    return out


@dataclass(frozen=True)
class ConditionGrid:
    """Max |e| by (controller, gain set) x condition, as the heatmap shows it.

    Attributes:
        rows: (controller, gain set) of each row.
        conditions: The condition of each column.
        error_mm: ``error_mm[i][j]`` for row i, column j [mm]; None where the
            cell did not run, failed or diverged.
        status: The run's status per cell (``"completed"``, ``"diverged"``,
            ``"error"``), or ``""`` where it did not run.
    """

    rows: tuple[tuple[str, str], ...]
    conditions: tuple[str, ...]
    error_mm: tuple[tuple[float | None, ...], ...]
    status: tuple[tuple[str, ...], ...]


def condition_grid(
    table: dict[tuple[str, str], dict[str, Record]], conditions: Sequence[str]
) -> ConditionGrid:
    """A `by_condition` table as a grid over ``conditions``, rows in the table's order."""
    keys = tuple(table)
    errors, statuses = [], []
    for key in keys:
        cells = table[key]
        errors.append(
            tuple(
                error_mm(cells[c]) if c in cells and cells[c]["status"] == "completed" else None
                for c in conditions
            )
        )
        statuses.append(tuple(str(cells[c]["status"]) if c in cells else "" for c in conditions))
    return ConditionGrid(keys, tuple(conditions), tuple(errors), tuple(statuses))
