"""Command-line flags that describe a scenario, merged over an optional scenario file.

Flags, keywords and TOML go through the same path: the flags are the scenario
settings (`vlctrl.scenario.loading.SETTINGS`, which the Python API takes as
keywords), merged over the file's mapping by
`vlctrl.scenario.loading.scenario_from_settings`, which validates the result once.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from typing import Any

from vlctrl.pipeline.scenarios import scenario_from_settings
from vlctrl.scenario.loading import SETTINGS, number_list
from vlctrl.scenario.loading import condition_overrides as loading_conditions
from vlctrl.scenario.specs import Scenario

__all__ = [
    "add_arm_arguments",
    "add_condition_arguments",
    "add_scenario_arguments",
    "condition_overrides",
    "scenario_from_args",
    "scenario_settings",
]

_number_list = number_list  # (vlctrl.cli.model reads its --lengths with it)


def add_arm_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags for the arm: --links, --lengths, --masses, --plane."""
    group = parser.add_argument_group("arm")
    group.add_argument("--links", type=int, metavar="N", help="number of links (>= 2; default 3)")
    group.add_argument(
        "--lengths",
        metavar="L[,L...]",
        help="link lengths in m: one value for all links or one per link "
        "(default 0.044, Table III)",
    )
    group.add_argument(
        "--masses",
        metavar="M[,M...]",
        help="link masses in kg: one value or one per link (default 0.01)",
    )
    group.add_argument(
        "--plane",
        choices=SETTINGS["plane"].choices,
        help="plane of motion: horizontal (gravity does no work, default) or "
        "vertical (gravity 9.81 m/s^2 in the plane)",
    )


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    """The scenario file positional and every scenario flag."""
    parser.add_argument(
        "scenario",
        nargs="?",
        metavar="SCENARIO.toml",
        help="scenario file; flags override what it says",
    )
    add_arm_arguments(parser)
    group = parser.add_argument_group("reference")
    group.add_argument(
        "--trajectory",
        metavar="NAME|FILE.csv",
        help="circle, eight, knot, or a CSV file of t,x,y[,vx,vy] (default circle)",
    )
    group.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="trajectory parameter, e.g. amplitude=0.005 (repeatable)",
    )
    group = parser.add_argument_group("controller")
    group.add_argument(
        "--controller",
        metavar="NAME",
        help="controller name (see `vlctrl list`; default virtual-link), or MODULE:NAME for a "
        "Controller subclass or factory outside vlctrl",
    )
    group.add_argument(
        "--reduction",
        choices=SETTINGS["reduction"].choices,
        help="virtual-link reduction (default real-virtual, the paper's)",
    )
    group.add_argument(
        "--split",
        type=int,
        metavar="K",
        help="real links in the first of the two links (default 1, or ceil(N/2) "
        "for virtual-virtual)",
    )
    group.add_argument(
        "--pi",
        choices=SETTINGS["pi"].choices,
        help="the tip-velocity PI: tustin, a digital PI at the control step (default), or "
        "continuous, the paper's continuous-time PI integrated with the arm",
    )
    group.add_argument("--gains", metavar="SET", help="named gain set: paper (default) or tuned")
    group.add_argument("--kp", type=float, help="proportional gain on tip-velocity error [N s/m]")
    group.add_argument("--ki", type=float, help="integral gain on tip-velocity error [N/m]")
    add_condition_arguments(parser)
    group = parser.add_argument_group("simulation")
    group.add_argument("--duration", type=float, metavar="S", help="run length in s (default 5)")
    group.add_argument("--dt", type=float, metavar="S", help="control step in s (default 1e-4)")
    group.add_argument(
        "--substeps", type=int, metavar="K", help="MuJoCo steps per control step (default 1)"
    )
    group.add_argument(
        "--integrator",
        choices=SETTINGS["integrator"].choices,
        help="MuJoCo integrator (default rk4)",
    )
    group.add_argument(
        "--window",
        type=float,
        nargs="+",
        metavar="S",
        help="metric window START [END] in s (default 1 s to the end)",
    )
    group.add_argument(
        "--name", help="scenario name (default from the file, or trajectory-controller)"
    )


def add_condition_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags for the run's conditions (the scenario's ``[conditions]`` table)."""
    group = parser.add_argument_group("conditions (all off by default: the nominal run)")
    group.add_argument(
        "--payload", type=float, metavar="KG", help="point mass at the tip, in the plant only [kg]"
    )
    group.add_argument(
        "--noise-q", type=float, metavar="RAD", help="std of the noise on the joint angles seen"
    )
    group.add_argument(
        "--noise-qd", type=float, metavar="RAD_S", help="std of the noise on the joint rates seen"
    )
    group.add_argument("--seed", type=int, metavar="N", help="seed of the noise (default 0)")
    group.add_argument(
        "--torque-limit",
        metavar="NM[,NM...]",
        help="actuator saturation [N m]: one value or one per joint",
    )
    group.add_argument(
        "--delay", type=int, metavar="K", help="the controller sees the state K control steps late"
    )
    group.add_argument(
        "--friction", type=float, metavar="NM", help="Coulomb friction at every joint [N m]"
    )
    group.add_argument("--push", metavar="FX,FY", help="a force at the tip [N] ...")
    group.add_argument(
        "--push-window", type=float, nargs=2, metavar=("T0", "T1"), help="... from T0 to T1 [s]"
    )
    group.add_argument(
        "--speed",
        type=float,
        metavar="W",
        help="the reference's base angular rate [rad/s] (circle omega, eight 4 pi f0, knot b; "
        "default 10, Table III)",
    )


ALLOW_IMPORTS_HELP = (
    "import the controller module (MODULE:NAME) that a scenario or bench file names: files "
    "run no code without it (a module given with --controller is imported anyway)"
)


def add_allow_imports_argument(parser: argparse.ArgumentParser) -> None:
    """``--allow-imports``: the user's opt-in to the code a file names."""
    parser.add_argument("--allow-imports", action="store_true", help=ALLOW_IMPORTS_HELP)


def scenario_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The scenario settings the flags give (`vlctrl.scenario.loading.SETTINGS`), as parsed.

    ``--param`` is the list of its ``KEY=VALUE`` items; the others are the
    flags' values (a list flag's text, such as ``0.05,0.04``, as written).
    """
    return {
        key: getattr(args, "param" if key == "params" else key)
        for key in SETTINGS
        if hasattr(args, "param" if key == "params" else key)
    }


def condition_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The ``[conditions]`` keys the condition flags set."""
    return loading_conditions(vars(args))


def scenario_from_args(
    args: argparse.Namespace, base: Mapping[str, Any] | None = None, source: str | None = None
) -> Scenario:
    """The validated scenario the file (if any) and the flags describe together.

    ``base``, if given, is the scenario mapping the flags override instead of
    the file's, ``source`` its name in errors.
    """
    return scenario_from_settings(
        scenario_settings(args),
        file=args.scenario,
        base=base,
        source=source,
        allow_imports=bool(getattr(args, "allow_imports", False)),
    )
