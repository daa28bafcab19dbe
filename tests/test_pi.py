"""The PI of Fig. 8: Kp + Ki/s by the bilinear (Tustin) rule, checked against the hand recursion
and against python-control's ``c2d`` (which earlier versions read the coefficients off).

With s -> (2/dt)(z - 1)/(z + 1), C(z) = Kp + Ki (dt/2)(z + 1)/(z - 1), so
U(z)(1 - z^-1) = [(Kp + Ki dt/2) + (Ki dt/2 - Kp) z^-1] E(z), that is

    u[k] = u[k-1] + (Kp + Ki dt/2) e[k] + (Ki dt/2 - Kp) e[k-1],   u[-1] = e[-1] = 0.

Then both PIs' small parts by hand (the Tustin `DiscretePI` and the `ContinuousPI`): who
advances the integral, what they report, and which one a controller spec builds.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vlctrl.control.pi import ContinuousPI, DiscretePI, tip_pi_for
from vlctrl.errors import ConfigError
from vlctrl.scenario.specs import ControllerSpec, Gains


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
    assert pi.direct == pytest.approx(kp + ki * dt / 2, rel=1e-15)
    assert pi.integral_gain == ki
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
    assert (pi.direct, pi.integral_gain, pi.dt, pi.kp, pi.ki) == (3.0, 0.0, 1e-3, 3.0, 0.0)


def test_the_discrete_pi_advances_its_integral_by_dt_times_the_error() -> None:
    pi = DiscretePI.from_gains(2.0, 8.0, 0.25)
    assert (pi.kp, pi.ki, pi.dt, pi.continuous) == (2.0, 8.0, 0.25, False)
    assert pi.integral_step == 0.25
    np.testing.assert_allclose(pi.advance([1.0, -2.0], [4.0, 0.5]), [2.0, -1.875], rtol=1e-15)
    # d = Kp + Ki dt/2 = 3, g = Ki = 8
    np.testing.assert_allclose(pi.output([1.0, 2.0], [0.5, -1.0]), [7.0, -2.0], rtol=1e-12)
    assert pi.parameters() == {"kp": 2.0, "ki": 8.0, "pi_discretisation": "tustin"}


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


def c2d_read_off(kp: float, ki: float, dt: float) -> tuple[float, float]:
    """d and g of ``control.c2d(Kp + Ki/s, dt, "tustin")`` = (b0 z + b1)/(z - 1).

    d = b0 and g = (b0 + b1)/dt, the read-off earlier versions of `DiscretePI` made.
    """
    import control

    discrete = control.c2d(control.tf([kp, ki], [1.0, 0.0]), dt, method="tustin")
    lead = discrete.den[0][0][0]
    num = np.atleast_1d(np.squeeze(discrete.num[0][0])) / lead
    den = np.atleast_1d(np.squeeze(discrete.den[0][0])) / lead
    assert den.tolist() == [1.0, -1.0]
    return float(num[0]), (float(num[0]) + float(num[1])) / dt


EPS = 2.0**-52


@settings(max_examples=300, deadline=None)
@given(
    kp=st.one_of(st.just(0.0), st.floats(1e-6, 1e7)),
    ki=st.floats(1e-6, 1e10),
    dt=st.floats(1e-6, 0.1),
)
def test_the_gains_are_python_controls_c2d_within_its_rounding(
    kp: float, ki: float, dt: float
) -> None:
    # c2d (scipy's cont2discrete and ss2tf) forms b0 as 1 + (b0 - 1), and b0 + b1 from
    # numbers of order max(1, b0): each is off by an eps or two of max(1, b0)
    pi = DiscretePI.from_gains(kp, ki, dt)
    d, g = c2d_read_off(kp, ki, dt)
    scale = max(1.0, abs(d))
    assert abs(pi.direct - d) <= 2 * EPS * scale
    assert abs(pi.integral_gain - g) * dt <= 4 * EPS * scale


@pytest.mark.parametrize(("kp", "ki"), [(0.5, 0.01), (150.0, 1e6), (3.2, 2.1e3)])
def test_the_papers_and_the_tuned_gains_agree_with_c2d(kp: float, ki: float) -> None:
    pi = DiscretePI.from_gains(kp, ki, 1e-4)
    d, g = c2d_read_off(kp, ki, 1e-4)
    assert pi.direct == d  # exactly, for these
    assert pi.integral_gain == pytest.approx(g, rel=1e-10)  # Table III's: 2.9e-11 apart


def test_a_tiny_integral_gain_is_kept_exactly() -> None:
    # Ki dt = 1e-16: c2d's g is 11 % off here with Kp = 1, and with Kp = 0 its numerator
    # loses the z term (the old read-off failed on it)
    for kp in (1.0, 0.0):
        pi = DiscretePI.from_gains(kp, 1e-12, 1e-4)
        assert pi.integral_gain == 1e-12
        assert pi.direct == kp + 0.5e-16


def test_a_run_with_no_proportional_gain_and_a_tiny_integral_one_completes() -> None:
    # Kp = 0, Ki dt = 1e-16: the c2d read-off of earlier versions failed here (IndexError)
    from helpers import short_scenario

    from vlctrl.sim.runner import prepare, run_prepared

    prepared = prepare(
        short_scenario(
            controller={"gains": {"kp": 0.0, "ki": 1e-12}}, sim={"duration": 0.05, "window": [0.02]}
        )
    )
    pi = cast(Any, prepared.controller).pi
    assert (pi.direct, pi.integral_gain) == (0.5e-16, 1e-12)
    recording = run_prepared(prepared)
    assert recording.status == "completed"
    assert np.all(np.abs(recording.tau) < 1e-12)  # the PI's force is ~Ki * (1e-5 m) at most
