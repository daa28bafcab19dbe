"""Bad input of every kind: one line on stderr naming what is wrong, exit 2, never a traceback.

Each test reproduces one defect of issue 11 ("Tracebacks on bad input", "Wrong or
unclear messages") and holds the fix.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import write_mcap

from vlctrl.cli import main
from vlctrl.errors import ConfigError
from vlctrl.references.trajectories import make_trajectory

SHORT = ["--duration", "0.3", "--window", "0.1", "--no-figures"]
START = np.array([0.0193, 0.1097])


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def one_line(code: int, err: str, *, exit_code: int = 2) -> str:
    """The stderr of a refused command: exactly one line, no traceback."""
    assert code == exit_code, err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    return err


def cli_command() -> list[str]:
    script = Path(sys.executable).parent / "vlctrl"
    return [str(script)] if script.exists() else [sys.executable, "-m", "vlctrl"]


# -- 9: tracebacks on bad input ----------------------------------------------------------


def test_a_scenario_file_that_is_not_utf8_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes(b"name = 'caf\xe9'\n")
    code, _, err = run_cli(capsys, "run", str(path), "--out", str(tmp_path / "x"))
    err = one_line(code, err)
    assert f"scenario file {path} is not UTF-8 text" in err
    assert not (tmp_path / "x").exists()


def test_a_bench_config_that_is_not_utf8_is_one_line_and_says_bench_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bench.toml"
    path.write_bytes(b"\xff\xfe")
    code, _, err = run_cli(capsys, "bench", "--config", str(path), "--out", str(tmp_path / "b"))
    err = one_line(code, err)
    assert f"bench config {path} is not UTF-8 text" in err
    assert "scenario file" not in err


def _limit_memory() -> None:
    import resource

    # A regression here would read /dev/zero until the machine runs out: cap it at 4 GiB.
    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero here")
def test_a_device_is_not_read_as_a_scenario() -> None:
    result = subprocess.run(
        [*cli_command(), "run", "/dev/zero"],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
        preexec_fn=_limit_memory,
    )
    err = one_line(result.returncode, result.stderr)
    assert "scenario file /dev/zero is not a regular file" in err


def test_a_huge_scenario_file_is_not_read_whole(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "huge.toml"
    with path.open("wb") as stream:
        stream.truncate(64 * 1024 * 1024)  # sparse: costs no disk
    code, _, err = run_cli(capsys, "run", str(path))
    assert "is larger than" in one_line(code, err)


@pytest.mark.parametrize("command", ["run", "model"])
def test_huge_lengths_are_refused_not_overflowed(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    extra = [*SHORT, "--out", str(tmp_path / "x")] if command == "run" else []
    code, _, err = run_cli(capsys, command, "--lengths", "1e308", *extra)
    err = one_line(code, err)
    assert "lengths must be at most" in err


def test_huge_masses_are_refused_not_overflowed(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(capsys, "model", "--masses", "1e308")
    assert "masses must be at most" in one_line(code, err)


@pytest.mark.parametrize("duration", ["1e308", "1e9"])
def test_a_run_too_long_to_record_is_refused_with_its_steps_and_memory(
    duration: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run_cli(capsys, "run", "--duration", duration, "--out", str(tmp_path / "x"))
    err = one_line(code, err)
    assert "control steps" in err and "memory" in err
    assert not (tmp_path / "x").exists()


def test_a_run_larger_than_this_machines_memory_is_refused_before_it_starts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import vlctrl.cli.run as run

    sizes = {"SC_PAGE_SIZE": 4096, "SC_PHYS_PAGES": 1024}  # a 4 MiB machine
    monkeypatch.setattr(run.os, "sysconf", lambda name: sizes[name])
    code, _, err = run_cli(capsys, "run", "--duration", "5", "--out", str(tmp_path / "x"))
    err = one_line(code, err)
    assert "5e+04 control steps" in err and "this machine has 4 MiB" in err
    assert not (tmp_path / "x").exists()


def test_a_run_too_long_to_record_names_the_step_count_and_bytes() -> None:
    from vlctrl.scenario.specs import SimParams

    with pytest.raises(ConfigError) as info:
        SimParams(duration=1e9, dt=1e-4)
    message = str(info.value)
    assert "1e+13 control steps" in message and "TiB" in message


def test_a_csv_trajectory_without_a_file_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run_cli(capsys, "run", "--trajectory", "csv", "--out", str(tmp_path / "x"))
    assert "the csv trajectory needs a file" in one_line(code, err)


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (
            ["--pad-stiffness", "nan"],
            "--pad-stiffness: pad stiffness must be positive and finite, got nan",
        ),
        (
            ["--pad-stiffness", "-1"],
            "--pad-stiffness: pad stiffness must be positive and finite, got -1",
        ),
        (
            ["--pad-damping", "inf"],
            "--pad-damping: pad damping must be non-negative and finite, got inf",
        ),
    ],
)
def test_validate_refuses_bad_pad_settings_before_writing(
    flags: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "v"
    code, _, err = run_cli(
        capsys, "validate", "--formulation", "pads", *flags, "--duration", "0.01", "--out", str(out)
    )
    assert message in one_line(code, err)
    assert not out.exists()


@pytest.mark.parametrize(
    "metadata",
    [
        {"scenario": {"json": "null"}},
        {"scenario": {"json": "1"}},
        {"scenario": {"json": "[" * 100_000 + "]" * 100_000}},
        {"scenario": {"json": '{"arm": {"links": 1e999}}'}},
        {"scenario": {"json": "not json"}},
        {"status": {"status": "completed", "end_time_s": "abc", "steps_completed": "x"}},
        {"log": {"rate_hz": "fast", "stride_steps": "?"}},
    ],
)
def test_inspect_reads_a_valid_mcap_whatever_its_metadata(
    metadata: dict[str, dict[str, str]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_mcap(tmp_path / "odd.mcap", metadata=metadata)
    code, out, err = run_cli(capsys, "inspect", str(path))
    assert code == 0, err
    assert "Traceback" not in out + err
    assert f"{path}: 0 messages on 0 channels" in out


def test_list_into_a_closed_pipe_is_quiet() -> None:
    result = subprocess.run(
        f"{' '.join(cli_command())} list | head -1",
        shell=True,
        capture_output=True,
        text=True,
        check=False,
        executable="/bin/bash",
    )
    assert result.stdout.startswith("scenarios (") and result.stdout.count("\n") == 1
    assert result.stderr == ""


# -- 10: wrong or unclear messages ----------------------------------------------------------


def test_the_default_log_rate_follows_a_slow_control_rate(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "slow"
    code, _, err = run_cli(
        capsys, "run", "--dt", "0.01", "--duration", "1", "--window", "0.1", "--no-figures",
        "--out", str(out),
    )  # fmt: skip
    assert code == 0, err
    from vlctrl.results.log_reader import read_log

    log = read_log(out / "run.mcap")
    assert log.metadata["log"]["stride_steps"] == "1"
    assert log.channels["/tip"].messages == 100
    # Asked for explicitly, a rate above the control rate is still refused.
    code, _, err = run_cli(
        capsys, "run", "--dt", "0.01", "--log-rate", "200", "--out", str(tmp_path / "x")
    )
    assert "log rate 200 Hz is above the control rate" in one_line(code, err)


def test_too_many_links_names_the_nesting_limit(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(capsys, "model", "--links", "600", "--lengths", "0.0002")
    err = one_line(code, err)
    assert "links must be at most 490, got 600" in err and "nests at most 500" in err


def test_a_model_that_does_not_compile_keeps_mujocos_whole_message() -> None:
    from vlctrl.arm.model import compile_mjcf
    from vlctrl.errors import ModelError

    deep = "<mujoco><worldbody>" + "<body>" * 600 + "</body>" * 600 + "</worldbody></mujoco>"
    with pytest.raises(ModelError) as info:
        compile_mjcf(deep)
    message = str(info.value)
    assert "\n" not in message and "Element nesting is too deep" in message


def write_csv(path: Path, text: str, encoding: str = "utf-8") -> Path:
    path.write_text(text, encoding=encoding)
    return path


CSV_ROWS = "".join(f"{t},{0.0193 + 0.001 * t},0.1097\n" for t in (0.0, 0.5, 1.0, 1.5, 2.0))


def test_a_csv_with_a_byte_order_mark_reads(tmp_path: Path) -> None:
    path = write_csv(tmp_path / "bom.csv", "t,x,y\n" + CSV_ROWS, encoding="utf-8-sig")
    assert path.read_bytes().startswith(b"\xef\xbb\xbf")
    trajectory = make_trajectory("csv", {"path": str(path)}, START)
    np.testing.assert_allclose(trajectory.position(1.0), [0.0203, 0.1097])


def test_a_directory_given_as_csv_is_called_a_directory(tmp_path: Path) -> None:
    folder = tmp_path / "folder.csv"
    folder.mkdir()
    with pytest.raises(ConfigError, match="is a directory, not a CSV file"):
        make_trajectory("csv", {"path": str(folder)}, START)


def test_a_headerless_csv_of_four_columns_counts_them(tmp_path: Path) -> None:
    rows = "".join(f"{t},0.02,0.11,0.0\n" for t in (0.0, 0.5, 1.0, 1.5))
    path = write_csv(tmp_path / "four.csv", rows)
    with pytest.raises(ConfigError) as info:
        make_trajectory("csv", {"path": str(path)}, START)
    message = str(info.value)
    assert "4 columns" in message and "no header" in message
    assert "got t,x,y,vx" not in message


def test_a_bench_config_error_calls_it_a_bench_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bench.toml"
    path.write_text("controllers = [\n")
    code, _, err = run_cli(capsys, "bench", "--config", str(path), "--out", str(tmp_path / "b"))
    err = one_line(code, err)
    assert f"bench config {path} is not valid TOML" in err
    assert "scenario file" not in err


def test_model_dt_is_a_timestep_not_a_duration(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_cli(capsys, "model", "--dt", "10")
    assert code == 0, err
    assert 'timestep="10.0"' in out
    code, _, err = run_cli(capsys, "model", "--dt", "0")
    err = one_line(code, err)
    assert "dt must be positive" in err and "duration" not in err


def test_a_bad_validate_input_leaves_nothing_that_blocks_the_retry(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # A bad value only the reference itself can judge (here: a stand-in for one).
    import vlctrl.studies.validation as validation

    def refuse(*args: object, **kwargs: object) -> None:
        raise ConfigError("pad stiffness must be positive, got -1.0")

    monkeypatch.setattr(validation, "simulate_reference", refuse)
    out = tmp_path / "v"
    code, _, err = run_cli(capsys, "validate", "--duration", "0.01", "--out", str(out))
    one_line(code, err)
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("flag", ["--masses", "--lengths"])
def test_a_list_of_negative_numbers_is_a_value_not_a_flag(
    flag: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run_cli(
        capsys, "run", flag, "-0.01,0.01,0.01", *SHORT, "--out", str(tmp_path / "x")
    )
    err = one_line(code, err)
    assert "expected one argument" not in err
    assert f"{flag.lstrip('-')}[0] must be positive" in err


def test_negative_infinity_is_a_value_too(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(capsys, "run", "--kp", "-inf")
    assert "gains.kp must be non-negative and finite" in one_line(code, err)


def test_the_console_script_says_one_line_for_these_too() -> None:
    # The console script end to end, for one of each family above.
    env = {**os.environ, "MPLBACKEND": "Agg"}
    for argv in (
        ["model", "--lengths", "1e308"],
        ["run", "--trajectory", "eight", "--param", "f0=1e308"],  # no numpy warnings either
    ):
        result = subprocess.run(
            [*cli_command(), *argv], capture_output=True, text=True, check=False, env=env
        )
        assert result.returncode == 2, result.stderr
        assert "Traceback" not in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1


def test_inspect_calls_a_damaged_chunk_damaged_not_truncated(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tip = [{"step": k, "reference": {"position": {"x": 0.0, "y": 0.0}},
            "actual": {"position": {"x": 0.0, "y": 0.0}}} for k in range(200)]  # fmt: skip
    path = write_mcap(tmp_path / "good.mcap", metadata={}, tip=tip, compression=False)
    data = bytearray(path.read_bytes())
    at = data.find(b'"step": 100')
    assert at > 0
    data[at : at + 11] = b"\x00" * 11  # damage a message inside the (uncompressed) chunk
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    code, out, err = run_cli(capsys, "inspect", str(damaged))
    err = one_line(code, err)
    assert "damaged" in err and "truncated" not in err
    assert "TRUNCATED" not in out


def test_inspect_reads_another_programs_tip_channel_without_calling_it_truncated(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tip = [{"x": 1.0, "y": 2.0} for _ in range(10)]
    path = write_mcap(tmp_path / "other.mcap", metadata={}, tip=tip)
    code, out, err = run_cli(capsys, "inspect", str(path))
    assert code == 0, err
    assert "truncated" not in (out + err).lower()
    assert "/tip" in out and "not vlctrl's TipState" in out


def test_inspect_metadata_helper_writes_a_readable_file(tmp_path: Path) -> None:
    from vlctrl.results.log_reader import read_log

    path = write_mcap(tmp_path / "m.mcap", metadata={"status": {"status": "completed"}})
    log = read_log(path)
    assert not log.truncated and log.metadata["status"] == {"status": "completed"}
    assert json.dumps(log.metadata)
