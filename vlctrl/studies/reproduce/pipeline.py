"""`reproduce`: plan the runs, run them, and write report.md and the JSON products.

The table's data (``reproduction.json`` with the paper-level gains the
continuous sweep gives, ``sweep.json``) is written as soon as it is measured,
so that a run stopped later still leaves it; ``analysis.json`` and
``report.md`` follow the recorded runs, the decompositions (with the tuned
and the paper-level gains) and the analysis.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from vlctrl.results.outputs import atomic_write_json, atomic_write_text, json_safe
from vlctrl.results.records import versions
from vlctrl.studies.reproduce.cases import ReproduceSettings
from vlctrl.studies.reproduce.plan import paper_level_jobs, plan
from vlctrl.studies.reproduce.report import render_report
from vlctrl.studies.reproduce.reproduction import Reproduction, WallTime, reproduction_json
from vlctrl.studies.reproduce.results import select_paper_level_gains
from vlctrl.studies.reproduce.run import run_recorded_and_analysis, run_table_and_sweep

__all__ = ["FIGURES_DIR", "PRODUCTS", "prepare_products", "reproduce"]

PRODUCTS = ("report.md", "reproduction.json", "analysis.json", "sweep.json")
FIGURES_DIR = "figures"


def prepare_products(out: Path) -> None:
    """Remove an earlier run's figures (this command's own files only) before a forced rerun.

    Each run's folder under ``figures/`` loses the figure files
    `write_run_figures` writes, by name, and is removed only if that leaves it
    empty; anything else in them (a user's notes) stays, and so do symbolic links.
    """
    from vlctrl.results.figures import PRODUCTS as FIGURE_FILES
    from vlctrl.results.outputs import remove_products

    figures = out / FIGURES_DIR
    if not figures.is_dir() or figures.is_symlink():
        return
    for folder in sorted(figures.iterdir()):
        if folder.is_dir() and not folder.is_symlink():
            remove_products(folder, FIGURE_FILES)
            with contextlib.suppress(OSError):
                folder.rmdir()  # only if empty
    with contextlib.suppress(OSError):
        figures.rmdir()


def reproduce(
    out: Path,
    settings: ReproduceSettings | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    command: str = "vlctrl reproduce",
) -> Reproduction:
    """Run the reproduction into ``out`` (prepared by the caller); return what it measured.

    Args:
        out: The output directory (`vlctrl.results.outputs.prepare_output_dir`).
        settings: What to run (default: everything at the case files' duration and window).
        progress: Called with a one-line message at each stage.
        command: The command line, quoted at the top of the report.

    Raises:
        ConfigError: a case file, or a setting applied to it, is invalid (before any run).
    """
    settings = settings or ReproduceSettings()
    say = progress or (lambda _message: None)
    started = time.perf_counter()
    runs = plan(settings)

    cases, sweep, reruns = run_table_and_sweep(runs, say)
    table_wall = time.perf_counter() - started
    paper_level = select_paper_level_gains(sweep, "continuous")
    atomic_write_json(out / "reproduction.json", reproduction_json(cases, paper_level))
    atomic_write_json(out / "sweep.json", sweep.to_json())

    splits = runs.decompositions + paper_level_jobs(settings, paper_level.gains)
    say(
        f"recorded runs (figures, sag, drift): {len(runs.recorded)} runs; "
        f"{len(splits)} decompositions"
    )
    recorded_start = time.perf_counter()
    recorded, decompositions, analysis = run_recorded_and_analysis(
        runs, out / FIGURES_DIR, say, decompositions=splits
    )
    recorded_wall = time.perf_counter() - recorded_start

    reproduction = Reproduction(
        settings=settings,
        cases=cases,
        sweep=sweep,
        paper_level=paper_level,
        recorded=recorded,
        decompositions=decompositions,
        analysis=analysis,
        wall_time=WallTime(table_wall, recorded_wall, time.perf_counter() - started),
        versions=versions(),
        cpu_count=os.cpu_count(),
        command=command,
        continuous_reruns=reruns,
    )

    # analysis.json before the report, so that a report that fails to render loses no numbers
    total = time.perf_counter() - started
    reproduction = replace(reproduction, wall_time=replace(reproduction.wall_time, total_s=total))
    atomic_write_json(out / "analysis.json", json_safe(reproduction.analysis_json()))
    atomic_write_text(out / "report.md", render_report(reproduction, out))
    return reproduction
