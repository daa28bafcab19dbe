"""Test-wide settings: figures render headless; hypothesis suites sized for CI."""

from __future__ import annotations

import os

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
