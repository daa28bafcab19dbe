"""Your own controller through vlctrl's Python API and through its benchmark.

    python examples/custom_controller.py [OUT_DIR]

1. ``vlctrl.run`` with ``controller=MyController`` (examples/my_controller.py):
   the same run as ``vlctrl run --controller my_controller:MyController``,
   its metrics.json record and arrays returned, beside the paper's controller.
2. ``vlctrl bench`` with ``--controller my_controller:MyController``: the
   outside controller in the matrix beside the built-in ones, batched with
   ``MyController.stack`` (the worker processes import it by its path).
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

import vlctrl
from vlctrl.cli import main

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # my_controller, from wherever this is run
from my_controller import MyController  # noqa: E402

CASE1 = HERE.parent / "scenarios" / "case1_circle.toml"


def through_the_api() -> None:
    scenario = vlctrl.load_scenario(CASE1, duration=1.0, window=(0.5, 1.0))
    paper = vlctrl.run(scenario.with_gains(vlctrl.Gains(300.0, 3e5, "tuned")))
    mine = vlctrl.run(vlctrl.load_scenario(scenario, gains="tuned"), controller=MyController)
    for result in (paper, mine):
        m = result.metrics
        worst = max(np.abs(result.recording.error[result.recording.t >= 0.5]).max(axis=0)) * 1e3
        print(
            f"{m['controller']:28s} RMS x {m['rms_error_mm']['x']:.4g} mm, "
            f"y {m['rms_error_mm']['y']:.4g} mm; worst |e| {worst:.4g} mm "
            f"({result.recording.loop} loop, {m['wall_time_s']:.2f} s)"
        )


def through_the_bench(out: Path) -> None:
    config = out / "bench.toml"
    config.write_text(
        'controllers = ["virtual-link"]\n'
        'trajectories = ["circle", "knot"]\n'
        'arms = ["3-paper", "5-tapered"]\n'
        'gain_sets = ["tuned"]\n'
        "duration = 0.5\n"
        "window = [0.2]\n"
        'conditions = ["nominal"]\n'  # the full matrix's other conditions need 3 s runs
        "speeds = [10.0]\n"
    )
    code = main(
        [
            "bench",
            "--config",
            str(config),
            "--controller",
            "my_controller:MyController",
            "--out",
            str(out / "bench"),
            "--force",
        ]
    )
    if code != 0:
        raise SystemExit(code)
    for record in json.loads((out / "bench" / "results.json").read_text()):
        rms = record["rms_error_mm"]
        print(
            f"  {record['controller']:28s} {record['trajectory']:7s} {record['bench']['arm']:10s}"
            f" RMS x {rms['x']:.3g} mm, y {rms['y']:.3g} mm"
        )


if __name__ == "__main__":
    through_the_api()
    with tempfile.TemporaryDirectory() as scratch:
        through_the_bench(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(scratch))
