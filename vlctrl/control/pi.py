"""The PI corrector of Fig. 8, run per axis, in two forms: digital (Tustin) and continuous.

Section IV: e = v_ref - v_tip, F = Kp*e + Ki*integral(e dt).

- `DiscretePI` (``pi = "tustin"``, the default): the transfer function
  Kp + Ki/s discretised at the control step with the bilinear (Tustin) rule
  (`DiscretePI.from_gains`), run in the realisation whose state is the running integral of
  the error (so that the state logged as "integral" is in metres, not in a
  realisation's arbitrary units), its output held over the step: what a
  digital controller at 10 kHz runs.
- `ContinuousPI` (``pi = "continuous"``): the PI as the paper's bond-graph
  simulation runs it, its integral a state of the closed loop.

Both give F = d*e + g*x with x the integral state; they differ in d, g and in
who advances x (`integral_step`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vlctrl.errors import ConfigError

if TYPE_CHECKING:
    import control

    from vlctrl.scenario.specs import ControllerSpec

# python-control is imported only where it is used (the transfer functions below, for checks
# and the reproduction's loop analysis): importing it loads scipy.signal and pyplot, seconds of
# start-up a run should not pay (docs/performance.md).

__all__ = ["PI", "ContinuousPI", "DiscretePI", "pi_transfer_function", "tip_pi_for"]


def pi_transfer_function(kp: float, ki: float) -> control.TransferFunction:
    """The continuous PI, C(s) = Kp + Ki/s = (Kp*s + Ki)/s."""
    import control

    return control.tf([kp, ki], [1.0, 0.0])


@dataclass(frozen=True)
class DiscretePI:
    """Kp + Ki/s discretised with Tustin: u[k] = d*e[k] + g*x[k], x[k+1] = x[k] + dt*e[k].

    ``x`` is the integral of the error up to step k (rectangle rule) [m]; the
    Tustin half-step correction sits in ``d`` (= Kp + Ki*dt/2), and ``g`` = Ki.

    Attributes:
        kp: Proportional gain [N/(m/s)].
        ki: Integral gain [N/m].
        dt: Sample time [s].
        direct: d = Kp + Ki dt/2 [N/(m/s)], the discrete transfer function's b0.
        integral_gain: g = Ki [N/m], (b0 + b1)/dt of the same.
    """

    kp: float
    ki: float
    dt: float
    direct: float
    integral_gain: float
    continuous: ClassVar[bool] = False

    @classmethod
    def from_gains(cls, kp: float, ki: float, dt: float) -> DiscretePI:
        """Discretise Kp + Ki/s at ``dt`` by Tustin's rule: d = Kp + Ki dt/2, g = Ki.

        With s -> (2/dt)(z - 1)/(z + 1), C(z) = (b0 z + b1)/(z - 1) with b0 = Kp + Ki dt/2
        and b1 = Ki dt/2 - Kp (tests/test_pi.py works the difference equation by hand), so
        d = b0 and g = (b0 + b1)/dt = Ki. Written out rather than read off
        ``control.c2d``: c2d goes through the state space and back (scipy's
        ``cont2discrete``), so its g carries a rounding error of about eps/(Ki dt) relative,
        which grows without bound as Ki dt shrinks, and importing python-control would add
        its start-up to every run. tests/test_pi.py holds these to c2d's within that
        rounding.
        """
        if dt <= 0:
            raise ConfigError(f"PI sample time must be positive, got {dt}")
        return cls(kp=kp, ki=ki, dt=dt, direct=kp + 0.5 * (ki * dt), integral_gain=ki)

    @property
    def integral_step(self) -> float:
        """How far the controller itself advances x per step and unit error [s]: dt."""
        return self.dt

    def output(self, error: ArrayLike, integral: ArrayLike) -> NDArray[np.float64]:
        """F = d*e + g*x [N], for error e [m/s] and integral state x [m], any shape."""
        return self.direct * np.asarray(error) + self.integral_gain * np.asarray(integral)

    def advance(self, integral: ArrayLike, error: ArrayLike) -> NDArray[np.float64]:
        """The integral state after this step, x[k+1] = x[k] + dt e[k] [m]."""
        return np.asarray(integral) + self.integral_step * np.asarray(error)

    def parameters(self) -> dict[str, float | str]:
        """The PI's settings as plain values, for results files."""
        return {"kp": self.kp, "ki": self.ki, "pi_discretisation": "tustin"}

    def transfer_function(self) -> control.TransferFunction:
        """The discrete transfer function this filter realises (for checks)."""
        import control

        return control.tf(
            [self.direct, self.integral_gain * self.dt - self.direct], [1.0, -1.0], self.dt
        )


@dataclass(frozen=True)
class ContinuousPI:
    r"""Kp + Ki/s in continuous time, as the paper simulates Fig. 8: F = Kp e + Ki x, x' = e.

    The integral x is a state of the closed loop that MuJoCo's integrator
    advances with the arm (`vlctrl.sim.loop`), and the law is evaluated at
    every evaluation of the dynamics (each RK4 stage): no sampling, no hold.
    The controller itself never advances x (`integral_step` is 0); every
    reference starts at the tip, so x equals the tip-position error.

    Attributes:
        kp: Proportional gain [N/(m/s)].
        ki: Integral gain [N/m].
        dt: Control step [s] (at which the run is recorded; the PI does not sample).
    """

    kp: float
    ki: float
    dt: float
    continuous: ClassVar[bool] = True

    @property
    def direct(self) -> float:
        """The gain on the error itself [N/(m/s)]: Kp."""
        return self.kp

    @property
    def integral_gain(self) -> float:
        """The gain on the integral state [N/m]: Ki."""
        return self.ki

    @property
    def integral_step(self) -> float:
        """0: MuJoCo, not the controller, integrates x."""
        return 0.0

    def output(self, error: ArrayLike, integral: ArrayLike) -> NDArray[np.float64]:
        """F = Kp e + Ki x [N], for error e [m/s] and integral state x [m], any shape."""
        return self.kp * np.asarray(error) + self.ki * np.asarray(integral)

    def advance(self, integral: ArrayLike, error: ArrayLike) -> NDArray[np.float64]:
        """The integral unchanged: it is the closed loop's state, integrated by MuJoCo."""
        return np.asarray(integral, dtype=float)

    def parameters(self) -> dict[str, float | str]:
        """The PI's settings as plain values, for results files."""
        return {"kp": self.kp, "ki": self.ki, "pi_discretisation": "continuous"}


PI = DiscretePI | ContinuousPI


def tip_pi_for(spec: ControllerSpec, dt: float) -> PI:
    """The PI a tip-PI controller of ``spec`` runs (``spec.pi``) at control step ``dt`` [s]."""
    if spec.pi == "continuous":
        return ContinuousPI(spec.gains.kp, spec.gains.ki, dt)
    return DiscretePI.from_gains(spec.gains.kp, spec.gains.ki, dt)
