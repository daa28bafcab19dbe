"""The PI of Fig. 8: its discrete form is python-control's c2d of Kp + Ki/s."""

from __future__ import annotations

import control
import numpy as np
import pytest

from vlctrl.control.pi import DiscretePI, pi_transfer_function


@pytest.mark.parametrize(
    ("kp", "ki", "dt"), [(0.5, 0.01, 1e-4), (300.0, 3e5, 1e-4), (2.0, 7.0, 0.01)]
)
def test_realisation_is_the_tustin_discretisation(kp: float, ki: float, dt: float) -> None:
    pi = DiscretePI.from_gains(kp, ki, dt)
    expected = control.c2d(pi_transfer_function(kp, ki), dt, method="tustin")
    freqs = np.array([0.1, 1.0, 10.0, 100.0])
    np.testing.assert_allclose(
        pi.transfer_function()(np.exp(1j * freqs * dt)),
        expected(np.exp(1j * freqs * dt)),
        rtol=1e-10,
    )


def test_step_response_integrates_the_error() -> None:
    pi = DiscretePI.from_gains(2.0, 5.0, 0.1)
    integral = 0.0
    outputs = []
    for _ in range(4):  # unit error step
        outputs.append(float(pi.output(1.0, integral)))
        integral += pi.dt * 1.0
    # Tustin: u[k] = Kp + Ki*dt*(k + 1/2)
    np.testing.assert_allclose(outputs, [2.0 + 5.0 * 0.1 * (k + 0.5) for k in range(4)])


def test_zero_integral_gain_is_a_pure_gain() -> None:
    pi = DiscretePI.from_gains(3.0, 0.0, 1e-3)
    assert float(pi.output(2.0, 100.0)) == 6.0
