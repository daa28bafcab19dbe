"""Property tests of the scenario surface: mappings, TOML files, directly built specs.

Whatever the input, the outcome is a scenario or a one-line `VlctrlError`, never
another exception; whatever is accepted round-trips through scenario.toml (and
through the MCAP log's JSON) to an identical scenario, and prepares into a
runnable model or a one-line error.
"""

from __future__ import annotations

import atexit
import json
import shutil
import tempfile
import tomllib
from pathlib import Path
from typing import Any

import tomli_w
from hypothesis import given
from hypothesis import strategies as st
from strategies import any_float, hostile_text, scenario_mappings, weird

from vlctrl.errors import VlctrlError
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.results.run_dir import scenario_toml
from vlctrl.scenario.loading import load_scenario_file, scenario_to_mapping
from vlctrl.scenario.specs import (
    ArmParams,
    ControllerSpec,
    Gains,
    Scenario,
    SimParams,
    TrajectorySpec,
)
from vlctrl.sim.runner import prepare

FOLDER = Path(tempfile.mkdtemp(prefix="vlctrl-properties-"))
atexit.register(shutil.rmtree, FOLDER, True)


def one_line(error: VlctrlError) -> None:
    message = str(error)
    assert message and "\n" not in message, message


def accepted_or_refused(make: Any) -> Any:
    """``make()``, or None if it raised a one-line VlctrlError (anything else fails the test)."""
    try:
        return make()
    except VlctrlError as exc:
        one_line(exc)
        return None


def check_round_trip(scenario: Scenario) -> None:
    mapping = scenario_to_mapping(scenario)
    again = scenario_from_mapping(tomllib.loads(scenario_toml(scenario)), source="scenario.toml")
    assert scenario_to_mapping(again) == mapping
    assert again == scenario
    logged = scenario_from_mapping(json.loads(json.dumps(mapping)), source="log scenario")
    assert scenario_to_mapping(logged) == mapping


def check_prepares(scenario: Scenario) -> None:
    # Model, reference (reach-checked at every step) and controller; short runs only, to keep
    # the suite small (the reach check is linear in the steps).
    if scenario.sim.steps <= 20_000 and scenario.arm.links <= 10:
        accepted_or_refused(lambda: prepare(scenario))


@given(scenario_mappings())
def test_any_scenario_mapping_is_a_scenario_or_one_line(data: dict[str, Any]) -> None:
    scenario = accepted_or_refused(lambda: scenario_from_mapping(data, source="test"))
    if scenario is not None:
        check_round_trip(scenario)
        check_prepares(scenario)


@given(scenario_mappings())
def test_any_toml_scenario_file_is_a_scenario_or_one_line(data: dict[str, Any]) -> None:
    try:
        text = tomli_w.dumps(data)
    except (TypeError, ValueError):  # not a TOML document (None, a key that is not text)
        return
    path = FOLDER / "scenario.toml"
    path.write_text(text, encoding="utf-8")
    scenario = accepted_or_refused(lambda: scenario_from_mapping(load_scenario_file(path)))
    if scenario is not None:
        check_round_trip(scenario)


@given(st.binary(max_size=200) | st.text(max_size=200).map(lambda t: t.encode("utf-8", "replace")))
def test_any_bytes_as_a_scenario_file_are_a_scenario_or_one_line(payload: bytes) -> None:
    path = FOLDER / "bytes.toml"
    path.write_bytes(payload)
    scenario = accepted_or_refused(lambda: scenario_from_mapping(load_scenario_file(path)))
    if scenario is not None:
        check_round_trip(scenario)


# Directly built specs check themselves (issue 11, 12b: the Python API validates as files do).


@given(
    lengths=weird | st.lists(any_float, max_size=5),
    masses=weird | st.lists(any_float, max_size=5),
    plane=weird,
    gravity=weird,
    initial_angles=weird | st.lists(any_float, max_size=5),
)
def test_a_directly_built_arm_is_valid_or_refused(
    lengths: Any, masses: Any, plane: Any, gravity: Any, initial_angles: Any
) -> None:
    arm = accepted_or_refused(
        lambda: ArmParams(
            lengths=lengths,
            masses=masses,
            plane=plane,
            gravity=gravity,
            initial_angles=initial_angles,
        )
    )
    if arm is not None:
        assert all(isinstance(v, float) for v in (*arm.lengths, *arm.masses))
        assert len(arm.masses) == len(arm.initial_angles) == arm.links >= 2


@given(dt=weird, duration=weird, integrator=weird, window=weird, substeps=weird)
def test_a_directly_built_sim_is_valid_or_refused(
    dt: Any, duration: Any, integrator: Any, window: Any, substeps: Any
) -> None:
    sim = accepted_or_refused(
        lambda: SimParams(
            dt=dt, duration=duration, integrator=integrator, window=window, substeps=substeps
        )
    )
    if sim is not None:
        assert 1 <= sim.steps and sim.resolved_window()[0] < sim.resolved_window()[1]


@given(
    kp=weird,
    ki=weird,
    name=weird,
    controller=weird,
    reduction=weird,
    split=weird,
    options=weird,
    trajectory=weird,
    params=weird,
    scenario_name=hostile_text | weird,
)
def test_directly_built_controller_trajectory_and_scenario_are_valid_or_refused(
    kp: Any,
    ki: Any,
    name: Any,
    controller: Any,
    reduction: Any,
    split: Any,
    options: Any,
    trajectory: Any,
    params: Any,
    scenario_name: Any,
) -> None:
    def build() -> Scenario:
        gains = Gains(kp=kp, ki=ki, name=name)
        spec = ControllerSpec(
            name=controller, gains=gains, reduction=reduction, split=split, options=options
        )
        reference = TrajectorySpec(name=trajectory, params=params)
        return Scenario(controller=spec, trajectory=reference, name=scenario_name)

    accepted_or_refused(build)
