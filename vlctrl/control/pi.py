"""The PI corrector of Fig. 8, built with python-control and run per axis.

Section IV: e = v_ref - v_tip, F = Kp*e + Ki*integral(e dt). The transfer
function Kp + Ki/s is discretised at the control step with the bilinear
(Tustin) rule by `control.c2d`; the discrete filter is then run in the
realisation whose state is the running integral of the error, so that the state
logged as "integral" is in metres, not in a realisation's arbitrary units.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vlctrl.errors import ConfigError

if TYPE_CHECKING:
    import control

    from vlctrl.scenario.specs import ControllerSpec

# python-control is imported where it is used: it costs ~2 s (scipy.signal, pyplot), which
# commands that run nothing (list, model, inspect) should not pay.

__all__ = ["DiscretePI", "pi_transfer_function", "tip_pi_for"]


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
        direct: d [N/(m/s)], from the discrete transfer function's numerator.
        integral_gain: g [N/m], from the same.
    """

    kp: float
    ki: float
    dt: float
    direct: float
    integral_gain: float

    @classmethod
    def from_gains(cls, kp: float, ki: float, dt: float) -> DiscretePI:
        """Discretise Kp + Ki/s at ``dt`` with python-control and read off d and g."""
        if dt <= 0:
            raise ConfigError(f"PI sample time must be positive, got {dt}")
        if ki == 0.0:  # the tf would cancel to a pure gain; no integrator to discretise
            return cls(kp=kp, ki=ki, dt=dt, direct=kp, integral_gain=0.0)
        import control

        discrete = control.c2d(pi_transfer_function(kp, ki), dt, method="tustin")
        num = np.atleast_1d(np.squeeze(discrete.num[0][0])) / discrete.den[0][0][0]
        den = np.atleast_1d(np.squeeze(discrete.den[0][0])) / discrete.den[0][0][0]
        # (b0 z + b1) / (z - 1): b0 is the direct term, b0 + b1 = Ki*dt the integral step.
        if den.shape != (2,) or not np.isclose(den[1], -1.0):
            raise ConfigError(f"unexpected discretised PI denominator {den}")
        b0, b1 = float(num[0]), float(num[1])
        return cls(kp=kp, ki=ki, dt=dt, direct=b0, integral_gain=(b0 + b1) / dt)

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


def tip_pi_for(spec: ControllerSpec, dt: float) -> DiscretePI:
    """The PI a tip-PI controller of ``spec`` runs at control step ``dt`` [s]."""
    return DiscretePI.from_gains(spec.gains.kp, spec.gains.ki, dt)
