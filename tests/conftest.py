"""Test-wide settings: figures render headless; hypothesis suites sized for CI; slow tests."""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, settings

os.environ.setdefault("MPLBACKEND", "Agg")

# The property suites (tests/test_properties_*.py) run in CI on 2 shared cores: a fixed,
# modest number of examples each, no per-example deadline (a shared machine's timing is
# not the property under test), and the same examples on every run unless asked otherwise.
# VLCTRL_HYPOTHESIS=thorough runs ten times as many, with fresh random examples.
settings.register_profile(
    "ci",
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    print_blob=True,
)
settings.register_profile(
    "thorough",
    max_examples=600,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    print_blob=True,
)
settings.load_profile(os.environ.get("VLCTRL_HYPOTHESIS", "ci"))


# Tests that repeat a slow study in full (a re-tune, a long cross-validation) carry
# @pytest.mark.slow and run only with VLCTRL_SLOW=1; each has a cheaper twin in the quick
# suite that catches the same kind of break (DEVELOPERS.md, "Checks").
SLOW = os.environ.get("VLCTRL_SLOW") == "1"


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "slow: repeats a slow study in full; runs only with VLCTRL_SLOW=1"
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if SLOW:
        return
    skip = pytest.mark.skip(reason="repeats a slow study: set VLCTRL_SLOW=1")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
