"""``vlctrl list``: the bundled scenarios, the registered controllers, trajectories, gain sets."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from vlctrl.cli import COMMANDS
from vlctrl.control.registry import CONTROLLERS, controller_names, plugin_names
from vlctrl.references.trajectories import TRAJECTORIES
from vlctrl.scenario.bundled import bundled_scenarios
from vlctrl.scenario.gains import TUNED_GAINS, describe_gains

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add ``list`` to the CLI."""
    parser = subparsers.add_parser("list", help=COMMANDS["list"])
    parser.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    """Print the bundled scenarios and the registries."""
    print("scenarios (vlctrl run NAME, vlctrl.load_scenario(NAME), from any directory):")
    for name, path in bundled_scenarios().items():
        print(f"  {name:24s} {_summary(path)}")
    print("controllers:")
    plugins = plugin_names()
    for name in controller_names():
        if name not in plugins:
            print(f"  {name:24s} {CONTROLLERS.summary(name)}")
    if plugins:
        print("controllers from installed packages (entry points vlctrl.controllers):")
        for name in plugins:
            print(f"  {name:24s} {CONTROLLERS.summary(name)}")
    print("  (any Controller subclass or factory outside vlctrl: --controller MODULE:NAME)")
    print("trajectories:")
    for name in TRAJECTORIES.names():
        print(f"  {name:24s} {TRAJECTORIES.summary(name)}")
    print("gain sets:")
    print(f"  {'paper':24s} Table III: Kp = 0.5 N s/m, Ki = 0.01 N/m (tip-PI controllers only)")
    for name, gains in TUNED_GAINS.items():
        print(f"  {'tuned (' + name + ')':24s} {describe_gains(name, gains)} (vlctrl tune)")
    return 0


def _summary(path: Path) -> str:
    """A bundled file's first comment line (what it is), without the ``#``."""
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
    return ""
