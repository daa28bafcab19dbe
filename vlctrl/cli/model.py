"""``vlctrl model``: print the MJCF of an arm, to open in MuJoCo's viewer."""

from __future__ import annotations

import argparse
from typing import Any

from vlctrl.arm.model import compile_mjcf, render_mjcf
from vlctrl.cli import COMMANDS
from vlctrl.cli.scenario_args import add_arm_arguments
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.scenario.specs import positive

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add ``model`` to the CLI."""
    parser = subparsers.add_parser(
        "model",
        help=COMMANDS["model"],
        description="Print the MJCF that models/planar_n.xml.j2 renders for these arm flags "
        "(checked to compile). Save it and open it with `python -m mujoco.viewer --mjcf FILE`.",
    )
    add_arm_arguments(parser)
    parser.add_argument("--dt", type=float, metavar="S", help="MuJoCo timestep in s (default 1e-4)")
    parser.add_argument(
        "--integrator",
        choices=("rk4", "euler", "implicitfast", "implicit"),
        help="MuJoCo integrator (default rk4)",
    )
    parser.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    """Render, compile-check and print."""
    arm = {
        key: value
        for key, value in (("links", args.links), ("plane", args.plane))
        if value is not None
    }
    from vlctrl.cli.scenario_args import _number_list

    if args.lengths is not None:
        arm["lengths"] = _number_list(args.lengths, "--lengths")
    if args.masses is not None:
        arm["masses"] = _number_list(args.masses, "--masses")
    sim: dict[str, Any] = {"window": [0.0]}
    if args.integrator is not None:
        sim["integrator"] = args.integrator
    if args.dt is not None:
        # --dt is MuJoCo's timestep; `model` runs nothing, so the duration is one step.
        sim["dt"] = sim["duration"] = positive(args.dt, "--dt")
    scenario = scenario_from_mapping({"arm": arm, "sim": sim}, source="command line")
    mjcf = render_mjcf(scenario.arm, scenario.sim)
    compile_mjcf(mjcf)
    print(mjcf, end="")
    return 0
