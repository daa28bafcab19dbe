"""Property tests of the files vlctrl reads: CSV paths, bench configs, MCAP logs for inspect.

Whatever the file holds, the outcome is what it describes or a one-line
`VlctrlError`, never another exception; an accepted bench config round-trips
through matrix.toml; `vlctrl inspect` prints a report and exits 0 or 2 with one
line, whatever the metadata, the /tip messages or the damage.
"""

from __future__ import annotations

import atexit
import contextlib
import io
import json
import shutil
import tempfile
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from helpers import write_mcap
from hypothesis import given
from hypothesis import strategies as st
from strategies import bench_configs, csv_files, hostile_text

from vlctrl.cli import main
from vlctrl.errors import VlctrlError
from vlctrl.references.trajectories import make_trajectory
from vlctrl.results.log_reader import format_report, read_log
from vlctrl.studies.bench import (
    full_matrix,
    load_matrix,
    matrix_from_mapping,
    matrix_to_mapping,
    plan,
)

FOLDER = Path(tempfile.mkdtemp(prefix="vlctrl-file-properties-"))
atexit.register(shutil.rmtree, FOLDER, True)
START = np.array([0.0193, 0.1097])


def refused_in_one_line(exc: VlctrlError) -> None:
    assert str(exc) and "\n" not in str(exc), str(exc)


# -- CSV ------------------------------------------------------------------------------------


@given(csv_files(), st.sampled_from(["absolute", "initial-tip"]))
def test_any_csv_file_is_a_trajectory_or_one_line(payload: bytes, origin: str) -> None:
    path = FOLDER / "path.csv"
    path.write_bytes(payload)
    try:
        trajectory = make_trajectory("csv", {"path": str(path), "origin": origin}, START)
    except VlctrlError as exc:
        refused_in_one_line(exc)
        return
    t = np.linspace(0.0, trajectory.end_time(), 7)
    assert trajectory.position(t).shape == (7, 2)
    assert trajectory.velocity(t).shape == (7, 2)
    if origin == "initial-tip":
        np.testing.assert_allclose(trajectory.position(0.0), START, atol=1e-12)


# -- bench configs --------------------------------------------------------------------------


@given(bench_configs())
def test_any_bench_config_is_a_plan_or_one_line(data: dict[str, Any]) -> None:
    try:
        matrix = matrix_from_mapping(data, full_matrix(), source="bench config")
        bench_plan = plan(matrix)
    except VlctrlError as exc:
        refused_in_one_line(exc)
        return
    assert bench_plan.runs
    # matrix.toml, as the bench writes it, reads back to the same matrix.
    text = tomli_w.dumps(matrix_to_mapping(matrix))
    assert matrix_from_mapping(tomllib.loads(text), full_matrix()) == matrix


@given(bench_configs())
def test_any_bench_config_file_is_a_matrix_or_one_line(data: dict[str, Any]) -> None:
    try:
        text = tomli_w.dumps(data)
    except (TypeError, ValueError):  # not a TOML document
        return
    path = FOLDER / "bench.toml"
    path.write_text(text, encoding="utf-8")
    try:
        load_matrix(path, full_matrix())
    except VlctrlError as exc:
        refused_in_one_line(exc)
        assert "scenario file" not in str(exc)


# -- MCAP metadata and messages for inspect ----------------------------------------------------

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | hostile_text,
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(hostile_text, inner, max_size=3),
    max_leaves=8,
)
record = st.dictionaries(
    st.sampled_from(
        ["status", "reason", "end_time_s", "steps_completed", "steps_planned", "rate_hz",
         "stride_steps", "dt_s", "json"]
    ) | hostile_text,
    hostile_text | st.floats().map(repr) | json_values.map(json.dumps),
    max_size=5,
)  # fmt: skip
metadata = st.dictionaries(
    st.sampled_from(["scenario", "status", "log", "versions"]) | hostile_text, record, max_size=4
)
tip_messages = st.none() | st.lists(
    json_values
    | st.fixed_dictionaries(
        {
            "step": st.integers() | json_values,
            "reference": st.fixed_dictionaries(
                {"position": st.fixed_dictionaries({"x": st.floats(), "y": json_values})}
            ),
            "actual": json_values,
        }
    ),
    max_size=5,
)


def inspect(path: Path) -> tuple[int, str, str]:
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(["inspect", str(path)])
    return code, stdout.getvalue(), stderr.getvalue()


@given(metadata, tip_messages, st.sampled_from(['{"arm": {"links": 4}}', "null", "[]"]))
def test_inspect_reads_any_metadata_and_tip_messages(
    records: dict[str, dict[str, str]], tip: list[Any] | None, scenario_json: str
) -> None:
    if "scenario" in records and "json" not in records["scenario"]:
        records["scenario"]["json"] = scenario_json
    path = write_mcap(FOLDER / "log.mcap", metadata=records, tip=tip)
    log = read_log(path)
    assert not log.truncated
    report = format_report(log)
    code, out, err = inspect(path)
    assert "Traceback" not in err
    assert (code, err) == (0, "") or (code == 2 and len(err.strip().splitlines()) == 1)
    assert out.strip() == report.strip()


_VALID_LOG: list[bytes] = []


def valid_log() -> bytes:
    """A small log of a real run (made once)."""
    if not _VALID_LOG:
        out = FOLDER / "real"
        with contextlib.redirect_stdout(io.StringIO()):
            code = main(["run", "--duration", "0.05", "--window", "0", "--log-rate", "2000",
                         "--no-figures", "--out", str(out), "--force"])  # fmt: skip
        assert code == 0
        _VALID_LOG.append((out / "run.mcap").read_bytes())
    return _VALID_LOG[0]


@given(st.data())
def test_inspect_of_a_damaged_or_cut_log_is_a_report_and_at_most_one_line(
    data: st.DataObject,
) -> None:
    payload = bytearray(valid_log())
    for _ in range(data.draw(st.integers(0, 3))):
        at = data.draw(st.integers(0, len(payload) - 1))
        payload[at] = data.draw(st.integers(0, 255))
    if data.draw(st.booleans()):
        payload = payload[: data.draw(st.integers(0, len(payload)))]
    path = FOLDER / "damaged.mcap"
    path.write_bytes(bytes(payload))
    code, _, err = inspect(path)
    assert "Traceback" not in err
    assert code in (0, 2), err
    if code == 2:
        assert len(err.strip().splitlines()) == 1, err
