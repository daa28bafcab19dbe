"""Named PI gain sets: "paper" (Table III exactly) and "tuned" (by `vlctrl.tuning`, per controller).

The tuned values below are what `vlctrl tune CONTROLLER` prints for the
procedure in `vlctrl.tuning` (3-link paper arm, Case I circle, 1 N*m torque
budget); tests/test_tuning.py re-runs it for the virtual-link controller and
fails if the two disagree.
"""

from __future__ import annotations

from vlctrl import paper
from vlctrl.config import Gains
from vlctrl.errors import ConfigError

__all__ = ["GAIN_SET_NAMES", "PAPER_GAINS", "TUNED_GAINS", "named_gains"]

PAPER_GAINS = Gains(kp=paper.KP, ki=paper.KI, name="paper")

TUNED_GAINS: dict[str, Gains] = {
    "virtual-link": Gains(kp=300.0, ki=300000.0, name="tuned"),
}

GAIN_SET_NAMES = ("paper", "tuned")


def named_gains(name: str, controller: str = "virtual-link") -> Gains:
    """The gain set ``name`` for ``controller``; ConfigError naming the valid choices otherwise."""
    if name == "paper":
        return PAPER_GAINS
    if name == "tuned":
        try:
            return TUNED_GAINS[controller]
        except KeyError:
            raise ConfigError(
                f"no tuned gains for controller {controller!r} (tuned: {', '.join(TUNED_GAINS)}); "
                f"run `vlctrl tune {controller}`"
            ) from None
    raise ConfigError(f"unknown gain set {name!r} (valid: {', '.join(GAIN_SET_NAMES)})")
