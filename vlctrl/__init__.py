"""vlctrl: the virtual-link controller of Sutar et al. (2013), on MuJoCo, measured.

The Python API (docs/api.md): `load_scenario`, `run` (a `RunResult` with the
metrics.json record and the run's arrays), `make_controller`, the `Controller`
base class and `register_controller`, and `linearize` (the loop as python-control
systems). ``vlctrl.RunResult`` is the API's result (`vlctrl.api.RunResult`); the
run pipeline's own is `vlctrl.results.run_dir.RunResult` (also
`vlctrl.pipeline.runs.RunResult`), the ``run`` of the API's.

The public names below are imported on first use, so ``import vlctrl`` loads
neither MuJoCo nor numba (nor scipy, python-control or matplotlib).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

# public name -> the module that defines it
_EXPORTS = {
    "ArmParams": "vlctrl.scenario.specs",
    "Controller": "vlctrl.control.base",
    "ControllerContext": "vlctrl.control.base",
    "ControllerSpec": "vlctrl.scenario.specs",
    "Gains": "vlctrl.scenario.specs",
    "GainSpace": "vlctrl.scenario.gains",
    "RunRecording": "vlctrl.api",
    "RunResult": "vlctrl.api",
    "Scenario": "vlctrl.scenario.specs",
    "SimParams": "vlctrl.scenario.specs",
    "TrajectorySpec": "vlctrl.scenario.specs",
    "VirtualArm": "vlctrl.controller",
    "VlctrlError": "vlctrl.errors",
    "linearize": "vlctrl.sim.linear",
    "load_scenario": "vlctrl.api",
    "make_controller": "vlctrl.api",
    "makes_controller": "vlctrl.control.plugins",
    "reduce_chain": "vlctrl.controller",
    "register_controller": "vlctrl.control.registry",
    "run": "vlctrl.api",
    "run_scenario": "vlctrl.pipeline.runs",
}

__all__ = [
    "ArmParams",
    "Controller",
    "ControllerContext",
    "ControllerSpec",
    "GainSpace",
    "Gains",
    "RunRecording",
    "RunResult",
    "Scenario",
    "SimParams",
    "TrajectorySpec",
    "VirtualArm",
    "VlctrlError",
    "__version__",
    "linearize",
    "load_scenario",
    "make_controller",
    "makes_controller",
    "reduce_chain",
    "register_controller",
    "run",
    "run_scenario",
]

if TYPE_CHECKING:
    from vlctrl.api import (
        RunRecording,
        RunResult,
        load_scenario,
        make_controller,
        run,
    )
    from vlctrl.control.base import Controller, ControllerContext
    from vlctrl.control.plugins import makes_controller
    from vlctrl.control.registry import register_controller
    from vlctrl.controller import VirtualArm, reduce_chain
    from vlctrl.errors import VlctrlError
    from vlctrl.pipeline.runs import run_scenario
    from vlctrl.scenario.gains import GainSpace
    from vlctrl.scenario.specs import (
        ArmParams,
        ControllerSpec,
        Gains,
        Scenario,
        SimParams,
        TrajectorySpec,
    )
    from vlctrl.sim.linear import linearize


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'vlctrl' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
