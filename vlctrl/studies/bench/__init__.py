"""The benchmark matrix: controllers x trajectories x arms x gain sets x conditions x speeds.

The bench is data and four jobs, one module each:

- `vlctrl.studies.bench.presets`: the named arms (`ARMS`) and conditions
  (`CONDITIONS`), read from ``scenarios/bench/arms.toml`` and
  ``conditions.toml`` (``vlctrl/_scenarios/bench/`` in a wheel);
- `vlctrl.studies.bench.matrix`: what to run, a `BenchMatrix`: the shipped
  ``full.toml`` (`full_matrix`) and ``quick.toml`` (`quick_matrix`), or a
  bench config over one of them (`load_matrix`, `matrix_from_mapping`), each
  read and checked by the scenario loader as a scenario file is;
- `vlctrl.studies.bench.plan`: the matrix as cells with their scenarios, and
  the cells that do not apply (`plan`);
- `vlctrl.studies.bench.run`: the runs, the Coriolis study and the output
  folder's files (`run_bench`, `coriolis_study`);
- `vlctrl.studies.bench.report`: ``results.md`` through the Jinja2 template
  ``templates/results.md.j2`` (`render_results`).

The arms are the paper's 3-link arm and 5- and 8-link arms of the same total
length (0.132 m) and total mass (0.03 kg), so that only the number of joints
changes: ``N-equal`` with equal links, ``N-tapered`` with each link 0.8 times
the length (and mass) of the one before; unequal lengths exercise the general
fold of the virtual-link reduction (eq. 15's zeta1 = zeta2 = theta3/2 holds
only for equal links). Every arm starts with the paper's total bend spread over
its joints (`vlctrl.scenario.specs.default_initial_angles`), and every
reference of the matrix stays inside every arm's reach (checked by
`vlctrl.pipeline.runs.prepare` for each run, and by tests/test_bench.py).

The conditions (nominal, payload, noise, torque-limit, delay, friction, push,
and any ``[condition.NAME]`` table of a config) are what the runs meet beyond
the nominal arm (`vlctrl.scenario.specs.Conditions`), the speeds the
references' base angular rate [rad/s]. The tuned gain sets are those of the
nominal tuning rule, used unchanged under every condition and at every speed.
The summaries of results.md and the figures read the records through
`vlctrl.studies.bench_tables`; the Coriolis share against speed comes from
`vlctrl.studies.coriolis`.
"""

from __future__ import annotations

from vlctrl.studies.bench.matrix import (
    ARMS,
    BENCH_TRAJECTORIES,
    COMMAND_LINE,
    CONDITIONS,
    FULL_SPEEDS,
    BenchMatrix,
    full_matrix,
    load_matrix,
    matrix_from_mapping,
    matrix_to_mapping,
    quick_matrix,
    with_command_line_condition,
)
from vlctrl.studies.bench.plan import BenchPlan, Cell, plan
from vlctrl.studies.bench.presets import ArmPreset, ConditionPreset, conditions_mapping
from vlctrl.studies.bench.report import render_results
from vlctrl.studies.bench.run import PRODUCTS, BenchRun, coriolis_study, run_bench

__all__ = [
    "ARMS",
    "BENCH_TRAJECTORIES",
    "COMMAND_LINE",
    "CONDITIONS",
    "FULL_SPEEDS",
    "PRODUCTS",
    "ArmPreset",
    "BenchMatrix",
    "BenchPlan",
    "BenchRun",
    "Cell",
    "ConditionPreset",
    "conditions_mapping",
    "coriolis_study",
    "full_matrix",
    "load_matrix",
    "matrix_from_mapping",
    "matrix_to_mapping",
    "plan",
    "quick_matrix",
    "render_results",
    "run_bench",
    "with_command_line_condition",
]
