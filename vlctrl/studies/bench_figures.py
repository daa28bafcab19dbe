"""The bench's figures, drawn from its records in the style of the run figures.

- ``errors_by_condition.png``: max |e| by controller and gain set x condition,
  a heatmap on a log colour scale, one panel per trajectory and arm swept;
- ``error_vs_speed.png``: max |e| against the reference's speed, log-log, one
  line per controller and gain set (Table III's dashed, the tuned ones solid);
- ``torque_vs_error.png``: peak torque against max |e|, every run a point, each
  controller its colour: where it sits is its trade-off.

The numbers come from `vlctrl.studies.bench_tables`, the functions the tables
of results.md use. As the run figures (`vlctrl.results.figures`), they are
drawn on matplotlib's Agg canvas directly, never through pyplot.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vlctrl.results.outputs import atomic_write_bytes
from vlctrl.studies.bench_tables import (
    NOMINAL,
    REFERENCE_SPEED,
    ConditionGrid,
    Series,
    by_condition,
    by_speed,
    condition_grid,
    error_mm,
    peak_torque,
    row_label,
    rows,
    speed_series,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "FIGURE_FILES",
    "condition_figure",
    "condition_grids",
    "speed_figure",
    "torque_figure",
    "torque_points",
    "torque_sweeps",
    "write_bench_figures",
]

FIGURE_FILES = ("errors_by_condition.png", "error_vs_speed.png", "torque_vs_error.png")
TORQUE_BUDGET = 1.0  # [N m] the tuning rule's peak-torque budget (`vlctrl.studies.tuning`)

Record = dict[str, Any]
_LINESTYLES = {"tuned": "-", "paper": "--"}
_MARKERS = {"tuned": "o", "paper": "s"}


def _figure(width: float, height: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _save(figure: Figure, path: Path) -> Path:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    return atomic_write_bytes(path, buffer.getvalue())


def _colours(records: Sequence[Record]) -> dict[str, Any]:
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    controllers = list(dict.fromkeys(r["controller"] for r in records))
    return {c: cmap(i % 10) for i, c in enumerate(controllers)}


def _slices(records: Sequence[Record], axis: str) -> list[tuple[str, str]]:
    """(trajectory, arm) pairs, in first-appearance order, whose records span 2+ values of axis.

    If none does, the first pair, so that a figure is drawn whatever the matrix.
    """
    values: dict[tuple[str, str], set[Any]] = {}
    for record in records:
        values.setdefault((record["trajectory"], record["bench"]["arm"]), set()).add(
            record["bench"][axis]
        )
    swept = [key for key, seen in values.items() if len(seen) >= 2]
    return swept or list(values)[:1]


def _summary_speed(records: Sequence[Record]) -> float:
    speeds = {float(r["bench"]["speed_rad_s"]) for r in records}
    return REFERENCE_SPEED if REFERENCE_SPEED in speeds or not speeds else min(speeds)


def condition_grids(
    records: Sequence[Record], conditions: Sequence[str]
) -> list[tuple[str, str, ConditionGrid]]:
    """The heatmap's data: per panel (trajectory, arm), the grid over ``conditions``.

    At Table III's speed (or the lowest speed the records have if they lack it);
    a condition no record of the panel has is left out of its grid.
    """
    speed = _summary_speed(records)
    out = []
    for trajectory, arm in _slices(records, "condition"):
        table = by_condition(records, trajectory, arm, speed)
        present = [c for c in conditions if any(c in cells for cells in table.values())]
        out.append((trajectory, arm, condition_grid(table, present)))
    return out


def condition_figure(records: Sequence[Record], conditions: Sequence[str]) -> Figure:
    """Max |e| [mm] by controller and gain set x condition, log colour scale."""
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import LogNorm

    grids = condition_grids(records, conditions)
    values = [v for _, _, g in grids for row in g.error_mm for v in row if v is not None and v > 0]
    low, high = (min(values), max(values)) if values else (1e-3, 1.0)
    if high <= low:
        high = low * 10
    norm = LogNorm(low, high)
    cmap = colormaps["viridis"]
    width = max(2.0 + 1.1 * max((len(g.conditions) for _, _, g in grids), default=1), 5.0)
    height = 1.2 + 0.42 * max((len(g.rows) for _, _, g in grids), default=1)
    figure = _figure(width * len(grids) + 1.5, height + 0.8)
    panels = figure.subplots(1, len(grids), squeeze=False)[0]
    for axes, (trajectory, arm, grid) in zip(panels, grids, strict=True):
        data = np.array(
            [[np.nan if v is None else v for v in row] for row in grid.error_mm], dtype=float
        ).reshape(len(grid.rows), len(grid.conditions))
        axes.imshow(np.ma.masked_invalid(data), norm=norm, cmap=cmap, aspect="auto", gid="heatmap")
        axes.set_facecolor("0.85")  # cells without a number
        for i in range(len(grid.rows)):
            for j in range(len(grid.conditions)):
                value, status = grid.error_mm[i][j], grid.status[i][j]
                if value is None:
                    text, colour = ({"": "not run", "error": "error"}.get(status, status), "black")
                else:
                    text = f"{value:.2g}"
                    shade = norm(value)
                    colour = "white" if float(np.ma.filled(shade, 0.0)) < 0.6 else "black"
                axes.text(j, i, text, ha="center", va="center", fontsize="x-small", color=colour)
        axes.set_xticks(range(len(grid.conditions)), grid.conditions, rotation=30, ha="right")
        axes.set_yticks(range(len(grid.rows)), [row_label(*r) for r in grid.rows])
        axes.set_title(f"{trajectory}, {arm}", fontsize="medium")
    figure.colorbar(
        ScalarMappable(norm=norm, cmap=cmap), ax=list(panels), label="max |e| [mm]", shrink=0.9
    )
    figure.suptitle(
        f"Tip error by condition at {_summary_speed(records):g} rad/s "
        "(the nominal rule's gains under every condition)",
        fontsize="medium",
    )
    return figure


def speed_figure(records: Sequence[Record], conditions: Sequence[str] = (NOMINAL,)) -> Figure:
    """Max |e| [mm] against speed [rad/s], log-log, per controller and gain set."""
    condition = NOMINAL if NOMINAL in conditions or not conditions else conditions[0]
    slices = _slices(records, "speed_rad_s")
    colours = _colours(records)
    figure = _figure(6.4 * len(slices) + 2.4, 5.0)
    panels = figure.subplots(1, len(slices), squeeze=False)[0]
    keys = rows(records)
    for axes, (trajectory, arm) in zip(panels, slices, strict=True):
        table = by_speed(records, trajectory, arm, condition)
        for series in speed_series(table, keys):
            axes.plot(
                series.x,
                series.error_mm,
                linestyle=_LINESTYLES.get(series.gain_set, ":"),
                marker=_MARKERS.get(series.gain_set, "^"),
                markersize=4,
                color=colours[series.controller],
                label=row_label(series.controller, series.gain_set),
                gid=f"speed:{series.controller}:{series.gain_set}",
            )
        axes.axvline(REFERENCE_SPEED, color="0.5", linewidth=0.8, linestyle=":")
        axes.text(
            REFERENCE_SPEED,
            1.0,
            " Table III",
            transform=axes.get_xaxis_transform(),
            fontsize="x-small",
            va="top",
            color="0.4",
        )
        axes.set_xscale("log")
        axes.set_yscale("log")
        speeds = sorted({x for row in table.values() for x in row})
        if speeds:
            from matplotlib.ticker import NullFormatter

            axes.set_xticks(speeds, [f"{x:g}" for x in speeds])
            axes.xaxis.set_minor_formatter(NullFormatter())
        axes.set_xlabel("speed W [rad/s] (the reference's base angular rate)")
        axes.set_ylabel("max |e| [mm]")
        axes.grid(True, which="both", alpha=0.3)
        axes.set_title(f"{trajectory}, {arm}, {condition}", fontsize="medium")
    handles, labels = panels[-1].get_legend_handles_labels()
    if handles:
        figure.legend(handles, labels, loc="outside right center", fontsize="small")
    figure.suptitle(
        "Tip error against speed: Table III's gains (dashed) and the tuned ones (solid)",
        fontsize="medium",
    )
    return figure


def torque_points(records: Sequence[Record]) -> list[tuple[str, str, float, float]]:
    """(controller, gain set, max |e| [mm], peak torque [N m]) of every completed run."""
    out = []
    for record in records:
        if record.get("status") != "completed":
            continue
        error, torque = error_mm(record), peak_torque(record)
        if error is not None and torque is not None and error > 0 and torque > 0:
            out.append((record["controller"], record["bench"]["gain_set"], error, torque))
    return out


def torque_sweeps(records: Sequence[Record], trajectory: str, arm: str) -> list[Series]:
    """Per controller and gain set, its nominal speed sweep as (peak torque, max |e|) points.

    ``x`` holds the peak torques [N m], in the order of increasing speed.
    """
    table = by_speed(records, trajectory, arm)
    out = []
    for (controller, gain_set), cells in table.items():
        points = [
            (t, e)
            for _, record in sorted(cells.items())
            if record.get("status") == "completed"
            and (e := error_mm(record)) is not None
            and (t := peak_torque(record)) is not None
        ]
        if len(points) >= 2:
            out.append(Series.from_points(controller, gain_set, points))
    return out


def torque_figure(records: Sequence[Record]) -> Figure:
    """Peak torque [N m] against max |e| [mm] of every completed run, log-log."""
    colours = _colours(records)
    figure = _figure(8.6, 5.6)
    axes = figure.add_subplot()
    points = torque_points(records)
    for controller, gain_set in rows(records):
        mine = [(e, t) for c, g, e, t in points if (c, g) == (controller, gain_set)]
        if not mine:
            continue
        error, torque = zip(*mine, strict=True)
        axes.scatter(
            error,
            torque,
            s=18,
            marker=_MARKERS.get(gain_set, "^"),
            color=colours[controller],
            alpha=0.75,
            label=f"{row_label(controller, gain_set)} ({len(mine)} runs)",
            gid=f"torque:{controller}:{gain_set}",
        )
    for trajectory, arm in _slices(records, "speed_rad_s"):
        for series in torque_sweeps(records, trajectory, arm):
            axes.plot(
                series.error_mm,
                series.x,
                color=colours[series.controller],
                linewidth=0.8,
                alpha=0.6,
                gid=f"sweep:{series.controller}:{series.gain_set}",
            )
    axes.axhline(TORQUE_BUDGET, color="0.4", linewidth=0.8, linestyle="--")
    axes.text(
        0.01,
        TORQUE_BUDGET,
        " tuning budget 1 N m",
        transform=axes.get_yaxis_transform(),
        fontsize="x-small",
        va="bottom",
        color="0.3",
    )
    axes.set_xscale("log")
    axes.set_yscale("log")
    axes.set_xlabel("max |e| over the window [mm]")
    axes.set_ylabel("peak torque, start-up included [N m]")
    axes.grid(True, which="both", alpha=0.3)
    handles, labels = axes.get_legend_handles_labels()
    if handles:
        figure.legend(handles, labels, loc="outside right center", fontsize="small")
    failed = sum(1 for r in records if r.get("status") != "completed")
    axes.set_title(
        "Peak torque against tip error, every run of the bench\n"
        "(thin lines join each controller's nominal speed sweep)"
        + (f"; {failed} diverged or failed runs left out" if failed else ""),
        fontsize="medium",
    )
    return figure


def write_bench_figures(
    out_dir: str | Path, records: Sequence[Record], conditions: Sequence[str]
) -> list[Path]:
    """Write `FIGURE_FILES` into ``out_dir`` from the bench's records; none if there are none."""
    if not records:
        return []
    out = Path(out_dir)
    figures = (
        condition_figure(records, conditions),
        speed_figure(records, conditions),
        torque_figure(records),
    )
    return [_save(f, out / name) for f, name in zip(figures, FIGURE_FILES, strict=True)]
