"""vlctrl reproduce end to end on a short run, and the analysis behind its report."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from vlctrl.arm.model import build_model, reset_to_initial
from vlctrl.cli import main
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.scenario import paper
from vlctrl.studies.reproduce import CASES, GAIN_SETS, PLANES
from vlctrl.studies.reproduce.analysis import (
    analyse_loop,
    drift,
    linearise_arm,
    predicted_error,
    reference_for,
)
from vlctrl.studies.reproduce.cases import PI_MODES, scenarios_dir

# Long enough for two samples of the circle's period (0.63 s) in the window, short otherwise.
SHORT = ["--duration", "1.3", "--window", "0.3"]
# A small grid: Table III's point, one the digital PI diverges at (30, 1e6), and the
# paper-level pair of this window (150, 1e6).
GRID = ["--sweep-kp", "0.5,30,150", "--sweep-ki", "0.01,3e5,1e6"]


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("reproduce") / "r"
    code = main(["reproduce", *SHORT, *GRID, "--out", str(out)])
    assert code == 0
    return out


def test_reproduction_json_has_every_case_plane_gain_set_and_pi(reproduction: Path) -> None:
    table = json.loads((reproduction / "reproduction.json").read_text())
    records = table["records"]
    keys = {(r["case"], r["plane"], r["gain_set"], r["pi"]) for r in records}
    assert keys == {
        (c.name, p, g, pi) for c in CASES for p in PLANES for g in GAIN_SETS for pi in PI_MODES
    }
    assert len(records) == 24
    for r in records:
        assert r["status"] == "completed"
        assert set(r["max_abs_error_mm"]) == set(r["rms_error_mm"]) == {"x", "y"}
        assert r["paper_stated_error_mm"] == paper.STATED_ERRORS_MM[r["case"]]
        assert all(isinstance(v, float) for v in r["max_abs_error_mm"].values())
        assert r["gains"]["kp"] == (paper.KP if r["gain_set"] == "paper" else 300.0)
    by_key = {(r["case"], r["plane"], r["gain_set"], r["pi"]): r for r in records}
    for case in CASES:
        for pi in PI_MODES:
            # the tuned gains are orders of magnitude better than Table III's, measured
            paper_run = by_key[(case.name, "horizontal", "paper", pi)]["max_abs_error_mm"]
            tuned_run = by_key[(case.name, "horizontal", "tuned", pi)]["max_abs_error_mm"]
            # measured ratios of the max errors 1.2e-3 / 2.9e-4 / 1.15e-3 with the digital PI
            assert max(tuned_run.values()) < 3e-3 * max(paper_run.values())
        # ... and the continuous PI has no start-up offset: on the axis the reference starts
        # along it is below the digital PI by about (dt/2)|v_ref(0)| = 0.005 mm (measured
        # 0.0050-0.0051 mm over this window)
        axis = "x" if case.name == "eight" else "y"
        tuned = {pi: by_key[(case.name, "horizontal", "tuned", pi)] for pi in PI_MODES}
        gap = (
            tuned["tustin"]["max_abs_error_mm"][axis]
            - tuned["continuous"]["max_abs_error_mm"][axis]
        )
        assert 0.003 < gap < 0.007


def test_the_paper_level_gains_rerun_with_vlctrl_run(reproduction: Path, tmp_path: Path) -> None:
    found = json.loads((reproduction / "reproduction.json").read_text())["paper_level_gains"]
    # of the grid's continuous pairs meeting the stated errors on all three cases over this
    # window, (150, 1e6) is the only one (measured); its peak torque 2.12 N m
    assert (found["pi"], found["kp"], found["ki"]) == ("continuous", 150.0, 1e6)
    assert 1.0 < found["peak_torque_nm"] < 5.0
    for case in CASES:
        out = tmp_path / case.name
        code = main(
            [
                "run",
                str(scenarios_dir() / case.file),
                *SHORT,
                "--pi",
                "continuous",
                "--kp",
                f"{found['kp']:g}",
                "--ki",
                f"{found['ki']:g}",
                "--no-log",
                "--no-figures",
                "--out",
                str(out),
            ]
        )
        assert code == 0
        metrics = json.loads((out / "metrics.json").read_text())
        for axis in ("x", "y"):
            claimed = found["max_abs_error_mm"][case.name][axis]
            assert metrics["max_abs_error_mm"][axis] == pytest.approx(claimed, rel=1e-6)
            assert claimed <= paper.STATED_ERRORS_MM[case.name][axis]


def test_report_has_every_section_and_only_measured_numbers(reproduction: Path) -> None:
    report = (reproduction / "report.md").read_text()
    for heading in (
        "## 1. The paper's stated errors",
        "## 2. Figures",
        "## 3. The bandwidth",
        "## 4. Which gains reach",
        "## 5. Where the digital controller's error comes from",
        "## 6. Drift of the redundant joint",
        "## 7. Gravity in the vertical plane",
        "## 8. The paper's errata",
        "## 9. Consistency checks",
    ):
        assert heading in report
    assert not re.search(r"\bnan\b", report.lower())
    records = json.loads((reproduction / "reproduction.json").read_text())["records"]
    circle = next(r for r in records if r["case"] == "circle" and r["gain_set"] == "paper")
    assert f"{circle['max_abs_error_mm']['x']:.3g}" in report  # the table is the JSON's numbers
    found = re.search(r"largest relative difference of 48 metrics: ([0-9.e+-]+?)\.\s", report)
    assert found is not None and (found.group(1) == "0" or float(found.group(1)) < 1e-9)
    # the single runs of the decompositions repeat the batched ones: 6 cases x PIs x 2 axes
    found = re.search(r"largest relative difference of 24 max errors: ([0-9.e+-]+?)\.\s", report)
    assert found is not None and (found.group(1) == "0" or float(found.group(1)) < 1e-6)
    assert "### What the paper's method gives" in report
    assert "### What a 10 kHz digital controller gives" in report
    for figure in re.findall(r"\]\((figures/[^)]+)\)", report):
        assert (reproduction / figure).is_file(), figure
    assert len(re.findall(r"\]\((figures/[^)]+\.png)\)", report)) >= 6


def test_analysis_json_holds_the_decomposition_and_the_drift(reproduction: Path) -> None:
    data = json.loads((reproduction / "analysis.json").read_text())
    # the offset of the digital PI from the continuous one halves with dt, on the axis the
    # reference starts along (the eight's x)
    eight = data["decompositions"]["eight-tuned"]
    full, half = eight["offset_mm"]["x"], eight["offset_half_dt_mm"]["x"]
    assert 1.9 < full / half < 2.1  # measured 2.000
    assert full == pytest.approx(-1e-4 / 2 * 0.1 * 1e3, rel=0.02)
    assert eight["components"]["start_up"]["mean_mm"]["x"] == pytest.approx(full, rel=0.02)
    assert eight["components"]["hold"]["max_abs_mm"]["x"] < 1e-5  # measured 9e-7 mm
    assert set(data["decompositions"]) == {
        f"{c.name}-{g}" for c in CASES for g in ("tuned", "paper-level")
    }
    recorded = data["recorded"]
    for key in ("horizontal-circle-tuned", "drift-jacobian-transpose-tuned-horizontal"):
        assert recorded[key]["drift"]["samples"] >= 2
    assert data["continuous_reruns"] == 0
    sweep = json.loads((reproduction / "sweep.json").read_text())
    assert len(sweep) == 3 * 3 * 3 * 2
    assert {r["pi"] for r in sweep} == set(PI_MODES)
    diverged = {(r["kp"], r["ki"], r["pi"]) for r in sweep if r["status"] == "diverged"}
    # the digital loop is unstable there; the continuous one completes everywhere on the grid
    assert diverged == {(0.5, 3e5, "tustin"), (0.5, 1e6, "tustin"), (30.0, 1e6, "tustin")}


def test_reproduce_refuses_an_earlier_output_and_bad_flags(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "report.md").write_text("mine")
    assert main(["reproduce", "--out", str(tmp_path / "old")]) == 2
    err = capsys.readouterr().err
    assert "already holds files" in err and len(err.strip().splitlines()) == 1
    assert (tmp_path / "old" / "report.md").read_text() == "mine"
    assert main(["reproduce", "--duration", "-1", "--out", str(tmp_path / "n")]) == 2
    assert "--duration must be positive" in capsys.readouterr().err
    assert main(["reproduce", "--window", "9", "--out", str(tmp_path / "w")]) == 2
    assert "window start 9.0 s is not before its end" in capsys.readouterr().err
    assert not (tmp_path / "n").exists() and not (tmp_path / "w").exists()


def test_linearised_arm_agrees_with_mujocos_mass_matrix() -> None:
    scenario = scenario_from_mapping({})
    arm = linearise_arm(scenario)
    model = build_model(scenario.arm, scenario.sim)
    data = mujoco.MjData(model)
    reset_to_initial(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    np.testing.assert_allclose(arm.b_continuous, np.linalg.inv(full), rtol=1e-6)
    damping = scenario.arm.joint_damping
    np.testing.assert_allclose(arm.a_continuous, -damping * np.linalg.inv(full), rtol=1e-5)
    # one RK4 step: q'[k+1] = q'[k] + dt q'' to first order
    np.testing.assert_allclose(arm.b_discrete, scenario.sim.dt * np.linalg.inv(full), rtol=1e-3)
    assert arm.position_coupling < 1e-9


def test_table_iii_crossover_is_kp_times_the_mobility() -> None:
    loop = analyse_loop(scenario_from_mapping({}))
    strong = loop.mobility_eigenvalues[0]
    crossover = loop.modal_margins[0]["crossover_rad_s"]
    # Kp * lambda is the crossover of lambda Kp / s; the joint damping pole (1 rad/s) bends it
    # (measured 0.5 % below)
    assert crossover == pytest.approx(paper.KP * strong, rel=0.015)
    assert loop.bandwidth_rad_s["x_continuous"] < paper.CIRCLE_OMEGA
    assert loop.bandwidth_rad_s["x_continuous"] == pytest.approx(
        loop.bandwidth_rad_s["x_discrete"], rel=1e-3
    )  # measured 4.3e-4 apart
    assert all(p.real < 0 for p in loop.poles_continuous)


def test_linear_prediction_matches_the_simulated_tuned_circle() -> None:
    from vlctrl.pipeline.runs import run_scenario

    scenario = scenario_from_mapping(
        {"controller": {"gains": "tuned"}, "sim": {"duration": 1.0, "window": [0.5]}}
    )
    loop = analyse_loop(scenario)
    predicted = predicted_error(loop.discrete, reference_for(scenario), (0.5, 1.0))
    simulated = run_scenario(scenario).metrics
    # x carries no start-up offset (v_ref,x(0) = 0); the linear loop holds q0, the arm moves
    # along the circle: agreement within a factor of 2 (measured 1.70)
    ratio = simulated.rms_error_mm["x"] / predicted["rms_error_mm"]["x"]
    assert 1.2 < ratio < 2.0


def test_drift_samples_the_same_phase() -> None:
    t = np.arange(0, 3.0, 1e-3)
    q = np.stack([np.sin(10 * t), 0.01 * t, np.zeros_like(t)], axis=-1)
    found = drift(t, q, np.full(3, 0.044), 2 * math.pi / 10, 0.5)
    np.testing.assert_allclose(found.rate_rad_s, [0.0, 0.01, 0.0], atol=2e-3)
    assert found.times[0] >= 0.5
