"""Scenarios from TOML files and mappings, and back: the one path every front end takes.

A scenario file, command-line flags (`vlctrl.cli.scenario_args`) and the
Python API all become one nested mapping, which `scenario_from_mapping` turns
into a `Scenario`. The specs check their own values (`vlctrl.scenario.specs`);
this module adds what needs the registries (is the controller or trajectory
known, which gain set is a controller's default) and says where a bad value
came from. `scenario_to_mapping` is its inverse, so a run's resolved scenario,
written next to its results, reruns the same run.

This module sits above the registries: it imports them, never the reverse.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any, TypeVar

from vlctrl.control.registry import check_controller
from vlctrl.errors import ConfigError
from vlctrl.references.trajectories import SPEED_PARAMETERS, trajectory_names
from vlctrl.scenario import paper
from vlctrl.scenario.gains import GAIN_SET_NAMES, named_gains, paper_gains_apply
from vlctrl.scenario.specs import (
    ArmParams,
    Conditions,
    ControllerSpec,
    Gains,
    Scenario,
    SimParams,
    TrajectorySpec,
    check_length,
    check_links,
    check_mass,
    finite,
    non_negative,
)

__all__ = [
    "MAX_TOML_BYTES",
    "absolute_path",
    "arm_from_mapping",
    "check_keys",
    "conditions_from_mapping",
    "default_gain_set",
    "load_scenario_file",
    "load_toml_file",
    "merge_mappings",
    "scenario_from_mapping",
    "scenario_to_mapping",
]

T = TypeVar("T")


def merge_mappings(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """Recursively merge ``override`` into ``base`` (override wins), returning a new dict."""
    merged: dict[str, Any] = dict(base)
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = merge_mappings(merged[key], value)
        else:
            merged[key] = value
    return merged


# A scenario or bench config is a few lines of TOML; anything this large is not one.
MAX_TOML_BYTES = 1 << 20


def load_toml_file(path: str | Path, *, what: str = "scenario file") -> dict[str, Any]:
    """Read a TOML file into a mapping; ConfigError (calling it ``what``) if it cannot be read.

    Only a regular file of at most `MAX_TOML_BYTES` of UTF-8 text is read: a
    device, a pipe or a folder is refused before anything is read from it.
    """
    path = Path(path)
    try:
        if not path.exists():
            raise ConfigError(f"{what} {path} does not exist")
        if path.is_dir():
            raise ConfigError(f"{what} {path} is a directory, not a TOML file")
        if not path.is_file():
            raise ConfigError(f"{what} {path} is not a regular file")
        with path.open("rb") as stream:
            payload = stream.read(MAX_TOML_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    if len(payload) > MAX_TOML_BYTES:
        raise ConfigError(
            f"{what} {path} is larger than {MAX_TOML_BYTES >> 20} MiB: not a {what} vlctrl reads"
        )
    try:
        text = payload.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{what} {path} is not UTF-8 text (byte 0x{payload[exc.start]:02x} at offset "
            f"{exc.start}); TOML files are UTF-8"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {path} is not valid TOML: {exc}") from None


def load_scenario_file(path: str | Path) -> dict[str, Any]:
    """Read a TOML scenario file into a mapping (validated later by `scenario_from_mapping`).

    The name defaults to the file's stem, and a relative CSV ``path`` in
    ``[trajectory.params]`` is taken relative to the file's folder (and stored
    absolute), so a scenario reads the same whatever the working directory.
    """
    path = Path(path)
    data = load_toml_file(path, what="scenario file")
    data.setdefault("name", path.stem)
    trajectory = data.get("trajectory")
    if isinstance(trajectory, dict) and isinstance(trajectory.get("params"), dict):
        params = trajectory["params"]
        if isinstance(params.get("path"), str) and params["path"]:
            params["path"] = absolute_path(params["path"], base=path.parent)
    return data


def absolute_path(value: str, *, base: str | Path | None = None) -> str:
    """``value`` as an absolute path, a relative one taken from ``base`` (default: the cwd).

    The path is made absolute without resolving symbolic links, so it names
    the file the user named.
    """
    candidate = Path(value).expanduser()
    if not candidate.is_absolute():
        candidate = Path(base if base is not None else Path.cwd()) / candidate
    return os.path.normpath(os.path.abspath(candidate))


_SECTIONS = {"arm", "trajectory", "controller", "sim", "name", "conditions"}


def scenario_from_mapping(data: Mapping[str, Any], *, source: str = "scenario") -> Scenario:
    """Build and validate a `Scenario` from a nested mapping.

    Args:
        data: Sections ``arm``, ``trajectory``, ``controller``, ``sim`` (each
            optional) and ``name``. In ``arm``, ``links`` with a single
            ``lengths``/``masses`` value repeats it for every link.
        source: Where the mapping came from, used in error messages.

    Raises:
        ConfigError: naming where the offending key is, and its value.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: a scenario must be a table, got {data!r}")
    _check_keys(data, _SECTIONS, source)
    arm = _arm_from(_section(data, "arm", source), f"{source}: [arm]")
    trajectory = _trajectory_from(_section(data, "trajectory", source), f"{source}: [trajectory]")
    controller = _controller_from(_section(data, "controller", source), f"{source}: [controller]")
    sim = _sim_from(_section(data, "sim", source), f"{source}: [sim]")
    conditions = _conditions_from(_section(data, "conditions", source), f"{source}: [conditions]")
    _check_speed(trajectory, conditions, f"{source}: [conditions]")
    return _built(
        lambda: Scenario(
            arm=arm,
            trajectory=trajectory,
            controller=controller,
            sim=sim,
            name=data.get("name", "run"),
            conditions=conditions,
        ),
        f"{source}:",
    )


def scenario_to_mapping(scenario: Scenario) -> dict[str, Any]:
    """The inverse of `scenario_from_mapping`: plain values only, TOML-writable."""
    out = asdict(scenario)
    out["controller"]["options"] = dict(scenario.controller.options)
    out["trajectory"]["params"] = dict(scenario.trajectory.params)
    for key in ("lengths", "masses", "initial_angles"):
        out["arm"][key] = list(out["arm"][key])
    if out["controller"]["split"] is None:
        del out["controller"]["split"]
    start, end = scenario.sim.window
    out["sim"]["window"] = [start] if end is None else [start, end]
    conditions = out["conditions"]
    for key in ("torque_limit_nm", "tip_force_n", "tip_force_window_s"):
        conditions[key] = list(conditions[key])
    if conditions["speed_rad_s"] is None:
        del conditions["speed_rad_s"]  # TOML has no null: absent means the trajectory's own
    return out


def default_gain_set(controller: str) -> str:
    """``"paper"`` for the controllers built on the paper's tip PI, ``"tuned"`` for the others."""
    return "paper" if paper_gains_apply(controller) else "tuned"


def _built(make: Callable[[], T], where: str) -> T:
    """``make()``, with a spec's own ConfigError prefixed by where its values came from."""
    try:
        return make()
    except ConfigError as exc:
        raise ConfigError(f"{where} {exc}") from None


def _section(data: Mapping[str, Any], key: str, source: str) -> Mapping[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, Mapping):
        raise ConfigError(f"{source}: [{key}] must be a table, got {value!r}")
    return value


def _check_keys(data: Mapping[str, Any], allowed: set[str], where: str) -> None:
    unknown = sorted(str(key) for key in set(data) - allowed)
    if unknown:
        raise ConfigError(
            f"{where}: unknown key {unknown[0]!r} (valid: {', '.join(sorted(allowed))})"
        )


def _per_link(value: Any, links: int, what: str, check: Callable[[Any, str], float]) -> Any:
    """A single number stands for the same value on every link (checked once, as itself)."""
    if isinstance(value, Sequence) and not isinstance(value, str):
        return tuple(value)
    return (check(value, what),) * links


def _arm_from(data: Mapping[str, Any], where: str) -> ArmParams:
    allowed = {f.name for f in fields(ArmParams)} | {"links"}
    _check_keys(data, allowed, where)
    lengths = data.get("lengths", paper.LINK_LENGTH)
    listed = isinstance(lengths, Sequence) and not isinstance(lengths, str)
    links = data.get("links", len(lengths) if listed else 3)
    if isinstance(links, bool) or not isinstance(links, int):
        raise ConfigError(f"{where} links must be an integer, got {links!r}")
    check_links(links, f"{where} links")
    if listed and len(lengths) != links:
        raise ConfigError(
            f"{where} lengths has {len(lengths)} values but the arm has {links} links"
        )
    values: dict[str, Any] = {
        "lengths": _per_link(lengths, links, f"{where} lengths", check_length),
        "masses": _per_link(
            data.get("masses", paper.LINK_MASS), links, f"{where} masses", check_mass
        ),
    }
    if data.get("initial_angles") is not None:
        values["initial_angles"] = _per_link(
            data["initial_angles"], links, f"{where} initial_angles", finite
        )
    for key in ("joint_inertia", "joint_damping", "plane", "gravity"):
        if key in data:
            values[key] = data[key]
    return _built(lambda: ArmParams(**values), where)


def _gains_from(data: Any, controller: str, where: str) -> Gains:
    if isinstance(data, str):
        return named_gains(data, controller)
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where} gains must be a gain-set name or a table, got {data!r}")
    _check_keys(data, {"kp", "ki", "name"}, f"{where} gains")
    # A gain left out keeps the controller's default set's value.
    default = named_gains(default_gain_set(controller), controller)
    kp = non_negative(data.get("kp", default.kp), f"{where} gains.kp")
    ki = non_negative(data.get("ki", default.ki), f"{where} gains.ki")
    name = data.get("name", _set_name(kp, ki, controller))
    if not isinstance(name, str):
        raise ConfigError(f"{where} gains.name must be a string, got {name!r}")
    return _built(lambda: Gains(kp=kp, ki=ki, name=name), where)


def _set_name(kp: float, ki: float, controller: str) -> str:
    """The name of the built-in gain set these gains are (default set first), or "custom"."""
    for set_name in (default_gain_set(controller), *GAIN_SET_NAMES):
        try:
            named = named_gains(set_name, controller)
        except ConfigError:  # no such set for this controller
            continue
        if (kp, ki) == (named.kp, named.ki):
            return named.name
    return "custom"


def _controller_from(data: Mapping[str, Any], where: str) -> ControllerSpec:
    _check_keys(data, {"name", "gains", "reduction", "split", "options", "pi"}, where)
    name = check_controller(data.get("name", "virtual-link"), where)  # or MODULE:NAME
    gains = _gains_from(data.get("gains", default_gain_set(name)), name, where)
    return _built(
        lambda: ControllerSpec(
            name=name,
            gains=gains,
            reduction=data.get("reduction", "real-virtual"),
            split=data.get("split"),
            options=data.get("options", {}),
            pi=data.get("pi", "tustin"),
        ),
        where,
    )


def _trajectory_from(data: Mapping[str, Any], where: str) -> TrajectorySpec:
    _check_keys(data, {"name", "params"}, where)
    name = data.get("name", "circle")
    if name not in trajectory_names():
        raise ConfigError(
            f"{where} unknown trajectory {name!r} (valid: {', '.join(trajectory_names())})"
        )
    return _built(lambda: TrajectorySpec(name=name, params=data.get("params", {})), where)


def _sim_from(data: Mapping[str, Any], where: str) -> SimParams:
    _check_keys(data, {f.name for f in fields(SimParams)}, where)
    values = {key: data[key] for key in ("dt", "duration", "integrator", "substeps") if key in data}
    if "window" in data:
        window = data["window"]
        if isinstance(window, int | float) and not isinstance(window, bool):
            window = [window]
        if isinstance(window, str) or not isinstance(window, Sequence) or not 1 <= len(window) <= 2:
            raise ConfigError(
                f"{where} window must be [start] or [start, end] in seconds, got {window!r}"
            )
        values["window"] = (window[0], window[1] if len(window) == 2 else None)
    return _built(lambda: SimParams(**values), where)


def _conditions_from(data: Mapping[str, Any], where: str) -> Conditions:
    _check_keys(data, {f.name for f in fields(Conditions)}, where)
    values = dict(data)
    limit = values.get("torque_limit_nm")
    if limit is not None and not (isinstance(limit, Sequence) and not isinstance(limit, str)):
        values["torque_limit_nm"] = (limit,)
    return _built(lambda: Conditions(**values), where)


def _check_speed(trajectory: TrajectorySpec, conditions: Conditions, where: str) -> None:
    """A speed sets some trajectory parameters: refuse one that is also set by hand."""
    if conditions.speed_rad_s is None:
        return
    keys = SPEED_PARAMETERS.get(trajectory.name)
    if keys is None:
        raise ConfigError(
            f"{where} speed_rad_s applies to {', '.join(SPEED_PARAMETERS)}, "
            f"not to the {trajectory.name} trajectory"
        )
    both = sorted(set(keys) & set(trajectory.params))
    if both:
        raise ConfigError(
            f"{where} speed_rad_s sets the {trajectory.name}'s {', '.join(keys)}, which "
            f"[trajectory.params] also sets ({both[0]}): give one or the other"
        )


# -- the tables other configs share with scenarios (the bench's presets and matrices) --------


def check_keys(data: Mapping[str, Any], allowed: Sequence[str] | set[str], where: str) -> None:
    """ConfigError naming the first key of ``data`` (sorted) not in ``allowed``, and the valid ones.

    The message is a scenario's: ``WHERE: unknown key 'k' (valid: a, b)``.
    """
    _check_keys(data, set(allowed), where)


def arm_from_mapping(data: Mapping[str, Any], *, where: str) -> ArmParams:
    """An `ArmParams` from the keys of a scenario's ``[arm]`` table, checked as a scenario's.

    ``where`` (the file and table) starts every error message.
    """
    return _arm_from(data, where)


def conditions_from_mapping(data: Mapping[str, Any], *, where: str) -> Conditions:
    """`Conditions` from the keys of a scenario's ``[conditions]`` table, checked as a scenario's.

    ``where`` (the file and table) starts every error message.
    """
    return _conditions_from(data, where)
