"""`vlctrl inspect`: the report, metrics recomputed from /tip against metrics.json, bad files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import short_scenario

from vlctrl.cli import main
from vlctrl.errors import LogReadError
from vlctrl.results.log_reader import read_log, tip_metrics
from vlctrl.results.mcap import McapRecorder
from vlctrl.results.metrics import compute_metrics
from vlctrl.sim.loop import run_closed_loop
from vlctrl.sim.runner import prepare

SHORT = ["--duration", "0.5", "--window", "0.2"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("inspect") / "run"
    assert main(["run", *SHORT, "--log-rate", "500", "--no-figures", "--out", str(out)]) == 0
    return out


def inspect(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(["inspect", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_inspect_prints_channels_counts_span_scenario_and_metrics(
    run_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = inspect(capsys, str(run_dir / "run.mcap"))
    assert code == 0, err
    assert "1001 messages on 5 channels, t = 0.0000 to 0.4980 s" in out
    for topic, schema in (
        ("/tf", "foxglove.FrameTransforms"),
        ("/scene", "foxglove.SceneUpdate"),
        ("/joints", "foxglove.JointStates"),
        ("/tip", "vlctrl.TipState"),
        ("/controller", "vlctrl.ControllerDiagnostics"),
    ):
        line = next(line for line in out.splitlines() if line.strip().startswith(topic + " "))
        assert schema in line
        assert ("1 messages" if topic == "/scene" else "250 messages") in line
    assert "run status: completed; 5000 of 5000 steps" in out
    assert "log rate 500 Hz (every 20 control steps of 0.0001 s)" in out
    assert "attachment: model.xml (application/xml" in out
    assert "virtual-link on circle, 3 links" in out and "[sim] dt = 0.0001" in out
    assert "tip error from /tip over [0.2, 0.5] s (150 samples)" in out


def test_metrics_from_tip_agree_with_metrics_json(run_dir: Path) -> None:
    written = json.loads((run_dir / "metrics.json").read_text())
    metrics = read_log(run_dir / "run.mcap").metrics()
    assert metrics is not None
    assert list(metrics.window_s) == written["window_s"]
    for axis in ("x", "y"):
        full_max = written["max_abs_error_mm"][axis]
        # The log holds every 20th step of the same run: its max can only be lower,
        # and on this smooth error it is within 2.3e-5 (x) and 1.8e-5 (y), its RMS within
        # 9.4e-4 and 1.0e-4 (bench/logging_overhead.py measures the 5 s cases: 4e-4 at the
        # default 200 Hz).
        assert metrics.max_abs_error_mm[axis] <= full_max
        assert metrics.max_abs_error_mm[axis] == pytest.approx(full_max, rel=6e-5)
        assert metrics.rms_error_mm[axis] == pytest.approx(
            written["rms_error_mm"][axis], rel=2.5e-3
        )


def test_a_log_of_every_step_gives_the_run_metrics_exactly(tmp_path: Path) -> None:
    scenario = short_scenario(sim={"duration": 0.1, "window": [0.03]})
    prepared = prepare(scenario)
    path = tmp_path / "run.mcap"
    recorder = McapRecorder(path, prepared, rate_hz=1 / scenario.sim.dt)
    recording = run_closed_loop(
        prepared.model,
        prepared.controller,
        scenario.sim.steps,
        reference=prepared.reference,
        recorders=[recorder],
    )
    window = scenario.sim.resolved_window()
    expected = compute_metrics(recording, scenario.arm.lengths, prepared.reference, window)
    log = read_log(path)
    np.testing.assert_array_equal(log.tip.t, np.round(recording.t * 1e9) * 1e-9)
    metrics = log.metrics()
    assert metrics is not None
    assert metrics.samples_in_window == expected.samples_in_window
    for axis in ("x", "y"):
        assert metrics.max_abs_error_mm[axis] == pytest.approx(
            expected.max_abs_error_mm[axis], rel=1e-12
        )
        assert metrics.rms_error_mm[axis] == pytest.approx(expected.rms_error_mm[axis], rel=1e-12)


def test_an_empty_window_gives_nan_not_an_error(run_dir: Path) -> None:
    log = read_log(run_dir / "run.mcap")
    metrics = tip_metrics(log.tip, (10.0, 11.0), 1e-4)
    assert metrics.samples_in_window == 0 and np.isnan(metrics.rms_error_mm["x"])


def _one_line_error(code: int, out: str, err: str) -> str:
    assert code == 2
    assert err.startswith("vlctrl inspect: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in out + err
    return err


def test_a_missing_file_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = _one_line_error(*inspect(capsys, str(tmp_path / "nope.mcap")))
    assert "does not exist" in err
    err = _one_line_error(*inspect(capsys, str(tmp_path)))
    assert "is a directory" in err


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "is empty"),
        (b"time,x,y\n0,1,2\n", "is not an MCAP file"),
        (b"\x89MCA", "truncated inside its first 8 bytes"),
    ],
)
def test_a_file_that_is_not_mcap_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes, message: str
) -> None:
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    assert message in _one_line_error(*inspect(capsys, str(path)))
    with pytest.raises(LogReadError):
        read_log(path)


def test_a_truncated_file_reports_what_it_could_read(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    full = read_log(run_dir / "run.mcap")
    data = (run_dir / "run.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    code, out, err = inspect(capsys, str(cut))
    err = _one_line_error(code, out, err)
    assert "is truncated" in err and "messages up to t = " in err
    assert "TRUNCATED" in out and "run status: not recorded" in out
    assert "scenario circle-virtual-link" in out and "tip error from /tip" in out
    partial = read_log(cut)
    assert partial.truncated and partial.problem
    assert 0 < partial.messages < full.messages
    # What was read is exactly the start of the full log.
    k = partial.tip.t.size
    assert 0 < k < full.tip.t.size
    np.testing.assert_array_equal(partial.tip.t, full.tip.t[:k])
    np.testing.assert_array_equal(partial.tip.actual, full.tip.actual[:k])
    assert partial.scenario == full.scenario


def test_a_file_cut_in_its_summary_still_has_every_message(
    run_dir: Path, tmp_path: Path, capsys: Any
) -> None:
    full = read_log(run_dir / "run.mcap")
    data = (run_dir / "run.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:-40])  # the footer and magic are gone
    partial = read_log(cut)
    assert partial.truncated
    assert partial.messages == full.messages
    assert partial.metadata["status"]["status"] == "completed"
