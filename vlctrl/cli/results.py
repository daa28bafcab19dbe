"""``vlctrl results``: show, filter and compare results stores (``runs.parquet``).

vlctrl results runs/bench                            # what each store holds
vlctrl results runs/bench --where controller=virtual-link --columns gains.kp,rms_error_mm.x
vlctrl results A B --group-by source,controller --metric rms_error_mm.x   # compare stores
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections.abc import Sequence
from typing import Any

import orjson

from vlctrl.cli import COMMANDS
from vlctrl.errors import ConfigError
from vlctrl.results.store import Filter, Store, open_store, parse_filter

__all__ = ["register"]

_SUMMARY_COLUMNS = ("store.commit", "store.machine", "store.created_utc")


def register(subparsers: Any) -> None:
    """Add ``results`` to the CLI."""
    parser = subparsers.add_parser(
        "results",
        help=COMMANDS["results"],
        description="Show, filter and compare results stores: the runs.parquet that "
        "`vlctrl bench` writes beside results.json, one row per run. With no option, "
        "what each store holds; --columns lists rows; --group-by with --metric compares.",
    )
    parser.add_argument("stores", nargs="+", metavar="STORE", help="a runs.parquet or its folder")
    parser.add_argument(
        "--where",
        action="append",
        default=[],
        metavar="COLUMN OP VALUE",
        help="keep rows where it holds; OP one of = != < <= > >= ~ (contains); repeatable",
    )
    parser.add_argument(
        "--columns", help="comma-separated columns to list (`--columns ?` names them)"
    )
    parser.add_argument("--sort", metavar="COLUMN", help="sort the rows listed by this column")
    parser.add_argument("--desc", action="store_true", help="sort descending")
    parser.add_argument("--limit", type=int, default=20, help="rows listed at most (default 20)")
    parser.add_argument(
        "--group-by", metavar="COLUMNS", help="comma-separated; `source` compares stores"
    )
    parser.add_argument(
        "--metric", metavar="COLUMN", help="the numeric column --group-by summarises"
    )
    parser.add_argument(
        "--stat", default="median", choices=("median", "mean", "min", "max"), help="default median"
    )
    parser.add_argument("--format", default="table", choices=("table", "csv", "json"))
    parser.set_defaults(handler=handle)


def _names(text: str, flag: str) -> list[str]:
    names = [name.strip() for name in text.split(",") if name.strip()]
    if not names:
        raise ConfigError(f"{flag}: give at least one column name")
    return names


def handle(args: argparse.Namespace) -> int:
    """Open the stores, answer the question asked, print it."""
    if args.limit < 0:
        raise ConfigError(f"--limit must be 0 or more, got {args.limit}")
    if (args.group_by is None) != (args.metric is None):
        raise ConfigError("--group-by and --metric go together")
    filters = [parse_filter(text) for text in args.where]
    with open_store(args.stores) as store:
        if args.columns is not None and args.columns.strip() == "?":
            _print(["column", "type"], list(store.types.items()), args.format)
            return 0
        if args.group_by is not None:
            groups = _names(args.group_by, "--group-by")
            rows = store.summary(groups, args.metric, filters, statistic=args.stat)
            _print([*groups, f"{args.stat}({args.metric})", "runs"], rows, args.format)
            return 0
        if args.columns is not None:
            columns = _names(args.columns, "--columns")
            rows = store.rows(
                columns, filters, sort=args.sort, descending=args.desc, limit=args.limit
            )
            _print(columns, rows, args.format)
            shown, total = len(rows), store.count(filters)
            if shown < total and args.format == "table":
                print(f"({shown} of {total} rows; --limit shows more)")
            return 0
        summary = [
            (str(given), store.count([*filters, _source_filter(given)]), *head)
            for given, head in _heads(store, args.stores)
        ]
        _print(["store", "runs", *_SUMMARY_COLUMNS], summary, args.format)
    return 0


def _source_filter(given: str) -> Filter:
    return Filter("source", "=", str(given))


def _heads(store: Store, given: Sequence[str]) -> list[tuple[str, tuple[Any, ...]]]:
    """Each store's manifest (commit, machine, date) from its first row."""
    present = [c for c in _SUMMARY_COLUMNS if c in store.types]
    out = []
    for name in given:
        rows = store.rows(present, [_source_filter(name)], limit=1) if present else []
        head = dict(zip(present, rows[0], strict=True)) if rows else {}
        out.append((name, tuple(head.get(c) for c in _SUMMARY_COLUMNS)))
    return out


def _text(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else str(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_text(v) for v in value) + "]"
    return str(value)


def _print(header: Sequence[str], rows: Sequence[Sequence[Any]], form: str) -> None:
    if form == "json":
        out = [dict(zip(header, row, strict=True)) for row in rows]
        sys.stdout.write(orjson.dumps(out, option=orjson.OPT_INDENT_2, default=str).decode() + "\n")
        return
    if form == "csv":
        writer = csv.writer(sys.stdout)
        writer.writerow(header)
        writer.writerows([[_text(v) for v in row] for row in rows])
        return
    cells = [[_text(v) for v in row] for row in rows]
    widths = [max([len(h), *(len(r[i]) for r in cells)]) for i, h in enumerate(header)]
    print("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)).rstrip())
    for row in cells:
        print("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
