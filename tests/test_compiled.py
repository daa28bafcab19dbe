"""The compiled law and loop against the readable numpy ones."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import short_scenario

from vlctrl.arm.kinematics import tip_jacobian, tip_velocity
from vlctrl.control.kernels import JACOBIAN_TRANSPOSE_MAP, VIRTUAL_LINK_MAP, tip_pi_law
from vlctrl.control.pi import DiscretePI
from vlctrl.controller import VirtualLinkController, tip_pi_compiled_law, virtual_link_torques
from vlctrl.sim.loop import run_closed_loop
from vlctrl.sim.runner import prepare


@pytest.mark.parametrize("seed", range(25))
def test_kernel_torques_equal_the_numpy_law(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 21))
    lengths = rng.uniform(0.005, 0.08, n)
    q, qd = rng.uniform(-np.pi, np.pi, n), rng.normal(size=n)
    v_ref, integral = rng.normal(size=2) * 0.1, rng.normal(size=2) * 1e-3
    pi = DiscretePI.from_gains(float(rng.uniform(0.1, 500)), float(rng.uniform(0, 1e5)), 1e-4)
    force = pi.output(v_ref - tip_velocity(lengths, q, qd), integral)
    for split in range(1, n):
        for torque_map in (VIRTUAL_LINK_MAP, JACOBIAN_TRANSPOSE_MAP):
            law = tip_pi_compiled_law(torque_map, lengths, pi, integral, split)
            tau, diag = np.zeros(n), np.zeros(law.diagnostics_size)
            tip_pi_law(law.params, law.state, v_ref, q, qd, tau, diag)
            expected = (
                virtual_link_torques(lengths, q, force, split)
                if torque_map == VIRTUAL_LINK_MAP
                else tip_jacobian(lengths, q).T @ force
            )
            np.testing.assert_allclose(tau, expected, rtol=1e-10, atol=1e-14)
            np.testing.assert_allclose(diag[:2], force, rtol=1e-12)
            np.testing.assert_allclose(
                law.state[:2], integral + pi.dt * (v_ref - tip_velocity(lengths, q, qd))
            )


@pytest.mark.parametrize(
    "overrides",
    [
        {},
        {
            "arm": {"links": 5, "lengths": [0.05, 0.04, 0.03, 0.03, 0.02], "plane": "vertical"},
            "controller": {"reduction": "virtual-virtual", "gains": "tuned"},
        },
    ],
)
def test_compiled_loop_runs_the_same_numbers_as_the_python_loop(overrides: dict) -> None:
    scenario = short_scenario(**overrides)
    prepared = prepare(scenario)
    steps = 2000
    fast = run_closed_loop(prepared.model, prepared.controller, steps, reference=prepared.reference)
    slow = run_closed_loop(
        prepared.model, prepared.controller, steps, reference=prepared.reference, compiled=False
    )
    assert isinstance(prepared.controller, VirtualLinkController)
    assert fast.steps == slow.steps == steps
    np.testing.assert_allclose(fast.q, slow.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.tau, slow.tau, rtol=1e-9, atol=1e-15)
