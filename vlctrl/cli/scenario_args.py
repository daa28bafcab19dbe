"""Command-line flags that describe a scenario, merged over an optional scenario file.

Flags and TOML go through the same path: flags become a nested mapping of
overrides, merged over the file's mapping, and `scenario_from_mapping`
validates the result once.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from vlctrl.control.registry import controller_names
from vlctrl.errors import ConfigError
from vlctrl.scenario.gains import named_gains
from vlctrl.scenario.loading import (
    absolute_path,
    load_scenario_file,
    merge_mappings,
    scenario_from_mapping,
)
from vlctrl.scenario.specs import PLANES, Scenario

__all__ = [
    "add_arm_arguments",
    "add_condition_arguments",
    "add_scenario_arguments",
    "condition_overrides",
    "scenario_from_args",
]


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
        choices=PLANES,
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
        choices=("real-virtual", "virtual-virtual"),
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
        choices=("tustin", "continuous"),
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
        choices=("rk4", "euler", "implicitfast", "implicit"),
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


def condition_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The ``[conditions]`` keys the condition flags set."""
    out: dict[str, Any] = {}
    for flag, key in (
        ("payload", "payload_kg"),
        ("noise_q", "noise_q_rad"),
        ("noise_qd", "noise_qd_rad_s"),
        ("seed", "seed"),
        ("delay", "delay_steps"),
        ("friction", "friction_nm"),
        ("speed", "speed_rad_s"),
        ("push_window", "tip_force_window_s"),
    ):
        value = getattr(args, flag)
        if value is not None:
            out[key] = value
    if args.torque_limit is not None:
        limit = _number_list(args.torque_limit, "--torque-limit")
        out["torque_limit_nm"] = limit if isinstance(limit, list) else [limit]
    if args.push is not None:
        force = _number_list(args.push, "--push")
        if not isinstance(force, list) or len(force) != 2:
            raise ConfigError(f"--push expects FX,FY in N, got {args.push!r}")
        out["tip_force_n"] = force
    if ("tip_force_n" in out) != ("tip_force_window_s" in out):
        raise ConfigError("--push FX,FY and --push-window T0 T1 go together")
    return out


def _number_list(text: str, flag: str) -> float | list[float]:
    values: list[float] = []
    for part in text.split(","):
        try:
            values.append(float(part))
        except ValueError:
            raise ConfigError(f"{flag}: {part.strip()!r} is not a number") from None
    return values[0] if len(values) == 1 else values


def _param_value(text: str) -> Any:
    try:
        value = float(text)
    except ValueError:
        return text
    return value if math.isfinite(value) or text.lower() in ("nan", "inf", "-inf") else text


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    arm: dict[str, Any] = {}
    if args.links is not None:
        arm["links"] = args.links
    if args.lengths is not None:
        arm["lengths"] = _number_list(args.lengths, "--lengths")
    if args.masses is not None:
        arm["masses"] = _number_list(args.masses, "--masses")
    if args.plane is not None:
        arm["plane"] = args.plane
    trajectory: dict[str, Any] = {}
    if args.trajectory is not None:
        if args.trajectory.lower().endswith(".csv") or Path(args.trajectory).is_file():
            if not Path(args.trajectory).exists():  # said as the user wrote it
                raise ConfigError(f"trajectory file {args.trajectory} does not exist")
            # Stored absolute, so the run's scenario.toml reruns from any directory.
            trajectory = {"name": "csv", "params": {"path": absolute_path(args.trajectory)}}
        else:
            trajectory = {"name": args.trajectory}
    for item in args.param:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--param expects KEY=VALUE, got {item!r}")
        key = key.strip()
        if key == "path" and value.strip():
            trajectory.setdefault("params", {})[key] = absolute_path(value.strip())
        else:
            trajectory.setdefault("params", {})[key] = _param_value(value.strip())
    controller: dict[str, Any] = {}
    for key in ("controller", "reduction", "split", "pi"):
        value = getattr(args, key)
        if value is not None:
            controller["name" if key == "controller" else key] = value
    if args.gains is not None:
        controller["gains"] = args.gains
    if args.kp is not None or args.ki is not None:
        controller["gains"] = {k: v for k, v in (("kp", args.kp), ("ki", args.ki)) if v is not None}
        if args.gains is not None:
            controller["gain_set"] = args.gains  # the set the other gain comes from
    sim: dict[str, Any] = {}
    for key in ("duration", "dt", "substeps", "integrator", "window"):
        value = getattr(args, key)
        if value is not None:
            sim[key] = value
    out: dict[str, Any] = {}
    for key, section in (
        ("arm", arm),
        ("trajectory", trajectory),
        ("controller", controller),
        ("sim", sim),
    ):
        if section:
            out[key] = section
    conditions = condition_overrides(args)
    if conditions:
        out["conditions"] = conditions
    if args.name is not None:
        out["name"] = args.name
    return out


def _table(mapping: Any, key: str) -> dict[str, Any]:
    value = mapping.get(key) if isinstance(mapping, dict) else None
    return value if isinstance(value, dict) else {}


def _fill_gains_from_their_set(base: dict[str, Any], overrides: dict[str, Any]) -> None:
    """--kp or --ki alone keeps the other gain of the named set in force (--gains or the file's).

    ``--gains tuned --kp 100`` runs Kp = 100 with the tuned Ki, and a file's
    ``gains = "tuned"`` with ``--kp 100`` likewise; an unknown set name is refused.
    """
    controller = overrides.get("controller", {})
    gains = controller.get("gains")
    set_name = controller.pop("gain_set", None)
    if not isinstance(gains, dict):
        return
    file_gains = _table(base, "controller").get("gains")
    if set_name is None and isinstance(file_gains, str):
        set_name = file_gains
    if set_name is None:
        return  # merged over the file's table of gains, or the controller's default set
    name = controller.get("name", _table(base, "controller").get("name", "virtual-link"))
    if isinstance(name, str) and name in controller_names():
        named = named_gains(set_name, name)
        controller["gains"] = {"kp": named.kp, "ki": named.ki, **gains}
    if isinstance(file_gains, str):
        # the file's named set is replaced (not merged) by the table built here
        base["controller"] = {k: v for k, v in base["controller"].items() if k != "gains"}


def _default_name(merged: dict[str, Any]) -> str:
    """``TRAJECTORY-CONTROLLER``, a CSV trajectory by its file's stem."""
    trajectory = _table(merged, "trajectory")
    name = trajectory.get("name", "circle")
    if name == "csv":
        path = _table(trajectory, "params").get("path")
        name = Path(path).stem if isinstance(path, str) and path else "csv"
    return f"{name}-{_table(merged, 'controller').get('name', 'virtual-link')}"


def scenario_from_args(
    args: argparse.Namespace, base: Mapping[str, Any] | None = None, source: str | None = None
) -> Scenario:
    """The validated scenario the file (if any) and the flags describe together.

    ``base``, if given, is the scenario mapping the flags override instead of
    the file's (the Python API's `vlctrl.load_scenario`), ``source`` its name in errors.
    """
    if base is not None:
        base = merge_mappings({}, base)
    else:
        base = load_scenario_file(args.scenario) if args.scenario else {}
    overrides = _overrides(args)
    _fill_gains_from_their_set(base, overrides)
    # --links without --lengths repeats a single file length rather than clashing with a list.
    if "links" in overrides.get("arm", {}) and "lengths" not in overrides.get("arm", {}):
        for key in ("lengths", "masses", "initial_angles"):
            value = _table(base, "arm").get(key)
            if isinstance(value, list) and len(value) != overrides["arm"]["links"]:
                raise ConfigError(
                    f"--links {overrides['arm']['links']} contradicts the "
                    f"{len(value)} {key} in {args.scenario}"
                )
    merged = merge_mappings(base, overrides)
    if "name" not in merged:
        merged["name"] = _default_name(merged)
    source = source or (str(args.scenario) if args.scenario else "command line")
    return scenario_from_mapping(merged, source=source)
