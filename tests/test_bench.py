"""vlctrl bench: the quick matrix end to end, the arms, sub-matrices, divergence and bad input."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import pytest

from vlctrl.cli import main
from vlctrl.control.registry import controller_names
from vlctrl.errors import ConfigError
from vlctrl.scenario.gains import GAIN_SPACES
from vlctrl.sim.runner import prepare
from vlctrl.studies.bench import ARMS, BENCH_TRAJECTORIES, full_matrix, plan, quick_matrix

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
