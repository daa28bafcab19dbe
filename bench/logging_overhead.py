"""What the MCAP log costs, and how closely `vlctrl inspect` recovers a run's metrics from it.

Part 1, overhead: the paper's case I (5 s, Table III gains, the compiled loop)
is run without a recorder and with `McapRecorder` at several log rates; each
timing is the best of ``--repeats`` runs of recorder construction + the closed
loop + the recorder's finish (the file fully written). Prints the ratio to the
run without logging and the file size. The goal behind the default rate: under
1.5x and under 20 MB for a 5 s run.

Part 2, agreement: the paper's three cases with both gain sets, logged at the
default rate; the tip-error metrics `vlctrl inspect` recomputes from /tip alone
against the run's own (every control step). The log holds every ``stride``-th
step of the same run, so max |e| from the log can only be lower and RMS is a
subsample estimate.

    python bench/logging_overhead.py [--repeats 3] [--rates 100,200,500,1000]
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.results.log_reader import read_log
from vlctrl.results.mcap import DEFAULT_LOG_RATE_HZ, McapRecorder
from vlctrl.results.metrics import compute_metrics
from vlctrl.scenario.loading import load_scenario_file
from vlctrl.scenario.specs import Scenario
from vlctrl.sim.loop import run_closed_loop
from vlctrl.sim.runner import Prepared, prepare

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
CASES = ("case1_circle", "case2_eight", "case3_knot")


def case(name: str, gains: str = "paper") -> Scenario:
    data = load_scenario_file(SCENARIOS / f"{name}.toml")
    data["controller"]["gains"] = gains
    return scenario_from_mapping(data, source=name)


def timed_run(prepared: Prepared, path: Path | None, rate_hz: float) -> float:
    """Wall time [s] of one run, with the log (construction to finished file) if ``path``."""
    start = time.perf_counter()
    recorders = [McapRecorder(path, prepared, rate_hz=rate_hz)] if path is not None else []
    run_closed_loop(
        prepared.model,
        prepared.controller,
        prepared.scenario.sim.steps,
        reference=prepared.reference,
        recorders=recorders,
        substeps=prepared.scenario.sim.substeps,
    )
    return time.perf_counter() - start


def overhead(rates: list[float], repeats: int, folder: Path) -> None:
    prepared = prepare(case("case1_circle"))
    timed_run(prepared, None, 1.0)  # warm-up: numba cache, first allocations
    base = min(timed_run(prepared, None, 1.0) for _ in range(repeats))
    print(f"case I, {prepared.scenario.sim.duration:g} s, paper gains, compiled loop")
    print(f"  no log: {base:.3f} s (best of {repeats})")
    print("  rate [Hz]  stride  time [s]  ratio  file [MB]  messages")
    for rate in rates:
        path = folder / f"overhead-{rate:g}.mcap"
        best = min(timed_run(prepared, path, rate) for _ in range(repeats))
        log = read_log(path)
        marker = "  <- default" if rate == DEFAULT_LOG_RATE_HZ else ""
        stride = round(1 / (rate * prepared.scenario.sim.dt))
        print(
            f"  {rate:9g}  {stride:6d}  {best:8.3f}  {best / base:5.2f}  "
            f"{path.stat().st_size / 1e6:9.2f}  {log.messages:8d}{marker}"
        )


def _relative(a: float, b: float) -> float:
    return abs(a - b) / abs(b) if b else math.nan


def agreement(folder: Path) -> None:
    print(f"\nmetrics from /tip at {DEFAULT_LOG_RATE_HZ:g} Hz vs the run's own (every step)")
    print("  case          gains  metric       axis  run [mm]     log [mm]     rel. diff")
    worst = {"max_abs": 0.0, "rms": 0.0}
    for name in CASES:
        for gains in ("paper", "tuned"):
            prepared = prepare(case(name, gains))
            path = folder / f"{name}-{gains}.mcap"
            recorder = McapRecorder(path, prepared, rate_hz=DEFAULT_LOG_RATE_HZ)
            recording = run_closed_loop(
                prepared.model,
                prepared.controller,
                prepared.scenario.sim.steps,
                reference=prepared.reference,
                recorders=[recorder],
            )
            sim = prepared.scenario.sim
            run = compute_metrics(
                recording, prepared.scenario.arm.lengths, prepared.reference, sim.resolved_window()
            )
            logged = read_log(path).metrics()
            assert logged is not None
            for metric, key in (("max_abs", "max_abs_error_mm"), ("rms", "rms_error_mm")):
                for axis in ("x", "y"):
                    a, b = getattr(logged, key)[axis], getattr(run, key)[axis]
                    rel = _relative(a, b)
                    worst[metric] = max(worst[metric], rel)
                    print(
                        f"  {name:13s} {gains:6s} {metric:11s}  {axis}     {b:<12.6g} "
                        f"{a:<12.6g} {rel:.2e}"
                    )
    print(f"  worst relative difference: max |e| {worst['max_abs']:.2e}, RMS {worst['rms']:.2e}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rates", default="100,200,500,1000", help="log rates in Hz")
    parser.add_argument("--no-agreement", action="store_true", help="skip part 2")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        overhead([float(r) for r in args.rates.split(",")], args.repeats, Path(folder))
        if not args.no_agreement:
            agreement(Path(folder))


if __name__ == "__main__":
    main()
