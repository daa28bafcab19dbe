"""How fast the results store takes and answers a large sweep (`vlctrl.results.store`).

Makes N run records (default 100,000) from one real run's record of the paper's
Case I (a 0.05 s run, so every column a real record has is there), varied as a
sweep would vary them: gains (kp, ki), seeds, trajectories, controllers,
statuses and the metrics. Then it times, in this process, the wall clock and
the CPU time of every thread of the process (DuckDB runs on several), medians of
``--repeats``:

- ``ingest``: `write_store` of the N records to runs.parquet (the records as
  JSON lines, DuckDB's reading and flattening of them, its Parquet writer),
  goal under 10 s;
- ``open``: `open_store` of that file;
- four queries, each goal under 1 s: a count under two filters, the ten worst
  rows by error under a filter, the median error per controller and
  trajectory, and the same per store across two stores (a comparison).

    python bench/store.py [--rows 100000] [--repeats 3]

Prints the figures against their goals, writes bench/results/store.json and appends a row to
bench/results/history.jsonl (``--history``, see bench/history.py).
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from history import HISTORY, append_row, make_row

from vlctrl.api import load_scenario
from vlctrl.results.store import open_store, parse_filter, write_store
from vlctrl.studies.sweep import run_one

HERE = Path(__file__).resolve().parent
GOALS = {"ingest": 10.0, "query": 1.0}


def records(rows: int) -> list[dict[str, Any]]:
    """``rows`` records shaped like a real run's, varied as a sweep varies them."""
    scenario = load_scenario(
        str(HERE.parent / "scenarios" / "case1_circle.toml"), duration=0.05, window=(0.0, 0.05)
    )
    base = run_one(scenario).record
    assert base is not None
    rng = np.random.default_rng(0)
    controllers = ["virtual-link", "jacobian-transpose", "resolved-rate", "operational-space"]
    trajectories = ["circle", "eight", "knot"]
    out = []
    for i in range(rows):
        r = copy.deepcopy(base)
        r["controller"] = controllers[i % 4]
        r["trajectory"] = trajectories[(i // 4) % 3]
        r["gains"]["kp"] = float(10 ** rng.uniform(-1, 3))
        r["gains"]["ki"] = float(10 ** rng.uniform(-2, 6))
        r["conditions"]["seed"] = i % 32
        r["max_abs_error_mm"] = {"x": float(rng.lognormal()), "y": float(rng.lognormal())}
        r["rms_error_mm"] = {"x": float(rng.lognormal()), "y": float(rng.lognormal())}
        r["status"] = "diverged" if i % 97 == 0 else "completed"
        out.append(r)
    return out


def median_time(action: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median wall-clock and CPU seconds of ``action`` over ``repeats`` calls."""
    walls, cpus = [], []
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        action()
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    return statistics.median(walls), statistics.median(cpus)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--history", type=Path, default=HISTORY, help="the file the run's row is appended to"
    )
    args = parser.parse_args()
    made = records(args.rows)
    figures: dict[str, tuple[float, float]] = {}
    with tempfile.TemporaryDirectory() as folder:
        first, second = Path(folder) / "a", Path(folder) / "b"
        first.mkdir()
        second.mkdir()
        figures["ingest"] = median_time(lambda: write_store(made, first), args.repeats)
        write_store(made[: args.rows // 2], second)
        figures["open"] = median_time(lambda: open_store([first]).close(), args.repeats)
        filters = [parse_filter("controller=virtual-link"), parse_filter("gains.kp>=100")]
        with open_store([first]) as store, open_store([first, second]) as both:
            queries: dict[str, Callable[[], object]] = {
                "query: count under two filters": lambda: store.count(filters),
                "query: ten worst under a filter": lambda: store.rows(
                    ["gains.kp", "gains.ki", "rms_error_mm.x"],
                    [parse_filter("status=completed")],
                    sort="rms_error_mm.x",
                    descending=True,
                    limit=10,
                ),
                "query: median per controller x trajectory": lambda: store.summary(
                    ["controller", "trajectory"], "rms_error_mm.x"
                ),
                "query: median per store x controller": lambda: both.summary(
                    ["source", "controller"], "rms_error_mm.x"
                ),
            }
            for name, query in queries.items():
                figures[name] = median_time(query, args.repeats)
        size = (first / "runs.parquet").stat().st_size
    print(
        f"results store, {args.rows} rows ({size / 1e6:.1f} MB of Parquet), "
        f"medians of {args.repeats}; wall clock (CPU time of all threads):"
    )
    for name, (wall, cpu) in figures.items():
        goal = GOALS["query"] if name.startswith("query") else GOALS.get(name)
        verdict = (
            "" if goal is None else f"   goal < {goal:g} s: {'met' if wall < goal else 'NOT met'}"
        )
        print(f"  {name:44s} {wall:8.3f} s ({cpu:7.3f} s){verdict}")
    out = {
        "rows": args.rows,
        "repeats": args.repeats,
        "parquet_bytes": size,
        "wall_s": {name: wall for name, (wall, _) in figures.items()},
        "cpu_s": {name: cpu for name, (_, cpu) in figures.items()},
    }
    (HERE / "results" / "store.json").write_text(json.dumps(out, indent=2) + "\n")
    append_row(make_row("bench/store.py", out), args.history)


if __name__ == "__main__":
    main()
