"""Scenarios checked against vlctrl's registries: the loader of `vlctrl.scenario`, bound.

`vlctrl.scenario.loading` checks a scenario's controller and trajectory names
against the registries it is given, so that the scenario package imports
neither the controllers nor the trajectories (which import its specs). This
module gives it vlctrl's own: the controllers of `vlctrl.control.registry`
(built-ins, plug-ins, run-time registrations, ``MODULE:NAME``) and the
trajectories of `vlctrl.references.trajectories`. The CLI, the API, the
studies and the tests load scenarios through it.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from vlctrl.control.registry import check_controller, controller_names
from vlctrl.references.trajectories import SPEED_PARAMETERS, trajectory_names
from vlctrl.scenario import loading
from vlctrl.scenario.loading import Registries
from vlctrl.scenario.specs import Scenario

__all__ = ["REGISTRIES", "scenario_from_mapping", "scenario_from_settings"]

REGISTRIES = Registries(
    check_controller=check_controller,
    controller_names=controller_names,
    trajectory_names=trajectory_names,
    speed_parameters=SPEED_PARAMETERS,
)


def scenario_from_mapping(
    data: Mapping[str, Any], *, source: str = "scenario", imports_allowed: bool = False
) -> Scenario:
    """Build and validate a `Scenario` from a nested mapping (`loading.build_scenario`).

    Args:
        data: Sections ``arm``, ``trajectory``, ``controller``, ``sim``,
            ``conditions`` (each optional) and ``name``, as a scenario file has them.
        source: Where the mapping came from, used in error messages.
        imports_allowed: Whether the controller may be a ``MODULE:NAME`` to import
            (`vlctrl.control.plugins`: only where the user asked for it).

    Raises:
        ConfigError: naming where the offending key is, and its value.
    """
    return loading.build_scenario(data, REGISTRIES, source=source, imports_allowed=imports_allowed)


def scenario_from_settings(
    settings: Mapping[str, Any],
    *,
    file: str | Path | None = None,
    base: Mapping[str, Any] | None = None,
    source: str | None = None,
    allow_imports: bool = False,
) -> Scenario:
    """The scenario a file (or a base mapping) and settings describe together.

    See `vlctrl.scenario.loading.scenario_from_settings`: settings by the
    flags' names, as the flags' parser gives them or `check_settings` makes them.
    """
    return loading.scenario_from_settings(
        settings, REGISTRIES, file=file, base=base, source=source, allow_imports=allow_imports
    )
