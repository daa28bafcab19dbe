"""Every run a reproduction makes, listed as typed values before anything runs.

`plan` turns `ReproduceSettings` into a `ReproductionPlan`:

- the table: each case x plane x gain set x PI (`CaseRun`);
- the sweep: each case x Kp x Ki of the grid x PI, horizontal plane (`SweepRun`);
- the recorded runs, whose recording is analysed where they run (`RecordedJob`):
  each case with figures, the vertical runs (the sag) and the drift runs of
  the redundant joint, all with the digital PI;
- the decompositions of the digital PI's error (`DecompositionJob`, see
  `vlctrl.studies.reproduce.decomposition`) with the tuned gains;
- the inputs of the linearised-loop analysis (the circle, and the gain sets).

The one set of runs that depends on a result is planned when that result is
in: `paper_level_jobs`, the decompositions with the gains the continuous
sweep picks (`vlctrl.studies.reproduce.results.select_paper_level_gains`).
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
    PAPER_LEVEL,
    PI_MODES,
    PLANES,
    Case,
    CaseKey,
    DecompositionKey,
    ReproduceSettings,
    SweepKey,
    case_scenario,
)

__all__ = [
    "CaseRun",
    "DecompositionJob",
    "RecordedJob",
    "RecordedKey",
    "ReproductionPlan",
    "SweepRun",
    "decomposition_jobs",
    "paper_level_jobs",
    "plan",
]


@dataclass(frozen=True)
class CaseRun:
    """One run of the table.

    Attributes:
        key: Its case, plane, gain set and PI.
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
        key: Its case, gains and PI.
        scenario: What runs.
    """

    key: SweepKey
    scenario: Scenario


@dataclass(frozen=True)
class RecordedKey:
    """Which recorded run: the table's run it repeats or varies, by controller.

    Attributes:
        case: The case, plane, gain set and PI.
        controller: The controller that runs (the case files' is ``virtual-link``).
    """

    case: CaseKey
    controller: str = "virtual-link"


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
class DecompositionJob:
    """The runs that split the digital PI's error on one case (horizontal plane) by its causes.

    Attributes:
        name: Its name in ``analysis.json`` (``decompositions``).
        key: Its case and gain set.
        gains: The gains every run uses.
        runs: ``(variant, scenario)`` per run, variants of
            `vlctrl.studies.reproduce.decomposition.VARIANTS` and ``HALF_DT_VARIANTS``;
            ``tustin-cancelled`` runs ``tustin``'s scenario with its start-up error
            cancelled (an initial integral, set when it runs).
    """

    name: str
    key: DecompositionKey
    gains: Gains
    runs: tuple[tuple[str, Scenario], ...]

    def scenario(self, variant: str) -> Scenario:
        """The scenario of run ``variant``."""
        for name, scenario in self.runs:
            if name == variant:
                return scenario
        raise KeyError(variant)


@dataclass(frozen=True)
class ReproductionPlan:
    """Everything a reproduction runs, in the order it runs it.

    Attributes:
        settings: What was asked for.
        cases: The table's runs, case x plane x gain set x PI.
        sweep: The grid's runs (empty without the sweep).
        recorded: The recorded runs, the slowest first.
        decompositions: The decompositions of the digital PI's error with the tuned gains.
        arm_scenario: The scenario whose arm is linearised (Case I, horizontal, Table III).
        loop_gains: The gain sets the loop is analysed with, by name.
    """

    settings: ReproduceSettings
    cases: tuple[CaseRun, ...]
    sweep: tuple[SweepRun, ...]
    recorded: tuple[RecordedJob, ...]
    decompositions: tuple[DecompositionJob, ...]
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
            CaseKey(case.name, plane, gain_set, pi),
            case,
            case_scenario(case, plane, gain_set, settings, pi=pi),
        )
        for pi in PI_MODES
        for case in CASES
        for plane in PLANES
        for gain_set in GAIN_SETS
    )


def _sweep_runs(settings: ReproduceSettings) -> tuple[SweepRun, ...]:
    if not settings.sweep:
        return ()
    return tuple(
        SweepRun(
            SweepKey(case.name, kp, ki, pi),
            case_scenario(
                case,
                "horizontal",
                "sweep",
                settings,
                gains=Gains(kp=kp, ki=ki, name="sweep"),
                pi=pi,
                name=f"{case.name}-sweep-kp{kp:g}-ki{ki:g}-{pi}",
            ),
        )
        for pi in PI_MODES
        for case in CASES
        for kp in settings.sweep_kp
        for ki in settings.sweep_ki
    )


def decomposition_jobs(
    settings: ReproduceSettings,
    gain_set: str,
    gains: Gains,
    half_dt: tuple[str, ...] = PI_MODES,
) -> tuple[DecompositionJob, ...]:
    """The decomposition of the digital PI's error on each case (horizontal) with ``gains``.

    Args:
        settings: Duration and window.
        gain_set: The name the decompositions go by (``tuned``, `PAPER_LEVEL`).
        gains: Kp [N s/m], Ki [N/m].
        half_dt: The PIs also run at half the case's control step.
    """
    jobs = []
    for case in CASES:
        runs: list[tuple[str, Scenario]] = []
        for half in (False, True):
            for pi in half_dt if half else PI_MODES:
                base = case_scenario(case, "horizontal", gain_set, settings, gains=gains, pi=pi)
                suffix = "-half-dt" if half else ""
                scenario = case_scenario(
                    case,
                    "horizontal",
                    gain_set,
                    settings,
                    gains=gains,
                    pi=pi,
                    dt=base.sim.dt / 2 if half else None,
                    name=f"{case.name}-horizontal-{gain_set}-{pi}{suffix}",
                )
                runs.append((f"{pi}{suffix}", scenario))
                if pi == "tustin" and not half:
                    runs.append(("tustin-cancelled", scenario))
        jobs.append(
            DecompositionJob(
                f"{case.name}-{gain_set}", DecompositionKey(case.name, gain_set), gains, tuple(runs)
            )
        )
    return tuple(jobs)


def paper_level_jobs(
    settings: ReproduceSettings, gains: Gains | None
) -> tuple[DecompositionJob, ...]:
    """The decompositions with the continuous sweep's paper-level gains (none if it has none).

    They rerun the pair on each case one run at a time, as ``vlctrl run`` does,
    with both PIs, and with the continuous PI at dt/2 too: the check that the
    batched sweep's numbers hold, and that the continuous PI's are converged
    in the step.
    """
    if gains is None:
        return ()
    return decomposition_jobs(settings, PAPER_LEVEL, gains, half_dt=("continuous",))


def _recorded_jobs(settings: ReproduceSettings, period: float) -> tuple[RecordedJob, ...]:
    tuned = TUNED_GAINS["virtual-link"]
    circle = CASES[0]
    jobs: list[RecordedJob] = []

    def drift_job(controller: str, plane: str, gain_set: str, gains: Gains) -> RecordedJob:
        return RecordedJob(
            f"drift-{controller}-{gain_set}-{plane}",
            RecordedKey(CaseKey(circle.name, plane, gain_set, "tustin"), controller),
            case_scenario(
                circle,
                plane,
                gain_set,
                settings,
                controller=controller,
                gains=gains,
                pi="tustin",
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
                scenario = case_scenario(case, plane, gain_set, settings, pi="tustin")
                figures = plane == "horizontal" and settings.figures
                jobs.append(
                    RecordedJob(
                        f"{plane}-{case.name}-{gain_set}",
                        RecordedKey(
                            CaseKey(case.name, plane, gain_set, "tustin"),
                            scenario.controller.name,
                        ),
                        scenario,
                        figure_folder=f"{case.name}-{gain_set}" if figures else None,
                        animation=settings.animation if plane == "horizontal" else False,
                        drift_period=drift_period,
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
    tuned = TUNED_GAINS["virtual-link"]
    return ReproductionPlan(
        settings=settings,
        cases=_case_runs(settings),
        sweep=_sweep_runs(settings),
        recorded=_recorded_jobs(settings, _circle_period(arm_scenario)),
        decompositions=decomposition_jobs(settings, "tuned", tuned),
        arm_scenario=arm_scenario,
        loop_gains=(("paper", PAPER_GAINS), ("tuned", tuned)),
    )
