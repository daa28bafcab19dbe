"""vlctrl bench: the quick matrix end to end, the arms, sub-matrices, divergence and bad input."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import pytest

from vlctrl.cli import main
from vlctrl.control.registry import controller_names
from vlctrl.errors import ConfigError
from vlctrl.scenario.gains import GAIN_SPACES
from vlctrl.scenario.specs import Conditions
from vlctrl.sim.runner import prepare
from vlctrl.studies.bench import (
    ARMS,
    BENCH_TRAJECTORIES,
    CONDITIONS,
    BenchMatrix,
    BenchRun,
    full_matrix,
    matrix_from_mapping,
    plan,
    quick_matrix,
    render_results,
)
from vlctrl.studies.bench import report as report_module
from vlctrl.studies.bench.presets import load_arms, load_conditions
from vlctrl.studies.coriolis import SpeedPoint

SHORT = ["--duration", "0.25", "--window", "0.1"]


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_quick_matrix_fills_every_three_link_cell(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "quick"
    code, stdout, err = run_cli(capsys, "bench", "--quick", *SHORT, "--out", str(out))
    assert code == 0, err
    assert "bench [" in err  # the progress bar
    records = json.loads((out / "results.json").read_text())
    bench_plan = plan(quick_matrix())
    runs = bench_plan.runs
    assert len(records) == len(runs)
    for record in records:
        assert record["status"] == "completed", record
        assert set(record["max_abs_error_mm"]) == {"x", "y"}
        assert record["controller_parameters"]
        assert record["bench"]["gain_set"] in ("paper", "tuned")
    table = (out / "results.md").read_text()
    for trajectory in BENCH_TRAJECTORIES:
        assert f"## {trajectory}" in table
    three_link = {
        (r["controller"], r["trajectory"]) for r in records if r["bench"]["arm"] == "3-paper"
    }
    skipped = {
        c.controller for c in bench_plan.cells if c.scenario is None and c.gain_set == "tuned"
    }
    for controller in controller_names():
        for trajectory in BENCH_TRAJECTORIES:
            assert (controller, trajectory) in three_link or controller in skipped
        # a controller without Table III gains has an n/a row, never a made-up number
        if not GAIN_SPACES[controller].paper_applies:
            assert f"| {controller} | paper | n/a" in table
    # the quick matrix meets the conditions on the 3-link circle, every controller
    for controller in {r["controller"] for r in records}:
        met = {
            r["bench"]["condition"]
            for r in records
            if r["controller"] == controller
            and r["trajectory"] == "circle"
            and r["bench"]["arm"] == "3-paper"
        }
        assert {"nominal", "payload", "noise"} <= met, controller
    for name in ("errors_by_condition.png", "error_vs_speed.png", "torque_vs_error.png"):
        assert (out / name).stat().st_size > 0
    n_link = {r["controller"] for r in records if r["bench"]["arm"] == "5-tapered"}
    assert n_link | skipped >= set(controller_names())
    assert "matrix.toml" in stdout
    # the matrix file reruns the same matrix
    assert "controllers" in (out / "matrix.toml").read_text()


def test_every_reference_of_the_matrix_is_inside_every_arm() -> None:
    for arm in ARMS.values():
        assert math.isclose(sum(arm.lengths), 0.132, rel_tol=1e-12)
        assert math.isclose(sum(arm.masses), 0.03, rel_tol=1e-12)
    bench_plan = plan(full_matrix())
    checked = set()
    for cell in bench_plan.runs:
        key = (cell.trajectory, cell.arm)
        if key in checked or cell.scenario is None:
            continue
        prepare(cell.scenario)  # raises UnreachableReferenceError if the path leaves the reach
        checked.add(key)
    assert len(checked) == len(BENCH_TRAJECTORIES) * len(ARMS)


def test_tapered_arms_taper() -> None:
    lengths = ARMS["8-tapered"].lengths
    ratios = [b / a for a, b in itertools.pairwise(lengths)]
    assert all(math.isclose(r, 0.8) for r in ratios)
    assert ARMS["5-equal"].lengths == (0.132 / 5,) * 5


def test_a_diverging_run_is_a_row_and_the_others_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "bench.toml"
    config.write_text(
        'controllers = ["virtual-link"]\ntrajectories = ["circle"]\narms = ["3-paper"]\n'
        'gain_sets = ["paper", "hot"]\nconditions = ["nominal"]\nspeeds = [10]\n'
        "[gains.hot]\nkp = 1e6\nki = 0\n"
    )
    out = tmp_path / "b"
    code, _, err = run_cli(capsys, "bench", "--config", str(config), *SHORT, "--out", str(out))
    assert code == 0, err
    records = {r["bench"]["gain_set"]: r for r in json.loads((out / "results.json").read_text())}
    assert records["hot"]["diverged"] is True and records["paper"]["status"] == "completed"
    table = (out / "results.md").read_text()
    assert "**diverged**" in table
    # the results store beside results.json holds the same runs, a row each
    from vlctrl.results.store import open_store

    with open_store([out]) as store:
        rows = store.rows(["bench.gain_set", "diverged", "max_abs_error_mm.x", "store.command"])
    assert {row[0]: (row[1], row[2]) for row in rows} == {
        name: (r["diverged"], r["max_abs_error_mm"]["x"]) for name, r in records.items()
    }
    assert rows[0][3].startswith("vlctrl bench")


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ('controllers = ["pid"]\n', "unknown controller 'pid'"),
        ("controllers = []\n", "the bench matrix is empty"),
        ('arms = ["2-long"]\n', "unknown arm '2-long'"),
        ('trajectories = ["square"]\n', "unknown trajectory 'square'"),
        ("speed = 3\n", "unknown key 'speed'"),
        ('gain_sets = ["fancy"]\n', "unknown gain set 'fancy'"),
        ('controllers = ["resolved-rate"]\ngain_sets = ["paper"]\n', "no cell applies"),
        ("duration = -1\n", "duration must be positive"),
        ("[gains.paper]\nkp = 1\nki = 1\n", "built in"),
        ("controllers = [\n", "is not valid TOML"),
    ],
)
def test_bad_bench_configs_are_one_line_errors(
    config: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bench.toml"
    path.write_text(config)
    code, _, err = run_cli(capsys, "bench", "--config", str(path), "--out", str(tmp_path / "x"))
    assert code == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_an_earlier_bench_is_not_overwritten_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "bench.toml"
    config.write_text(
        'controllers = ["jacobian-transpose"]\ntrajectories = ["knot"]\narms = ["3-paper"]\n'
        'gain_sets = ["paper"]\nconditions = ["nominal"]\nspeeds = [10]\n'
    )
    out = tmp_path / "b"
    args = ["bench", "--config", str(config), *SHORT, "--out", str(out)]
    assert run_cli(capsys, *args)[0] == 0
    before = (out / "results.json").read_text()
    code, _, err = run_cli(capsys, *args)
    assert code == 2 and "already holds files" in err and "--force" in err
    assert (out / "results.json").read_text() == before
    assert run_cli(capsys, *args, "--force")[0] == 0


def test_the_empty_matrix_is_refused_before_anything_runs() -> None:
    from dataclasses import replace

    with pytest.raises(ConfigError, match="no controllers"):
        plan(replace(quick_matrix(), controllers=()))


# -- the presets and matrices as data (scenarios/bench/*.toml) ---------------------------------

# The arms, conditions and matrices as studies/bench.py built them in code, before they were
# data: the shipped files must give these values, to the bit.
CONTROLLERS = (
    "virtual-link",
    "jacobian-transpose",
    "virtual-link-posture",
    "resolved-rate",
    "damped-least-squares",
    "operational-space",
    "mink",
)
ARMS_FROM_CODE = {
    "3-paper": (
        (0.044, 0.044, 0.044),
        (0.01, 0.01, 0.01),
        "the paper's: 3 links of 44 mm, 10 g (Table III)",
    ),
    "5-equal": ((0.0264,) * 5, (0.006,) * 5, "5 equal links of 26.4 mm"),
    "5-tapered": (
        (
            0.039267015706806276,
            0.031413612565445025,
            0.025130890052356025,
            0.02010471204188482,
            0.016083769633507855,
        ),
        (
            0.008924321751546881,
            0.007139457401237505,
            0.005711565920990004,
            0.004569252736792004,
            0.0036554021894336032,
        ),
        "5 links tapering by 0.8, 39.3 to 16.1 mm",
    ),
    "8-equal": ((0.0165,) * 8, (0.00375,) * 8, "8 equal links of 16.5 mm"),
    "8-tapered": (
        (
            0.031722082260550184,
            0.02537766580844015,
            0.02030213264675212,
            0.016241706117401698,
            0.012993364893921356,
            0.010394691915137087,
            0.00831575353210967,
            0.006652602825687736,
        ),
        (
            0.007209564150125041,
            0.005767651320100033,
            0.004614121056080027,
            0.003691296844864022,
            0.0029530374758912174,
            0.0023624299807129736,
            0.0018899439845703795,
            0.0015119551876563034,
        ),
        "8 links tapering by 0.8, 31.7 to 6.7 mm",
    ),
}
CONDITIONS_FROM_CODE = {
    "nominal": (Conditions(), "Table III's arm, perfect sensing, no limits"),
    "payload": (Conditions(payload_kg=0.1), "a 0.1 kg tool at the tip, in the plant only"),
    "noise": (
        Conditions(noise_q_rad=1e-4, noise_qd_rad_s=1e-2, seed=0),
        "encoder noise: 1e-4 rad on the angles, 1e-2 rad/s on the rates seen (seed 0)",
    ),
    "torque-limit": (Conditions(torque_limit_nm=(0.05,)), "every motor saturates at 0.05 N m"),
    "delay": (
        Conditions(delay_steps=2),
        "the controller sees the state 2 control steps (0.2 ms) late",
    ),
    "friction": (Conditions(friction_nm=0.005), "Coulomb friction of 0.005 N m at every joint"),
    "push": (
        Conditions(tip_force_n=(0.5, 0.0), tip_force_window_s=(2.0, 2.5)),
        "a 0.5 N push along x at the tip from 2.0 to 2.5 s",
    ),
}
AXES = {
    "trajectories": ("circle", "eight", "knot"),
    "gain_sets": ("paper", "tuned"),
    "plane": "horizontal",
    "window": (1.0, None),
    "dt": 1e-4,
    "sweep_arms": ("3-paper",),
    "sweep_trajectories": ("circle",),
    "crossed": False,
    "seed": None,
}
QUICK_FROM_CODE = BenchMatrix(
    controllers=CONTROLLERS,
    arms=("3-paper", "5-tapered"),
    duration=2.0,
    n_link_trajectories=("circle",),
    n_link_gain_sets=("tuned",),
    conditions=("nominal", "payload", "noise"),
    speeds=(10.0,),
    **AXES,  # type: ignore[arg-type]
)
FULL_FROM_CODE = BenchMatrix(
    controllers=CONTROLLERS,
    arms=("3-paper", "5-equal", "5-tapered", "8-equal", "8-tapered"),
    duration=5.0,
    conditions=("nominal", "payload", "noise", "torque-limit", "delay", "friction", "push"),
    speeds=(1.0, 2.0, 5.0, 10.0, 20.0, 40.0),
    **AXES,  # type: ignore[arg-type]
)


def test_the_shipped_presets_are_the_arms_and_conditions_the_code_had() -> None:
    assert list(ARMS) == list(ARMS_FROM_CODE)  # the tables' order
    for name, (lengths, masses, description) in ARMS_FROM_CODE.items():
        arm = ARMS[name]
        assert (arm.name, arm.lengths, arm.masses, arm.description) == (
            name,
            lengths,
            masses,
            description,
        )
    assert list(CONDITIONS) == list(CONDITIONS_FROM_CODE)
    for name, (conditions, description) in CONDITIONS_FROM_CODE.items():
        preset = CONDITIONS[name]
        assert (preset.name, preset.conditions, preset.description) == (
            name,
            conditions,
            description,
        )


def test_the_shipped_quick_and_full_matrices_are_the_ones_the_code_had() -> None:
    assert controller_names() == CONTROLLERS
    assert quick_matrix() == QUICK_FROM_CODE
    assert full_matrix() == FULL_FROM_CODE


ARMS_FILE = """
[arm.3-paper]
description = "three"
lengths = [0.044, 0.044, 0.044]
masses = [0.01, 0.01, 0.01]

[arm.5-tapered]
description = "five"
links = 5
total_length = 0.132
total_mass = 0.03
taper = 0.8
"""


@pytest.mark.parametrize(
    ("old", "new", "where"),
    [
        ("taper = 0.8", "tapper = 0.8", "[arm.5-tapered]: unknown key 'tapper'"),
        ("taper = 0.8", "taper = -0.8", "[arm.5-tapered] taper must be positive"),
        ("taper = 0.8", 'taper = "steep"', "[arm.5-tapered] taper must be a number"),
        ("taper = 0.8", "taper = 1e300", "[arm.5-tapered] taper 1e+300 overflows"),
        ("taper = 0.8", "taper = 1e100", "[arm.5-tapered] taper 1e+100 overflows"),
        ("links = 5", "links = 1", "[arm.5-tapered] links must be at least 2"),
        ("links = 5", "links = 5.0", "[arm.5-tapered] links must be an integer"),
        ("total_mass = 0.03", "total_mass = 0", "[arm.5-tapered] total_mass must be positive"),
        ("total_mass = 0.03", "", "[arm.5-tapered] total_mass is missing"),
        ('description = "five"', "", "[arm.5-tapered] description must be one line"),
        ("masses = [0.01, 0.01, 0.01]", "", "[arm.3-paper] masses is missing"),
        ("masses = [0.01, 0.01, 0.01]", "masses = [0.01, 0.01]", "[arm.3-paper] masses has 2"),
        ("lengths = [0.044, 0.044, 0.044]", "lengths = [0.044, -1, 0.044]", "lengths[1]"),
        ("[arm.3-paper]", "[arms.3-paper]", "unknown key 'arms'"),
    ],
)
def test_a_bad_arms_file_is_refused_in_one_line_naming_file_and_key(
    old: str, new: str, where: str, tmp_path: Path
) -> None:
    path = tmp_path / "arms.toml"
    assert old in ARMS_FILE
    path.write_text(ARMS_FILE)
    assert list(load_arms(path)) == ["3-paper", "5-tapered"]  # the file as it is loads
    path.write_text(ARMS_FILE.replace(old, new))
    with pytest.raises(ConfigError) as caught:
        load_arms(path)
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith(f"bench arms file {path}")
    assert where in message


CONDITIONS_FILE = """
[condition.nominal]
description = "as built"

[condition.heavy]
description = "a heavy tool"
payload_kg = 0.1
tip_force_window_s = [2.0, 2.5]
"""


@pytest.mark.parametrize(
    ("old", "new", "where"),
    [
        ("payload_kg = 0.1", "payload = 0.1", "[condition.heavy]: unknown key 'payload'"),
        ("payload_kg = 0.1", "payload_kg = -0.1", "[condition.heavy] payload_kg must be non-neg"),
        ("payload_kg = 0.1", "speed_rad_s = 3", "[condition.heavy]: unknown key 'speed_rad_s'"),
        ("[2.0, 2.5]", "[2.5, 2.0]", "[condition.heavy] tip_force_window_s must be [start, end]"),
        ('description = "a heavy tool"', "", "[condition.heavy] description must be one line"),
        ('description = "as built"', 'description = "as built"\ndelay_steps = 1', "nominal"),
        ("[condition.nominal]", "[condition.plain]", "[condition.nominal] must be there"),
    ],
)
def test_a_bad_conditions_file_is_refused_in_one_line_naming_file_and_key(
    old: str, new: str, where: str, tmp_path: Path
) -> None:
    path = tmp_path / "conditions.toml"
    assert old in CONDITIONS_FILE
    path.write_text(CONDITIONS_FILE)
    assert load_conditions(path)["heavy"].conditions.payload_kg == 0.1
    path.write_text(CONDITIONS_FILE.replace(old, new))
    with pytest.raises(ConfigError) as caught:
        load_conditions(path)
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith(f"bench conditions file {path}")
    assert where in message


# -- results.md through the template ------------------------------------------------------------

# A small synthetic bench (made-up records and Coriolis points, no run), so every branch of the
# layout is fixed: a completed, a diverged and a failed run, a cell that does not apply, runs the
# bench did not reach, the summaries under conditions and against speed, the Coriolis table and
# the sweeps' rows with a push. EXPECTED_REPORT is what studies/bench.py rendered from these
# records when it built results.md by string concatenation, before the template.
EXPECTED_REPORT = Path(__file__).with_name("bench_results_expected.md")
REPORT_VERSIONS = {"vlctrl": "V", "mujoco": "M", "numpy": "N"}
REPORT_MATRIX: dict[str, Any] = {
    "controllers": ["virtual-link", "resolved-rate"],
    "trajectories": ["circle", "knot"],
    "arms": ["3-paper"],
    "gain_sets": ["paper", "tuned"],
    "conditions": ["nominal", "payload", "shove"],
    "speeds": [5, 10],
    "sweep_trajectories": ["circle"],
    "duration": 3.0,
    "condition": {"shove": {"tip_force_n": [0.5, 0.0], "tip_force_window_s": [1.0, 1.5]}},
}


def _report_record(
    controller: str, trajectory: str, gain_set: str, condition: str, speed: float, scale: float
) -> dict[str, Any]:
    return {
        "controller": controller,
        "trajectory": trajectory,
        "status": "completed",
        "max_abs_error_mm": {"x": 1.25 * scale, "y": 0.5 * scale},
        "rms_error_mm": {"x": 0.625 * scale, "y": 0.25 * scale},
        "peak_torque_nm": [0.01 * scale, 0.02, 0.03],
        "wall_time_s": 0.5 * scale,
        "gains": {"kp": 300.0, "ki": 3e5} if gain_set == "tuned" else {"kp": 0.5, "ki": 0.01},
        "bench": {
            "arm": "3-paper",
            "gain_set": gain_set,
            "condition": condition,
            "speed_rad_s": speed,
        },
    }


def report_records() -> list[dict[str, Any]]:
    """Records for the cells of REPORT_MATRIX, in plan order; the last cells not reached."""
    out = []
    scale = 1.0
    for c in plan(matrix_from_mapping(REPORT_MATRIX, full_matrix())).runs:
        scale *= 1.7
        out.append(
            _report_record(c.controller, c.trajectory, c.gain_set, c.condition, c.speed, scale)
        )
    out[1].update(status="diverged", reason="the tip left the reach", diverged=True)
    out[2] = {**out[2], "status": "error", "error": "ValueError: made up"}
    out[3]["push"] = {"peak_error_mm": 2.5, "recovery_s": 0.125}
    out[4]["push"] = {"peak_error_mm": 7.5, "recovery_s": None}
    out[5]["max_abs_error_mm"] = {"x": float("nan"), "y": 1.0}
    return out[:-2]


def report_coriolis() -> dict[str, list[SpeedPoint]]:
    """Two speeds of the circle, one of them without its tuned run."""
    return {
        "circle": [
            SpeedPoint(
                5.0, 0.02, 0.05, 1e-4, 5e-3, 1e-2, 3.25e-15, {"paper": 0.015, "tuned": 0.25}
            ),
            SpeedPoint(10.0, 0.125, 0.25, 4e-4, 3.2e-3, 2e-2, 1.5e-14, {"paper": 0.0375}),
        ]
    }


def render_report(monkeypatch: pytest.MonkeyPatch) -> str:
    monkeypatch.setattr(report_module, "versions", lambda: REPORT_VERSIONS)
    bench_plan = plan(matrix_from_mapping(REPORT_MATRIX, full_matrix()))
    state = BenchRun(bench_plan, report_records(), 12.3, False, "local", 2, report_coriolis())
    return render_results(state, command="vlctrl bench --config 'my bench.toml'")


def test_results_md_is_laid_out_as_before_the_template(monkeypatch: pytest.MonkeyPatch) -> None:
    expected = EXPECTED_REPORT.read_text(encoding="utf-8")
    text = render_report(monkeypatch)
    assert text.splitlines() == expected.splitlines()
    assert text == expected  # the one newline at the end too
