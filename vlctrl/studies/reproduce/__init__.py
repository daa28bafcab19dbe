"""``vlctrl reproduce``: the paper's three cases measured, and a report explaining the difference.

The package runs in three steps, one module each:

Every run of the table and the grid is made with both forms of the PI of
Fig. 8 (`cases.PI_MODES`): ``continuous``, the paper's method, and ``tustin``,
the 10 kHz digital controller.

1. `plan` (`vlctrl.studies.reproduce.plan`): every run, as typed values, before
   anything runs: the three cases of Section V (``scenarios/case1_circle.toml``,
   ``case2_eight.toml``, ``case3_knot.toml``, see `cases`) x horizontal/vertical
   plane x Table III/tuned gains x PI; a Kp x Ki grid on each case (horizontal)
   with both PIs, showing which gains reach the paper's stated errors and at
   what torque; the runs whose recordings the analysis needs: each case with
   figures, the vertical runs (the sag) and the drift runs of the redundant
   joint (virtual-link vs jacobian-transpose vs virtual-link-posture); and the
   decompositions of the digital PI's error into start-up, hold and bandwidth
   (`vlctrl.studies.reproduce.decomposition`);
2. `run` (`vlctrl.studies.reproduce.run`): the table and the grid through
   `vlctrl.studies.sweep.run_many`, then, with the paper-level gains the
   continuous grid gives (`results.select_paper_level_gains`), the recorded runs
   and the decompositions in a process pool, and meanwhile the linearised-loop
   analysis, the gravity load and the errata checks
   (`vlctrl.studies.reproduce.analysis`), into typed results
   (`vlctrl.studies.reproduce.results`);
3. `report` (`vlctrl.studies.reproduce.report`): report.md from those results
   through ``templates/report.md.j2``.

`reproduce` (`vlctrl.studies.reproduce.pipeline`) does all three and writes
``report.md`` (every number in it measured by this run, except the paper's own
from `vlctrl.scenario.paper`), ``reproduction.json`` (``records``, one per case
x plane x gain set x PI, and ``paper_level_gains``), ``analysis.json`` (every
analysis number), ``sweep.json`` (the grid) and ``figures/``.
"""

from vlctrl.studies.reproduce.cases import (
    CASES,
    GAIN_SETS,
    PAPER_LEVEL,
    PI_MODES,
    PLANES,
    SWEEP_KI,
    SWEEP_KP,
    Case,
    CaseKey,
    DecompositionKey,
    ReproduceSettings,
    SweepKey,
    case_scenario,
    scenarios_dir,
)
from vlctrl.studies.reproduce.decomposition import Decomposition
from vlctrl.studies.reproduce.pipeline import FIGURES_DIR, PRODUCTS, prepare_products, reproduce
from vlctrl.studies.reproduce.plan import RecordedKey, ReproductionPlan, plan
from vlctrl.studies.reproduce.report import render_report
from vlctrl.studies.reproduce.reproduction import Reproduction
from vlctrl.studies.reproduce.results import (
    CaseResult,
    PaperLevelGains,
    SweepCell,
    select_paper_level_gains,
)

__all__ = [
    "CASES",
    "FIGURES_DIR",
    "GAIN_SETS",
    "PAPER_LEVEL",
    "PI_MODES",
    "PLANES",
    "PRODUCTS",
    "SWEEP_KI",
    "SWEEP_KP",
    "Case",
    "CaseKey",
    "CaseResult",
    "Decomposition",
    "DecompositionKey",
    "PaperLevelGains",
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
    "select_paper_level_gains",
]
