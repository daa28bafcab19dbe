"""The two PIs' small parts by hand: who advances the integral, what they report.

See docs/mutation.md.
"""

from __future__ import annotations

import numpy as np
import pytest

from vlctrl.control.pi import ContinuousPI, DiscretePI, tip_pi_for
from vlctrl.errors import ConfigError
from vlctrl.scenario.specs import ControllerSpec, Gains


def test_the_discrete_pi_advances_its_integral_by_dt_times_the_error() -> None:
    pi = DiscretePI.from_gains(2.0, 8.0, 0.25)
    assert (pi.kp, pi.ki, pi.dt, pi.continuous) == (2.0, 8.0, 0.25, False)
    assert pi.integral_step == 0.25
    np.testing.assert_allclose(pi.advance([1.0, -2.0], [4.0, 0.5]), [2.0, -1.875], rtol=1e-15)
    # d = Kp + Ki dt/2 = 3, g = Ki = 8
    np.testing.assert_allclose(pi.output([1.0, 2.0], [0.5, -1.0]), [7.0, -2.0], rtol=1e-12)
    assert pi.parameters() == {"kp": 2.0, "ki": 8.0, "pi_discretisation": "tustin"}


def test_a_discrete_pi_without_integral_gain_is_kp() -> None:
    pi = DiscretePI.from_gains(3.0, 0.0, 0.5)
    assert (pi.direct, pi.integral_gain, pi.dt, pi.kp, pi.ki) == (3.0, 0.0, 0.5, 3.0, 0.0)


@pytest.mark.parametrize("dt", [0.0, -1e-3])
def test_a_pi_needs_a_positive_step(dt: float) -> None:
    with pytest.raises(ConfigError, match="positive"):
        DiscretePI.from_gains(1.0, 1.0, dt)


def test_the_continuous_pi_leaves_its_integral_to_mujoco() -> None:
    pi = ContinuousPI(2.0, 8.0, 0.25)
    assert (pi.direct, pi.integral_gain, pi.integral_step, pi.continuous) == (2.0, 8.0, 0.0, True)
    integral = np.array([1, -2])
    advanced = pi.advance(integral, [4.0, 0.5])
    assert advanced.dtype == np.float64
    np.testing.assert_array_equal(advanced, [1.0, -2.0])
    np.testing.assert_allclose(pi.output([1.0, 2.0], [0.5, -1.0]), [6.0, -4.0], rtol=1e-15)
    assert pi.parameters() == {"kp": 2.0, "ki": 8.0, "pi_discretisation": "continuous"}


@pytest.mark.parametrize(("kind", "cls"), [("tustin", DiscretePI), ("continuous", ContinuousPI)])
def test_tip_pi_for_builds_the_pi_the_spec_names(kind: str, cls: type) -> None:
    spec = ControllerSpec(gains=Gains(kp=4.0, ki=6.0, name="custom"), pi=kind)
    pi = tip_pi_for(spec, 0.01)
    assert isinstance(pi, cls)
    assert (pi.kp, pi.ki, pi.dt) == (4.0, 6.0, 0.01)
