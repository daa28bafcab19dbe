"""results.md of a bench, rendered from a `BenchRun` through ``templates/results.md.j2``.

The template lays the report out: the header, the summaries under conditions,
against speed and of the Coriolis share, then every cell's row. This module
slices the records into those tables (`template_context`, through
`vlctrl.studies.bench_tables`) and formats each number with one of the named
filters (`FILTERS`). The template is rendered with `jinja2.StrictUndefined`, so
a field the context does not have is an error, not an empty cell.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import jinja2

from vlctrl.results.records import versions
from vlctrl.scenario.gains import describe_gains
from vlctrl.scenario.specs import Gains
from vlctrl.studies.bench.matrix import ARMS, CONDITIONS, BenchMatrix
from vlctrl.studies.bench.presets import conditions_mapping
from vlctrl.studies.bench_tables import (
    NOMINAL,
    REFERENCE_SPEED,
    by_condition,
    by_speed,
    degradation,
    error_mm,
    peak_torque,
    row_label,
)
from vlctrl.studies.coriolis import speed_at_share
from vlctrl.studies.markdown import markdown_environment

if TYPE_CHECKING:
    from vlctrl.studies.bench.run import BenchRun

__all__ = [
    "FILTERS",
    "TEMPLATE",
    "TEMPLATES_DIR",
    "number",
    "paragraph",
    "render_results",
    "template_context",
]

TEMPLATES_DIR = Path(__file__).resolve().parent / "templates"
TEMPLATE = "results.md.j2"

Record = dict[str, Any]


def number(value: Any) -> str:
    """A measurement to 3 significant digits (``{:.3g}``); ``-`` if there is none (None, NaN)."""
    if value is None:
        return "-"
    figure = float(value)
    if not math.isfinite(figure):
        return "-"
    return f"{figure:.3g}"


def paragraph(text: str) -> str:
    """The lines of ``text`` joined by single spaces: one Markdown line, written over several."""
    return " ".join(line.strip() for line in text.strip().splitlines())


FILTERS = {
    "num": number,
    "g": lambda value: f"{value:g}",
    "sig": lambda value: f"{value:.3g}",
    "paragraph": paragraph,
    "fmt": format,
}


def _row_values(record: Record | None, note: str) -> tuple[str, list[str]]:
    """The note column and the six number columns of one row."""
    if record is None:
        return note, [""] * 6
    status = record.get("status")
    if status == "error":
        return f"error: {record.get('error')}", [""] * 6
    mx, rms = record["max_abs_error_mm"], record["rms_error_mm"]
    values = [
        number(mx["x"]),
        number(mx["y"]),
        number(rms["x"]),
        number(rms["y"]),
        number(peak_torque(record)),
        f"{record['wall_time_s']:.2f}",
    ]
    if status != "completed":
        return f"**{status}**: {record.get('reason', '')}", values
    return "", values


def _gains_label(controller: str, gain_set: str, record: Record | None) -> str:
    if record is None:
        return gain_set
    gains = record["gains"]
    return f"{gain_set} ({describe_gains(controller, Gains(gains['kp'], gains['ki']))})"


def _condition_line(matrix: BenchMatrix, name: str) -> str:
    preset = CONDITIONS.get(name)
    keys = conditions_mapping(matrix.condition(name))
    text = ", ".join(f"{k} = {v}" for k, v in keys.items()) or "none of the condition keys"
    what = preset.description if preset is not None and name not in matrix.custom_conditions else ""
    return f"`{name}`" + (f" {what}" if what else "") + f" ({text})"


def _cell_text(record: Record | None) -> str:
    if record is None:
        return ""
    status = record.get("status")
    if status == "error":
        return "error"
    value = error_mm(record)
    if status != "completed":
        return f"{status}" + (f" ({number(value)})" if value is not None else "")
    return number(value)


def _slices(state: BenchRun, axis: str) -> list[tuple[str, str]]:
    """The (trajectory, arm) pairs whose records span two values or more of ``axis``."""
    values: dict[tuple[str, str], set[Any]] = {}
    for record in state.records:
        key = (record["trajectory"], record["bench"]["arm"])
        values.setdefault(key, set()).add(record["bench"][axis])
    return [key for key, seen in values.items() if len(seen) >= 2]


def _summary_speed(matrix: BenchMatrix) -> float:
    return REFERENCE_SPEED if REFERENCE_SPEED in matrix.speeds else matrix.speeds[0]


def _table_rows(
    table: Mapping[tuple[str, str], Mapping[Any, Record]], columns: list[Any]
) -> list[dict[str, Any]]:
    """A summary's rows: controller, gain set and the cell text of each column."""
    return [
        {
            "controller": controller,
            "gain_set": gain_set,
            "cells": [_cell_text(cells.get(c)) for c in columns],
        }
        for (controller, gain_set), cells in table.items()
    ]


def _degradation(table: dict[tuple[str, str], dict[str, Record]], condition: str) -> dict[str, Any]:
    """What a condition does to the tuned sets, against the nominal run of the same gains."""
    changes = degradation(table, condition)
    tuned = [d for d in changes if d.gain_set != "paper"]
    ranked = sorted((d for d in tuned if d.ratio is not None), key=lambda d: d.ratio or 0.0)
    best = min(
        (d for d in changes if d.condition_mm is not None),
        key=lambda d: d.condition_mm or 0.0,
        default=None,
    )
    return {
        "condition": condition,
        "least": ranked[0] if ranked else None,
        "most": ranked[-1] if ranked else None,
        "best": best,
        "best_label": row_label(best.controller, best.gain_set) if best is not None else "",
        "lost": [d.controller for d in tuned if d.ratio is None],
    }


def _condition_sections(state: BenchRun) -> list[dict[str, Any]]:
    matrix = state.plan.matrix
    speed = _summary_speed(matrix)
    sections = []
    for trajectory, arm in _slices(state, "condition"):
        table = by_condition(state.records, trajectory, arm, speed)
        conditions = [c for c in matrix.conditions if any(c in row for row in table.values())]
        others = [c for c in conditions if c != NOMINAL]
        sections.append(
            {
                "trajectory": trajectory,
                "arm": arm,
                "speed": speed,
                "conditions": conditions,
                "rows": _table_rows(table, conditions),
                "degradations": (
                    [_degradation(table, c) for c in others] if NOMINAL in conditions else []
                ),
            }
        )
    return sections


def _speed_sections(state: BenchRun) -> list[dict[str, Any]]:
    matrix = state.plan.matrix
    condition = NOMINAL if NOMINAL in matrix.conditions else matrix.conditions[0]
    sections = []
    for trajectory, arm in _slices(state, "speed_rad_s"):
        table = by_speed(state.records, trajectory, arm, condition)
        speeds = sorted({s for row in table.values() for s in row})
        if len(speeds) < 2:
            continue
        sections.append(
            {
                "trajectory": trajectory,
                "arm": arm,
                "condition": condition,
                "speeds": speeds,
                "rows": _table_rows(table, speeds),
            }
        )
    return sections


def _coriolis_sections(state: BenchRun) -> list[dict[str, Any]]:
    sections = []
    for trajectory, points in state.coriolis.items():
        sections.append(
            {
                "trajectory": trajectory,
                "points": points,
                "gain_sets": sorted({g for p in points for g in p.run_shares}),
                "speed_at_tenth": speed_at_share(
                    [p.speed_rad_s for p in points], [p.share for p in points], 0.1
                ),
                "top": max(points, key=lambda p: p.speed_rad_s),
                "largest_share": max(p.share for p in points),
            }
        )
    return sections


def _push_recovery(push: Mapping[str, Any]) -> str:
    if not push:
        return "-"
    recovery = push.get("recovery_s")
    return "not recovered" if recovery is None else f"{recovery:.3g}"


def _detail_sections(state: BenchRun, *, nominal: bool) -> list[dict[str, Any]]:
    """The per-run rows: the nominal cells by trajectory and arm, or the sweeps'."""
    matrix = state.plan.matrix
    by_cell = {
        (
            r["controller"],
            r["trajectory"],
            r["bench"]["arm"],
            r["bench"]["gain_set"],
            r["bench"]["condition"],
            float(r["bench"]["speed_rad_s"]),
        ): r
        for r in state.records
    }
    sections = []
    for trajectory in matrix.trajectories:
        arms = []
        for arm in matrix.arms:
            cells = [
                c
                for c in state.plan.cells
                if c.trajectory == trajectory and c.arm == arm and c.nominal == nominal
            ]
            if not cells:
                continue
            rows = []
            for cell in cells:
                record = by_cell.get(cell.key)
                note = cell.note or ("" if record is not None else "not run (bench stopped)")
                note, values = _row_values(record, note)
                push = (record or {}).get("push") or {}
                rows.append(
                    {
                        "cell": cell,
                        "label": _gains_label(cell.controller, cell.gain_set, record),
                        "note": note,
                        "values": values,
                        "push_peak_mm": push.get("peak_error_mm"),
                        "recovery": _push_recovery(push),
                    }
                )
            arms.append({"name": arm, "description": ARMS[arm].description, "rows": rows})
        if arms:
            sections.append({"trajectory": trajectory, "arms": arms})
    return sections


def template_context(state: BenchRun, *, command: str) -> dict[str, Any]:
    """What the template reads: the run, its matrix, and each table's rows."""
    matrix = state.plan.matrix
    start, end = matrix.window
    return {
        "state": state,
        "matrix": matrix,
        "command": command,
        "versions": versions(),
        "runs": len(state.plan.runs),
        "window": (start, matrix.duration if end is None else end),
        "condition_lines": [_condition_line(matrix, c) for c in matrix.conditions],
        "arms": [ARMS[a] for a in matrix.arms],
        "condition_sections": _condition_sections(state),
        "speed_sections": _speed_sections(state),
        "coriolis_sections": _coriolis_sections(state),
        "nominal_sections": _detail_sections(state, nominal=True),
        "sweep_sections": _detail_sections(state, nominal=False),
    }


@functools.cache
def _environment() -> jinja2.Environment:
    return markdown_environment(jinja2.FileSystemLoader(TEMPLATES_DIR), FILTERS)


def render_results(state: BenchRun, *, command: str = "vlctrl bench") -> str:
    """results.md: the summaries by condition and speed, the figures, then every run's row.

    Raises:
        jinja2.UndefinedError: the template names something the context does not have.
    """
    template = _environment().get_template(TEMPLATE)
    text = template.render(template_context(state, command=command))
    return text.rstrip("\n") + "\n"  # every section ends with a blank line, the file does not
