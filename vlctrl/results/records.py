"""One run's record, as written to metrics.json (and, one per run, to results.json)."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np

from vlctrl.results.metrics import Metrics
from vlctrl.results.outputs import json_safe
from vlctrl.scenario.specs import Scenario

__all__ = ["describe_scenario", "run_record", "versions"]


def versions() -> dict[str, str]:
    """Versions of vlctrl and of the libraries that decide its numbers."""
    import mujoco

    from vlctrl import __version__

    return {"vlctrl": __version__, "mujoco": mujoco.__version__, "numpy": np.__version__}


def run_record(
    scenario: Scenario,
    metrics: Metrics,
    *,
    controller_parameters: dict[str, Any],
    trajectory_parameters: dict[str, Any],
) -> dict[str, Any]:
    """One run's scenario summary and metrics as plain, JSON-writable values.

    Units are in the key names: ``_s`` seconds, ``_mm`` millimetres, ``_nm``
    newton-metres, ``_m`` metres. A non-finite number (a diverged run's peak
    torque, a parameter that overflowed) is written as null.
    """
    gains = scenario.controller.gains
    record = {
        "scenario": scenario.name,
        "controller": scenario.controller.name,
        "controller_parameters": controller_parameters,
        "reduction": scenario.controller.reduction,
        "split": scenario.controller.resolved_split(scenario.arm.links),
        "trajectory": scenario.trajectory.name,
        "trajectory_parameters": trajectory_parameters,
        "links": scenario.arm.links,
        "lengths_m": list(scenario.arm.lengths),
        "plane": scenario.arm.plane,
        "gains": {"kp": gains.kp, "ki": gains.ki, "name": gains.name},
        "pi": scenario.controller.pi,
        "dt_s": scenario.sim.dt,
        "substeps": scenario.sim.substeps,
        "integrator": scenario.sim.integrator,
        "duration_s": scenario.sim.duration,
        "conditions": json_safe(asdict(scenario.conditions)),
        **metrics.to_json(),
        "versions": versions(),
    }
    if scenario.notes:  # what loading changed of what was given
        record["notes"] = list(scenario.notes)
    return json_safe(record)


def describe_scenario(scenario: Scenario) -> str:
    """One line saying what a scenario runs: controller, trajectory, arm, gains, duration, step."""
    from vlctrl.scenario.gains import describe_gains

    s, gains = scenario, scenario.controller.gains
    pi = "continuous PI, " if s.controller.pi == "continuous" else ""
    return (
        f"{s.controller.name} on {s.trajectory.name}, {s.arm.links} links ({s.arm.plane} plane), "
        f"{pi}gains {gains.name} ({describe_gains(s.controller.name, gains)}), "
        f"{s.sim.duration:g} s at dt={s.sim.dt:g} s ({s.sim.integrator})"
    )
