"""The Coriolis study: MuJoCo's bias forces against the arm's Lagrangian by hand, and the share."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from helpers import short_scenario

from vlctrl.arm.kinematics import tip_position
from vlctrl.arm.model import build_model
from vlctrl.scenario.specs import ArmParams
from vlctrl.sim.runner import prepare
from vlctrl.studies.coriolis import (
    coriolis_share,
    coriolis_torques,
    lagrangian_coriolis_torques,
    mass_matrix,
    reference_joint_path,
    reference_point,
    speed_at_share,
)

ARMS = [
    ArmParams(),
    ArmParams(lengths=(0.05, 0.03, 0.02, 0.01), masses=(0.02, 0.01, 0.005, 0.002)),
]


@pytest.mark.parametrize("arm", ARMS, ids=["paper", "tapered-4"])
def test_the_mass_matrix_and_coriolis_torques_by_hand_are_mujocos(arm: ArmParams) -> None:
    rng = np.random.default_rng(5)
    q = rng.uniform(-2, 2, size=(20, arm.links))
    qd = rng.uniform(-5, 5, size=(20, arm.links))
    model = build_model(arm)
    data = mujoco.MjData(model)
    full = np.zeros((arm.links, arm.links))
    for k in range(q.shape[0]):
        data.qpos[:] = q[k]
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full)
        np.testing.assert_allclose(mass_matrix(arm, q[k]), full, rtol=1e-10, atol=1e-15)
    by_hand = lagrangian_coriolis_torques(arm, q, qd)
    mujocos = coriolis_torques(arm, q, qd)
    assert np.abs(mujocos).max() > 1e-5  # not all zero
    np.testing.assert_allclose(by_hand, mujocos, rtol=1e-6, atol=1e-6 * np.abs(mujocos).max())


def test_the_reference_path_follows_the_reference_and_does_not_depend_on_speed() -> None:
    paths = {}
    for speed in (2.0, 20.0):
        scenario = short_scenario(conditions={"speed_rad_s": speed}, sim={"duration": 1.0})
        reference = prepare(scenario).reference
        path = reference_joint_path(scenario.arm, reference, 6.0 / speed, speed)
        tip = tip_position(scenario.arm.lengths, path.q)
        assert np.abs(tip - reference.position(path.t)).max() < 1e-6
        paths[speed] = path
    # the same angles at the same phase; rates scale as W, accelerations as W^2
    np.testing.assert_allclose(paths[2.0].q, paths[20.0].q, atol=1e-9)
    np.testing.assert_allclose(10 * paths[2.0].qd, paths[20.0].qd, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(100 * paths[2.0].qdd, paths[20.0].qdd, rtol=1e-6, atol=1e-6)


def test_the_share_along_the_papers_circle_is_a_third_of_a_percent() -> None:
    # docs/benchmark.md: 0.0031 at 10 rad/s; the armature's inertia dwarfs the Coriolis terms
    scenario = short_scenario(sim={"duration": 2.0})
    point = reference_point(scenario.arm, prepare(scenario).reference, 10.0, (1.0, 2.0))
    assert 0.001 < point.share < 0.01
    assert point.lagrangian_mismatch < 1e-6
    assert 0.01 < point.torque_rms_nm < 0.05  # measured 0.023 N m


def test_share_and_the_speed_at_a_share() -> None:
    t = np.linspace(0, 1, 11)
    c = np.ones((11, 2))
    tau = np.full((11, 2), 10.0)
    assert math.isclose(coriolis_share(c, tau, t, (0.0, 1.0)), 0.1)
    assert math.isclose(speed_at_share([1, 10, 100], [0.01, 0.1, 0.5], 0.1) or 0, 10.0)
    assert math.isclose(speed_at_share([1, 100], [0.01, 1.0], 0.1) or 0, 10.0)
    assert speed_at_share([1, 10], [0.001, 0.003], 0.1) is None
