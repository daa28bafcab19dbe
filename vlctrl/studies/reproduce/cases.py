"""The paper's three cases, what a reproduction runs them with, and the scenario of each run.

A run of the table is named by a `CaseKey` (case, plane, gain set, PI), a
point of the Kp x Ki grid by a `SweepKey` (case, Kp, Ki, PI); both are small
frozen values so that another axis is one more field.

Every run is made with both forms of the paper's PI (`PI_MODES`):
``continuous``, Fig. 8 as the one continuous system the paper simulates (its
integral a state MuJoCo integrates with the arm, the law evaluated at every
RK4 stage: what the paper's method gives), and ``tustin``, the digital PI at
the control step with its torque held (what a 10 kHz digital controller
gives), `vlctrl.control.pi`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from vlctrl.errors import ConfigError
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.scenario import paper
from vlctrl.scenario.bundled import bundled_dir
from vlctrl.scenario.loading import load_scenario_file, merge_mappings
from vlctrl.scenario.specs import Gains, Scenario

__all__ = [
    "CASES",
    "GAIN_SETS",
    "PAPER_LEVEL",
    "PI_MODES",
    "PLANES",
    "SWEEP_KI",
    "SWEEP_KP",
    "Case",
    "CaseKey",
    "DecompositionKey",
    "ReproduceSettings",
    "SweepKey",
    "case_by_name",
    "case_scenario",
    "scenarios_dir",
]


@dataclass(frozen=True)
class Case:
    """One of the paper's cases (Section V).

    Attributes:
        name: The trajectory's name (``circle``, ``eight``, ``knot``).
        label: The paper's name for it (``Case I`` ...).
        file: Its scenario file in ``scenarios/``.
        equations: The paper's equations of its reference.
    """

    name: str
    label: str
    file: str
    equations: str

    @property
    def stated_error_mm(self) -> Mapping[str, float]:
        """The tip error Section V states for this case, per axis ``x``, ``y`` [mm]."""
        return paper.STATED_ERRORS_MM[self.name]


CASES = (
    Case("circle", "Case I", "case1_circle.toml", "eqs. 19-20"),
    Case("eight", "Case II", "case2_eight.toml", "eqs. 21-22"),
    Case("knot", "Case III", "case3_knot.toml", "eqs. 23-24"),
)
PLANES = ("horizontal", "vertical")
GAIN_SETS = ("paper", "tuned")
# The paper's method first (Fig. 8 in continuous time), then the 10 kHz digital controller.
PI_MODES = ("continuous", "tustin")
# The name of the gains `results.select_paper_level_gains` picks from the continuous sweep.
PAPER_LEVEL = "paper-level"
# The Kp x Ki grid, run on every case with both PIs. Table III's (0.5, 0.01) and the tuned
# (300, 3e5) are on it. Ki runs past where the continuous PI first meets the stated errors on
# all three cases (between 6e5 and 1e6: its error falls as 1/Ki) to where the digital PI goes
# unstable (1e7 at Kp <= 300); Kp from Table III's to 1000, dense at 30-300, where the
# lowest-torque pair lies, and down to 10, below which the continuous loop is too lightly
# damped to meet them. At Kp = 2000 both PIs diverge at this step (the continuous one because
# RK4 at 1e-4 s no longer integrates the stiff loop), so the grid stops at 1000.
SWEEP_KP = (0.5, 10.0, 30.0, 100.0, 150.0, 300.0, 1000.0)  # [N s/m]
SWEEP_KI = (0.01, 1e4, 1e5, 3e5, 6e5, 1e6, 3e6, 1e7)  # [N/m]


def case_by_name(name: str) -> Case:
    """The case whose trajectory is ``name``."""
    for case in CASES:
        if case.name == name:
            return case
    raise KeyError(name)


@dataclass(frozen=True)
class CaseKey:
    """Which run of the table: a case in a plane with a gain set and a form of the PI.

    Attributes:
        case: The case's name (`Case.name`).
        plane: ``horizontal`` or ``vertical``.
        gain_set: ``paper`` (Table III) or ``tuned``.
        pi: ``continuous`` (the paper's method) or ``tustin`` (the digital PI), `PI_MODES`.
    """

    case: str
    plane: str
    gain_set: str
    pi: str

    def to_json(self) -> dict[str, Any]:
        """The key's fields, in order, as a record's leading values."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class SweepKey:
    """Which point of the Kp x Ki grid (horizontal plane, virtual-link controller).

    Attributes:
        case: The case's name.
        kp: Kp [N s/m].
        ki: Ki [N/m].
        pi: ``continuous`` or ``tustin`` (`PI_MODES`).
    """

    case: str
    kp: float
    ki: float
    pi: str

    def to_json(self) -> dict[str, Any]:
        """The key's fields, in order, as a record's leading values."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class DecompositionKey:
    """Which decomposition of the digital PI's error: a case (horizontal) with a gain set.

    Attributes:
        case: The case's name.
        gain_set: ``tuned``, or `PAPER_LEVEL` (the pair `results.select_paper_level_gains` picks).
    """

    case: str
    gain_set: str

    def to_json(self) -> dict[str, Any]:
        """The key's fields, in order, as a record's leading values."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def scenarios_dir() -> Path:
    """The folder holding the case files (`vlctrl.scenario.bundled.bundled_dir`)."""
    return bundled_dir()


@dataclass(frozen=True)
class ReproduceSettings:
    """What `reproduce` runs.

    Attributes:
        duration: Run length [s]; None keeps the case files' (5 s).
        window: Metric window [s]; None keeps the case files' ([1 s, end]).
        executor: `vlctrl.studies.sweep.run_many` executor.
        workers: Parallel workers (None: every core).
        figures: Write the figures of each case.
        animation: Also write each case's animation.gif (slow).
        sweep: Run the Kp x Ki grid.
        sweep_kp: The grid's Kp values [N s/m] (default `SWEEP_KP`).
        sweep_ki: The grid's Ki values [N/m] (default `SWEEP_KI`).
    """

    duration: float | None = None
    window: tuple[float, float | None] | None = None
    executor: str = "local"
    workers: int | None = None
    figures: bool = True
    animation: bool = False
    sweep: bool = True
    sweep_kp: tuple[float, ...] = SWEEP_KP
    sweep_ki: tuple[float, ...] = SWEEP_KI

    def __post_init__(self) -> None:
        for name in ("sweep_kp", "sweep_ki"):
            values = getattr(self, name)
            if not values or any(not (math.isfinite(v) and v >= 0) for v in values):
                raise ConfigError(f"{name} must be gains >= 0, got {values!r}")

    def resolved_workers(self) -> int:
        """The worker count actually used (every core when unset)."""
        return self.workers or os.cpu_count() or 1

    def to_json(self) -> dict[str, Any]:
        """The settings as ``analysis.json`` holds them (workers resolved)."""
        return {
            "duration_s": self.duration,
            "window_s": None if self.window is None else list(self.window),
            "executor": self.executor,
            "workers": self.resolved_workers(),
            "figures": self.figures,
            "animation": self.animation,
            "sweep": self.sweep,
            "sweep_kp": list(self.sweep_kp),
            "sweep_ki": list(self.sweep_ki),
        }


def case_scenario(
    case: Case,
    plane: str,
    gain_set: str,
    settings: ReproduceSettings,
    *,
    gains: Gains | None = None,
    pi: str | None = None,
    dt: float | None = None,
    controller: str | None = None,
    name: str | None = None,
) -> Scenario:
    """The case file's scenario with the plane, gains (a set or explicit) and overrides applied.

    Args:
        case: Which case file.
        plane: ``horizontal`` or ``vertical``.
        gain_set: A named gain set (used when ``gains`` is None, and in the default name).
        settings: Duration and window overrides.
        gains: Explicit gains instead of the named set.
        pi: ``continuous`` or ``tustin`` (None keeps the case file's, the digital PI).
        dt: Control step [s] instead of the case file's.
        controller: Another controller than the case file's.
        name: The scenario's name (default ``CASE-PLANE-GAINSET``, ``-PI`` appended if given).
    """
    base = load_scenario_file(scenarios_dir() / case.file)
    override: dict[str, Any] = {"arm": {"plane": plane}, "controller": {}, "sim": {}}
    if pi is not None:
        override["controller"]["pi"] = pi
    if gains is not None:
        override["controller"]["gains"] = {"kp": gains.kp, "ki": gains.ki, "name": gains.name}
    else:
        override["controller"]["gains"] = gain_set
    if controller is not None:
        override["controller"]["name"] = controller
    if settings.duration is not None:
        override["sim"]["duration"] = settings.duration
    if settings.window is not None:
        start, end = settings.window
        override["sim"]["window"] = [start] if end is None else [start, end]
    if dt is not None:
        override["sim"]["dt"] = dt
    merged = merge_mappings(base, override)
    if isinstance(base.get("controller", {}).get("gains"), str):
        merged["controller"]["gains"] = override["controller"]["gains"]
    default_name = f"{case.name}-{plane}-{gain_set}" + ("" if pi is None else f"-{pi}")
    merged["name"] = name or default_name
    return scenario_from_mapping(merged, source=f"{case.file} ({plane}, {gain_set})")
