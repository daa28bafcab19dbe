"""Convergence check behind the default integrator and step (docs/integrator.md).

For every trajectory of the paper (circle, eight, knot), both gain sets
(paper, tuned) and three MuJoCo integrators, it runs the 3-link arm for 3 s at
the default control step and compares the error metrics (max-abs and RMS,
x and y, over [1, 3] s) against

- the same run with the MuJoCo step halved and the control step kept
  (``substeps = 2``): the physics' own discretisation error;
- the same run with both halved: what the controller's sampling period adds.

A configuration is converged when the first change is under 1 %. Prints a
table and writes bench/results/convergence.json.

    python bench/convergence.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.scenario.specs import Scenario, SimParams
from vlctrl.studies.sweep import run_many

TRAJECTORIES = ("circle", "eight", "knot")
GAIN_SETS = ("paper", "tuned")
INTEGRATORS = ("euler", "implicitfast", "rk4")
DURATION = 3.0
DT = SimParams().dt


def scenario(trajectory: str, gains: str, integrator: str, dt: float, substeps: int) -> Scenario:
    return scenario_from_mapping(
        {
            "name": f"{trajectory}-{gains}-{integrator}-{dt:g}-{substeps}",
            "trajectory": {"name": trajectory},
            "controller": {"gains": gains},
            "sim": {
                "duration": DURATION,
                "window": [1.0],
                "dt": dt,
                "substeps": substeps,
                "integrator": integrator,
            },
        }
    )


def metric_vector(record: dict[str, Any] | None) -> list[float]:
    if record is None or record["diverged"]:
        return [float("nan")] * 4
    return [record[key][axis] for key in ("max_abs_error_mm", "rms_error_mm") for axis in "xy"]


def relative_change(a: list[float], b: list[float]) -> float:
    return max(abs(y / x - 1.0) for x, y in zip(a, b, strict=True)) * 100.0


def main() -> int:
    cases = [(t, g, i) for t in TRAJECTORIES for g in GAIN_SETS for i in INTEGRATORS]
    variants = [(DT, 1), (DT, 2), (DT / 2, 1)]
    scenarios = [scenario(t, g, i, dt, s) for t, g, i in cases for dt, s in variants]
    results = run_many(scenarios)
    rows = []
    print(
        f"{'trajectory':10s} {'gains':6s} {'integrator':12s} {'RMS x [mm]':>11s} "
        f"{'RMS y [mm]':>11s} {'physics/2':>10s} {'control/2':>10s}"
    )
    for index, (trajectory, gains, integrator) in enumerate(cases):
        base, physics, control = (
            metric_vector(r.record) for r in results[3 * index : 3 * index + 3]
        )
        row = {
            "trajectory": trajectory,
            "gains": gains,
            "integrator": integrator,
            "dt_s": DT,
            "metrics_mm": base,
            "change_physics_step_halved_pct": relative_change(base, physics),
            "change_control_step_halved_pct": relative_change(base, control),
        }
        rows.append(row)
        print(
            f"{trajectory:10s} {gains:6s} {integrator:12s} {base[2]:11.4g} {base[3]:11.4g} "
            f"{row['change_physics_step_halved_pct']:9.3f}% "
            f"{row['change_control_step_halved_pct']:9.3f}%"
        )
    out = Path(__file__).parent / "results" / "convergence.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(
        json.dumps({"duration_s": DURATION, "window_s": [1.0, DURATION], "rows": rows}, indent=2)
        + "\n"
    )
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
