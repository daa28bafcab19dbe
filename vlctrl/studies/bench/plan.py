"""A bench matrix as cells: each coordinate's scenario, or why it does not apply.

`plan` turns a `BenchMatrix` into `Cell` s in run order, builds each cell's
scenario through `vlctrl.pipeline.scenarios.scenario_from_mapping` (so a cell is
validated as a scenario file is), and names the cells that do not apply (the
paper's gains for a controller without the paper's tip PI, mink when it is not
installed).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from vlctrl.control.registry import check_controller
from vlctrl.errors import ConfigError
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.scenario.gains import TUNED_GAINS, paper_gains_apply
from vlctrl.scenario.specs import Scenario
from vlctrl.studies.bench.matrix import ARMS, BenchMatrix
from vlctrl.studies.bench.presets import ArmPreset, conditions_mapping
from vlctrl.studies.bench_tables import NOMINAL, REFERENCE_SPEED

__all__ = ["BenchPlan", "Cell", "cell_scenario", "not_applicable", "plan"]


@dataclass(frozen=True)
class Cell:
    """One controller x trajectory x arm x gain set x condition x speed of the matrix.

    Attributes:
        controller, trajectory, arm, gain_set, condition: The coordinates.
        speed: The reference's base angular rate [rad/s].
        scenario: What runs, or None if the cell does not apply.
        note: Why it does not apply (empty if it runs).
    """

    controller: str
    trajectory: str
    arm: str
    gain_set: str
    scenario: Scenario | None
    note: str = ""
    condition: str = NOMINAL
    speed: float = REFERENCE_SPEED

    @property
    def key(self) -> tuple[str, str, str, str, str, float]:
        """(controller, trajectory, arm, gain set, condition, speed): the cell's coordinates."""
        return (
            self.controller,
            self.trajectory,
            self.arm,
            self.gain_set,
            self.condition,
            self.speed,
        )

    @property
    def nominal(self) -> bool:
        """Whether the cell is the nominal condition at Table III's speed (no sweep)."""
        return self.condition == NOMINAL and self.speed == REFERENCE_SPEED


@dataclass(frozen=True)
class BenchPlan:
    """The matrix's cells, in run order."""

    matrix: BenchMatrix
    cells: tuple[Cell, ...]

    @property
    def runs(self) -> list[Cell]:
        """The cells that run."""
        return [c for c in self.cells if c.scenario is not None]


def not_applicable(controller: str, gain_set: str) -> str:
    """Why ``controller`` with ``gain_set`` does not run (empty if it runs)."""
    if controller == "mink":
        from vlctrl.control.baselines.mink_ik import mink_available

        if not mink_available():
            return "not run: mink is not installed (pip install 'vlctrl[mink]')"
    if gain_set == "paper" and not paper_gains_apply(controller):
        return "n/a: Table III gives only the paper's tip-PI gains"
    if gain_set == "tuned" and controller not in TUNED_GAINS:
        return f"not run: no tuned gains (run `vlctrl tune {controller}`)"
    return ""


def _in_matrix(
    matrix: BenchMatrix, trajectory: str, arm: str, gain_set: str, condition: str, speed: float
) -> bool:
    if arm != "3-paper" and (
        (matrix.n_link_trajectories is not None and trajectory not in matrix.n_link_trajectories)
        or (matrix.n_link_gain_sets is not None and gain_set not in matrix.n_link_gain_sets)
    ):
        return False
    off_condition, off_speed = condition != NOMINAL, speed != REFERENCE_SPEED
    if not (off_condition or off_speed):
        return True
    if matrix.sweep_arms is not None and arm not in matrix.sweep_arms:
        return False
    if matrix.sweep_trajectories is not None and trajectory not in matrix.sweep_trajectories:
        return False
    return matrix.crossed or not (off_condition and off_speed)


def _check_axes(matrix: BenchMatrix, cells: Sequence[Cell]) -> None:
    """ConfigError naming a condition or speed of the matrix that has no cell."""
    how = (
        "uncrossed, a condition other than nominal runs at 10 rad/s and a speed other than "
        "10 rad/s under nominal; list them, or set crossed = true"
    )
    conditions = {c.condition for c in cells}
    for name in matrix.conditions:
        if name not in conditions:
            raise ConfigError(f"condition {name!r} has no cell in the bench matrix ({how})")
    speeds = {c.speed for c in cells}
    for speed in matrix.speeds:
        if speed not in speeds:
            raise ConfigError(f"speed {speed:g} rad/s has no cell in the bench matrix ({how})")


def _check_pushes(matrix: BenchMatrix) -> None:
    """ConfigError for a condition whose push would end after the runs do (it would not act)."""
    for name in matrix.conditions:
        conditions = matrix.condition(name)
        if conditions.pushes and conditions.tip_force_window_s[1] > matrix.duration:
            start, end = conditions.tip_force_window_s
            raise ConfigError(
                f"condition {name!r} pushes from {start:g} to {end:g} s, beyond the "
                f"{matrix.duration:g} s runs (leave it out, or lengthen the runs)"
            )


def plan(matrix: BenchMatrix) -> BenchPlan:
    """Every cell of ``matrix`` with its scenario, validated; ConfigError if nothing would run."""
    for key in ("controllers", "trajectories", "arms", "gain_sets", "conditions", "speeds"):
        if not getattr(matrix, key):
            raise ConfigError(f"the bench matrix is empty: no {key.replace('_', ' ')}")
    for controller in matrix.controllers:
        # a plug-in's gain space, before its cells (a path only if the user allowed it)
        check_controller(controller, "bench:", imports_allowed=controller in matrix.imports_allowed)
    cells: list[Cell] = []
    for controller in matrix.controllers:
        for trajectory in matrix.trajectories:
            for arm_name in matrix.arms:
                arm = ARMS[arm_name]
                for gain_set in matrix.gain_sets:
                    note = not_applicable(controller, gain_set)
                    for condition in matrix.conditions:
                        for speed in matrix.speeds:
                            if not _in_matrix(
                                matrix, trajectory, arm_name, gain_set, condition, speed
                            ):
                                continue
                            scenario = (
                                None
                                if note
                                else cell_scenario(
                                    matrix, controller, trajectory, arm, gain_set, condition, speed
                                )
                            )
                            cells.append(
                                Cell(
                                    controller,
                                    trajectory,
                                    arm_name,
                                    gain_set,
                                    scenario,
                                    note,
                                    condition,
                                    speed,
                                )
                            )
    _check_axes(matrix, cells)
    _check_pushes(matrix)
    if not any(c.scenario is not None for c in cells):
        raise ConfigError(
            f"the bench matrix is empty: no cell applies ({cells[0].note if cells else 'no cells'})"
        )
    return BenchPlan(matrix, tuple(cells))


def cell_scenario(
    matrix: BenchMatrix,
    controller: str,
    trajectory: str,
    arm: ArmPreset,
    gain_set: str,
    condition: str,
    speed: float,
) -> Scenario:
    """One cell's scenario: the arm, gains and conditions of ``matrix`` by name, at ``speed``."""
    custom = matrix.custom_gains.get(gain_set)
    gains: Any = (
        gain_set if custom is None else {"kp": custom.kp, "ki": custom.ki, "name": custom.name}
    )
    start, end = matrix.window
    where = f"{controller}/{trajectory}/{arm.name}/{gain_set}/{condition}/{speed:g}"
    return scenario_from_mapping(
        {
            "name": f"{controller}-{trajectory}-{arm.name}-{gain_set}-{condition}-w{speed:g}",
            "arm": arm.mapping(matrix.plane),
            "trajectory": {"name": trajectory},
            "controller": {"name": controller, "gains": gains},
            "sim": {
                "duration": matrix.duration,
                "dt": matrix.dt,
                "window": [start] if end is None else [start, end],
            },
            "conditions": {**conditions_mapping(matrix.condition(condition)), "speed_rad_s": speed},
        },
        source=f"bench cell {where}",
        imports_allowed=controller in matrix.imports_allowed,
    )
