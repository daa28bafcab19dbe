"""The command line end to end: outputs, rerunnable scenarios, and one-line errors for bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import mujoco
import pytest

from vlctrl.cli import main

SHORT = ["--duration", "0.5", "--window", "0.2", "--no-figures"]


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_run_writes_metrics_scenario_and_model(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = run_cli(capsys, "run", *SHORT, "--out", str(tmp_path / "r"))
    assert code == 0, err
    assert "virtual-link on circle" in out and "tip error over [0.2, 0.5] s" in out
    metrics = json.loads((tmp_path / "r" / "metrics.json").read_text())
    for key in (
        "controller",
        "trajectory",
        "links",
        "gains",
        "dt_s",
        "duration_s",
        "window_s",
        "max_abs_error_mm",
        "rms_error_mm",
        "peak_torque_nm",
        "diverged",
        "wall_time_s",
    ):
        assert key in metrics
    assert metrics["gains"] == {"kp": 0.5, "ki": 0.01, "name": "paper"}
    assert metrics["window_s"] == [0.2, 0.5]
    assert set(metrics["max_abs_error_mm"]) == {"x", "y"}
    assert len(metrics["peak_torque_nm"]) == 3
    assert metrics["diverged"] is False
    mujoco.MjModel.from_xml_path(str(tmp_path / "r" / "model.xml"))


def test_resolved_scenario_reruns_the_same_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    first = tmp_path / "a"
    assert (
        run_cli(
            capsys,
            "run",
            *SHORT,
            "--trajectory",
            "knot",
            "--links",
            "4",
            "--lengths",
            "0.05,0.04,0.03,0.02",
            "--kp",
            "30",
            "--ki",
            "3000",
            "--out",
            str(first),
        )[0]
        == 0
    )
    second = tmp_path / "b"
    assert run_cli(capsys, "run", str(first / "scenario.toml"), "--out", str(second))[0] == 0
    a, b = (json.loads((d / "metrics.json").read_text()) for d in (first, second))
    for key in ("max_abs_error_mm", "rms_error_mm", "peak_torque_nm", "lengths_m", "gains"):
        assert a[key] == b[key]


def test_flags_override_the_scenario_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = Path(__file__).parent.parent / "scenarios" / "case3_knot.toml"
    code, _, err = run_cli(
        capsys, "run", str(scenario), *SHORT, "--gains", "tuned", "--out", str(tmp_path / "k")
    )
    assert code == 0, err
    metrics = json.loads((tmp_path / "k" / "metrics.json").read_text())
    assert metrics["trajectory"] == "knot" and metrics["gains"]["name"] == "tuned"
    assert metrics["scenario"] == "case3-knot"


def test_an_earlier_run_is_not_overwritten_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r"
    assert run_cli(capsys, "run", *SHORT, "--out", str(out))[0] == 0
    before = (out / "metrics.json").read_text()
    code, _, err = run_cli(capsys, "run", *SHORT, "--kp", "2", "--out", str(out))
    assert code == 2
    assert "already holds files" in err and "--force" in err
    assert (out / "metrics.json").read_text() == before
    (out / "notes.txt").write_text("mine")
    assert run_cli(capsys, "run", *SHORT, "--kp", "2", "--out", str(out), "--force")[0] == 0
    assert json.loads((out / "metrics.json").read_text())["gains"]["kp"] == 2.0
    assert (out / "notes.txt").read_text() == "mine"


def test_a_diverging_run_stops_says_so_and_writes_metrics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run_cli(
        capsys, "run", *SHORT, "--kp", "1e6", "--ki", "0", "--out", str(tmp_path / "d")
    )
    assert code == 3
    assert "diverged" in err
    metrics = json.loads((tmp_path / "d" / "metrics.json").read_text())
    assert metrics["diverged"] is True and metrics["status"] == "diverged"
    assert metrics["reason"]


BAD_INPUTS = [
    (["--controller", "pid"], "unknown controller 'pid' (valid: virtual-link"),
    (["--trajectory", "square"], "unknown trajectory 'square' (valid: circle, eight, knot, csv"),
    (["--links", "1"], "links must be at least 2"),
    (["--lengths", "0.04,-0.01,0.04"], "lengths[1] must be positive"),
    (["--lengths", "nan"], "lengths must be positive and finite"),
    (["--masses", "0"], "masses must be positive"),
    (["--dt", "0"], "dt must be positive"),
    (["--dt", "nan"], "dt must be positive and finite"),
    (["--duration", "-1"], "duration must be positive"),
    (["--lengths", "abc"], "--lengths: 'abc' is not a number"),
    (["--links", "4", "--lengths", "0.04,0.04"], "lengths has 2 values but the arm has 4 links"),
    (["--param", "amplitude=0.05"], "leaves the arm's reach at t = "),
    (["--gains", "fancy"], "unknown gain set 'fancy'"),
    (["--window", "9"], "window start 9.0 s is not before its end"),
    (["--reduction", "virtual-virtual", "--links", "2"], "needs at least 3 links"),
    (["--trajectory", "missing.csv"], "trajectory file missing.csv does not exist"),
]


@pytest.mark.parametrize(("flags", "message"), BAD_INPUTS)
def test_bad_input_is_one_line_and_exit_2(
    flags: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _out, err = run_cli(capsys, "run", *SHORT, *flags, "--out", str(tmp_path / "x"))
    assert code == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("[arm\nlinks = 3\n", "is not valid TOML: "),
        ("[arm]\nlinkz = 3\n", "[arm]: unknown key 'linkz'"),
        ("[sim]\ndt = 'fast'\n", "[sim] dt must be a number, got 'fast'"),
        ("name = 3\n", "name must be a non-empty string"),
    ],
)
def test_malformed_scenario_file_says_where(
    content: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(content)
    code, _, err = run_cli(capsys, "run", str(path), "--out", str(tmp_path / "x"))
    assert code == 2
    assert message in err and "bad.toml" in err
    assert len(err.strip().splitlines()) == 1


def test_missing_scenario_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(capsys, "run", str(tmp_path / "nope.toml"))
    assert code == 2 and "does not exist" in err


def test_argparse_errors_are_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["run", "--links", "three"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "invalid int value" in err


def test_model_prints_compilable_mjcf(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_cli(
        capsys, "model", "--links", "5", "--lengths", "0.03", "--plane", "vertical"
    )
    assert code == 0
    model = mujoco.MjModel.from_xml_string(out)
    assert model.nq == 5
    assert list(model.opt.gravity) == [0.0, -9.81, 0.0]


def test_list_names_the_registries(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_cli(capsys, "list")
    assert code == 0
    for name in ("virtual-link", "circle", "eight", "knot", "csv", "paper", "tuned"):
        assert name in out


def test_console_script_bad_input_has_no_traceback(tmp_path: Path) -> None:
    script = Path(sys.executable).parent / "vlctrl"
    command = [str(script)] if script.exists() else [sys.executable, "-m", "vlctrl"]
    result = subprocess.run(
        [*command, "run", "--links", "1", "--out", str(tmp_path / "x")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert result.stderr.strip() == (
        "vlctrl run: error: command line: [arm] links must be at least 2, got 1"
    )


def test_main_runs_twice_in_one_process_whatever_was_imported(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # Importing the `list` command binds vlctrl.cli.list, which must not shadow a builtin there.
    import vlctrl.cli.list  # noqa: F401

    assert main(["list"]) == 0 and main(["list"]) == 0
    assert "controllers:" in capsys.readouterr().out


def test_the_scenario_flags_are_the_settings_the_api_takes() -> None:
    """One list of settings: each flag of `vlctrl run`'s scenario is a keyword of the API."""
    import argparse

    from vlctrl.cli.scenario_args import add_scenario_arguments
    from vlctrl.scenario.loading import SETTINGS

    parser = argparse.ArgumentParser()
    add_scenario_arguments(parser)
    flags = {action.dest: action for action in parser._actions if action.option_strings}
    flags["params"] = flags.pop("param")
    flags.pop("help")
    assert set(flags) == set(SETTINGS)
    for key, setting in SETTINGS.items():
        assert flags[key].option_strings[-1] == f"--{setting.flag}", key
        assert tuple(flags[key].choices or ()) == setting.choices, key
