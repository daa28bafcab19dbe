"""The compiled tip-PI law's array layouts, by hand (docs/mutation.md).

tests/test_compiled.py holds the kernels' torques to the numpy law; these pin what the
torques do not show: the joint-position scratch in the state, the diagnostics row,
an unknown kernel id, and the layouts the kernels index their arrays by (numba does
not bounds-check, so an index past an array's end runs when compiled; the kernels'
Python source raises on it).
"""

from __future__ import annotations

import numpy as np

from vlctrl.arm.kinematics import joint_positions
from vlctrl.control.base import CompiledLaw
from vlctrl.control.kernels import tip_pi_law, virtual_link_map
from vlctrl.control.null_space import Posture
from vlctrl.control.pi import DiscretePI
from vlctrl.control.tip_pi import (
    PARAMS_HEADER,
    STATE_HEADER,
    JacobianTransposeMap,
    TipPIController,
)
from vlctrl.controller import VirtualLinkMap, reduce_chain
from vlctrl.references.trajectories import make_trajectory

LENGTHS = np.array([0.05, 0.04, 0.03, 0.02])
Q = np.array([0.3, -0.5, 0.8, 0.2])
QD = np.array([0.1, 0.2, -0.3, 0.4])


def law_and_controller(split: int) -> tuple[CompiledLaw, TipPIController]:
    pi = DiscretePI.from_gains(2.0, 8.0, 1e-3)
    reference = make_trajectory("circle", {}, np.zeros(2))
    controller = TipPIController("test", VirtualLinkMap(LENGTHS, split), reference, pi)
    controller.reset(Q, QD)
    law = controller.compiled()
    assert law is not None
    return law, controller


def step(law: CompiledLaw, v_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    tau, diag = np.zeros(LENGTHS.shape[0]), np.zeros(law.diagnostics_size)
    tip_pi_law(law.params, law.state, v_ref, Q, QD, tau, diag)
    return tau, diag


def test_the_state_holds_the_joint_positions_after_a_step() -> None:
    law, _ = law_and_controller(2)
    n = LENGTHS.shape[0]
    assert law.state.shape == (STATE_HEADER + 2 * (n + 1),)
    step(law, np.array([0.1, 0.0]))
    p = joint_positions(LENGTHS, Q)
    np.testing.assert_allclose(law.state[STATE_HEADER : STATE_HEADER + n + 1], p[:, 0], atol=1e-15)
    np.testing.assert_allclose(law.state[STATE_HEADER + n + 1 :], p[:, 1], atol=1e-15)


def test_the_diagnostics_row_is_force_integral_then_the_virtual_arm() -> None:
    for split in (1, 3):
        law, controller = law_and_controller(split)
        law.state[:2] = [1e-3, -2e-3]
        controller._integral = np.array([1e-3, -2e-3])
        tau, diag = step(law, controller.reference.velocity(0.0))
        np.testing.assert_allclose(tau, controller.torques(0.0, Q, QD), rtol=1e-9)
        np.testing.assert_allclose(diag[:2], controller.diagnostics()["force"], rtol=1e-12)
        np.testing.assert_allclose(diag[2:4], [1e-3, -2e-3], rtol=1e-15)
        arm = reduce_chain(LENGTHS, Q, split)
        np.testing.assert_allclose(diag[4:6], arm.lengths, rtol=1e-12)
        np.testing.assert_allclose(diag[6:8], arm.angles, rtol=1e-12)


def test_an_unknown_kernel_gives_nan_torques() -> None:
    law, _ = law_and_controller(1)
    law.params[0] = 7.0
    tau, _ = step(law, np.zeros(2))
    assert np.isnan(tau).all()


def test_the_kernels_python_source_gives_the_compiled_numbers() -> None:
    pi = DiscretePI.from_gains(2.0, 8.0, 1e-3)
    reference = make_trajectory("circle", {}, np.zeros(2))
    posture = Posture(1.5, 0.25, np.array([0.1, 0.2, 0.3, 0.4]))
    v_ref = np.array([0.1, -0.05])
    p = joint_positions(LENGTHS, Q)
    n = LENGTHS.shape[0]
    for split in (1, 3):
        runs = []
        for kernel in (virtual_link_map, virtual_link_map.py_func):
            params = np.concatenate([np.zeros(PARAMS_HEADER), LENGTHS, np.zeros(n)])
            state = np.concatenate([np.zeros(STATE_HEADER), p[:, 0], p[:, 1]])
            tau, diag = np.zeros(n), np.zeros(6)
            kernel(params, state, n, split, 0.3, -0.2, tau, diag, 2)
            assert not diag[:2].any()  # the map writes its diagnostics from d0 on
            runs.append((tau, diag))
        np.testing.assert_allclose(runs[1][0], runs[0][0], rtol=1e-12)
        np.testing.assert_allclose(runs[1][1], runs[0][1], rtol=1e-12)
    for torque_map in (VirtualLinkMap(LENGTHS, 2), JacobianTransposeMap(LENGTHS)):
        for with_posture in (None, posture):
            controller = TipPIController("test", torque_map, reference, pi, with_posture)
            controller.reset(Q, QD)
            law = controller.compiled()
            assert law is not None
            steps = []
            for law_kernel in (tip_pi_law, tip_pi_law.py_func):
                state = law.state.copy()
                state[:2] = [1e-3, -2e-3]
                tau, diag = np.zeros(LENGTHS.shape[0]), np.zeros(law.diagnostics_size)
                law_kernel(law.params, state, v_ref, Q, QD, tau, diag)
                steps.append((tau, diag, state))
            for compiled, python in zip(*steps, strict=True):
                np.testing.assert_allclose(python, compiled, rtol=1e-12, atol=1e-18)
