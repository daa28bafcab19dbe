"""The PI of Fig. 8: Kp + Ki/s by the bilinear (Tustin) rule, checked against the hand recursion.

With s -> (2/dt)(z - 1)/(z + 1), C(z) = Kp + Ki (dt/2)(z + 1)/(z - 1), so
U(z)(1 - z^-1) = [(Kp + Ki dt/2) + (Ki dt/2 - Kp) z^-1] E(z), that is

    u[k] = u[k-1] + (Kp + Ki dt/2) e[k] + (Ki dt/2 - Kp) e[k-1],   u[-1] = e[-1] = 0.
"""

from __future__ import annotations

import numpy as np
import pytest

from vlctrl.control.pi import DiscretePI


def tustin_by_hand(kp: float, ki: float, dt: float, errors: list[float]) -> list[float]:
    """The difference equation above, in plain floats."""
    outputs = []
    u_prev = e_prev = 0.0
    for e in errors:
        u = u_prev + (kp + ki * dt / 2) * e + (ki * dt / 2 - kp) * e_prev
        outputs.append(u)
        u_prev, e_prev = u, e
    return outputs


@pytest.mark.parametrize(
    ("kp", "ki", "dt"), [(0.5, 0.01, 1e-4), (300.0, 3e5, 1e-4), (2.0, 7.0, 0.01)]
)
def test_outputs_follow_the_tustin_difference_equation(kp: float, ki: float, dt: float) -> None:
    rng = np.random.default_rng(4)
    errors = rng.uniform(-0.2, 0.2, (40, 2))  # tip-velocity errors [m/s], both axes at once
    pi = DiscretePI.from_gains(kp, ki, dt)
    integral = np.zeros(2)  # as the controller runs it: F = output(e, x), then x += dt e
    outputs = []
    for e in errors:
        outputs.append(pi.output(e, integral))
        integral = integral + dt * e
    for axis in (0, 1):
        expected = tustin_by_hand(kp, ki, dt, [float(v) for v in errors[:, axis]])
        np.testing.assert_allclose(np.array(outputs)[:, axis], expected, rtol=1e-11, atol=1e-15)
    # the realisation's constants are the hand coefficients: d = Kp + Ki dt/2, g = Ki
    assert pi.direct == pytest.approx(kp + ki * dt / 2, rel=1e-12)
    assert pi.integral_gain == pytest.approx(ki, rel=1e-12)
    num, den = pi.transfer_function().num[0][0], pi.transfer_function().den[0][0]
    np.testing.assert_allclose(num, [kp + ki * dt / 2, ki * dt / 2 - kp], rtol=1e-11)
    np.testing.assert_allclose(den, [1.0, -1.0])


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
