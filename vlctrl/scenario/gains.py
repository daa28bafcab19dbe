"""Named gain sets, and what each controller's two main gains are.

Every controller has two main gains, carried in `vlctrl.scenario.specs.Gains` as
``kp`` (the first) and ``ki`` (the second), so that one tuning procedure
(`vlctrl.studies.tuning`), one ``--kp/--ki`` pair of flags and one ``gains`` table in a
scenario file serve them all. `GAIN_SPACES` says, per controller, what the two
are, their units and the grid `vlctrl.studies.tuning` sweeps:

- tip-PI controllers (``virtual-link``, ``jacobian-transpose``,
  ``virtual-link-posture``): Kp [N s/m] and Ki [N/m] of the PI on tip-velocity
  error (Fig. 8); Ki is gridded as Ki/Kp [rad/s];
- ``resolved-rate``, ``damped-least-squares``: the tip position gain Kx [1/s]
  and the joint servo's velocity gain Kv [N m s/rad];
- ``operational-space``: the task stiffness Kx [1/s^2] (an acceleration per
  metre of error) and the damping ratio zeta [-];
- ``mink``: the joint servo's velocity gain Kv [N m s/rad] and its stiffness
  Kq [N m/rad], gridded as Kq/Kv [rad/s].

Gain sets: ``"paper"`` is Table III exactly (Kp 0.5, Ki 0.01), and exists only
for controllers built on the paper's tip PI; for the others the paper gives no
gains, and asking for them is an error rather than a made-up equivalent.
``"tuned"`` is what `vlctrl tune CONTROLLER` finds by the procedure of
`vlctrl.studies.tuning` (3-link paper arm, Case I circle, 1 N*m peak-torque budget,
gain margin 2); tests/test_tuning.py re-runs it for the virtual-link
controller and fails if the stored value and the procedure disagree.
"""

from __future__ import annotations

from dataclasses import dataclass

from vlctrl.errors import ConfigError
from vlctrl.scenario import paper
from vlctrl.scenario.specs import Gains

__all__ = [
    "GAIN_SET_NAMES",
    "GAIN_SPACES",
    "PAPER_GAINS",
    "TUNED_GAINS",
    "GainSpace",
    "describe_gains",
    "gain_space",
    "named_gains",
    "paper_gains_apply",
]

PAPER_GAINS = Gains(kp=paper.KP, ki=paper.KI, name="paper")

_LOG_GRID = (1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0)


@dataclass(frozen=True)
class GainSpace:
    """A controller's two main gains: their names, units and tuning grid.

    Attributes:
        first: Name of the first gain (``Gains.kp``), e.g. ``"Kp"``.
        first_unit: Its unit.
        second: Name of the second gain (``Gains.ki``).
        second_unit: Its unit.
        first_grid: Values of the first gain the tuning sweep tries.
        second_grid: Values of the second gain tried, or of second/first if
            ``second_per_first``.
        second_per_first: Whether ``second_grid`` holds ratios second/first.
        ratio_unit: Unit of that ratio.
        paper_applies: Whether Table III's Kp, Ki are this controller's gains.
        parameter_names: The names the controller's ``parameters()`` give the two.
    """

    first: str
    first_unit: str
    second: str
    second_unit: str
    first_grid: tuple[float, ...]
    second_grid: tuple[float, ...]
    second_per_first: bool
    ratio_unit: str
    paper_applies: bool
    parameter_names: tuple[str, str]

    def grid(self) -> list[tuple[float, float]]:
        """Every (first, second) pair of the sweep, first gain outermost."""
        return [
            (a, a * b if self.second_per_first else b)
            for a in self.first_grid
            for b in self.second_grid
        ]

    def describe(self, gains: Gains) -> str:
        """E.g. ``"Kp = 300 N s/m, Ki = 3e+05 N/m"``."""

        def one(name: str, value: float, unit: str) -> str:
            return f"{name} = {value:g}" + ("" if unit == "-" else f" {unit}")

        return (
            f"{one(self.first, gains.kp, self.first_unit)}, "
            f"{one(self.second, gains.ki, self.second_unit)}"
        )


_TIP_PI = GainSpace(
    first="Kp",
    first_unit="N s/m",
    second="Ki",
    second_unit="N/m",
    first_grid=_LOG_GRID,
    second_grid=_LOG_GRID,
    second_per_first=True,
    ratio_unit="rad/s",
    paper_applies=True,
    parameter_names=("kp", "ki"),
)
_RESOLVED_RATE = GainSpace(
    first="Kx",
    first_unit="1/s",
    second="Kv",
    second_unit="N m s/rad",
    first_grid=_LOG_GRID,
    second_grid=(0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0),
    second_per_first=False,
    ratio_unit="",
    paper_applies=False,
    parameter_names=("position_gain", "servo_gain"),
)

GAIN_SPACES: dict[str, GainSpace] = {
    "virtual-link": _TIP_PI,
    "jacobian-transpose": _TIP_PI,
    "virtual-link-posture": _TIP_PI,
    "resolved-rate": _RESOLVED_RATE,
    "damped-least-squares": _RESOLVED_RATE,
    "operational-space": GainSpace(
        first="Kx",
        first_unit="1/s^2",
        second="zeta",
        second_unit="-",
        first_grid=(1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8),
        second_grid=(0.25, 0.5, 0.7, 1.0, 1.4, 2.0, 3.0),
        second_per_first=False,
        ratio_unit="",
        paper_applies=False,
        parameter_names=("stiffness", "damping_ratio"),
    ),
    "mink": GainSpace(
        first="Kv",
        first_unit="N m s/rad",
        second="Kq",
        second_unit="N m/rad",
        first_grid=(0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0),
        second_grid=_LOG_GRID,
        second_per_first=True,
        ratio_unit="rad/s",
        paper_applies=False,
        parameter_names=("servo_gain", "servo_stiffness"),
    ),
}

# What `vlctrl tune CONTROLLER` printed (the procedure of vlctrl.tuning); see docs/benchmark.md.
TUNED_GAINS: dict[str, Gains] = {
    "virtual-link": Gains(kp=300.0, ki=300000.0, name="tuned"),
    "jacobian-transpose": Gains(kp=300.0, ki=300000.0, name="tuned"),
    "virtual-link-posture": Gains(kp=300.0, ki=300000.0, name="tuned"),
    "resolved-rate": Gains(kp=300.0, ki=0.3, name="tuned"),
    "damped-least-squares": Gains(kp=300.0, ki=0.3, name="tuned"),
    "operational-space": Gains(kp=1e5, ki=0.25, name="tuned"),
    "mink": Gains(kp=0.3, ki=300.0, name="tuned"),
}

GAIN_SET_NAMES = ("paper", "tuned")


def gain_space(controller: str) -> GainSpace:
    """The two main gains of ``controller``; ConfigError if it has none registered."""
    try:
        return GAIN_SPACES[controller]
    except KeyError:
        raise ConfigError(
            f"controller {controller!r} does not name its gains (known: {', '.join(GAIN_SPACES)})"
        ) from None


def paper_gains_apply(controller: str) -> bool:
    """Whether Table III's gains are ``controller``'s (it has the paper's tip PI)."""
    space = GAIN_SPACES.get(controller)
    return space is None or space.paper_applies


def describe_gains(controller: str, gains: Gains) -> str:
    """The gains with their names and units for ``controller``."""
    space = GAIN_SPACES.get(controller, _TIP_PI)
    return space.describe(gains)


def named_gains(name: str, controller: str = "virtual-link") -> Gains:
    """The gain set ``name`` for ``controller``; ConfigError naming the valid choices otherwise."""
    if name == "paper":
        if not paper_gains_apply(controller):
            space = GAIN_SPACES[controller]
            raise ConfigError(
                f"controller {controller} has no 'paper' gains (Table III gives only the "
                f"tip PI's Kp and Ki, which {controller} does not have): use gains = "
                f"'tuned' (--gains tuned) or a table kp = {space.first} "
                f"[{space.first_unit}], ki = {space.second} [{space.second_unit}]"
            )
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
