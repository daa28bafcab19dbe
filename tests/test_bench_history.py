"""bench/history.py: one row per benchmark run in bench/results/history.jsonl."""

from __future__ import annotations

import datetime
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
from helpers import REPO

sys.path.insert(0, str(REPO / "bench"))
import history

RESULTS = REPO / "bench" / "results"
KEYS = ("script", "command", "commit", "dirty", "date", "machine", "versions", "figures")


def test_a_row_names_the_commit_the_date_the_machine_and_the_versions(tmp_path: Path) -> None:
    path = tmp_path / "history.jsonl"
    figures = {"closed_loop_over_bare": 0.96, "batch": {"arms": 256}}
    first = history.make_row("bench/perf.py", figures, argv=["--quick"])
    history.append_row(first, path)
    history.append_row(history.make_row("bench/batch_overhead.py", {"arms": 128}, argv=[]), path)

    lines = path.read_text().splitlines()
    assert len(lines) == 2 and all(json.loads(line)["figures"] for line in lines)
    rows = history.read_rows(path)
    assert [row["script"] for row in rows] == ["bench/perf.py", "bench/batch_overhead.py"]
    row = rows[0]
    assert tuple(row) == KEYS
    assert row["command"] == "python bench/perf.py --quick"
    assert row["figures"] == figures
    head = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True, check=False
    )
    if head.returncode == 0:
        assert row["commit"] == head.stdout.strip() and isinstance(row["dirty"], bool)
    assert row["date"].endswith("Z")
    written = datetime.datetime.fromisoformat(row["date"].replace("Z", "+00:00"))
    now = datetime.datetime.now(datetime.UTC)
    assert abs((now - written).total_seconds()) < 600
    assert row["versions"]["numpy"] == np.__version__
    assert row["versions"]["python"] == ".".join(map(str, sys.version_info[:3]))
    assert row["machine"]["cores"] and row["machine"]["system"]


def test_the_stored_history_is_one_json_row_per_line_oldest_first() -> None:
    rows = history.read_rows(RESULTS / "history.jsonl")
    assert rows
    for row in rows:
        assert set(KEYS) <= set(row), row
        assert row["commit"] is None or re.fullmatch(r"[0-9a-f]{40}", row["commit"])
        assert row["script"] and isinstance(row["figures"], dict)
    dates = [row["date"] for row in rows]
    assert dates == sorted(dates)


def test_no_result_file_is_named_by_a_commit() -> None:
    named = [p.name for p in RESULTS.iterdir() if re.search(r"-[0-9a-f]{7,40}\.json$", p.name)]
    assert named == []


def test_the_summary_gives_each_row_its_headline_figures() -> None:
    perf = {"repeats": 5, "closed_loop_over_bare": 0.955, "batched_over_bare_batched": 0.862}
    rows = [
        history.make_row("bench/perf.py", perf, argv=[]),
        history.make_row("scratch", {"a": "1-2", "b": 3, "c": 4, "d": {"e": 5}}, argv=[]),
        history.make_row("bench/batch_overhead.py", {"rest_over_controlled": "0.77-0.80"}, argv=[]),
    ]
    perf_line, scratch_line, partial_line = history.summary(rows)
    assert partial_line.endswith("bench/batch_overhead.py  rest_over_controlled 0.77-0.80")
    assert perf_line.endswith(
        "bench/perf.py  closed_loop_over_bare 0.955, batched_over_bare_batched 0.862"
    )
    assert scratch_line.endswith("scratch  a 1-2, b 3")
    assert perf_line.split()[:2] == [rows[0]["date"], (rows[0]["commit"] or "-")[:7]]
