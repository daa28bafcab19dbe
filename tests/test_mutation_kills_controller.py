"""The tip-PI controller's and the virtual-link map's small parts by hand (docs/mutation.md).

The torques themselves are held to the paper's equations in tests/test_controller.py
and to the compiled kernels in tests/test_compiled.py; these pin what those leave loose:
validation, the packing of the compiled law, diagnostics, parameters and the linear map.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import short_scenario

from vlctrl.arm.kinematics import tip_jacobian
from vlctrl.control.null_space import Posture
from vlctrl.control.pi import ContinuousPI, DiscretePI
from vlctrl.control.tip_pi import (
    JACOBIAN_TRANSPOSE_KERNEL,
    VIRTUAL_LINK_KERNEL,
    JacobianTransposeMap,
    TipPIController,
)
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

LENGTHS = np.array([0.05, 0.04, 0.03])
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
    for length, joint in zip(LENGTHS, Q, strict=True):
        angle += joint
        p = np.vstack([p, p[-1] + length * np.array([math.cos(angle), math.sin(angle)])])
    for split in (1, 2):
        arm = reduce_chain(LENGTHS, Q, split)
        first, second = p[split] - p[0], p[3] - p[split]
        assert arm.lengths == pytest.approx((np.hypot(*first), np.hypot(*second)), rel=1e-12)
        psi1, psi2 = math.atan2(first[1], first[0]), math.atan2(second[1], second[0])
        assert arm.angles == pytest.approx((psi1, psi2 - psi1), rel=1e-12)
        diagnostics = VirtualLinkMap(LENGTHS, split).diagnostics(Q)
        np.testing.assert_allclose(diagnostics["virtual_lengths"], arm.lengths, rtol=1e-12)
        np.testing.assert_allclose(diagnostics["virtual_angles"], arm.angles, rtol=1e-12)


def test_the_maps_matrix_is_their_torques_per_unit_effort() -> None:
    q = np.stack([Q, Q[::-1]])  # a batch of two arms
    for torque_map in (VirtualLinkMap(LENGTHS, 2), JacobianTransposeMap(LENGTHS)):
        matrix = torque_map.matrix(q)
        assert matrix.shape == (2, 3, 2)
        for b in range(2):
            for axis in range(2):
                unit = np.eye(2)[axis]
                np.testing.assert_allclose(
                    matrix[b, :, axis], torque_map.torques(q[b], unit), rtol=1e-14
                )
    np.testing.assert_allclose(
        JacobianTransposeMap(LENGTHS).matrix(Q), tip_jacobian(LENGTHS, Q).T, rtol=1e-14
    )


def test_maps_name_their_kernel_split_and_parameters() -> None:
    virtual, transpose = VirtualLinkMap(LENGTHS, 2), JacobianTransposeMap(LENGTHS)
    assert (virtual.kernel, virtual.split, virtual.parameters()) == (
        VIRTUAL_LINK_KERNEL,
        2,
        {"split": 2},
    )
    assert (transpose.kernel, transpose.split) == (JACOBIAN_TRANSPOSE_KERNEL, 1)
    assert transpose.parameters() == {"torque_map": "J^T"}
    assert transpose.diagnostics(Q) == {}
    assert VIRTUAL_LINK_KERNEL != JACOBIAN_TRANSPOSE_KERNEL


def controller(pi: DiscretePI | ContinuousPI, posture: Posture | None = None) -> TipPIController:
    reference = make_trajectory("circle", {}, np.zeros(2))
    return TipPIController("test", VirtualLinkMap(LENGTHS, 1), reference, pi, posture)


def test_the_controller_steps_its_integral_and_reports_the_step_before() -> None:
    pi = DiscretePI.from_gains(2.0, 8.0, 0.25)
    law = controller(pi)
    assert law.diagnostics() == {} and law.continuous_states == 0
    qd = np.array([0.1, 0.2, -0.3])
    law.reset(Q, qd)
    np.testing.assert_array_equal(law._integral, [0.0, 0.0])
    force = law.tip_force(0.0, Q, qd)
    error = law.reference.velocity(0.0) - tip_jacobian(LENGTHS, Q) @ qd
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
    packed = law.compiled()
    assert packed is not None
    np.testing.assert_array_equal(packed.state[:2], [1e-3, -2e-3])
    law._integral[0] = 5.0  # reset copies, so the initial integral is untouched
    np.testing.assert_array_equal(law.initial_integral, [1e-3, -2e-3])


def test_the_compiled_law_packs_the_controllers_own_objects() -> None:
    pi = DiscretePI.from_gains(2.0, 8.0, 0.25)
    posture = Posture(1.5, 0.25, np.array([0.1, 0.2, 0.3]))
    law = controller(pi, posture)
    law.reset(Q, np.zeros(3))
    packed = law.compiled()
    assert packed is not None
    expected = [VIRTUAL_LINK_KERNEL, 1, pi.direct, 8.0, 0.25, 1.5, 0.25, *LENGTHS, 0.1, 0.2, 0.3]
    np.testing.assert_array_equal(packed.params, expected)
    assert packed.state.shape == (4 + 2 * 4,) and not packed.state.any()
    assert packed.diagnostics == (
        ("force", 2),
        ("integral", 2),
        ("virtual_lengths", 2),
        ("virtual_angles", 2),
    )
    plain = controller(pi)
    plain.reset(Q, np.zeros(3))
    packed = plain.compiled()
    assert packed is not None
    np.testing.assert_array_equal(packed.params[5:7], [0.0, 0.0])
    np.testing.assert_array_equal(packed.params[10:], [0.0, 0.0, 0.0])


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
    error = law.reference.velocity(0.1) - tip_jacobian(LENGTHS, Q) @ qd
    np.testing.assert_allclose(rate, error, rtol=1e-12)
    np.testing.assert_allclose(tau, law.torque_map.torques(Q, 2.0 * error + 8.0 * z), rtol=1e-12)
    law.set_continuous_state(z)
    z[0] = 9.0  # set_continuous_state copies
    np.testing.assert_array_equal(law._integral, [1e-3, -1e-3])


def test_single_precision_input_is_computed_in_double() -> None:
    # the maths casts its inputs to float64; float32 arithmetic would be off by ~1e-8
    q32, lengths32 = Q.astype(np.float32), LENGTHS.astype(np.float32)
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
    matrix = VirtualLinkMap(LENGTHS, 1).matrix(q)
    assert matrix.shape == (2, 3, 3, 2)
    np.testing.assert_allclose(matrix[1, 2], VirtualLinkMap(LENGTHS, 1).matrix(q[1, 2]))


def test_the_virtual_jacobian_is_computed_in_double() -> None:
    lengths32 = np.array([0.05, 0.03], dtype=np.float32)
    angles = np.array([0.4, -0.9])
    np.testing.assert_allclose(
        virtual_jacobian(lengths32, angles),
        virtual_jacobian(lengths32.astype(np.float64), angles),
        rtol=1e-15,
    )


def test_the_map_splits_after_the_first_link_by_default() -> None:
    assert VirtualLinkMap(LENGTHS).split == 1


def test_the_registered_controller_names_itself() -> None:
    prepared = prepare(short_scenario())
    assert prepared.controller.name == "virtual-link"
    bad = {"options": {"gain": 3}}
    with pytest.raises(ConfigError, match=r"^controller virtual-link: unknown option 'gain'"):
        prepare(short_scenario(controller=bad))
