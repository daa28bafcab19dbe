"""The Python API: load_scenario is the CLI's flags, run returns the CLI's numbers and arrays."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import REPO, restored_registries

import vlctrl
from vlctrl.arm.kinematics import joint_positions
from vlctrl.cli import main
from vlctrl.cli.scenario_args import add_scenario_arguments, scenario_from_args
from vlctrl.control.base import ControllerContext
from vlctrl.errors import ConfigError
from vlctrl.scenario.loading import scenario_to_mapping

CASE1 = REPO / "scenarios" / "case1_circle.toml"
SHORT: dict[str, Any] = {"duration": 0.3, "window": (0.1, 0.3)}


def _cli_scenario(*argv: str) -> vlctrl.Scenario:
    parser = argparse.ArgumentParser()
    add_scenario_arguments(parser)
    return scenario_from_args(parser.parse_args(list(argv)))


@pytest.mark.parametrize(
    ("overrides", "argv"),
    [
        ({}, []),
        (
            {"duration": 0.5, "window": (0, 0.5), "gains": "tuned"},
            ["--duration", "0.5", "--window", "0", "0.5", "--gains", "tuned"],
        ),
        (
            {
                "links": 4,
                "lengths": [0.05, 0.04, 0.03, 0.02],
                "trajectory": "knot",
                "params": {"amplitude_x": 0.004, "delta": 1.0},
                "plane": "vertical",
                "kp": 30,
                "ki": 3000.0,
                "reduction": "virtual-virtual",
                "split": 2,
                "name": "four",
            },
            [
                "--links=4",
                "--lengths=0.05,0.04,0.03,0.02",
                "--trajectory=knot",
                "--param=amplitude_x=0.004",
                "--param=delta=1",
                "--plane=vertical",
                "--kp=30",
                "--ki=3000",
                "--reduction=virtual-virtual",
                "--split=2",
                "--name=four",
            ],
        ),
        (
            {
                "noise_q": 1e-5,
                "noise_qd": np.float64(1e-4),
                "seed": 7,
                "torque_limit": [0.5, 0.4, 0.3],
                "delay": 2,
                "push": (0.1, -0.2),
                "push_window": [1.0, 1.5],
                "payload": 0.002,
                "friction": 1e-4,
            },
            [
                "--noise-q=1e-5",
                "--noise-qd=1e-4",
                "--seed=7",
                "--torque-limit=0.5,0.4,0.3",
                "--delay=2",
                "--push=0.1,-0.2",
                "--push-window",
                "1",
                "1.5",
                "--payload=0.002",
                "--friction=1e-4",
            ],
        ),
    ],
)
def test_load_scenario_overrides_are_the_cli_flags(
    overrides: dict[str, Any], argv: list[str]
) -> None:
    assert vlctrl.load_scenario(CASE1, **overrides) == _cli_scenario(str(CASE1), *argv)
    assert vlctrl.load_scenario(**overrides) == _cli_scenario(*argv)


def test_load_scenario_takes_a_mapping_and_a_scenario() -> None:
    mapping = {"arm": {"links": 5, "plane": "vertical"}, "trajectory": {"name": "eight"}}
    scenario = vlctrl.load_scenario(mapping, duration=1.0, window=0.5)
    assert (scenario.arm.links, scenario.arm.plane, scenario.trajectory.name) == (
        5,
        "vertical",
        "eight",
    )
    assert scenario.sim.window == (0.5, None) and scenario.name == "eight-virtual-link"
    assert mapping == {"arm": {"links": 5, "plane": "vertical"}, "trajectory": {"name": "eight"}}
    again = vlctrl.load_scenario(scenario, gains="tuned")
    assert again.controller.gains.name == "tuned" and again.arm == scenario.arm
    assert vlctrl.load_scenario(scenario) == scenario
    # a named set stays a name: another controller gets its own tuned set, custom gains stay
    other = vlctrl.load_scenario(again, controller="resolved-rate").controller.gains
    assert other == vlctrl.Gains(300.0, 0.3, "tuned")
    # as with a file's gains = "tuned" and --kp: kp replaced, ki kept from the named set
    custom = vlctrl.load_scenario(again, kp=200.0)
    assert custom.controller.gains == vlctrl.Gains(200.0, 3e5, "custom")


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"durations": 1.0}, "unknown scenario override 'durations' (valid: controller,"),
        ({"plane": "sideways"}, "plane: invalid choice: 'sideways'"),
        ({"duration": "long"}, "duration: invalid float value: 'long'"),
        ({"duration": True}, "duration must be a number or a name, got True"),
        ({"lengths": [0.04, -0.01, 0.04]}, "lengths[1] must be positive"),
        ({"window": (2.0, 1.0)}, "window start 2.0 s is not before its end 1.0 s"),
        ({"controller": "pid"}, "unknown controller 'pid'"),
        ({"params": 0.01}, "params must be a mapping of trajectory parameters"),
        ({"gains": "best"}, "unknown gain set 'best'"),
    ],
)
def test_load_scenario_refuses_bad_input_in_one_line(
    overrides: dict[str, Any], message: str
) -> None:
    with pytest.raises(ConfigError) as error:
        vlctrl.load_scenario(CASE1, **overrides)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_load_scenario_refuses_a_missing_file_and_a_bad_source(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        vlctrl.load_scenario(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="a scenario source is a TOML path"):
        vlctrl.load_scenario(3.5)  # type: ignore[arg-type]


def _without_wall_time(record: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in record.items() if k != "wall_time_s"}


def test_run_returns_the_numbers_of_vlctrl_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    knot = REPO / "scenarios" / "case3_knot.toml"
    flags = ["--duration", "0.3", "--window", "0.1", "--gains", "tuned", "--plane", "vertical"]
    assert main(["run", str(knot), *flags, "--no-figures", "--out", "cli"]) == 0
    capsys.readouterr()
    cli = json.loads((tmp_path / "cli" / "metrics.json").read_text())
    result = vlctrl.run(
        vlctrl.load_scenario(knot, duration=0.3, window=0.1, gains="tuned", plane="vertical")
    )
    assert _without_wall_time(result.metrics) == _without_wall_time(cli)
    assert (
        result.out is None
        and result.files == ()
        and sorted(tmp_path.iterdir()) == [tmp_path / "cli"]
    )
    assert not result.diverged and result.recording.loop == "compiled"


def test_run_with_out_writes_the_run_directory_of_vlctrl_run(tmp_path: Path) -> None:
    scenario = vlctrl.load_scenario(CASE1, **SHORT)
    result = vlctrl.run(scenario, out=tmp_path / "r", figures=False)
    assert result.out == tmp_path / "r"
    assert result.files == ("metrics.json", "scenario.toml", "model.xml", "run.mcap")
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == sorted(result.files)
    assert json.loads((tmp_path / "r" / "metrics.json").read_text()) == result.metrics
    assert vlctrl.load_scenario(tmp_path / "r" / "scenario.toml") == scenario
    with pytest.raises(vlctrl.VlctrlError, match="already holds files"):
        vlctrl.run(scenario, out=tmp_path / "r")
    again = vlctrl.run(scenario, out=tmp_path / "r", force=True, log=False)
    assert "run.mcap" not in again.files and "trajectory.png" in again.files
    assert _without_wall_time(again.metrics) == _without_wall_time(result.metrics)


def test_the_recording_holds_the_arrays_the_metrics_score() -> None:
    scenario = vlctrl.load_scenario(**SHORT, trajectory="eight", links=5)
    result = vlctrl.run(scenario)
    rec = result.recording
    steps = scenario.sim.steps
    assert rec.t.shape == (steps,) and rec.q.shape == rec.qd.shape == rec.tau.shape == (steps, 5)
    np.testing.assert_allclose(rec.t, np.arange(steps) * 1e-4, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rec.tip, joint_positions(scenario.arm.lengths, rec.q)[:, -1])
    np.testing.assert_array_equal(rec.error, rec.reference - rec.tip)
    inside = (rec.t >= 0.1 - 1e-9) & (rec.t <= 0.3 + 1e-9)
    for axis, name in enumerate("xy"):
        error = rec.error[inside, axis] * 1e3
        assert math.isclose(result.metrics["max_abs_error_mm"][name], np.abs(error).max())
        assert math.isclose(result.metrics["rms_error_mm"][name], np.sqrt(np.mean(error**2)))
    np.testing.assert_allclose(result.metrics["peak_torque_nm"], np.abs(rec.tau).max(axis=0))


def test_the_compiled_run_and_the_python_run_agree() -> None:
    scenario = vlctrl.load_scenario(CASE1, **SHORT, gains="tuned", noise_q=1e-6, delay=1)
    compiled = vlctrl.run(scenario)
    python = vlctrl.run(scenario, compiled=False)
    assert (compiled.recording.loop, python.recording.loop) == ("compiled", "python")
    for key in ("max_abs_error_mm", "rms_error_mm"):
        for axis in "xy":
            assert math.isclose(
                compiled.metrics[key][axis], python.metrics[key][axis], rel_tol=1e-12
            )
    np.testing.assert_allclose(compiled.recording.q, python.recording.q, rtol=0, atol=1e-14)


def test_make_controller_gives_the_runs_controller() -> None:
    scenario = vlctrl.load_scenario(CASE1, **SHORT, gains="tuned")
    controller = vlctrl.make_controller(scenario)
    assert isinstance(controller, vlctrl.Controller) and controller.name == "virtual-link"
    run = vlctrl.run(scenario, compiled=False)
    rec = run.recording
    controller.reset(rec.q[0], rec.qd[0])
    for k in range(3):
        np.testing.assert_array_equal(
            controller.torques(float(rec.t[k]), rec.q[k], rec.qd[k]), rec.tau[k]
        )
    assert controller.parameters() == run.metrics["controller_parameters"]


class _Still(vlctrl.Controller):
    """Zero torque: the arm stays where it starts (the plant has no gravity in this plane)."""

    name = "still"

    def __init__(self, context: ControllerContext) -> None:
        self.links = context.arm.links

    def reset(self, q: Any, qd: Any) -> None:
        pass

    def torques(self, t: float, q: Any, qd: Any) -> Any:
        return np.zeros(self.links)


def _still(context: ControllerContext) -> vlctrl.Controller:
    return _Still(context)


def test_run_takes_a_controller_instance_class_factory_or_name() -> None:
    scenario = vlctrl.load_scenario(CASE1, **SHORT)
    context = vlctrl.api.controller_context(scenario)
    results = [
        vlctrl.run(scenario, controller=choice)
        for choice in (_Still(context), _Still, _still, "jacobian-transpose")
    ]
    labels = [r.metrics["controller"] for r in results]
    assert labels == [
        "test_api:_Still",
        "test_api:_Still",
        "test_api:_still",
        "jacobian-transpose",
    ]
    for result in results[:3]:
        assert result.recording.loop == "python"
        np.testing.assert_array_equal(result.recording.tau, 0.0)
        np.testing.assert_allclose(
            result.recording.q - result.recording.q[0], 0.0, rtol=0, atol=1e-15
        )
    assert results[3].metrics["controller_parameters"]["torque_map"] == "J^T"
    # the scenario's gain set follows the controller: tuned is the new controller's
    tuned = vlctrl.run(vlctrl.load_scenario(scenario, gains="tuned"), controller="resolved-rate")
    assert tuned.metrics["gains"] == {"kp": 300.0, "ki": 0.3, "name": "tuned"}


def test_run_refuses_what_is_not_a_controller() -> None:
    scenario = vlctrl.load_scenario(CASE1, **SHORT)
    for choice, message in (
        (lambda context: 42, "returned int, not a vlctrl.Controller"),
        (lambda: None, "must take one argument, the ControllerContext"),
        (argparse.Namespace, "is not a vlctrl.Controller subclass"),
        (vlctrl.Controller, "does not implement reset, torques"),
        ("nomodule:Thing", "cannot import module 'nomodule'"),
        ("math:tau", "a float is neither a vlctrl.Controller subclass nor a function marked"),
    ):
        with pytest.raises(ConfigError) as error:
            vlctrl.run(scenario, controller=choice)  # type: ignore[arg-type]
        assert message in str(error.value) and "\n" not in str(error.value), choice


def test_register_controller_names_a_controller_for_every_front_end() -> None:
    with restored_registries():
        vlctrl.register_controller("still", _Still, "zero torque")
        assert "still" in vlctrl.control.registry.controller_names()
        scenario = vlctrl.load_scenario(CASE1, **SHORT, controller="still")
        result = vlctrl.run(scenario)
        assert result.metrics["controller"] == "still"
        np.testing.assert_array_equal(result.recording.tau, 0.0)
        for name, message in (
            ("still", "already registered"),
            ("virtual-link", "already registered"),
            ("a:b", "without ':'"),
            ("", "non-empty"),
        ):
            with pytest.raises(ConfigError, match=message):
                vlctrl.register_controller(name, _Still, "again")
        with pytest.raises(ConfigError, match="is neither a Controller subclass nor callable"):
            vlctrl.register_controller("number", 3, "not one")  # type: ignore[arg-type]
    assert "still" not in vlctrl.control.registry.controller_names()


def test_import_vlctrl_stays_light_and_exports_the_api() -> None:
    import subprocess
    import sys

    code = (
        "import sys, vlctrl\n"
        "names = ['load_scenario', 'run', 'make_controller', 'Controller', 'register_controller',"
        " 'RunResult', 'GainSpace']\n"
        "assert all(name in dir(vlctrl) for name in names)\n"
        "vlctrl.register_controller, vlctrl.Controller, vlctrl.GainSpace\n"
        "print(sorted({'mujoco', 'numba', 'scipy', 'control', 'matplotlib'} & set(sys.modules)))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"
    assert vlctrl.RunResult is vlctrl.api.RunResult


def test_load_scenario_parses_no_command_line(monkeypatch: pytest.MonkeyPatch) -> None:
    """The keywords are settings, checked and merged as such: no argv is built or parsed."""

    def refused(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the API parsed a command line")

    monkeypatch.setattr(argparse.ArgumentParser, "parse_known_args", refused)
    scenario = vlctrl.load_scenario(
        CASE1, links=4, lengths=0.04, params={"amplitude": 0.004}, push=(0.01, 0.0),
        push_window=(0.2, 0.3), **SHORT,
    )  # fmt: skip
    assert scenario.arm.lengths == (0.04,) * 4 and scenario.trajectory.params["amplitude"] == 0.004
    assert scenario.conditions.tip_force_n == (0.01, 0.0)
    with pytest.raises(ConfigError, match="push_window: expected 2 arguments"):
        vlctrl.load_scenario(push=(0.01, 0.0), push_window=0.2)


@pytest.mark.parametrize(
    ("keywords", "message"),
    [
        ({"duration": 0.01}, "set the window, e.g. window=0.5)"),
        ({"noise_q": "loud"}, "noise_q: invalid float value: 'loud'"),
        ({"push": (0.01, 0.0)}, "push FX,FY and push_window T0 T1 go together"),
        ({"torque_limit": "a,b"}, "torque_limit"),
        ({"integrator": "leapfrog"}, "integrator: invalid choice: 'leapfrog'"),
    ],
)
def test_api_errors_name_the_keyword_not_the_flag(
    keywords: dict[str, Any], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(ConfigError) as refused:
        vlctrl.load_scenario(CASE1, **keywords)
    assert message in str(refused.value) and "--" not in str(refused.value)


def test_the_command_line_still_names_its_flags(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(CASE1), "--duration", "0.01", "--no-figures"]) == 2
    assert "e.g. --window 0.5" in capsys.readouterr().err
    assert main(["run", "--push", "0.01,0", "--no-figures"]) == 2
    assert "--push FX,FY and --push-window T0 T1 go together" in capsys.readouterr().err


def test_switching_the_trajectory_drops_the_other_ones_parameters(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The circle's amplitude means nothing to the knot: dropped, and the records say so."""
    knot = vlctrl.load_scenario(CASE1, trajectory="knot", duration=0.05, window=0.01)
    assert knot.trajectory.name == "knot" and "amplitude" not in knot.trajectory.params
    (note,) = knot.notes
    assert note == (
        "trajectory knot replaced the scenario's circle: its parameters (amplitude, omega) "
        "were dropped"
    )
    assert "notes" not in scenario_to_mapping(knot)  # scenario.toml says what ran
    argv = ["run", str(CASE1), "--trajectory", "knot", "--duration", "0.05", "--window", "0.01"]
    assert main([*argv, "--no-figures", "--out", str(tmp_path / "r")]) == 0
    assert "note: --trajectory knot replaced the scenario's circle" in capsys.readouterr().out
    record = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert record["notes"] == [note.replace("trajectory knot", "--trajectory knot")]
    same = vlctrl.load_scenario(CASE1, trajectory="circle")  # not a switch: nothing dropped
    assert same.notes == () and same.trajectory.params
