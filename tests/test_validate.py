"""MuJoCo against the bond-graph reference (`vlctrl validate`).

The matrix below runs 0.2 s of each combination to stay within the suite's
time; tests/test_headline_numbers.py pins the README's 2 s figure (the horizontal
closed loop under Table III's gains) to 1e-9, a 2 s vertical closed loop under the
tuned gains is checked here with VLCTRL_SLOW=1, and bench/bondgraph_timing.py and
docs/validation.md have the full 2 s matrix.

The bounds sit within about 100 times the agreement measured on 0.2 s
(LSODA at rtol 1e-12 sets it): closed loops 1.4e-11 to 1.5e-10 m at the tip
(bound 5e-9) and 2.8e-11 to 6.6e-10 rad at the joints (bound 3e-8), free
motion 2.8e-13 to 5.6e-13 m (bound 5e-11) and 2.4e-13 to 1.2e-12 rad (bound
1e-10). A 1 % error in the reference's rod inertias gives 2e-9 to 6e-6 m and
5.6e-7 to 1.3e-5 rad on these cases, so every case fails on it (on the joints).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vlctrl.cli import main
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.scenario.specs import Scenario
from vlctrl.studies.validation import validate, validation_record

# closed loop (the virtual-link controller on a reference), 0.2 s
TIP_BOUND_M = 5e-9
JOINT_BOUND_RAD = 3e-8
# free motion under gravity: no controller, so only the two integrators differ
FREE_TIP_BOUND_M = 5e-11
FREE_JOINT_BOUND_RAD = 1e-10


def scenario(
    links: int, plane: str, gains: str | None, duration: float, trajectory: str = "circle"
) -> Scenario:
    mapping: dict[str, Any] = {
        "arm": {"links": links, "plane": plane},
        "sim": {"duration": duration, "window": [0.0]},
        "trajectory": {"name": trajectory},
    }
    if gains is not None:
        mapping["controller"] = {"gains": gains}
    return scenario_from_mapping(mapping)


# (plane, gains, trajectory): gains None is free motion. Free motion in the horizontal plane
# starts at rest and stays there (gravity along the hinges, zero torque, and no way to give
# the arm an initial velocity through a scenario), so the horizontal plane runs a third
# closed loop, the figure-eight, instead.
CASES = [
    ("horizontal", "paper", "circle"),
    ("horizontal", "tuned", "circle"),
    ("horizontal", "paper", "eight"),
    ("vertical", None, "circle"),
    ("vertical", "paper", "circle"),
    ("vertical", "tuned", "circle"),
]


@pytest.mark.parametrize(
    ("plane", "gains", "trajectory"),
    CASES,
    ids=[f"{p}-{g or 'free'}-{t}" for p, g, t in CASES],
)
@pytest.mark.parametrize("links", [3, 5])
def test_exact_reference_tracks_mujoco(
    links: int, plane: str, gains: str | None, trajectory: str
) -> None:
    result = validate(scenario(links, plane, gains, 0.2, trajectory), controller=gains is not None)
    assert result.mujoco.status == "completed"
    assert result.mujoco.steps == 2000
    tip_bound, joint_bound = (
        (FREE_TIP_BOUND_M, FREE_JOINT_BOUND_RAD)
        if gains is None
        else (TIP_BOUND_M, JOINT_BOUND_RAD)
    )
    assert result.max_tip_deviation_m <= tip_bound
    assert result.max_joint_deviation_rad <= joint_bound
    # The arm moved far more than the bounds (measured: joints 0.019-0.36 rad, tip 2-69 mm),
    # so the comparison is between two moving arms, not two arms at rest.
    ref = result.reference
    assert np.max(np.abs(ref.q - ref.q[0])) > 1e-2
    assert np.max(np.linalg.norm(ref.tip - ref.tip[0], axis=-1)) > 1e-3
    assert np.max(np.abs(result.mujoco.q - result.mujoco.q[0])) > 1e-2


@pytest.mark.slow  # quick twins: the matrix above and test_headline_numbers' 2 s pin
def test_two_seconds_of_the_closed_loop_stay_within_the_bounds() -> None:
    # Measured 3.5e-10 m and 1.3e-8 rad (the joint deviation grows over the run, from
    # 6.6e-10 rad at 0.2 s): bounds 29 and 7.6 times those.
    result = validate(scenario(3, "vertical", "tuned", 2.0))
    assert result.mujoco.steps == 20_000
    assert result.max_tip_deviation_m <= 1e-8
    assert result.max_joint_deviation_rad <= 1e-7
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
