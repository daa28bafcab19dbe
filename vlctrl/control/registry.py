"""The registry of controllers: every controller ``--controller`` accepts, by name.

A factory takes the run's `ControllerContext` and returns a fresh
`vlctrl.control.base.Controller`. The built-in controllers are named here
with where their factories live, and each module is imported only when its
controller is made, so listing the controllers (``vlctrl list``, the
scenario loader's name check) imports none of them.
"""

from __future__ import annotations

from collections.abc import Callable

from vlctrl.control.base import Controller, ControllerContext
from vlctrl.registry import Registry

__all__ = ["BUILT_IN", "CONTROLLERS", "ControllerFactory", "controller_names", "make_controller"]

ControllerFactory = Callable[[ControllerContext], Controller]

# (name, factory as "module:attribute", one-line summary), in the order `vlctrl list` shows.
BUILT_IN: tuple[tuple[str, str, str], ...] = (
    (
        "virtual-link",
        "vlctrl.controller:virtual_link",
        "the paper's: PI on tip velocity, virtual 2-link Jacobian map",
    ),
    (
        "jacobian-transpose",
        "vlctrl.control.baselines.jacobian_transpose:jacobian_transpose",
        "the paper's tip PI mapped by the real arm's Jacobian transpose",
    ),
    (
        "virtual-link-posture",
        "vlctrl.control.baselines.virtual_link_posture:virtual_link_posture",
        "the paper's virtual-link law plus a null-space posture term (stops the drift)",
    ),
    (
        "resolved-rate",
        "vlctrl.control.baselines.resolved_rate:resolved_rate",
        "pseudoinverse joint-velocity reference (feed-forward + position term), joint servo",
    ),
    (
        "damped-least-squares",
        "vlctrl.control.baselines.damped_least_squares:damped_least_squares",
        "resolved-rate with a damped least-squares inverse (damping option)",
    ),
    (
        "operational-space",
        "vlctrl.control.baselines.operational_space:operational_space",
        "task-space PD + feed-forward through MuJoCo's M and bias forces",
    ),
    (
        "mink",
        "vlctrl.control.baselines.mink_ik:mink_controller",
        "mink differential IK (daqp) into joint targets, joint servo",
    ),
)

CONTROLLERS: Registry[ControllerFactory] = Registry("controller")
for _name, _path, _summary in BUILT_IN:
    CONTROLLERS.add_lazy(_name, _path, _summary)


def controller_names() -> tuple[str, ...]:
    """Every registered controller name."""
    return CONTROLLERS.names()


def make_controller(context: ControllerContext) -> Controller:
    """A fresh controller for ``context``; ConfigError for an unknown name."""
    return CONTROLLERS.get(context.spec.name)(context)
