"""One row per benchmark run, appended to ``bench/results/history.jsonl``.

Each bench script that measures speed (``bench/perf.py``, ``bench/batch_overhead.py``)
keeps its latest full output in its own JSON file and also appends one row here, so
that figures from different commits sit side by side in one file instead of in files
named by hash. A row is one JSON object on one line:

- ``script``: the script that ran, relative to the repository (``bench/perf.py``);
- ``command``: its command line as run;
- ``commit``: the git commit of the checkout (40 hex digits), or null outside git;
  ``dirty``: whether tracked files differed from it (null outside git);
- ``date``: when the row was written, UTC, ISO 8601 to the second;
- ``machine``: ``platform``'s description of the machine (CPU, cores, system);
- ``versions``: python, mujoco, numba, numpy and vlctrl (null for one not installed);
- ``figures``: what the script printed, as the script's own JSON holds it.

Rows converted from earlier result files and docs tables also carry ``source`` (where the
figures came from) and ``note``. Read the file with `read_rows`; ``python bench/history.py``
prints one line per row: date, commit, script and its headline figures.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
HISTORY = REPO / "bench" / "results" / "history.jsonl"
PACKAGES = ("mujoco", "numba", "numpy", "vlctrl")


def _git(*argv: str) -> str | None:
    """Output of ``git -C REPO ARGV`` without its trailing newline, or None if git fails."""
    try:
        done = subprocess.run(
            ["git", "-C", str(REPO), *argv],
            capture_output=True,
            text=True,
            timeout=30,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def commit() -> tuple[str | None, bool | None]:
    """The checkout's commit and whether tracked files differ from it (None, None outside git)."""
    head = _git("rev-parse", "HEAD")
    if head is None:
        return None, None
    status = _git("status", "--porcelain", "--untracked-files=no")
    return head, None if status is None else bool(status)


def machine() -> dict[str, Any]:
    """The machine as ``platform`` and ``/proc/cpuinfo`` describe it."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "system": f"{platform.system()} {platform.release()}",
        "platform": platform.platform(),
    }


def versions() -> dict[str, str | None]:
    """Python's version and the installed versions of the packages a run's speed depends on."""
    found: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = None
    return found


def make_row(script: str, figures: dict[str, Any], argv: list[str] | None = None) -> dict[str, Any]:
    """The history row of one run of ``script`` (a path relative to the repository)."""
    head, dirty = commit()
    now = datetime.datetime.now(datetime.UTC).replace(microsecond=0)
    return {
        "script": script,
        "command": " ".join(["python", script, *(sys.argv[1:] if argv is None else argv)]),
        "commit": head,
        "dirty": dirty,
        "date": now.isoformat().replace("+00:00", "Z"),
        "machine": machine(),
        "versions": versions(),
        "figures": figures,
    }


def append_row(row: dict[str, Any], path: Path = HISTORY) -> None:
    """Append ``row`` to ``path`` as one line of JSON (the file is created if missing).

    One ``write`` of one line in append mode: rows of runs that finish at the same time
    do not interleave.
    """
    line = json.dumps(row, sort_keys=False, allow_nan=False) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a", encoding="utf-8") as out:
        out.write(line)


def read_rows(path: Path = HISTORY) -> list[dict[str, Any]]:
    """Every row of ``path``, oldest first."""
    text = path.read_text(encoding="utf-8")
    return [json.loads(line) for line in text.splitlines() if line.strip()]


# The figures `summary` prints for each script's rows, by key path in ``figures``.
HEADLINES: dict[str, tuple[tuple[str, ...], ...]] = {
    "bench/perf.py": (("closed_loop_over_bare",), ("batched_over_bare_batched",)),
    "bench/batch_overhead.py": (("median", "rest_over_controlled"), ("median_no_physics_us",)),
}


def _get(figures: dict[str, Any], path: tuple[str, ...]) -> Any:
    """``figures[path[0]][path[1]]...``, or None where a key is missing."""
    value: Any = figures
    for key in path:
        value = value.get(key) if isinstance(value, dict) else None
    return value


def summary(rows: list[dict[str, Any]]) -> list[str]:
    """One line per row: date, commit, script and its headline figures.

    The headline figures are those `HEADLINES` names for the row's script, where the row has
    them; else its first two figures that are numbers or text.
    """
    lines = []
    for row in rows:
        shown = []
        paths = [p for p in HEADLINES.get(row["script"], ()) if _get(row["figures"], p) is not None]
        if not paths:
            plain = [k for k, v in row["figures"].items() if isinstance(v, int | float | str)]
            paths = [(key,) for key in plain[:2]]
        for path in paths:
            value = _get(row["figures"], path)
            if value is not None:
                text = f"{value:.3g}" if isinstance(value, float) else str(value)
                shown.append(f"{path[-1]} {text}")
        commit_id = (row.get("commit") or "-")[:7]
        lines.append(f"{row['date']}  {commit_id:7s}  {row['script']}  {', '.join(shown)}".rstrip())
    return lines


if __name__ == "__main__":
    for line in summary(read_rows()):
        print(line)
