"""The benchmark matrix: controllers x trajectories x arms x gain sets, run and tabulated.

`BenchMatrix` says what to run (the full matrix, `QUICK`, or a sub-matrix read
from a TOML bench config by `matrix_from_mapping`); `plan` turns it into
scenarios, and names the cells that do not apply (the paper's gains for a
controller without the paper's tip PI, mink when it is not installed);
`run_bench` runs the scenarios through `vlctrl.studies.sweep.run_many`, one
controller at a time, and rewrites ``results.json`` and ``results.md`` after
each, so an interrupted bench leaves readable results of what it finished. A
run that diverges or fails is a row that says so; it does not stop the others.

The arms (`ARMS`) are the paper's 3-link arm and 5- and 8-link arms of the
same total length (0.132 m) and total mass (0.03 kg), so that only the number
of joints changes: ``N-equal`` with equal links, ``N-tapered`` with each link
0.8 times the length (and mass) of the one before. Tapering is how real
serial arms and snake-like in-vivo manipulators are built (proximal links carry
the distal ones), and unequal lengths exercise the general fold of the
virtual-link reduction: eq. 15's zeta1 = zeta2 = theta3/2 holds only for equal
links. Every arm starts with the paper's total bend spread over its joints
(`vlctrl.config.default_initial_angles`), and every reference of the matrix
stays inside every arm's reach (checked by `vlctrl.sim.runner.prepare` for each
run, and by tests/test_bench.py).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import tomli_w

from vlctrl.control.registry import controller_names
from vlctrl.errors import ConfigError
from vlctrl.results.outputs import atomic_write_json, atomic_write_text
from vlctrl.results.records import versions
from vlctrl.scenario import paper
from vlctrl.scenario.gains import GAIN_SET_NAMES, TUNED_GAINS, describe_gains, gain_space
from vlctrl.scenario.loading import load_toml_file, scenario_from_mapping
from vlctrl.scenario.specs import PLANES, Gains, Scenario, is_finite_number
from vlctrl.studies.sweep import SweepResult, run_many

__all__ = [
    "ARMS",
    "ArmPreset",
    "BenchMatrix",
    "BenchPlan",
    "BenchRun",
    "Cell",
    "full_matrix",
    "load_matrix",
    "matrix_from_mapping",
    "matrix_to_mapping",
    "plan",
    "quick_matrix",
    "render_results",
    "run_bench",
]

TOTAL_LENGTH = 3 * paper.LINK_LENGTH  # [m], the paper arm's reach
TOTAL_MASS = 3 * paper.LINK_MASS  # [kg]
TAPER = 0.8  # length (and mass) ratio of each link to the one before it


@dataclass(frozen=True)
class ArmPreset:
    """A named arm of the matrix.

    Attributes:
        name: Its name in bench configs and tables.
        lengths: Link lengths [m].
        masses: Link masses [kg].
        description: One line for the tables.
    """

    name: str
    lengths: tuple[float, ...]
    masses: tuple[float, ...]
    description: str

    @property
    def links(self) -> int:
        """Number of links."""
        return len(self.lengths)

    def mapping(self, plane: str) -> dict[str, Any]:
        """The ``[arm]`` table of a scenario for this arm."""
        return {"lengths": list(self.lengths), "masses": list(self.masses), "plane": plane}


def _equal(links: int) -> ArmPreset:
    return ArmPreset(
        f"{links}-equal",
        (TOTAL_LENGTH / links,) * links,
        (TOTAL_MASS / links,) * links,
        f"{links} equal links of {1e3 * TOTAL_LENGTH / links:.1f} mm",
    )


def _tapered(links: int) -> ArmPreset:
    weights = [TAPER**i for i in range(links)]
    total = sum(weights)
    lengths = tuple(TOTAL_LENGTH * w / total for w in weights)
    return ArmPreset(
        f"{links}-tapered",
        lengths,
        tuple(TOTAL_MASS * w / total for w in weights),
        f"{links} links tapering by {TAPER:g}, "
        f"{1e3 * lengths[0]:.1f} to {1e3 * lengths[-1]:.1f} mm",
    )


ARMS: dict[str, ArmPreset] = {
    "3-paper": ArmPreset(
        "3-paper",
        (paper.LINK_LENGTH,) * 3,
        (paper.LINK_MASS,) * 3,
        "the paper's: 3 links of 44 mm, 10 g (Table III)",
    ),
    **{a.name: a for a in (_equal(5), _tapered(5), _equal(8), _tapered(8))},
}

BENCH_TRAJECTORIES = ("circle", "eight", "knot")


@dataclass(frozen=True)
class BenchMatrix:
    """What a bench runs.

    Attributes:
        controllers: Controller names.
        trajectories: Trajectory names (default parameters: the paper's cases).
        arms: Names from `ARMS`.
        gain_sets: ``paper``, ``tuned`` or names of ``custom_gains``.
        plane: ``horizontal`` or ``vertical``.
        duration: Run length [s].
        window: Metric window [start, end] [s] (end None: the end of the run).
        dt: Control step [s].
        custom_gains: Extra gain sets by name: the two main gains (kp, ki).
        n_link_trajectories: Trajectories run on arms other than 3-paper
            (None: all of ``trajectories``).
        n_link_gain_sets: Gain sets run on arms other than 3-paper (None: all).
    """

    controllers: tuple[str, ...]
    trajectories: tuple[str, ...] = BENCH_TRAJECTORIES
    arms: tuple[str, ...] = tuple(ARMS)
    gain_sets: tuple[str, ...] = GAIN_SET_NAMES
    plane: str = "horizontal"
    duration: float = 5.0
    window: tuple[float, float | None] = (1.0, None)
    dt: float = 1e-4
    custom_gains: Mapping[str, Gains] = field(default_factory=dict)
    n_link_trajectories: tuple[str, ...] | None = None
    n_link_gain_sets: tuple[str, ...] | None = None


def full_matrix() -> BenchMatrix:
    """Every registered controller, trajectory, arm and gain set, 5 s runs as the paper's."""
    return BenchMatrix(controllers=controller_names())


def quick_matrix() -> BenchMatrix:
    """The reduced matrix of ``--quick``: 2 s runs; the 3-link arm, plus one tapered arm."""
    return BenchMatrix(
        controllers=controller_names(),
        arms=("3-paper", "5-tapered"),
        duration=2.0,
        n_link_trajectories=("circle",),
        n_link_gain_sets=("tuned",),
    )


_KEYS = {
    "controllers",
    "trajectories",
    "arms",
    "gain_sets",
    "plane",
    "duration",
    "window",
    "dt",
    "gains",
    "n_link_trajectories",
    "n_link_gain_sets",
}


def _names(value: Any, key: str, valid: Sequence[str], where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{where}: {key} must be a list of names, got {value!r}")
    kinds = {"controllers": "controller", "arms": "arm", "gain_sets": "gain set"}
    for name in value:
        if name not in valid:
            kind = kinds.get(key.removeprefix("n_link_"), "trajectory")
            raise ConfigError(f"{where}: unknown {kind} {name!r} (valid: {', '.join(valid)})")
    return tuple(value)


def _number(value: Any, key: str, where: str) -> float:
    if not is_finite_number(value):
        raise ConfigError(f"{where}: {key} must be a finite number, got {value!r}")
    if value <= 0:
        raise ConfigError(f"{where}: {key} must be positive, got {value!r}")
    return float(value)


def matrix_from_mapping(
    data: Mapping[str, Any], base: BenchMatrix, *, source: str = "bench config"
) -> BenchMatrix:
    """``base`` with the keys of a bench config (a TOML table) replacing its fields.

    Raises:
        ConfigError: an unknown key, controller, trajectory, arm or gain set, or
            a bad value, naming it.
    """
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise ConfigError(
            f"{source}: unknown key {unknown[0]!r} (valid: {', '.join(sorted(_KEYS))})"
        )
    custom: dict[str, Gains] = dict(base.custom_gains)
    gains_table = data.get("gains", {})
    if not isinstance(gains_table, Mapping):
        raise ConfigError(f"{source}: [gains] must be a table of gain sets, got {gains_table!r}")
    for name, table in gains_table.items():
        if name in GAIN_SET_NAMES:
            raise ConfigError(f"{source}: gain set {name!r} is built in and cannot be redefined")
        if not isinstance(table, Mapping) or set(table) != {"kp", "ki"}:
            raise ConfigError(f"{source}: [gains.{name}] must give exactly kp and ki")
        for key in ("kp", "ki"):
            value = table[key]
            if not is_finite_number(value) or value < 0:
                raise ConfigError(f"{source}: [gains.{name}] {key} must be >= 0, got {value!r}")
        custom[name] = Gains(kp=float(table["kp"]), ki=float(table["ki"]), name=name)
    gain_names = (*GAIN_SET_NAMES, *custom)
    out = replace(base, custom_gains=custom)
    fields_: dict[str, Any] = {}
    lists = {
        "controllers": controller_names(),
        "trajectories": BENCH_TRAJECTORIES,
        "arms": tuple(ARMS),
        "gain_sets": gain_names,
        "n_link_trajectories": BENCH_TRAJECTORIES,
        "n_link_gain_sets": gain_names,
    }
    for key, valid in lists.items():
        if key in data:
            fields_[key] = _names(data[key], key, valid, source)
    if "plane" in data:
        if data["plane"] not in PLANES:
            raise ConfigError(
                f"{source}: plane must be one of {', '.join(PLANES)}, got {data['plane']!r}"
            )
        fields_["plane"] = data["plane"]
    for key in ("duration", "dt"):
        if key in data:
            fields_[key] = _number(data[key], key, source)
    if "window" in data:
        window = data["window"]
        if isinstance(window, int | float) and not isinstance(window, bool):
            window = [window]
        if (
            not isinstance(window, list)
            or not 1 <= len(window) <= 2
            or not all(is_finite_number(w) for w in window)
        ):
            raise ConfigError(
                f"{source}: window must be [start] or [start, end] in seconds, got {window!r}"
            )
        fields_["window"] = (float(window[0]), float(window[1]) if len(window) == 2 else None)
    return replace(out, **fields_)


def load_matrix(path: str | Path, base: BenchMatrix) -> BenchMatrix:
    """Read a bench config file over ``base``."""
    data = load_toml_file(path, what="bench config")
    return matrix_from_mapping(data, base, source=f"bench config {path}")


def matrix_to_mapping(matrix: BenchMatrix) -> dict[str, Any]:
    """The matrix as a bench config (``vlctrl bench --config`` reads it back)."""
    start, end = matrix.window
    out: dict[str, Any] = {
        "controllers": list(matrix.controllers),
        "trajectories": list(matrix.trajectories),
        "arms": list(matrix.arms),
        "gain_sets": list(matrix.gain_sets),
        "plane": matrix.plane,
        "duration": matrix.duration,
        "window": [start] if end is None else [start, end],
        "dt": matrix.dt,
    }
    if matrix.n_link_trajectories is not None:
        out["n_link_trajectories"] = list(matrix.n_link_trajectories)
    if matrix.n_link_gain_sets is not None:
        out["n_link_gain_sets"] = list(matrix.n_link_gain_sets)
    if matrix.custom_gains:
        out["gains"] = {n: {"kp": g.kp, "ki": g.ki} for n, g in matrix.custom_gains.items()}
    return out


@dataclass(frozen=True)
class Cell:
    """One controller x trajectory x arm x gain set of the matrix.

    Attributes:
        controller, trajectory, arm, gain_set: The coordinates.
        scenario: What runs, or None if the cell does not apply.
        note: Why it does not apply (empty if it runs).
    """

    controller: str
    trajectory: str
    arm: str
    gain_set: str
    scenario: Scenario | None
    note: str = ""


@dataclass(frozen=True)
class BenchPlan:
    """The matrix's cells, in run order."""

    matrix: BenchMatrix
    cells: tuple[Cell, ...]

    @property
    def runs(self) -> list[Cell]:
        """The cells that run."""
        return [c for c in self.cells if c.scenario is not None]


def _not_applicable(controller: str, gain_set: str) -> str:
    if controller == "mink":
        from vlctrl.control.baselines.mink_ik import mink_available

        if not mink_available():
            return "not run: mink is not installed (pip install 'vlctrl[mink]')"
    if gain_set == "paper" and not gain_space(controller).paper_applies:
        return "n/a: Table III gives only the paper's tip-PI gains"
    if gain_set == "tuned" and controller not in TUNED_GAINS:
        return f"not run: no tuned gains (run `vlctrl tune {controller}`)"
    return ""


def plan(matrix: BenchMatrix) -> BenchPlan:
    """Every cell of ``matrix`` with its scenario, validated; ConfigError if nothing would run."""
    for key in ("controllers", "trajectories", "arms", "gain_sets"):
        if not getattr(matrix, key):
            raise ConfigError(f"the bench matrix is empty: no {key.replace('_', ' ')}")
    cells: list[Cell] = []
    for controller in matrix.controllers:
        for trajectory in matrix.trajectories:
            for arm_name in matrix.arms:
                arm = ARMS[arm_name]
                for gain_set in matrix.gain_sets:
                    if arm_name != "3-paper" and (
                        (
                            matrix.n_link_trajectories is not None
                            and trajectory not in matrix.n_link_trajectories
                        )
                        or (
                            matrix.n_link_gain_sets is not None
                            and gain_set not in matrix.n_link_gain_sets
                        )
                    ):
                        continue
                    note = _not_applicable(controller, gain_set)
                    scenario = (
                        None if note else _scenario(matrix, controller, trajectory, arm, gain_set)
                    )
                    cells.append(Cell(controller, trajectory, arm_name, gain_set, scenario, note))
    if not any(c.scenario is not None for c in cells):
        raise ConfigError(
            f"the bench matrix is empty: no cell applies ({cells[0].note if cells else 'no cells'})"
        )
    return BenchPlan(matrix, tuple(cells))


def _scenario(
    matrix: BenchMatrix, controller: str, trajectory: str, arm: ArmPreset, gain_set: str
) -> Scenario:
    custom = matrix.custom_gains.get(gain_set)
    gains: Any = (
        gain_set if custom is None else {"kp": custom.kp, "ki": custom.ki, "name": custom.name}
    )
    start, end = matrix.window
    return scenario_from_mapping(
        {
            "name": f"{controller}-{trajectory}-{arm.name}-{gain_set}",
            "arm": arm.mapping(matrix.plane),
            "trajectory": {"name": trajectory},
            "controller": {"name": controller, "gains": gains},
            "sim": {
                "duration": matrix.duration,
                "dt": matrix.dt,
                "window": [start] if end is None else [start, end],
            },
        },
        source=f"bench cell {controller}/{trajectory}/{arm.name}/{gain_set}",
    )


# ---------------------------------------------------------------------------
# Running


def _record(cell: Cell, result: SweepResult) -> dict[str, Any]:
    bench = {"arm": cell.arm, "gain_set": cell.gain_set}
    if result.record is not None:
        return {**result.record, "bench": bench}
    scenario = result.scenario
    return {
        "scenario": scenario.name,
        "controller": cell.controller,
        "trajectory": cell.trajectory,
        "links": scenario.arm.links,
        "lengths_m": list(scenario.arm.lengths),
        "plane": scenario.arm.plane,
        "gains": {
            "kp": scenario.controller.gains.kp,
            "ki": scenario.controller.gains.ki,
            "name": scenario.controller.gains.name,
        },
        "status": "error",
        "diverged": False,
        "error": result.error,
        "bench": bench,
        "versions": versions(),
    }


@dataclass
class BenchRun:
    """What `run_bench` produced: the records (in plan order) and how long it took."""

    plan: BenchPlan
    records: list[dict[str, Any]]
    wall_time_s: float
    complete: bool
    executor: str
    workers: int | None


def run_bench(
    bench_plan: BenchPlan,
    out: Path,
    *,
    executor: str = "local",
    workers: int | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    command: str = "vlctrl bench",
) -> BenchRun:
    """Run the plan's scenarios, writing results.json and results.md after each controller."""
    runs = bench_plan.runs
    records: dict[int, dict[str, Any]] = {}
    total = len(runs)
    start = time.perf_counter()
    state = BenchRun(bench_plan, [], 0.0, False, executor, workers)
    done_before = 0
    try:
        for controller in bench_plan.matrix.controllers:
            group = [i for i, c in enumerate(runs) if c.controller == controller]
            if not group:
                continue
            # Longest runs first, so the pool's tail is short.
            group.sort(key=lambda i: -_cost(runs[i]))

            def tick(
                done: int, _total: int, _offset: int = done_before, _c: str = controller
            ) -> None:
                if progress:
                    progress(_offset + done, total, _c)

            results = run_many(
                [s for i in group if (s := runs[i].scenario) is not None],
                executor=executor,
                workers=workers,
                progress=tick,
            )
            for i, result in zip(group, results, strict=True):
                records[i] = _record(runs[i], result)
            done_before += len(group)
            state.records = [records[i] for i in sorted(records)]
            state.wall_time_s = time.perf_counter() - start
            _write(out, state, command)
        state.complete = True
    finally:
        state.records = [records[i] for i in sorted(records)]
        state.wall_time_s = time.perf_counter() - start
        _write(out, state, command)
    return state


def _cost(cell: Cell) -> float:
    scenario = cell.scenario
    if scenario is None:
        return 0.0
    return scenario.sim.steps * (scenario.arm.links + 2)


def _write(out: Path, state: BenchRun, command: str) -> None:
    atomic_write_json(out / "results.json", state.records)
    atomic_write_text(out / "results.md", render_results(state, command=command))
    atomic_write_text(
        out / "matrix.toml",
        "# The bench matrix of this run; `vlctrl bench --config THIS_FILE` repeats it.\n"
        + tomli_w.dumps(matrix_to_mapping(state.plan.matrix)),
    )


# ---------------------------------------------------------------------------
# The tables


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    number = float(value)
    if not math.isfinite(number):
        return "-"
    return f"{number:.3g}"


def _row_values(record: dict[str, Any] | None, note: str) -> tuple[str, list[str]]:
    """The note column and the six number columns of one row."""
    if record is None:
        return note, [""] * 6
    status = record.get("status")
    if status == "error":
        return f"error: {record.get('error')}", [""] * 6
    mx, rms = record["max_abs_error_mm"], record["rms_error_mm"]
    peak_value = max((v for v in record["peak_torque_nm"] if v is not None), default=None)
    values = [
        _fmt(mx["x"]),
        _fmt(mx["y"]),
        _fmt(rms["x"]),
        _fmt(rms["y"]),
        _fmt(peak_value),
        f"{record['wall_time_s']:.2f}",
    ]
    if status != "completed":
        return f"**{status}**: {record.get('reason', '')}", values
    return "", values


def _gains_label(controller: str, gain_set: str, record: dict[str, Any] | None) -> str:
    if record is None:
        return gain_set
    gains = record["gains"]
    return f"{gain_set} ({describe_gains(controller, Gains(gains['kp'], gains['ki']))})"


def render_results(state: BenchRun, *, command: str = "vlctrl bench") -> str:
    """results.md: per trajectory, the 3-link table, then the N-link table."""
    matrix = state.plan.matrix
    by_cell: dict[tuple[str, str, str, str], dict[str, Any]] = {}
    runs = state.plan.runs
    for done in state.records:
        cell_key = (
            done["controller"],
            done["trajectory"],
            done["bench"]["arm"],
            done["bench"]["gain_set"],
        )
        by_cell[cell_key] = done
    start, end = matrix.window
    window = f"[{start:g}, {matrix.duration if end is None else end:g}] s"
    v = versions()
    finished = len(state.records)
    lines = [
        "# vlctrl benchmark results",
        "",
        f"Written by `{command}` (vlctrl {v['vlctrl']}, MuJoCo {v['mujoco']}, numpy {v['numpy']}).",
        f"{finished} of {len(runs)} runs done"
        + ("" if state.complete else " (INCOMPLETE: the bench stopped early)")
        + f" in {state.wall_time_s:.0f} s of wall time, executor `{state.executor}`, "
        f"workers {state.workers or 'all cores'}.",
        "",
        f"Every run: {matrix.plane} plane, {matrix.duration:g} s at dt = {matrix.dt:g} s "
        "(RK4, control step = physics step), the trajectory's default parameters "
        "(the paper's cases, see `vlctrl.references.trajectories`). Errors are "
        "reference minus actual "
        f"tip position over the window {window}, per axis: max |e| and RMS, in mm. Peak "
        "torque is the largest |tau| of any joint over the whole run, start-up "
        "included, "
        "in N m. Wall time [s] is the closed loop's as "
        "`vlctrl.studies.sweep.run_many` reports it (for "
        "runs it batches together, each run's share of the batch's loop; virtual-link and "
        "jacobian-transpose run compiled, the others' laws in Python; the machine may have "
        "been shared).",
        "",
        "Gain sets: `paper` is Table III exactly (Kp = 0.5 N s/m, Ki = 0.01 "
        "N/m) and applies "
        ""
        "only to the controllers built on the paper's PI on tip-velocity error; for the others "
        "the paper gives no gains, and the cell says n/a. `tuned` is "
        "`vlctrl.scenario.gains.TUNED_GAINS`, "
        "found for each controller by the same procedure (`vlctrl tune`, see "
        "`vlctrl.studies.tuning`: "
        "a grid of its two main gains on the 3-link arm's Case I circle, peak torque within "
        "1 N m, both gains doubled without divergence) and used unchanged on every arm and "
        "trajectory.",
        "",
        "Arms: " + "; ".join(f"`{ARMS[a].name}` {ARMS[a].description}" for a in matrix.arms) + ".",
        "",
    ]
    header = (
        "| controller | gains | note | max x [mm] | max y [mm] | RMS x [mm] | RMS y [mm] "
        "| peak torque [N m] | wall [s] |"
    )
    rule = "|:---|:---|:---|---:|---:|---:|---:|---:|---:|"
    cells_by_key = {(c.controller, c.trajectory, c.arm, c.gain_set): c for c in state.plan.cells}
    for trajectory in matrix.trajectories:
        lines += [f"## {trajectory}", ""]
        for arm in matrix.arms:
            keys = [k for k in cells_by_key if k[1] == trajectory and k[2] == arm]
            if not keys:
                continue
            lines += [f"### {arm}: {ARMS[arm].description}", "", header, rule]
            for key in keys:
                cell = cells_by_key[key]
                record = by_cell.get(key)
                note = cell.note or ("" if record is not None else "not run (bench stopped)")
                note, values = _row_values(record, note)
                lines.append(
                    f"| {cell.controller} | {_gains_label(cell.controller, cell.gain_set, record)} "
                    f"| {note} | {' | '.join(values)} |"
                )
            lines.append("")
    return "\n".join(lines)
