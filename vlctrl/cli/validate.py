"""``vlctrl validate``: one scenario in MuJoCo and in the bond-graph reference, compared."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from vlctrl.bondgraph import METHODS
from vlctrl.bondgraph_ref import (
    DEFAULT_ATOL,
    DEFAULT_PAD_STIFFNESS,
    DEFAULT_RTOL,
    FORMULATIONS,
    check_modelled_controller,
)
from vlctrl.cli import COMMANDS
from vlctrl.cli.run import default_out_dir
from vlctrl.cli.scenario_args import (
    add_allow_imports_argument,
    add_scenario_arguments,
    scenario_from_args,
)
from vlctrl.errors import ConfigError, VlctrlError
from vlctrl.results.outputs import atomic_write_json, claim_output_dir, json_safe
from vlctrl.scenario.loading import load_scenario_file
from vlctrl.scenario.specs import Scenario, non_negative, positive
from vlctrl.studies.validation import PRODUCTS, validate, write_validation

__all__ = ["DEFAULT_DURATION_S", "register"]

DEFAULT_DURATION_S = 2.0
EXIT_DIVERGED = 3


def register(subparsers: Any) -> None:
    """Add ``validate`` to the CLI."""
    parser = subparsers.add_parser(
        "validate",
        help=COMMANDS["validate"],
        description="Run a scenario in MuJoCo and in the independent bond-graph reference "
        "(vlctrl.bondgraph_ref: the paper's Fig. 2 arm and Fig. 8 controller), and write "
        "DIR/validation.json (the largest tip and joint deviations, solver settings, wall "
        "times) and DIR/validation.png (both tip paths, the deviations over time). "
        f"Default duration {DEFAULT_DURATION_S:g} s; --controller none for free motion.",
    )
    add_scenario_arguments(parser)
    add_allow_imports_argument(parser)
    for action in parser._actions:  # the shared flag's help states `vlctrl run`'s default
        if "--duration" in action.option_strings:
            action.help = (
                f"run length in s (default {DEFAULT_DURATION_S:g}, or the scenario file's)"
            )
    group = parser.add_argument_group("bond-graph reference")
    group.add_argument(
        "--formulation",
        choices=FORMULATIONS,
        default="exact",
        help="exact: dependent inertias resolved as an I-field (default); pads: the paper's "
        "soft pads (stiff C + R)",
    )
    group.add_argument(
        "--pad-stiffness",
        type=float,
        metavar="K",
        help=f"pad stiffness in N/m (pads only; default {DEFAULT_PAD_STIFFNESS:g})",
    )
    group.add_argument(
        "--pad-damping",
        type=float,
        metavar="C",
        help="pad damping in N s/m (pads only; default: critical for each link mass)",
    )
    group.add_argument(
        "--method",
        choices=METHODS,
        default="LSODA",
        help="solve_ivp method (default LSODA, which turns to BDF where the pads are stiff)",
    )
    group.add_argument(
        "--rtol",
        type=float,
        default=DEFAULT_RTOL,
        help=f"relative tolerance (default {DEFAULT_RTOL:g})",
    )
    group.add_argument(
        "--atol",
        type=float,
        default=DEFAULT_ATOL,
        help=f"absolute tolerance (default {DEFAULT_ATOL:g})",
    )
    parser.add_argument(
        "--out", type=Path, metavar="DIR", help="output directory (default runs/NAME-validation)"
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace the outputs of an earlier validation in DIR (only vlctrl's own files)",
    )
    parser.set_defaults(handler=handle)


def _fill_defaults(args: argparse.Namespace) -> None:
    """Duration 2 s unless the file or the flags set one; the (unused) metric window from 0."""
    sim = load_scenario_file(args.scenario).get("sim", {}) if args.scenario else {}
    if not isinstance(sim, dict):
        return  # scenario_from_args reports the bad table
    if args.duration is None and "duration" not in sim:
        args.duration = DEFAULT_DURATION_S
    if args.window is None:
        args.window = [0.0]  # validation compares every step; the metric window is unused


def handle(args: argparse.Namespace) -> int:
    """Validate the scenario the arguments describe."""
    controller = True
    if args.controller == "none":
        controller, args.controller = False, None
    if args.formulation != "pads" and (
        args.pad_stiffness is not None or args.pad_damping is not None
    ):
        raise ConfigError("--pad-stiffness and --pad-damping apply to --formulation pads only")
    for flag, value in (("--rtol", args.rtol), ("--atol", args.atol)):
        if not math.isfinite(value) or value <= 0:
            raise ConfigError(f"{flag} must be positive, got {value}")
    if args.pad_stiffness is not None:
        positive(args.pad_stiffness, "--pad-stiffness: pad stiffness")
    if args.pad_damping is not None:
        non_negative(args.pad_damping, "--pad-damping: pad damping")
    _fill_defaults(args)
    scenario = scenario_from_args(args)
    if controller:
        check_modelled_controller(scenario)
    out = args.out if args.out is not None else default_out_dir(scenario, "-validation")
    claim = claim_output_dir(out, force=args.force, products=PRODUCTS, command="vlctrl validate")
    wrote = False
    try:
        code = _validate(args, scenario, controller, claim.path)
        wrote = True
        return code
    finally:
        if wrote:
            claim.release()
        else:
            claim.abandon()


def _validate(args: argparse.Namespace, scenario: Scenario, controller: bool, out: Path) -> int:
    options: dict[str, Any] = {
        "formulation": args.formulation,
        "controller": controller,
        "rtol": args.rtol,
        "atol": args.atol,
        "method": args.method,
    }
    if args.formulation == "pads":
        options["pad_stiffness"] = (
            DEFAULT_PAD_STIFFNESS if args.pad_stiffness is None else args.pad_stiffness
        )
        options["pad_damping"] = args.pad_damping
    try:
        result = validate(scenario, **options)
    except ConfigError:
        raise  # bad input: nothing was run, nothing is left to block the corrected retry
    except VlctrlError as exc:
        # a run that failed still leaves a readable record of what was tried
        atomic_write_json(
            out / "validation.json",
            json_safe({"status": "error", "error": str(exc), "scenario": scenario.name, **options}),
        )
        raise
    write_validation(out, result)
    ref = result.reference
    mode = "free motion" if not controller else f"{scenario.controller.name} controller"
    print(
        f"{scenario.arm.links} links, {scenario.arm.plane} plane, {mode}, "
        f"{scenario.sim.duration:g} s at dt={scenario.sim.dt:g} s; reference: {ref.formulation} "
        f"({ref.settings.method}, rtol={ref.settings.rtol:g}, atol={ref.settings.atol:g})"
    )
    print(
        f"  max |tip MuJoCo - tip bond graph| = {result.max_tip_deviation_m:.3e} m, "
        f"max joint deviation = {result.max_joint_deviation_rad:.3e} rad"
    )
    print(
        f"  wall time: reference {ref.wall_time_s:.2f} s, MuJoCo {result.mujoco_wall_time_s:.2f} s"
    )
    print(f"  wrote {out}/: {', '.join(PRODUCTS)}")
    if result.mujoco.status != "completed":
        print(f"vlctrl validate: the MuJoCo run stopped: {result.mujoco.reason}", file=sys.stderr)
        return EXIT_DIVERGED
    return 0
