"""What a bench runs: `BenchMatrix`, the shipped full and quick matrices, and bench configs.

A bench config is a TOML table of matrix keys (``controllers``, ``arms``,
``conditions``, ``speeds``, ``[gains.NAME]``, ``[condition.NAME]``, ...). The
shipped matrices (``full.toml`` and ``quick.toml`` beside the presets,
`vlctrl.studies.bench.presets.bench_data_dir`) are bench configs too: the full
and quick matrices, the ``--config`` file of a user and ``matrix.toml`` that a
bench writes all go through `matrix_from_mapping`, whose tables are read and
checked by the scenario loader (`vlctrl.scenario.loading`) as a scenario's are.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from vlctrl.control.registry import controller_names, outside_controllers
from vlctrl.errors import ConfigError
from vlctrl.scenario.gains import GAIN_SET_NAMES
from vlctrl.scenario.loading import check_keys, conditions_from_mapping, load_toml_file
from vlctrl.scenario.specs import PLANES, Conditions, Gains, is_finite_number
from vlctrl.studies.bench.presets import (
    CONDITION_KEYS,
    ArmPreset,
    ConditionPreset,
    bench_data_dir,
    conditions_mapping,
    load_arms,
    load_conditions,
)
from vlctrl.studies.bench_tables import NOMINAL, REFERENCE_SPEED

__all__ = [
    "ARMS",
    "BENCH_TRAJECTORIES",
    "COMMAND_LINE",
    "CONDITIONS",
    "FULL_MATRIX_FILE",
    "FULL_SPEEDS",
    "QUICK_MATRIX_FILE",
    "BenchMatrix",
    "full_matrix",
    "load_matrix",
    "matrix_from_mapping",
    "matrix_to_mapping",
    "quick_matrix",
    "shipped_matrix",
    "with_command_line_condition",
]

# The presets, read once from the shipped files (scenarios/bench/).
ARMS: dict[str, ArmPreset] = load_arms()
CONDITIONS: dict[str, ConditionPreset] = load_conditions()

BENCH_TRAJECTORIES = ("circle", "eight", "knot")
COMMAND_LINE = "command-line"  # the condition the condition flags of `vlctrl bench` make
FULL_MATRIX_FILE = "full.toml"
QUICK_MATRIX_FILE = "quick.toml"


@dataclass(frozen=True)
class BenchMatrix:
    """What a bench runs.

    The cells are controllers x trajectories x arms x gain sets x conditions x
    speeds, less these: the arms other than 3-paper run only
    ``n_link_trajectories`` and ``n_link_gain_sets``; the cells other than the
    nominal condition at Table III's 10 rad/s (the sweeps) run only on
    ``sweep_arms`` and ``sweep_trajectories``, and unless ``crossed`` they vary
    one factor at a time: a condition other than nominal at 10 rad/s, a speed
    other than 10 rad/s under the nominal condition.

    Attributes:
        controllers: Controller names.
        trajectories: Trajectory names (default parameters: the paper's cases).
        arms: Names from `ARMS`.
        gain_sets: ``paper``, ``tuned`` or names of ``custom_gains``.
        plane: ``horizontal`` or ``vertical``.
        duration: Run length [s].
        window: Metric window [start, end] [s] (end None: the end of the run).
        dt: Control step [s].
        custom_gains: Extra gain sets by name: the two main gains (kp, ki).
        n_link_trajectories: Trajectories run on arms other than 3-paper
            (None: all of ``trajectories``).
        n_link_gain_sets: Gain sets run on arms other than 3-paper (None: all).
        conditions: Names from `CONDITIONS` or ``custom_conditions``.
        speeds: The references' base angular rates [rad/s]
            (`vlctrl.scenario.specs.Conditions.speed_rad_s`).
        custom_conditions: Extra conditions by name.
        sweep_arms: Arms the sweeps run on (None: all of ``arms``).
        sweep_trajectories: Trajectories the sweeps run on (None: all).
        crossed: Run every condition at every speed.
        seed: The noise seed of every condition (None: each condition's own).
        imports_allowed: The controllers' ``MODULE:NAME`` paths the user allowed to
            be imported (named with ``--controller``, or any with ``--allow-imports``);
            never written to, nor read from, a config file.
    """

    controllers: tuple[str, ...]
    trajectories: tuple[str, ...] = BENCH_TRAJECTORIES
    arms: tuple[str, ...] = tuple(ARMS)
    gain_sets: tuple[str, ...] = GAIN_SET_NAMES
    plane: str = "horizontal"
    duration: float = 5.0
    window: tuple[float, float | None] = (1.0, None)
    dt: float = 1e-4
    custom_gains: Mapping[str, Gains] = field(default_factory=dict)
    n_link_trajectories: tuple[str, ...] | None = None
    n_link_gain_sets: tuple[str, ...] | None = None
    conditions: tuple[str, ...] = (NOMINAL,)
    speeds: tuple[float, ...] = (REFERENCE_SPEED,)
    custom_conditions: Mapping[str, Conditions] = field(default_factory=dict)
    sweep_arms: tuple[str, ...] | None = None
    sweep_trajectories: tuple[str, ...] | None = None
    crossed: bool = False
    seed: int | None = None
    imports_allowed: frozenset[str] = frozenset()

    def condition(self, name: str) -> Conditions:
        """The conditions named ``name``, with the matrix's seed if it sets one."""
        preset = self.custom_conditions.get(name)
        conditions = CONDITIONS[name].conditions if preset is None else preset
        return conditions if self.seed is None else replace(conditions, seed=self.seed)


def shipped_matrix(name: str) -> BenchMatrix:
    """The shipped bench config ``name`` (``full.toml``, ``quick.toml``) as a matrix.

    A shipped matrix without ``controllers`` runs every registered controller.
    """
    return load_matrix(bench_data_dir() / name, BenchMatrix(controllers=controller_names()))


def full_matrix() -> BenchMatrix:
    """Every registered controller, trajectory, arm and gain set, 5 s runs as the paper's.

    Plus the sweeps on the paper's arm and the circle (Case I): every condition
    of `CONDITIONS` at 10 rad/s, and the nominal arm at `FULL_SPEEDS`
    (``full.toml``).
    """
    return shipped_matrix(FULL_MATRIX_FILE)


def quick_matrix() -> BenchMatrix:
    """The reduced matrix of ``--quick``: 2 s runs; the 3-link arm, plus one tapered arm.

    With the nominal, payload and noise conditions on the 3-link arm's circle
    (``quick.toml``).
    """
    return shipped_matrix(QUICK_MATRIX_FILE)


_KEYS = (
    "controllers",
    "trajectories",
    "arms",
    "gain_sets",
    "plane",
    "duration",
    "window",
    "dt",
    "gains",
    "n_link_trajectories",
    "n_link_gain_sets",
    "conditions",
    "speeds",
    "condition",
    "sweep_arms",
    "sweep_trajectories",
    "crossed",
    "seed",
)

_KINDS = {
    "controllers": "controller",
    "arms": "arm",
    "gain_sets": "gain set",
    "conditions": "condition",
}


def _names(value: Any, key: str, valid: Sequence[str], where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{where}: {key} must be a list of names, got {value!r}")
    for name in value:
        if name not in valid:
            kind = _KINDS.get(key.removeprefix("n_link_").removeprefix("sweep_"), "trajectory")
            raise ConfigError(f"{where}: unknown {kind} {name!r} (valid: {', '.join(valid)})")
    if len(set(value)) != len(value):
        twice = next(v for v in value if value.count(v) > 1)
        raise ConfigError(f"{where}: {key} lists {twice!r} twice")
    return tuple(value)


def _number(value: Any, key: str, where: str) -> float:
    if not is_finite_number(value):
        raise ConfigError(f"{where}: {key} must be a finite number, got {value!r}")
    if value <= 0:
        raise ConfigError(f"{where}: {key} must be positive, got {value!r}")
    return float(value)


def _speeds(value: Any, where: str) -> tuple[float, ...]:
    if isinstance(value, int | float) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list):
        raise ConfigError(f"{where}: speeds must be a list of rad/s, got {value!r}")
    speeds = tuple(_number(v, "speeds", where) for v in value)
    if len(set(speeds)) != len(speeds):
        twice = next(v for v in speeds if speeds.count(v) > 1)
        raise ConfigError(f"{where}: speeds lists {twice:g} rad/s twice")
    return speeds


def _custom_condition(name: str, table: Any, where: str) -> Conditions:
    """A ``[condition.NAME]`` table of a config: a scenario's ``[conditions]`` but the speed."""
    here = f"{where}: [condition.{name}]"
    if name in CONDITIONS:
        raise ConfigError(f"{where}: condition {name!r} is built in and cannot be redefined")
    if not isinstance(table, Mapping):
        raise ConfigError(f"{here} must be a table of condition keys, got {table!r}")
    if "speed_rad_s" in table:
        raise ConfigError(f"{here} sets speed_rad_s: give speeds with the speeds axis instead")
    check_keys(table, CONDITION_KEYS, here)
    return conditions_from_mapping(table, where=here)


def _custom_gains(data: Mapping[str, Any], source: str) -> dict[str, Gains]:
    """The ``[gains.NAME]`` tables of a config: exactly kp and ki, each >= 0."""
    gains_table = data.get("gains", {})
    if not isinstance(gains_table, Mapping):
        raise ConfigError(f"{source}: [gains] must be a table of gain sets, got {gains_table!r}")
    custom: dict[str, Gains] = {}
    for name, table in gains_table.items():
        if name in GAIN_SET_NAMES:
            raise ConfigError(f"{source}: gain set {name!r} is built in and cannot be redefined")
        if not isinstance(table, Mapping) or set(table) != {"kp", "ki"}:
            raise ConfigError(f"{source}: [gains.{name}] must give exactly kp and ki")
        for key in ("kp", "ki"):
            value = table[key]
            if not is_finite_number(value) or value < 0:
                raise ConfigError(f"{source}: [gains.{name}] {key} must be >= 0, got {value!r}")
        custom[name] = Gains(kp=float(table["kp"]), ki=float(table["ki"]), name=name)
    return custom


def _window(value: Any, source: str) -> tuple[float, float | None]:
    window = value
    if isinstance(window, int | float) and not isinstance(window, bool):
        window = [window]
    if (
        not isinstance(window, list)
        or not 1 <= len(window) <= 2
        or not all(is_finite_number(w) for w in window)
    ):
        raise ConfigError(
            f"{source}: window must be [start] or [start, end] in seconds, got {window!r}"
        )
    return (float(window[0]), float(window[1]) if len(window) == 2 else None)


def matrix_from_mapping(
    data: Mapping[str, Any],
    base: BenchMatrix,
    *,
    source: str = "bench config",
    imports_allowed: bool = False,
) -> BenchMatrix:
    """``base`` with the keys of a bench config (a TOML table) replacing its fields.

    Args:
        data: The config's keys.
        base: The matrix they change.
        source: Where they came from, in errors.
        imports_allowed: Whether the ``MODULE:NAME`` controllers ``data`` names may be
            imported (the command line's own, or ``--allow-imports``); without it such a
            name is refused, unimported.

    Raises:
        ConfigError: an unknown key, controller, trajectory, arm, gain set or
            condition, or a bad value, naming it.
    """
    check_keys(data, _KEYS, source)
    custom = {**base.custom_gains, **_custom_gains(data, source)}
    custom_conditions: dict[str, Conditions] = dict(base.custom_conditions)
    condition_table = data.get("condition", {})
    if not isinstance(condition_table, Mapping):
        raise ConfigError(
            f"{source}: [condition] must be a table of conditions, got {condition_table!r}"
        )
    for name, table in condition_table.items():
        custom_conditions[name] = _custom_condition(name, table, source)
    gain_names = (*GAIN_SET_NAMES, *custom)
    condition_names = (*CONDITIONS, *custom_conditions)
    paths = outside_controllers(data.get("controllers"), source, imports_allowed=imports_allowed)
    out = replace(
        base,
        custom_gains=custom,
        custom_conditions=custom_conditions,
        imports_allowed=base.imports_allowed | frozenset(paths),
    )
    fields_: dict[str, Any] = {}
    lists = {
        "controllers": (*controller_names(), *paths),
        "trajectories": BENCH_TRAJECTORIES,
        "arms": tuple(ARMS),
        "gain_sets": gain_names,
        "n_link_trajectories": BENCH_TRAJECTORIES,
        "n_link_gain_sets": gain_names,
        "conditions": condition_names,
        "sweep_arms": tuple(ARMS),
        "sweep_trajectories": BENCH_TRAJECTORIES,
    }
    for key, valid in lists.items():
        if key in data:
            fields_[key] = _names(data[key], key, valid, source)
    if "speeds" in data:
        fields_["speeds"] = _speeds(data["speeds"], source)
    if "plane" in data:
        if data["plane"] not in PLANES:
            raise ConfigError(
                f"{source}: plane must be one of {', '.join(PLANES)}, got {data['plane']!r}"
            )
        fields_["plane"] = data["plane"]
    for key in ("duration", "dt"):
        if key in data:
            fields_[key] = _number(data[key], key, source)
    if "window" in data:
        fields_["window"] = _window(data["window"], source)
    if "crossed" in data:
        if not isinstance(data["crossed"], bool):
            raise ConfigError(f"{source}: crossed must be true or false, got {data['crossed']!r}")
        fields_["crossed"] = data["crossed"]
    if "seed" in data:
        seed = data["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"{source}: seed must be a non-negative integer, got {seed!r}")
        fields_["seed"] = seed
    return replace(out, **fields_)


def load_matrix(
    path: str | Path, base: BenchMatrix, *, imports_allowed: bool = False
) -> BenchMatrix:
    """Read a bench config file over ``base`` (its ``MODULE:NAME``s imported only if allowed)."""
    data = load_toml_file(path, what="bench config")
    return matrix_from_mapping(
        data, base, source=f"bench config {path}", imports_allowed=imports_allowed
    )


def with_command_line_condition(
    matrix: BenchMatrix, conditions: Mapping[str, Any], *, source: str = "command line"
) -> BenchMatrix:
    """The matrix under the ``[conditions]`` keys the condition flags gave.

    A seed alone sets the noise seed of every condition of the matrix. Any
    other key makes one condition and one speed of the whole matrix: every
    controller x trajectory x arm x gain set cell (the arms other than 3-paper
    still limited by ``n_link_trajectories`` and ``n_link_gain_sets``) runs once,
    under a condition named `COMMAND_LINE` holding the keys (or nominal, if
    only a speed is given) at ``speed_rad_s`` (or Table III's 10 rad/s).
    """
    keys = dict(conditions)
    if set(keys) == {"seed"}:
        return matrix_from_mapping({"seed": keys["seed"]}, matrix, source=source)
    speed = keys.pop("speed_rad_s", None)
    out = replace(
        matrix,
        crossed=True,
        sweep_arms=None,
        sweep_trajectories=None,
        speeds=(REFERENCE_SPEED,) if speed is None else _speeds(speed, source),
        conditions=(NOMINAL,),
    )
    if keys:
        custom = dict(out.custom_conditions)
        custom[COMMAND_LINE] = _custom_condition(COMMAND_LINE, keys, source)
        out = replace(out, custom_conditions=custom, conditions=(COMMAND_LINE,))
    return out


def matrix_to_mapping(matrix: BenchMatrix) -> dict[str, Any]:
    """The matrix as a bench config (``vlctrl bench --config`` reads it back)."""
    start, end = matrix.window
    out: dict[str, Any] = {
        "controllers": list(matrix.controllers),
        "trajectories": list(matrix.trajectories),
        "arms": list(matrix.arms),
        "gain_sets": list(matrix.gain_sets),
        "plane": matrix.plane,
        "duration": matrix.duration,
        "window": [start] if end is None else [start, end],
        "dt": matrix.dt,
        "conditions": list(matrix.conditions),
        "speeds": list(matrix.speeds),
        "crossed": matrix.crossed,
    }
    for key in ("n_link_trajectories", "n_link_gain_sets", "sweep_arms", "sweep_trajectories"):
        value = getattr(matrix, key)
        if value is not None:
            out[key] = list(value)
    if matrix.seed is not None:
        out["seed"] = matrix.seed
    if matrix.custom_gains:
        out["gains"] = {n: {"kp": g.kp, "ki": g.ki} for n, g in matrix.custom_gains.items()}
    if matrix.custom_conditions:
        out["condition"] = {n: conditions_mapping(c) for n, c in matrix.custom_conditions.items()}
    return out


# [rad/s] the full matrix's speed sweep, as full.toml gives it
FULL_SPEEDS: tuple[float, ...] = full_matrix().speeds
