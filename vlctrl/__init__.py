"""vlctrl: the virtual-link controller of Sutar et al. (2013), on MuJoCo, measured.

The public names are imported on first use, so that ``import vlctrl.cli`` (the
console script) starts in milliseconds and can handle Ctrl-C during the heavy
imports (MuJoCo, numba) instead of dying in them with a traceback.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from vlctrl.control.base import Controller
    from vlctrl.controller import VirtualArm, VirtualLinkController, reduce_chain
    from vlctrl.errors import VlctrlError
    from vlctrl.scenario.specs import (
        ArmParams,
        ControllerSpec,
        Gains,
        Scenario,
        SimParams,
        TrajectorySpec,
    )
    from vlctrl.sim.runner import RunResult, run_scenario

__version__ = "0.1.0"

__all__ = [
    "ArmParams",
    "Controller",
    "ControllerSpec",
    "Gains",
    "RunResult",
    "Scenario",
    "SimParams",
    "TrajectorySpec",
    "VirtualArm",
    "VirtualLinkController",
    "VlctrlError",
    "__version__",
    "reduce_chain",
    "run_scenario",
]

# Where each public name lives.
_MODULES = {
    "Controller": "vlctrl.control.base",
    "VirtualArm": "vlctrl.controller",
    "VirtualLinkController": "vlctrl.controller",
    "reduce_chain": "vlctrl.controller",
    "VlctrlError": "vlctrl.errors",
    "ArmParams": "vlctrl.scenario.specs",
    "ControllerSpec": "vlctrl.scenario.specs",
    "Gains": "vlctrl.scenario.specs",
    "Scenario": "vlctrl.scenario.specs",
    "SimParams": "vlctrl.scenario.specs",
    "TrajectorySpec": "vlctrl.scenario.specs",
    "RunResult": "vlctrl.sim.runner",
    "run_scenario": "vlctrl.sim.runner",
}


def __getattr__(name: str) -> Any:
    module = _MODULES.get(name)
    if module is None:
        raise AttributeError(f"module 'vlctrl' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
