"""``vlctrl list``: the registered controllers (installed plug-ins too), trajectories, gain sets."""

from __future__ import annotations

import argparse
from typing import Any

from vlctrl.cli import COMMANDS
from vlctrl.control.registry import CONTROLLERS, controller_names, plugin_names
from vlctrl.references.trajectories import TRAJECTORIES
from vlctrl.scenario.gains import TUNED_GAINS, describe_gains

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add ``list`` to the CLI."""
    parser = subparsers.add_parser("list", help=COMMANDS["list"])
    parser.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    """Print the registries."""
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
