"""Scenarios from TOML files, mappings and settings, and back: the one path every front end takes.

A scenario file, command-line flags (`vlctrl.cli.scenario_args`) and the
Python API's keywords all become one nested mapping, which `build_scenario`
turns into a `Scenario`. The flags and the keywords are the same settings
(`SETTINGS`, by the flags' names), which `scenario_from_settings` merges over a
file's mapping. The specs check their own values (`vlctrl.scenario.specs`);
this module adds what needs the registries (is the controller or trajectory
known, which gain set is a controller's default) and says where a bad value
came from. `scenario_to_mapping` is its inverse, so a run's resolved scenario,
written next to its results, reruns the same run.

The registries are given (`Registries`), not imported: the controllers and
trajectories import the specs of this package, so this package imports
neither; `vlctrl.pipeline.scenarios` binds these functions to vlctrl's own.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields, replace
from numbers import Integral, Real
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from vlctrl.errors import ConfigError
from vlctrl.scenario import paper
from vlctrl.scenario.bundled import bundled_path, bundled_scenarios, is_bundled_name
from vlctrl.scenario.gains import GAIN_SET_NAMES, named_gains, paper_gains_apply
from vlctrl.scenario.specs import (
    PLANES,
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
from vlctrl.scenario.spelling import keywords_active

__all__ = [
    "MAX_TOML_BYTES",
    "SETTINGS",
    "Registries",
    "Setting",
    "absolute_path",
    "arm_from_mapping",
    "build_scenario",
    "check_keys",
    "check_settings",
    "condition_overrides",
    "conditions_from_mapping",
    "default_gain_set",
    "load_scenario_file",
    "load_toml_file",
    "merge_mappings",
    "number_list",
    "scenario_from_settings",
    "scenario_to_mapping",
]

T = TypeVar("T")


@dataclass(frozen=True)
class Registries:
    """What a scenario's names are checked against, given by a caller above the registries.

    Attributes:
        check_controller: ``(name, where, *, imports_allowed) -> name``: the name if
            it names a controller (a ``MODULE:NAME`` path imported, if it may be, so
            that what it declares of its gains is known), else a ConfigError
            prefixed by ``where``.
        controller_names: Every registered controller name.
        trajectory_names: Every registered trajectory name.
        speed_parameters: The parameters a base angular rate sets, per trajectory.
    """

    check_controller: Callable[..., str]
    controller_names: Callable[[], tuple[str, ...]]
    trajectory_names: Callable[[], tuple[str, ...]]
    speed_parameters: Mapping[str, tuple[str, ...]]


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
    """Read a TOML scenario file into a mapping (validated later by `build_scenario`).

    ``path`` may be a bundled scenario's name (``case1_circle``: no folder, no
    suffix; `vlctrl.scenario.bundled`), which is the bundled file whatever the
    working directory holds. The name defaults to the file's stem, and a relative
    CSV ``path`` in ``[trajectory.params]`` is taken relative to the file's folder
    (and stored absolute), so a scenario reads the same whatever the working directory.
    """
    bundled = bundled_path(path) if isinstance(path, str) else None
    if bundled is None and isinstance(path, str) and is_bundled_name(path):
        if not Path(path).exists():
            names = ", ".join(bundled_scenarios())
            raise ConfigError(
                f"scenario file {path} does not exist, nor is it a bundled scenario ({names})"
            )
    path = bundled or Path(path)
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


def build_scenario(
    data: Mapping[str, Any],
    registries: Registries,
    *,
    source: str = "scenario",
    imports_allowed: bool = False,
) -> Scenario:
    """Build and validate a `Scenario` from a nested mapping.

    Args:
        data: Sections ``arm``, ``trajectory``, ``controller``, ``sim`` (each
            optional) and ``name``. In ``arm``, ``links`` with a single
            ``lengths``/``masses`` value repeats it for every link.
        registries: The controllers and trajectories the names are checked against.
        source: Where the mapping came from, used in error messages.
        imports_allowed: Whether a controller's ``MODULE:NAME`` may be imported
            (`vlctrl.control.plugins`); without it such a name is refused.

    Raises:
        ConfigError: naming where the offending key is, and its value.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: a scenario must be a table, got {data!r}")
    _check_keys(data, _SECTIONS, source)
    arm = _arm_from(_section(data, "arm", source), f"{source}: [arm]")
    trajectory = _trajectory_from(
        _section(data, "trajectory", source), f"{source}: [trajectory]", registries
    )
    controller = _controller_from(
        _section(data, "controller", source), f"{source}: [controller]", registries,
        imports_allowed,
    )  # fmt: skip
    sim = _sim_from(_section(data, "sim", source), f"{source}: [sim]")
    conditions = _conditions_from(_section(data, "conditions", source), f"{source}: [conditions]")
    _check_speed(trajectory, conditions, f"{source}: [conditions]", registries)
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
    """The inverse of `build_scenario`: plain values only, TOML-writable."""
    out = asdict(scenario)
    del out["notes"]  # what loading changed goes to the records; this says what runs
    out["controller"]["options"] = dict(scenario.controller.options)
    del out["controller"]["imports_allowed"]  # the user's say, never a file's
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


def _controller_from(
    data: Mapping[str, Any], where: str, registries: Registries, imports_allowed: bool
) -> ControllerSpec:
    _check_keys(data, {"name", "gains", "reduction", "split", "options", "pi"}, where)
    name = registries.check_controller(  # or MODULE:NAME
        data.get("name", "virtual-link"), where, imports_allowed=imports_allowed
    )
    gains = _gains_from(data.get("gains", default_gain_set(name)), name, where)
    return _built(
        lambda: ControllerSpec(
            name=name,
            gains=gains,
            reduction=data.get("reduction", "real-virtual"),
            split=data.get("split"),
            options=data.get("options", {}),
            pi=data.get("pi", "tustin"),
            imports_allowed=imports_allowed,
        ),
        where,
    )


def _trajectory_from(data: Mapping[str, Any], where: str, registries: Registries) -> TrajectorySpec:
    _check_keys(data, {"name", "params"}, where)
    name = data.get("name", "circle")
    names = registries.trajectory_names()
    if name not in names:
        raise ConfigError(f"{where} unknown trajectory {name!r} (valid: {', '.join(names)})")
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


def _check_speed(
    trajectory: TrajectorySpec, conditions: Conditions, where: str, registries: Registries
) -> None:
    """A speed sets some trajectory parameters: refuse one that is also set by hand."""
    if conditions.speed_rad_s is None:
        return
    speed_parameters = registries.speed_parameters
    keys = speed_parameters.get(trajectory.name)
    if keys is None:
        raise ConfigError(
            f"{where} speed_rad_s applies to {', '.join(speed_parameters)}, "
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


# ---------------------------------------------------------------------------
# Settings: the flags of `vlctrl run` and the keywords of `vlctrl.load_scenario`


@dataclass(frozen=True)
class Setting:
    """One setting a scenario takes by name, as a flag and as a keyword.

    Attributes:
        flag: The flag's name without ``--`` (``noise-q``), as messages say it.
        kind: ``int``, ``float``, ``text``, ``choice``, ``numbers`` (one value
            or several: ``0.05`` or ``[0.05, 0.04]``, on the command line
            ``0.05,0.04``), ``floats`` (one or more), ``pair`` (two numbers) or
            ``params`` (a mapping of trajectory parameters).
        choices: The values a ``choice`` takes, in the order messages list them.
    """

    flag: str
    kind: str
    choices: tuple[str, ...] = ()


SETTINGS: dict[str, Setting] = {
    "links": Setting("links", "int"),
    "lengths": Setting("lengths", "numbers"),
    "masses": Setting("masses", "numbers"),
    "plane": Setting("plane", "choice", PLANES),
    "trajectory": Setting("trajectory", "text"),
    "params": Setting("param", "params"),
    "controller": Setting("controller", "text"),
    "reduction": Setting("reduction", "choice", ("real-virtual", "virtual-virtual")),
    "split": Setting("split", "int"),
    "pi": Setting("pi", "choice", ("tustin", "continuous")),
    "gains": Setting("gains", "text"),
    "kp": Setting("kp", "float"),
    "ki": Setting("ki", "float"),
    "payload": Setting("payload", "float"),
    "noise_q": Setting("noise-q", "float"),
    "noise_qd": Setting("noise-qd", "float"),
    "seed": Setting("seed", "int"),
    "torque_limit": Setting("torque-limit", "numbers"),
    "delay": Setting("delay", "int"),
    "friction": Setting("friction", "float"),
    "push": Setting("push", "numbers"),
    "push_window": Setting("push-window", "pair"),
    "speed": Setting("speed", "float"),
    "duration": Setting("duration", "float"),
    "dt": Setting("dt", "float"),
    "substeps": Setting("substeps", "int"),
    "integrator": Setting("integrator", "choice", ("rk4", "euler", "implicitfast", "implicit")),
    "window": Setting("window", "floats"),
    "name": Setting("name", "text"),
}


_KEYWORD_OF_FLAG = {setting.flag: key for key, setting in SETTINGS.items()}


def _named(setting: Setting) -> str:
    """The setting as the user wrote it: its flag's name (``noise-q``) or keyword (``noise_q``)."""
    return _KEYWORD_OF_FLAG[setting.flag] if keywords_active() else setting.flag


def _flag(key: str) -> str:
    """A setting in a sentence: ``--noise-q`` on the command line, ``noise_q`` from Python."""
    return key if keywords_active() else f"--{SETTINGS[key].flag}"


def _text(value: Any, key: str) -> str:
    """A number or a name as the command line would give it (a float by its exact repr)."""
    if isinstance(value, bool):
        raise ConfigError(f"{key} must be a number or a name, got {value!r}")
    if isinstance(value, Integral):
        return str(int(value))
    if isinstance(value, Real):
        return repr(float(value))  # repr round-trips a float exactly
    if isinstance(value, str | Path):
        return str(value)
    raise ConfigError(f"{key} must be a number or a name, got {value!r}")


def _is_sequence(value: Any) -> bool:
    return isinstance(value, Sequence | np.ndarray) and not isinstance(value, str | bytes)


def _converted(text: str, kind: type, setting: Setting) -> Any:
    try:
        return kind(text)
    except ValueError:
        raise ConfigError(f"{_named(setting)}: invalid {kind.__name__} value: {text!r}") from None


def _setting_text(key: str, setting: Setting, value: Any) -> Any:
    """``value`` as the command line would give it: text, a list of texts, a mapping of texts."""
    if setting.kind == "params":
        if not isinstance(value, Mapping):
            raise ConfigError(f"{key} must be a mapping of trajectory parameters, got {value!r}")
        return {str(name): _text(v, f"{key}.{name}") for name, v in value.items()}
    if setting.kind in ("floats", "pair"):
        return [_text(v, key) for v in _as_list(value)]
    if _is_sequence(value):  # the command line's 0.05,0.04
        return ",".join(_text(v, key) for v in value)
    return _text(value, key)


def _setting_value(setting: Setting, text: Any) -> Any:
    """The setting's text as the flag's parser gives it, refused as it refuses a bad one."""
    kind = setting.kind
    if kind in ("floats", "pair"):
        if kind == "floats" and not text:
            raise ConfigError(f"{_named(setting)}: expected at least one argument")
        if kind == "pair" and len(text) != 2:
            raise ConfigError(f"{_named(setting)}: expected 2 arguments")
        return [_converted(item, float, setting) for item in text]
    if kind == "int":
        return _converted(text, int, setting)
    if kind == "float":
        return _converted(text, float, setting)
    if kind == "choice" and text not in setting.choices:
        choices = ", ".join(repr(choice) for choice in setting.choices)
        raise ConfigError(f"{_named(setting)}: invalid choice: {text!r} (choose from {choices})")
    return text


def _as_list(value: Any) -> list[Any]:
    return list(value) if _is_sequence(value) else [value]


def check_settings(keywords: Mapping[str, Any]) -> dict[str, Any]:
    """Keywords by the settings' names as the flags' parser gives them, checked as it checks them.

    Keys are the flags' names with ``_`` for ``-`` (``noise_q`` is ``--noise-q``);
    ``params`` (or ``param``) is a mapping of trajectory parameters. A list
    goes where a flag takes several values (``window=(0, 0.5)``, ``lengths=[0.05, 0.04]``); None
    leaves a key unset. Numbers are taken exactly (a float by its repr).

    Raises:
        ConfigError: an unknown key, or a value the flag would refuse, in one line.
    """
    # As the flags: every keyword is first written as text (an unknown key or a value that
    # is no number or name refused there), then each is parsed as its flag parses it.
    texts: dict[str, Any] = {}
    for given, value in keywords.items():
        key = "params" if given == "param" else given  # the flag's own name, as the flag takes
        setting = SETTINGS.get(key)
        if setting is None:
            valid = ", ".join(sorted(SETTINGS))
            raise ConfigError(f"unknown scenario override {given!r} (valid: {valid})")
        if value is not None:
            text = _setting_text(given, SETTINGS[key], value)
            # param and params both given: both sets of parameters, as two --param lists
            texts[key] = {**texts[key], **text} if key == "params" and key in texts else text
    return {key: _setting_value(SETTINGS[key], text) for key, text in texts.items()}


def number_list(text: str, flag: str) -> float | list[float]:
    """``"0.05"`` or ``"0.05,0.04"`` as a number or a list; ConfigError naming ``flag`` if not."""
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


def condition_overrides(settings: Mapping[str, Any]) -> dict[str, Any]:
    """The ``[conditions]`` keys the condition settings set."""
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
        value = settings.get(flag)
        if value is not None:
            out[key] = value
    if settings.get("torque_limit") is not None:
        limit = number_list(settings["torque_limit"], _flag("torque_limit"))
        out["torque_limit_nm"] = limit if isinstance(limit, list) else [limit]
    if settings.get("push") is not None:
        force = number_list(settings["push"], _flag("push"))
        if not isinstance(force, list) or len(force) != 2:
            raise ConfigError(f"{_flag('push')} expects FX,FY in N, got {settings['push']!r}")
        out["tip_force_n"] = force
    if ("tip_force_n" in out) != ("tip_force_window_s" in out):
        raise ConfigError(f"{_flag('push')} FX,FY and {_flag('push_window')} T0 T1 go together")
    return out


def _overrides(settings: Mapping[str, Any], trajectory_names: Sequence[str]) -> dict[str, Any]:
    """The nested scenario mapping the settings say (what they override of a file's).

    A trajectory setting that is a registered name is that trajectory, even where a file
    of the same name sits in the working directory; any other name ending in ``.csv``, or
    naming a file, is a CSV path.
    """
    arm: dict[str, Any] = {}
    if settings.get("links") is not None:
        arm["links"] = settings["links"]
    for key in ("lengths", "masses"):
        if settings.get(key) is not None:
            arm[key] = number_list(settings[key], _flag(key))
    if settings.get("plane") is not None:
        arm["plane"] = settings["plane"]
    trajectory: dict[str, Any] = {}
    name = settings.get("trajectory")
    if name is not None:
        if name not in trajectory_names and (name.lower().endswith(".csv") or Path(name).is_file()):
            if not Path(name).exists():  # said as the user wrote it
                raise ConfigError(f"trajectory file {name} does not exist")
            # Stored absolute, so the run's scenario.toml reruns from any directory.
            trajectory = {"name": "csv", "params": {"path": absolute_path(name)}}
        else:
            trajectory = {"name": name}
    for param, text in _param_items(settings.get("params") or ()):
        param = param.strip()
        if param == "path" and text.strip():
            trajectory.setdefault("params", {})[param] = absolute_path(text.strip())
        else:
            trajectory.setdefault("params", {})[param] = _param_value(text.strip())
    controller: dict[str, Any] = {}
    for key in ("controller", "reduction", "split", "pi"):
        value = settings.get(key)
        if value is not None:
            controller["name" if key == "controller" else key] = value
    kp, ki, gain_set = settings.get("kp"), settings.get("ki"), settings.get("gains")
    if gain_set is not None:
        controller["gains"] = gain_set
    if kp is not None or ki is not None:
        controller["gains"] = {k: v for k, v in (("kp", kp), ("ki", ki)) if v is not None}
        if gain_set is not None:
            controller["gain_set"] = gain_set  # the set the other gain comes from
    sim: dict[str, Any] = {}
    for key in ("duration", "dt", "substeps", "integrator", "window"):
        value = settings.get(key)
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
    conditions = condition_overrides(settings)
    if conditions:
        out["conditions"] = conditions
    if settings.get("name") is not None:
        out["name"] = settings["name"]
    return out


def _param_items(params: Mapping[str, str] | Sequence[str]) -> list[tuple[str, str]]:
    """Trajectory parameters as (key, text): of a mapping, or of the flags' ``KEY=VALUE`` items."""
    items = []
    for item in params.items() if isinstance(params, Mapping) else params:
        key, value = item if isinstance(item, tuple) else item.partition("=")[::2]
        if (not isinstance(item, tuple) and "=" not in item) or not key.strip():
            shown = item if isinstance(item, str) else f"{key}={value}"
            raise ConfigError(f"{_flag('params')} expects KEY=VALUE, got {shown!r}")
        items.append((key, value))
    return items


def _table(mapping: Any, key: str) -> dict[str, Any]:
    value = mapping.get(key) if isinstance(mapping, dict) else None
    return value if isinstance(value, dict) else {}


def _fill_gains_from_their_set(
    base: dict[str, Any], overrides: dict[str, Any], registries: Registries
) -> None:
    """kp or ki alone keeps the other gain of the named set in force (gains or the file's).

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
    if isinstance(name, str) and name in registries.controller_names():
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


def scenario_from_settings(
    settings: Mapping[str, Any],
    registries: Registries,
    *,
    file: str | Path | None = None,
    base: Mapping[str, Any] | None = None,
    source: str | None = None,
    allow_imports: bool = False,
) -> Scenario:
    """The validated scenario a file (or a base mapping) and settings describe together.

    Args:
        settings: By the names of `SETTINGS`, as the flags' parser gives them
            (`check_settings` makes them of keywords): each overrides what the
            file says.
        registries: The controllers and trajectories names are checked against.
        file: A scenario file the settings override.
        base: The scenario mapping the settings override instead of a file's
            (the Python API's `vlctrl.load_scenario` of a mapping or a `Scenario`).
        source: Where the scenario came from, in errors (default: the file, or
            ``command line``).
        allow_imports: Whether a controller's ``MODULE:NAME`` that the file (or the
            base) names may be imported. One that the settings name may always be:
            the user named it.
    """
    if base is not None:
        base = merge_mappings({}, base)
    else:
        base = load_scenario_file(file) if file else {}
    overrides = _overrides(settings, registries.trajectory_names())
    notes = _switch_trajectory(base, overrides)
    _fill_gains_from_their_set(base, overrides, registries)
    # links without lengths repeats a single file length rather than clashing with a list.
    if "links" in overrides.get("arm", {}) and "lengths" not in overrides.get("arm", {}):
        for key in ("lengths", "masses", "initial_angles"):
            value = _table(base, "arm").get(key)
            if isinstance(value, list) and len(value) != overrides["arm"]["links"]:
                raise ConfigError(
                    f"{_flag('links')} {overrides['arm']['links']} contradicts the "
                    f"{len(value)} {key} in {file}"
                )
    merged = merge_mappings(base, overrides)
    if "name" not in merged:
        merged["name"] = _default_name(merged)
    source = source or (str(file) if file else "command line")
    named = settings.get("controller") is not None  # the user's own choice, the file's replaced
    scenario = build_scenario(
        merged, registries, source=source, imports_allowed=allow_imports or named
    )
    return replace(scenario, notes=scenario.notes + notes) if notes else scenario


def _switch_trajectory(base: dict[str, Any], overrides: Mapping[str, Any]) -> tuple[str, ...]:
    """Drop ``base``'s trajectory parameters where the settings switch to another trajectory.

    Returns the note that says so (none if nothing was dropped). The parameters of
    one trajectory mean nothing to another (the circle's ``amplitude`` is not the
    knot's), so a switch by flag or keyword starts from the new one's defaults.
    """
    name = overrides.get("trajectory", {}).get("name")
    table = base.get("trajectory")
    if name is None or not isinstance(table, dict):
        return ()
    before = table.get("name", "circle")
    params = table.get("params")
    if before == name or not isinstance(params, dict) or not params:
        return ()
    del table["params"]
    return (
        f"{_flag('trajectory')} {name} replaced the scenario's {before}: its parameters "
        f"({', '.join(sorted(params))}) were dropped",
    )
