"""The virtual-link reduction and torque map (Section IV) against the paper's equations.

Then the tip-PI controller's and the maps' small parts by hand: validation,
diagnostics, parameters and the linear map (the compiled law's in tests/test_law.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import short_scenario

from vlctrl.arm.kinematics import joint_positions, tip_jacobian, tip_position
from vlctrl.control.null_space import Posture
from vlctrl.control.pi import ContinuousPI, DiscretePI
from vlctrl.control.tip_pi import JacobianTransposeMap, TipPIController
from vlctrl.controller import (
    VirtualLinkMap,
    fold_links,
    reduce_chain,
    virtual_angle_jacobian,
    virtual_jacobian,
    virtual_link_torques,
)
from vlctrl.errors import ConfigError
from vlctrl.references.trajectories import make_trajectory
from vlctrl.sim.runner import prepare


def virtual_tip(arm) -> np.ndarray:  # type: ignore[no-untyped-def]
    (l1, l2), (a1, a2) = arm
    return np.array(
        [l1 * math.cos(a1) + l2 * math.cos(a1 + a2), l1 * math.sin(a1) + l2 * math.sin(a1 + a2)]
    )


@pytest.mark.parametrize("seed", range(40))
def test_reduction_keeps_the_real_tip(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 21))
    lengths = rng.uniform(0.005, 0.1, n)
    q = rng.uniform(-math.pi, math.pi, n)
    for split in range(1, n):
        arm = reduce_chain(lengths, q, split)
        np.testing.assert_allclose(virtual_tip(arm), tip_position(lengths, q), atol=1e-14)
        # the first link ends where real link `split` ends
        p = joint_positions(lengths, q)
        first_end = arm.lengths[0] * np.array([math.cos(arm.angles[0]), math.sin(arm.angles[0])])
        np.testing.assert_allclose(first_end, p[split], atol=1e-14)


def test_reduction_returns_plain_floats() -> None:
    arm = reduce_chain([0.044] * 3, [0.7] * 3)
    assert arm._fields == ("lengths", "angles")
    assert all(isinstance(v, float) for v in (*arm.lengths, *arm.angles))


def test_three_equal_links_reduce_to_eqs_14_to_16() -> None:
    rng = np.random.default_rng(7)
    length = 0.044
    for theta in rng.uniform(-3.0, 3.0, (50, 3)):
        arm = reduce_chain([length] * 3, theta, split=1)
        lv = math.sqrt(2 * length**2 + 2 * length**2 * math.cos(theta[2]))  # eq. (14)
        zeta1 = theta[2] / 2  # eq. (15)
        assert arm.lengths == pytest.approx((length, lv), rel=1e-13)
        assert arm.angles[0] == pytest.approx(theta[0], abs=1e-13)
        assert arm.angles[1] == pytest.approx(theta[1] + zeta1, abs=1e-13)  # "(zeta1 + theta2)"
        x = length * math.cos(theta[0]) + lv * math.cos(theta[0] + theta[1] + zeta1)  # eq. (16a)
        y = length * math.sin(theta[0]) + lv * math.sin(theta[0] + theta[1] + zeta1)  # eq. (16b)
        np.testing.assert_allclose([x, y], tip_position([length] * 3, theta), atol=1e-15)


def test_fold_uses_the_triangle_for_unequal_links() -> None:
    # Two links L, Lv at angle alpha: zeta is the triangle's angle at the joint, not alpha/2.
    length, alpha = fold_links([0.03, 0.05], [0.0, 1.0])
    zeta = math.atan2(0.05 * math.sin(1.0), 0.03 + 0.05 * math.cos(1.0))
    assert float(alpha) == pytest.approx(zeta, abs=1e-15)
    assert zeta != pytest.approx(0.5)
    assert float(length) == pytest.approx(
        math.sqrt(0.03**2 + 0.05**2 + 2 * 0.03 * 0.05 * math.cos(1.0))
    )


def test_virtual_jacobian_is_the_derivative_of_eq_16() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        lengths, angles = rng.uniform(0.01, 0.1, 2), rng.uniform(-3, 3, 2)
        h = 1e-7
        numeric = np.zeros((2, 2))
        for j in range(2):
            step = np.zeros(2)
            step[j] = h
            numeric[:, j] = (
                virtual_tip((lengths, angles + step)) - virtual_tip((lengths, angles - step))
            ) / (2 * h)
        np.testing.assert_allclose(virtual_jacobian(lengths, angles), numeric, atol=1e-8)


@pytest.mark.parametrize("seed", range(10))
def test_angle_chain_rule_is_the_derivative_of_the_reduction(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(2, 12))
    lengths = rng.uniform(0.01, 0.06, n)
    q = rng.uniform(-1.5, 1.5, n)
    h = 1e-7
    for split in range(1, n):
        numeric = np.zeros((2, n))
        for i in range(n):
            step = np.zeros(n)
            step[i] = h
            plus = np.array(reduce_chain(lengths, q + step, split).angles)
            minus = np.array(reduce_chain(lengths, q - step, split).angles)
            numeric[:, i] = (plus - minus) / (2 * h)
        np.testing.assert_allclose(virtual_angle_jacobian(lengths, q, split), numeric, atol=1e-6)


def test_three_equal_links_torques_are_eqs_17_18_with_half_at_joint_3() -> None:
    rng = np.random.default_rng(11)
    length = 0.044
    for _ in range(30):
        theta = rng.uniform(-3, 3, 3)
        force = rng.normal(size=2)
        chain = virtual_angle_jacobian([length] * 3, theta)
        np.testing.assert_allclose(chain, np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.5]]), atol=1e-14)
        lv = math.sqrt(2 * length**2 * (1 + math.cos(theta[2])))
        phi = theta[0] + theta[1] + theta[2] / 2
        mu13 = -length * math.sin(theta[0]) - lv * math.sin(phi)
        mu14 = length * math.cos(theta[0]) + lv * math.cos(phi)
        mu15 = -length * math.sin(theta[0])
        mu16 = length * math.cos(theta[0])
        tau1 = mu13 * force[0] + mu14 * force[1]
        tau2 = (mu13 - mu15) * force[0] + (mu14 - mu16) * force[1]
        np.testing.assert_allclose(
            virtual_link_torques([length] * 3, theta, force),
            [tau1, tau2, 0.5 * tau2],
            rtol=1e-12,
            atol=1e-16,
        )


def test_virtual_link_map_differs_from_jacobian_transpose_only_where_lengths_vary() -> None:
    rng = np.random.default_rng(5)
    lengths = rng.uniform(0.02, 0.05, 4)
    q = rng.uniform(-1, 1, 4)
    force = rng.normal(size=2)
    virtual = virtual_link_torques(lengths, q, force, split=1)
    transpose = tip_jacobian(lengths, q).T @ force
    # joints 1 and 2 see the whole virtual link rotate: the same as J^T
    np.testing.assert_allclose(virtual[:2], transpose[:2], rtol=1e-12)
    assert not np.allclose(virtual[2:], transpose[2:])


def test_two_links_are_their_own_virtual_arm() -> None:
    lengths, q, force = np.array([0.05, 0.03]), np.array([0.4, -0.9]), np.array([0.3, -0.2])
    np.testing.assert_allclose(
        virtual_link_torques(lengths, q, force), tip_jacobian(lengths, q).T @ force, rtol=1e-12
    )


def test_torques_broadcast_over_a_batch() -> None:
    rng = np.random.default_rng(8)
    lengths = rng.uniform(0.02, 0.05, 5)
    q, force = rng.uniform(-1, 1, (7, 5)), rng.normal(size=(7, 2))
    batched = virtual_link_torques(lengths, q, force, split=2)
    for i in range(7):
        np.testing.assert_allclose(batched[i], virtual_link_torques(lengths, q[i], force[i], 2))


@pytest.mark.parametrize("split", [0, 3, -1])
def test_bad_split_is_refused(split: int) -> None:
    with pytest.raises(ConfigError, match="split"):
        reduce_chain([0.04] * 3, [0.1] * 3, split)


def test_one_link_is_refused() -> None:
    with pytest.raises(ConfigError, match="at least 2 links"):
        reduce_chain([0.04], [0.1])


# ---------------------------------------------------------------------------
# The tip-PI controller and the maps, part by part

MAP_LENGTHS = np.array([0.05, 0.04, 0.03])
Q = np.array([0.3, -0.5, 0.8])


@pytest.mark.parametrize(
    ("lengths", "q", "message"),
    [
        ([0.04, 0.04], [0.1], r"must both be \(N,\)"),
        ([[0.04, 0.04]], [[0.1, 0.1]], r"must both be \(N,\)"),
        ([0.04, 0.0], [0.1, 0.1], "positive and finite"),
        ([0.04, -0.01], [0.1, 0.1], "positive and finite"),
        ([0.04, math.inf], [0.1, 0.1], "positive and finite"),
        ([0.04, 0.04], [0.1, math.nan], "joint angles must be finite"),
    ],
)
def test_reduce_chain_refuses_bad_input(lengths: list, q: list, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        reduce_chain(lengths, q)


def test_splits_are_checked_everywhere() -> None:
    assert reduce_chain([0.04] * 3, [0.1] * 3, split=2).lengths[1] == pytest.approx(0.04)
    for bad in (0, 3):
        with pytest.raises(ConfigError, match=r"split must be in 1\.\.2 for 3 links"):
            virtual_link_torques([0.04] * 3, [0.1] * 3, [1.0, 0.0], bad)
        with pytest.raises(ConfigError, match="split"):
            virtual_angle_jacobian([0.04] * 3, [0.1] * 3, bad)
        with pytest.raises(ConfigError, match="split"):
            VirtualLinkMap([0.04] * 3, bad)
    with pytest.raises(ConfigError, match="at least 2 links, got 1"):
        VirtualLinkMap([0.04], 1)


def test_a_fold_of_two_links_is_the_triangle() -> None:
    # L = 3, Lv = 4 at 90 degrees: the chord is 5 long at atan2(4, 3) from the first link
    length, angle = fold_links([3.0, 4.0], [0.2, math.pi / 2])
    assert float(length) == pytest.approx(5.0, rel=1e-15)
    assert float(angle) == pytest.approx(0.2 + math.atan2(4.0, 3.0), rel=1e-15)
    one_length, one_angle = fold_links([2.0], [0.7])  # one link folds to itself
    assert (float(one_length), float(one_angle)) == (2.0, 0.7)


def test_the_virtual_arm_is_the_chord_for_each_split() -> None:
    p = np.array([[0.0, 0.0]])
    angle = 0.0
    for length, joint in zip(MAP_LENGTHS, Q, strict=True):
        angle += joint
        p = np.vstack([p, p[-1] + length * np.array([math.cos(angle), math.sin(angle)])])
    for split in (1, 2):
        arm = reduce_chain(MAP_LENGTHS, Q, split)
        first, second = p[split] - p[0], p[3] - p[split]
        assert arm.lengths == pytest.approx((np.hypot(*first), np.hypot(*second)), rel=1e-12)
        psi1, psi2 = math.atan2(first[1], first[0]), math.atan2(second[1], second[0])
        assert arm.angles == pytest.approx((psi1, psi2 - psi1), rel=1e-12)
        diagnostics = VirtualLinkMap(MAP_LENGTHS, split).diagnostics(Q)
        np.testing.assert_allclose(diagnostics["virtual_lengths"], arm.lengths, rtol=1e-12)
        np.testing.assert_allclose(diagnostics["virtual_angles"], arm.angles, rtol=1e-12)


def test_the_maps_matrix_is_their_torques_per_unit_effort() -> None:
    q = np.stack([Q, Q[::-1]])  # a batch of two arms
    for torque_map in (VirtualLinkMap(MAP_LENGTHS, 2), JacobianTransposeMap(MAP_LENGTHS)):
        matrix = torque_map.matrix(q)
        assert matrix.shape == (2, 3, 2)
        for b in range(2):
            for axis in range(2):
                unit = np.eye(2)[axis]
                np.testing.assert_allclose(
                    matrix[b, :, axis], torque_map.torques(q[b], unit), rtol=1e-14
                )
    np.testing.assert_allclose(
        JacobianTransposeMap(MAP_LENGTHS).matrix(Q), tip_jacobian(MAP_LENGTHS, Q).T, rtol=1e-14
    )


def test_maps_name_their_split_and_parameters_and_carry_their_own_kernels() -> None:
    virtual, transpose = VirtualLinkMap(MAP_LENGTHS, 2), JacobianTransposeMap(MAP_LENGTHS)
    assert (virtual.split, virtual.parameters()) == (2, {"split": 2})
    assert transpose.split == 1
    assert transpose.parameters() == {"torque_map": "J^T"}
    assert transpose.diagnostics(Q) == {}
    laws = [m.compiled_law() for m in (virtual, transpose)]
    assert all(law is not None for law in laws) and laws[0].address != laws[1].address


def controller(pi: DiscretePI | ContinuousPI, posture: Posture | None = None) -> TipPIController:
    reference = make_trajectory("circle", {}, np.zeros(2))
    return TipPIController("test", VirtualLinkMap(MAP_LENGTHS, 1), reference, pi, posture)


def test_the_controller_steps_its_integral_and_reports_the_step_before() -> None:
    pi = DiscretePI.from_gains(2.0, 8.0, 0.25)
    law = controller(pi)
    assert law.diagnostics() == {} and law.continuous_states == 0
    qd = np.array([0.1, 0.2, -0.3])
    law.reset(Q, qd)
    np.testing.assert_array_equal(law._integral, [0.0, 0.0])
    force = law.tip_force(0.0, Q, qd)
    error = law.reference.velocity(0.0) - tip_jacobian(MAP_LENGTHS, Q) @ qd
    np.testing.assert_allclose(force, pi.direct * error, rtol=1e-12)
    np.testing.assert_allclose(law._integral, 0.25 * error, rtol=1e-12)
    second = law.torques(0.25, Q, qd)
    diagnostics = law.diagnostics()
    np.testing.assert_allclose(diagnostics["integral"], 0.25 * error, rtol=1e-12)
    np.testing.assert_allclose(second, law.torque_map.torques(Q, diagnostics["force"]))
    assert set(diagnostics) == {"force", "integral", "virtual_lengths", "virtual_angles"}
    law.reset(np.stack([Q, Q]), np.stack([qd, qd]))  # a batch starts each arm's integral
    assert law._integral.shape == (2, 2) and law.diagnostics() == {}
    assert law.compiled() is None  # a stacked batch runs the numpy law


def test_an_initial_integral_is_where_reset_starts() -> None:
    law = controller(DiscretePI.from_gains(2.0, 8.0, 0.25))
    law.initial_integral = np.array([1e-3, -2e-3])
    law.reset(Q, np.zeros(3))
    np.testing.assert_array_equal(law._integral, [1e-3, -2e-3])
    law._integral[0] = 5.0  # reset copies, so the initial integral is untouched
    np.testing.assert_array_equal(law.initial_integral, [1e-3, -2e-3])


def test_an_inactive_posture_is_dropped_and_an_active_one_reported() -> None:
    pi = DiscretePI.from_gains(2.0, 8.0, 0.25)
    assert controller(pi, Posture(0.0, 0.0, np.zeros(3))).posture is None
    law = controller(pi, Posture(0.0, 0.5, np.zeros(3)))
    assert law.posture is not None
    assert law.parameters() == {
        "kp": 2.0,
        "ki": 8.0,
        "pi_discretisation": "tustin",
        "split": 1,
        "posture_stiffness": 0.0,
        "posture_damping": 0.5,
    }
    assert "posture_damping" not in controller(pi).parameters()


def test_the_continuous_pi_runs_on_the_loops_integral() -> None:
    pi = ContinuousPI(2.0, 8.0, 0.25)
    law = controller(pi)
    assert law.continuous_states == 2
    qd = np.array([0.1, 0.2, -0.3])
    z = np.array([1e-3, -1e-3])
    tau, rate = law.derivatives(0.1, Q, qd, z)
    error = law.reference.velocity(0.1) - tip_jacobian(MAP_LENGTHS, Q) @ qd
    np.testing.assert_allclose(rate, error, rtol=1e-12)
    np.testing.assert_allclose(tau, law.torque_map.torques(Q, 2.0 * error + 8.0 * z), rtol=1e-12)
    law.set_continuous_state(z)
    z[0] = 9.0  # set_continuous_state copies
    np.testing.assert_array_equal(law._integral, [1e-3, -1e-3])


def test_single_precision_input_is_computed_in_double() -> None:
    # the maths casts its inputs to float64; float32 arithmetic would be off by ~1e-8
    q32, lengths32 = Q.astype(np.float32), MAP_LENGTHS.astype(np.float32)
    q64, lengths64 = q32.astype(np.float64), lengths32.astype(np.float64)
    folded = fold_links(lengths64, q32)
    np.testing.assert_allclose(folded, fold_links(lengths64, q64), rtol=1e-15)
    arm32, arm64 = reduce_chain(lengths32, q64, 2), reduce_chain(lengths64, q64, 2)
    assert arm32.lengths == pytest.approx(arm64.lengths, rel=1e-15)
    assert arm32.angles == pytest.approx(arm64.angles, rel=1e-15)
    torque_map = VirtualLinkMap(lengths64, 2)
    # 0.1 + 0.2 rounds in float32 (Q's 0.3 - 0.5 does not): the summed angles show the cast
    q32 = np.array([0.1, 0.2, 0.3], dtype=np.float32)
    for key, value in torque_map.diagnostics(q32).items():
        expected = torque_map.diagnostics(q32.astype(np.float64))[key]
        np.testing.assert_allclose(value, expected, rtol=1e-15)


def test_the_maps_matrix_broadcasts_over_two_batch_axes() -> None:
    rng = np.random.default_rng(3)
    q = rng.uniform(-1, 1, (2, 3, 3))
    matrix = VirtualLinkMap(MAP_LENGTHS, 1).matrix(q)
    assert matrix.shape == (2, 3, 3, 2)
    np.testing.assert_allclose(matrix[1, 2], VirtualLinkMap(MAP_LENGTHS, 1).matrix(q[1, 2]))


def test_the_virtual_jacobian_is_computed_in_double() -> None:
    lengths32 = np.array([0.05, 0.03], dtype=np.float32)
    angles = np.array([0.4, -0.9])
    np.testing.assert_allclose(
        virtual_jacobian(lengths32, angles),
        virtual_jacobian(lengths32.astype(np.float64), angles),
        rtol=1e-15,
    )


def test_the_map_splits_after_the_first_link_by_default() -> None:
    assert VirtualLinkMap(MAP_LENGTHS).split == 1


def test_the_registered_controller_names_itself() -> None:
    prepared = prepare(short_scenario())
    assert prepared.controller.name == "virtual-link"
    bad = {"options": {"gain": 3}}
    with pytest.raises(ConfigError, match=r"^controller virtual-link: unknown option 'gain'"):
        prepare(short_scenario(controller=bad))
