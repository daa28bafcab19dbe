"""``vlctrl tune``: run the gain-tuning procedure of `vlctrl.studies.tuning` and print its table."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from vlctrl.cli import COMMANDS
from vlctrl.control.registry import check_controller
from vlctrl.errors import ConfigError
from vlctrl.scenario.gains import describe_gains
from vlctrl.studies.tuning import TuningRule, format_table, tune

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add ``tune`` to the CLI."""
    parser = subparsers.add_parser(
        "tune",
        help=COMMANDS["tune"],
        description="Sweep a controller's gains on the tuning scenario (3-link arm, circle, "
        "3 s) and pick the best that keeps peak torque within the budget and survives both "
        "gains doubled. See vlctrl/tuning.py for the rule.",
    )
    parser.add_argument(
        "controller",
        nargs="?",
        default="virtual-link",
        help="controller to tune (default virtual-link), or MODULE:NAME of one outside vlctrl "
        "that declares a gain_space",
    )
    parser.add_argument(
        "--torque-limit",
        type=float,
        default=TuningRule.torque_limit_nm,
        metavar="NM",
        help="peak torque budget per joint in N*m (default 1)",
    )
    parser.add_argument("--top", type=int, default=20, help="rows of the table to print")
    parser.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    """Tune and report."""
    check_controller(args.controller, imports_allowed=True)  # a name or MODULE:NAME, the user's
    if not args.torque_limit > 0:
        raise ConfigError(f"--torque-limit must be positive, got {args.torque_limit}")
    rule = TuningRule(torque_limit_nm=args.torque_limit)

    def progress(done: int, total: int) -> None:
        print(f"\r  {done}/{total} runs", end="", file=sys.stderr, flush=True)

    result = tune(args.controller, rule, progress=progress)
    print(file=sys.stderr)
    print(format_table(result, top=args.top))
    if result.best is None:
        print(f"no feasible gains for {args.controller} within {rule.torque_limit_nm:g} N*m")
        return 1
    g = result.best.gains
    print(
        f"tuned gains for {args.controller}: {describe_gains(args.controller, g)} "
        f"(kp = {g.kp:g}, ki = {g.ki:g}; RMS score {result.best.score_mm:.3g} mm, "
        f"peak torque {result.best.peak_torque_nm:.3g} N*m)"
    )
    return 0
