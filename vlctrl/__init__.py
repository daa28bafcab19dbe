"""vlctrl: the virtual-link controller of Sutar et al. (2013), on MuJoCo, measured."""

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
