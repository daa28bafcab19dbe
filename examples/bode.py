"""A Bode plot of the paper's tip-velocity loop: Table III's gains against the tuned ones.

The open loop e -> v of Case I's arm at its start pose (`vlctrl.linearize`,
continuous PI as the paper simulates it), its x channel, with python-control's
own ``bode_plot`` and ``margin``:

    python examples/bode.py [OUT.png]      # default docs/figures/bode_paper_loop.png
"""

from __future__ import annotations

import sys
from pathlib import Path

import control
import matplotlib
import numpy as np

import vlctrl
from vlctrl.pipeline.scenarios import scenario_from_mapping

matplotlib.use("Agg")

OUT = Path(__file__).resolve().parents[1] / "docs" / "figures" / "bode_paper_loop.png"


def main(out: Path = OUT) -> dict[str, tuple[float, float]]:
    """Draw the plot into ``out``; give each gain set's phase margin [deg] and crossover [rad/s]."""
    systems, margins = [], {}
    for gains in ("paper", "tuned"):
        scenario = scenario_from_mapping({"controller": {"gains": gains, "pi": "continuous"}})
        loop = vlctrl.linearize(scenario)
        channel = loop.open_loop[0, 0]  # e_x -> v_x
        with np.errstate(invalid="ignore"):
            _, phase_margin, _, crossover = control.margin(channel)
        g = scenario.controller.gains
        label = (
            f"{gains}: Kp = {g.kp:g}, Ki = {g.ki:g} "
            f"(PM {phase_margin:.0f} deg at {crossover:.3g} rad/s)"
        )
        channel.name = label
        systems.append(channel)
        margins[gains] = (float(phase_margin), float(crossover))
    omega = np.geomspace(1e-2, 1e5, 800)
    plot = control.bode_plot(systems, omega, label=[s.name for s in systems], title="")
    figure = plot.figure
    figure.suptitle("Case I's open loop e_x -> v_x at the start pose (vlctrl.linearize)")
    figure.set_size_inches(8, 6)
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=110, bbox_inches="tight")
    return margins


if __name__ == "__main__":
    found = main(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT)
    for name, (pm, wc) in found.items():
        print(f"{name}: phase margin {pm:.1f} deg at {wc:.4g} rad/s")
