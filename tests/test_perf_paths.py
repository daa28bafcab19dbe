"""The fast paths against the readable ones they replace, to rounding, on random states."""

from __future__ import annotations

import numpy as np
import pytest

from vlctrl.arm.kinematics import joint_positions, tip_jacobian, tip_velocity
from vlctrl.control.virtual_link import (
    _chord_arm,
    _reduce_arrays,
    virtual_angle_jacobian,
    virtual_jacobian,
    virtual_link_torques,
)


def _random_arm(seed: int, batch: tuple[int, ...] = ()) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 21))
    lengths = rng.uniform(0.005, 0.08, n)
    q = rng.uniform(-np.pi, np.pi, (*batch, n))
    qd = rng.normal(size=(*batch, n))
    force = rng.normal(size=(*batch, 2))
    return lengths, q, qd, force


@pytest.mark.parametrize("seed", range(20))
def test_torque_map_equals_the_folded_paper_map(seed: int) -> None:
    lengths, q, _, force = _random_arm(seed, batch=(4,))
    for split in range(1, lengths.shape[0]):
        # the readable map: fold link by link (eqs. 7-15), eq. (18), chain rule, as matrices
        folded_lengths, folded_angles = _reduce_arrays(lengths, q, split)
        chord_lengths, chord_angles = _chord_arm(joint_positions(lengths, q), split)
        np.testing.assert_allclose(chord_lengths, folded_lengths, rtol=1e-12)
        np.testing.assert_allclose(
            np.angle(np.exp(1j * (chord_angles - folded_angles))), 0.0, atol=1e-12
        )
        jv = virtual_jacobian(folded_lengths, folded_angles)
        chain = virtual_angle_jacobian(lengths, q, split)
        expected = np.einsum("...ai,...a->...i", chain, np.einsum("...ji,...j->...i", jv, force))
        scale = np.max(np.abs(expected)) + 1e-300
        np.testing.assert_allclose(
            virtual_link_torques(lengths, q, force, split), expected, rtol=1e-9, atol=1e-13 * scale
        )


@pytest.mark.parametrize("seed", range(20))
def test_tip_velocity_equals_the_jacobian_times_the_rates(seed: int) -> None:
    lengths, q, qd, _ = _random_arm(seed, batch=(3,))
    expected = np.einsum("...ij,...j->...i", tip_jacobian(lengths, q), qd)
    np.testing.assert_allclose(tip_velocity(lengths, q, qd), expected, rtol=1e-12, atol=1e-15)


def test_joint_positions_are_the_running_sums_of_eq_2() -> None:
    lengths, q, _, _ = _random_arm(0, batch=(2, 3))
    phi = np.cumsum(q, axis=-1)
    p = joint_positions(lengths, q)
    assert p.shape == (2, 3, lengths.shape[0] + 1, 2)
    np.testing.assert_array_equal(p[..., 0, :], 0.0)
    for i in range(1, lengths.shape[0] + 1):
        expected = np.stack(
            [
                np.sum(lengths[:i] * np.cos(phi[..., :i]), axis=-1),
                np.sum(lengths[:i] * np.sin(phi[..., :i]), axis=-1),
            ],
            axis=-1,
        )
        np.testing.assert_allclose(p[..., i, :], expected, rtol=1e-12, atol=1e-16)
