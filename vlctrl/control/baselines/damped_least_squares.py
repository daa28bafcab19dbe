r"""``damped-least-squares``: resolved-rate control with a damped inverse.

As ``resolved-rate`` (`vlctrl.control.baselines.resolved_rate`), with J^+ replaced by
the damped least-squares inverse J^T (J J^T + lambda^2 I)^-1 (Nakamura and
Hanafusa; Wampler), which stays bounded near singular configurations at the
price of a tracking error the position term then has to remove. Option
``damping`` lambda [m] (default 0.003 m, about a tenth of the paper arm's
smallest Jacobian singular value at its start pose; the singular values are
printed by ``vlctrl reproduce``'s analysis), plus the options of
resolved-rate.
"""

from __future__ import annotations

from typing import ClassVar

from vlctrl.control.base import ControllerContext
from vlctrl.control.baselines.resolved_rate import DEFAULTS as RESOLVED_RATE_DEFAULTS
from vlctrl.control.baselines.resolved_rate import ResolvedRateController, make_resolved_rate

__all__ = ["DampedLeastSquaresController", "damped_least_squares"]

NAME = "damped-least-squares"
DEFAULTS = {**RESOLVED_RATE_DEFAULTS, "damping": 0.003}


class DampedLeastSquaresController(ResolvedRateController):
    """Resolved-rate with the damped inverse (``damping`` > 0)."""

    name: ClassVar[str] = NAME


def damped_least_squares(context: ControllerContext) -> ResolvedRateController:
    """Resolved-rate with the damped inverse (registered as ``damped-least-squares``)."""
    return make_resolved_rate(context, DEFAULTS, DampedLeastSquaresController)
