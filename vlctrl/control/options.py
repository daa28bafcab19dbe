"""Checking a controller's options and main gains, as every factory does.

A factory receives the scenario's `ControllerSpec` (name, two main gains,
options) through its `ControllerContext`; these helpers fill in the
controller's option defaults and refuse what it cannot use, with a one-line
`ConfigError` that names the controller and the option.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from vlctrl.control.base import ControllerContext
from vlctrl.errors import ConfigError
from vlctrl.scenario.gains import gain_space
from vlctrl.scenario.specs import Gains, is_finite_number

__all__ = ["check_options", "main_gains", "number_option", "resolved_options"]


def check_options(
    options: Mapping[str, Any], defaults: Mapping[str, Any], name: str
) -> dict[str, Any]:
    """Controller options with defaults filled in; ConfigError naming an unknown one."""
    unknown = sorted(str(key) for key in set(options) - set(defaults))
    if unknown:
        valid = ", ".join(defaults) if defaults else "none"
        raise ConfigError(f"controller {name}: unknown option {unknown[0]!r} (valid: {valid})")
    return {**defaults, **options}


def number_option(
    options: Mapping[str, Any], key: str, name: str, *, minimum: float = 0.0
) -> float:
    """A finite number option >= ``minimum``; ConfigError naming it otherwise."""
    value = options[key]
    if not is_finite_number(value):
        raise ConfigError(f"controller {name}: option {key} must be a finite number, got {value!r}")
    if value < minimum:
        raise ConfigError(f"controller {name}: option {key} must be >= {minimum:g}, got {value!r}")
    return float(value)


def resolved_options(
    context: ControllerContext, defaults: Mapping[str, Any], name: str
) -> dict[str, float]:
    """The controller's options with defaults filled in, each checked to be a number >= 0."""
    options = check_options(context.spec.options, defaults, name)
    return {key: number_option(options, key, name) for key in options}


def main_gains(context: ControllerContext, name: str) -> Gains:
    """The controller's two main gains (``Gains.kp``, ``Gains.ki``), checked for its gain space.

    A controller without the paper's tip PI has no Table III gains; a scenario
    built without `vlctrl.scenario.gains.named_gains` (which refuses them) is refused here.
    The gains themselves are finite and >= 0 (`vlctrl.scenario.specs.Gains` checks that).
    A ``pi`` other than the default is refused for a controller without the tip PI.
    """
    gains = context.spec.gains
    space = gain_space(name)
    if gains.name == "paper" and not space.paper_applies:
        raise ConfigError(
            f"controller {name} has no 'paper' gains (Table III gives only the tip PI's); "
            "use the tuned set or give kp and ki"
        )
    if context.spec.pi != "tustin" and not space.paper_applies:
        raise ConfigError(
            f"controller {name} has no tip-velocity PI, so pi = {context.spec.pi!r} does not "
            "apply to it (it does to virtual-link, jacobian-transpose, virtual-link-posture)"
        )
    return gains
