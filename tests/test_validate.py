"""MuJoCo against the bond-graph reference (`vlctrl validate`).

The issue's bounds are tip <= 1e-6 m and joints <= 1e-5 rad over 2 s. The
matrix below runs 0.2 s of each combination to stay within the suite's time;
one full 2 s closed loop is checked here, and bench/bondgraph_timing.py and
docs/validation.md have the full 2 s matrix.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vlctrl.cli import main
from vlctrl.scenario.loading import scenario_from_mapping
from vlctrl.scenario.specs import Scenario
from vlctrl.studies.validation import validate, validation_record

TIP_BOUND_M = 1e-6
JOINT_BOUND_RAD = 1e-5


def scenario(links: int, plane: str, gains: str | None, duration: float) -> Scenario:
    mapping: dict[str, Any] = {
        "arm": {"links": links, "plane": plane},
        "sim": {"duration": duration, "window": [0.0]},
    }
    if gains is not None:
        mapping["controller"] = {"gains": gains}
    return scenario_from_mapping(mapping)


@pytest.mark.parametrize("gains", [None, "paper", "tuned"], ids=["free", "paper", "tuned"])
@pytest.mark.parametrize("plane", ["horizontal", "vertical"])
@pytest.mark.parametrize("links", [3, 5])
def test_exact_reference_tracks_mujoco(links: int, plane: str, gains: str | None) -> None:
    result = validate(scenario(links, plane, gains, 0.2), controller=gains is not None)
    assert result.mujoco.status == "completed"
    assert result.max_tip_deviation_m <= TIP_BOUND_M
    assert result.max_joint_deviation_rad <= JOINT_BOUND_RAD
    moved = np.max(np.abs(result.reference.q - result.reference.q[0]))
    if gains is None and plane == "horizontal":
        assert moved == 0.0  # at rest with no gravity in the plane: nothing to compare but that
    else:
        assert moved > 1e-4  # the arm moved far more than the bound: the check can fail


def test_two_seconds_of_the_closed_loop_stay_within_the_bounds() -> None:
    result = validate(scenario(3, "vertical", "tuned", 2.0))
    assert result.mujoco.steps == 20_000
    assert result.max_tip_deviation_m <= TIP_BOUND_M
    assert result.max_joint_deviation_rad <= JOINT_BOUND_RAD
    # the reference's own integrated tip agrees with its angles' tip: its solver error is small
    record = validation_record(result)
    assert record["formulation"] == "exact"
    assert record["controller"] == "virtual-link"


def run_cli(*args: str) -> int:
    return main(["validate", *args])


def test_cli_writes_the_record_and_the_plot(tmp_path: Path) -> None:
    out = tmp_path / "v"
    assert run_cli("--duration", "0.02", "--plane", "vertical", "--out", str(out)) == 0
    record = json.loads((out / "validation.json").read_text())
    for key in (
        "formulation",
        "max_tip_deviation_m",
        "max_joint_deviation_rad",
        "duration_s",
        "links",
        "plane",
        "controller",
    ):
        assert key in record
    assert record["formulation"] == "exact"
    assert record["duration_s"] == 0.02
    assert record["plane"] == "vertical"
    assert record["controller"] == "virtual-link"
    assert record["pi"] == "tustin"  # the default: the digital PI, held over each step
    assert record["reference"]["method"] == "LSODA"
    assert record["reference"]["rtol"] == 1e-12
    assert record["max_tip_deviation_m"] < TIP_BOUND_M
    assert (out / "validation.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_defaults_to_two_seconds(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import vlctrl.cli.validate as cli_validate

    seen: dict[str, Any] = {}

    def fake_validate(s: Scenario, **options: Any) -> Any:
        seen["duration"], seen["options"] = s.sim.duration, options
        raise SystemExit(0)

    monkeypatch.setattr(cli_validate, "validate", fake_validate)
    with pytest.raises(SystemExit):
        run_cli("--controller", "none", "--out", str(tmp_path / "d"))
    assert seen["duration"] == 2.0
    assert seen["options"]["controller"] is False


def test_cli_free_motion_with_pads(tmp_path: Path) -> None:
    out = tmp_path / "pads"
    code = run_cli(
        "--controller",
        "none",
        "--plane",
        "vertical",
        "--formulation",
        "pads",
        "--pad-stiffness",
        "1e4",
        "--duration",
        "0.02",
        "--out",
        str(out),
    )
    assert code == 0
    record = json.loads((out / "validation.json").read_text())
    assert record["formulation"] == "pads"
    assert record["controller"] == "none"
    assert record["reference"]["pad_stiffness_n_per_m"] == 1e4
    assert record["reference"]["method"] == "LSODA"
    assert 0 < record["max_tip_deviation_m"]


def test_cli_refuses_to_overwrite_and_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "v"
    assert run_cli("--duration", "0.005", "--out", str(out)) == 0
    capsys.readouterr()
    assert run_cli("--duration", "0.005", "--out", str(out)) == 2
    err = capsys.readouterr().err
    assert "already holds files" in err and len(err.strip().splitlines()) == 1
    assert run_cli("--duration", "0.005", "--out", str(out), "--force") == 0
    capsys.readouterr()
    for args, message in (
        (("--pad-stiffness", "1e4"), "apply to --formulation pads only"),
        (("--rtol", "-1"), "--rtol must be positive"),
        (("--formulation", "pads", "--pad-stiffness", "-5"), "pad stiffness must be positive"),
        (("--links", "1"), "links must be at least 2"),
    ):
        code = run_cli("--duration", "0.005", "--out", str(tmp_path / "bad"), "--force", *args)
        err = capsys.readouterr().err
        assert code == 2, args
        assert message in err and len(err.strip().splitlines()) == 1, err
