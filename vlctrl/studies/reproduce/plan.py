"""Every run a reproduction makes, listed as typed values before anything runs.

`plan` turns `ReproduceSettings` into a `ReproductionPlan`:

- the table: each case x plane x gain set (`CaseRun`);
- the sweep: each case x Kp x Ki of the grid, horizontal plane (`SweepRun`);
- the recorded runs, whose recording is analysed where they run (`RecordedJob`):
  each case with figures, the vertical runs (the sag), the tuned runs at half
  the control step (the error floor) and the drift runs of the redundant joint;
- the inputs of the linearised-loop analysis (the circle, and the gain sets).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vlctrl.scenario.gains import PAPER_GAINS, TUNED_GAINS
from vlctrl.scenario.specs import Gains, Scenario
from vlctrl.studies.reproduce.analysis import reference_for
from vlctrl.studies.reproduce.cases import (
    CASES,
    GAIN_SETS,
    PLANES,
    SWEEP_KI,
    SWEEP_KP,
    Case,
    CaseKey,
    ReproduceSettings,
    SweepKey,
    case_scenario,
)

__all__ = ["CaseRun", "RecordedJob", "RecordedKey", "ReproductionPlan", "SweepRun", "plan"]


@dataclass(frozen=True)
class CaseRun:
    """One run of the table.

    Attributes:
        key: Its case, plane and gain set.
        case: The case it runs.
        scenario: What runs.
    """

    key: CaseKey
    case: Case
    scenario: Scenario


@dataclass(frozen=True)
class SweepRun:
    """One point of the Kp x Ki grid.

    Attributes:
        key: Its case and gains.
        scenario: What runs.
    """

    key: SweepKey
    scenario: Scenario


@dataclass(frozen=True)
class RecordedKey:
    """Which recorded run: the table's run it repeats or varies, by controller and control step.

    Attributes:
        case: The case, plane and gain set.
        controller: The controller that runs (the case files' is ``virtual-link``).
        half_dt: Whether it runs at half the case's control step.
    """

    case: CaseKey
    controller: str = "virtual-link"
    half_dt: bool = False


@dataclass(frozen=True)
class RecordedJob:
    """A run whose recording is analysed where it runs.

    Attributes:
        name: Its name in ``analysis.json`` (``recorded`` and ``recorded_records``).
        key: What it is, for the report to find it.
        scenario: What runs.
        figure_folder: The folder under ``figures/`` for its figures (None: none).
        animation: Whether to write the animation too.
        drift_period: Sample the joint angles every this many seconds [s] (None: not).
    """

    name: str
    key: RecordedKey
    scenario: Scenario
    figure_folder: str | None = None
    animation: bool = False
    drift_period: float | None = None


@dataclass(frozen=True)
class ReproductionPlan:
    """Everything a reproduction runs, in the order it runs it.

    Attributes:
        settings: What was asked for.
        cases: The table's runs, case x plane x gain set.
        sweep: The grid's runs (empty without the sweep).
        recorded: The recorded runs, the slowest first.
        arm_scenario: The scenario whose arm is linearised (Case I, horizontal, Table III).
        loop_gains: The gain sets the loop is analysed with, by name.
    """

    settings: ReproduceSettings
    cases: tuple[CaseRun, ...]
    sweep: tuple[SweepRun, ...]
    recorded: tuple[RecordedJob, ...]
    arm_scenario: Scenario
    loop_gains: tuple[tuple[str, Gains], ...]

    def scenarios(self) -> list[Scenario]:
        """The table's then the sweep's scenarios, as `vlctrl.studies.sweep.run_many` takes them."""
        return [run.scenario for run in self.cases] + [run.scenario for run in self.sweep]

    def case_run(self, key: CaseKey) -> CaseRun:
        """The table's run of ``key``."""
        for run in self.cases:
            if run.key == key:
                return run
        raise KeyError(key)


def _circle_period(scenario: Scenario) -> float:
    omega = float(reference_for(scenario).parameters()["omega"])
    return 2 * math.pi / omega


def _case_runs(settings: ReproduceSettings) -> tuple[CaseRun, ...]:
    return tuple(
        CaseRun(
            CaseKey(case.name, plane, gain_set),
            case,
            case_scenario(case, plane, gain_set, settings),
        )
        for case in CASES
        for plane in PLANES
        for gain_set in GAIN_SETS
    )


def _sweep_runs(settings: ReproduceSettings) -> tuple[SweepRun, ...]:
    if not settings.sweep:
        return ()
    return tuple(
        SweepRun(
            SweepKey(case.name, kp, ki),
            case_scenario(
                case,
                "horizontal",
                "sweep",
                settings,
                gains=Gains(kp=kp, ki=ki, name="sweep"),
                name=f"{case.name}-sweep-kp{kp:g}-ki{ki:g}",
            ),
        )
        for case in CASES
        for kp in SWEEP_KP
        for ki in SWEEP_KI
    )


def _recorded_jobs(settings: ReproduceSettings, period: float) -> tuple[RecordedJob, ...]:
    tuned = TUNED_GAINS["virtual-link"]
    circle = CASES[0]
    jobs: list[RecordedJob] = []

    def drift_job(controller: str, plane: str, gain_set: str, gains: Gains) -> RecordedJob:
        return RecordedJob(
            f"drift-{controller}-{gain_set}-{plane}",
            RecordedKey(CaseKey(circle.name, plane, gain_set), controller),
            case_scenario(
                circle,
                plane,
                gain_set,
                settings,
                controller=controller,
                gains=gains,
                name=f"circle-{plane}-drift-{controller}-{gain_set}",
            ),
            drift_period=period,
        )

    # The improved controller, numpy-only and the slowest run: first.
    for plane in PLANES:
        jobs.append(drift_job("virtual-link-posture", plane, "tuned", tuned))
    for case in CASES:
        drift_period = period if case is circle else None
        for gain_set in GAIN_SETS:
            for plane in PLANES:
                scenario = case_scenario(case, plane, gain_set, settings)
                figures = plane == "horizontal" and settings.figures
                jobs.append(
                    RecordedJob(
                        f"{plane}-{case.name}-{gain_set}",
                        RecordedKey(CaseKey(case.name, plane, gain_set), scenario.controller.name),
                        scenario,
                        figure_folder=f"{case.name}-{gain_set}" if figures else None,
                        animation=settings.animation if plane == "horizontal" else False,
                        drift_period=drift_period,
                    )
                )
        tuned_run = case_scenario(case, "horizontal", "tuned", settings)
        jobs.append(
            RecordedJob(
                f"half-dt-{case.name}",
                RecordedKey(
                    CaseKey(case.name, "horizontal", "tuned"),
                    tuned_run.controller.name,
                    half_dt=True,
                ),
                case_scenario(
                    case,
                    "horizontal",
                    "tuned",
                    settings,
                    dt=tuned_run.sim.dt / 2,
                    name=f"{case.name}-horizontal-tuned-half-dt",
                ),
            )
        )
    # The same PI gains as virtual-link's, so that only the torque map differs.
    for plane, gain_set, gains in (
        ("horizontal", "paper", PAPER_GAINS),
        ("horizontal", "tuned", tuned),
        ("vertical", "tuned", tuned),
    ):
        jobs.append(drift_job("jacobian-transpose", plane, gain_set, gains))
    return tuple(jobs)


def plan(settings: ReproduceSettings) -> ReproductionPlan:
    """Every run of the reproduction under ``settings``; nothing runs.

    Raises:
        ConfigError: a case file, or a setting applied to it, is invalid.
    """
    arm_scenario = case_scenario(CASES[0], "horizontal", "paper", settings)
    return ReproductionPlan(
        settings=settings,
        cases=_case_runs(settings),
        sweep=_sweep_runs(settings),
        recorded=_recorded_jobs(settings, _circle_period(arm_scenario)),
        arm_scenario=arm_scenario,
        loop_gains=(("paper", PAPER_GAINS), ("tuned", TUNED_GAINS["virtual-link"])),
    )
