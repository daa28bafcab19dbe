"""The virtual-link reduction and torque map (Section IV) against the paper's equations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vlctrl.arm.kinematics import joint_positions, tip_jacobian, tip_position
from vlctrl.controller import (
    fold_links,
    reduce_chain,
    virtual_angle_jacobian,
    virtual_jacobian,
    virtual_link_torques,
)
from vlctrl.errors import ConfigError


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
