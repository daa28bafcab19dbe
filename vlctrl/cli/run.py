"""``vlctrl run``: one closed-loop run, written to DIR/metrics.json with its scenario and model."""

from __future__ import annotations

import argparse
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from vlctrl.cli.scenario_args import add_scenario_arguments, scenario_from_args
from vlctrl.closed_loop import Recording, Sample, run_closed_loop
from vlctrl.config import Scenario, scenario_to_mapping
from vlctrl.metrics import Metrics, compute_metrics
from vlctrl.outputs import atomic_write_json, atomic_write_text, prepare_output_dir
from vlctrl.results import run_record
from vlctrl.runner import Prepared, prepare

__all__ = ["register"]

EXIT_DIVERGED = 3
PRODUCTS = ("metrics.json", "scenario.toml", "model.xml")


def register(subparsers: Any) -> None:
    """Add ``run`` to the CLI."""
    parser = subparsers.add_parser(
        "run",
        help="run one scenario and write its metrics",
        description="Run one closed-loop scenario (a scenario file and/or flags) and write "
        "DIR/metrics.json, DIR/scenario.toml (the resolved scenario, rerunnable) and "
        "DIR/model.xml (the MJCF that ran).",
    )
    add_scenario_arguments(parser)
    parser.add_argument(
        "--out", type=Path, metavar="DIR", help="output directory (default runs/NAME)"
    )
    parser.add_argument(
        "--force", action="store_true", help="overwrite the outputs of an earlier run in DIR"
    )
    parser.set_defaults(handler=handle)


@dataclass
class _FinalRecording:
    """Keeps the recording the loop finishes with, also when it raises."""

    every: int = 1 << 62
    recording: Recording | None = field(default=None)

    def record(self, sample: Sample) -> None:
        pass

    def finish(self, recording: Recording) -> None:
        self.recording = recording


def scenario_toml(scenario: Scenario) -> str:
    """The resolved scenario as TOML (``vlctrl run`` reads it back to the same run)."""
    text = tomli_w.dumps(scenario_to_mapping(scenario))
    tomllib.loads(text)  # what we write must read back
    return (
        "# Resolved scenario written by vlctrl run; `vlctrl run THIS_FILE` repeats the run.\n"
        + text
    )


def write_run(out: Path, prepared: Prepared, metrics: Metrics) -> dict[str, Any]:
    """Write metrics.json, scenario.toml and model.xml for a run; return the metrics record."""
    record = run_record(
        prepared.scenario,
        metrics,
        controller_parameters=prepared.controller.parameters(),
        trajectory_parameters=prepared.reference.parameters(),
    )
    atomic_write_text(out / "scenario.toml", scenario_toml(prepared.scenario))
    atomic_write_text(out / "model.xml", prepared.mjcf)
    atomic_write_json(out / "metrics.json", record)
    return record


def summary(prepared: Prepared, metrics: Metrics) -> str:
    """A few lines saying what ran and how it scored."""
    s = prepared.scenario
    gains = s.controller.gains
    lines = [
        f"{s.controller.name} on {s.trajectory.name}, {s.arm.links} links ({s.arm.plane} plane), "
        f"gains {gains.name} (kp={gains.kp:g}, ki={gains.ki:g}), {s.sim.duration:g} s at "
        f"dt={s.sim.dt:g} s ({s.sim.integrator})",
    ]
    if metrics.samples_in_window:
        mx, rms = metrics.max_abs_error_mm, metrics.rms_error_mm
        start, end = metrics.window_s
        lines.append(
            f"  tip error over [{start:g}, {end:g}] s: max |e| x {mx['x']:.4g} mm, "
            f"y {mx['y']:.4g} mm; RMS x {rms['x']:.4g} mm, y {rms['y']:.4g} mm"
        )
    else:
        lines.append("  tip error: no samples in the metric window")
    peak = ", ".join(f"{v:.3g}" for v in metrics.peak_torque_nm)
    lines.append(f"  peak torque {peak} N*m; wall time {metrics.wall_time_s:.2f} s")
    return "\n".join(lines)


def handle(args: argparse.Namespace) -> int:
    """Run the scenario the arguments describe."""
    scenario = scenario_from_args(args)
    out = args.out if args.out is not None else Path("runs") / scenario.name
    prepared = prepare(scenario)
    out = prepare_output_dir(out, force=args.force, products=PRODUCTS)
    final = _FinalRecording()
    try:
        run_closed_loop(
            prepared.model,
            prepared.controller,
            scenario.sim.steps,
            reference=prepared.reference,
            recorders=[final],
            substeps=scenario.sim.substeps,
        )
    finally:
        # Whatever happened, what was recorded is scored and written.
        if final.recording is not None:
            metrics = compute_metrics(
                final.recording,
                scenario.arm.lengths,
                prepared.reference,
                scenario.sim.resolved_window(),
            )
            write_run(out, prepared, metrics)
    print(summary(prepared, metrics))
    print(f"  wrote {out}/: {', '.join(PRODUCTS)}")
    if metrics.diverged:
        print(f"vlctrl run: the run diverged: {metrics.reason}", file=sys.stderr)
        return EXIT_DIVERGED
    return 0
