"""``vlctrl reproduce``: the paper's three cases measured, and a report explaining the difference.

The package runs in three steps, one module each:

1. `plan` (`vlctrl.studies.reproduce.plan`): every run, as typed values, before
   anything runs: the three cases of Section V (``scenarios/case1_circle.toml``,
   ``case2_eight.toml``, ``case3_knot.toml``, see `cases`) x horizontal/vertical
   plane x Table III/tuned gains; a Kp x Ki grid on each case (horizontal)
   showing which gains reach the paper's stated errors and at what torque; and
   the runs whose recordings the analysis needs: each case with figures, the
   vertical runs (the sag), the tuned runs at half the control step (the error
   floor of the velocity-only PI) and the drift runs of the redundant joint
   (virtual-link vs jacobian-transpose vs virtual-link-posture);
2. `run` (`vlctrl.studies.reproduce.run`): the table and the grid through
   `vlctrl.studies.sweep.run_many`, the recorded runs in a process pool, and
   meanwhile the linearised-loop analysis, the gravity load and the errata checks
   (`vlctrl.studies.reproduce.analysis`), into typed results
   (`vlctrl.studies.reproduce.results`);
3. `report` (`vlctrl.studies.reproduce.report`): report.md from those results
   through ``templates/report.md.j2``.

`reproduce` (`vlctrl.studies.reproduce.pipeline`) does all three and writes
``report.md`` (every number in it measured by this run, except the paper's own
from `vlctrl.scenario.paper`), ``reproduction.json`` (one record per case x
plane x gain set), ``analysis.json`` (every analysis number), ``sweep.json``
(the grid) and ``figures/``.
"""

from vlctrl.studies.reproduce.cases import (
    CASES,
    GAIN_SETS,
    PLANES,
    SWEEP_KI,
    SWEEP_KP,
    Case,
    CaseKey,
    ReproduceSettings,
    SweepKey,
    case_scenario,
    scenarios_dir,
)
from vlctrl.studies.reproduce.pipeline import FIGURES_DIR, PRODUCTS, prepare_products, reproduce
from vlctrl.studies.reproduce.plan import RecordedKey, ReproductionPlan, plan
from vlctrl.studies.reproduce.report import render_report
from vlctrl.studies.reproduce.reproduction import Reproduction
from vlctrl.studies.reproduce.results import CaseResult, SweepCell

__all__ = [
    "CASES",
    "FIGURES_DIR",
    "GAIN_SETS",
    "PLANES",
    "PRODUCTS",
    "SWEEP_KI",
    "SWEEP_KP",
    "Case",
    "CaseKey",
    "CaseResult",
    "RecordedKey",
    "ReproduceSettings",
    "Reproduction",
    "ReproductionPlan",
    "SweepCell",
    "SweepKey",
    "case_scenario",
    "plan",
    "prepare_products",
    "render_report",
    "reproduce",
    "scenarios_dir",
]
