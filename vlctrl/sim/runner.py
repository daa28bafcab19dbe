"""One run from a `Scenario`: model, reference, controller, closed loop, metrics.

This is the data flow of vlctrl in one function, `run_scenario`; the CLI, the
benchmark and the reproduction all go through it (or through `prepare` and
`run_closed_loop` when they need the pieces).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from vlctrl.arm.kinematics import tip_position
from vlctrl.arm.model import compile_mjcf, render_mjcf
from vlctrl.control.base import Controller, ControllerContext
from vlctrl.control.registry import make_controller
from vlctrl.errors import ConfigError
from vlctrl.references.trajectories import Trajectory, check_reachable, make_trajectory
from vlctrl.results.metrics import Metrics, compute_metrics
from vlctrl.scenario.specs import Scenario
from vlctrl.sim.loop import run_closed_loop
from vlctrl.sim.recording import Recorder, Recording

__all__ = ["Prepared", "RunResult", "prepare", "run_scenario"]


@dataclass(frozen=True)
class Prepared:
    """A scenario turned into the objects a run needs, checked and ready to step."""

    scenario: Scenario
    mjcf: str
    model: mujoco.MjModel
    reference: Trajectory
    controller: Controller


@dataclass(frozen=True)
class RunResult:
    """A finished run: what ran, what it recorded, how it scored."""

    prepared: Prepared
    recording: Recording
    metrics: Metrics


def prepare(scenario: Scenario) -> Prepared:
    """Build the model, the reference (checked against the reach) and the controller."""
    pi_states = 2 if scenario.controller.pi == "continuous" else 0
    mjcf = render_mjcf(scenario.arm, scenario.sim, name=scenario.name, pi_states=pi_states)
    model = compile_mjcf(mjcf)
    start = tip_position(scenario.arm.lengths, np.asarray(scenario.arm.initial_angles))
    reference = make_trajectory(scenario.trajectory.name, scenario.trajectory.params, start)
    check_reachable(reference, scenario.arm.lengths, scenario.sim.duration, scenario.sim.dt)
    context = ControllerContext(
        spec=scenario.controller,
        arm=scenario.arm,
        reference=reference,
        dt=scenario.sim.dt,
        model=model,
    )
    controller = make_controller(context)
    if controller.continuous_states != pi_states:
        raise ConfigError(
            f"controller {scenario.controller.name} cannot run pi = "
            f"{scenario.controller.pi!r} (it has {controller.continuous_states} continuous states)"
        )
    return Prepared(scenario, mjcf, model, reference, controller)


def run_scenario(scenario: Scenario, *, recorders: Sequence[Recorder] = ()) -> RunResult:
    """Prepare and run ``scenario``, returning its recording and metrics."""
    prepared = prepare(scenario)
    recording = run_closed_loop(
        prepared.model,
        prepared.controller,
        scenario.sim.steps,
        reference=prepared.reference,
        recorders=recorders,
        substeps=scenario.sim.substeps,
    )
    metrics = compute_metrics(
        recording, scenario.arm.lengths, prepared.reference, scenario.sim.resolved_window()
    )
    return RunResult(prepared, recording, metrics)
