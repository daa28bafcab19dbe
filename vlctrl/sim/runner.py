"""A `Scenario` made ready to step (model, reference, controller), and its closed loop.

`prepare` builds what a run steps and `run_prepared` steps it, recording what
it did; scoring and writing the recording are the run pipeline's
(`vlctrl.pipeline`, where `run_scenario` goes from a scenario to its metrics).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from vlctrl.arm.kinematics import tip_position
from vlctrl.arm.model import compile_mjcf, render_mjcf
from vlctrl.control.base import Controller, ControllerContext
from vlctrl.control.registry import make_controller
from vlctrl.errors import ConfigError
from vlctrl.recording import Recorder, Recording
from vlctrl.references.trajectories import (
    Trajectory,
    check_reachable,
    make_trajectory,
    speed_parameters,
)
from vlctrl.scenario.specs import Scenario
from vlctrl.sim.loop import run_closed_loop

__all__ = [
    "Plant",
    "Prepared",
    "controller_context",
    "prepare",
    "prepare_plant",
    "reference_parameters",
    "run_prepared",
]


@dataclass(frozen=True)
class Prepared:
    """A scenario turned into the objects a run needs, checked and ready to step.

    Attributes:
        scenario: What runs.
        mjcf: The plant's MJCF (the arm with the scenario's payload, friction,
            torque limits), as written to model.xml.
        model: The plant, compiled.
        reference: The tip reference (at the scenario's speed).
        controller: The controller, built on the nominal model.
        nominal_model: The arm the controller knows: the plant without the
            conditions (the same object as ``model`` when none changes it).
    """

    scenario: Scenario
    mjcf: str
    model: mujoco.MjModel
    reference: Trajectory
    controller: Controller
    nominal_model: mujoco.MjModel | None = None


@dataclass(frozen=True)
class Plant:
    """What a scenario runs on, before any controller: the plant, the nominal arm, the reference.

    Attributes:
        mjcf: The plant's MJCF (with the scenario's payload, friction, torque limits).
        model: The plant, compiled.
        nominal_model: The arm a controller knows (the plant without the conditions).
        reference: The tip reference (at the scenario's speed), checked against the reach.
    """

    mjcf: str
    model: mujoco.MjModel
    nominal_model: mujoco.MjModel
    reference: Trajectory


def prepare_plant(scenario: Scenario, *, pi_states: int | None = None) -> Plant:
    """Build the plant and nominal models and the reference (checked against the reach).

    Args:
        scenario: What runs.
        pi_states: Continuous controller states the model carries as
            activations (default: 2 for ``pi = "continuous"``, else 0).
    """
    if pi_states is None:
        pi_states = 2 if scenario.controller.pi == "continuous" else 0
    mjcf = render_mjcf(
        scenario.arm,
        scenario.sim,
        name=scenario.name,
        pi_states=pi_states,
        conditions=scenario.conditions,
    )
    model = compile_mjcf(mjcf)
    nominal_mjcf = render_mjcf(scenario.arm, scenario.sim, name=scenario.name, pi_states=pi_states)
    nominal = model if nominal_mjcf == mjcf else compile_mjcf(nominal_mjcf)
    start = tip_position(scenario.arm.lengths, np.asarray(scenario.arm.initial_angles))
    reference = make_trajectory(scenario.trajectory.name, reference_parameters(scenario), start)
    check_reachable(reference, scenario.arm.lengths, scenario.sim.duration, scenario.sim.dt)
    return Plant(mjcf, model, nominal, reference)


def controller_context(scenario: Scenario, plant: Plant) -> ControllerContext:
    """What the scenario's controller factory is given: its spec, the arm, the reference, dt."""
    return ControllerContext(
        spec=scenario.controller,
        arm=scenario.arm,
        reference=plant.reference,
        dt=scenario.sim.dt,
        model=plant.nominal_model,
    )


def prepare(
    scenario: Scenario,
    *,
    controller: Controller | Callable[[ControllerContext], Controller] | None = None,
) -> Prepared:
    """Build the model, the reference (checked against the reach) and the controller.

    Args:
        scenario: What runs.
        controller: The controller to run instead of the scenario's: an
            instance (used as it is, reset by the run), or a factory called with
            the `ControllerContext`. None makes the scenario's from the registry.
    """
    pi_states = 2 if scenario.controller.pi == "continuous" else 0
    plant = prepare_plant(scenario, pi_states=pi_states)
    context = controller_context(scenario, plant)
    if controller is None:
        built = make_controller(context)
    elif isinstance(controller, Controller):
        built = controller
    else:
        built = controller(context)
        if not isinstance(built, Controller):
            raise ConfigError(
                f"the controller factory returned {type(built).__name__}, not a vlctrl.Controller"
            )
    if built.continuous_states != pi_states:
        raise ConfigError(
            f"controller {scenario.controller.name} cannot run pi = "
            f"{scenario.controller.pi!r} (it has {built.continuous_states} continuous states)"
        )
    return Prepared(scenario, plant.mjcf, plant.model, plant.reference, built, plant.nominal_model)


def reference_parameters(scenario: Scenario) -> dict[str, Any]:
    """The trajectory's parameters with the scenario's speed (`Conditions.speed_rad_s`) applied."""
    params = dict(scenario.trajectory.params)
    speed = scenario.conditions.speed_rad_s
    if speed is not None:
        params.update(speed_parameters(scenario.trajectory.name, speed))
    return params


def run_prepared(
    prepared: Prepared,
    *,
    recorders: Sequence[Recorder] = (),
    compiled: bool = True,
    steps: int | None = None,
) -> Recording:
    """The closed loop of a prepared scenario: its plant, controller, reference and conditions.

    Args:
        prepared: From `prepare`.
        recorders: Watchers of the run.
        compiled: Use the compiled loop where the controller offers it.
        steps: Control steps to run (default: the scenario's duration).
    """
    scenario = prepared.scenario
    return run_closed_loop(
        prepared.model,
        prepared.controller,
        scenario.sim.steps if steps is None else steps,
        reference=prepared.reference,
        recorders=recorders,
        substeps=scenario.sim.substeps,
        compiled=compiled,
        conditions=scenario.conditions,
    )
