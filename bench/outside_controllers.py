"""How fast a controller written outside vlctrl runs: the numpy path, stacked batches, compiled.

On the paper's 3-link arm (Case I circle, RK4, dt = 1e-4 s), per control step:

- ``built-in, compiled``: ``vlctrl.run`` of the virtual-link controller (its
  compiled law and ``mj_step`` in numba, what ``vlctrl run`` does);
- ``built-in, numpy path``: the same with ``compiled=False`` (its numpy law);
- ``outside, numpy path``: examples/my_controller.py's ``MyController`` (a tip
  PD through J^T in a dozen numpy calls), which has no compiled law;
- ``outside, on TipPIController``: a factory outside vlctrl that builds a
  `vlctrl.control.tip_pi.TipPIController` with a built-in `TorqueMap`, and so
  runs compiled;
- ``batch of B``: `vlctrl.sim.batch.run_batch` of B such scenarios (gains
  differ), per arm-step: MyController asked arm by arm, the same stacked
  (``MyController.stack``, one call a step for every arm), and the built-in
  compiled law, each on one thread;
- ``environment``: one ``vlctrl/ArmTracking-v0`` step (zero torque), and one
  driven by the numpy virtual-link law on its observation.

Both the process's CPU time and the wall time are measured (medians of
``--repeats``), since the machine may be shared: the CPU time per step is the
figure to compare. Prints a table and writes ``bench/results/outside_controllers.json``.

    python bench/outside_controllers.py [--repeats 3] [--steps 5000] [--arms 32]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import vlctrl
from vlctrl.control.base import ControllerContext
from vlctrl.control.pi import tip_pi_for
from vlctrl.control.tip_pi import JacobianTransposeMap, TipPIController
from vlctrl.pipeline.runs import run_batch
from vlctrl.sim.runner import prepare

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "examples"))
from my_controller import MyController  # noqa: E402


def on_tip_pi(context: ControllerContext) -> TipPIController:
    """An outside controller built on the tip PI with a built-in map: it runs compiled."""
    map_ = JacobianTransposeMap(context.arm.lengths)
    return TipPIController(
        "my-tip-pi", map_, context.reference, tip_pi_for(context.spec, context.dt)
    )


def timed(fn: Callable[[], Any], repeats: int) -> tuple[float, float]:
    """Median CPU and wall seconds of ``fn()``."""
    cpu, wall = [], []
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return statistics.median(cpu), statistics.median(wall)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--arms", type=int, default=32)
    parser.add_argument("--out", type=Path, default=HERE / "results" / "outside_controllers.json")
    args = parser.parse_args()
    duration = args.steps * 1e-4
    base = vlctrl.load_scenario(duration=duration, window=0.0, gains="tuned")
    mine = vlctrl.load_scenario(base, controller="my_controller:MyController")
    assert mine.controller.gains.kp == 1e5  # its own tuned set
    vlctrl.run(base)  # compile (or load numba's cache) before timing
    rows: list[tuple[str, float, float, str]] = []
    load_before = os.getloadavg()[0]

    def single(name: str, fn: Callable[[], Any], note: str = "") -> None:
        cpu, wall = timed(fn, args.repeats)
        rows.append((name, 1e6 * cpu / args.steps, 1e6 * wall / args.steps, note))

    single("built-in virtual-link, compiled", lambda: vlctrl.run(base))
    single("built-in virtual-link, numpy path", lambda: vlctrl.run(base, compiled=False))
    single("outside MyController, numpy path", lambda: vlctrl.run(mine))
    single("outside, on TipPIController (J^T map)", lambda: vlctrl.run(base, controller=on_tip_pi))

    def batch(scenarios: list[vlctrl.Scenario], stacked: bool) -> Callable[[], Any]:
        def go() -> None:
            prepared = [prepare(s) for s in scenarios]
            if not stacked:  # hide the classmethod: the batch then asks arm by arm
                stack = MyController.__dict__["stack"]
                del MyController.stack
                try:
                    run_batch(prepared)
                finally:
                    MyController.stack = stack  # type: ignore[method-assign]
            else:
                run_batch(prepared)

        return go

    gains = np.geomspace(3e4, 1e5, args.arms)
    outside = [vlctrl.load_scenario(mine, kp=float(k), ki=30.0) for k in gains]
    built_in = [vlctrl.load_scenario(base, kp=float(k) / 300, ki=3e5) for k in gains]
    arm_steps = args.steps * args.arms
    for name, scenarios, stacked in (
        (f"batch of {args.arms}: MyController arm by arm", outside, False),
        (f"batch of {args.arms}: MyController.stack", outside, True),
        (f"batch of {args.arms}: built-in, compiled", built_in, True),
    ):
        cpu, wall = timed(batch(scenarios, stacked), args.repeats)
        rows.append((name, 1e6 * cpu / arm_steps, 1e6 * wall / arm_steps, "per arm-step"))

    import gymnasium

    from vlctrl.envs import ENV_ID

    def episode(policy: str) -> Callable[[], Any]:
        def go() -> None:
            env = gymnasium.make(ENV_ID, scenario=base).unwrapped
            controller = vlctrl.make_controller(base)
            observation, info = env.reset()
            controller.reset(info["q"], info["qd"])
            zero = np.zeros(3)
            for _ in range(args.steps):
                if policy == "zero":
                    tau = zero
                else:
                    parts = env.split_observation(observation)  # type: ignore[attr-defined]
                    tau = controller.torques(info["t"], parts["q"], parts["qd"])
                observation, _, _, _, info = env.step(tau)

        return go

    single("environment step, zero torque", episode("zero"))
    single("environment step + numpy virtual-link", episode("controller"))
    load_after = os.getloadavg()[0]
    width = max(len(r[0]) for r in rows)
    print(f"{'what':{width}s}  CPU us/step  wall us/step")
    for name, cpu, wall, note in rows:
        print(f"{name:{width}s}  {cpu:11.2f}  {wall:12.2f}  {note}")
    print(f"load average {load_before:.2f} before, {load_after:.2f} after")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "steps": args.steps,
                "arms": args.arms,
                "repeats": args.repeats,
                "load_average": [load_before, load_after],
                "rows": [
                    {"what": n, "cpu_us_per_step": c, "wall_us_per_step": w, "note": note}
                    for n, c, w, note in rows
                ],
            },
            indent=2,
        )
        + "\n"
    )


if __name__ == "__main__":
    main()
