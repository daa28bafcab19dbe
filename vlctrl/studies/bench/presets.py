"""The bench's named arms and conditions, read from the TOML files shipped with vlctrl.

``scenarios/bench/arms.toml`` and ``scenarios/bench/conditions.toml`` of a
checkout (``vlctrl/_scenarios/bench/`` inside a wheel) hold the presets; this
module reads them through the scenario loader (`vlctrl.scenario.loading`: the
same file reader, the same unknown-key check, the same checks of an ``[arm]``
or ``[conditions]`` table), so a bad preset is a one-line `ConfigError` naming
its file, its table and the key.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from vlctrl.errors import ConfigError
from vlctrl.scenario.bundled import bundled_dir
from vlctrl.scenario.loading import (
    arm_from_mapping,
    check_keys,
    conditions_from_mapping,
    load_toml_file,
)
from vlctrl.scenario.specs import Conditions, check_links, positive
from vlctrl.studies.bench_tables import NOMINAL

__all__ = [
    "ARMS_FILE",
    "CONDITIONS_FILE",
    "CONDITION_KEYS",
    "ArmPreset",
    "ConditionPreset",
    "bench_data_dir",
    "conditions_mapping",
    "load_arms",
    "load_conditions",
    "preset_table",
]

ARMS_FILE = "arms.toml"
CONDITIONS_FILE = "conditions.toml"
# The keys of a condition preset: a scenario's [conditions] keys but the speed (an axis).
CONDITION_KEYS = tuple(f.name for f in fields(Conditions) if f.name != "speed_rad_s")


def bench_data_dir() -> Path:
    """The folder of the bench's TOML files: ``bench/`` of the bundled scenarios' folder."""
    return bundled_dir() / "bench"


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


def preset_table(data: Mapping[str, Any], kind: str, where: str) -> Mapping[str, Any]:
    """The ``[KIND.NAME]`` tables of a preset file, each one checked to be a table."""
    check_keys(data, (kind,), where)
    tables = data.get(kind)
    if not isinstance(tables, Mapping) or not tables:
        raise ConfigError(f"{where}: [{kind}.NAME] tables are missing, got {tables!r}")
    for name, table in tables.items():
        if not isinstance(table, Mapping):
            raise ConfigError(f"{where}: [{kind}.{name}] must be a table, got {table!r}")
    return tables


def _description(table: Mapping[str, Any], where: str) -> str:
    text = table.get("description")
    if not isinstance(text, str) or not text.strip() or "\n" in text:
        raise ConfigError(f"{where} description must be one line of text, got {text!r}")
    return text


_GIVEN_KEYS = ("description", "lengths", "masses")
_SHARED_KEYS = ("description", "links", "total_length", "total_mass", "taper")


def _shares(table: Mapping[str, Any], where: str) -> dict[str, Any]:
    """The ``lengths`` and ``masses`` of a total length and mass shared out by ``taper``."""
    links = table.get("links")
    if isinstance(links, bool) or not isinstance(links, int):
        raise ConfigError(f"{where} links must be an integer, got {links!r}")
    check_links(links, f"{where} links")
    taper = positive(table.get("taper", 1.0), f"{where} taper")
    try:
        weights = [taper**i for i in range(links)]
    except OverflowError:
        raise ConfigError(f"{where} taper {taper:g} overflows over {links} links") from None
    total = sum(weights)
    out: dict[str, Any] = {}
    for key, total_key in (("lengths", "total_length"), ("masses", "total_mass")):
        if total_key not in table:
            raise ConfigError(f"{where} {total_key} is missing")
        value = positive(table[total_key], f"{where} {total_key}")
        out[key] = [value * w / total for w in weights]
    return out


def _arm(name: str, table: Mapping[str, Any], where: str) -> ArmPreset:
    here = f"{where}: [arm.{name}]"
    given = "lengths" in table or "masses" in table
    check_keys(table, _GIVEN_KEYS if given else _SHARED_KEYS, here)
    description = _description(table, here)
    if given:
        missing = [k for k in ("lengths", "masses") if k not in table]
        if missing:
            raise ConfigError(f"{here} {missing[0]} is missing (give lengths and masses)")
        values = {"lengths": table["lengths"], "masses": table["masses"]}
    else:
        values = _shares(table, here)
    arm = arm_from_mapping(values, where=here)
    return ArmPreset(name, arm.lengths, arm.masses, description)


def _condition(name: str, table: Mapping[str, Any], where: str) -> ConditionPreset:
    here = f"{where}: [condition.{name}]"
    check_keys(table, ("description", *CONDITION_KEYS), here)
    description = _description(table, here)
    keys = {k: v for k, v in table.items() if k != "description"}
    return ConditionPreset(name, conditions_from_mapping(keys, where=here), description)


def load_arms(path: str | Path | None = None) -> dict[str, ArmPreset]:
    """The arms of an arms file (default: the shipped ``arms.toml``), by name, in file order.

    Raises:
        ConfigError: an unreadable file, an unknown key or a bad value, naming
            the file, the arm and the key.
    """
    path = Path(path) if path is not None else bench_data_dir() / ARMS_FILE
    where = f"bench arms file {path}"
    data = load_toml_file(path, what="bench arms file")
    return {
        name: _arm(name, table, where) for name, table in preset_table(data, "arm", where).items()
    }


def load_conditions(path: str | Path | None = None) -> dict[str, ConditionPreset]:
    """The conditions of a conditions file (default: the shipped ``conditions.toml``), by name.

    The file must define `NOMINAL`, with no condition key set.

    Raises:
        ConfigError: an unreadable file, an unknown key or a bad value, naming
            the file, the condition and the key; a missing or non-nominal `NOMINAL`.
    """
    path = Path(path) if path is not None else bench_data_dir() / CONDITIONS_FILE
    where = f"bench conditions file {path}"
    data = load_toml_file(path, what="bench conditions file")
    tables = preset_table(data, "condition", where)
    out = {name: _condition(name, table, where) for name, table in tables.items()}
    nominal = out.get(NOMINAL)
    if nominal is None or nominal.conditions != Conditions():
        raise ConfigError(f"{where}: [condition.{NOMINAL}] must be there and set no condition key")
    return out
