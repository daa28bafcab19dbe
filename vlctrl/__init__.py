"""vlctrl: the virtual-link controller of Sutar et al. (2013), on MuJoCo, measured.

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
    "RunResult": "vlctrl.sim.runner",
    "Scenario": "vlctrl.scenario.specs",
    "SimParams": "vlctrl.scenario.specs",
    "TrajectorySpec": "vlctrl.scenario.specs",
    "VirtualArm": "vlctrl.controller",
    "VlctrlError": "vlctrl.errors",
    "reduce_chain": "vlctrl.controller",
    "run_scenario": "vlctrl.sim.runner",
}

__all__ = [
    "ArmParams",
    "Controller",
    "ControllerContext",
    "ControllerSpec",
    "Gains",
    "RunResult",
    "Scenario",
    "SimParams",
    "TrajectorySpec",
    "VirtualArm",
    "VlctrlError",
    "__version__",
    "reduce_chain",
    "run_scenario",
]

if TYPE_CHECKING:
    from vlctrl.control.base import Controller, ControllerContext
    from vlctrl.controller import VirtualArm, reduce_chain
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


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'vlctrl' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
