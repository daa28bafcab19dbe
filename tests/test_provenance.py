"""Nothing changes what runs without the records saying so (issue 11, defects 2, 3, 6, 7).

A scenario name stays a name, flags are never dropped, a run whose numbers overflow
still writes its metrics, and paths mean the same file wherever the run is repeated.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest

from vlctrl.cli import build_parser, main
from vlctrl.cli.scenario_args import scenario_from_args
from vlctrl.errors import ConfigError
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.references.trajectories import Sinusoid, SinusoidTrajectory, check_reachable
from vlctrl.scenario.loading import load_scenario_file
from vlctrl.scenario.specs import Scenario
from vlctrl.sim.runner import prepare

SHORT = ["--duration", "0.3", "--window", "0.1", "--no-figures"]
INJECTION = 'case1"><option viscosity="50" density="5000" wind="0 -20 0"/><!--'


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def from_flags(*argv: str) -> Scenario:
    return scenario_from_args(build_parser().parse_args(["run", *argv]))


def model_name(model: mujoco.MjModel) -> str:
    return bytes(model.names).split(b"\0")[0].decode("utf-8")


# -- 2: the scenario name is a name --------------------------------------------------------


def test_a_scenario_name_cannot_add_options_to_the_model(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "inject.toml"
    path.write_text(f"name = '{INJECTION}'\n")
    code, _, err = run_cli(capsys, "run", str(path), *SHORT, "--out", str(tmp_path / "r"))
    assert code == 0, err
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "r" / "model.xml"))
    assert model.opt.viscosity == 0.0 and model.opt.density == 0.0
    np.testing.assert_array_equal(model.opt.wind, [0.0, 0.0, 0.0])
    assert model_name(model) == INJECTION
    # The run is the nominal one: the same numbers as under a plain name.
    plain = tmp_path / "plain"
    assert run_cli(capsys, "run", *SHORT, "--name", "case1", "--out", str(plain))[0] == 0
    a, b = (json.loads((d / "metrics.json").read_text()) for d in (tmp_path / "r", plain))
    assert a["max_abs_error_mm"] == b["max_abs_error_mm"]
    assert a["scenario"] == INJECTION


@pytest.mark.parametrize("name", ['say "hi"', "a & b", "<x>", "it's", "naïve ünïcode ✓"])
def test_any_printable_name_runs_and_is_the_models_name(name: str) -> None:
    prepared = prepare(
        scenario_from_mapping({"name": name, "sim": {"duration": 0.01, "window": [0]}})
    )
    assert model_name(prepared.model) == name


@pytest.mark.parametrize("name", ["tab\there", "line\nbreak", "bell\a", "\x00", "\ud800"])
def test_a_name_with_control_characters_is_refused(name: str) -> None:
    with pytest.raises(ConfigError, match="must be printable text"):
        scenario_from_mapping({"name": name})


# -- 3: flags are never dropped ------------------------------------------------------------


def test_a_named_gain_set_with_kp_keeps_the_sets_ki() -> None:
    gains = from_flags("--gains", "tuned", "--kp", "100").controller.gains
    assert (gains.kp, gains.ki, gains.name) == (100.0, 300000.0, "custom")
    gains = from_flags("--gains", "tuned", "--ki", "5").controller.gains
    assert (gains.kp, gains.ki, gains.name) == (300.0, 5.0, "custom")
    # Naming the set's own values is that set.
    gains = from_flags("--gains", "tuned", "--kp", "300").controller.gains
    assert (gains.kp, gains.ki, gains.name) == (300.0, 300000.0, "tuned")


def test_a_files_gain_set_with_kp_keeps_that_sets_ki(tmp_path: Path) -> None:
    path = tmp_path / "tuned.toml"
    path.write_text("[controller]\ngains = 'tuned'\n")
    gains = from_flags(str(path), "--kp", "100").controller.gains
    assert (gains.kp, gains.ki) == (100.0, 300000.0)


def test_an_unknown_gain_set_is_refused_even_with_kp(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run_cli(
        capsys, "run", "--gains", "bogus", "--kp", "100", "--out", str(tmp_path / "x")
    )
    assert code == 2 and "unknown gain set 'bogus'" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


# -- 6: runs whose numbers overflow ----------------------------------------------------------


def test_a_run_with_an_overflowing_gain_writes_its_metrics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "rr"
    code, _, err = run_cli(
        capsys, "run", "--controller", "resolved-rate", "--ki", "1e307", *SHORT, "--out", str(out)
    )
    assert code in (0, 3), err
    assert "not JSON compliant" not in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["gains"]["ki"] == 1e307
    if code == 3:
        assert metrics["status"] == "diverged" and metrics["reason"]


def test_a_reference_that_overflows_is_refused_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "e"
    code, _, err = run_cli(
        capsys, "run", "--trajectory", "eight", "--param", "f0=1e308", *SHORT, "--out", str(out)
    )
    assert code == 2, err
    assert "eight: these parameters give a term beyond a float's range" in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_the_reach_check_refuses_a_nan_reference() -> None:
    nan = SinusoidTrajectory("nan", (np.nan, np.nan), (Sinusoid(0.0, 1.0, 0.0),), (), {})
    with pytest.raises(ConfigError, match="not a finite number"):
        check_reachable(nan, [0.044] * 3, 1.0, 1e-3)


# -- 7: paths ---------------------------------------------------------------------------------


def write_path_csv(path: Path) -> Path:
    t = np.linspace(0.0, 1.0, 11)
    x = 0.0193 + 0.002 * np.sin(t)
    y = 0.1097 + 0.002 * (1 - np.cos(t))
    path.write_text("t,x,y\n" + "".join(f"{a},{b},{c}\n" for a, b, c in zip(t, x, y, strict=True)))
    return path


def test_a_csv_runs_scenario_toml_reruns_from_another_directory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    work = tmp_path / "work"
    work.mkdir()
    write_path_csv(work / "path.csv")
    monkeypatch.chdir(work)
    args = ["--duration", "0.5", "--window", "0.1", "--no-figures", "--no-log"]
    assert run_cli(capsys, "run", "--trajectory", "path.csv", *args, "--out", "first")[0] == 0
    stored = tomllib.loads((work / "first" / "scenario.toml").read_text())
    assert stored["trajectory"]["params"]["path"] == str(work / "path.csv")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    code, _, err = run_cli(
        capsys, "run", str(work / "first" / "scenario.toml"), "--out", "again", "--no-log"
    )
    assert code == 0, err
    a, b = (
        json.loads((d / "metrics.json").read_text()) for d in (work / "first", elsewhere / "again")
    )
    assert a["max_abs_error_mm"] == b["max_abs_error_mm"]


def test_a_relative_csv_path_in_a_toml_is_relative_to_the_toml(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tmp_path / "scenarios"
    folder.mkdir()
    write_path_csv(folder / "path.csv")
    toml = folder / "mine.toml"
    toml.write_text("[trajectory]\nname = 'csv'\nparams = { path = 'path.csv' }\n")
    monkeypatch.chdir(tmp_path)  # not the TOML's folder
    data = load_scenario_file(toml)
    assert data["trajectory"]["params"]["path"] == str(folder / "path.csv")
    scenario = scenario_from_mapping({**data, "sim": {"duration": 0.5, "window": [0.1]}})
    prepare(scenario)  # finds the file


@pytest.mark.parametrize("name", ["../../escaped", "/tmp/absolute-escape", "a/b", "..", "."])
def test_a_name_that_is_a_path_cannot_steer_the_output_outside_runs(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    work = tmp_path / "work" / "deep"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    before = sorted(p for p in tmp_path.rglob("*"))
    code, _, err = run_cli(capsys, "run", "--name", name, *SHORT)
    assert code == 2, err
    assert "cannot name a folder in runs/" in err and "--out" in err
    assert len(err.strip().splitlines()) == 1
    assert sorted(p for p in tmp_path.rglob("*")) == before
    assert not Path("/tmp/absolute-escape").exists()
