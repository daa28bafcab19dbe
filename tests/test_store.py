"""The results store: records in, the same values out, queries as numpy answers them, bad input."""

from __future__ import annotations

import json
import math
import statistics
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vlctrl.cli import main
from vlctrl.errors import ConfigError
from vlctrl.results.store import (
    STORE_FILE,
    Filter,
    config_hash,
    open_store,
    parse_filter,
    write_store,
)


def _record(i: int) -> dict[str, Any]:
    """A record shaped like `run_record`'s (nested tables, lists, nulls), varied by i."""
    return {
        "scenario": f"s{i}",
        "controller": ["virtual-link", "resolved-rate", "mink"][i % 3],
        "gains": {"kp": 0.5 * i, "ki": 10.0**i if i < 300 else 1.0, "name": "sweep"},
        "links": 3 + i % 2,
        "lengths_m": [0.044] * (3 + i % 2),
        "conditions": {"seed": i % 4, "payload_kg": 0.0, "speed_rad_s": None},
        "max_abs_error_mm": {"x": 1.0 / (i + 1), "y": 2.0 / (i + 1)},
        "rms_error_mm": {"x": math.sqrt(i), "y": float(i % 7)},
        "peak_torque_nm": [float(i), None if i % 5 == 0 else 1.5, 2.0],
        "diverged": i % 10 == 9,
        "status": "diverged" if i % 10 == 9 else "completed",
        "wall_time_s": 0.1,
    }


@pytest.fixture(scope="module")
def store_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("store")
    write_store([_record(i) for i in range(60)], folder, extra={"store.command": "test"})
    return folder


def test_a_record_comes_back_value_for_value(store_dir: Path) -> None:
    with open_store([store_dir]) as store:
        columns = ["scenario", "gains.kp", "gains.ki", "links", "lengths_m", "conditions.seed",
                   "max_abs_error_mm.x", "peak_torque_nm", "diverged",
                   "conditions.speed_rad_s"]  # fmt: skip
        rows = store.rows(columns, sort="gains.kp")
    assert len(rows) == 60
    for i, row in enumerate(rows):
        r = _record(i)
        expected = (
            r["scenario"], r["gains"]["kp"], r["gains"]["ki"], r["links"], r["lengths_m"],
            r["conditions"]["seed"], r["max_abs_error_mm"]["x"], r["peak_torque_nm"],
            r["diverged"], None,
        )  # fmt: skip
        assert row == expected  # floats exactly: Parquet keeps every bit


def test_every_row_carries_the_manifest_and_its_config_hash(store_dir: Path) -> None:
    with open_store([store_dir]) as store:
        rows = store.rows(["store.id", "store.machine", "store.command", "config_hash"])
        assert {"store.commit", "store.created_utc", "store.python", "store.numba"} <= set(
            store.types
        )
    assert len({row[0] for row in rows}) == 1 and rows[0][1] and rows[0][2] == "test"
    assert sorted(row[3] for row in rows) == sorted(config_hash(_record(i)) for i in range(60))


def test_the_config_hash_is_of_the_inputs_only() -> None:
    a = _record(3) | {"scenario": "x", "controller": "c", "gains": {"kp": 1.0}}
    assert config_hash(a) == config_hash(a | {"rms_error_mm": {"x": 9.0}, "wall_time_s": 5.0})
    assert config_hash(a) != config_hash(a | {"gains": {"kp": 1.0 + 1e-12}})
    assert config_hash(a) == config_hash(dict(reversed(list(a.items()))))  # key order


def test_filters_sorting_and_summaries_answer_as_numpy_does(store_dir: Path) -> None:
    records = [_record(i) for i in range(60)]
    with open_store([store_dir]) as store:
        kept = [parse_filter("gains.kp>=10"), parse_filter("controller!=mink")]
        assert store.count(kept) == sum(
            r["gains"]["kp"] >= 10 and r["controller"] != "mink" for r in records
        )
        assert store.count([parse_filter("controller~LINK")]) == 20  # contains, any case
        worst = store.rows(["scenario"], [parse_filter("status=completed")],
                           sort="rms_error_mm.x", descending=True, limit=3)  # fmt: skip
        ranked = sorted((r for r in records if r["status"] == "completed"),
                        key=lambda r: -r["rms_error_mm"]["x"])  # fmt: skip
        assert [row[0] for row in worst] == [r["scenario"] for r in ranked[:3]]
        summary = store.summary(["controller"], "rms_error_mm.x", statistic="median")
    for controller, median, count in summary:
        values = [r["rms_error_mm"]["x"] for r in records if r["controller"] == controller]
        assert count == len(values)
        assert median == pytest.approx(statistics.median(values), rel=1e-12)


def test_two_stores_compare_by_source(store_dir: Path, tmp_path: Path) -> None:
    write_store([_record(i) | {"rms_error_mm": {"x": 100.0}} for i in range(10)], tmp_path)
    with open_store([store_dir, tmp_path / STORE_FILE]) as both:
        summary = both.summary(["source"], "rms_error_mm.x", statistic="max")
    assert summary == [
        (str(store_dir), max(math.sqrt(i) for i in range(60)), 60),
        (str(tmp_path / STORE_FILE), 100.0, 10),
    ]


def test_values_from_a_command_line_are_parameters_never_sql(store_dir: Path) -> None:
    with open_store([store_dir]) as store:
        assert store.count([parse_filter("scenario=s1' OR '1'='1")]) == 0
        assert store.count([parse_filter("scenario=s1")]) == 1
        with pytest.raises(ConfigError, match="COLUMN OP VALUE"):
            parse_filter('scenario"=1 OR "x=1')
        with pytest.raises(ConfigError, match="no column"):  # a name is checked, not quoted in
            store.count([Filter('scenario" = 1 OR "x', "=", "1")])


@pytest.mark.parametrize(
    ("where", "message"),
    [
        ("gains.kp>=many", "'many' is not a number"),
        ("status<completed", "take = != or ~ only"),
        ("nothing", "COLUMN OP VALUE"),
        ("gain.kp=1", "no column 'gain.kp'"),
        ("diverged=maybe", "true or false"),
    ],
)
def test_a_bad_filter_is_one_line_naming_it(store_dir: Path, where: str, message: str) -> None:
    with open_store([store_dir]) as store, pytest.raises(ConfigError, match=message):
        store.count([parse_filter(where)])


def test_a_file_that_is_not_a_store_is_refused_without_its_contents(tmp_path: Path) -> None:
    secret = tmp_path / "runs.parquet"
    secret.write_text("root:x:0:0:SECRET-7f3a first line\n")
    with pytest.raises(ConfigError) as refused:
        open_store([tmp_path])
    assert "not a readable Parquet results store" in str(refused.value)
    assert "SECRET-7f3a" not in str(refused.value)
    with pytest.raises(ConfigError, match="no results store there"):
        open_store([tmp_path / "missing"])


def test_an_interrupted_write_leaves_the_earlier_store_whole(tmp_path: Path) -> None:
    write_store([_record(i) for i in range(5)], tmp_path)
    before = (tmp_path / STORE_FILE).read_bytes()

    def records() -> Iterator[dict[str, Any]]:
        yield _record(0)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_store(records(), tmp_path)
    assert (tmp_path / STORE_FILE).read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [STORE_FILE]  # no temporaries left


def test_an_empty_sweep_writes_a_store_with_no_rows(tmp_path: Path) -> None:
    write_store([], tmp_path)
    with open_store([tmp_path]) as store:
        assert store.count() == 0 and "store.commit" in store.types


_leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**53), 2**53),
    st.floats(allow_nan=False, allow_infinity=False, width=64),
    st.text(max_size=8),
)
_keys = st.text("abcxyz_", min_size=1, max_size=4)


@given(st.lists(st.dictionaries(_keys, st.one_of(_leaf, st.dictionaries(_keys, _leaf, max_size=3)),
                                max_size=4), min_size=1, max_size=6))  # fmt: skip
def test_any_records_come_back_leaf_for_leaf(records: list[dict[str, Any]]) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        write_store(records, folder)
        with open_store([folder]) as store:
            leaves = [c for c in store.types if not c.startswith(("store.", "source"))]
            rows = store.rows(leaves)
            types = dict(store.types)
    assert len(rows) == len(records)
    # DuckDB keeps the records' order when it reads them in one thread; match by hash if not
    by_hash = {config_hash(r): r for r in records}
    for row in rows:
        got = dict(zip(leaves, row, strict=True))
        record = by_hash[got.pop("config_hash")] if "config_hash" in got else records[0]
        for name, value in got.items():
            path = name.split(".")
            original: Any = record
            for part in path:
                original = original.get(part) if isinstance(original, dict) else None
            if isinstance(original, dict):
                original = None  # a key that is a table in one record and a leaf in another
            if original is None or value is None:
                continue
            if types[name] == "DOUBLE":
                assert value == float(original)
            elif types[name] == "VARCHAR" and not isinstance(original, str):
                assert json.loads(value) == original
            else:
                assert value == original


def test_the_command_line_lists_filters_and_compares(
    store_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["results", str(store_dir), "--where", "controller=mink", "--columns", "gains.kp",
            "--sort", "gains.kp", "--limit", "3", "--format", "json"]  # fmt: skip
    assert main(argv) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows == [{"gains.kp": 0.5 * i} for i in (2, 5, 8)]
    assert main(["results", str(store_dir), "--group-by", "diverged", "--metric", "gains.kp",
                 "--stat", "max", "--format", "csv"]) == 0  # fmt: skip
    lines = capsys.readouterr().out.splitlines()
    assert lines == ["diverged,max(gains.kp),runs", "False,29,54", "True,29.5,6"]
    assert main(["results", str(store_dir)]) == 0
    assert "60" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv",
    [
        ["--where", "gains.kp>x", "--columns", "gains.kp"],
        ["--group-by", "controller"],
        ["--columns", "nope"],
        ["--limit", "-1", "--columns", "scenario"],
    ],
)
def test_command_line_mistakes_are_one_line_and_exit_2(
    store_dir: Path, capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    assert main(["results", str(store_dir), *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("vlctrl results: error:")


def test_a_real_run_record_goes_in_whole() -> None:
    """The record of a real (short) run: every leaf is a column of the right type."""
    import tempfile

    from vlctrl.api import load_scenario
    from vlctrl.studies.sweep import run_one

    root = Path(__file__).resolve().parents[1]
    scenario = load_scenario(str(root / "scenarios" / "case1_circle.toml"), duration=0.02,
                             window=(0.0, 0.02))  # fmt: skip
    record = run_one(scenario).record
    assert record is not None
    with tempfile.TemporaryDirectory() as folder:
        write_store([record], folder)
        with open_store([folder]) as store:
            (row,) = store.rows(["max_abs_error_mm.x", "gains.kp", "conditions.seed", "status",
                                 "versions.mujoco", "trajectory_parameters.offset"])  # fmt: skip
            kinds = store.types
    assert row == (
        record["max_abs_error_mm"]["x"], record["gains"]["kp"], record["conditions"]["seed"],
        record["status"], record["versions"]["mujoco"], record["trajectory_parameters"]["offset"],
    )  # fmt: skip
    assert kinds["max_abs_error_mm.x"] == "DOUBLE" and kinds["conditions.seed"] == "BIGINT"
    assert np.isfinite(row[0])
