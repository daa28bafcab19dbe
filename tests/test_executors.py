"""The same sweep under every executor: identical records, equal to one-by-one runs."""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
import pytest
from helpers import short_scenario

from vlctrl.errors import ConfigError
from vlctrl.scenario.specs import Scenario
from vlctrl.studies.executors import open_executor
from vlctrl.studies.sweep import EXECUTORS, SweepResult, plan_units, run_many, run_one

SHORT = {"duration": 0.12, "window": [0.02]}


def _matrix() -> list[Scenario]:
    """A small sweep: a gain grid, another arm size, another trajectory and a bad scenario."""
    grid = [
        short_scenario(
            name=f"grid-{kp:g}", sim=SHORT, controller={"gains": {"kp": kp, "ki": 100.0}}
        )
        for kp in (1.0, 10.0, 100.0)
    ]
    return [
        *grid,
        short_scenario(name="five-links", sim=SHORT, arm={"links": 5}),
        short_scenario(name="knot", sim=SHORT, trajectory={"name": "knot"}),
        short_scenario(
            name="out-of-reach",
            sim=SHORT,
            trajectory={"name": "circle", "params": {"amplitude": 1.0}},
        ),
    ]


def _without_wall_time(result: SweepResult) -> dict[str, Any] | str | None:
    if result.record is None:
        return result.error
    return {k: v for k, v in result.record.items() if k != "wall_time_s"}


def test_executor_names() -> None:
    assert EXECUTORS == ("local", "dask")


def test_every_executor_gives_the_same_records_as_one_by_one_runs() -> None:
    matrix = _matrix()
    alone = [run_one(s) for s in matrix]
    ticks: list[tuple[int, int]] = []
    outcomes = {
        ("local", 1): run_many(matrix, executor="local", workers=1),
        ("local", 2): run_many(
            matrix, executor="local", workers=2, progress=lambda d, t: ticks.append((d, t))
        ),
        ("dask", 2): run_many(matrix, executor="dask", workers=2),
    }
    reference = [_without_wall_time(r) for r in outcomes["local", 1]]
    for results in outcomes.values():
        assert [r.scenario for r in results] == matrix
        assert [_without_wall_time(r) for r in results] == reference
    assert ticks[-1] == (len(matrix), len(matrix))
    assert [d for d, _ in ticks] == sorted(d for d, _ in ticks)
    for batched, single in zip(outcomes["dask", 2], alone, strict=True):
        if single.record is None:
            assert batched.record is None
            assert batched.error == single.error
            assert "reach" in (batched.error or "")
            continue
        assert batched.record is not None
        assert batched.record["status"] == single.record["status"] == "completed"
        for key in ("rms_error_mm", "max_abs_error_mm"):
            for axis in ("x", "y"):
                np.testing.assert_allclose(
                    batched.record[key][axis], single.record[key][axis], rtol=1e-12
                )
        np.testing.assert_allclose(
            batched.record["rms_torque_nm"], single.record["rms_torque_nm"], rtol=1e-12
        )


def test_plan_groups_by_batch_key_and_gives_every_worker_a_share() -> None:
    matrix = _matrix()
    units = plan_units(matrix, slots=2)
    assert sorted(i for unit in units for i in unit) == list(range(len(matrix)))
    three_links = [i for i, s in enumerate(matrix) if s.arm.links == 3]
    assert [3] in units  # the five-link arm cannot share a model with the others
    assert len([u for u in units if u[0] in three_links]) == 2
    assert len(plan_units(matrix, slots=1)) == 2


def test_bad_executor_choices_are_one_line_errors(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ConfigError, match="unknown executor 'ray'"):
        run_many(_matrix(), executor="ray")
    with pytest.raises(ConfigError, match="workers must be at least 1"):
        run_many(_matrix(), workers=0)
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(ConfigError, match=r"vlctrl\[dask\]"):
        with open_executor("dask", 2):
            pass
    assert run_many([], executor="local") == []
