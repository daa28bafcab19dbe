"""vlctrl from Python: load a scenario, run it, get numbers and arrays back.

The four calls a notebook or a script needs, each the same path as a command:

- `load_scenario`: a scenario from a TOML file, a mapping or a `Scenario`,
  with overrides by the flags' names (``duration=0.5``, ``gains="tuned"``),
  the settings ``vlctrl run``'s flags give, merged by the same function;
- `run`: one run, as ``vlctrl run`` does it: a `RunResult` whose ``metrics``
  are what metrics.json holds and whose ``recording`` holds the arrays; a run
  directory only when ``out`` is given, written by the code ``vlctrl run`` uses;
- `make_controller`: the scenario's controller, ready for ``reset`` and ``torques``;
- `register_controller`: a controller of one's own, by name.

``vlctrl.RunResult`` is this module's result. The run pipeline's own result,
which the figures use, is `vlctrl.pipeline.runs.RunResult`; it is this one's
``run``. The API and the CLI are peers over the pipeline (`vlctrl.pipeline`):
this module imports nothing from `vlctrl.cli`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vlctrl.arm.kinematics import tip_position
from vlctrl.control.base import Controller, ControllerContext
from vlctrl.control.plugins import ControllerFactory, as_factory, declare_gains, object_path
from vlctrl.control.registry import check_controller, register_controller
from vlctrl.errors import ConfigError
from vlctrl.pipeline import runs as pipeline
from vlctrl.pipeline.scenarios import scenario_from_settings
from vlctrl.results.mcap import DEFAULT_LOG_RATE_HZ, log_stride
from vlctrl.results.records import run_record
from vlctrl.scenario import spelling
from vlctrl.scenario.gains import GAIN_SET_NAMES, GAIN_SPACES, named_gains, paper_gains_apply
from vlctrl.scenario.loading import check_settings, default_gain_set, scenario_to_mapping
from vlctrl.scenario.specs import Scenario

__all__ = [
    "RunRecording",
    "RunResult",
    "load_scenario",
    "make_controller",
    "register_controller",
    "run",
]

FloatArray = NDArray[np.float64]

ScenarioSource = Scenario | str | Path | Mapping[str, Any]


# ---------------------------------------------------------------------------
# Scenarios


def load_scenario(
    source: ScenarioSource | None = None, *, allow_imports: bool = False, **overrides: Any
) -> Scenario:
    """A validated scenario from a TOML file, a mapping or a `Scenario`, with overrides.

    Overrides are ``vlctrl run``'s scenario flags by name: the same settings
    (`vlctrl.scenario.loading.SETTINGS`), checked as the flags are and merged
    by the same function (`vlctrl.scenario.loading.scenario_from_settings`)::

        vlctrl.load_scenario("scenarios/case1_circle.toml", duration=0.5,
                             window=(0, 0.5), gains="tuned")
        vlctrl.load_scenario({"arm": {"links": 5}}, trajectory="knot", plane="vertical")
        vlctrl.load_scenario(controller="my_module:MyController", kp=3.0, ki=0.1)

    Args:
        source: A TOML path, a mapping with the file's tables, a `Scenario`,
            or None for the defaults (the paper's Case I).
        **overrides: ``links``, ``lengths``, ``masses``, ``plane``,
            ``trajectory``, ``params`` (a mapping), ``controller``, ``reduction``,
            ``split``, ``pi``, ``gains``, ``kp``, ``ki``, the conditions
            (``payload``, ``noise_q``, ``noise_qd``, ``seed``, ``torque_limit``,
            ``delay``, ``friction``, ``push``, ``push_window``, ``speed``),
            ``duration``, ``dt``, ``substeps``, ``integrator``, ``window``, ``name``.
        allow_imports: Import the controller module (``MODULE:NAME``) that a scenario
            *file* names (``--allow-imports``); without it such a file is refused,
            unimported. A mapping or a `Scenario` is your own code, and a
            ``controller=`` keyword your own choice: both are imported as they are.

    Raises:
        ConfigError: one line naming the bad key or value, as the CLI says it.
    """
    if not isinstance(allow_imports, bool):
        raise ConfigError(f"allow_imports must be True or False, got {allow_imports!r}")
    with spelling.keywords():  # a refusal names the keyword given, not the CLI's flag
        return _load_scenario(source, allow_imports, overrides)


def _load_scenario(
    source: ScenarioSource | None, allow_imports: bool, overrides: dict[str, Any]
) -> Scenario:
    settings = check_settings(overrides)
    base: Mapping[str, Any] | None = None
    file: str | None = None
    where: str | None = "scenario"
    if isinstance(source, Scenario):
        base, where = _as_mapping(source), f"scenario {source.name}"
    elif isinstance(source, Mapping):
        base = source
    elif isinstance(source, str | Path):
        file = where = str(source)
    elif source is not None:
        raise ConfigError(
            f"a scenario source is a TOML path, a mapping or a Scenario, got {source!r}"
        )
    trusted = allow_imports or file is None  # a mapping or a Scenario: the caller's own code
    return scenario_from_settings(
        settings, file=file, base=base, source=where, allow_imports=trusted
    )


def _as_mapping(scenario: Scenario) -> dict[str, Any]:
    """The scenario as a mapping, a named gain set by name (a new controller gets its own)."""
    out = scenario_to_mapping(scenario)
    spec = scenario.controller
    if spec.gains.name in GAIN_SET_NAMES:
        try:
            named = named_gains(spec.gains.name, spec.name)
        except ConfigError:
            named = None
        if named == spec.gains:
            out["controller"]["gains"] = spec.gains.name
    return out


def _as_scenario(source: ScenarioSource) -> Scenario:
    return source if isinstance(source, Scenario) else load_scenario(source)


# ---------------------------------------------------------------------------
# Controllers


ControllerArgument = Controller | ControllerFactory | str


def _controller_choice(
    scenario: Scenario, controller: ControllerArgument | None
) -> tuple[Scenario, Controller | ControllerFactory | None]:
    """The scenario as it will be recorded, and what `vlctrl.pipeline.runs.prepare` is to build.

    The controller is recorded by name (an object by ``"module:QualName"``).
    For one that declares its gains (a gain space), a named gain set is
    resolved anew: ``tuned`` is its tuned set, ``paper`` Table III where that
    applies and its default set where not; one that declares none is given
    the scenario's gains as they are.
    """
    if controller is None:
        return scenario, None
    built: Controller | ControllerFactory | None = None
    if isinstance(controller, str):  # named by the caller: imported if it is a path
        name = check_controller(controller, "controller:", imports_allowed=True)
    else:
        name = object_path(controller)
        if isinstance(controller, Controller):
            built = controller
            declare_gains(name, type(controller))
        else:
            built = as_factory(controller, f"controller {name}")
            declare_gains(name, controller)
    gains = scenario.controller.gains
    declared = name in GAIN_SPACES  # a controller that names no gains takes the numbers given
    if declared and (
        gains.name == "tuned" or (gains.name == "paper" and not paper_gains_apply(name))
    ):
        gains = named_gains(default_gain_set(name) if gains.name == "paper" else "tuned", name)
    spec = replace(scenario.controller, name=name, gains=gains, imports_allowed=True)
    return replace(scenario, controller=spec), built


def make_controller(
    scenario: ScenarioSource, *, controller: ControllerArgument | None = None
) -> Controller:
    """The scenario's controller, built as a run builds it, ready for ``reset`` and ``torques``.

    It is given what a run's controller is given (`ControllerContext`): the
    scenario's spec, arm and reference, the control step and the nominal model.

    Args:
        scenario: A `Scenario`, or what `load_scenario` takes.
        controller: Another controller, as `run` takes it.
    """
    scenario, choice = _controller_choice(_as_scenario(scenario), controller)
    return pipeline.prepare(scenario, controller=choice).controller


def controller_context(scenario: ScenarioSource) -> ControllerContext:
    """What the scenario's controller factory is given (spec, arm, reference, dt, nominal model)."""
    scenario = _as_scenario(scenario)
    return pipeline.controller_context(scenario, pipeline.prepare_plant(scenario))


# ---------------------------------------------------------------------------
# Runs


@dataclass(frozen=True)
class RunRecording:
    """A run's arrays, one row per control step completed (row k: the state at ``t[k]``).

    Attributes:
        t: Times [s], ``(K,)``.
        q: Joint angles [rad], ``(K, N)``.
        qd: Joint rates [rad/s], ``(K, N)``.
        tau: Joint torques applied over each step [N m], ``(K, N)``.
        tip: Tip position [m], ``(K, 2)``.
        reference: Reference tip position [m], ``(K, 2)``.
        error: Reference minus tip [m], ``(K, 2)``: what the metrics score.
        dt: Control step [s].
        status: ``completed``, ``diverged``, ``interrupted`` or ``error``.
        loop: ``compiled`` or ``python``: which loop ran it.
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    tau: FloatArray
    tip: FloatArray
    reference: FloatArray
    error: FloatArray
    dt: float
    status: str
    loop: str


@dataclass(frozen=True)
class RunResult:
    """One finished run, as `run` returns it.

    Attributes:
        scenario: What ran (the controller named as it is recorded).
        metrics: What metrics.json holds (or would hold): plain JSON values.
        recording: The run's arrays.
        out: The run directory, or None if none was written.
        files: The files written into ``out`` (empty without one).
        run: The run pipeline's own result (`vlctrl.pipeline.runs.RunResult`:
            the prepared scenario, the `vlctrl.recording.Recording`, the
            `vlctrl.results.metrics.Metrics`), for the figures and the like.
    """

    scenario: Scenario
    metrics: dict[str, Any]
    recording: RunRecording
    out: Path | None
    files: tuple[str, ...]
    run: pipeline.RunResult

    @property
    def diverged(self) -> bool:
        """Whether the run stopped because the simulation or the controller blew up."""
        return bool(self.metrics["diverged"])


def _arrays(result: pipeline.RunResult) -> RunRecording:
    recording = result.recording
    tip = np.asarray(
        tip_position(result.prepared.scenario.arm.lengths, recording.q), dtype=float
    ).reshape(-1, 2)
    reference = np.asarray(result.prepared.reference.position(recording.t), dtype=float)
    reference = reference.reshape(-1, 2)
    return RunRecording(
        t=recording.t,
        q=recording.q,
        qd=recording.qd,
        tau=recording.tau,
        tip=tip,
        reference=reference,
        error=reference - tip,
        dt=recording.dt,
        status=recording.status,
        loop=recording.loop,
    )


def _plain(record: dict[str, Any]) -> dict[str, Any]:
    """The record as metrics.json reads back: tuples as lists, numbers as JSON has them."""
    plain: dict[str, Any] = json.loads(json.dumps(record, allow_nan=False))
    return plain


def run(
    scenario: ScenarioSource,
    *,
    controller: ControllerArgument | None = None,
    out: str | Path | None = None,
    log: bool = True,
    figures: bool = True,
    force: bool = False,
    log_rate: float = DEFAULT_LOG_RATE_HZ,
    compiled: bool = True,
) -> RunResult:
    """Run one scenario as ``vlctrl run`` does, and return its metrics and arrays.

    Args:
        scenario: A `Scenario`, or what `load_scenario` takes (a TOML path, a mapping).
        controller: Run this instead of the scenario's controller: a registered
            name or ``"MODULE:NAME"``, a `Controller` instance (reset by the
            run), or a `Controller` subclass or factory called with the
            `ControllerContext`. An object is recorded as ``"module:QualName"``.
        out: A run directory to write, as ``vlctrl run --out`` writes it
            (metrics.json, scenario.toml, model.xml, run.mcap, the figures);
            None writes nothing.
        log: With ``out``, write run.mcap (``--no-log`` is False).
        figures: With ``out``, write the figures (``--no-figures`` is False).
        force: With ``out``, replace an earlier run's files there (``--force``).
        log_rate: With ``out`` and ``log``, the log's rate [Hz] (``--log-rate``).
        compiled: Run the controller's compiled law where it has one (the
            default, as ``vlctrl run``); False runs its numpy ``torques`` (the
            same numbers to rounding).

    Returns:
        `RunResult`; a diverged run is a result (``diverged`` true), not an error.

    Raises:
        ConfigError: a bad scenario, controller or output directory (one line).
    """
    scenario, choice = _controller_choice(_as_scenario(scenario), controller)
    if out is not None and log:
        log_stride(log_rate, scenario.sim.dt)  # a bad rate fails before any output
    for flag, value in (("log", log), ("figures", figures), ("force", force)):
        if not isinstance(value, bool):
            raise ConfigError(f"{flag} must be True or False, got {value!r}")
    prepared = pipeline.prepare(scenario, controller=choice)
    if out is None:
        recording = pipeline.run_prepared(prepared, compiled=compiled)
        result = pipeline.RunResult(prepared, recording, pipeline.score(prepared, recording))
        record = run_record(
            prepared.scenario,
            result.metrics,
            controller_parameters=prepared.controller.parameters(),
            trajectory_parameters=prepared.reference.parameters(),
        )
        directory: Path | None = None
        files: tuple[str, ...] = ()
    else:
        written = pipeline.write_run_dir(
            prepared,
            Path(out),
            force=force,
            log=log,
            log_rate=log_rate,
            draw_figures=figures,
            compiled=compiled,
        )
        result, record, directory, files = (
            written.result,
            written.record,
            written.out,
            written.written,
        )
    return RunResult(
        scenario=scenario,
        metrics=_plain(record),
        recording=_arrays(result),
        out=directory,
        files=files,
        run=result,
    )
