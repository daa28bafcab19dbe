"""The registry of controllers: every controller ``--controller`` accepts, by name.

A factory takes the run's `ControllerContext` and returns a fresh
`vlctrl.controller.Controller`. The paper's virtual-link controller is
registered here; baselines register themselves in their own modules, which
`_load_all` imports so the registry is complete whichever module asks first.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

from vlctrl.control.base import Controller, ControllerContext
from vlctrl.control.pi import DiscretePI
from vlctrl.controller import VirtualLinkController
from vlctrl.errors import ConfigError
from vlctrl.registry import Registry

__all__ = [
    "CONTROLLERS",
    "ControllerContext",
    "check_options",
    "controller_names",
    "make_controller",
]


ControllerFactory = Callable[[ControllerContext], Controller]
CONTROLLERS: Registry[ControllerFactory] = Registry("controller")

# Modules that register further controllers when imported.
_PLUGIN_MODULES: tuple[str, ...] = (
    "vlctrl.control.baselines.jacobian_transpose",
    "vlctrl.control.baselines.virtual_link_posture",
    "vlctrl.control.baselines.resolved_rate",
    "vlctrl.control.baselines.damped_least_squares",
    "vlctrl.control.baselines.operational_space",
    "vlctrl.control.baselines.mink_ik",
)


def _load_all() -> None:
    for module in _PLUGIN_MODULES:
        importlib.import_module(module)


def controller_names() -> tuple[str, ...]:
    """Every registered controller name."""
    _load_all()
    return CONTROLLERS.names()


def make_controller(context: ControllerContext) -> Controller:
    """A fresh controller for ``context``; ConfigError for an unknown name."""
    _load_all()
    return CONTROLLERS.get(context.spec.name)(context)


def check_options(
    options: Mapping[str, Any], defaults: Mapping[str, Any], name: str
) -> dict[str, Any]:
    """Controller options with defaults filled in; ConfigError naming an unknown one."""
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        valid = ", ".join(defaults) if defaults else "none"
        raise ConfigError(f"controller {name}: unknown option {unknown[0]!r} (valid: {valid})")
    return {**defaults, **options}


@CONTROLLERS.register(
    "virtual-link", "the paper's: PI on tip velocity, virtual 2-link Jacobian map"
)
def _virtual_link(context: ControllerContext) -> Controller:
    check_options(context.spec.options, {}, "virtual-link")
    gains = context.spec.gains
    return VirtualLinkController(
        context.arm.lengths,
        context.reference,
        DiscretePI.from_gains(gains.kp, gains.ki, context.dt),
        split=context.spec.resolved_split(context.arm.links),
    )
