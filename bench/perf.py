"""How fast vlctrl steps: closed loop vs bare MuJoCo, logging, batches, N links, the reference.

One run measures, on the paper's 3-link arm (Table III, horizontal plane,
dt = 1e-4 s, the default RK4 integrator unless a row says otherwise):

- ``bare``: a Python loop of ``mujoco.mj_step`` on the arm's model [us/step],
  and MuJoCo's own loop in C (``mj_step(model, data, nstep)``) for scale;
- ``closed loop``: `vlctrl.sim.loop.run_closed_loop` with the virtual-link
  controller (the compiled loop, what ``vlctrl run`` uses), its wall time
  over its steps [us/step], and its ratio to ``bare`` (goal <= 1.0);
- ``+ MCAP log``: the same run with `vlctrl.results.mcap.McapRecorder` at the
  default rate, recorder construction to finished file, and its ratio to the
  run without it;
- ``numpy path``: the same run with ``compiled=False`` (the readable numpy law
  around ``mj_step``; what controllers without a compiled law cost);
- ``batched``: `vlctrl.sim.batch.run_batch` on ``--arms`` arms (each its own
  gains) on both threads, controlled arm-steps per second of its loop, and
  ``bare batched``: the same combined models stepped by ``mj_step`` alone on
  as many threads (goal: the controlled batch at >= 0.85 of it), straight
  arms at rest as in earlier runs, and ``bare, moving``: the arms from their
  initial angles under a constant torque; for RK4 and for Euler (the same
  ratio measured chunk by chunk on one thread, with the controlled torques
  replayed as a third row: bench/batch_overhead.py);
- ``sweep``: `vlctrl.studies.sweep.run_many` of ``--sweep`` such scenarios on the
  local executor with as many workers, end to end (process pool, prepare,
  batches), in arm-steps per second and against running them one by one in
  the compiled loop (``closed loop`` above);
- ``variants``: the continuous PI (``pi = "continuous"``, the law at every
  RK4 stage through MuJoCo's control callback) and each condition (payload,
  noise, torque limit, delay, friction, push), single run [us/step] and
  batched, each as a ratio to the nominal digital run measured in turn;
- ``controller``: the virtual-link law's own cost per step for N = 3, 5, 10,
  20, 50 links, the compiled kernel (`vlctrl.control.kernels.tip_pi_step`, called in
  a numba loop) and the numpy law (`TipPIController.torques` for one
  arm);
- ``bond-graph reference``: `vlctrl.bondgraph_ref.simulate_reference`'s wall
  time for 2 s of the arm, both formulations.

Each figure is the median of ``--repeats`` repetitions (the bond-graph
reference, which takes seconds, of ``--reference-repeats``). The table is
printed and written, with the machine, the versions and the load average
before and after, to ``bench/results/perf.json`` (``--out``), which this
script owns and rewrites on every run; the same figures are appended as one
row (commit, date, machine, versions) to ``bench/results/history.jsonl``
(``--history``, see ``bench/history.py``). A row whose piece is missing
(MCAP logging, the bond-graph reference) says "not available".

    python bench/perf.py [--repeats 5] [--arms 256] [--quick] [--skip-reference] [--skip-variants]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import statistics
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numba
import numpy as np
from history import HISTORY, append_row, make_row
from history import machine as history_machine

from vlctrl.arm.model import initial_qpos, reset_to_initial
from vlctrl.control.pointers import call_law
from vlctrl.control.tip_pi import TipPIController
from vlctrl.pipeline.runs import run_batch
from vlctrl.pipeline.scenarios import scenario_from_mapping
from vlctrl.results.outputs import atomic_write_json
from vlctrl.results.records import versions
from vlctrl.scenario.specs import Conditions, Scenario
from vlctrl.sim.batch import combined_model
from vlctrl.sim.loop import run_closed_loop
from vlctrl.sim.runner import Prepared, prepare, run_prepared
from vlctrl.studies.sweep import run_many

RESULTS = Path(__file__).resolve().parent / "results" / "perf.json"
LINKS = (3, 5, 10, 20, 50)
NOT_AVAILABLE = "not available"


def scenario(
    duration: float, integrator: str = "rk4", links: int = 3, **controller: Any
) -> Scenario:
    """The paper's arm (or an N-link one of the same reach), scored from the middle of the run."""
    arm: dict[str, Any] = {}
    if links != 3:
        arm = {"links": links, "lengths": 0.132 / links, "masses": 0.3 / links}
    return scenario_from_mapping(
        {
            "name": "perf",
            "arm": arm,
            "sim": {"duration": duration, "integrator": integrator, "window": [duration / 2]},
            "controller": controller,
        },
        source="bench/perf.py",
    )


def median_of(repeats: int, measure: Callable[[], float]) -> float:
    """Median of ``repeats`` calls of ``measure``."""
    return statistics.median(measure() for _ in range(repeats))


def bare_us_per_step(prepared: Prepared) -> float:
    model = prepared.model
    data = mujoco.MjData(model)
    reset_to_initial(model, data)
    steps = prepared.scenario.sim.steps
    step = mujoco.mj_step
    start = time.perf_counter()
    for _ in range(steps):
        step(model, data)
    return (time.perf_counter() - start) / steps * 1e6


def bare_c_us_per_step(prepared: Prepared) -> float:
    """``mj_step(model, data, nstep)``: MuJoCo's own loop in C, no Python between steps."""
    model = prepared.model
    data = mujoco.MjData(model)
    reset_to_initial(model, data)
    steps = prepared.scenario.sim.steps
    start = time.perf_counter()
    mujoco.mj_step(model, data, steps)
    return (time.perf_counter() - start) / steps * 1e6


def closed_loop_us_per_step(prepared: Prepared, *, compiled: bool = True, steps: int = 0) -> float:
    steps = steps or prepared.scenario.sim.steps
    recording = run_prepared(prepared, compiled=compiled, steps=steps)
    if compiled and recording.loop != "compiled":
        raise RuntimeError("perf: the compiled loop did not run")
    return recording.wall_time_s / steps * 1e6


def logged_us_per_step(prepared: Prepared, folder: Path) -> float:
    """Recorder construction + loop + finished file, as `bench/logging_overhead.py` times it."""
    from vlctrl.results.mcap import DEFAULT_LOG_RATE_HZ, McapRecorder

    steps = prepared.scenario.sim.steps
    start = time.perf_counter()
    recorder = McapRecorder(folder / "perf.mcap", prepared, rate_hz=DEFAULT_LOG_RATE_HZ)
    run_closed_loop(
        prepared.model,
        prepared.controller,
        steps,
        reference=prepared.reference,
        recorders=[recorder],
    )
    return (time.perf_counter() - start) / steps * 1e6


def single_run_rows(prepared: Prepared, repeats: int) -> dict[str, float]:
    """The single-run rows [us/step] and their ratios, each row measured in turn per repetition.

    Measured in turn, every row of a repetition sees the same load on a
    shared machine; each ratio is the median of the repetitions' ratios.
    """
    closed_loop_us_per_step(prepared, steps=10)  # compile or load the loop from numba's cache
    samples: dict[str, list[float]] = {}
    try:
        from vlctrl.results.mcap import McapRecorder  # noqa: F401
    except ImportError:
        logging = False
    else:
        logging = True
    with tempfile.TemporaryDirectory() as folder:
        for _ in range(repeats):
            row = {
                "bare": bare_us_per_step(prepared),
                "bare_c": bare_c_us_per_step(prepared),
                "closed": closed_loop_us_per_step(prepared),
                "numpy": closed_loop_us_per_step(prepared, compiled=False, steps=2000),
            }
            if logging:
                row["logged"] = logged_us_per_step(prepared, Path(folder))
            row["closed_over_bare"] = row["closed"] / row["bare"]
            row["closed_over_bare_c"] = row["closed"] / row["bare_c"]
            row["numpy_over_bare"] = row["numpy"] / row["bare"]
            if logging:
                row["logged_over_closed"] = row["logged"] / row["closed"]
            for key, value in row.items():
                samples.setdefault(key, []).append(value)
    return {key: statistics.median(values) for key, values in samples.items()}


def batch_scenarios(
    arms: int, duration: float, integrator: str, **overrides: Any
) -> list[Prepared]:
    """``arms`` virtual-link runs of the paper's arm, each with its own gains.

    ``overrides``: ``pi`` for the controller, ``conditions`` for the run.
    """
    kp = np.geomspace(0.5, 300.0, arms)
    conditions = overrides.pop("conditions", {})
    out = []
    for k in kp:
        s = scenario(
            duration, integrator, gains={"kp": float(k), "ki": float(100 * k)}, **overrides
        )
        out.append(prepare(dataclasses.replace(s, conditions=Conditions(**conditions))))
    return out


# The conditions whose cost is measured (the bench's presets are chosen in vlctrl.studies.bench).
CONDITIONS: dict[str, dict[str, Any]] = {
    "payload": {"payload_kg": 0.1},
    "noise": {"noise_q_rad": 1e-5, "noise_qd_rad_s": 1e-3, "seed": 1},
    "torque-limit": {"torque_limit_nm": (0.5,)},
    "delay": {"delay_steps": 1},
    "friction": {"friction_nm": 1e-4},
    "push": {"tip_force_n": (0.1, 0.0), "tip_force_window_s": (0.1, 0.2)},
}


def variant_rows(duration: float, batch_duration: float, arms: int, threads: int, repeats: int
                 ) -> dict[str, dict[str, float]]:  # fmt: skip
    """The continuous PI and each condition against the nominal digital run, single and batched.

    Each variant is measured in turn with the nominal run in every repetition;
    the ratios are medians of the repetitions' ratios.
    """
    variants: dict[str, dict[str, Any]] = {"continuous PI": {"pi": "continuous"}}
    variants.update({name: {"conditions": c} for name, c in CONDITIONS.items()})
    nominal_single = prepare(scenario(duration))
    nominal_batch = batch_scenarios(arms, batch_duration, "rk4")
    out: dict[str, dict[str, float]] = {}
    for name, overrides in variants.items():
        conditions = overrides.get("conditions", {})
        pi = {k: v for k, v in overrides.items() if k == "pi"}
        base = scenario(duration, **pi)
        single = prepare(dataclasses.replace(base, conditions=Conditions(**conditions)))
        batch = batch_scenarios(arms, batch_duration, "rk4", **overrides)
        closed_loop_us_per_step(single, steps=10)
        run_batch(batch[:1])  # compile or load
        single_ratio, batch_ratio, us = [], [], []
        for _ in range(repeats):
            us.append(closed_loop_us_per_step(single))
            single_ratio.append(us[-1] / closed_loop_us_per_step(nominal_single))
            rate = batched_arm_steps_per_s(batch, threads, check=False)
            batch_ratio.append(batched_arm_steps_per_s(nominal_batch, threads) / rate)
        out[name] = {
            "us_per_step": statistics.median(us),
            "single_over_nominal": statistics.median(single_ratio),
            "batched_over_nominal": statistics.median(batch_ratio),
        }
    return out


def batched_arm_steps_per_s(prepared: list[Prepared], threads: int, check: bool = True) -> float:
    runs = run_batch(prepared, threads=threads)
    if any(run.loop != "compiled" for run in runs):
        raise RuntimeError("perf: the batch did not run compiled")
    if check and any(run.mode != "batched" or run.metrics.diverged for run in runs):
        raise RuntimeError("a perf batch diverged: the gains of batch_scenarios are wrong")
    loop = sum(run.metrics.wall_time_s for run in runs)  # each arm's share of the loop
    return len(prepared) * prepared[0].scenario.sim.steps / loop


MOVING_TORQUE_NM = 0.01  # on every joint of the "moving" bare batch (the arms spin up)


def bare_batched_arm_steps_per_s(
    prepared: list[Prepared], threads: int, *, moving: bool = False
) -> float:
    """The combined models of `run_batch`'s shards stepped by ``mj_step`` alone, one thread each.

    ``moving=False``: fresh MjData, i.e. every arm straight (all angles 0) and
    at rest, no torque; the row as earlier runs measured it. ``moving=True``:
    every arm from its scenario's initial angles, as the controlled batch
    starts, under `MOVING_TORQUE_NM` on every joint, so that the arms move as
    the controlled ones do (MuJoCo steps straight arms at rest measurably
    cheaper, see docs/performance.md).
    """
    parts = np.array_split(np.arange(len(prepared)), threads)
    models = [combined_model([prepared[b].mjcf for b in part]) for part in parts]
    datas = [mujoco.MjData(m) for m in models]
    if moving:
        for part, data in zip(parts, datas, strict=True):
            data.qpos[:] = np.concatenate([initial_qpos(prepared[b].model) for b in part])
            data.ctrl[:] = MOVING_TORQUE_NM
    steps = prepared[0].scenario.sim.steps

    def step(index: int) -> None:
        mujoco.mj_step(models[index], datas[index], steps)  # releases the GIL

    workers = [threading.Thread(target=step, args=(i,)) for i in range(threads)]
    start = time.perf_counter()
    for worker in workers:
        worker.start()
    for worker in workers:
        worker.join()
    return len(prepared) * steps / (time.perf_counter() - start)


def batch_rows(arms: list[Prepared], threads: int, repeats: int) -> dict[str, float]:
    """Controlled and bare batched throughput of ``arms`` [arm-steps/s], and their ratio.

    The two are measured in turn in each repetition, so that both see the
    same load on a shared machine; the ratio is the median of the ratios.
    """
    run_batch(arms[:1])  # compile or load the kernels
    controlled, bare, ratios, moving, moving_ratios = [], [], [], [], []
    for _ in range(repeats):
        controlled.append(batched_arm_steps_per_s(arms, threads))
        bare.append(bare_batched_arm_steps_per_s(arms, threads))
        moving.append(bare_batched_arm_steps_per_s(arms, threads, moving=True))
        ratios.append(controlled[-1] / bare[-1])
        moving_ratios.append(controlled[-1] / moving[-1])
    return {
        "controlled_arm_steps_per_s": statistics.median(controlled),
        "bare_arm_steps_per_s": statistics.median(bare),
        "controlled_over_bare": statistics.median(ratios),
        "bare_moving_arm_steps_per_s": statistics.median(moving),
        "controlled_over_bare_moving": statistics.median(moving_ratios),
    }


def sweep_arm_steps_per_s(scenarios: list[Scenario], workers: int) -> float:
    """`vlctrl.studies.sweep.run_many` on the local executor, end to end (pool, batches)."""
    start = time.perf_counter()
    results = run_many(scenarios, executor="local", workers=workers)
    elapsed = time.perf_counter() - start
    if any(r.record is None or r.record["diverged"] for r in results):
        raise RuntimeError("a perf sweep run failed or diverged")
    return sum(s.sim.steps for s in scenarios) / elapsed


@numba.njit  # not cached: the law is called through its address, as the loops call it
def _law_loop(kernel, arrays, calls):  # pragma: no cover - timing only
    params, state, v_ref, seen, tau, diag = arrays
    arguments = (
        params.ctypes.data, state.ctypes.data, v_ref.ctypes.data, seen.ctypes.data,
        tau.shape[0], tau.ctypes.data, diag.ctypes.data, diag.shape[0], 0, 0, 0,
    )  # fmt: skip
    for _ in range(calls):
        call_law(kernel, arguments)


def controller_costs(links: int, repeats: int) -> tuple[float, float]:
    """(compiled kernel, numpy law) cost of one virtual-link step for ``links`` links [us]."""
    prepared = prepare(scenario(0.01, links=links))
    controller = prepared.controller
    assert isinstance(controller, TipPIController)
    rng = np.random.default_rng(links)
    q, qd = rng.uniform(-0.5, 0.5, links), rng.normal(size=links)
    controller.reset(q, qd)
    law = controller.compiled()
    assert law is not None
    tau, diag, v_ref = np.zeros(links), np.zeros(law.diagnostics_size), np.array([0.1, 0.0])
    arrays = (law.params, law.state, v_ref, np.concatenate([q, qd]), tau, diag)
    calls = 100_000
    _law_loop(law.kernel, arrays, 1)

    def kernel() -> float:
        start = time.perf_counter()
        _law_loop(law.kernel, arrays, calls)
        return (time.perf_counter() - start) / calls * 1e6

    def numpy_law() -> float:
        controller.reset(q, qd)
        start = time.perf_counter()
        for k in range(1000):
            controller.torques(k * 1e-4, q, qd)
        return (time.perf_counter() - start) / 1000 * 1e6

    return median_of(repeats, kernel), median_of(repeats, numpy_law)


def reference_wall_times(repeats: int) -> dict[str, float | str]:
    try:
        from vlctrl.bondgraph_ref import simulate_reference
    except ImportError:
        return {"exact": NOT_AVAILABLE, "pads": NOT_AVAILABLE}
    two_seconds = scenario(2.0)
    out: dict[str, float | str] = {}
    for formulation in ("exact", "pads"):
        out[formulation] = median_of(
            repeats,
            lambda f=formulation: float(  # type: ignore[misc]
                simulate_reference(two_seconds, formulation=f).wall_time_s
            ),
        )
    return out


def machine() -> dict[str, Any]:
    """The machine (`history.machine`) and the versions that decide the figures."""
    return {
        **history_machine(),
        "python": platform.python_version(),
        "numba": numba.__version__,
        **versions(),
    }


def fmt(value: float | str, unit: str = "", digits: int = 2) -> str:
    if isinstance(value, str):
        return value
    return f"{value:.{digits}f}{unit}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="repetitions per figure (median)")
    parser.add_argument("--reference-repeats", type=int, default=1)
    parser.add_argument("--arms", type=int, default=256, help="arms in the batched rows")
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--sweep", type=int, default=64, help="scenarios in the sweep row")
    parser.add_argument("--quick", action="store_true", help="short runs, for a smoke test")
    parser.add_argument(
        "--skip-reference", action="store_true", help="leave out the bond-graph reference rows"
    )
    parser.add_argument(
        "--skip-variants",
        action="store_true",
        help="leave out the continuous-PI and conditions rows (most of the run's time)",
    )
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument(
        "--history", type=Path, default=HISTORY, help="the file the run's row is appended to"
    )
    args = parser.parse_args()
    repeats = max(1, args.repeats)
    duration = 0.2 if args.quick else 2.0
    load_before = os.getloadavg()

    single = prepare(scenario(duration))
    single_rows = single_run_rows(single, repeats)
    bare, closed = single_rows["bare"], single_rows["closed"]
    logged = single_rows.get("logged", NOT_AVAILABLE)

    batched: dict[str, dict[str, float]] = {}
    batch_duration = 0.2 if args.quick else 1.0
    for integrator in ("rk4", "euler"):
        batched[integrator] = batch_rows(
            batch_scenarios(args.arms, batch_duration, integrator), args.threads, repeats
        )

    sweep = [p.scenario for p in batch_scenarios(args.sweep, batch_duration, "rk4")]
    sweep_rates, sweep_ratios = [], []
    for _ in range(repeats):  # against a one-by-one run measured in turn, as above
        sweep_rates.append(sweep_arm_steps_per_s(sweep, args.threads))
        one_by_one = closed_loop_us_per_step(single)
        sweep_ratios.append(sweep_rates[-1] * one_by_one * 1e-6)

    variants = (
        {}
        if args.skip_variants
        else variant_rows(duration, batch_duration, args.arms, args.threads, repeats)
    )
    costs = {n: controller_costs(n, repeats) for n in LINKS}
    reference = (
        {"exact": "skipped", "pads": "skipped"}
        if args.skip_reference
        else reference_wall_times(max(1, args.reference_repeats))
    )
    load_after = os.getloadavg()

    logging_ratio = single_rows.get("logged_over_closed", NOT_AVAILABLE)
    result: dict[str, Any] = {
        "machine": machine(),
        "load_average_before": list(load_before),
        "load_average_after": list(load_after),
        "repeats": repeats,
        "quick": args.quick,
        "single_run": {"links": 3, "integrator": "rk4", "dt_s": 1e-4, "duration_s": duration},
        "bare_us_per_step": bare,
        "closed_loop_us_per_step": closed,
        "closed_loop_over_bare": single_rows["closed_over_bare"],
        "bare_c_loop_us_per_step": single_rows["bare_c"],
        "closed_loop_over_bare_c_loop": single_rows["closed_over_bare_c"],
        "logged_us_per_step": logged,
        "logging_over_no_logging": logging_ratio,
        "numpy_path_us_per_step": single_rows["numpy"],
        "numpy_path_over_bare": single_rows["numpy_over_bare"],
        "batch": {"arms": args.arms, "threads": args.threads, "duration_s": batch_duration},
        "batched_arm_steps_per_s": batched["rk4"]["controlled_arm_steps_per_s"],
        "batched_over_bare_batched": batched["rk4"]["controlled_over_bare"],
        "batched_by_integrator": batched,
        "sweep": {"scenarios": args.sweep, "workers": args.threads, "duration_s": batch_duration},
        "sweep_arm_steps_per_s": statistics.median(sweep_rates),
        "sweep_over_one_by_one": statistics.median(sweep_ratios),
        "variants": variants,
        "controller_us_per_step_by_links": {str(n): costs[n][0] for n in LINKS},
        "numpy_controller_us_per_step_by_links": {str(n): costs[n][1] for n in LINKS},
        "reference_wall_time_s_for_2s": reference,
    }
    atomic_write_json(args.out, result)
    figures = {key: value for key, value in result.items() if key != "machine"}
    append_row(make_row("bench/perf.py", figures), args.history)
    print_table(result)
    print(f"\nwritten to {args.out}; a row appended to {args.history}")


def print_table(r: dict[str, Any]) -> None:
    m = r["machine"]
    print(f"vlctrl perf: {m['cpu']}, {m['cores']} cores, mujoco {m['mujoco']}, numpy {m['numpy']}")
    print(
        f"load average before {r['load_average_before'][0]:.2f}, "
        f"after {r['load_average_after'][0]:.2f}; medians of {r['repeats']}"
    )
    print("\n3-link arm, RK4, dt 1e-4 s               us/step   ratio")
    print(f"  bare mj_step loop (Python)            {r['bare_us_per_step']:8.2f}   1.00")
    print(
        f"  bare mj_step(m, d, nstep) (C loop)    {r['bare_c_loop_us_per_step']:8.2f}"
        f"   {r['bare_c_loop_us_per_step'] / r['bare_us_per_step']:.2f}"
    )
    print(
        f"  closed loop, virtual-link (compiled)  {r['closed_loop_us_per_step']:8.2f}"
        f"   {r['closed_loop_over_bare']:.2f} x bare (goal <= 1.0), "
        f"{r['closed_loop_over_bare_c_loop']:.2f} x the C loop"
    )
    logged, ratio = r["logged_us_per_step"], r["logging_over_no_logging"]
    print(
        f"  + MCAP log at the default rate        {fmt(logged):>8}   "
        f"{fmt(ratio)}{' x no logging' if isinstance(ratio, float) else ''}"
    )
    print(
        f"  numpy path (compiled=False)           {r['numpy_path_us_per_step']:8.1f}"
        f"   {r['numpy_path_over_bare']:.1f} x bare"
    )
    b = r["batch"]
    print(f"\nbatched: {b['arms']} arms on {b['threads']} threads   arm-steps/s   ratio to bare")
    for integrator, row in r["batched_by_integrator"].items():
        print(
            f"  {integrator:5s} controlled (virtual-link)   "
            f"{row['controlled_arm_steps_per_s']:11.3g}"
            f"   {row['controlled_over_bare']:.2f} (goal >= 0.85), "
            f"{row['controlled_over_bare_moving']:.2f} of the moving arms"
        )
        print(f"  {integrator:5s} bare batched physics       {row['bare_arm_steps_per_s']:11.3g}")
        moving = row["bare_moving_arm_steps_per_s"]
        print(f"  {integrator:5s} bare, the arms moving      {moving:11.3g}")
    w = r["sweep"]
    print(
        f"\nsweep: run_many of {w['scenarios']} RK4 scenarios, local executor, "
        f"{w['workers']} workers: {r['sweep_arm_steps_per_s']:.3g} arm-steps/s, "
        f"{r['sweep_over_one_by_one']:.1f} x one by one"
    )
    print("\nvariants (virtual-link)       us/step   single x nominal   batched x nominal")
    if not r["variants"]:
        print("  skipped (--skip-variants)")
    for name, row in r["variants"].items():
        print(
            f"  {name:26s} {row['us_per_step']:8.2f}   {row['single_over_nominal']:16.2f}"
            f"   {row['batched_over_nominal']:17.2f}"
        )
    print("\ncontroller's own cost   links:" + "".join(f"{n:>8}" for n in LINKS))
    compiled = r["controller_us_per_step_by_links"]
    numpy_law = r["numpy_controller_us_per_step_by_links"]
    print("  compiled kernel [us]        " + "".join(f"{compiled[str(n)]:8.3f}" for n in LINKS))
    print("  numpy law [us]              " + "".join(f"{numpy_law[str(n)]:8.1f}" for n in LINKS))
    ref = r["reference_wall_time_s_for_2s"]
    print("\nbond-graph reference, 2 s of the 3-link arm: wall time")
    for formulation in ("exact", "pads"):
        print(f"  {formulation:5s} {fmt(ref[formulation], ' s')}")


if __name__ == "__main__":
    main()
