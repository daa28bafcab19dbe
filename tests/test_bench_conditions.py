"""vlctrl bench under conditions and at speeds: the two axes, the presets, records, figures, claims.

The claims of docs/benchmark.md are checked here on the bench's own records
(``results.json`` of a small `vlctrl bench`), with bounds a few times the
measured values: Table III's gains track worse the faster the reference runs,
and a 0.1 kg payload moves the model-based operational-space controller far
more than the paper's.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vlctrl.cli import main
from vlctrl.errors import ConfigError
from vlctrl.studies.bench import (
    COMMAND_LINE,
    CONDITIONS,
    FULL_SPEEDS,
    full_matrix,
    matrix_from_mapping,
    matrix_to_mapping,
    plan,
    quick_matrix,
)
from vlctrl.studies.bench_figures import FIGURE_FILES, condition_figure, condition_grids
from vlctrl.studies.bench_tables import NOMINAL, REFERENCE_SPEED, by_condition, error_mm


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def bench(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], config: str, *flags: str
) -> tuple[Path, list[dict[str, Any]]]:
    path = tmp_path / "bench.toml"
    path.write_text(config)
    out = tmp_path / "out"
    code, _, err = run_cli(capsys, "bench", "--config", str(path), "--out", str(out), *flags)
    assert code == 0, err
    return out, json.loads((out / "results.json").read_text())


def test_the_two_axes_and_a_custom_condition_are_read_and_planned() -> None:
    matrix = matrix_from_mapping(
        {
            "controllers": ["virtual-link"],
            "trajectories": ["circle", "knot"],
            "arms": ["3-paper"],
            "gain_sets": ["tuned"],
            "conditions": ["nominal", "payload", "heavy"],
            "speeds": [5, 10.0, 20],
            "sweep_trajectories": ["circle"],
            "condition": {"heavy": {"payload_kg": 0.3, "torque_limit_nm": 0.5}},
        },
        full_matrix(),
    )
    assert matrix.conditions == ("nominal", "payload", "heavy")
    assert matrix.speeds == (5.0, 10.0, 20.0)
    assert matrix.custom_conditions["heavy"].torque_limit_nm == (0.5,)
    cells = plan(matrix).runs
    keys = {(c.trajectory, c.condition, c.speed) for c in cells}
    # the knot only nominal at 10 rad/s; on the circle one factor at a time
    assert keys == {
        ("knot", "nominal", 10.0),
        ("circle", "nominal", 5.0),
        ("circle", "nominal", 10.0),
        ("circle", "nominal", 20.0),
        ("circle", "payload", 10.0),
        ("circle", "heavy", 10.0),
    }
    heavy = next(c for c in cells if c.condition == "heavy").scenario
    assert heavy is not None
    assert heavy.conditions.payload_kg == 0.3 and heavy.conditions.speed_rad_s == 10.0
    fast = next(c for c in cells if c.speed == 20.0).scenario
    assert fast is not None and fast.conditions.speed_rad_s == 20.0
    assert fast.conditions.payload_kg == 0.0
    # matrix.toml's mapping reads back to the same matrix
    assert matrix_from_mapping(matrix_to_mapping(matrix), full_matrix()) == matrix
    crossed = plan(matrix_from_mapping({"crossed": True}, matrix)).runs
    assert len(crossed) == len(cells) + 4  # payload and heavy at 5 and 20 rad/s too


def test_the_full_matrix_sweeps_one_factor_at_a_time_on_the_papers_arm_and_circle() -> None:
    bench_plan = plan(full_matrix())
    assert set(CONDITIONS) == {c.condition for c in bench_plan.cells}
    assert set(FULL_SPEEDS) == {c.speed for c in bench_plan.cells}
    assert {1.0, 40.0} <= set(FULL_SPEEDS)
    for cell in bench_plan.cells:
        if not cell.nominal:
            assert (cell.arm, cell.trajectory) == ("3-paper", "circle")
            assert cell.condition == NOMINAL or cell.speed == REFERENCE_SPEED
    nominal = [c for c in bench_plan.runs if c.nominal]
    assert len(nominal) == 150  # the matrix of before the conditions, unchanged


def test_the_quick_matrix_has_nominal_payload_and_noise_for_every_controller() -> None:
    cells = plan(quick_matrix()).cells
    for controller in quick_matrix().controllers:
        mine = {
            c.condition
            for c in cells
            if c.controller == controller and (c.arm, c.trajectory) == ("3-paper", "circle")
        }
        assert {"nominal", "payload", "noise"} <= mine


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ('conditions = ["windy"]\n', "unknown condition 'windy'"),
        ("speeds = [-1]\n", "speeds must be positive"),
        ('speeds = ["fast"]\n', "speeds must be a finite number"),
        ("speeds = [10, 10.0]\n", "speeds lists 10 rad/s twice"),
        ('conditions = ["noise", "noise"]\n', "conditions lists 'noise' twice"),
        ("[condition.nominal]\npayload_kg = 1\n", "built in"),
        ("[condition.x]\nwind = 1\n", "[condition.x]: unknown key 'wind'"),
        ("[condition.x]\nspeed_rad_s = 3\n", "give speeds with the speeds axis instead"),
        ("[condition.x]\npayload_kg = -1\n", "payload_kg must be non-negative"),
        ("[condition.x]\ndelay_steps = 1.5\n", "delay_steps must be a non-negative integer"),
        ("condition = 3\n", "[condition] must be a table"),
        ('crossed = "yes"\n', "crossed must be true or false"),
        ("seed = -2\n", "seed must be a non-negative integer"),
        ('sweep_arms = ["9-long"]\n', "unknown arm '9-long'"),
        ('conditions = ["payload"]\nspeeds = [5]\n', "condition 'payload' has no cell"),
        ('conditions = ["payload"]\n', "speed 1 rad/s has no cell"),
        ('conditions = ["nominal", "push"]\nduration = 2\n', "beyond the 2 s runs"),
    ],
)
def test_bad_condition_and_speed_configs_are_one_line_errors(
    config: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bench.toml"
    path.write_text(config)
    code, _, err = run_cli(capsys, "bench", "--config", str(path), "--out", str(tmp_path / "x"))
    assert code == 2, err
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_condition_flags_put_the_whole_matrix_under_one_condition() -> None:
    base = plan(quick_matrix())
    from vlctrl.studies.bench import with_command_line_condition

    flagged = with_command_line_condition(quick_matrix(), {"payload_kg": 0.05, "seed": 4})
    cells = plan(flagged).cells
    assert {c.condition for c in cells} == {COMMAND_LINE}
    assert len(cells) == len([c for c in base.cells if c.nominal])  # every cell, once
    scenario = next(c.scenario for c in cells if c.scenario is not None)
    assert scenario is not None and scenario.conditions.payload_kg == 0.05
    assert scenario.conditions.seed == 4
    fast = plan(with_command_line_condition(quick_matrix(), {"speed_rad_s": 20.0})).cells
    assert {(c.condition, c.speed) for c in fast} == {(NOMINAL, 20.0)}
    seeded = with_command_line_condition(quick_matrix(), {"seed": 7})
    assert seeded.conditions == quick_matrix().conditions
    assert seeded.condition("noise").seed == 7
    with pytest.raises(ConfigError, match="payload_kg must be non-negative"):
        with_command_line_condition(quick_matrix(), {"payload_kg": -1.0})


TINY = """
controllers = ["virtual-link"]
trajectories = ["circle"]
arms = ["3-paper"]
gain_sets = ["paper", "tuned"]
duration = 0.3
window = [0.1]
conditions = ["nominal", "payload", "shaky"]
speeds = [10, 20]

[condition.shaky]
noise_qd_rad_s = 0.01
seed = 1
"""


def test_records_carry_condition_and_speed_and_the_figures_show_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, records = bench(tmp_path, capsys, TINY)
    coordinates = {
        (r["bench"]["gain_set"], r["bench"]["condition"], r["bench"]["speed_rad_s"])
        for r in records
    }
    assert coordinates == {
        (g, c, s)
        for g in ("paper", "tuned")
        for c, s in (("nominal", 10.0), ("nominal", 20.0), ("payload", 10.0), ("shaky", 10.0))
    }
    for record in records:
        assert record["status"] == "completed"
        assert record["conditions"]["speed_rad_s"] == record["bench"]["speed_rad_s"]
        payload = 0.1 if record["bench"]["condition"] == "payload" else 0.0
        assert record["conditions"]["payload_kg"] == payload
    for name in FIGURE_FILES:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({name})" in (out / "results.md").read_text()
    table = (out / "results.md").read_text()
    assert "## Under conditions: circle, 3-paper, 10 rad/s" in table
    assert "## Against speed: circle, 3-paper, nominal" in table
    assert "used unchanged on every arm and trajectory, under every condition" in table
    assert "[condition.shaky]" in (out / "matrix.toml").read_text()
    coriolis = json.loads((out / "coriolis.json").read_text())
    assert [p["speed_rad_s"] for p in coriolis["circle"]] == [10.0, 20.0]
    # the heatmap's data, and the image drawn, are the records' errors
    ((trajectory, arm, grid),) = condition_grids(records, ["nominal", "payload", "shaky"])
    assert (trajectory, arm) == ("circle", "3-paper")
    table_ = by_condition(records, "circle", "3-paper")
    for i, row in enumerate(grid.rows):
        for j, condition in enumerate(grid.conditions):
            assert grid.error_mm[i][j] == error_mm(table_[row][condition])
    (image,) = [
        a
        for a in condition_figure(records, grid.conditions).axes[0].get_images()
        if a.get_gid() == "heatmap"
    ]
    drawn = image.get_array()
    assert drawn is not None
    np.testing.assert_array_equal(np.ma.filled(drawn, np.nan), np.array(grid.error_mm, float))


def test_a_condition_flag_on_bench_reaches_every_record(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = (
        'controllers = ["jacobian-transpose"]\ntrajectories = ["knot"]\narms = ["3-paper"]\n'
        'gain_sets = ["tuned"]\nduration = 0.3\nwindow = [0.1]\n'
    )
    out, records = bench(tmp_path, capsys, config, "--friction", "0.002", "--speed", "12")
    (record,) = records
    assert record["bench"]["condition"] == COMMAND_LINE
    assert record["conditions"]["friction_nm"] == 0.002
    assert record["bench"]["speed_rad_s"] == record["conditions"]["speed_rad_s"] == 12.0
    assert "--friction 0.002 --speed 12" in (out / "results.md").read_text()


def test_table_iii_gains_track_worse_the_faster_the_reference(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # docs/benchmark.md: 8.41, 9.63, 11.9, 16.6 mm at 1, 2, 5, 10 rad/s (5 s runs, [1, 5] s)
    config = (
        'controllers = ["virtual-link"]\ntrajectories = ["circle"]\narms = ["3-paper"]\n'
        'gain_sets = ["paper"]\nconditions = ["nominal"]\nspeeds = [1, 2, 5, 10]\n'
    )
    _, records = bench(tmp_path, capsys, config)
    errors = {r["bench"]["speed_rad_s"]: error_mm(r) for r in records}
    values = [errors[s] for s in (1.0, 2.0, 5.0, 10.0)]
    assert all(v is not None for v in values)
    assert values == sorted(values)  # type: ignore[type-var]
    ratio = errors[10.0] / errors[1.0]  # type: ignore[operator]
    assert 1.3 < ratio < 4.0  # measured 1.97


def test_a_payload_moves_operational_space_far_more_than_the_virtual_link(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = (
        'controllers = ["virtual-link", "operational-space"]\ntrajectories = ["circle"]\n'
        'arms = ["3-paper"]\ngain_sets = ["tuned"]\nduration = 0.6\nwindow = [0.3]\n'
        'conditions = ["nominal", "payload"]\nspeeds = [10]\n'
    )
    _, records = bench(tmp_path, capsys, config)
    table = by_condition(records, "circle", "3-paper")
    ratio = {
        controller: error_mm(cells["payload"]) / error_mm(cells[NOMINAL])  # type: ignore[operator]
        for (controller, _), cells in table.items()
    }
    # measured: virtual-link x1.02 (0.00595 -> 0.00606 mm), operational-space x2.55e3
    # (6.4e-6 -> 0.0164 mm), 0.6 s runs scored over [0.3, 0.6] s
    assert abs(ratio["virtual-link"] - 1) < 0.06
    assert ratio["operational-space"] > 850
    assert ratio["operational-space"] > 500 * ratio["virtual-link"]
