"""What the controller costs a batch, against the physics it steps, on one thread.

`bench/perf.py`'s batched rows time the controlled batch and the bare physics
one after the other, about 10 s each, on every core. On a shared virtual
machine the machine's speed moves between the two by more than the difference
being measured. This script times one shard (the arms `run_batch` gives one
thread) in the CPU time of its thread, chunk by chunk (`CHUNK_STEPS` steps),
three things in turn within every chunk, so that all three see the same
machine:

- ``controlled``: the shard's chunk as a batch runs it (`_Shard.run_chunk`:
  the compiled loop of law and ``mj_step``, then the scores);
- ``rest``: the same combined model from fresh MjData, every arm straight and
  at rest, stepped by ``mj_step(m, d, rows)``: `bench/perf.py`'s bare row
  (its goal: controlled at >= 0.85 of it);
- ``replay``: the same combined model from the same initial state, stepped by
  ``mj_step`` with the torques the controlled chunk applied, row by row: the
  controlled batch's own physics without the controller (it ends in the same
  joint angles bit for bit, which the script checks). It is a Python loop of
  ``mj_step`` calls; the call costs about 1 us a row, i.e. under 0.01 us per
  arm-step of 128 arms, so it makes the replay look that much slower.

After them, once per run and not interleaved, ``no physics``: a second shard
of the same arms runs the same chunks with MuJoCo's step switched off (no
substeps), i.e. the controller's own cost in the batch: the compiled law, the
records and the scores, with the arms held where they start.

Prints each one's CPU time per arm-step and the ratios of each run:
rest / controlled (perf.py's ratio), replay / controlled (what the law, the
records and the scores cost) and rest / replay (what tracking the reference
costs MuJoCo itself over straight arms at rest). Writes them to
``bench/results/batch_overhead.json`` (``--out``) and appends one row to
``bench/results/history.jsonl`` (``--history``, see ``bench/history.py``).

    python bench/batch_overhead.py [--arms 128] [--duration 1.0] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from history import HISTORY, append_row, make_row
from perf import batch_scenarios, machine

from vlctrl.arm.model import initial_qpos
from vlctrl.results.metrics import CHUNK_STEPS
from vlctrl.results.outputs import atomic_write_json
from vlctrl.sim.batch import _Shard
from vlctrl.sim.loop import capture_mujoco_warnings

RESULTS = Path(__file__).resolve().parent / "results" / "batch_overhead.json"


def one_run(arms: int, duration: float) -> dict[str, float]:
    """CPU time per arm-step [us] of the three and of the shard without physics, in one run."""
    prepared = batch_scenarios(arms, duration, "rk4")
    shard = _fresh_shard(prepared)
    model = shard.model
    rest = mujoco.MjData(model)
    replay = mujoco.MjData(model)
    replay.qpos[:] = np.concatenate([initial_qpos(p.model) for p in prepared])
    mujoco.mj_forward(model, replay)
    spent = {"controlled": 0.0, "rest": 0.0, "replay": 0.0}
    with capture_mujoco_warnings():
        shard.warm_up()
        for first in range(0, shard.steps, CHUNK_STEPS):
            rows = min(CHUNK_STEPS, shard.steps - first)
            start = time.thread_time()
            shard.run_chunk(first)
            spent["controlled"] += time.thread_time() - start
            start = time.thread_time()
            mujoco.mj_step(model, rest, rows)
            spent["rest"] += time.thread_time() - start
            torques = np.ascontiguousarray(shard.tau_rec[:, :rows].transpose(1, 0, 2))
            start = time.thread_time()
            for row in torques.reshape(rows, -1):
                replay.ctrl[:] = row
                mujoco.mj_step(model, replay)
            spent["replay"] += time.thread_time() - start
    if not shard.arms.active.all() or not np.array_equal(replay.qpos, shard.data.qpos):
        raise RuntimeError("batch_overhead: the replay did not step the controlled arms' physics")
    spent["no_physics"] = _without_physics(prepared)
    arm_steps = arms * shard.steps
    return {key: value / arm_steps * 1e6 for key, value in spent.items()}


def _fresh_shard(prepared: list[Any]) -> _Shard:
    """A shard of ``prepared`` with compiled laws, every controller reset to the arm's start."""
    for p in prepared:
        p.controller.reset(initial_qpos(p.model), np.zeros(p.model.nv))
    laws = [law for law in (p.controller.compiled() for p in prepared) if law is not None]
    if len(laws) < len(prepared):
        raise RuntimeError("batch_overhead: the virtual-link controller has no compiled law")
    return _Shard(prepared, laws)


def _without_physics(prepared: list[Any]) -> float:
    """CPU time [s] of every chunk of a shard of ``prepared`` with no MuJoCo step in its rows."""
    shard = _fresh_shard(prepared)
    shard.arms.substeps = 0  # the loop's rows then run the law, the records and nothing else
    with capture_mujoco_warnings():
        shard.warm_up()
        start = time.thread_time()
        for first in range(0, shard.steps, CHUNK_STEPS):
            shard.run_chunk(first)
        return time.thread_time() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arms", type=int, default=128, help="arms in the shard")
    parser.add_argument("--duration", type=float, default=1.0, help="simulated time per run [s]")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument(
        "--history", type=Path, default=HISTORY, help="the file the run's row is appended to"
    )
    args = parser.parse_args()
    runs = [one_run(args.arms, args.duration) for _ in range(args.repeats)]
    ratios: dict[str, list[float]] = {
        "rest_over_controlled": [r["rest"] / r["controlled"] for r in runs],
        "replay_over_controlled": [r["replay"] / r["controlled"] for r in runs],
        "rest_over_replay": [r["rest"] / r["replay"] for r in runs],
    }
    result: dict[str, Any] = {
        "machine": machine(),
        "arms": args.arms,
        "duration_s": args.duration,
        "repeats": args.repeats,
        "us_per_arm_step": runs,
        "median": {key: statistics.median(values) for key, values in ratios.items()},
        "median_no_physics_us": statistics.median(r["no_physics"] for r in runs),
    }
    print(f"one shard of {args.arms} RK4 arms, {args.duration:g} s, CPU time [us per arm-step]")
    print("  controlled    rest  replay   rest/ctl  replay/ctl  rest/replay   no physics")
    for r in runs:
        print(
            f"  {r['controlled']:10.3f} {r['rest']:7.3f} {r['replay']:7.3f}"
            f"   {r['rest'] / r['controlled']:8.3f}  {r['replay'] / r['controlled']:10.3f}"
            f"  {r['rest'] / r['replay']:11.3f}   {r['no_physics']:10.3f}"
        )
    m = result["median"]
    print(
        f"  median of the runs' ratios: rest/ctl {m['rest_over_controlled']:.3f} (goal >= 0.85), "
        f"replay/ctl {m['replay_over_controlled']:.3f}, rest/replay {m['rest_over_replay']:.3f}, "
        f"no physics {result['median_no_physics_us']:.3f} us"
    )
    atomic_write_json(args.out, result)
    figures = {key: value for key, value in result.items() if key != "machine"}
    append_row(make_row("bench/batch_overhead.py", figures), args.history)
    print(f"wrote {args.out}; a row appended to {args.history}")


if __name__ == "__main__":
    main()
