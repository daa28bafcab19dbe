"""The gain-tuning procedure behind the "tuned" gain sets: a grid sweep under a torque budget.

The same rule for every controller, so that comparisons are fair:

1. Run the controller on the tuning scenario (the paper's 3-link arm,
   horizontal plane, circle of Case I, 3 s, scored over [1, 3] s) for every
   pair on a log grid of its two gains (for the PI controllers Kp and Ki;
   Ki is gridded as Ki/Kp, the integral corner frequency in rad/s).
2. A candidate is feasible if the run completes (no divergence) and its peak
   joint torque over the whole run, start-up transient included, stays within
   the budget (``torque_limit_nm``, 1 N*m by default, about 50 times what ideal
   tracking of the circle needs; in practice it caps the start-up spike, which
   is Kp * |v_ref(0)| * lever).
3. The score is the larger of the x and y RMS tip errors. Candidates are
   ranked by score, where scores within ``tie_tolerance`` (1 %) of each other
   count as equal and the lower peak torque ranks first (so that a
   rounding-level difference cannot pick a harsher controller). The first
   ranked candidate wins if it also survives both gains multiplied by
   ``gain_margin`` (2 by default, 6 dB), i.e. it is not on the edge of
   instability; otherwise the next one is tried.

`vlctrl tune` runs this and prints the table; the result is stored in
`vlctrl.gains` and tests/test_tuning.py re-runs it to hold the two together.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

from vlctrl.config import Gains, Scenario, scenario_from_mapping
from vlctrl.metrics import Metrics
from vlctrl.runner import run_scenario

__all__ = ["Candidate", "TuningResult", "TuningRule", "tune"]


@dataclass(frozen=True)
class TuningRule:
    """The tuning scenario, grid and constraints.

    Attributes:
        trajectory: Tuning trajectory name.
        duration: Run length [s].
        window: Scoring window [s].
        torque_limit_nm: Peak-torque budget per joint [N*m].
        gain_margin: Factor both gains must tolerate without divergence.
        tie_tolerance: Relative score difference treated as a tie.
        kp_grid: Proportional gains tried [N*s/m].
        ki_over_kp_grid: Integral corner frequencies tried [rad/s].
    """

    trajectory: str = "circle"
    duration: float = 3.0
    window: tuple[float, float] = (1.0, 3.0)
    torque_limit_nm: float = 1.0
    gain_margin: float = 2.0
    tie_tolerance: float = 0.01
    kp_grid: tuple[float, ...] = (1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0)
    ki_over_kp_grid: tuple[float, ...] = (1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0)

    def scenario(self, controller: str) -> Scenario:
        """The tuning scenario for ``controller`` (gains to be filled in)."""
        return scenario_from_mapping(
            {
                "name": f"tune-{controller}",
                "trajectory": {"name": self.trajectory},
                "controller": {"name": controller},
                "sim": {"duration": self.duration, "window": list(self.window)},
            }
        )


@dataclass(frozen=True)
class Candidate:
    """One grid point and how it did."""

    gains: Gains
    metrics: Metrics

    @property
    def score_mm(self) -> float:
        """max(RMS x, RMS y) [mm]; infinite if the run diverged."""
        if self.metrics.diverged:
            return math.inf
        values = list(self.metrics.rms_error_mm.values())
        return max(values) if all(math.isfinite(v) for v in values) else math.inf

    @property
    def peak_torque_nm(self) -> float:
        """Largest peak joint torque [N*m]."""
        return max(self.metrics.peak_torque_nm)


@dataclass(frozen=True)
class TuningResult:
    """The sweep and its winner."""

    controller: str
    rule: TuningRule
    candidates: tuple[Candidate, ...]
    best: Candidate | None
    margin_checked: tuple[Candidate, ...] = field(default=())

    def feasible(self, candidate: Candidate) -> bool:
        """Whether ``candidate`` meets the rule's constraints."""
        return math.isfinite(candidate.score_mm) and (
            candidate.peak_torque_nm <= self.rule.torque_limit_nm
        )


def tune(
    controller: str,
    rule: TuningRule | None = None,
    *,
    progress: Callable[[int, int], None] | None = None,
    base: Scenario | None = None,
) -> TuningResult:
    """Sweep ``rule``'s grid for ``controller`` and pick its tuned gains."""
    rule = rule or TuningRule()
    scenario = base or rule.scenario(controller)
    grid = [(kp, kp * ratio) for kp in rule.kp_grid for ratio in rule.ki_over_kp_grid]
    candidates: list[Candidate] = []
    for i, (kp, ki) in enumerate(grid):
        gains = Gains(kp=kp, ki=ki, name="tuned")
        candidates.append(Candidate(gains, run_scenario(scenario.with_gains(gains)).metrics))
        if progress:
            progress(i + 1, len(grid))
    result = TuningResult(controller, rule, tuple(candidates), None)
    ranked = _rank([c for c in candidates if result.feasible(c)], rule.tie_tolerance)
    checked: list[Candidate] = []
    for candidate in ranked:
        stressed = replace(
            candidate.gains,
            kp=candidate.gains.kp * rule.gain_margin,
            ki=candidate.gains.ki * rule.gain_margin,
        )
        trial = Candidate(stressed, run_scenario(scenario.with_gains(stressed)).metrics)
        checked.append(trial)
        if not trial.metrics.diverged:
            return replace(result, best=candidate, margin_checked=tuple(checked))
    return replace(result, margin_checked=tuple(checked))


def _rank(candidates: list[Candidate], tolerance: float) -> list[Candidate]:
    """Best first: by score, ties (within ``tolerance``) broken by lower peak torque."""
    remaining = sorted(candidates, key=lambda c: c.score_mm)
    ranked: list[Candidate] = []
    while remaining:
        best = remaining[0].score_mm
        tied = [c for c in remaining if c.score_mm <= best * (1.0 + tolerance)]
        tied.sort(key=lambda c: (c.peak_torque_nm, c.score_mm))
        ranked.extend(tied)
        remaining = [c for c in remaining if all(c is not t for t in tied)]
    return ranked


def format_table(result: TuningResult, *, top: int | None = None) -> str:
    """The sweep as a Markdown table, best first."""
    rows: Sequence[Candidate] = sorted(result.candidates, key=lambda c: (c.score_mm, c.gains.kp))
    if top is not None:
        rows = rows[:top]
    lines = [
        "| Kp [N s/m] | Ki [N/m] | RMS x [mm] | RMS y [mm] | peak torque [N m] | feasible |",
        "|---:|---:|---:|---:|---:|:---|",
    ]
    for c in rows:
        rms = c.metrics.rms_error_mm
        status = (
            "yes"
            if result.feasible(c)
            else ("diverged" if c.metrics.diverged else "over torque budget")
        )
        mark = " (chosen)" if result.best is not None and c.gains == result.best.gains else ""
        lines.append(
            f"| {c.gains.kp:g} | {c.gains.ki:g} | {rms['x']:.3g} | {rms['y']:.3g} | "
            f"{c.peak_torque_nm:.3g} | {status}{mark} |"
        )
    return "\n".join(lines)
