"""The benchmark matrix: controllers x trajectories x arms x gain sets x conditions x speeds.

`BenchMatrix` says what to run (`full_matrix`, `quick_matrix`, or a sub-matrix
read from a TOML bench config by `matrix_from_mapping`); `plan` turns it into
scenarios, and names the cells that do not apply (the paper's gains for a
controller without the paper's tip PI, mink when it is not installed);
`run_bench` runs the scenarios through `vlctrl.studies.sweep.run_many`, one
controller at a time, and rewrites ``results.json`` and ``results.md`` after
each, so an interrupted bench leaves readable results of what it finished. A
run that diverges or fails is a row that says so; it does not stop the others.

The arms (`ARMS`) are the paper's 3-link arm and 5- and 8-link arms of the
same total length (0.132 m) and total mass (0.03 kg), so that only the number
of joints changes: ``N-equal`` with equal links, ``N-tapered`` with each link
0.8 times the length (and mass) of the one before. Tapering is how real
serial arms and snake-like in-vivo manipulators are built (proximal links carry
the distal ones), and unequal lengths exercise the general fold of the
virtual-link reduction: eq. 15's zeta1 = zeta2 = theta3/2 holds only for equal
links. Every arm starts with the paper's total bend spread over its joints
(`vlctrl.scenario.specs.default_initial_angles`), and every reference of the matrix
stays inside every arm's reach (checked by `vlctrl.sim.runner.prepare` for each
run, and by tests/test_bench.py).

The conditions (`CONDITIONS`: nominal, payload, noise, torque-limit, delay,
friction, push, and any ``[condition.NAME]`` table of a config) are what the
runs meet beyond the nominal arm (`vlctrl.scenario.specs.Conditions`), the
speeds the references' base angular rate [rad/s]. The tuned gain sets are
those of the nominal tuning rule, used unchanged under every condition and at
every speed. The summaries of results.md and the figures read the records
through `vlctrl.studies.bench_tables`; the Coriolis share against speed comes
from `vlctrl.studies.coriolis`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import tomli_w

from vlctrl.control.registry import check_controller, controller_names, outside_controllers
from vlctrl.errors import ConfigError
from vlctrl.pipeline.runs import prepare, run_scenario
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.results.outputs import atomic_write_json, atomic_write_text
from vlctrl.results.records import versions
from vlctrl.scenario import paper
from vlctrl.scenario.gains import GAIN_SET_NAMES, TUNED_GAINS, describe_gains, paper_gains_apply
from vlctrl.scenario.loading import load_toml_file
from vlctrl.scenario.specs import PLANES, Conditions, Gains, Scenario, is_finite_number
from vlctrl.studies.bench_figures import FIGURE_FILES, write_bench_figures
from vlctrl.studies.bench_tables import (
    NOMINAL,
    REFERENCE_SPEED,
    by_condition,
    by_speed,
    degradation,
    error_mm,
    peak_torque,
    row_label,
)
from vlctrl.studies.coriolis import SpeedPoint, reference_point, run_share, speed_at_share
from vlctrl.studies.sweep import SweepResult, run_many

__all__ = [
    "ARMS",
    "COMMAND_LINE",
    "CONDITIONS",
    "FULL_SPEEDS",
    "PRODUCTS",
    "ArmPreset",
    "BenchMatrix",
    "BenchPlan",
    "BenchRun",
    "Cell",
    "ConditionPreset",
    "conditions_mapping",
    "coriolis_study",
    "full_matrix",
    "load_matrix",
    "matrix_from_mapping",
    "matrix_to_mapping",
    "plan",
    "quick_matrix",
    "render_results",
    "run_bench",
    "with_command_line_condition",
]

TOTAL_LENGTH = 3 * paper.LINK_LENGTH  # [m], the paper arm's reach
TOTAL_MASS = 3 * paper.LINK_MASS  # [kg]
TAPER = 0.8  # length (and mass) ratio of each link to the one before it


@dataclass(frozen=True)
class ArmPreset:
    """A named arm of the matrix.

    Attributes:
        name: Its name in bench configs and tables.
        lengths: Link lengths [m].
        masses: Link masses [kg].
        description: One line for the tables.
    """

    name: str
    lengths: tuple[float, ...]
    masses: tuple[float, ...]
    description: str

    @property
    def links(self) -> int:
        """Number of links."""
        return len(self.lengths)

    def mapping(self, plane: str) -> dict[str, Any]:
        """The ``[arm]`` table of a scenario for this arm."""
        return {"lengths": list(self.lengths), "masses": list(self.masses), "plane": plane}


def _equal(links: int) -> ArmPreset:
    return ArmPreset(
        f"{links}-equal",
        (TOTAL_LENGTH / links,) * links,
        (TOTAL_MASS / links,) * links,
        f"{links} equal links of {1e3 * TOTAL_LENGTH / links:.1f} mm",
    )


def _tapered(links: int) -> ArmPreset:
    weights = [TAPER**i for i in range(links)]
    total = sum(weights)
    lengths = tuple(TOTAL_LENGTH * w / total for w in weights)
    return ArmPreset(
        f"{links}-tapered",
        lengths,
        tuple(TOTAL_MASS * w / total for w in weights),
        f"{links} links tapering by {TAPER:g}, "
        f"{1e3 * lengths[0]:.1f} to {1e3 * lengths[-1]:.1f} mm",
    )


ARMS: dict[str, ArmPreset] = {
    "3-paper": ArmPreset(
        "3-paper",
        (paper.LINK_LENGTH,) * 3,
        (paper.LINK_MASS,) * 3,
        "the paper's: 3 links of 44 mm, 10 g (Table III)",
    ),
    **{a.name: a for a in (_equal(5), _tapered(5), _equal(8), _tapered(8))},
}

BENCH_TRAJECTORIES = ("circle", "eight", "knot")
FULL_SPEEDS = (1.0, 2.0, 5.0, 10.0, 20.0, 40.0)  # [rad/s] the full matrix's speed sweep
COMMAND_LINE = "command-line"  # the condition the condition flags of `vlctrl bench` make


@dataclass(frozen=True)
class ConditionPreset:
    """A named condition of the matrix.

    Attributes:
        name: Its name in bench configs, records and tables.
        conditions: What the runs meet (`vlctrl.scenario.specs.Conditions`;
            the speed comes from the ``speeds`` axis, never from here).
        description: One line for the tables.
    """

    name: str
    conditions: Conditions
    description: str

    def mapping(self) -> dict[str, Any]:
        """The ``[conditions]`` keys that differ from the nominal run (TOML-writable)."""
        return conditions_mapping(self.conditions)


def conditions_mapping(conditions: Conditions) -> dict[str, Any]:
    """The keys of ``conditions`` that differ from the nominal run, as plain values."""
    nominal = Conditions()
    out: dict[str, Any] = {}
    for item in fields(Conditions):
        value = getattr(conditions, item.name)
        if value != getattr(nominal, item.name):
            out[item.name] = list(value) if isinstance(value, tuple) else value
    return out


# The presets' values, and why, are in docs/benchmark.md ("Conditions").
CONDITIONS: dict[str, ConditionPreset] = {
    p.name: p
    for p in (
        ConditionPreset(NOMINAL, Conditions(), "Table III's arm, perfect sensing, no limits"),
        ConditionPreset(
            "payload",
            Conditions(payload_kg=0.1),
            "a 0.1 kg tool at the tip, in the plant only",
        ),
        ConditionPreset(
            "noise",
            Conditions(noise_q_rad=1e-4, noise_qd_rad_s=1e-2, seed=0),
            "encoder noise: 1e-4 rad on the angles, 1e-2 rad/s on the rates seen (seed 0)",
        ),
        ConditionPreset(
            "torque-limit",
            Conditions(torque_limit_nm=(0.05,)),
            "every motor saturates at 0.05 N m",
        ),
        ConditionPreset(
            "delay",
            Conditions(delay_steps=2),
            "the controller sees the state 2 control steps (0.2 ms) late",
        ),
        ConditionPreset(
            "friction",
            Conditions(friction_nm=0.005),
            "Coulomb friction of 0.005 N m at every joint",
        ),
        ConditionPreset(
            "push",
            Conditions(tip_force_n=(0.5, 0.0), tip_force_window_s=(2.0, 2.5)),
            "a 0.5 N push along x at the tip from 2.0 to 2.5 s",
        ),
    )
}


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

    def condition(self, name: str) -> Conditions:
        """The conditions named ``name``, with the matrix's seed if it sets one."""
        preset = self.custom_conditions.get(name)
        conditions = CONDITIONS[name].conditions if preset is None else preset
        return conditions if self.seed is None else replace(conditions, seed=self.seed)


def full_matrix() -> BenchMatrix:
    """Every registered controller, trajectory, arm and gain set, 5 s runs as the paper's.

    Plus the sweeps on the paper's arm and the circle (Case I): every condition
    of `CONDITIONS` at 10 rad/s, and the nominal arm at `FULL_SPEEDS`.
    """
    return BenchMatrix(
        controllers=controller_names(),
        conditions=tuple(CONDITIONS),
        speeds=FULL_SPEEDS,
        sweep_arms=("3-paper",),
        sweep_trajectories=("circle",),
    )


def quick_matrix() -> BenchMatrix:
    """The reduced matrix of ``--quick``: 2 s runs; the 3-link arm, plus one tapered arm.

    With the nominal, payload and noise conditions on the 3-link arm's circle.
    """
    return BenchMatrix(
        controllers=controller_names(),
        arms=("3-paper", "5-tapered"),
        duration=2.0,
        n_link_trajectories=("circle",),
        n_link_gain_sets=("tuned",),
        conditions=(NOMINAL, "payload", "noise"),
        sweep_arms=("3-paper",),
        sweep_trajectories=("circle",),
    )


_KEYS = {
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
}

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


_CONDITION_KEYS = tuple(f.name for f in fields(Conditions) if f.name != "speed_rad_s")


def _custom_condition(name: str, table: Any, where: str) -> Conditions:
    here = f"{where}: [condition.{name}]"
    if name in CONDITIONS:
        raise ConfigError(f"{where}: condition {name!r} is built in and cannot be redefined")
    if not isinstance(table, Mapping):
        raise ConfigError(f"{here} must be a table of condition keys, got {table!r}")
    if "speed_rad_s" in table:
        raise ConfigError(f"{here} sets speed_rad_s: give speeds with the speeds axis instead")
    unknown = sorted(set(table) - set(_CONDITION_KEYS))
    if unknown:
        raise ConfigError(
            f"{here} unknown key {unknown[0]!r} (valid: {', '.join(_CONDITION_KEYS)})"
        )
    values = dict(table)
    limit = values.get("torque_limit_nm")
    if limit is not None and not isinstance(limit, list):
        values["torque_limit_nm"] = [limit]
    try:
        return Conditions(**values)
    except ConfigError as exc:
        raise ConfigError(f"{here} {exc}") from None
    except TypeError as exc:  # a value of the wrong kind for the dataclass
        raise ConfigError(f"{here} {exc}") from None


def matrix_from_mapping(
    data: Mapping[str, Any], base: BenchMatrix, *, source: str = "bench config"
) -> BenchMatrix:
    """``base`` with the keys of a bench config (a TOML table) replacing its fields.

    Raises:
        ConfigError: an unknown key, controller, trajectory, arm, gain set or
            condition, or a bad value, naming it.
    """
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise ConfigError(
            f"{source}: unknown key {unknown[0]!r} (valid: {', '.join(sorted(_KEYS))})"
        )
    custom: dict[str, Gains] = dict(base.custom_gains)
    gains_table = data.get("gains", {})
    if not isinstance(gains_table, Mapping):
        raise ConfigError(f"{source}: [gains] must be a table of gain sets, got {gains_table!r}")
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
    out = replace(base, custom_gains=custom, custom_conditions=custom_conditions)
    fields_: dict[str, Any] = {}
    lists = {
        "controllers": (*controller_names(), *outside_controllers(data.get("controllers"), source)),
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
        window = data["window"]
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
        fields_["window"] = (float(window[0]), float(window[1]) if len(window) == 2 else None)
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


def load_matrix(path: str | Path, base: BenchMatrix) -> BenchMatrix:
    """Read a bench config file over ``base``."""
    data = load_toml_file(path, what="bench config")
    return matrix_from_mapping(data, base, source=f"bench config {path}")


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


@dataclass(frozen=True)
class Cell:
    """One controller x trajectory x arm x gain set x condition x speed of the matrix.

    Attributes:
        controller, trajectory, arm, gain_set, condition: The coordinates.
        speed: The reference's base angular rate [rad/s].
        scenario: What runs, or None if the cell does not apply.
        note: Why it does not apply (empty if it runs).
    """

    controller: str
    trajectory: str
    arm: str
    gain_set: str
    scenario: Scenario | None
    note: str = ""
    condition: str = NOMINAL
    speed: float = REFERENCE_SPEED

    @property
    def key(self) -> tuple[str, str, str, str, str, float]:
        """(controller, trajectory, arm, gain set, condition, speed): the cell's coordinates."""
        return (
            self.controller,
            self.trajectory,
            self.arm,
            self.gain_set,
            self.condition,
            self.speed,
        )

    @property
    def nominal(self) -> bool:
        """Whether the cell is the nominal condition at Table III's speed (no sweep)."""
        return self.condition == NOMINAL and self.speed == REFERENCE_SPEED


@dataclass(frozen=True)
class BenchPlan:
    """The matrix's cells, in run order."""

    matrix: BenchMatrix
    cells: tuple[Cell, ...]

    @property
    def runs(self) -> list[Cell]:
        """The cells that run."""
        return [c for c in self.cells if c.scenario is not None]


def _not_applicable(controller: str, gain_set: str) -> str:
    if controller == "mink":
        from vlctrl.control.baselines.mink_ik import mink_available

        if not mink_available():
            return "not run: mink is not installed (pip install 'vlctrl[mink]')"
    if gain_set == "paper" and not paper_gains_apply(controller):
        return "n/a: Table III gives only the paper's tip-PI gains"
    if gain_set == "tuned" and controller not in TUNED_GAINS:
        return f"not run: no tuned gains (run `vlctrl tune {controller}`)"
    return ""


def _in_matrix(
    matrix: BenchMatrix, trajectory: str, arm: str, gain_set: str, condition: str, speed: float
) -> bool:
    if arm != "3-paper" and (
        (matrix.n_link_trajectories is not None and trajectory not in matrix.n_link_trajectories)
        or (matrix.n_link_gain_sets is not None and gain_set not in matrix.n_link_gain_sets)
    ):
        return False
    off_condition, off_speed = condition != NOMINAL, speed != REFERENCE_SPEED
    if not (off_condition or off_speed):
        return True
    if matrix.sweep_arms is not None and arm not in matrix.sweep_arms:
        return False
    if matrix.sweep_trajectories is not None and trajectory not in matrix.sweep_trajectories:
        return False
    return matrix.crossed or not (off_condition and off_speed)


def _check_axes(matrix: BenchMatrix, cells: Sequence[Cell]) -> None:
    """ConfigError naming a condition or speed of the matrix that has no cell."""
    how = (
        "uncrossed, a condition other than nominal runs at 10 rad/s and a speed other than "
        "10 rad/s under nominal; list them, or set crossed = true"
    )
    conditions = {c.condition for c in cells}
    for name in matrix.conditions:
        if name not in conditions:
            raise ConfigError(f"condition {name!r} has no cell in the bench matrix ({how})")
    speeds = {c.speed for c in cells}
    for speed in matrix.speeds:
        if speed not in speeds:
            raise ConfigError(f"speed {speed:g} rad/s has no cell in the bench matrix ({how})")


def _check_pushes(matrix: BenchMatrix) -> None:
    """ConfigError for a condition whose push would end after the runs do (it would not act)."""
    for name in matrix.conditions:
        conditions = matrix.condition(name)
        if conditions.pushes and conditions.tip_force_window_s[1] > matrix.duration:
            start, end = conditions.tip_force_window_s
            raise ConfigError(
                f"condition {name!r} pushes from {start:g} to {end:g} s, beyond the "
                f"{matrix.duration:g} s runs (leave it out, or lengthen the runs)"
            )


def plan(matrix: BenchMatrix) -> BenchPlan:
    """Every cell of ``matrix`` with its scenario, validated; ConfigError if nothing would run."""
    for key in ("controllers", "trajectories", "arms", "gain_sets", "conditions", "speeds"):
        if not getattr(matrix, key):
            raise ConfigError(f"the bench matrix is empty: no {key.replace('_', ' ')}")
    for controller in matrix.controllers:
        check_controller(controller, "bench:")  # a plug-in's gain space, before its cells
    cells: list[Cell] = []
    for controller in matrix.controllers:
        for trajectory in matrix.trajectories:
            for arm_name in matrix.arms:
                arm = ARMS[arm_name]
                for gain_set in matrix.gain_sets:
                    note = _not_applicable(controller, gain_set)
                    for condition in matrix.conditions:
                        for speed in matrix.speeds:
                            if not _in_matrix(
                                matrix, trajectory, arm_name, gain_set, condition, speed
                            ):
                                continue
                            scenario = (
                                None
                                if note
                                else _scenario(
                                    matrix, controller, trajectory, arm, gain_set, condition, speed
                                )
                            )
                            cells.append(
                                Cell(
                                    controller,
                                    trajectory,
                                    arm_name,
                                    gain_set,
                                    scenario,
                                    note,
                                    condition,
                                    speed,
                                )
                            )
    _check_axes(matrix, cells)
    _check_pushes(matrix)
    if not any(c.scenario is not None for c in cells):
        raise ConfigError(
            f"the bench matrix is empty: no cell applies ({cells[0].note if cells else 'no cells'})"
        )
    return BenchPlan(matrix, tuple(cells))


def _scenario(
    matrix: BenchMatrix,
    controller: str,
    trajectory: str,
    arm: ArmPreset,
    gain_set: str,
    condition: str,
    speed: float,
) -> Scenario:
    custom = matrix.custom_gains.get(gain_set)
    gains: Any = (
        gain_set if custom is None else {"kp": custom.kp, "ki": custom.ki, "name": custom.name}
    )
    start, end = matrix.window
    where = f"{controller}/{trajectory}/{arm.name}/{gain_set}/{condition}/{speed:g}"
    return scenario_from_mapping(
        {
            "name": f"{controller}-{trajectory}-{arm.name}-{gain_set}-{condition}-w{speed:g}",
            "arm": arm.mapping(matrix.plane),
            "trajectory": {"name": trajectory},
            "controller": {"name": controller, "gains": gains},
            "sim": {
                "duration": matrix.duration,
                "dt": matrix.dt,
                "window": [start] if end is None else [start, end],
            },
            "conditions": {**conditions_mapping(matrix.condition(condition)), "speed_rad_s": speed},
        },
        source=f"bench cell {where}",
    )


# ---------------------------------------------------------------------------
# Running


def _record(cell: Cell, result: SweepResult) -> dict[str, Any]:
    bench = {
        "arm": cell.arm,
        "gain_set": cell.gain_set,
        "condition": cell.condition,
        "speed_rad_s": cell.speed,
    }
    if result.record is not None:
        return {**result.record, "bench": bench}
    scenario = result.scenario
    return {
        "scenario": scenario.name,
        "controller": cell.controller,
        "trajectory": cell.trajectory,
        "links": scenario.arm.links,
        "lengths_m": list(scenario.arm.lengths),
        "plane": scenario.arm.plane,
        "gains": {
            "kp": scenario.controller.gains.kp,
            "ki": scenario.controller.gains.ki,
            "name": scenario.controller.gains.name,
        },
        "status": "error",
        "diverged": False,
        "error": result.error,
        "bench": bench,
        "versions": versions(),
    }


@dataclass
class BenchRun:
    """What `run_bench` produced: the records (in plan order) and how long it took.

    Attributes:
        coriolis: Per trajectory of the speed sweep on the 3-link arm, the
            Coriolis share at each speed (`vlctrl.studies.coriolis.SpeedPoint`),
            empty if the matrix has no speed sweep there or it has not run yet.
    """

    plan: BenchPlan
    records: list[dict[str, Any]]
    wall_time_s: float
    complete: bool
    executor: str
    workers: int | None
    coriolis: dict[str, list[SpeedPoint]] = field(default_factory=dict)


def run_bench(
    bench_plan: BenchPlan,
    out: Path,
    *,
    executor: str = "local",
    workers: int | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    command: str = "vlctrl bench",
) -> BenchRun:
    """Run the plan's scenarios, writing results.json and results.md after each controller.

    At the end (or when interrupted) it also writes the figures
    (`vlctrl.studies.bench_figures`) and, if the matrix sweeps speed on the
    3-link arm, the Coriolis shares (`coriolis_study`) to coriolis.json.
    """
    runs = bench_plan.runs
    records: dict[int, dict[str, Any]] = {}
    total = len(runs)
    start = time.perf_counter()
    state = BenchRun(bench_plan, [], 0.0, False, executor, workers)
    done_before = 0
    try:
        for controller in bench_plan.matrix.controllers:
            group = [i for i, c in enumerate(runs) if c.controller == controller]
            if not group:
                continue
            # Longest runs first, so the pool's tail is short.
            group.sort(key=lambda i: -_cost(runs[i]))

            def tick(
                done: int, _total: int, _offset: int = done_before, _c: str = controller
            ) -> None:
                if progress:
                    progress(_offset + done, total, _c)

            results = run_many(
                [s for i in group if (s := runs[i].scenario) is not None],
                executor=executor,
                workers=workers,
                progress=tick,
            )
            for i, result in zip(group, results, strict=True):
                records[i] = _record(runs[i], result)
            done_before += len(group)
            state.records = [records[i] for i in sorted(records)]
            state.wall_time_s = time.perf_counter() - start
            _write(out, state, command)
        state.coriolis = coriolis_study(bench_plan.matrix)
        state.complete = True
    finally:
        state.records = [records[i] for i in sorted(records)]
        state.wall_time_s = time.perf_counter() - start
        _write(out, state, command, final=True)
    return state


def _cost(cell: Cell) -> float:
    scenario = cell.scenario
    if scenario is None:
        return 0.0
    return scenario.sim.steps * (scenario.arm.links + 2)


def coriolis_study(matrix: BenchMatrix) -> dict[str, list[SpeedPoint]]:
    """The Coriolis share at every speed of the matrix, per sweep trajectory, on the 3-link arm.

    Along each reference (`vlctrl.studies.coriolis.reference_point`) and along
    single runs of the virtual-link controller with each of the matrix's gain
    sets (its applied torque; `vlctrl.studies.coriolis.run_share`), over the
    matrix's window. Empty unless the matrix has two speeds or more and runs
    the 3-link arm's sweeps.
    """
    arm = "3-paper"
    if (
        len(matrix.speeds) < 2
        or arm not in matrix.arms
        or (matrix.sweep_arms is not None and arm not in matrix.sweep_arms)
    ):
        return {}
    trajectories = [
        t
        for t in matrix.trajectories
        if matrix.sweep_trajectories is None or t in matrix.sweep_trajectories
    ]
    gain_sets = [
        g
        for g in matrix.gain_sets
        if "virtual-link" in matrix.controllers and not _not_applicable("virtual-link", g)
    ]
    out: dict[str, list[SpeedPoint]] = {}
    for trajectory in trajectories:
        points = []
        for speed in sorted(matrix.speeds):
            base = _scenario(matrix, "virtual-link", trajectory, ARMS[arm], "tuned", NOMINAL, speed)
            window = base.sim.resolved_window()
            prepared = prepare(base)
            point = reference_point(base.arm, prepared.reference, speed, window)
            shares = {}
            for gain_set in gain_sets:
                scenario = _scenario(
                    matrix, "virtual-link", trajectory, ARMS[arm], gain_set, NOMINAL, speed
                )
                result = run_scenario(scenario)
                recording = result.recording
                if recording.status != "completed":
                    continue
                shares[gain_set] = run_share(
                    scenario.arm, recording.t, recording.q, recording.qd, recording.tau, window
                )
            points.append(replace(point, run_shares=shares))
        out[trajectory] = points
    return out


PRODUCTS = (
    "results.json",
    "results.md",
    "matrix.toml",
    "coriolis.json",
    *FIGURE_FILES,
)  # every file a bench may write in its output directory


def _write(out: Path, state: BenchRun, command: str, *, final: bool = False) -> None:
    atomic_write_json(out / "results.json", state.records)
    if final:
        write_bench_figures(out, state.records, state.plan.matrix.conditions)
        if state.coriolis:
            atomic_write_json(
                out / "coriolis.json",
                {t: [p.to_json() for p in points] for t, points in state.coriolis.items()},
            )
    atomic_write_text(out / "results.md", render_results(state, command=command))
    atomic_write_text(
        out / "matrix.toml",
        "# The bench matrix of this run; `vlctrl bench --config THIS_FILE` repeats it.\n"
        + tomli_w.dumps(matrix_to_mapping(state.plan.matrix)),
    )


# ---------------------------------------------------------------------------
# The tables


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    number = float(value)
    if not math.isfinite(number):
        return "-"
    return f"{number:.3g}"


def _row_values(record: dict[str, Any] | None, note: str) -> tuple[str, list[str]]:
    """The note column and the six number columns of one row."""
    if record is None:
        return note, [""] * 6
    status = record.get("status")
    if status == "error":
        return f"error: {record.get('error')}", [""] * 6
    mx, rms = record["max_abs_error_mm"], record["rms_error_mm"]
    values = [
        _fmt(mx["x"]),
        _fmt(mx["y"]),
        _fmt(rms["x"]),
        _fmt(rms["y"]),
        _fmt(peak_torque(record)),
        f"{record['wall_time_s']:.2f}",
    ]
    if status != "completed":
        return f"**{status}**: {record.get('reason', '')}", values
    return "", values


def _gains_label(controller: str, gain_set: str, record: dict[str, Any] | None) -> str:
    if record is None:
        return gain_set
    gains = record["gains"]
    return f"{gain_set} ({describe_gains(controller, Gains(gains['kp'], gains['ki']))})"


def _condition_line(matrix: BenchMatrix, name: str) -> str:
    preset = CONDITIONS.get(name)
    keys = conditions_mapping(matrix.condition(name))
    text = ", ".join(f"{k} = {v}" for k, v in keys.items()) or "none of the condition keys"
    what = preset.description if preset is not None and name not in matrix.custom_conditions else ""
    return f"`{name}`" + (f" {what}" if what else "") + f" ({text})"


def _cell_text(record: dict[str, Any] | None) -> str:
    if record is None:
        return ""
    status = record.get("status")
    if status == "error":
        return "error"
    value = error_mm(record)
    if status != "completed":
        return f"{status}" + (f" ({_fmt(value)})" if value is not None else "")
    return _fmt(value)


def _slices(state: BenchRun, axis: str) -> list[tuple[str, str]]:
    """The (trajectory, arm) pairs whose records span two values or more of ``axis``."""
    values: dict[tuple[str, str], set[Any]] = {}
    for record in state.records:
        key = (record["trajectory"], record["bench"]["arm"])
        values.setdefault(key, set()).add(record["bench"][axis])
    return [key for key, seen in values.items() if len(seen) >= 2]


def _summary_speed(matrix: BenchMatrix) -> float:
    return REFERENCE_SPEED if REFERENCE_SPEED in matrix.speeds else matrix.speeds[0]


def _condition_tables(state: BenchRun) -> list[str]:
    matrix = state.plan.matrix
    speed = _summary_speed(matrix)
    lines: list[str] = []
    for trajectory, arm in _slices(state, "condition"):
        table = by_condition(state.records, trajectory, arm, speed)
        conditions = [c for c in matrix.conditions if any(c in row for row in table.values())]
        lines += [
            f"## Under conditions: {trajectory}, {arm}, {speed:g} rad/s",
            "",
            "Max |e| [mm] over the window (the larger of x and y), with the same gains under "
            "every condition.",
            "",
            "| controller | gains | " + " | ".join(conditions) + " |",
            "|:---|:---|" + "---:|" * len(conditions),
        ]
        for (controller, gain_set), cells in table.items():
            lines.append(
                f"| {controller} | {gain_set} | "
                + " | ".join(_cell_text(cells.get(c)) for c in conditions)
                + " |"
            )
        lines.append("")
        least = [c for c in conditions if c != NOMINAL]
        if NOMINAL in conditions and least:
            lines += ["Against the nominal run of the same gains:", ""]
            for condition in least:
                lines.append(f"- {_degradation_line(table, condition)}")
            lines.append("")
    return lines


def _degradation_line(table: dict[tuple[str, str], dict[str, Any]], condition: str) -> str:
    changes = degradation(table, condition)
    tuned = [d for d in changes if d.gain_set != "paper"]
    ranked = sorted((d for d in tuned if d.ratio is not None), key=lambda d: d.ratio or 0.0)
    lost = [d.controller for d in tuned if d.ratio is None]
    best = min(
        (d for d in changes if d.condition_mm is not None),
        key=lambda d: d.condition_mm or 0.0,
        default=None,
    )
    text = f"`{condition}`: "
    if ranked:
        first = ranked[0]
        text += (
            f"degrades least (tuned sets): {first.controller}, x{first.ratio:.3g} "
            f"({_fmt(first.nominal_mm)} -> {_fmt(first.condition_mm)} mm); most: "
            f"{ranked[-1].controller}, x{ranked[-1].ratio:.3g}"
        )
    else:
        text += "no tuned set has both numbers"
    if best is not None:
        text += (
            f"; lowest error under it: {row_label(best.controller, best.gain_set)}, "
            f"{_fmt(best.condition_mm)} mm"
        )
    if lost:
        text += f"; no number (diverged or failed): {', '.join(lost)}"
    return text


def _speed_tables(state: BenchRun) -> list[str]:
    matrix = state.plan.matrix
    lines: list[str] = []
    condition = NOMINAL if NOMINAL in matrix.conditions else matrix.conditions[0]
    for trajectory, arm in _slices(state, "speed_rad_s"):
        table = by_speed(state.records, trajectory, arm, condition)
        speeds = sorted({s for row in table.values() for s in row})
        if len(speeds) < 2:
            continue
        lines += [
            f"## Against speed: {trajectory}, {arm}, {condition}",
            "",
            "Max |e| [mm] over the window (the larger of x and y) against the reference's base "
            "rate W [rad/s] (Table III's is 10 rad/s).",
            "",
            "| controller | gains | " + " | ".join(f"{s:g}" for s in speeds) + " |",
            "|:---|:---|" + "---:|" * len(speeds),
        ]
        for (controller, gain_set), cells in table.items():
            lines.append(
                f"| {controller} | {gain_set} | "
                + " | ".join(_cell_text(cells.get(s)) for s in speeds)
                + " |"
            )
        lines.append("")
    return lines


def _coriolis_tables(state: BenchRun) -> list[str]:
    lines: list[str] = []
    for trajectory, points in state.coriolis.items():
        gain_sets = sorted({g for p in points for g in p.run_shares})
        speed = speed_at_share([p.speed_rad_s for p in points], [p.share for p in points], 0.1)
        lines += [
            f"## Coriolis and centrifugal torques: {trajectory}, 3-paper",
            "",
            "C(q, q') q' is MuJoCo's `qfrc_bias` of the arm with gravity off, checked against "
            "the arm's Lagrangian by hand (`vlctrl.studies.coriolis`). *Share* is RMS |C q'| "
            "over RMS |tau| in the metric window (norms over the joints): along the reference, "
            "tau is the torque that moves the arm along it (minimum-norm joint rates, "
            "`mj_inverse`), what any controller that tracks it must apply; *high-speed limit* "
            "leaves the joint resistance out of tau (the share's limit as W grows); along a "
            "virtual-link run, tau is the torque the controller applied.",
            "",
            "| W [rad/s] | share along the reference | high-speed limit | RMS C q' [N m] "
            "| RMS tau [N m] | peak tau [N m] | hand vs MuJoCo |"
            + "".join(f" virtual-link / {g} run |" for g in gain_sets),
            "|---:|---:|---:|---:|---:|---:|---:|" + "---:|" * len(gain_sets),
        ]
        for p in points:
            lines.append(
                f"| {p.speed_rad_s:g} | {p.share:.3g} | {p.high_speed_share:.3g} "
                f"| {p.coriolis_rms_nm:.3g} | {p.torque_rms_nm:.3g} | {p.peak_torque_nm:.3g} "
                f"| {p.lagrangian_mismatch:.1e} |"
                + "".join(f" {_fmt(p.run_shares.get(g))} |" for g in gain_sets)
            )
        top = max(points, key=lambda p: p.speed_rad_s)
        lines += [
            "",
            (
                f"The share along the reference reaches 10 % at {speed:.3g} rad/s."
                if speed is not None
                else f"The share along the reference stays below 10 % at every speed up to "
                f"{top.speed_rad_s:g} rad/s (at most {max(p.share for p in points):.3g}); it "
                f"tends to {top.high_speed_share:.3g} as W grows."
            ),
            "",
        ]
    return lines


def _detail_tables(state: BenchRun, *, nominal: bool) -> list[str]:
    """The per-run rows: the nominal cells by trajectory and arm, or the sweeps'."""
    matrix = state.plan.matrix
    by_cell = {
        (
            r["controller"],
            r["trajectory"],
            r["bench"]["arm"],
            r["bench"]["gain_set"],
            r["bench"]["condition"],
            float(r["bench"]["speed_rad_s"]),
        ): r
        for r in state.records
    }
    numbers = "max x [mm] | max y [mm] | RMS x [mm] | RMS y [mm] | peak torque [N m] | wall [s] |"
    if nominal:
        header = f"| controller | gains | note | {numbers}"
        rule = "|:---|:---|:---|---:|---:|---:|---:|---:|---:|"
    else:
        header = (
            f"| controller | gains | condition | W [rad/s] | note | {numbers} "
            "push peak [mm] | recovery [s] |"
        )
        rule = "|:---|:---|:---|---:|:---|---:|---:|---:|---:|---:|---:|---:|---:|"
    lines: list[str] = []
    for trajectory in matrix.trajectories:
        section = [f"## {trajectory}" + ("" if nominal else ": the sweeps"), ""]
        any_rows = False
        for arm in matrix.arms:
            cells = [
                c
                for c in state.plan.cells
                if c.trajectory == trajectory and c.arm == arm and c.nominal == nominal
            ]
            if not cells:
                continue
            any_rows = True
            section += [f"### {arm}: {ARMS[arm].description}", "", header, rule]
            for cell in cells:
                record = by_cell.get(cell.key)
                note = cell.note or ("" if record is not None else "not run (bench stopped)")
                note, values = _row_values(record, note)
                label = _gains_label(cell.controller, cell.gain_set, record)
                if nominal:
                    section.append(
                        f"| {cell.controller} | {label} | {note} | {' | '.join(values)} |"
                    )
                else:
                    push = (record or {}).get("push") or {}
                    section.append(
                        f"| {cell.controller} | {label} | {cell.condition} | {cell.speed:g} "
                        f"| {note} | {' | '.join(values)} | {_fmt(push.get('peak_error_mm'))} "
                        f"| {_push_recovery(push)} |"
                    )
            section.append("")
        if any_rows:
            lines += section
    return lines


def _push_recovery(push: Mapping[str, Any]) -> str:
    if not push:
        return "-"
    recovery = push.get("recovery_s")
    return "not recovered" if recovery is None else f"{recovery:.3g}"


def render_results(state: BenchRun, *, command: str = "vlctrl bench") -> str:
    """results.md: the summaries by condition and speed, the figures, then every run's row."""
    matrix = state.plan.matrix
    runs = state.plan.runs
    start, end = matrix.window
    window = f"[{start:g}, {matrix.duration if end is None else end:g}] s"
    v = versions()
    finished = len(state.records)
    lines = [
        "# vlctrl benchmark results",
        "",
        f"Written by `{command}` (vlctrl {v['vlctrl']}, MuJoCo {v['mujoco']}, numpy {v['numpy']}).",
        f"{finished} of {len(runs)} runs done"
        + ("" if state.complete else " (INCOMPLETE: the bench stopped early)")
        + f" in {state.wall_time_s:.0f} s of wall time, executor `{state.executor}`, "
        f"workers {state.workers or 'all cores'}.",
        "",
        f"Every run: {matrix.plane} plane, {matrix.duration:g} s at dt = {matrix.dt:g} s "
        "(RK4, control step = physics step), the trajectory's default parameters "
        "(the paper's cases, see `vlctrl.references.trajectories`) at the run's speed W "
        "(the reference's base angular rate; Table III's is 10 rad/s). Errors are "
        "reference minus actual "
        f"tip position over the window {window}, per axis: max |e| and RMS, in mm. Peak "
        "torque is the largest |tau| of any joint over the whole run, start-up "
        "included, "
        "in N m. Wall time [s] is the closed loop's as "
        "`vlctrl.studies.sweep.run_many` reports it (for "
        "runs it batches together, each run's share of the batch's loop; virtual-link and "
        "jacobian-transpose run compiled, the others' laws in Python; the machine may have "
        "been shared).",
        "",
        "Gain sets: `paper` is Table III exactly (Kp = 0.5 N s/m, Ki = 0.01 "
        "N/m) and applies "
        "only to the controllers built on the paper's PI on tip-velocity error; for the others "
        "the paper gives no gains, and the cell says n/a. `tuned` is "
        "`vlctrl.scenario.gains.TUNED_GAINS`, "
        "found for each controller by the same procedure (`vlctrl tune`, see "
        "`vlctrl.studies.tuning`: "
        "a grid of its two main gains on the 3-link arm's Case I circle, nominal conditions, "
        "peak torque within "
        "1 N m, both gains doubled without divergence) and used unchanged on every arm and "
        "trajectory, under every condition and at every speed: the tables show robustness, "
        "not re-tuning.",
        "",
        "Conditions: " + "; ".join(_condition_line(matrix, c) for c in matrix.conditions) + ". "
        "Model-based controllers (operational-space, mink) keep the nominal model.",
        "",
        "Speeds: "
        + ", ".join(f"{s:g}" for s in matrix.speeds)
        + " rad/s"
        + (
            "; every condition at every speed."
            if matrix.crossed
            else "; one factor at a time: a condition other than nominal at 10 rad/s, a speed "
            "other than 10 rad/s under nominal."
        )
        + (
            f" The sweeps run on {', '.join(matrix.sweep_arms or matrix.arms)} and "
            f"{', '.join(matrix.sweep_trajectories or matrix.trajectories)}."
        ),
        "",
        "Arms: " + "; ".join(f"`{ARMS[a].name}` {ARMS[a].description}" for a in matrix.arms) + ".",
        "",
        "## Figures",
        "",
        "- [errors_by_condition.png](errors_by_condition.png): max |e| by controller and "
        "condition, log colour scale;",
        "- [error_vs_speed.png](error_vs_speed.png): max |e| against speed, log-log, Table "
        "III's gains and the tuned ones;",
        "- [torque_vs_error.png](torque_vs_error.png): peak torque against max |e| for every run.",
        "",
        *_condition_tables(state),
        *_speed_tables(state),
        *_coriolis_tables(state),
        *_detail_tables(state, nominal=True),
        *_detail_tables(state, nominal=False),
    ]
    return "\n".join(lines)
