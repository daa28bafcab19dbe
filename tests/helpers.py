"""Small scenario builders shared by the tests."""

from __future__ import annotations

from typing import Any

from vlctrl.scenario.loading import merge_mappings, scenario_from_mapping
from vlctrl.scenario.specs import Scenario


def short_scenario(**overrides: Any) -> Scenario:
    """A 0.5 s run scored over [0.2, 0.5] s, with any section overridden."""
    base: dict[str, Any] = {"sim": {"duration": 0.5, "window": [0.2]}}
    return scenario_from_mapping(merge_mappings(base, overrides))
