"""The gain-tuning procedure behind the "tuned" gain sets: a grid sweep under a torque budget.

The same rule for every controller, so that comparisons are fair:

1. Run the controller on the tuning scenario (the paper's 3-link arm,
   horizontal plane, circle of Case I, 3 s, scored over [1, 3] s) for every
   pair on the grid of its two main gains (`vlctrl.scenario.gains.GAIN_SPACES`: for
   the PI controllers Kp and Ki, Ki gridded as Ki/Kp, the integral corner
   frequency in rad/s; for resolved-rate the position and servo gains; for
   operational-space the task stiffness and damping ratio; for mink the
   servo's gain and stiffness).
2. A candidate is feasible if the run completes (no divergence) and its peak
   joint torque over the whole run, start-up transient included, stays within
   the budget (``torque_limit_nm``, 1 N*m by default, about 50 times what ideal
   tracking of the circle needs; in practice it caps the start-up spike,
   which for the tip-PI controllers is Kp * |v_ref(0)| * lever).
3. The score is the larger of the x and y RMS tip errors. Candidates are
   ranked by score, where scores within ``tie_tolerance`` (1 %) of each other
   count as equal and the lower peak torque ranks first (so that a
   rounding-level difference cannot pick a harsher controller). The first
   ranked candidate wins if it also survives both gains multiplied by
   ``gain_margin`` (2 by default, 6 dB), i.e. it is not on the edge of
   instability; otherwise the next one is tried.

Every run goes through `vlctrl.studies.sweep.run_many`. `vlctrl tune` runs this and
prints the table; the results are stored in `vlctrl.scenario.gains.TUNED_GAINS` and
tests/test_tuning.py re-runs it for the virtual-link controller to hold the
two together.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

from vlctrl.control.registry import check_controller
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.results.metrics import Metrics
from vlctrl.scenario.gains import GainSpace, gain_space
from vlctrl.scenario.specs import Gains, Scenario
from vlctrl.studies.sweep import SweepResult, run_many

__all__ = [
    "Candidate",
    "TuningResult",
    "TuningRule",
    "format_table",
    "tune",
]


@dataclass(frozen=True)
class TuningRule:
    """The tuning scenario and constraints (the grid is the controller's, `vlctrl.scenario.gains`).

    Attributes:
        trajectory: Tuning trajectory name.
        duration: Run length [s].
        window: Scoring window [s].
        torque_limit_nm: Peak-torque budget per joint [N*m].
        gain_margin: Factor both gains must tolerate without divergence.
        tie_tolerance: Relative score difference treated as a tie.
    """

    trajectory: str = "circle"
    duration: float = 3.0
    window: tuple[float, float] = (1.0, 3.0)
    torque_limit_nm: float = 1.0
    gain_margin: float = 2.0
    tie_tolerance: float = 0.01

    def scenario(self, controller: str) -> Scenario:
        """The tuning scenario for ``controller`` (gains to be filled in)."""
        return scenario_from_mapping(
            {
                "name": f"tune-{controller}",
                "trajectory": {"name": self.trajectory},
                "controller": {"name": controller, "gains": {"kp": 1.0, "ki": 1.0}},
                "sim": {"duration": self.duration, "window": list(self.window)},
            },
            imports_allowed=True,  # the controller a user asked to tune, by name or path
        )


@dataclass(frozen=True)
class Candidate:
    """One grid point and how it did."""

    gains: Gains
    metrics: Metrics

    @classmethod
    def from_sweep(cls, gains: Gains, result: SweepResult) -> Candidate:
        """The candidate ``result`` (from `run_many`) scored."""
        return cls(gains, Metrics.from_record(result.record, result.error))

    @property
    def completed(self) -> bool:
        """Whether the run ran to its end."""
        return self.metrics.status == "completed"

    @property
    def score_mm(self) -> float:
        """max(RMS x, RMS y) [mm]; infinite if the run did not complete."""
        if not self.completed:
            return math.inf
        values = list(self.metrics.rms_error_mm.values())
        return max(values) if all(math.isfinite(v) for v in values) else math.inf

    @property
    def peak_torque_nm(self) -> float:
        """Largest peak joint torque [N*m] (infinite if unknown)."""
        peaks = [v for v in self.metrics.peak_torque_nm if math.isfinite(v)]
        return max(peaks) if peaks else math.inf


@dataclass(frozen=True)
class TuningResult:
    """The sweep and its winner."""

    controller: str
    rule: TuningRule
    candidates: tuple[Candidate, ...]
    best: Candidate | None
    margin_checked: tuple[Candidate, ...] = field(default=())
    space: GainSpace | None = None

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
    space: GainSpace | None = None,
    executor: str = "local",
    workers: int | None = None,
) -> TuningResult:
    """Sweep ``controller``'s gain grid under ``rule`` and pick its tuned gains.

    Args:
        controller: Registered controller name, or ``MODULE:NAME`` of one that
            declares a ``gain_space`` (`vlctrl.control.plugins`).
        rule: The constraints (default `TuningRule()`).
        progress: Called with (done, total) as grid runs finish.
        base: Tuning scenario to use instead of ``rule.scenario(controller)``.
        space: Gain grid to use instead of the controller's (`vlctrl.scenario.gains.gain_space`).
        executor: `vlctrl.studies.sweep.run_many` executor.
        workers: `vlctrl.studies.sweep.run_many` workers.
    """
    rule = rule or TuningRule()
    # the caller's own choice: a MODULE:NAME is imported and its gain space declared
    check_controller(controller, imports_allowed=True)
    space = space or gain_space(controller)
    scenario = base or rule.scenario(controller)
    grid = [Gains(kp=a, ki=b, name="tuned") for a, b in space.grid()]
    results = run_many(
        [scenario.with_gains(g) for g in grid],
        executor=executor,
        workers=workers,
        progress=progress,
    )
    candidates = tuple(Candidate.from_sweep(g, r) for g, r in zip(grid, results, strict=True))
    result = TuningResult(controller, rule, candidates, None, space=space)
    ranked = _rank([c for c in candidates if result.feasible(c)], rule.tie_tolerance)
    checked: list[Candidate] = []
    batch = max(1, workers or 2)
    for start in range(0, len(ranked), batch):
        group = ranked[start : start + batch]
        stressed = [
            replace(c.gains, kp=c.gains.kp * rule.gain_margin, ki=c.gains.ki * rule.gain_margin)
            for c in group
        ]
        trials = run_many(
            [scenario.with_gains(g) for g in stressed], executor=executor, workers=workers
        )
        for candidate, gains, trial in zip(group, stressed, trials, strict=True):
            tried = Candidate.from_sweep(gains, trial)
            checked.append(tried)
            if tried.completed:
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
    space = result.space or gain_space(result.controller)
    rows: Sequence[Candidate] = sorted(result.candidates, key=lambda c: (c.score_mm, c.gains.kp))
    if top is not None:
        rows = rows[:top]
    lines = [
        f"| {space.first} [{space.first_unit}] | {space.second} [{space.second_unit}] | "
        "RMS x [mm] | RMS y [mm] | peak torque [N m] | feasible |",
        "|---:|---:|---:|---:|---:|:---|",
    ]
    for c in rows:
        rms = c.metrics.rms_error_mm
        if result.feasible(c):
            status = "yes"
        elif c.metrics.diverged:
            status = "diverged"
        elif not c.completed:
            status = f"failed: {c.metrics.reason}" if c.metrics.reason else "failed"
        else:
            status = "over torque budget"
        mark = " (chosen)" if result.best is not None and c.gains == result.best.gains else ""
        lines.append(
            f"| {c.gains.kp:g} | {c.gains.ki:g} | {rms['x']:.3g} | {rms['y']:.3g} | "
            f"{c.peak_torque_nm:.3g} | {status}{mark} |"
        )
    return "\n".join(lines)
