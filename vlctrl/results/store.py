"""A results store for large sweeps: one Parquet row per run, queried with DuckDB.

A sweep of thousands of runs (gains x conditions x trajectories x seeds) keeps
its records in ``runs.parquet`` beside ``results.json``: one row per run, the
run's record (`vlctrl.results.records.run_record`) flattened into columns
(nested keys joined by dots: ``gains.kp``, ``max_abs_error_mm.x``,
``conditions.seed``; lists stay lists), plus a manifest in every row, so that
rows of stores made on other machines or commits can be put side by side:

- ``store.commit``: the git commit of the vlctrl source that ran (``git
  describe --always --dirty``), or null outside a git checkout;
- ``store.created_utc``, ``store.machine`` (host, architecture, cores),
  ``store.python``, ``store.numba``, ``store.id`` (one per store written);
- ``versions.*``: the record's own library versions (vlctrl, MuJoCo, numpy);
- ``config_hash``: SHA-256 of the run's inputs (every record key that says
  what ran, none that says how it went), so that the same run made twice has
  the same hash;
- ``conditions.seed``: the run's seed.

`write_store` writes a store atomically (a temporary file, renamed when
complete), `open_store` opens one or several for queries. Queries are built
from column names checked against the store and values passed as parameters:
no text from a store or a command line is run as SQL.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import platform
import re
import subprocess
import uuid
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import orjson

from vlctrl.errors import ConfigError, OutputWriteError
from vlctrl.results.outputs import publish_temporary, temporary_for, write_error

if TYPE_CHECKING:
    import duckdb

__all__ = [
    "INPUT_KEYS",
    "STORE_FILE",
    "Filter",
    "Store",
    "config_hash",
    "manifest",
    "open_store",
    "parse_filter",
    "write_store",
]

STORE_FILE = "runs.parquet"

# The keys of a run record that say what ran (its config); the others say how it went.
INPUT_KEYS = (
    "scenario",
    "controller",
    "controller_parameters",
    "reduction",
    "split",
    "trajectory",
    "trajectory_parameters",
    "links",
    "lengths_m",
    "plane",
    "gains",
    "pi",
    "dt_s",
    "substeps",
    "integrator",
    "duration_s",
    "conditions",
    "window_s",
)

_OPERATORS = ("<=", ">=", "!=", "=", "<", ">", "~")
_FILTER = re.compile(r"^\s*([A-Za-z_][\w.\-]*)\s*(<=|>=|!=|=|<|>|~)\s*(.*?)\s*$", re.DOTALL)
_NUMERIC = ("BIGINT", "DOUBLE")


def config_hash(record: Mapping[str, Any]) -> str:
    """SHA-256 (hex) of a run record's inputs (`INPUT_KEYS`), in a canonical JSON form."""
    inputs = {key: record[key] for key in INPUT_KEYS if key in record}
    return hashlib.sha256(orjson.dumps(inputs, option=orjson.OPT_SORT_KEYS)).hexdigest()


def _commit() -> str | None:
    """``git describe --always --dirty`` of the vlctrl source tree, or None outside a checkout."""
    source = Path(__file__).resolve().parents[2]
    if not (source / ".git").exists():
        return None
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        done = subprocess.run(
            ["git", "-C", str(source), "describe", "--always", "--dirty"],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
        if done.returncode == 0 and done.stdout.strip():
            return done.stdout.strip()
    return None


def manifest() -> dict[str, Any]:
    """The columns every row of a store written now carries (`store.*`)."""
    import numba

    return {
        "store.id": uuid.uuid4().hex,
        "store.commit": _commit(),
        "store.created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "store.machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} cores",
        "store.python": platform.python_version(),
        "store.numba": numba.__version__,
    }


def write_store(
    records: Iterable[Mapping[str, Any]],
    folder: str | Path,
    *,
    extra: Mapping[str, Any] | None = None,
) -> Path:
    """Write ``folder/runs.parquet``: one row per run record, with the manifest in every row.

    Args:
        records: Run records (`vlctrl.results.records.run_record`), or any mappings of
            JSON values; a failed run's record may be ``{"scenario": ..., "error": ...}``.
        folder: Where to write (it must exist).
        extra: More columns for every row (strings, numbers or None; e.g.
            ``{"store.command": "vlctrl bench ..."}``).

    Returns:
        The path written. The file appears complete or not at all: it is written to
        a temporary file and renamed.

    Raises:
        OutputWriteError: the store could not be written.
    """
    import duckdb

    target = Path(folder) / STORE_FILE
    head = {**manifest(), **(extra or {})}
    constants = ", ".join(
        f"{_constant(value)} AS {_identifier(name)}" for name, value in head.items()
    )
    handle, lines = temporary_for(target.with_name(STORE_FILE + ".ndjson"))
    os.close(handle)
    handle, temporary = temporary_for(target)
    os.close(handle)
    try:
        count = 0
        with open(lines, "wb") as stream:
            for record in records:
                row = {**record, "config_hash": config_hash(record)}
                stream.write(orjson.dumps(row, option=orjson.OPT_SERIALIZE_NUMPY) + b"\n")
                count += 1
        connection = duckdb.connect()
        try:
            if count:
                # DuckDB reads the records' types from all of them (int and float together
                # become DOUBLE, a key missing in some records is null there), and the nested
                # tables are flattened here into dotted columns.
                table = connection.sql(
                    f"SELECT * FROM read_json({_literal(str(lines))}, "
                    "format = 'newline_delimited', sample_size = -1)"
                )
                flat = ", ".join(
                    f"{expression} AS {_identifier(name)}"
                    for name, expression in _flattened(table.columns, table.types)
                )
                query = (
                    f"SELECT {constants}, {flat} FROM read_json({_literal(str(lines))}, "
                    "format = 'newline_delimited', sample_size = -1)"
                )
            else:
                query = f"SELECT {constants} WHERE false"
            connection.execute(
                f"COPY ({query}) TO {_literal(str(temporary))} (FORMAT parquet, COMPRESSION zstd)"
            )
        finally:
            connection.close()
        publish_temporary(temporary, target)
    except OSError as exc:
        temporary.unlink(missing_ok=True)
        raise write_error(target, exc) from None
    except duckdb.Error as exc:
        temporary.unlink(missing_ok=True)
        raise OutputWriteError(f"could not write {target}: {type(exc).__name__}") from None
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    finally:
        lines.unlink(missing_ok=True)
    return target


def _flattened(names: Sequence[str], types: Sequence[Any]) -> list[tuple[str, str]]:
    """(dotted name, SQL expression) of every leaf of the records' nested tables.

    A value of no single type (DuckDB's JSON, or a key that is always null) is kept
    as text.
    """
    out: list[tuple[str, str]] = []

    def visit(name: str, expression: str, kind: Any) -> None:
        if kind.id == "struct":
            for child, child_kind in kind.children:
                visit(
                    f"{name}.{child}",
                    f"struct_extract({expression}, {_literal(child)})",
                    child_kind,
                )
            return
        text = str(kind)
        if "JSON" in text or "NULL" in text:
            cast = "VARCHAR[]" if kind.id == "list" else "VARCHAR"
            expression = f"CAST({expression} AS {cast})"
        out.append((name, expression))

    for name, kind in zip(names, types, strict=True):
        visit(name, _identifier(name), kind)
    return out


def _constant(value: Any) -> str:
    """A manifest value as a SQL constant: NULL, a number, or a string literal."""
    if value is None:
        return "NULL::VARCHAR"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float) and math.isfinite(value):
        return repr(float(value)) if isinstance(value, float) else str(value)
    return _literal(str(value))


def _literal(text: str) -> str:
    """``text`` as a SQL string literal (for names and paths we made, not values from users)."""
    return "'" + text.replace("'", "''") + "'"


def _identifier(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


@dataclass(frozen=True)
class Filter:
    """One condition on a column: ``column op value`` (op one of = != < <= > >= ~)."""

    column: str
    op: str
    value: str

    def __post_init__(self) -> None:
        if self.op not in _OPERATORS:
            raise ConfigError(f"--where: unknown operator {self.op!r} (use one of {_OPERATORS})")


def parse_filter(text: str) -> Filter:
    """``"gains.kp>=100"`` as a `Filter`.

    Raises:
        ConfigError: not of the form COLUMN OP VALUE.
    """
    found = _FILTER.match(text)
    if not found:
        raise ConfigError(
            "--where takes COLUMN OP VALUE with OP one of = != < <= > >= ~ "
            "(e.g. --where gains.kp>=100)"
        )
    return Filter(found[1], found[2], found[3])


@dataclass
class Store:
    """One or several stores, opened as one table with a ``source`` column (the path given).

    Attributes:
        sources: The store files, in the order given.
        types: Each column's DuckDB type.
    """

    sources: tuple[Path, ...]
    connection: duckdb.DuckDBPyConnection
    types: dict[str, str] = field(default_factory=dict)

    def close(self) -> None:
        """Close the DuckDB connection."""
        self.connection.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _column(self, name: str, *, what: str) -> str:
        if name not in self.types:
            near = [c for c in self.types if name.lower() in c.lower()][:5]
            hint = f" (did you mean {', '.join(near)}?)" if near else " (`--columns ?` lists them)"
            raise ConfigError(f"{what}: no column {name!r} in the store{hint}")
        return _identifier(name)

    def _where(self, filters: Sequence[Filter]) -> tuple[str, list[Any]]:
        clauses, values = [], []
        for f in filters:
            column = self._column(f.column, what="--where")
            kind = self.types[f.column]
            if f.op == "~":
                clauses.append(f"CAST({column} AS VARCHAR) ILIKE ?")
                values.append(f"%{f.value}%")
                continue
            clauses.append(f"{column} {f.op} ?")
            values.append(_typed(f, kind))
        return (" WHERE " + " AND ".join(clauses) if clauses else ""), values

    def count(self, filters: Sequence[Filter] = ()) -> int:
        """How many rows match every filter."""
        where, values = self._where(filters)
        row = self.connection.execute(f"SELECT count(*) FROM runs{where}", values).fetchone()
        return int(row[0]) if row else 0

    def rows(
        self,
        columns: Sequence[str],
        filters: Sequence[Filter] = (),
        *,
        sort: str | None = None,
        descending: bool = False,
        limit: int | None = None,
    ) -> list[tuple[Any, ...]]:
        """The given columns of the rows matching every filter."""
        chosen = ", ".join(self._column(c, what="--columns") for c in columns)
        where, values = self._where(filters)
        order = ""
        if sort is not None:
            order = f" ORDER BY {self._column(sort, what='--sort')}"
            order += " DESC NULLS LAST" if descending else " NULLS LAST"
        cap = f" LIMIT {int(limit)}" if limit is not None else ""
        return self.connection.execute(
            f"SELECT {chosen} FROM runs{where}{order}{cap}", values
        ).fetchall()

    def summary(
        self,
        group_by: Sequence[str],
        metric: str,
        filters: Sequence[Filter] = (),
        *,
        statistic: str = "median",
    ) -> list[tuple[Any, ...]]:
        """``statistic`` of ``metric`` and the row count per group, groups sorted.

        Args:
            group_by: The grouping columns (``source`` compares stores).
            metric: A numeric column.
            filters: Rows to keep.
            statistic: ``median``, ``mean``, ``min``, ``max``.
        """
        functions = {"median": "median", "mean": "avg", "min": "min", "max": "max"}
        if statistic not in functions:
            raise ConfigError(f"--stat: {statistic!r} is not one of {', '.join(functions)}")
        groups = ", ".join(self._column(c, what="--group-by") for c in group_by)
        value = self._column(metric, what="--metric")
        if self.types[metric] not in _NUMERIC:
            raise ConfigError(f"--metric: column {metric!r} is not numeric")
        where, values = self._where(filters)
        return self.connection.execute(
            f"SELECT {groups}, {functions[statistic]}({value}), count(*) FROM runs{where} "
            f"GROUP BY {groups} ORDER BY {groups}",
            values,
        ).fetchall()


def _typed(f: Filter, kind: str) -> Any:
    if kind in _NUMERIC:
        try:
            number = float(f.value)
        except ValueError:
            raise ConfigError(f"--where {f.column}: {f.value!r} is not a number") from None
        return number
    if kind == "BOOLEAN":
        if f.value.lower() not in ("true", "false"):
            raise ConfigError(f"--where {f.column}: give true or false")
        return f.value.lower() == "true"
    if f.op not in ("=", "!="):
        raise ConfigError(f"--where {f.column}: {kind} columns take = != or ~ only")
    return f.value


def _store_file(path: str | Path) -> Path:
    given = Path(path)
    target = given / STORE_FILE if given.is_dir() else given
    if not target.is_file():
        raise ConfigError(f"{given}: no results store there (no {STORE_FILE})")
    return target


def open_store(paths: Sequence[str | Path]) -> Store:
    """Open the stores at ``paths`` (each a ``runs.parquet`` or a folder holding one) as one.

    Columns are matched by name across stores (a column one store lacks is null
    in its rows); ``source`` is the path as given.

    Raises:
        ConfigError: a path holds no store, or a file is not a readable store.
    """
    import duckdb

    if not paths:
        raise ConfigError("give at least one results store (a folder with runs.parquet)")
    files = tuple(_store_file(p) for p in paths)
    connection = duckdb.connect()
    try:
        parts = []
        for given, file in zip(paths, files, strict=True):
            try:
                connection.execute(f"SELECT * FROM read_parquet({_literal(str(file))}) LIMIT 0")
            except duckdb.Error:
                raise ConfigError(f"{file}: not a readable Parquet results store") from None
            parquet = f"read_parquet({_literal(str(file))})"
            parts.append(f"SELECT {_literal(str(given))} AS source, * FROM {parquet}")
        connection.execute("CREATE VIEW runs AS " + " UNION ALL BY NAME ".join(parts))
        types = {
            str(name): str(kind)
            for name, kind in connection.execute(
                "SELECT column_name, column_type FROM (DESCRIBE runs)"
            ).fetchall()
        }
    except BaseException:
        connection.close()
        raise
    return Store(sources=files, connection=connection, types=types)
